"""A killed sweep leaves no process behind; interrupts end with a message, not a traceback.

Each test starts a real ``pinilc sweep`` (scenarios/sweep_small.toml, 2 workers, more points
than it can finish) in its own session, waits until it has finished a point, signals the
driver only (not its process group), and then watches every process that descended from it
(the forkserver, the workers, the resource tracker) until all have exited. Linux only: the
process tree is read from /proc.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")

SMALL = Path(__file__).resolve().parents[1] / "scenarios" / "sweep_small.toml"
#: [s] allowed for the orphans to exit after the driver is gone
ORPHAN_TIMEOUT = 10.0
#: [s] allowed for the sweep to start and finish its first point
START_TIMEOUT = 120.0


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of a process, or None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[1].split()
    return fields[0], int(fields[1])


def _descendants(root: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            st = _stat(int(name))
            if st is not None:
                children.setdefault(st[1], []).append(int(name))
    found, todo = set(), [root]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def _alive(pid: int) -> bool:
    st = _stat(pid)
    return st is not None and st[0] not in ("Z", "X")


def _start_sweep(out: Path) -> tuple[subprocess.Popen, set[int]]:
    """A running sweep with its pool up and a finished point; (driver, its descendants)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "pinilc.cli", "sweep", str(SMALL), "--grid",
         "friction=0.10:0.25:50", "--seeds", "4", "--workers", "2", "--out", str(out),
         "--quiet"],
        start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + START_TIMEOUT
    while time.monotonic() < deadline and proc.poll() is None:
        kids = _descendants(proc.pid)
        done = list((out / "points").glob("*.parquet")) if (out / "points").is_dir() else []
        if done and len(kids) >= 3:  # forkserver + 2 workers (+ the resource tracker)
            return proc, kids
        time.sleep(0.05)
    _kill_all(proc, _descendants(proc.pid))
    pytest.fail(f"the sweep did not get going: {proc.stderr.read()[-2000:]}")


def _kill_all(proc, pids) -> None:
    for pid in pids | {proc.pid}:
        if _alive(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    proc.wait(timeout=30)


def _wait_gone(pids: set[int]) -> tuple[float, set[int]]:
    """Seconds until every pid exited (or the timeout), and the ones still running."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < ORPHAN_TIMEOUT:
        left = {p for p in pids if _alive(p)}
        if not left:
            return time.monotonic() - t0, set()
        time.sleep(0.05)
    return time.monotonic() - t0, {p for p in pids if _alive(p)}


@pytest.mark.parametrize("sig, group", [(signal.SIGKILL, False), (signal.SIGTERM, False),
                                        (signal.SIGINT, False), (signal.SIGINT, True)],
                         ids=["SIGKILL", "SIGTERM", "SIGINT", "Ctrl-C"])
def test_signalled_sweep_leaves_no_process(tmp_path, sig, group):
    """``group``: the signal goes to the whole process group, as Ctrl-C in a terminal does
    (the workers get it too, and ignore it)."""
    out = tmp_path / "sweep"
    proc, kids = _start_sweep(out)
    left_names = []
    try:
        if group:
            os.killpg(proc.pid, sig)
        else:
            os.kill(proc.pid, sig)
        proc.wait(timeout=60)
        seconds, left = _wait_gone(kids)
        for pid in left:
            try:
                left_names.append(Path(f"/proc/{pid}/cmdline").read_text().replace("\0", " ")[:80])
            except OSError:
                pass
    finally:
        _kill_all(proc, kids)
    err = proc.stderr.read()
    assert not left, (f"{len(left)} of {len(kids)} descendants still run "
                      f"{ORPHAN_TIMEOUT:g} s after {sig.name} of the driver: "
                      + "; ".join(left_names))
    print(f"{sig.name}: {len(kids)} descendants gone {seconds:.2f} s after the driver")
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
        return
    expected = {signal.SIGTERM: (143, "terminated"), signal.SIGINT: (130, "interrupted")}[sig]
    assert proc.returncode == expected[0], f"exit status after {sig.name}: {err[-2000:]}"
    assert f"pinilc sweep: {expected[1]}; the points finished so far are kept in" in err, err
    assert "Traceback" not in err, f"a traceback after {sig.name}:\n{err[-3000:]}"
    # and the interrupted sweep resumes where it stopped: its finished points are intact
    finished = list((out / "points").glob("*.parquet"))
    assert finished and not (out / "sweep.json").exists(), "an interrupted sweep is not finished"


# --------------------------------------------------------------------------- the estimates
TINY = dict(iterations=2, duration=0.05, dt=1e-3, output_rate=100.0)


@pytest.mark.parametrize("controller", ["adaptive_ilc", "pd"])
def test_memory_estimate_is_the_recorded_arrays(controller):
    """The stored-trial estimate is exactly the bytes of the arrays a real run keeps."""
    from pinilc.sim import budget
    from pinilc.sim.results.experiment import ARRAY_FIELDS, METRIC_NAMES
    from pinilc.sim.scenario import Scenario
    from pinilc.sim.simulate import run_experiment

    sc = Scenario.paper().replace(controller=controller, **TINY)
    exp = run_experiment(sc)
    held = sum(getattr(tr, name).nbytes for tr in exp.trials for name in ARRAY_FIELDS
               + METRIC_NAMES if getattr(tr, name) is not None)
    est = budget.estimate(sc)
    assert exp.ok and est.stored_bytes == held, \
        f"{controller}: estimated {est.stored_bytes} B of trials, the run holds {held} B"


def test_limits_come_from_the_environment(monkeypatch):
    from pinilc.errors import InvalidParameterError, ResourceLimitError
    from pinilc.sim import budget
    from pinilc.sim.scenario import Scenario

    sc = Scenario.paper()
    monkeypatch.setenv(budget.MEMORY_LIMIT_ENV, "1M")
    with pytest.raises(ResourceLimitError, match=r"exceeds the limit 1 MiB \(set by "
                                                 r"\$PINILC_MEMORY_LIMIT\)"):
        budget.check(sc)
    monkeypatch.setenv(budget.MEMORY_LIMIT_ENV, "lots")
    with pytest.raises(InvalidParameterError, match="PINILC_MEMORY_LIMIT"):
        budget.check(sc)
    monkeypatch.delenv(budget.MEMORY_LIMIT_ENV)
    monkeypatch.setenv(budget.TIME_LIMIT_ENV, "1e-6")
    with pytest.raises(ResourceLimitError, match=r"run time .* exceeds the limit"):
        budget.check(sc)
    assert budget.check(sc, allow_long=True).steps == 5 * 80000, "allow_long lifts it"
    monkeypatch.setenv(budget.MAX_SWEEP_POINTS_ENV, "3")
    with pytest.raises(ResourceLimitError, match=r"4 points exceeds the limit 3 points"):
        budget.check_sweep_size("sweep", 4)


def test_seed_fits_a_toml_integer():
    from pinilc.errors import ScenarioError
    from pinilc.sim.scenario import SEED_MAX, Scenario

    big = Scenario.paper().replace(seed=SEED_MAX)
    assert Scenario.from_toml_string(big.to_toml()).seed == SEED_MAX, "round trip of the largest"
    with pytest.raises(ScenarioError, match=r"override 'seed=18446744073709551617'.*`seed` = "
                                            r"18446744073709551617 .*0\.\.9223372036854775807"):
        Scenario.paper().with_overrides(["seed=18446744073709551617"])


_WORKER = """
import ctypes, signal, sys, time
from pinilc.experiments.sweep.worker import _worker_init
_worker_init(int(sys.argv[1]))
sig = ctypes.c_int(0)
ctypes.CDLL(None).prctl(2, ctypes.byref(sig), 0, 0, 0)  # PR_GET_PDEATHSIG
print(signal.getsignal(signal.SIGINT) is signal.SIG_IGN, sig.value, flush=True)
time.sleep(60)
"""


def test_worker_initializer_ties_the_worker_to_its_driver():
    """The initializer: SIGINT ignored, PDEATHSIG = SIGKILL, and an exit (status
    DRIVER_GONE_EXIT) once the watched driver is gone -- here a process that is not the
    worker's parent, so that only the watch thread can notice."""
    from pinilc.experiments.sweep import DRIVER_GONE_EXIT

    driver = subprocess.Popen(["sleep", "60"])
    worker = subprocess.Popen([sys.executable, "-c", _WORKER, str(driver.pid)],
                              stdout=subprocess.PIPE, text=True)
    try:
        line = worker.stdout.readline().split()
        assert line == ["True", str(int(signal.SIGKILL))], f"SIGINT ignored, PDEATHSIG: {line}"
        driver.kill()
        driver.wait()
        t0 = time.monotonic()
        code = worker.wait(timeout=ORPHAN_TIMEOUT)
        assert code == DRIVER_GONE_EXIT, f"worker exit status {code}"
        print(f"worker exited {time.monotonic() - t0:.3f} s after its driver")
    finally:
        for p in (driver, worker):
            if p.poll() is None:
                p.kill()
                p.wait()
