"""Processes and the environment: a study's or a sweep's workers end with their driver and never
keep its output directory locked; an interrupted study's own partial output does not block its
rerun; an unusable cache or trajectory is refused before any work (exit 2).

The process tests start a real ``pinilc`` command in a process group of its own, signal the
driver only (not its group), and watch every process that descended from it until all have
exited. Linux only where the process tree is read from /proc.
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "scenarios" / "sweep_small.toml"
#: [s] allowed for the orphans to exit after the driver is gone
ORPHAN_TIMEOUT = 10.0
#: [s] allowed for a command to start its workers (an engine build on a fresh machine included)
START_TIMEOUT = 240.0
#: the study of these tests: the quickest with a process pool (20 experiments in quick mode)
STUDY = ["study", "mismatch", "--quick"]


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of a process, or None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[1].split()
    return fields[0], int(fields[1])


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_text().replace("\0", " ")
    except OSError:
        return ""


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


def _pool_services(root: int, pids: set[int]) -> set[int]:
    """The children of ``root`` that multiprocessing runs for itself (the forkserver, the
    resource tracker), not pool workers."""
    return {p for p in pids if (_stat(p) or ("", 0))[1] == root
            and "multiprocessing" in _cmdline(p)}


def _alive(pid: int) -> bool:
    st = _stat(pid)
    return st is not None and st[0] not in ("Z", "X")


def _pinilc(*argv, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pinilc", *map(str, argv)],
                            start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, **kwargs)


def _wait_for(proc, ready, what: str) -> set[int]:
    """Poll the descendants of ``proc`` until ``ready(descendants)``; return them."""
    deadline = time.monotonic() + START_TIMEOUT
    while time.monotonic() < deadline and proc.poll() is None:
        kids = _descendants(proc.pid)
        if ready(kids):
            return kids
        time.sleep(0.02)
    _kill_all(proc, _descendants(proc.pid))
    pytest.fail(f"{what} did not happen: {proc.stderr.read()[-2000:]}")


def _start_study(out: Path) -> tuple[subprocess.Popen, set[int]]:
    """A running study with at least two pool workers; (driver, its descendants)."""
    proc = _pinilc(*STUDY, "--out", out)
    kids = _wait_for(proc, lambda k: len(k - _pool_services(proc.pid, k)) >= 2,
                     "the study's pool starting two workers")
    return proc, kids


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


def _signal_and_watch(proc, kids: set[int], sig) -> tuple[int, str, float, set[int]]:
    """Send ``sig`` to the driver; (its exit status, its stderr, seconds until every descendant
    known before the signal was gone, those still running)."""
    try:
        kids = kids | _descendants(proc.pid)
        os.kill(proc.pid, sig)
        code = proc.wait(timeout=120)
        seconds, left = _wait_gone(kids)
        names = [f"{p}: {_cmdline(p)[:100]}" for p in left]
    finally:
        _kill_all(proc, kids)
    assert not left, (f"{len(left)} of {len(kids)} descendants still run {ORPHAN_TIMEOUT:g} s "
                      f"after {sig.name} of the driver: " + "; ".join(names))
    return code, proc.stderr.read(), seconds, left


def _lock_is_free(d: Path) -> bool:
    """Whether another process could take the output lock of ``d`` now (it is not held)."""
    if not d.exists():
        return True
    fd = os.open(d, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    finally:
        os.close(fd)
    return True


# --------------------------------------------------------------------------- studies
@needs_proc
def test_terminated_study_leaves_no_worker_and_its_rerun_is_accepted(tmp_path):
    """SIGTERM to ``pinilc study``: exit 143 from the command's own handling (not the last-resort
    exit after its grace period), no worker left a few seconds later, the output directory
    unlocked, and an immediate rerun into it with --overwrite runs to the end."""
    out = tmp_path / "D"
    proc, kids = _start_study(out)
    code, err, seconds, _ = _signal_and_watch(proc, kids, signal.SIGTERM)
    assert code == 143, f"exit status after SIGTERM: {code}: {err[-2000:]}"
    assert "pinilc study: terminated" in err and "Traceback" not in err, err[-3000:]
    assert "terminated (SIGTERM)" not in err, f"the pool did not stop within the grace: {err}"
    print(f"SIGTERM: {len(kids)} descendants gone {seconds:.2f} s after the driver")
    assert _lock_is_free(out), "the output directory is still locked"
    rerun = subprocess.run([sys.executable, "-m", "pinilc", *STUDY, "--out", str(out),
                            "--overwrite"], capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    assert (out / "report.md").is_file() and (out / "measurements.json").is_file()
    assert not (out / ".pinilc-study-started.json").exists(), "a finished study keeps no marker"


@needs_proc
def test_killed_study_leaves_no_worker_and_no_lock(tmp_path):
    """SIGKILL to the driver (no handler runs): its workers die with it (PDEATHSIG, the driver
    watch), the kernel frees the directory's lock, and the study's own partial output there (an
    empty figures/ and the start marker) does not block a rerun."""
    from pinilc.experiments.studies import check_study_dir
    from pinilc.files import output_lock

    out = tmp_path / "D"
    proc, kids = _start_study(out)
    code, _, seconds, _ = _signal_and_watch(proc, kids, signal.SIGKILL)
    assert code == -signal.SIGKILL
    print(f"SIGKILL: {len(kids)} descendants gone {seconds:.2f} s after the driver")
    assert _lock_is_free(out), "a worker outlived the driver and keeps the directory locked"
    assert check_study_dir(out, "mismatch") == out, "the study's own partial output refused"
    with output_lock(out, name="--out"):
        pass


@needs_proc
def test_interrupted_study_leaves_nothing_in_the_way_of_its_rerun(tmp_path):
    """SIGINT (Ctrl-C) to ``pinilc study``: exit 130 with a message, no worker left, and neither
    an empty figures/ nor anything else the run left refuses the same command again (without
    --overwrite)."""
    from pinilc.experiments.studies import check_study_dir

    out = tmp_path / "D"
    proc, kids = _start_study(out)
    code, err, _, _ = _signal_and_watch(proc, kids, signal.SIGINT)
    assert code == 130, f"exit status after SIGINT: {code}: {err[-2000:]}"
    assert "pinilc study: interrupted" in err and "Traceback" not in err, err[-3000:]
    assert not (out / "figures").exists() or any((out / "figures").iterdir()), \
        "an empty figures/ folder left behind"
    assert _lock_is_free(out)
    assert check_study_dir(out, "mismatch") == out


def test_an_empty_figures_folder_is_in_nobodys_way(tmp_path):
    from pinilc.errors import OutputError
    from pinilc.experiments.studies import check_study_dir

    (tmp_path / "figures").mkdir()
    assert check_study_dir(tmp_path, "robust") == tmp_path
    (tmp_path / "figures" / "mine.png").write_bytes(b"not pinilc's")
    with pytest.raises(OutputError, match="holds figures, which pinilc did not write"):
        check_study_dir(tmp_path, "robust")


def test_a_study_interrupted_after_its_first_figure_can_run_again(tmp_path, monkeypatch):
    """An interrupted study leaves its start marker beside what it wrote (a figure here), so its
    rerun is accepted; one interrupted before writing anything leaves nothing at all."""
    import pinilc.experiments.studies as studies

    def figure_then_interrupt(name, out, **kwargs):
        (Path(out) / "figures" / "a.png").write_bytes(b"png")
        raise KeyboardInterrupt

    out = tmp_path / "D"
    monkeypatch.setattr(studies, "run", figure_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        studies.run_study("robust", out, quick=True)
    assert (out / studies.STARTED_MARKER).is_file()
    assert studies.check_study_dir(out, "robust") == out

    def interrupt(name, out, **kwargs):
        raise KeyboardInterrupt

    other = tmp_path / "E"
    monkeypatch.setattr(studies, "run", interrupt)
    with pytest.raises(KeyboardInterrupt):
        studies.run_study("robust", other, quick=True)
    assert not other.exists() or not any(other.iterdir()), list(other.iterdir())


@needs_proc
def test_a_forked_child_does_not_keep_the_output_lock(tmp_path):
    """A child forked while the lock is held (a fork-started pool worker) closes its copy: once
    the parent lets go, the lock is free although the child still runs."""
    from pinilc.files import output_lock

    d = tmp_path / "D"
    d.mkdir()
    go_r, go_w = os.pipe()  # the parent tells the child to end
    up_r, up_w = os.pipe()  # the child tells the parent it runs
    with output_lock(d):
        pid = os.fork()
        if pid == 0:  # the child: say it runs, live on until told to go
            try:
                os.close(go_w)
                os.write(up_w, b"x")
                os.read(go_r, 1)
            finally:
                os._exit(0)
        os.close(go_r)
        os.close(up_w)
    try:
        assert os.read(up_r, 1) == b"x" and _alive(pid)
        assert _lock_is_free(d), "the forked child keeps the directory locked"
    finally:
        os.close(go_w)
        os.close(up_r)
        os.waitpid(pid, 0)


# --------------------------------------------------------------------------- sweeps
@needs_proc
def test_sweep_terminated_while_launching_its_workers_prints_no_traceback(tmp_path):
    """SIGTERM while the pool is launching its workers (the forkserver is up, loading): the
    signal takes effect once the launch is done, the pool stops every worker, and no worker
    half-launched after the driver's exit prints a traceback."""
    out = tmp_path / "sweep"
    proc = _pinilc("sweep", SMALL, "--grid", "friction=0.10:0.25:50", "--seeds", "4",
                   "--workers", "2", "--out", out, "--quiet")
    kids = _wait_for(proc, lambda k: any("forkserver" in _cmdline(p) for p in k),
                     "the sweep's forkserver starting")
    code, err, _, _ = _signal_and_watch(proc, kids, signal.SIGTERM)  # err: to its end (EOF)
    assert code == 143, f"exit status after SIGTERM: {code}: {err[-2000:]}"
    assert "Traceback" not in err, f"a traceback after SIGTERM:\n{err[-3000:]}"
    assert _lock_is_free(out)


# --------------------------------------------------------------------------- the engine cache
#: a simulation that would take a second or two once the engines are built
TINY_RUN = ["simulate", "paper", "--set", "iterations=1", "--set", "duration=0.1", "--quiet"]


def _with_tmpfs(cache: Path, options: str, argv, *,
                fill: bool = False) -> subprocess.CompletedProcess:
    """Run ``python -m pinilc *argv`` with ``PINILC_CACHE_DIR`` = ``cache``, a fresh tmpfs
    mounted with ``options`` in a mount namespace of its own (nothing outside sees it; it ends
    with the process); ``fill``: fill it up first. Skips where that cannot be done."""
    import shutil

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare(1) to mount a tmpfs in a namespace of its own")
    cache.mkdir(parents=True, exist_ok=True)
    filling = f"dd if=/dev/zero of={cache}/fill bs=1k count=1000 2>/dev/null; " if fill else ""
    script = (f"mount -t tmpfs -o {options} tmpfs {cache} || exit 97; {filling}"
              'exec "$@"')
    out = subprocess.run(["unshare", "-m", "sh", "-c", script, "sh", sys.executable, "-m",
                          "pinilc", *map(str, argv)], capture_output=True, text=True,
                         timeout=300, env={**os.environ, "PINILC_CACHE_DIR": str(cache)})
    if out.returncode == 97:
        pytest.skip(f"cannot mount a tmpfs here: {out.stderr[-500:]}")
    return out


def test_a_read_only_engine_cache_is_refused_before_any_work(tmp_path):
    """PINILC_CACHE_DIR on a read-only file system (root is not exempt there): exit 2, the
    message names the variable, nothing is written."""
    out, cache = tmp_path / "run", tmp_path / "cache"
    res = _with_tmpfs(cache, "ro,size=1m", [*TINY_RUN, "--out", out])
    assert res.returncode == 2, f"exit {res.returncode}: {res.stderr[-2000:]}"
    assert f"`PINILC_CACHE_DIR` = '{cache}' is invalid; allowed: a writable directory " \
           "(Read-only file system" in res.stderr, res.stderr
    assert not out.exists(), "a refused run wrote its output directory"


def test_a_full_engine_cache_disk_is_refused_before_any_work(tmp_path):
    """The disk under the cache is full: a refusal (exit 2) naming the cache, not "ran, but
    could not save" (exit 3), and nothing written."""
    out, cache = tmp_path / "run", tmp_path / "cache"
    res = _with_tmpfs(cache, "size=16k", [*TINY_RUN, "--out", out], fill=True)
    assert res.returncode == 2, f"exit {res.returncode}: {res.stderr[-2000:]}"
    assert f"{cache}: has no room for the compiled engines (no space left on the device)" \
        in res.stderr, res.stderr
    assert "the work ran" not in res.stderr and not out.exists()


@pytest.mark.parametrize("command", [
    ["simulate", "paper", "--set", "iterations=1"],
    ["sweep", "paper", "--set", "iterations=1", "--seeds", "2", "--workers", "1"],
    ["study", "mismatch", "--quick"]], ids=["simulate", "sweep", "study"])
def test_an_engine_cache_that_cannot_be_a_folder_is_refused(tmp_path, monkeypatch, capsys,
                                                            command):
    """PINILC_CACHE_DIR naming a file: every simulating command refuses it (exit 2) before it
    starts, and leaves no output directory."""
    from pinilc import cli

    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    monkeypatch.setenv("PINILC_CACHE_DIR", str(afile))
    out = tmp_path / "out"
    assert cli.main([*command, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"`PINILC_CACHE_DIR` = '{afile}' is invalid; allowed: a writable directory" in err, err
    assert not out.exists(), f"{command[0]} wrote {sorted(os.listdir(out))}"


def test_the_cache_check_sees_a_full_disk(tmp_path, monkeypatch):
    """check_cache in-process: ENOSPC on its probe write is an OutputError naming the cache."""
    import errno
    import tempfile

    from pinilc.errors import OutputError
    from pinilc.sim.engines import build

    monkeypatch.setenv("PINILC_CACHE_DIR", str(tmp_path / "cache"))
    assert build.check_cache() == tmp_path / "cache"
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == ["locks"], "left behind"

    class Full:
        def __init__(self, *a, **k):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(tempfile, "TemporaryFile", Full)
    with pytest.raises(OutputError, match=r"cache: has no room for the compiled engines"):
        build.check_cache()


# --------------------------------------------------------------------------- trajectories
def _short_trajectory(path: Path) -> Path:
    """A CSV trajectory of the paper's arm covering 1 s (the paper's runs last 4 s)."""
    import numpy as np

    t = np.linspace(0.0, 1.0, 101)
    q = np.column_stack([0.01 * np.sin(t), 0.1 * np.sin(t), 0.1 * np.cos(t)])
    np.savetxt(path, np.column_stack([t, q]), delimiter=",", header="t,q1,q2,q3", comments="")
    return path


@pytest.mark.parametrize("command", [
    ["simulate", "paper", "--set", "iterations=1"],
    ["sweep", "paper", "--set", "iterations=1", "--seeds", "2", "--workers", "1"]],
    ids=["simulate", "sweep"])
def test_a_trajectory_file_too_short_is_refused_before_any_work(tmp_path, capsys, command):
    """A trajectory file covering less than ``duration``: exit 2 (refused, nothing run or
    written), not 1 (a run that stopped on an error, or a sweep of failed points)."""
    from pinilc import cli

    traj = _short_trajectory(tmp_path / "short.csv")
    out = tmp_path / "out"
    code = cli.main([*command, "--set", f"trajectory={traj}", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, f"exit {code}: {err}"
    assert f"`trajectory` = '{traj}' is invalid; allowed: samples covering duration = 4.0 s " \
           "(the file covers 1.0 s)" in err, err
    assert not out.exists(), f"{command[0]} wrote {sorted(os.listdir(out))}"
