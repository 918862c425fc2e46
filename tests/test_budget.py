"""The estimates of pinilc.sim.budget on any robot: memory from the robot's widths,
run time from the measured per-step costs."""

from __future__ import annotations

import pytest

from pinilc.model.robots import available_robots
from pinilc.sim import budget
from pinilc.sim.results.experiment import ARRAY_FIELDS, METRIC_NAMES
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import run_experiment

HAVE_ROBOTS = available_robots().get("ur5") is not None
ROBOTS = ["paper"] + (["ur5", "panda"] if HAVE_ROBOTS else [])


def _scenario(robot, controller, **kw):
    kw = dict(controller=controller, disturbance_amplitude=0.0, output_rate=100.0, **kw)
    if robot != "paper":
        kw["robot"] = robot
    return Scenario.paper().replace(**kw)


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("controller", ["adaptive_ilc", "regressor_ilc", "pd"])
def test_memory_estimate_is_the_recorded_arrays_on_any_robot(robot, controller):
    sc = _scenario(robot, controller, iterations=2, duration=2.0, dt=2e-3)
    exp = run_experiment(sc)
    held = sum(getattr(tr, name).nbytes for tr in exp.trials for name in ARRAY_FIELDS
               + METRIC_NAMES if getattr(tr, name) is not None)
    est = budget.estimate(sc)
    assert exp.ok and est.stored_bytes == held, \
        f"{robot} {controller}: estimated {est.stored_bytes} B of trials, the run holds {held} B"


def test_time_estimate_follows_steps_iterations_and_the_terms_a_law_asks_for():
    """The run-time estimate's structure (deterministic). How close it comes to a measured run
    is a benchmark's question, not a test's (CPU time per step of one case varied up to 8x
    between runs on this shared machine): ``python benchmarks/budget_fit.py`` prints measured
    over estimated for each robot and law."""
    sc = _scenario("paper", "pd", iterations=2, duration=0.5, dt=5e-5, engine="pinocchio")
    one = budget.estimate(sc).seconds
    assert one > 0
    assert budget.estimate(sc.replace(iterations=4)).seconds == pytest.approx(2 * one)
    assert budget.estimate(sc.replace(dt=2.5e-5)).seconds == pytest.approx(2 * one)
    # each nominal-model term a law asks for adds its cost: computed torque asks for two
    pd, ct = (budget.step_seconds(sc.replace(controller=c), "pinocchio")
              for c in ("pd", "computed_torque"))
    fit = budget.PINOCCHIO_STEP_FIT
    assert ct == pytest.approx(pd + 2 * (fit["model"][0] + 9 * fit["model"][1]))
    # the compiled engine's per-step figure is its own, below the Pinocchio engine's
    assert budget.step_seconds(sc, "compiled") < pd
    if HAVE_ROBOTS:  # a regressor term grows with the robot's joints
        small, large = (budget.step_seconds(_scenario(r, "regressor_ilc", dt=1e-3), "pinocchio")
                        for r in ("paper", "panda"))
        assert large > small


def test_worker_processes_count_in_a_sweeps_memory(monkeypatch):
    sc = _scenario("paper", "pd", iterations=1, duration=0.1, dt=1e-3)
    one = budget.estimate(sc).memory_bytes
    monkeypatch.setenv(budget.MEMORY_LIMIT_ENV, str(4 * one + 3 * budget.PROCESS_BYTES))
    budget.check(sc, parallel=3)
    with pytest.raises(Exception, match="worker processes"):
        budget.check(sc, parallel=5)
