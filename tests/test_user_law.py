"""A law from a package of its own: the worked example of "Adding a law" (docs/architecture.md).

A temporary package ``mylaw`` holds the module of that example (``MODULE``, the doc's text) and
a ``mylaw-0.1.dist-info`` whose ``entry_points.txt`` registers it under ``[pinilc.laws]``. A
subprocess with that folder on its path (and a cache folder of its own) loads a scenario of
the law from TOML and runs it on the compiled and the Pinocchio engine and through
``pinilc.ServoController``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import pinilc

#: the module of the worked example, as docs/architecture.md prints it
MODULE = '''\
"""P-type ILC with a forgetting factor on PD feedback:

    u_j(t) = Kp e_j(t) + Kd e'_j(t) + v_j(t),   v_{j+1}(t) = alpha v_j(t) + L_p e_j(t),

v_1 = 0, alpha = ``forgetting`` in (0, 1] (1: the P-type ILC of pinilc.control.p_ilc).
"""

from pinilc.control.base import feedforward_command, feedforward_law
from pinilc.control.p_ilc import PILC
from pinilc.jit import jit
from pinilc.settings import key

#: tau0 = Kp e + v_j(t_k), K = Kd, no switching: the feed-forward ILC's law, shared
law = feedforward_law


@jit
def commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom):
    """v_{j+1}(t_k) = alpha v_j(t_k) + L_p e(t_k); u = tau0 + Kd w."""
    for i in range(P.n):
        mem[k, i] = P.forgetting * mem_prev[k, i] + P.Pg[i] * W.e[i]
    feedforward_command(P, W, P.n)


class PILCForgetting(PILC):
    """PD feedback plus a P-type learned feed-forward that forgets."""

    name = "p_ilc_forgetting"  # the scenario's `controller` value; its table's name
    settings = {  # its own keys: the table [controller.p_ilc_forgetting]
        "forgetting": key(1.0, "float", "forgetting factor alpha of the learned "
                          "feed-forward, v_(j+1) = alpha v_j + L_p e", low=0.0, high=1.0,
                          low_open=True),
    }

    def __init__(self, kp, kd, learning_gain, forgetting=1.0):
        super().__init__(kp, kd, learning_gain)  # kp, kd, ilc_position_gain: shared
        self.forgetting = float(forgetting)

    @classmethod
    def from_scenario(cls, scenario, model):
        n = model.n
        return cls(scenario.per_joint("kp", n), scenario.per_joint("kd", n),
                   scenario.per_joint("ilc_position_gain", n), scenario.forgetting)

    @classmethod
    def record_fields(cls, fields, n, w, c):
        super().record_fields(fields, n, w, c)  # kp, kd, Pg
        fields.add("forgetting", "f8")

    def _fill(self, fields, plant):
        super()._fill(fields, plant)  # kp, kd, Pg
        fields["forgetting"] = self.forgetting
'''

#: the package's entry point, as docs/architecture.md prints it
ENTRY_POINTS = """\
[pinilc.laws]
p_ilc_forgetting = mylaw.forgetting:PILCForgetting
"""

#: the scenario file of the run (short trials on the paper's arm)
SCENARIO = """\
[experiment]
controller = "p_ilc_forgetting"
iterations = 3
duration = 0.3
dt = 5e-05
output_rate = 1000.0

[controller]
ilc_position_gain = [200.0, 5.0, 5.0]

[controller.p_ilc_forgetting]
forgetting = 1.0
"""

#: what the subprocess runs: every comparison, its outcomes printed as JSON
SCRIPT = r"""
import json, sys
import numpy as np
from pinilc.control import CONTROLLERS
from pinilc.sim.runtime.loop import BuiltinPlant, run_loop
from pinilc.sim.runtime.controller import ServoController
from pinilc.sim.scenario import load_scenario
from pinilc.sim.simulate import run_experiment

FIELDS = ("t", "q", "v", "qd", "vd", "e", "edot", "tau", "edot_law", "sigma", "motor_torque",
          "nut_force", "lam", "theta", "max_abs_e", "max_abs_edot", "rms_e", "rms_edot")


def same(a, b):
    if a is None or b is None:
        return a is None and b is None
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def identical(x, y):
    return (x.status == y.status and len(x.trials) == len(y.trials) and all(
        same(getattr(a, f), getattr(b, f)) for a, b in zip(x.trials, y.trials) for f in FIELDS))


sc = load_scenario(sys.argv[1])
out = {"registered": list(CONTROLLERS), "kind": CONTROLLERS["p_ilc_forgetting"].kind,
       "forgetting": sc.forgetting, "table": "forgetting = 1.0" in sc.to_toml()
       and "[controller.p_ilc_forgetting]" in sc.to_toml()}
for engine in ("compiled", "pinocchio"):
    mine = run_experiment(sc.replace(engine=engine))
    builtin = run_experiment(sc.replace(engine=engine, controller="p_ilc"))
    forgets = run_experiment(sc.replace(engine=engine, forgetting=0.5))
    out[engine] = {"status": mine.status, "equal_p_ilc": identical(mine, builtin),
                   "first_trial_equal": same(forgets.trials[0].tau, mine.trials[0].tau),
                   "forgetting_differs": not same(forgets.trials[-1].tau, mine.trials[-1].tau),
                   "learns": float(mine.trials[-1].rms_e.max()) < float(
                       mine.trials[0].rms_e.max())}
sampled = sc.replace(forgetting=0.5, control_rate=2000.0, servo_law="implicit")
sim = run_experiment(sampled)
ctrl = ServoController.from_scenario(sampled)
loop = run_loop(ctrl, BuiltinPlant.from_scenario(sampled))
out["servo"] = {"status": sim.status, "identical": identical(loop, sim),
                "trials": len(loop.trials)}
print("RESULT " + json.dumps(out))
"""


def _package(root: Path) -> None:
    """The package ``mylaw`` of the worked example and its installed-distribution metadata."""
    (root / "mylaw").mkdir()
    (root / "mylaw" / "__init__.py").write_text('"""A law of its own."""\n')
    (root / "mylaw" / "forgetting.py").write_text(MODULE)
    info = root / "mylaw-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mylaw\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(ENTRY_POINTS)


def _run(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path / "pkg"),
                                         str(Path(pinilc.__file__).parents[1])])
    env["PINILC_CACHE_DIR"] = str(tmp_path / "cache")
    return subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True,
                          timeout=1800, cwd=tmp_path)


@pytest.mark.slow
def test_a_law_of_another_package_runs_on_both_engines_and_the_servo_controller(tmp_path):
    (tmp_path / "pkg").mkdir()
    _package(tmp_path / "pkg")
    (tmp_path / "scenario.toml").write_text(SCENARIO)
    (tmp_path / "run.py").write_text(SCRIPT)
    done = _run(tmp_path, "run.py", str(tmp_path / "scenario.toml"))
    lines = [x for x in done.stdout.splitlines() if x.startswith("RESULT ")]
    assert done.returncode == 0 and lines, done.stdout + done.stderr
    out = json.loads(lines[-1][len("RESULT "):])
    assert out["registered"][-1] == "p_ilc_forgetting" and out["kind"] == 8, out
    assert out["forgetting"] == 1.0 and out["table"], out
    for engine in ("compiled", "pinocchio"):
        r = out[engine]
        assert r["status"] == "ok", (engine, r)
        # forgetting = 1: the built-in P-type ILC's numbers, to the last bit
        assert r["equal_p_ilc"], (engine, r)
        # forgetting = 0.5: the same first trial (nothing learnt yet), then other commands
        assert r["first_trial_equal"] and r["forgetting_differs"], (engine, r)
        assert r["learns"], (engine, r)
    assert out["servo"]["status"] == "ok" and out["servo"]["trials"] == 3, out
    # the law in an outer loop over ServoController.step: the simulator's sampled run
    assert out["servo"]["identical"], out


def test_a_law_package_that_clashes_or_is_no_controller_is_refused(tmp_path):
    """A package registering a built-in name, or a class that is no Controller, stops the
    registry with a one-line error naming the entry point."""
    root = tmp_path / "pkg"
    root.mkdir()
    _package(root)
    info = root / "mylaw-0.1.dist-info" / "entry_points.txt"
    code = "import pinilc.control"
    info.write_text("[pinilc.laws]\np_ilc = mylaw.forgetting:PILC\n")
    done = _run(tmp_path, "-c", code)
    assert done.returncode != 0
    last = done.stderr.strip().splitlines()[-1]
    assert "InvalidParameterError" in last and "'p_ilc'" in last and "not registered" in last, \
        done.stderr
    info.write_text("[pinilc.laws]\nkey = mylaw.forgetting:key\n")
    done = _run(tmp_path, "-c", code)
    last = done.stderr.strip().splitlines()[-1]
    assert done.returncode != 0 and "a subclass of pinilc.control.Controller" in last, \
        done.stderr
    # the example's own entry point loads, and its table is a scenario table
    info.write_text(ENTRY_POINTS)
    done = _run(tmp_path, "-c", textwrap.dedent("""
        from pinilc.sim.scenario import SCENARIO_KEYS, TABLES
        print(SCENARIO_KEYS["forgetting"].table, "controller.p_ilc_forgetting" in TABLES)
        """))
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["controller.p_ilc_forgetting", "True"]
