"""Tests of pinilc.experiments.sweep: grid parsing, planning, the results table, resume,
worker deaths, diverged points, damaged files, guards, the Dask path (a real LocalCluster)
and the plots.

Every sweep here uses scenarios/sweep_small.toml (2 trials of 0.5 s at dt = 1 ms, ~0.06 s per
run), so each test takes a few seconds.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import textwrap
import time
import types
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
import pytest  # noqa: E402

from pinilc.errors import (  # noqa: E402
    InvalidParameterError,
    OutputError,
    ResourceLimitError,
    ResultFormatError,
    ScenarioError,
)
from pinilc.experiments import sweep  # noqa: E402
from pinilc.model.robots import available_robots  # noqa: E402
from pinilc.sim.results.experiment import METRIC_NAMES  # noqa: E402
from pinilc.sim.scenario import Scenario  # noqa: E402
from pinilc.sim.simulate import run_experiment  # noqa: E402

SMALL = Path(__file__).resolve().parents[1] / "scenarios" / "sweep_small.toml"

#: the sweep runs the same code as run_experiment on the same scenario: metrics agree exactly
#: up to float formatting (Parquet stores float64 losslessly)
METRIC_RTOL = 1e-12


@pytest.fixture(scope="module")
def small() -> Scenario:
    return Scenario.from_toml(SMALL)


#: exit code of a worker killed on purpose by :class:`Crashing`
CRASH_EXIT = 97


@dataclass(frozen=True)
class Crashing:
    """An ``experiment=`` for run_sweep that makes chosen points kill their worker
    (``os._exit``) on every attempt (``always``), on the first attempt only (``once``, noted by
    a file in ``marks``), or raise (``raises``); other points run normally. Picklable: the
    workers import this module."""

    always: tuple = ()
    once: tuple = ()
    raises: tuple = ()
    marks: str = ""

    def __call__(self, scenario):
        pid = sweep.point_id(scenario)
        if pid in self.always:
            os._exit(CRASH_EXIT)
        if pid in self.once:
            mark = Path(self.marks) / pid
            if not mark.exists():
                mark.touch()
                os._exit(CRASH_EXIT)
        if pid in self.raises:
            raise RuntimeError(f"test experiment: point {pid} raises")
        return run_experiment(scenario)


def _metrics_of(exp) -> dict:
    """{(iteration, column): value} of an Experiment, in the table's column names."""
    out = {}
    for tr in exp.trials:
        for m in METRIC_NAMES:
            for j in range(len(tr.max_abs_e)):
                out[(tr.iteration, f"{m}_{j + 1}")] = float(getattr(tr, m)[j])
    return out


def _check_against_direct(rows: list[dict], scenario: Scenario, pid: str) -> None:
    direct = _metrics_of(run_experiment(scenario))
    mine = [r for r in rows if r["point_id"] == pid]
    assert sorted(r["iteration"] for r in mine) == sorted({k[0] for k in direct}), \
        f"iterations of point {pid}"
    for r in mine:
        for col in sweep.metric_columns(scenario.n_joints):
            np.testing.assert_allclose(r[col], direct[(r["iteration"], col)], rtol=METRIC_RTOL,
                                       err_msg=f"{col} of point {pid} iteration "
                                               f"{r['iteration']}: sweep vs run_experiment")


def _assert_complete(rows: list[dict], points, iterations: int) -> None:
    """Every planned point present once per iteration, nothing else."""
    keys = [(r["point_id"], r["iteration"]) for r in rows]
    assert len(keys) == len(set(keys)), "a (point, iteration) row is duplicated"
    expected = {(p.point_id, i) for p in points for i in range(1, iterations + 1)}
    assert set(keys) == expected, "rows differ from the planned points x iterations"


# --------------------------------------------------------------------------- grid parsing
@pytest.mark.parametrize("text, key, values", [
    ("friction=0.10:0.25:7", "friction", [0.1, 0.125, 0.15, 0.175, 0.2, 0.225, 0.25]),
    ("thread_angle=5,10,15,20", "thread_angle", [5.0, 10.0, 15.0, 20.0]),
    ("friction=0.19", "friction", [0.19]),
    ("coordinate=direct,nut_position", "coordinate", ["direct", "nut_position"]),
    ("kp=[[5,5,5],[10,10,10]]", "kp", [[5.0, 5.0, 5.0], [10.0, 10.0, 10.0]]),
    ("kp=[5,5,5]", "kp", [[5.0, 5.0, 5.0]]),
    ("iterations=1:3:3", "iterations", [1, 2, 3]),
    ("screw.pitch=0.004,0.005", "pitch", [0.004, 0.005]),
    ("lambda_up=none,0.3", "lambda_up", [None, 0.3]),
], ids=["range", "list", "single", "strings", "vectors", "one-vector", "int-range", "table",
        "optional"])
def test_parse_grid_arg_forms(text, key, values):
    got_key, got = sweep.parse_grid_arg(text)
    assert got_key == key, f"key of {text!r}"
    assert got == values, f"values of {text!r}"
    assert all(type(a) is type(b) for a, b in zip(got, values, strict=True)), \
        f"value types of {text!r}"


@pytest.mark.parametrize("text, match", [
    ("frction=0.1,0.2", r"frction.*did you mean 'friction'"),
    ("friction=-0.1,0.2", r"grid 'friction=-0.1,0.2'.*`friction` = -0.1"),
    ("thread_angle=5,95", r"`thread_angle` = 95"),
    ("coordinate=direct,screw", r"`coordinate` = 'screw'.*did you mean 'screw_angle'"),
    ("friction=0.1:0.2:0", r"start:stop:count"),
    ("friction=0.1:x:3", r"start:stop:count"),
    ("iterations=1:2:3", r"all integers"),
    ("seed=1,2", r"give the seeds with `seeds`"),
    ("friction=0.1,0.1", r"listed twice"),
    ("kp=3", r"TOML array of arrays"),
    ("friction", r"key=value"),
], ids=["unknown-key", "negative", "out-of-range", "bad-choice", "zero-count", "bad-range",
        "int-range", "seed", "duplicate", "vector", "no-equals"])
def test_parse_grid_arg_rejects(text, match):
    with pytest.raises(ScenarioError, match=match):
        sweep.parse_grid_arg(text)


# --------------------------------------------------------------------------- planning
def test_plan_order_ids_and_seeds(small):
    points = sweep.plan_sweep(small, {"friction": [0.1, 0.2], "thread_angle": [5.0, 15.0]}, 3)
    assert len(points) == 12, "2 x 2 grid x 3 seeds"
    assert [(p.values["friction"], p.values["thread_angle"], p.seed) for p in points[:4]] == \
        [(0.1, 5.0, 0), (0.1, 5.0, 1), (0.1, 5.0, 2), (0.1, 15.0, 0)], "plan order"
    assert points[5].scenario == small.replace(friction=0.1, thread_angle=15.0, seed=2), \
        "scenario of a point"
    assert len({p.point_id for p in points}) == 12, "point ids are distinct"
    again = sweep.plan_sweep(small, {"friction": [0.1, 0.2], "thread_angle": [5.0, 15.0]}, 3)
    assert [p.point_id for p in again] == [p.point_id for p in points], "ids are stable"
    seeded = sweep.plan_sweep(small, {}, [7, 3])
    assert [p.seed for p in seeded] == [7, 3], "explicit seeds"


@pytest.mark.parametrize("grid, seeds, exc, match", [
    ({"frction": [0.1]}, 1, ScenarioError, r"did you mean 'friction'"),
    ({"friction": [0.1, -1.0]}, 1, ScenarioError, r"`friction` = -1.0"),
    ({"dt": [1e-3, 0.2]}, 1, ScenarioError, r"grid point dt=0.2, seed=0.*`dt` = 0.2"),
    ({"friction": []}, 1, ScenarioError, r"non-empty list"),
    ({}, 0, InvalidParameterError, r"`seeds` = 0"),
    ({}, [1, 1], InvalidParameterError, r"listed twice"),
    ({}, [-1], InvalidParameterError, r"integers >= 0"),
], ids=["unknown-key", "bad-value", "cross-key", "empty", "zero-seeds", "dup-seeds",
        "negative-seed"])
def test_bad_grid_rejected_before_running(small, tmp_path, grid, seeds, exc, match):
    out = tmp_path / "sweep"
    with pytest.raises(exc, match=match):
        sweep.run_sweep(small, grid, seeds, out, quiet=True)
    assert not out.exists(), "nothing may be written (or run) for a rejected sweep"


# --------------------------------------------------------------------------- the table
def test_table_layout_counts_and_metrics(small, tmp_path, capsys):
    grid = {"friction": [0.1, 0.2], "kp": [[10.0, 10.0, 10.0], [5.0, 5.0, 5.0]]}
    out = tmp_path / "sweep"
    res = sweep.run_sweep(small, grid, 2, out, workers=1, quiet=False)
    assert capsys.readouterr().err == "", "no progress bar when stderr is not a terminal"
    points = sweep.plan_sweep(small, grid, 2)
    rows = res.to_rows()
    assert res.table.column_names[:4] == ["point_id", "friction", "kp", "seed"], "column order"
    assert set(sweep.METRIC_COLUMNS) <= set(res.table.column_names), "metric columns"
    _assert_complete(rows, points, small.iterations)
    assert res.counts == {"ok": 8, "diverged": 0, "failed": 0}, "counts"
    assert (res.points, res.ran, res.resumed) == (8, 8, 0), "points run"
    assert all(r["status"] == "ok" and r["point_status"] == "ok" and r["attempts"] == 1
               for r in rows), "statuses and attempts"
    for p in points:
        mine = [r for r in rows if r["point_id"] == p.point_id]
        assert all(r["friction"] == p.values["friction"] and r["kp"] == p.values["kp"]
                   and r["seed"] == p.seed for r in mine), f"swept values of {p.point_id}"
    _check_against_direct(rows, points[5].scenario, points[5].point_id)
    # the files
    on_disk = pq.read_table(out / "results.parquet")
    assert on_disk.equals(res.table), "results.parquet = the returned table"
    assert sorted(f.stem for f in (out / "points").glob("*.parquet")) == \
        sorted(p.point_id for p in points), "one point file per point"
    info = json.loads((out / "sweep.json").read_text())
    assert info["grid"] == grid and info["seeds"] == [0, 1], "grid and seeds in sweep.json"
    assert info["counts"] == res.counts and info["rows"] == 16, "counts in sweep.json"
    assert Scenario.from_dict(info["base"]) == small, "base scenario in sweep.json"
    meta = pq.read_schema(out / "points" / f"{points[0].point_id}.parquet").metadata
    assert Scenario.from_dict(json.loads(meta[b"pinilc.sim.scenario"])) == points[0].scenario, \
        "a point file carries its scenario"
    loaded = sweep.SweepResult.load(out)
    assert loaded.table.equals(res.table) and loaded.counts == res.counts, "SweepResult.load"


@pytest.mark.skipif(not available_robots().get("ur5"), reason="example-robot-data missing")
def test_a_sweep_on_the_ur5_writes_its_six_joints(tmp_path):
    base = Scenario.paper().replace(robot="ur5", iterations=2, duration=0.2, dt=2e-3,
                                    output_rate=100.0)
    grid = {"plant_mass_scale": [0.8, 1.2]}
    res = sweep.run_sweep(base, grid, 1, tmp_path / "sweep", workers=1, quiet=True)
    assert res.counts == {"ok": 2, "diverged": 0, "failed": 0}, res.to_rows()[0]["message"]
    cols = res.table.column_names
    assert set(sweep.metric_columns(6)) <= set(cols), f"six joints' columns: {cols}"
    assert "max_abs_e_7" not in cols
    points = sweep.plan_sweep(base, grid, 1)
    _check_against_direct(res.to_rows(), points[1].scenario, points[1].point_id)
    again = sweep.SweepResult.load(tmp_path / "sweep")
    assert again.table.equals(res.table), "SweepResult.load of a 6-joint sweep"
    with pytest.raises(InvalidParameterError, match="`joint` = 7.*<= 6"):
        sweep.plot_sweep(tmp_path / "sweep", joint=7)


#: the explicit scheme with the PD law in nut coordinates is stable at dt = 1 ms with Kd = 10
#: and blows up within a few steps with Kd = 1e9 (pole ~ -Kd/M far outside |1 + h p| < 1)
EXPLICIT_PD = {"scheme": "explicit", "coordinate": "direct", "controller": "pd"}


def test_diverged_point_is_a_row(small, tmp_path):
    base = small.replace(**EXPLICIT_PD)
    grid = {"kd": [[10.0, 10.0, 10.0], [1e9, 1e9, 1e9]]}
    res = sweep.run_sweep(base, grid, 1, tmp_path / "sweep", quiet=True)
    assert res.counts == {"ok": 1, "diverged": 1, "failed": 0}, "counts with a diverged point"
    bad = [r for r in res.to_rows() if r["kd"] == [1e9, 1e9, 1e9]]
    assert [r["status"] for r in bad] == ["diverged"], "the diverged trial is one row"
    assert bad[0]["point_status"] == "diverged" and bad[0]["iteration"] == 1, "its status"
    assert "left the bounds" in bad[0]["message"], "its message says why"
    good = [r for r in res.to_rows() if r["kd"] == [10.0, 10.0, 10.0]]
    assert [r["status"] for r in good] == ["ok", "ok"], "the other point runs normally"
    again = sweep.run_sweep(base, grid, 1, tmp_path / "sweep", quiet=True)
    assert again.ran == 0, "a diverged point is finished: not rerun"


# --------------------------------------------------------------------------- reliability
_KILL_SCRIPT = """
import sys
from pathlib import Path
from pinilc.sim.scenario import Scenario
from pinilc.experiments.sweep import run_sweep

if __name__ == "__main__":
    base = Scenario.from_toml(sys.argv[1]).replace(duration=1.0)
    run_sweep(base, {{"friction": {fr}}}, {seeds}, Path(sys.argv[2]), workers=1, quiet=True)
"""


def test_resume_after_kill_loses_and_duplicates_nothing(small, tmp_path):
    fr, seeds = [0.1, 0.15, 0.2, 0.25], 4
    out = tmp_path / "sweep"
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(_KILL_SCRIPT.format(fr=fr, seeds=seeds)))
    proc = subprocess.Popen([sys.executable, str(script), str(SMALL), str(out)],
                            start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60.0
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            done = list((out / "points").glob("*.parquet")) if (out / "points").is_dir() else []
            if len(done) >= 3:
                break
            time.sleep(0.01)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the driver, its pool and its forkserver
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, \
        f"the sweep was not killed midway: {proc.stderr.read().decode()[-2000:]}"
    before = {f.name: (f.stat().st_mtime_ns, f.read_bytes())
              for f in (out / "points").glob("*.parquet")}
    assert 3 <= len(before) < 16, f"killed after {len(before)} of 16 points"
    assert not (out / "results.parquet").exists(), "an interrupted sweep is not combined"

    base = small.replace(duration=1.0)
    res = sweep.run_sweep(base, {"friction": fr}, seeds, out, workers=1, quiet=True)
    assert res.resumed == len(before) and res.ran == 16 - len(before), "resumed points skipped"
    for name, (mtime, data) in before.items():
        f = out / "points" / name
        assert f.stat().st_mtime_ns == mtime and f.read_bytes() == data, \
            f"finished point file {name} was rewritten on resume"
    points = sweep.plan_sweep(base, {"friction": fr}, seeds)
    rows = res.to_rows()
    _assert_complete(rows, points, base.iterations)
    assert res.counts == {"ok": 16, "diverged": 0, "failed": 0}, "counts after resume"
    _check_against_direct(rows, points[0].scenario, points[0].point_id)


def test_worker_death_retried_or_failed(small, tmp_path):
    grid = {"friction": [0.1, 0.15, 0.2, 0.25]}
    points = sweep.plan_sweep(small, grid, 1)
    always, once = points[0].point_id, points[1].point_id
    crashing = Crashing(always=(always,), once=(once,), marks=str(tmp_path))
    out = tmp_path / "sweep"
    res = sweep.run_sweep(small, grid, 1, out, workers=2, retries=1, quiet=True,
                          experiment=crashing)
    rows = res.to_rows()
    assert res.counts == {"ok": 3, "diverged": 0, "failed": 1}, "counts with worker deaths"
    dead = [r for r in rows if r["point_id"] == always]
    assert len(dead) == 1 and dead[0]["status"] == "failed" and dead[0]["iteration"] is None, \
        "a point that always kills its worker is one failed row"
    assert "worker process died 2 time(s)" in dead[0]["message"], "the failure reason"
    retried = [r for r in rows if r["point_id"] == once]
    assert [r["status"] for r in retried] == ["ok", "ok"], "a point that crashed once is retried"
    # 2 attempts, or 3 when its first attempt was lost with the neighbour's worker before it
    # ran (then its own crash comes on the second)
    assert retried[0]["attempts"] in (2, 3), "the retried point took 2 attempts"
    assert (tmp_path / once).exists(), "the point crashed once"
    for p in points[1:]:
        _check_against_direct(rows, p.scenario, p.point_id)

    # with retries = 0 the crashing point fails after its first death
    res0 = sweep.run_sweep(small, grid, 1, tmp_path / "sweep0", workers=2, retries=0,
                           quiet=True, experiment=Crashing(always=(always,)))
    assert res0.counts["failed"] == 1 and res0.counts["ok"] == 3, "retries = 0"

    # a rerun retries the failed point only
    again = sweep.run_sweep(small, grid, 1, out, workers=2, quiet=True)
    assert again.ran == 1 and again.counts == {"ok": 4, "diverged": 0, "failed": 0}, \
        "the rerun runs the failed point again"
    _check_against_direct(again.to_rows(), points[0].scenario, always)


def test_exception_in_a_point_is_a_failed_row(small, tmp_path):
    grid = {"friction": [0.1, 0.2]}
    points = sweep.plan_sweep(small, grid, 1)
    res = sweep.run_sweep(small, grid, 1, tmp_path / "sweep", quiet=True, retries=3,
                          experiment=Crashing(raises=(points[0].point_id,)))
    assert res.counts == {"ok": 1, "diverged": 0, "failed": 1}, "counts with an exception"
    bad = [r for r in res.to_rows() if r["point_id"] == points[0].point_id]
    assert len(bad) == 1 and bad[0]["status"] == "failed", "one failed row"
    assert bad[0]["message"].startswith("RuntimeError: test experiment"), \
        "the exception is recorded"
    assert bad[0]["attempts"] == 1, "an exception is deterministic: not retried"


def test_point_file_without_its_rows_is_run_again(small, tmp_path):
    grid = {"friction": [0.1, 0.2]}
    out = tmp_path / "sweep"
    sweep.run_sweep(small, grid, 2, out, quiet=True)
    points = sweep.plan_sweep(small, grid, 2)
    path = out / "points" / f"{points[1].point_id}.parquet"
    table = pq.read_table(path)
    assert table.schema.metadata[b"pinilc.point_status"] == b"ok"
    pq.write_table(table.slice(0, 0), path)  # "ok" metadata, 0 rows
    other = out / "points" / f"{points[2].point_id}.parquet"
    pq.write_table(pq.read_table(other).slice(0, 1), other)  # 1 of 2 rows
    res = sweep.run_sweep(small, grid, 2, out, quiet=True)
    assert (res.ran, res.resumed) == (2, 2), "the short point files are run again"
    _assert_complete(res.to_rows(), points, small.iterations)
    assert res.counts == {"ok": 4, "diverged": 0, "failed": 0}


def _damage_info(out, change):
    info = json.loads((out / "sweep.json").read_text())
    (out / "sweep.json").write_text(json.dumps(change(info)))


@pytest.mark.parametrize("damage, match", [
    (lambda out: (out / "sweep.json").write_text("[1, 2]"), r"holds a JSON list"),
    (lambda out: (out / "sweep.json").write_text("{"), r"sweep\.json cannot be read"),
    (lambda out: _damage_info(out, lambda i: {k: v for k, v in i.items() if k != "counts"}),
     r"lacks the key 'counts'"),
    (lambda out: _damage_info(out, lambda i: dict(i, rows=3)),
     r"results\.parquet has 8 rows, sweep\.json says 3"),
    (lambda out: _damage_info(out, lambda i: dict(i, counts={"ok": 3, "diverged": 0,
                                                             "failed": 0})),
     r"counts .* summing to points = 4"),
    (lambda out: (out / "results.parquet").write_bytes(b"PAR1 not really"),
     r"results\.parquet cannot be read"),
    (lambda out: pq.write_table(pq.read_table(out / "results.parquet").slice(0, 6),
                                out / "results.parquet"), r"has 6 rows, sweep\.json says 8"),
], ids=["list", "not-json", "no-counts", "rows", "counts", "not-parquet", "cut-table"])
def test_damaged_sweep_is_a_result_format_error(small, tmp_path, damage, match):
    out = tmp_path / "sweep"
    sweep.run_sweep(small, {"friction": [0.1, 0.2]}, 2, out, quiet=True)
    damage(out)
    with pytest.raises(ResultFormatError, match=match):
        sweep.SweepResult.load(out)


def test_foreign_directory_refused_before_running(small, tmp_path):
    out = tmp_path / "theirs"
    (out / "points").mkdir(parents=True)
    (out / "results.parquet").write_bytes(b"someone's table")
    (out / "points" / "mine.csv").write_text("1,2\n")
    with pytest.raises(OutputError, match=r"holds files a pinilc sweep did not write "
                                          r"\(points/mine\.csv, results\.parquet\)"):
        sweep.run_sweep(small, {"friction": [0.1]}, 1, out, quiet=True)
    assert (out / "results.parquet").read_bytes() == b"someone's table", "a file was changed"
    assert sorted(p.name for p in (out / "points").iterdir()) == ["mine.csv"], "a point ran"
    res = sweep.run_sweep(small, {"friction": [0.1]}, 1, out, quiet=True, overwrite=True)
    assert res.counts["ok"] == 1 and (out / "points" / "mine.csv").is_file()
    again = sweep.run_sweep(small, {"friction": [0.1]}, 1, out, quiet=True, overwrite=True)
    assert again.ran == 0, "a sweep's own directory resumes"


@pytest.mark.parametrize("call, match", [
    (lambda s, out: sweep.run_sweep(s, {}, 100_000_000, out, quiet=True),
     r"seeds = 100000000: estimated size 100000000 points exceeds the limit 100000 points"),
    (lambda s, out: sweep.parse_grid_arg("friction=0.1:0.2:100000000"),
     r"grid 'friction=0.1:0.2:100000000': estimated size 100000000 points exceeds"),
    (lambda s, out: sweep.run_sweep(s, {"friction": [0.1, 0.2], "thread_angle": [5.0, 10.0]},
                                    [int(x) for x in range(30_000)], out, quiet=True),
     r"sweep \(2 friction x 2 thread_angle x 30000 seeds\): estimated size 120000 points"),
    (lambda s, out: sweep.run_sweep(s, {"dt": [1e-3, 1e-9]}, 1, out, quiet=True, workers=2),
     r"sweep point dt=1e-09: estimated memory 2 at once x .* GiB .*exceeds the limit"),
], ids=["seeds", "grid-range", "product", "memory"])
def test_sweeps_that_cannot_fit_are_refused_at_once(small, tmp_path, call, match):
    out = tmp_path / "sweep"
    t0 = time.perf_counter()
    with pytest.raises(ResourceLimitError, match=match):
        call(small, out)
    assert time.perf_counter() - t0 < 10.0, "the refusal took too long"
    assert not out.exists(), "nothing may be written"


def test_unreachable_scheduler_leaves_no_directory(small, tmp_path, monkeypatch):
    class Refusing:
        def __init__(self, *args, **kwargs):
            raise OSError("connection refused")

    monkeypatch.setattr(sweep.run, "_distributed", lambda: types.SimpleNamespace(
        Client=Refusing, as_completed=None, wait=None))
    out = tmp_path / "sweep"
    with pytest.raises(InvalidParameterError, match=r"`scheduler` = 'tcp://127\.0\.0\.1:9'"):
        sweep.run_sweep(small, {"friction": [0.1]}, 1, out, scheduler="tcp://127.0.0.1:9",
                        quiet=True)
    assert not out.exists(), "the failed sweep left a directory"


# --------------------------------------------------------------------------- Dask
@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    import dask

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                           dashboard_address=None,
                                           silence_logs=logging.CRITICAL)
    yield cluster
    cluster.close()


def test_dask_local_cluster(small, tmp_path, dask_cluster):
    grid = {"friction": [0.1, 0.2], "thread_angle": [5.0, 15.0]}
    address = dask_cluster.scheduler_address
    res = sweep.run_sweep(small, grid, 2, tmp_path / "dask", scheduler=address, quiet=True)
    points = sweep.plan_sweep(small, grid, 2)
    rows = res.to_rows()
    _assert_complete(rows, points, small.iterations)
    assert res.counts == {"ok": 8, "diverged": 0, "failed": 0}, "counts on Dask"
    local = sweep.run_sweep(small, grid, 2, tmp_path / "local", workers=2, quiet=True)
    for col in sweep.METRIC_COLUMNS:
        np.testing.assert_allclose(res.table[col].to_numpy(), local.table[col].to_numpy(),
                                   rtol=METRIC_RTOL, err_msg=f"{col}: Dask vs local pool")
    info = json.loads((tmp_path / "dask" / "sweep.json").read_text())
    assert info["scheduler"] == address, "scheduler in sweep.json"
    # a connected Client works too, and is left open for its owner
    from distributed import Client

    with Client(address) as client:
        grid2 = dict(grid, friction=[0.1, 0.2, 0.3])
        more = sweep.run_sweep(small, grid2, 2, tmp_path / "dask", scheduler=client, quiet=True)
        assert (more.ran, more.resumed) == (4, 8), "resumes the points already on disk"
        assert client.status == "running", "the caller's client is not closed"


def test_dask_worker_death(small, tmp_path, dask_cluster):
    grid = {"friction": [0.11, 0.12, 0.13]}
    points = sweep.plan_sweep(small, grid, 1)
    crashing = Crashing(always=(points[0].point_id,), once=(points[1].point_id,),
                        marks=str(tmp_path))
    res = sweep.run_sweep(small, grid, 1, tmp_path / "dask",
                          scheduler=dask_cluster.scheduler_address, quiet=True, retries=1,
                          experiment=crashing)
    by_id = {r["point_id"]: r for r in res.to_rows() if r["iteration"] in (None, 1)}
    assert by_id[points[0].point_id]["status"] == "failed", "always-crashing point failed"
    msg = by_id[points[0].point_id]["message"]
    assert "KilledWorker" in msg and "2 time(s) while running alone" in msg, "failure reason"
    assert by_id[points[1].point_id]["status"] == "ok", "crashed once, retried"
    assert by_id[points[1].point_id]["attempts"] == 2, "2 attempts"
    _check_against_direct(res.to_rows(), points[2].scenario, points[2].point_id)


# --------------------------------------------------------------------------- plots
def test_plot_sweep(small, tmp_path, monkeypatch):
    from pinilc.output import plots

    drawn = {}  # file stem -> figure, to read the axis labels back
    save = plots.save_figure

    def recording_save(fig, stem, *args, **kwargs):
        drawn[Path(stem).name] = fig
        return save(fig, stem, *args, **kwargs)

    monkeypatch.setattr(plots, "save_figure", recording_save)
    base = small.replace(**EXPLICIT_PD)
    grid = {"friction": [0.1, 0.2], "kd": [[10.0, 10.0, 10.0], [1e9, 1e9, 1e9]]}
    out = tmp_path / "sweep"
    sweep.run_sweep(base, grid, 2, out, quiet=True)
    files = sweep.plot_sweep(out, metric="rms_e", joint=2)
    heat = drawn["sweep_heatmap_rms_e_j2"].axes[0]
    assert (heat.get_xlabel(), heat.get_ylabel()) == ("friction [-]", "kd [-]"), \
        "heat-map axes are the swept keys with their units (sweep_axis_label)"
    names = sorted(f.name for f in files)
    assert names == ["sweep_convergence_rms_e_j2.png", "sweep_convergence_rms_e_j2.svg",
                     "sweep_heatmap_rms_e_j2.png", "sweep_heatmap_rms_e_j2.svg"], "files"
    assert all(f.stat().st_size > 1000 for f in files), "non-empty figures"
    one = tmp_path / "one"
    sweep.run_sweep(small, {"friction": [0.1, 0.2]}, 2, one, quiet=True)
    assert len(sweep.plot_sweep(one)) == 4, "one swept key: a curve and the bands"
    assert drawn["sweep_heatmap_max_abs_e_j1"].axes[0].get_xlabel() == "friction [-]", \
        "the curve's x axis is the swept key with its unit"
    with pytest.raises(InvalidParameterError, match="`metric` = 'max_e'"):
        sweep.plot_sweep(out, metric="max_e")
    with pytest.raises(InvalidParameterError, match="`joint` = 4"):
        sweep.plot_sweep(out, joint=4)
