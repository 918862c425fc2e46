"""Nothing of the user's replaced, and refusals before the work: export
and study refuse existing files, temporaries are pinilc's own, one writer per output
directory, save checks before the run, one meaning per exit code."""

from __future__ import annotations

import errno
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_result_integrity import TINY, fake  # noqa: E402

from pinilc import cli, files
from pinilc.errors import InvalidParameterError, OutputError
from pinilc.output import export
from pinilc.sim.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
SIM = ["simulate", "paper", "--set", "iterations=1", "--set", "duration=0.05", "--set",
       "dt=1e-3", "--set", "output_rate=100", "--quiet"]


@pytest.fixture
def result(tmp_path):
    return fake(Scenario.paper().replace(**TINY)).save(tmp_path / "run")


@pytest.fixture
def no_run(monkeypatch):
    """run_experiment must not be reached: the refusal comes before the work."""
    import pinilc.sim.simulate as simulate

    def boom(*a, **k):
        raise AssertionError("the simulation ran although the command should have refused")

    monkeypatch.setattr(simulate, "run_experiment", boom)


# --------------------------------------------------------------------------- export, study
def test_export_refuses_existing_files_unless_overwrite(result, tmp_path, capsys):
    mat = tmp_path / "data.mat"
    mat.write_bytes(b"the user's data")
    csv_dir = tmp_path / "csv"
    csv_dir.mkdir()
    (csv_dir / "timeseries.csv").write_text("mine")
    for argv, victim in ((["--mat", str(mat)], mat),
                         (["--csv", str(csv_dir)], csv_dir / "timeseries.csv")):
        before = victim.read_bytes()
        assert cli.main(["export", str(result), *argv]) == 2
        err = capsys.readouterr().err
        assert re.search(r"exists; pinilc does not replace it unless told to \(--overwrite\)",
                         err), err
        assert victim.read_bytes() == before, "a refused export changed the user's file"
        assert cli.main(["export", str(result), *argv, "--overwrite"]) == 0
        assert victim.read_bytes() != before


def test_study_refuses_a_report_it_did_not_write(tmp_path, capsys, monkeypatch):
    import pinilc.experiments.studies as studies

    monkeypatch.setattr(studies, "run", lambda *a, **k: pytest.fail("the study ran"))
    d = tmp_path / "D"
    d.mkdir()
    (d / "report.md").write_text("my notes")
    assert cli.main(["study", "robust", "--quick", "--out", str(d)]) == 2
    assert "holds report.md, which pinilc did not write for a study" in capsys.readouterr().err
    assert (d / "report.md").read_text() == "my notes"
    # a directory pinilc wrote for a study is its own: accepted again
    (d / "measurements.json").write_text(json.dumps({"study": "robust", "tables": {}}))
    assert studies.check_study_dir(d, "robust") == d


def test_to_csv_into_a_csv_name_writes_that_file(tmp_path):
    exp = fake(Scenario.paper().replace(**TINY))
    (path,) = export.to_csv(exp, tmp_path / "x.csv")
    assert path == tmp_path / "x.csv" and path.is_file(), "a file, not a folder x.csv"
    with pytest.raises(InvalidParameterError, match="per_iteration=True"):
        export.to_csv(exp, tmp_path / "y.csv", per_iteration=True)


def test_to_csv_on_a_refusing_disk_is_an_output_error(tmp_path, monkeypatch):
    exp = fake(Scenario.paper().replace(**TINY))

    def refuse(src, dst):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OutputError, match=r"timeseries\.csv: cannot be written: Read-only"):
        export.to_csv(exp, tmp_path / "out")

    def denied(self, *a, **k):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(Path, "mkdir", denied)
    with pytest.raises(OutputError, match=r"cannot be created: Permission denied"):
        export.to_csv(exp, tmp_path / "other")


# --------------------------------------------------------------------------- temporaries
def test_files_that_look_like_temporaries_are_kept(result, tmp_path):
    dead = 2 ** 22 + 777
    mine = [result / ".notes.999999-abc.part", tmp_path / ".backup.999999-x.tmp",
            result / f".notes.{dead}-abcdefgh.part"]
    for p in mine:
        p.write_text("the user's")
    # pinilc's own pattern, but another user's file: not ours either
    theirs = result / f".trials.npz.pinilc-{dead}-0123456789abcdef.part"
    theirs.write_text("x")
    os.chown(theirs, 65534, 65534)
    fake(Scenario.paper().replace(**TINY), seed=1).save(result, overwrite=True)
    assert files.remove_stale(result) == []
    for p in mine + [theirs]:
        assert p.exists(), f"{p.name} deleted"


def test_temporary_names_are_pinilc_s_and_unguessable():
    a, b = files.temp_name("x", "part"), files.temp_name("x", "part")
    assert a != b and files.is_temp_name(a)
    assert re.fullmatch(rf"\.x\.pinilc-{os.getpid()}-[0-9a-f]{{16}}\.part", a)
    assert not files.is_temp_name(".x.123-abcdefgh.part")


# --------------------------------------------------------------------------- one writer
HOLD = """
import sys, time
from pinilc.files import output_lock
with output_lock(sys.argv[1]):
    print("locked", flush=True)
    time.sleep(60)
"""


@pytest.fixture
def locked(tmp_path):
    d = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(d)], stdout=subprocess.PIPE,
                            text=True, env=env)
    assert proc.stdout.readline().strip() == "locked"
    yield d
    proc.kill()
    proc.wait()


def test_a_second_writer_is_refused_and_says_so(locked, capsys):
    assert cli.main([*SIM, "--out", str(locked)]) == 2
    out, err = capsys.readouterr()
    assert "wrote" not in out, out
    assert "another process is writing into it" in err, err
    with pytest.raises(OutputError, match="another process is writing into it"):
        fake(Scenario.paper().replace(**TINY)).save(locked)
    assert os.listdir(locked) == [], "nothing written into the locked directory"


def test_a_second_sweep_into_one_directory_is_refused(locked):
    pytest.importorskip("pyarrow")
    from pinilc.experiments.sweep import run_sweep

    with pytest.raises(OutputError, match="another process is writing into it"):
        run_sweep(Scenario.paper().replace(**TINY), {"friction": [0.1, 0.2]}, 1, locked)


def test_the_lock_leaves_no_directory_when_nothing_was_written(tmp_path):
    with files.output_lock(tmp_path / "new"):
        assert (tmp_path / "new").is_dir()
    assert not (tmp_path / "new").exists()


# --------------------------------------------------------------------------- before the work
@pytest.mark.parametrize("make, match", [
    (lambda t: t / ("n" * 240), r"is 240 bytes long; this file system allows"),
    (lambda t: (t / "dangling").symlink_to(t / "nowhere") or t / "dangling",
     r"is a symbolic link to .*nowhere, which does not exist"),
    (lambda t: ((t / "a").symlink_to(t / "b"), (t / "b").symlink_to(t / "a")) and t / "a",
     r"is a symbolic link that loops"),
], ids=["long-name", "dangling-symlink", "looping-symlink"])
def test_save_targets_are_checked_before_the_run(tmp_path, capsys, no_run, make, match):
    out = make(tmp_path)
    assert cli.main([*SIM, "--out", str(out)]) == 2
    assert re.search(match, capsys.readouterr().err)


def test_too_little_free_disk_is_refused_before_the_run(tmp_path, capsys, no_run,
                                                        monkeypatch):
    import shutil

    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage._replace(free=100))
    assert cli.main([*SIM, "--out", str(tmp_path / "r")]) == 2
    assert "of disk for its output, only 100 B free" in capsys.readouterr().err


def test_a_save_that_fails_after_the_run_exits_3(tmp_path, capsys, monkeypatch):
    real = os.fsync

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    import pinilc.sim.simulate as simulate

    ran = []
    run = simulate.run_experiment

    def run_then_fill(*a, **k):
        ran.append(1)
        monkeypatch.setattr(os, "fsync", full)
        return run(*a, **k)

    monkeypatch.setattr(simulate, "run_experiment", run_then_fill)
    code = cli.main([*SIM, "--out", str(tmp_path / "r")])
    monkeypatch.setattr(os, "fsync", real)
    out, err = capsys.readouterr()
    assert ran and code == cli.EXIT_NOT_SAVED == 3, err
    assert "the work ran, but its output could not be saved" in err and "no space left" in err
    assert "wrote" not in out
    assert not (tmp_path / "r").exists()


def test_exit_codes_are_documented_once_each():
    text = cli.EPILOG
    for code in ("0", "1", "2", "3", "130, 143"):
        assert re.search(rf"(?m)^  {re.escape(code)}  ", text), code
    assert "refused before any work" in text and "could not be saved" in text


# --------------------------------------------------------------------------- bounded options
@pytest.mark.parametrize("argv, match", [
    (["view", "r", "--fps", "1e9"], r"is not a frame rate in \(0, 240\]"),
    (["view", "r", "--fps", "0"], r"is not a frame rate"),
    (["check", "--states", "1000000000"], r"1000000000 is more than 100000"),
])
def test_unbounded_options_are_refused(argv, match, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code == 2
    assert re.search(match, capsys.readouterr().err)


def test_the_library_bounds_fps_and_states():
    from pinilc.model.check import run_checks
    from pinilc.output.viz.animation import check_fps

    with pytest.raises(InvalidParameterError, match=r"`fps` = 1000000000.0 is invalid"):
        check_fps(1e9)
    with pytest.raises(InvalidParameterError, match=r"`n_states` = 1000000000 is invalid"):
        run_checks(n_states=10 ** 9)
    assert time.time() and np.isfinite(check_fps(240))


SWALLOW = r"""
import ctypes, sys, time
from pinilc import cli

def slow(args):  # a ctypes callback, as numba's LLVM build runs Python: exceptions are lost
    CMP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p)
    def cmp(a, b):
        time.sleep(0.2)
        return 0
    arr = (ctypes.c_int * 200)()
    print("building", flush=True)
    ctypes.CDLL(None).qsort(arr, 200, 4, CMP(cmp))
    print("finished", flush=True)
    return 0

cli.cmd_check = slow
sys.exit(cli.main(["check"]))
"""


def test_sigterm_inside_a_ctypes_callback_still_ends_with_143():
    import signal

    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    proc = subprocess.Popen([sys.executable, "-c", SWALLOW], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    assert proc.stdout.readline().strip() == "building"
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, (proc.returncode, err[-500:])
    assert "finished" not in out, "the work went on after SIGTERM"
    assert time.monotonic() - t0 < cli.TERM_GRACE + 5
    assert "terminated" in err


# --------------------------------------------------------------------------- URDF checks
def _one_joint(limit: str, inertial: str = '<mass value="1"/><inertia ixx="0.01" ixy="0" '
               'ixz="0" iyy="0.01" iyz="0" izz="0.01"/>') -> str:
    return f"""<?xml version="1.0"?>
<robot name="one">
  <link name="base"/>
  <link name="l1"><inertial>{inertial}</inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/>{limit}</joint>
</robot>
"""


@pytest.mark.parametrize("limit, match", [
    ('<limit lower="1" upper="-1" effort="1" velocity="1"/>', r"lower = 1, upper = -1"),
    ('<limit lower="1" upper="1" effort="1" velocity="1"/>', r"lower = 1, upper = 1"),
], ids=["reversed", "equal"])
def test_reversed_or_equal_joint_limits_are_refused(tmp_path, limit, match):
    from pinilc.errors import ModelError
    from pinilc.model.robot import Robot

    path = tmp_path / "one.urdf"
    path.write_text(_one_joint(limit))
    with pytest.raises(ModelError, match=rf"joint 'j1' has limits {match}: lower < upper is "
                                         r"required"):
        Robot.from_urdf(path)
    path.write_text(_one_joint('<limit lower="0" upper="0" effort="1" velocity="1"/>'))
    assert Robot.from_urdf(path).n == 1, "0 = 0 is URDF's 'no limit'"


def test_zero_mass_with_inertia_is_refused(tmp_path):
    from pinilc.errors import ModelError
    from pinilc.model.robot import Robot

    path = tmp_path / "one.urdf"
    path.write_text(_one_joint('<limit lower="-1" upper="1" effort="1" velocity="1"/>',
                               '<mass value="0"/><inertia ixx="0.01" ixy="0" ixz="0" '
                               'iyy="0.01" iyz="0" izz="0.01"/>'))
    with pytest.raises(ModelError, match=r"link 'l1' has mass 0 but inertia .* a body without "
                                         r"mass has no inertia"):
        Robot.from_urdf(path)


def test_robots_lists_z1_with_the_joints_it_drives():
    from pinilc.model.robots import ROBOTS, available_robots, load_robot

    assert "7 DOF" in ROBOTS["z1"].description
    if available_robots().get("z1") is None:
        pytest.skip("example-robot-data is not installed")
    assert load_robot("z1").n == 7


def test_sweep_exit_codes_tell_a_refusal_from_a_failure_after_the_checks(tmp_path, monkeypatch):
    """Exit 2 means "refused before any work"; a sweep that passed its checks and then could
    not write its directory exits 3 ("ran, but could not save"), as simulate does."""
    from pinilc import cli
    from pinilc.errors import OutputError
    from pinilc.experiments.sweep import run as sweep_run

    args = ["sweep", "paper", "--set", "iterations=1", "--set", "duration=0.01",
            "--grid", "friction=0.1,0.2", "--seeds", "1", "--quiet"]
    assert cli.main(args + ["--grid", "friction=0.3", "--out", str(tmp_path / "a")]) == 2
    calls = []

    def broken(path):
        calls.append(path)
        raise OutputError(path, "disk full (simulated)")

    monkeypatch.setattr(sweep_run, "remove_stale", broken)
    assert cli.main(args + ["--out", str(tmp_path / "b")]) == 3
    assert calls, "the failure was not after the checks"


def test_outputs_are_checked_apart_from_the_inputs_and_each_other(tmp_path):
    """files.check_outputs_apart: an output naming an input (here by a hard link) or an
    earlier output is refused by the output's name; the in-place output may be its input
    without --overwrite; a missing folder and an existing file are refused as OutputError."""
    state, log = tmp_path / "state.npz", tmp_path / "log.csv"
    state.write_bytes(b"s")
    log.write_text("t\n")
    os.link(log, tmp_path / "alias.csv")
    inputs = {"the log": log, "--state": state}
    with pytest.raises(InvalidParameterError, match=r"--out.*a path other than the log's "
                       r"\(an input is never written\)"):
        files.check_outputs_apart([("--out", tmp_path / "alias.csv", "the new state")], inputs,
                                  overwrite=True, in_place=("--out", "--state"))
    with pytest.raises(InvalidParameterError, match=r"--table.*a path other than --state's"):
        files.check_outputs_apart([("--out", state, "the new state"), ("--table", state, None)],
                                  inputs, in_place=("--out", "--state"))
    other = tmp_path / "new.npz"
    with pytest.raises(InvalidParameterError, match=r"--table.*a path other than --out's "
                       r"\(the new state\)"):
        files.check_outputs_apart([("--out", other, "the new state"), ("--table", other, None)],
                                  inputs, in_place=("--out", "--state"))
    with pytest.raises(OutputError, match=r"its folder .*missing does not exist"):
        files.check_outputs_apart([("--table", tmp_path / "missing" / "t.csv", None)], inputs)
    (tmp_path / "old.csv").write_text("x\n")
    with pytest.raises(OutputError, match="exists; pinilc does not replace it"):
        files.check_outputs_apart([("--table", tmp_path / "old.csv", None)], inputs)
    # the in-place update: --out is --state, no --overwrite needed; nothing is written
    files.check_outputs_apart([("--out", state, "the new state"), ("--table", None, None)],
                              inputs, in_place=("--out", "--state"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["alias.csv", "log.csv", "old.csv",
                                                          "state.npz"]
    assert files.same_file(log, tmp_path / "alias.csv")
    assert not files.same_file(log, state)
