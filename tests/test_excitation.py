"""trajectory = "exciting": a Fourier series chosen for cond(Fbar) in the limits."""

from __future__ import annotations

import numpy as np
import pytest

from pinilc.control import make_controller
from pinilc.model.robots import available_robots, load_robot
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import build_plant
from pinilc.sim.trajectories.excitation import excitation_condition, optimise_exciting
from pinilc.sim.trajectories.motion import SineTrajectory, check_limits, trajectory_of

pytestmark = pytest.mark.skipif(not available_robots().get("ur5"),
                                reason="example-robot-data is not installed")


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


def test_it_is_deterministic_periodic_and_inside_the_limits(ur5):
    a, b = optimise_exciting(ur5, 2.0), optimise_exciting(ur5, 2.0)
    assert a == b, "the same robot, duration and seed give the same motion"
    check_limits(a, ur5, 2.0, samples=4001)  # raises naming the joint if not
    t = np.linspace(0.0, 2.0, 4001)
    acc = np.abs(a.acceleration(t)).max()
    assert acc <= 10.0, f"peak acceleration {acc} above the cap"
    for f in (a.position, a.velocity, a.acceleration):
        np.testing.assert_allclose(f(2.0), f(0.0), atol=1e-9, err_msg="not periodic with T")
    h = 1e-6
    np.testing.assert_allclose((a.position(1.0 + h) - a.position(1.0 - h)) / (2 * h),
                               a.velocity(1.0), rtol=1e-6, atol=1e-8,
                               err_msg="velocity vs a central difference of the position")
    np.testing.assert_allclose((a.velocity(1.0 + h) - a.velocity(1.0 - h)) / (2 * h),
                               a.acceleration(1.0), rtol=1e-6, atol=1e-7,
                               err_msg="acceleration vs a central difference of the velocity")
    assert optimise_exciting(ur5, 2.0, seed=1) != a, "another seed, another motion"


@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_it_excites_better_than_the_default_sine(robot):
    """cond(Fbar) of the regressor ILC (with Kd^-1) falls at least 100x against the default
    sine motion; measured (4 s): UR5 6.1e6 -> 7.4e3, Panda 3.6e7 -> 3.4e4 (unit weights)."""
    conds = {}
    for form in ("sine", "exciting"):
        s = Scenario.paper().replace(robot=robot, controller="regressor_ilc", trajectory=form,
                                     duration=4.0, dt=1e-2, iterations=1,
                                     output_rate=100.0)
        ctrl = make_controller(s, build_plant(s))
        conds[form] = ctrl.conditioning.cond
        if form == "exciting":
            assert ctrl.conditioning.full_rank, ctrl.conditioning.text()
    assert conds["exciting"] * 100.0 <= conds["sine"], conds


def test_the_scenario_runs_it(ur5):
    s = Scenario.paper().replace(robot="ur5", trajectory="exciting", duration=2.0, dt=1e-2,
                                 iterations=1, output_rate=100.0)
    traj = trajectory_of(s, build_plant(s))
    assert excitation_condition(ur5, traj, 2.0) < excitation_condition(
        ur5, SineTrajectory.for_robot(ur5), 2.0)
    with pytest.raises(Exception, match="trajectory_amplitude"):
        s.replace(trajectory_amplitude=[0.1])
