"""Result files (pinilc.sim.results.experiment, pinilc.files): checked loads, saves that never
lose the previous result, refused output locations, stale temporaries.

The experiments here are built by hand (arrays of the right shapes on a tiny scenario's
output grid), so no simulation runs.
"""

from __future__ import annotations

import errno
import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from pinilc import files
from pinilc.errors import InvalidParameterError, OutputError, ResultFormatError
from pinilc.sim.results import files as resultfiles
from pinilc.sim.results.experiment import ARRAY_WIDTHS, Experiment, Trial, check_result_dir
from pinilc.sim.scenario import Scenario

#: the tiny scenario: 50 steps, an output sample every 10 steps -> 5 samples per trial
TINY = dict(duration=0.05, dt=1e-3, output_rate=100.0)
N_OUT = 5


def make_experiment(iterations: int = 2, seed: int = 0) -> Experiment:
    sc = Scenario.paper().replace(iterations=iterations, **TINY)
    rng = np.random.default_rng(seed)
    trials = []
    for i in range(1, iterations + 1):
        arrays = {k: rng.normal(size=N_OUT) if w == 1 else rng.normal(size=(N_OUT, w))
                  for k, w in ARRAY_WIDTHS.items()}
        # what a simulation writes: the output grid, e = q_d - q, metrics >= the stored samples
        arrays["t"] = np.arange(N_OUT) * (sc.output_stride * sc.dt)
        arrays["e"] = arrays["qd"] - arrays["q"]
        arrays["edot"] = arrays["vd"] - arrays["v"]
        trials.append(Trial(iteration=i, disturbance_amplitude=0.25 * i,
                            max_abs_e=np.abs(arrays["e"]).max(axis=0) + rng.uniform(size=3),
                            max_abs_edot=np.abs(arrays["edot"]).max(axis=0)
                            + rng.uniform(size=3),
                            rms_e=rng.uniform(size=3), rms_edot=rng.uniform(size=3),
                            steps=sc.n_steps, **arrays))
    return Experiment(scenario=sc, trials=trials, seed=0, wall_time=0.5, engine="compiled")


def assert_same(a: Experiment, b: Experiment) -> None:
    assert a.iterations == b.iterations, "number of trials"
    for ta, tb in zip(a.trials, b.trials, strict=True):
        for name in ARRAY_WIDTHS:
            np.testing.assert_array_equal(getattr(ta, name), getattr(tb, name),
                                          err_msg=f"{name} of trial {ta.iteration}")


@pytest.fixture
def saved(tmp_path) -> tuple[Experiment, Path]:
    exp = make_experiment()
    return exp, exp.save(tmp_path / "run")


def test_round_trip_leaves_nothing_behind(saved, tmp_path):
    exp, d = saved
    assert_same(Experiment.load(d), exp)
    assert sorted(os.listdir(tmp_path)) == ["run"], "temporary directories left beside"
    assert sorted(os.listdir(d)) == ["manifest.json", "metrics.csv", "metrics.json",
                                     "scenario.toml", "summary.json", "trials.npz"], \
        "files of a result"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(d.stat().st_mode) == 0o777 & ~umask, "a plain mkdir's permissions"
    again = make_experiment(iterations=1, seed=1)
    again.save(d)
    assert_same(Experiment.load(d), again)  # replaced as a whole: no trial 2 left over


# --------------------------------------------------------------------------- damaged files
def _truncate(d):
    data = (d / "trials.npz").read_bytes()
    (d / "trials.npz").write_bytes(data[: len(data) // 2])


def _summary(d, change):
    doc = json.loads((d / "summary.json").read_text())
    doc = change(doc)
    (d / "summary.json").write_text(json.dumps(doc))


def _arrays(d, change):
    with np.load(d / "trials.npz") as z:
        data = {k: z[k] for k in z.files}
    change(data)
    np.savez(d / "trials.npz", **data)


def _cut_meta(doc):
    doc["trial_meta"] = doc["trial_meta"][:1]
    doc["iterations"] = 1
    doc["status"] = "diverged"
    doc["trial_meta"][0]["status"] = "diverged"
    return doc


DAMAGE = {
    "truncated-npz": (_truncate, r"trials\.npz cannot be read"),
    "empty-npz": (lambda d: (d / "trials.npz").write_bytes(b""), r"trials\.npz cannot be read"),
    "npy-not-npz": (lambda d: np.save(d / "trials.npz", np.zeros(3)) or
                    os.replace(d / "trials.npz.npy", d / "trials.npz"), r"single \.npy array"),
    "summary-list": (lambda d: (d / "summary.json").write_text("[1, 2]"),
                     r"summary\.json: holds a JSON list, expected an object"),
    "summary-not-json": (lambda d: (d / "summary.json").write_text("{"),
                         r"summary\.json cannot be read"),
    "no-trial-meta": (lambda d: _summary(d, lambda s: {k: v for k, v in s.items()
                                                      if k != "trial_meta"}),
                      r"lacks the key 'trial_meta'"),
    "meta-count": (lambda d: _summary(d, lambda s: dict(s, iterations=3)),
                   r"'iterations' is 3 but trial_meta lists 2"),
    "meta-cut": (lambda d: _summary(d, _cut_meta),
                 r"array 'it2_t' belongs to iteration 2, which summary\.json's trial_meta does "
                 r"not list"),
    "ok-but-short": (lambda d: _summary(d, lambda s: dict(s, trial_meta=s["trial_meta"][:1],
                                                          iterations=1)),
                     r"status 'ok' with 1 of 2 trials"),
    "bad-status": (lambda d: _summary(d, lambda s: dict(s, status="great")),
                   r"status is 'great', expected one of 'ok', 'diverged', 'failed'"),
    "wrong-shape": (lambda d: _arrays(d, lambda a: a.update(it1_q=np.zeros((N_OUT, 2)))),
                    r"array 'it1_q' has shape \(5, 2\), expected \(n, 3\)"),
    "wrong-length": (lambda d: _arrays(d, lambda a: a.update(it2_e=np.zeros((4, 3)))),
                     r"array 'it2_e' has 4 samples, it2_t has 5"),
    "short-grid": (lambda d: _arrays(d, lambda a: a.update(
        {k: v[:4] for k, v in a.items() if k.startswith("it1_") and v.ndim and v.shape[0] == 5
         and not k.endswith(("max_abs_e", "max_abs_edot", "rms_e", "rms_edot"))})),
                   r"trial 1 \(status 'ok'\) holds 4 samples, the scenario's output grid has 5"),
    "object-array": (lambda d: _arrays(d, lambda a: a.update(it1_t=np.array(["x"] * N_OUT))),
                     r"array 'it1_t' has dtype <U1, expected real numbers"),
    "nan-metric": (lambda d: _arrays(d, lambda a: a.update(it1_rms_e=np.array([np.nan, 0, 0]))),
                   r"array 'it1_rms_e' of trial 1 \(status 'ok'\) is not finite"),
    "missing-array": (lambda d: _arrays(d, lambda a: a.pop("it2_tau")), r"lacks array 'it2_tau'"),
    "bad-scenario": (lambda d: (d / "scenario.toml").write_text("frictoin = 1\n"),
                     r"scenario\.toml is not a valid scenario"),
}


def restamp(d: Path) -> None:
    """Record the files as they are now in the manifest (a crafted result whose manifest
    agrees), so that the checks behind the manifest are what refuses it."""
    doc = json.loads((d / "manifest.json").read_text())
    doc["files"] = {p.name: {"sha256": resultfiles.sha256_of(p), "bytes": p.stat().st_size}
                    for p in sorted(d.iterdir()) if p.name != "manifest.json"}
    (d / "manifest.json").write_text(json.dumps(doc))


@pytest.mark.parametrize("damage", list(DAMAGE), ids=list(DAMAGE))
def test_damaged_result_is_a_result_format_error(saved, damage):
    _, d = saved
    change, match = DAMAGE[damage]
    change(d)
    with pytest.raises(ResultFormatError, match=r"was changed after the result was saved|"
                                                r"cannot be read|is missing|" + match):
        Experiment.load(d)  # the manifest sees every change (a summary it cannot read first)
    restamp(d)
    with pytest.raises(ResultFormatError, match=match):
        Experiment.load(d)


def test_missing_files_and_non_directories(tmp_path, saved):
    _, d = saved
    with pytest.raises(ResultFormatError, match="not a directory"):
        Experiment.load(tmp_path / "absent")
    (d / "summary.json").unlink()
    with pytest.raises(ResultFormatError, match="summary.json is missing"):
        Experiment.load(d)


# --------------------------------------------------------------------------- user data
def test_foreign_directory_is_refused_unless_overwrite(tmp_path):
    d = tmp_path / "theirs"
    d.mkdir()
    (d / "trials.npz").write_bytes(b"someone's data")
    (d / "notes.txt").write_text("keep me")
    exp = make_experiment()
    with pytest.raises(OutputError, match=r"holds files pinilc did not write for a result "
                                          r"\(notes\.txt, trials\.npz\).*--overwrite"):
        exp.save(d)
    assert (d / "trials.npz").read_bytes() == b"someone's data", "refused save changed a file"
    assert sorted(os.listdir(tmp_path)) == ["theirs"], "refused save left a directory beside"
    with pytest.raises(OutputError, match="did not write"):
        check_result_dir(d)
    exp.save(d, overwrite=True)
    assert_same(Experiment.load(d), exp)
    assert (d / "notes.txt").read_text() == "keep me", "overwrite keeps the other files"
    exp.save(d, overwrite=True)  # a result with extra files: still saved in place
    assert (d / "notes.txt").is_file()


@pytest.mark.parametrize("target, kind, match", [
    ("", InvalidParameterError, r"`directory` = '' is invalid; allowed: a directory path"),
    ("file", OutputError, r"file: exists and is not a directory"),
    ("file/sub", OutputError, r"sub: cannot be created: .*file is a file, not a directory"),
    ("/sys/pinilc-test-out", OutputError, r"cannot be created: /sys is not writable"),
], ids=["empty", "file", "under-file", "unwritable"])
def test_unusable_locations(tmp_path, monkeypatch, target, kind, match):
    if target.startswith("/sys") and files._probe(Path("/sys")) is None:
        pytest.skip("/sys is writable here")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("x")
    with pytest.raises(kind, match=match):
        make_experiment().save(target)
    assert sorted(os.listdir(tmp_path)) == ["file"], "nothing may be written"


def test_full_disk_keeps_the_previous_result(saved, tmp_path, monkeypatch):
    old, d = saved
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    real_fsync = os.fsync
    calls = []

    def fsync(fd):
        calls.append(fd)
        if len(calls) == 3:  # trials.npz and metrics.csv are on disk, metrics.json is not
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    with pytest.raises(OutputError, match=r"metrics\.json: cannot be written: no space left"):
        make_experiment(iterations=1, seed=3).save(d)
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before, "the old result changed"
    assert_same(Experiment.load(d), old)
    assert sorted(os.listdir(tmp_path)) == ["run"], "the failed save left its directory"


def test_stale_temporaries_are_removed(saved, tmp_path):
    _, d = saved
    dead = 2 ** 22 + 12345  # above the default pid_max: no such process
    token = "0123456789abcdef"
    stale_part = d / f".trials.npz.pinilc-{dead}-{token}.part"
    live_part = d / f".metrics.json.pinilc-1-{token}.part"  # pid 1 always runs
    stale_dir = tmp_path / f".run.pinilc-{dead}-{token}.tmp"
    for p in (stale_part, live_part):
        p.write_bytes(b"half")
    stale_dir.mkdir()
    (stale_dir / "trials.npz").write_bytes(b"half")
    assert check_result_dir(d) == d, "temporaries do not make a directory foreign"
    removed = files.remove_stale(d)
    assert sorted(p.name for p in removed) == [stale_part.name]
    assert live_part.exists(), "a live writer's temporary is kept"
    live_part.unlink()
    make_experiment().save(d)
    assert not stale_dir.exists(), "save removes the stale directories beside its target"


def test_atomic_write_disk_errors_are_output_errors(tmp_path, monkeypatch):
    def boom(fd):
        raise OSError(errno.EDQUOT, "Disk quota exceeded")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OutputError, match=r"x\.txt: cannot be written: Disk quota exceeded"):
        files.atomic_write(tmp_path / "x.txt", "data")
    assert os.listdir(tmp_path) == [], "the temporary file is removed"
    with pytest.raises(OutputError, match=r"cannot be written"):
        files.atomic_write(tmp_path / "no" / "x.txt", "data")


def test_trial_metrics_add_in_order_as_the_compiled_step():
    """pinilc.sim.results.experiment.trial_metrics is the compiled step's definition (step.errors
    and
    step.finish): the maximum from 0 that a NaN does not enter, the squares added one sample
    after the other (numpy's own sum pairs them, and differs in the last bits for one joint),
    RMS = sqrt(sum / N)."""
    import math

    from pinilc.sim.results.experiment import metric_sums, metrics_from_sums, trial_metrics

    rng = np.random.default_rng(3)
    e, ed = rng.standard_normal((100_001, 1)), rng.standard_normal((100_001, 1))
    m = trial_metrics(e, ed)
    for x, rms, mx in ((e[:, 0], m["rms_e"][0], m["max_abs_e"][0]),
                       (ed[:, 0], m["rms_edot"][0], m["max_abs_edot"][0])):
        s, top = 0.0, 0.0
        for value in x.tolist():
            s += value * value
            if abs(value) > top:
                top = abs(value)
        assert rms == math.sqrt(s / x.size) and mx == top
    assert np.sqrt(np.mean(e * e, axis=0))[0] != m["rms_e"][0]  # the pairwise sum differs
    with_nan = np.array([[1.0, np.nan], [-3.0, 2.0]])
    sums = metric_sums(with_nan, with_nan)
    np.testing.assert_array_equal(sums[0], [3.0, 2.0])
    assert sums[2, 0] == 10.0 and np.isnan(sums[2, 1])
    empty = trial_metrics(np.zeros((0, 3)), np.zeros((0, 3)))
    assert all(np.array_equal(a, np.zeros(3)) for a in empty.values())
    np.testing.assert_array_equal(metrics_from_sums(sums, 2)["rms_e"][0], math.sqrt(5.0))


def test_experiment_ok_plant_and_engine_and_their_old_names():
    """Experiment.ok is the one name of success (Experiment.success a deprecated alias);
    ``plant`` defaults to the engine, and KNOWN_ENGINES is a deprecated name of KNOWN_PLANTS."""
    import warnings

    from pinilc.sim.results import experiment as results
    from pinilc.sim.results import load as resultload

    exp = make_experiment()
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        assert exp.ok and (exp.plant, exp.engine) == ("compiled", "compiled")
    with pytest.warns(DeprecationWarning, match="Experiment.ok"):
        assert exp.success is True
    exp.status = "diverged"
    assert not exp.ok
    with pytest.warns(DeprecationWarning, match="Experiment.ok"):
        assert exp.success is False
    both = Experiment(scenario=exp.scenario, engine="pinocchio", plant="mujoco")
    assert (both.plant, both.engine) == ("mujoco", "pinocchio")
    for module in (results, resultload):
        with pytest.warns(DeprecationWarning, match="KNOWN_PLANTS"):
            assert module.KNOWN_ENGINES == results.KNOWN_PLANTS
    with pytest.raises(AttributeError):
        results.NO_SUCH_NAME  # noqa: B018
