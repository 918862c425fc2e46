"""benchmarks/two_process_loop.py: a real-time MuJoCo plant and the ServoController in two
processes over a socket. A short run completes and reports every field, finite; nothing here
asserts a timing (the machine decides those)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from pinilc.model.robots import available_robots

pytest.importorskip("mujoco")

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "two_process_loop.py"
ROBOTS = [pytest.param("paper", 3, id="paper-direct"),
          pytest.param("ur5", 6, id="ur5", marks=pytest.mark.skipif(
              available_robots().get("ur5") is None, reason="example-robot-data missing"))]


def _run(*options):
    return subprocess.run([sys.executable, str(SCRIPT), *options], capture_output=True,
                          text=True, timeout=600)


@pytest.mark.parametrize(("robot", "n"), ROBOTS)
def test_a_short_two_process_run_reports_every_field(robot, n):
    out = _run("--robot", robot, "--trials", "2", "--duration", "0.2", "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["controller_exit"] == 0
    assert report["period_s"] == pytest.approx(1e-3) and report["plant_steps_per_period"] == 10
    assert [tr["trial"] for tr in report["trials"]] == [1, 2]
    for tr in report["trials"]:
        assert tr["samples"] == 200
        assert 0 <= tr["misses"] <= tr["samples"]
        for key in ("worst_lateness_s", "worst_wake_s"):
            assert math.isfinite(tr[key]), (key, tr)
        # the round trips are those of the commands in time: none (NaN) when a loaded machine
        # made every sample miss its deadline
        for key in ("round_trip_median_s", "round_trip_max_s"):
            assert math.isfinite(tr[key]) == (tr["misses"] < tr["samples"]), (key, tr)
        ctrl = tr["controller"]
        assert ctrl["iteration"] == tr["trial"]
        assert ctrl["samples"] + ctrl["missed"] == tr["samples"]
        for e in (tr["max_abs_e"], ctrl["max_abs_e"]):
            assert len(e) == n and all(math.isfinite(x) and x >= 0.0 for x in e)


@pytest.mark.parametrize(("options", "message"), [
    (("--budget", "1.5"), "--budget must lie in (0, 1) periods"),
    (("--robot", "nothing"), "`robot` = 'nothing' is invalid"),
])
def test_a_bad_option_is_refused_on_the_last_line(options, message):
    out = _run(*options)
    assert out.returncode == 2 and out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert message in lines[-1] and "Traceback" not in out.stderr, out.stderr
