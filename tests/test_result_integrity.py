"""Results that stand alone: the URDF and trajectory copied in, the
manifest of hashes and the run id, array headers read before data, and the data checks.

The experiments are built by hand on a tiny scenario (no simulation runs).
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest
from planar_arm import planar_urdf

from pinilc import cli
from pinilc.errors import ResultFormatError
from pinilc.sim.results import files as resultfiles
from pinilc.sim.results.experiment import ARRAY_FIELDS, Experiment, Trial, array_widths
from pinilc.sim.scenario import Scenario

TINY = dict(duration=0.05, dt=1e-3, output_rate=100.0, iterations=2)
N_OUT = 5
PAPER_URDF = Path(__file__).resolve().parents[1] / "src" / "pinilc" / "data" / "pinilc_arm.urdf"
#: a different robot also called arm.urdf: two revolute joints
PLANAR_URDF = planar_urdf()


def fake(sc: Scenario, seed: int = 0) -> Experiment:
    """Arrays of the right shapes and relations (the output grid, e = q_d - q)."""
    rng = np.random.default_rng(seed)
    n = sc.n_joints
    trials = []
    for i in range(1, sc.iterations + 1):
        a = {k: rng.normal(size=N_OUT) if w == 1 else rng.normal(size=(N_OUT, w or 4))
             for k, w in array_widths(n, 4).items()}
        a["t"] = np.arange(N_OUT) * (sc.output_stride * sc.dt)
        a["e"], a["edot"] = a["qd"] - a["q"], a["vd"] - a["v"]
        trials.append(Trial(iteration=i, disturbance_amplitude=0.1 * i, steps=sc.n_steps,
                            max_abs_e=np.abs(a["e"]).max(0) + 1, rms_e=np.ones(n),
                            max_abs_edot=np.abs(a["edot"]).max(0) + 1, rms_edot=np.ones(n),
                            **a))
    return Experiment(scenario=sc, trials=trials, seed=0, wall_time=0.5, engine="pinocchio")


def restamp(d: Path) -> None:
    """The manifest made to agree with the files as they are (a crafted result)."""
    doc = json.loads((d / "manifest.json").read_text())
    doc["files"] = {p.name: {"sha256": resultfiles.sha256_of(p), "bytes": p.stat().st_size}
                    for p in sorted(d.iterdir()) if p.name != "manifest.json"}
    (d / "manifest.json").write_text(json.dumps(doc))


@pytest.fixture
def paper_run(tmp_path):
    exp = fake(Scenario.paper().replace(**TINY))
    return exp, exp.save(tmp_path / "run")


@pytest.fixture
def urdf_run(tmp_path, monkeypatch):
    """A result made with robot = arm.urdf (the paper's arm as a URDF: joint 1 prismatic) and
    a trajectory file, both relative to the working directory A."""
    a = tmp_path / "A"
    a.mkdir()
    shutil.copyfile(PAPER_URDF, a / "arm.urdf")
    t = np.linspace(0.0, 1.0, 21)
    np.savetxt(a / "qd.csv", np.column_stack([t, 0.01 * t, 0.1 * t, 0.1 * t]), delimiter=",")
    monkeypatch.chdir(a)
    sc = Scenario.paper().replace(robot="arm.urdf", trajectory="qd.csv", **TINY)
    exp = fake(sc)
    return exp, exp.save(a / "run")


# --------------------------------------------------------------------------- self-contained
def test_a_urdf_result_opens_from_another_folder_with_its_own_robot(urdf_run, tmp_path,
                                                                     monkeypatch, capsys):
    exp, d = urdf_run
    assert (d / "input_robot.urdf").read_bytes() == PAPER_URDF.read_bytes(), "URDF copied"
    assert 'robot = "input_robot.urdf"' in (d / "scenario.toml").read_text()
    manifest = json.loads((d / "manifest.json").read_text())
    assert manifest["inputs"]["robot"]["source"] == str(tmp_path / "A" / "arm.urdf")
    # another folder holding a different arm.urdf; the original is changed too
    b = tmp_path / "B"
    b.mkdir()
    (b / "arm.urdf").write_text(PLANAR_URDF)
    (tmp_path / "A" / "arm.urdf").write_text(PLANAR_URDF)
    monkeypatch.chdir(b)
    back = Experiment.load(d)
    assert back.scenario.robot == str((d / "input_robot.urdf").resolve())
    assert back.scenario.n_joints == 3
    assert cli.main(["export", str(d), "--csv", str(b / "csv")]) == 0
    header = (b / "csv" / "timeseries.csv").read_text().splitlines()[0]
    assert "q1 [m]" in header, f"joint 1 is the prismatic lift of the saved URDF: {header[:80]}"


def test_a_deleted_trajectory_file_does_not_stop_export(urdf_run, tmp_path, capsys):
    _, d = urdf_run
    (tmp_path / "A" / "qd.csv").unlink()
    assert (d / "input_trajectory.csv").is_file()
    assert cli.main(["export", str(d), "--mat", str(tmp_path / "x.mat")]) == 0, \
        capsys.readouterr().err


def test_an_edited_copy_of_the_urdf_is_refused(urdf_run, capsys):
    _, d = urdf_run
    (d / "input_robot.urdf").write_text(PLANAR_URDF)
    with pytest.raises(ResultFormatError, match=r"input_robot\.urdf was changed after the "
                                                r"result was saved"):
        Experiment.load(d)
    assert cli.main(["export", str(d), "--csv", str(d.parent / "c")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_a_file_from_another_run_is_refused(tmp_path):
    exp = fake(Scenario.paper().replace(**TINY))
    d1, d2 = exp.save(tmp_path / "r1"), exp.save(tmp_path / "r2")
    for name in ("trials.npz", "summary.json", "metrics.json", "scenario.toml"):
        shutil.copyfile(d2 / name, d1 / name)
        with pytest.raises(ResultFormatError, match=rf"{name.replace('.', '[.]')} comes from "
                                                    r"another run"):
            Experiment.load(d1)
        exp.save(d1)  # fresh again


def test_every_file_of_a_save_shares_the_run_id(paper_run):
    _, d = paper_run
    run = json.loads((d / "manifest.json").read_text())["run_id"]
    for name in ("summary.json", "metrics.json", "scenario.toml", "trials.npz"):
        assert resultfiles.embedded_run_id(d / name) == run, name
    listed = set(json.loads((d / "manifest.json").read_text())["files"])
    assert listed == {p.name for p in d.iterdir()} - {"manifest.json"}


def test_format_1_results_load_or_are_refused_naming_the_format(paper_run, urdf_run):
    for (_, d), loads in ((paper_run, True), (urdf_run, False)):
        (d / "manifest.json").unlink()
        doc = json.loads((d / "summary.json").read_text())
        doc["schema"] = "pinilc.experiment/1"
        for key in ("run_id", "external_plant", "plant"):
            doc.pop(key)
        (d / "summary.json").write_text(json.dumps(doc))
        with np.load(d / "trials.npz") as z:
            arrays = {k: z[k] for k in z.files if k != "run_id"}
        np.savez_compressed(d / "trials.npz", **arrays)
        if loads:
            assert Experiment.load(d).iterations == 2
        else:
            text = (d / "scenario.toml").read_text().replace(
                '"input_robot.urdf"', json.dumps(str(PAPER_URDF)))
            (d / "scenario.toml").write_text(text)
            with pytest.raises(ResultFormatError, match=r"format 'pinilc\.experiment/1', which "
                                                        r"names files outside the result"):
                Experiment.load(d)


# --------------------------------------------------------------------------- data checks
def _npz_with(d: Path, key: str, raw: bytes) -> None:
    """Replace one member of trials.npz by raw .npy bytes (keeping the others)."""
    src = d / "trials.npz"
    buf = io.BytesIO()
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = raw if info.filename == key + ".npy" else zin.read(info)
            zout.writestr(info.filename, data)
    src.write_bytes(buf.getvalue())


def _npy_header(shape, dtype="<f8") -> bytes:
    out = io.BytesIO()
    np.lib.format.write_array_header_1_0(out, {"descr": dtype, "fortran_order": False,
                                               "shape": shape})
    return out.getvalue()


def test_a_huge_header_is_refused_before_allocating(paper_run):
    _, d = paper_run
    _npz_with(d, "it1_q", _npy_header((10 ** 11, 3)) + b"\0" * 64)
    restamp(d)
    tracemalloc.start()
    with pytest.raises(ResultFormatError, match=r"array 'it1_q' has 100000000000 samples; "
                                                r"trial 1 .* stores at most 5"):
        Experiment.load(d)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 50e6, f"{peak / 1e6:.0f} MB allocated for a refused header"


def test_a_compressed_bomb_is_bounded_by_its_header(paper_run):
    _, d = paper_run
    good = np.zeros((N_OUT, 3))
    out = io.BytesIO()
    np.save(out, good)
    _npz_with(d, "it1_q", out.getvalue() + b"\0" * (200 << 20))  # 200 MiB of zeros, ~200 KB
    restamp(d)
    assert (d / "trials.npz").stat().st_size < 2e6
    tracemalloc.start()
    with pytest.raises(ResultFormatError, match=r"'it1_q' holds more data than its header"):
        Experiment.load(d)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 50e6, f"{peak / 1e6:.0f} MB allocated while refusing a bomb"


def _edit_arrays(d, change):
    with np.load(d / "trials.npz") as z:
        data = {k: z[k] for k in z.files}
    change(data)
    np.savez_compressed(d / "trials.npz", **data)
    restamp(d)


def _edit_summary(d, change):
    doc = json.loads((d / "summary.json").read_text())
    change(doc)
    (d / "summary.json").write_text(json.dumps(doc))
    restamp(d)


def _set(key, value, i=1):
    def change(a):
        a[f"it{i}_{key}"] = value(a[f"it{i}_{key}"])
    return change


BAD = {
    "reversed-time": (lambda d: _edit_arrays(d, _set("t", lambda t: t[::-1].copy())),
                      r"it1_t is not the scenario's output grid"),
    "time-x1000": (lambda d: _edit_arrays(d, _set("t", lambda t: t * 1000)),
                   r"it1_t is not the scenario's output grid"),
    "nan-q": (lambda d: _edit_arrays(d, _set("tau", lambda a: np.full_like(a, np.nan))),
              r"'it1_tau' of trial 1 \(status 'ok'\) is not finite"),
    "1e300-q": (lambda d: _edit_arrays(d, _set("q", lambda a: np.full_like(a, 1e300))),
                r"state outside the simulator's bounds"),
    "q-not-e": (lambda d: _edit_arrays(d, _set("q", lambda a: a + 1.0)),
                r"it1_e of trial 1 is not it1_qd - it1_q"),
    "e-over-metric": (lambda d: _edit_arrays(d, _set("max_abs_e", lambda a: a * 0)),
                      r"stored \|e\| exceeds its full-rate max_abs_e"),
    "status": (lambda d: _edit_summary(d, lambda s: s.update(status="diverged")),
               r"status 'diverged' but every trial has status 'ok'"),
    "wall-time": (lambda d: _edit_summary(d, lambda s: s.update(wall_time=-3.0)),
                  r"wall_time is -3\.0, expected a time >= 0"),
    "engine": (lambda d: _edit_summary(d, lambda s: s.update(engine="warp")),
               r"engine is 'warp', expected one of 'compiled', 'pinocchio' or null"),
    "engine-mujoco": (lambda d: _edit_summary(d, lambda s: s.update(engine="mujoco")),
                      r"engine is 'mujoco', expected one of 'compiled', 'pinocchio' or null"),
    "plant": (lambda d: _edit_summary(d, lambda s: s.update(plant="warp")),
              r"plant is 'warp', expected one of 'compiled', 'pinocchio', 'mujoco', 'drake'"),
    "old-engine": (lambda d: _edit_summary(d, lambda s: (s.pop("plant"),
                                                         s.update(engine="warp"))),
                   r"engine is 'warp', expected one of 'compiled', 'pinocchio', 'mujoco'"),
    "steps": (lambda d: _edit_summary(d, lambda s: s["trial_meta"][0].update(steps=10 ** 30)),
              r"trial 1 \(status 'ok'\) ran 10{30} steps, the scenario's trial has 50"),
}


def test_a_summary_saved_before_plant_loads_its_engine_as_the_plant(paper_run):
    """summary.json of a result saved before the "plant" key, when "engine" named what simulated
    the plant: it loads with that as the plant (and as the engine when it is pinilc's engine,
    else None); a new save writes both keys."""
    exp, d = paper_run
    doc = json.loads((d / "summary.json").read_text())
    assert (doc["engine"], doc["plant"], doc["external_plant"]) == ("pinocchio", "pinocchio",
                                                                     False)
    for old, engine in (("pinocchio", "pinocchio"), ("mujoco", None), ("drake", None)):
        _edit_summary(d, lambda s, old=old: (s.pop("plant", None), s.update(engine=old)))
        back = Experiment.load(d)
        assert (back.plant, back.engine) == (old, engine)
        again = back.save(d.parent / f"again-{old}")
        doc = json.loads((again / "summary.json").read_text())
        assert (doc["plant"], doc["engine"]) == (old, engine)
        assert (Experiment.load(again).plant, Experiment.load(again).engine) == (old, engine)
    _edit_summary(d, lambda s: (s.pop("plant", None),
                                s.update(engine="my_rig", external_plant=True)))
    assert (Experiment.load(d).plant, Experiment.load(d).engine) == ("my_rig", None)


@pytest.mark.parametrize("bad", list(BAD), ids=list(BAD))
def test_inconsistent_data_is_refused_in_one_line(paper_run, bad, capsys):
    _, d = paper_run
    change, match = BAD[bad]
    change(d)
    with pytest.raises(ResultFormatError, match=match):
        Experiment.load(d)
    assert cli.main(["export", str(d), "--csv", str(d.parent / "csv")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not (d.parent / "csv").exists(), "nothing exported from a refused result"


def test_the_saved_arrays_are_every_field(paper_run):
    exp, d = paper_run
    back = Experiment.load(d)
    for a, b in zip(exp.trials, back.trials, strict=True):
        for name in ARRAY_FIELDS:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert os.listdir(d.parent) == ["run"]
