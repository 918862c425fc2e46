"""ServoController.step at its boundary: complex or non-numeric measurements, velocities against
the robot's velocity limits in the controller's coordinate, and every command bounded under
on_fault = "hold"; commands inside the limits unchanged (the loop still equals the simulator)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from pinilc.sim.runtime.controller import ControllerFault, ServoController
from pinilc.sim.runtime.loop import BuiltinPlant, run_loop
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import run_experiment
from pinilc.sim.trial import V_LIMIT

SAFE = dict(duration=0.3, dt=5e-5, iterations=3, control_rate=2000.0, servo_law="implicit")
PAPER_URDF = Path(__file__).resolve().parents[1] / "src" / "pinilc" / "data" / "pinilc_arm.urdf"


def _started(on_fault="raise", **changes):
    ctrl = ServoController.from_scenario(Scenario.paper().replace(**{**SAFE, **changes}),
                                         on_fault=on_fault)
    ctrl.start_trial()
    q, v, _ = ctrl.desired(0.0)
    return ctrl, q, v


def _fault(ctrl, q, v, t=0.0):
    with pytest.raises(ControllerFault) as e:
        ctrl.step(t, q, v)
    assert "\n" not in str(e.value)
    return e.value


def test_complex_and_non_numeric_measurements_are_refused_never_cast():
    ctrl, q, v = _started()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's ComplexWarning would be an error here
        for qb, vb in ((q + 0j, v), (q, v + 1e-3j), (q.astype(complex) + 1j, v)):
            e = _fault(ctrl, qb, vb)
            assert e.kind == "shape" and "is complex: expected 3 real numbers" in str(e)
        for qb in (["0", "0", "1"], [0.0, None, 1.0], np.array([0.0, 1j, 1.0], dtype=object),
                   [10 ** 400, 0, 0]):
            e = _fault(ctrl, qb, v)
            assert e.kind == "shape" and "real numbers" in str(e), qb
    assert ctrl._computed == 0 and ctrl._last_j == -1  # nothing computed
    u = ctrl.step(0.0, [float(x) for x in q], np.asarray(v, dtype=np.float32))
    assert u.shape == (3,) and np.all(np.isfinite(u))


def test_a_complex_measurement_under_hold_gives_the_safe_command():
    ctrl, q, v = _started("hold")
    u = ctrl.step(0.0, q, v)
    s = ctrl.step(ctrl.period, q + 1j, v)
    np.testing.assert_array_equal(s, u)
    assert ctrl._faults[-1][0] == "shape" and "complex" in ctrl._faults[-1][1]


def test_a_velocity_beyond_the_urdfs_limit_in_the_coordinate_is_a_fault():
    """The paper's arm from its URDF file, joint 1 on the screw: its 5 m/s nut travel is
    5 / (r tan(delta)) rad/s of motor angle in screw_angle, 5 m/s in nut_position."""
    for coordinate in ("screw_angle", "nut_position"):
        ctrl, q, v = _started(robot=str(PAPER_URDF), screw_joint=0, coordinate=coordinate)
        nom = ctrl.nominal
        scale = nom.scale if coordinate == "screw_angle" else 1.0
        want = np.array([5.0 * scale, 50.0, 50.0])
        np.testing.assert_allclose(ctrl.velocity_limit, want, rtol=1e-15)
        for j in range(3):
            fast = v.copy()
            fast[j] = -ctrl.velocity_limit[j] * (1 + 1e-9)
            e = _fault(ctrl, q, fast)
            assert e.kind == "limits" and f"joint {j + 1} at v = " in str(e)
            assert f"velocity limit |v| <= {want[j]:.6g} {ctrl.units['vel'][j]}" in str(e)
        at = v.copy()
        at[0] = ctrl.velocity_limit[0]  # at the limit: accepted
        assert np.all(np.isfinite(ctrl.step(0.0, q, at)))


def test_huge_velocities_are_a_fault_on_every_robot():
    """v = 1e150 gave a command of 1e148 N m before; the paper's arm (its URDF's velocity
    limits are nominal values, documentation only) and a robot without velocity limits are
    bounded by the simulator's divergence bound |q'| < V_LIMIT."""
    for changes, nominal_only in ((dict(), True), (dict(servo_law="zoh"), True),
                                  (dict(robot="double_pendulum"), False)):
        ctrl, q, v = _started(**changes)
        assert np.all(ctrl.velocity_limit == V_LIMIT)
        for x in (1e150, 2 * V_LIMIT):
            big = v.copy()
            big[-1] = x
            assert _fault(ctrl, q, big).kind == "limits"
        below = v.copy()
        below[0] = 1e4  # above the paper's nominal 50 rad/s, 6278 rad/s: not a rating
        if nominal_only:
            assert np.all(np.isfinite(ctrl.step(0.0, q, below)))
    ctrl, q, v = _started()
    nan = v.copy()
    nan[0] = np.inf
    assert _fault(ctrl, q, nan).kind == "finite"  # not finite before too fast


def test_hold_bounds_every_command_at_the_effort_limits_in_command_units():
    """Under "hold" a computed command is saturated like the safe command: joint 1 of the
    paper's arm at its 2000 N of nut force as motor torque T = F r max(Lambda_u, Lambda_d)
    through the screw, joints 2-3 at 500 N m; not a fault, and the repeated sample and the
    next fault return the command applied."""
    for coordinate in ("screw_angle", "nut_position"):
        raise_ctrl, q, v = _started(coordinate=coordinate)
        far = q.copy()
        far[0] += 1000.0 if coordinate == "screw_angle" else 1.4  # inside the lift's limits
        free = raise_ctrl.step(0.0, far, v)
        ctrl = _started("hold", coordinate=coordinate)[0]
        nom = ctrl.nominal
        t1 = 2000.0 * nom.radius * max(nom.lambda_up, nom.lambda_down)
        np.testing.assert_array_equal(ctrl.safe_limit, [t1, 500.0, 500.0])
        assert ctrl.units["cmd"][0] == "N m" and 6.0 < t1 < 7.0
        assert abs(free[0]) > t1, free  # what "raise" returns
        u = ctrl.step(0.0, far, v)
        assert u[0] == np.copysign(t1, free[0])
        np.testing.assert_array_equal(u, np.clip(free, -ctrl.safe_limit, ctrl.safe_limit))
        assert not ctrl._faults
        np.testing.assert_array_equal(ctrl.step(0.0, far, v), u)  # repeated
        np.testing.assert_array_equal(ctrl.step(ctrl.period, far, v * np.nan), u)  # a fault
    # a robot without effort limits: only a torque_limit bounds its commands
    assert np.all(_started("hold", robot="double_pendulum")[0].safe_limit == np.inf)
    ctrl = _started("hold", robot="double_pendulum", torque_limit=[3.0, 2.0])[0]
    np.testing.assert_array_equal(ctrl.safe_limit, [3.0, 2.0])
    # inside the limits nothing changes: the loop under "hold" equals the simulator bit for
    # bit (the paper's commands reach 0.5 of 6.6 N m on joint 1, 110 of 500 N m on joint 2)
    fields = ("t", "q", "v", "e", "edot", "tau", "theta", "max_abs_e", "rms_e")
    sc = Scenario.paper().replace(**SAFE)
    sim = run_experiment(sc)
    ctrl = ServoController.from_scenario(sc, on_fault="hold")
    loop = run_loop(ctrl, BuiltinPlant.from_scenario(sc))
    assert loop.status == sim.status == "ok"
    for a, b in zip(loop.trials, sim.trials, strict=True):
        assert np.all(np.abs(a.tau).max(axis=0) < ctrl.safe_limit)
        for f in fields:
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
