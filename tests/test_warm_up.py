"""ServoController does all its work before the first trial (warm_up): the first step compiles
nothing and the throw-away sample leaves no trace."""

import numpy as np
import pytest
from numba.core import event

from pinilc.sim.runtime.controller import ServoController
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
    from pinilc.sim.runtime.controller import TrialStateError

    ctrl = ServoController.from_scenario(load_scenario("paper", CASES["paper"]))
    ctrl.start_trial()
    with pytest.raises(TrialStateError, match="warm_up"):
        ctrl.warm_up()


def test_the_report_carries_the_trials_step_times_and_deadline_misses():
    """Every step of the trial is timed: the median <= the 99th percentile <= the maximum,
    all positive; a deadline of 1 ns counts every step over it, none without one."""
    s = load_scenario("paper", CASES["paper"])
    for deadline, over in ((None, lambda n: 0), (1e-9, lambda n: n), (3600.0, lambda n: 0)):
        ctrl = ServoController.from_scenario(s, deadline=deadline)
        ctrl.start_trial()
        for k in range(ctrl.samples):
            t = k * ctrl.period
            ctrl.step(t, *ctrl.desired(t)[:2])
        rep = ctrl.end_trial()
        assert 0.0 < rep.step_median <= rep.step_p99 <= rep.step_max
        assert rep.over_deadline == over(ctrl.samples)
    from pinilc.errors import InvalidParameterError

    with pytest.raises(InvalidParameterError, match="deadline"):
        ServoController.from_scenario(s, deadline=-1.0)


@pytest.mark.parametrize("sets", [CASES["paper"], CASES["paper"] + ["coordinate=nut_position"],
                                  CASES["ur5"], CASES["ur5"] + ["trajectory=exciting"]])
def test_desired_on_the_grid_is_the_table_the_controller_tracks(sets):
    """At t = j T desired(t) is a row of the controller's table, equal to the trajectory
    evaluated at t to round-off (measured <= 1.1e-14 relative); off the grid it is the
    evaluation itself; each call returns new arrays."""
    ctrl = ServoController.from_scenario(load_scenario("paper", sets))
    tr = ctrl._setup.trajectory

    def evaluated(t):
        ta = np.array([t])
        return tr.position(ta)[0], tr.velocity(ta)[0], tr.acceleration(ta)[0]

    for j in range(0, ctrl.samples, 7):
        t = j * ctrl.period
        for a, b in zip(ctrl.desired(t), evaluated(t), strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * max(1.0, np.abs(b).max()))
    t = 0.37 * ctrl.period + 3 * ctrl.period
    for a, b in zip(ctrl.desired(t), evaluated(t), strict=True):
        np.testing.assert_array_equal(a, b)
    q, v, acc = ctrl.desired(ctrl.period)
    q[:] = 1e9
    assert np.all(ctrl.desired(ctrl.period)[0] != 1e9)
