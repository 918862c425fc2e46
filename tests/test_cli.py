"""The command line: check, simulate, reproduce (quick smoke), bad input."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pinilc.cli import main
from pinilc.sim.results.experiment import Experiment


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "pinilc.cli", *args], capture_output=True,
                          text=True, timeout=600)


def test_check_prints_table_and_exits_zero(capsys):
    assert main(["check", "--states", "20"]) == 0
    out = capsys.readouterr().out
    assert "M (CRBA)" in out and "Lambda_u, f = 0.19" in out and "PASSED" in out


def test_simulate_writes_a_loadable_result(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "paper", "--set", "iterations=2", "--set", "duration=0.2",
                 "--set", "dt=1e-3", "--set", "output_rate=100", "--set", "coordinate=direct",
                 "--out", str(out), "--quiet"])
    assert code == 0
    exp = Experiment.load(out)
    assert exp.iterations == 2 and exp.scenario.coordinate == "direct"
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["schema"] == "pinilc.metrics/1" and len(doc["rows"]) == 6
    assert not list(out.glob("*.part")), "temporary files left behind"
    assert "iteration 2" in capsys.readouterr().out


@pytest.mark.parametrize("override, key", [
    ("frictoin=0.2", "frictoin"),
    ("friction=-1", "friction"),
    ("kp=[1,2]", "kp"),
    ("coordinate=motor", "coordinate"),
    ("iterations=1.5", "iterations"),
], ids=["unknown", "negative", "length", "choice", "type"])
def test_simulate_rejects_bad_overrides_before_running(tmp_path, override, key):
    out = tmp_path / "run"
    res = run_cli("simulate", "paper", "--set", override, "--out", str(out), "--quiet")
    assert res.returncode == 2, res.stderr
    assert f"`{key}`" in res.stderr or key in res.stderr, res.stderr
    assert not out.exists(), "nothing may be written when the scenario is rejected"


def test_simulate_rejects_missing_scenario_file(tmp_path):
    res = run_cli("simulate", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and "nope.toml" in res.stderr


def test_reproduce_quick_smoke(tmp_path):
    """A reduced `pinilc reproduce` writes the report, the tables and every figure."""
    out = tmp_path / "repro"
    res = run_cli("reproduce", "--quick", "--out", str(out), "--engine", "pinocchio", "--quiet")
    assert res.returncode == 0, res.stderr
    report = (out / "REPORT.md").read_text()
    for section in ("Errata and findings", "§III.B", "§III.C", "Baselines", "Step convergence",
                    "friction and thread angle", "Quick mode"):
        assert section in report, f"REPORT.md lacks {section!r}"
    for fig in ("fig3_position_errors_screw_angle", "fig4_velocity_errors_direct",
                "fig5_max_errors_nut_position", "fig6_screw_velocity_error_screw_angle",
                "fig7_screw_angle_error_screw_angle", "step_convergence"):
        assert (out / "figures" / f"{fig}.png").stat().st_size > 1000, fig
    tables = json.loads((out / "tables" / "measurements.json").read_text())
    assert set(tables) >= {"main", "lambda", "baselines", "steps", "screw"}
    assert Experiment.load(out / "experiments" / "paper-screw_angle").iterations == 2


# --------------------------------------------------------------------------- conventions
def _all_parsers():
    import argparse

    from pinilc.cli import build_parser

    root = build_parser()
    out = [("pinilc", root)]
    for action in root._actions:
        if isinstance(action, argparse._SubParsersAction):
            out += [(f"pinilc {name}", sub) for name, sub in action.choices.items()]
    return out


def test_version(capsys):
    from pinilc import __version__

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.strip() == f"pinilc {__version__}"


def test_every_option_has_help_and_no_rst():
    import argparse

    for prog, parser in _all_parsers():
        for action in parser._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            assert action.help, f"{prog} {action.option_strings or action.dest} has no help"
        text = parser.format_help()
        assert "``" not in text and ":mod:" not in text, f"RST markup in {prog} --help"
        if prog != "pinilc view":  # the viewer's help is another file's concern
            assert "example" in text, f"{prog} --help has no example"
    assert "exit status" in _all_parsers()[0][1].format_help()


def test_study_help_lists_the_studies():
    from pinilc.experiments.studies import STUDIES

    text = dict(_all_parsers())["pinilc study"].format_help()
    for name, (_, what) in STUDIES.items():
        assert name in text and what in text, f"study {name} not listed"


# --------------------------------------------------------------------------- bad input, early
@pytest.fixture
def no_run(monkeypatch):
    """Fail the test if a simulation starts (the error must come before the work)."""
    import pinilc.experiments.sweep as sweep_mod
    import pinilc.sim.simulate as simulate

    def refuse(*args, **kwargs):
        raise AssertionError("the work started before the error")

    monkeypatch.setattr(simulate, "run_experiment", refuse)
    monkeypatch.setattr(sweep_mod.run, "_run_local", refuse)


def _refused(capsys, argv, match, code=2):
    import re

    assert main(argv) == code
    err = capsys.readouterr().err
    assert re.search(match, err), err
    assert "Traceback" not in err and err.count("\n") == 1, f"not a one-line message: {err}"
    return err


@pytest.mark.parametrize("where, match", [
    ("", r"`--out` = '' is invalid; allowed: a directory path"),
    ("file", r"file: exists and is not a directory"),
    ("file/run", r"run: cannot be created: .*file is a file, not a directory"),
    ("/sys/pinilc-test-out", r"cannot be created: /sys is not writable"),
], ids=["empty", "file", "under-file", "unwritable"])
@pytest.mark.parametrize("command", ["simulate", "sweep", "study", "reproduce"])
def test_output_location_checked_before_the_work(tmp_path, monkeypatch, capsys, no_run,
                                                 command, where, match):
    from pinilc import files

    if where.startswith("/sys") and files._probe(Path("/sys")) is None:
        pytest.skip("/sys is writable here")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("x")
    argv = {"simulate": ["simulate", "paper"], "sweep": ["sweep", "paper"],
            "study": ["study", "monte_carlo", "--quick"], "reproduce": ["reproduce", "--quick"]}
    _refused(capsys, argv[command] + ["--out", where, "--quiet"], match)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"], "something was written"


def test_foreign_directory_refused_then_overwritten(tmp_path, capsys, monkeypatch):
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "trials.npz").write_bytes(b"someone else's arrays")
    tiny = ["simulate", "paper", "--set", "iterations=1", "--set", "duration=0.05", "--set",
            "dt=1e-3", "--set", "output_rate=100", "--out", str(out), "--quiet"]
    import pinilc.sim.simulate as simulate

    real = simulate.run_experiment
    monkeypatch.setattr(simulate, "run_experiment", lambda *a, **k: pytest.fail("ran"))
    _refused(capsys, tiny, r"holds files pinilc did not write for a result \(trials\.npz\).*"
                           r"--overwrite")
    assert (out / "trials.npz").read_bytes() == b"someone else's arrays"
    monkeypatch.setattr(simulate, "run_experiment", real)
    assert main(tiny + ["--overwrite"]) == 0
    assert Experiment.load(out).iterations == 1


@pytest.mark.parametrize("sets, match", [
    (["dt=1e-9"], r"scenario 'paper': estimated memory 298 GiB \(.*learning memory on the "
                  r"4000000000-step grid 298 GiB.*\) exceeds the limit .* \(.*PINILC_MEMORY_LIMIT"
                  r".*\); use a larger dt"),
    (["iterations=100000"], r"estimated memory 107 GiB \(stored trials 107 GiB \(100000 x 4000 "
                            r"samples x 36 floats\)"),
    (["dt=1e-10", "controller=pd", "engine=pinocchio"],
     r"estimated run time at least [0-9.]+ days \(200000000000 steps on the pinocchio engine.*"
     r"exceeds the limit 24 h.*--yes"),
], ids=["dt", "iterations", "run-time"])
def test_runs_that_cannot_fit_are_refused(tmp_path, capsys, no_run, monkeypatch, sets, match):
    monkeypatch.delenv("PINILC_MEMORY_LIMIT", raising=False)
    monkeypatch.setenv("PINILC_MEMORY_LIMIT", "16G")  # the same numbers on every machine
    argv = ["simulate", "paper", "--out", str(tmp_path / "run"), "--quiet"]
    for s in sets:
        argv += ["--set", s]
    _refused(capsys, argv, match)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("argv, match", [
    (["sweep", "paper", "--seeds", "100000000"], r"seeds = 100000000: estimated size"),
    (["sweep", "paper", "--grid", "friction=0.1:0.2:100000000"],
     r"grid 'friction=0.1:0.2:100000000': estimated size 100000000 points"),
    (["sweep"], r"`scenario` = None is invalid; allowed: a scenario TOML file"),
], ids=["seeds", "grid", "no-scenario"])
def test_sweeps_refused_at_once(tmp_path, capsys, no_run, argv, match):
    _refused(capsys, argv + ["--out", str(tmp_path / "sw"), "--quiet"], match)
    assert not (tmp_path / "sw").exists()


@pytest.mark.parametrize("argv, match", [
    (["check", "--seed", "-1"], r"argument --seed: -1 is not an integer >= 0"),
    (["check", "--states", "0"], r"argument --states: 0 is not an integer >= 1"),
    (["sweep", "paper", "--out", "x", "--workers", "0"], r"--workers: 0 is not an integer"),
], ids=["seed", "states", "workers"])
def test_bad_numbers_are_usage_errors(argv, match):
    res = run_cli(*argv)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert re.search(match, res.stderr), res.stderr


def test_diverged_run_exits_1(tmp_path):
    res = run_cli("simulate", "paper", "--set", "scheme=explicit", "--set", "coordinate=direct",
                  "--set", "controller=pd", "--set", "kd=[1e9, 1e9, 1e9]", "--set",
                  "iterations=1", "--set", "duration=0.05", "--set", "dt=1e-3", "--set",
                  "output_rate=100", "--out", str(tmp_path / "run"), "--quiet")
    assert res.returncode == 1, res.stderr
    assert "diverged" in res.stdout and Experiment.load(tmp_path / "run").status == "diverged"
