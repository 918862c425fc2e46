"""ServoController does all its work before the first trial (warm_up): the first step compiles
nothing and the throw-away sample leaves no trace."""

import numpy as np
import pytest
from numba.core import event

from pinilc.sim.runtime import ServoController
from pinilc.sim.scenario import load_scenario

CASES = {
    "paper": ["control_rate=2000", "servo_law=implicit", "duration=0.2", "iterations=2"],
    "ur5": ["robot=ur5", "control_rate=1000", "servo_law=implicit", "duration=0.2",
            "iterations=2", "disturbance_amplitude=0"],
}


def _trials(ctrl, n=2):
    out = []
    for _ in range(n):
        ctrl.start_trial()
        u = []
        for k in range(ctrl.samples):
            t = k * ctrl.period
            q, v = ctrl.desired(t)[:2]
            u.append(ctrl.step(t, q + 1e-3 * np.sin(5 * t), v))
        ctrl.end_trial()
        out.append(np.array(u))
    return out


@pytest.mark.parametrize("robot", sorted(CASES))
def test_the_first_step_compiles_nothing(robot):
    ctrl = ServoController.from_scenario(load_scenario("paper", CASES[robot]))
    ctrl.start_trial()
    q, v = ctrl.desired(0.0)[:2]
    with event.install_recorder("numba:compile") as rec:
        ctrl.step(0.0, q, v)
        ctrl.step(ctrl.period, *ctrl.desired(ctrl.period)[:2])
    assert rec.buffer == [], [e for e in rec.buffer][:3]


@pytest.mark.parametrize("robot", sorted(CASES))
def test_the_throw_away_sample_leaves_no_trace(robot):
    """Commands, memory and state with and without warm_up are equal bit for bit."""
    s = load_scenario("paper", CASES[robot])
    warm = ServoController.from_scenario(s)
    cold = ServoController.from_scenario(s, warm_up=False)
    assert warm.iteration == cold.iteration == 0
    for a, b in zip(_trials(warm), _trials(cold), strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(warm.committed(), cold.committed(), strict=True):
        np.testing.assert_array_equal(a, b)
    warm.warm_up()  # again, between trials: still no trace
    cold.warm_up()
    for a, b in zip(_trials(warm, 1), _trials(cold, 1), strict=True):
        np.testing.assert_array_equal(a, b)


def test_warm_up_inside_a_trial_is_refused():
    from pinilc.sim.runtime import TrialStateError

    ctrl = ServoController.from_scenario(load_scenario("paper", CASES["paper"]))
    ctrl.start_trial()
    with pytest.raises(TrialStateError, match="warm_up"):
        ctrl.warm_up()
