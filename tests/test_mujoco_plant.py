"""The MuJoCo plant (pinilc.sim.plants.mujoco_plant): the scenario's true plant in another
simulator.

Its references are pinilc's Plant / Robot (Pinocchio's CRBA and ABA) and the screw's textbook
relations: T = F r Lambda (eq. (3)) with Lambda by the nut's direction, and the self-locking
band M g r Lambda_d < T < M g r Lambda_u.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("mujoco")

from pinilc.errors import InvalidParameterError, ModelError, ShapeError, SimulationError  # noqa: E402
from pinilc.model.plant import Plant  # noqa: E402
from pinilc.model.robot import Robot  # noqa: E402
from pinilc.sim.plants.mujoco_plant import MujocoPlant, mujoco_urdf  # noqa: E402
from pinilc.sim.scenario import Scenario  # noqa: E402
from pinilc.sim.simulate import build_plant  # noqa: E402

#: MuJoCo's mj_fullM against Pinocchio's CRBA, relative to max |M| (two rigid-body codes on
#: the same inertial data: round-off only)
MASS_RTOL = 1e-10
#: free motion over FREE_STEPS steps against pin.aba integrated by semi-implicit Euler at the
#: same step: MuJoCo's Euler / implicitfast without damping is that step, so only round-off
#: (amplified by the motion's sensitivity over 0.1 s) separates them; absolute, in the
#: coordinates' units per unit of their largest magnitude
FREE_TOL = 1e-9
FREE_STEPS = 2000
#: the nut force and Lambda against T / (r Lambda) (one division apart)
FORCE_RTOL = 1e-12
#: accelerations (v_{k+1} - v_k) / h against Plant.forward_dynamics, relative to max |a|
ACC_RTOL = 1e-9
#: nut travel [m] allowed in 0.2 s inside the self-locking band (noslip: an exact stick)
STICK_TRAVEL = 1e-12

ROBOTS = [pytest.param({}, id="paper"), pytest.param({"robot": "ur5"}, id="ur5"),
          pytest.param({"robot": "panda"}, id="panda")]


def _plants(**keys):
    scenario = Scenario(**keys)
    return scenario, MujocoPlant.from_scenario(scenario), build_plant(scenario)


def _random_state(n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, n), rng.normal(size=n)


def _pin_mass(plant, q):
    x, _ = plant.to_nut(q, np.zeros(plant.n))
    m = pin.crba(plant.model, plant.data, plant.arm.configuration(x))
    return np.triu(m) + np.triu(m, 1).T


@pytest.mark.parametrize("keys", ROBOTS)
def test_mass_matrix_equals_pinocchio_crba(keys):
    _, mj, plant = _plants(**keys)
    assert mj.n == plant.n
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-2.0, 2.0, mj.n)
        m_pin = _pin_mass(plant, q)
        np.testing.assert_allclose(mj.mass_matrix(q), m_pin, rtol=0.0,
                                   atol=MASS_RTOL * np.abs(m_pin).max(),
                                   err_msg=f"mj_fullM vs pin.crba (nut coordinates) at q={q}")


@pytest.mark.parametrize("keys", ROBOTS)
@pytest.mark.parametrize("integrator", ["implicitfast", "Euler"])
def test_free_motion_matches_pinocchio_aba(keys, integrator):
    """Zero command (the nut falls freely: F = 0), FREE_STEPS steps from a random state."""
    _, _, plant = _plants(**keys)
    mj = MujocoPlant.from_scenario(Scenario(**keys), integrator=integrator)
    q0, v0 = _random_state(mj.n, 2)
    q0, v0 = plant.from_nut(q0, v0)  # a state of order 1 in nut coordinates
    mj.reset(q0, v0)
    for _ in range(FREE_STEPS):
        mj.advance(np.zeros(mj.n), 1)
    x, xv = plant.to_nut(q0, v0)
    h = mj.timestep
    for _ in range(FREE_STEPS):
        a = pin.aba(plant.model, plant.data, plant.arm.configuration(x), xv, np.zeros(mj.n))
        xv = xv + h * a
        x = x + h * xv
    q_ref, v_ref = plant.from_nut(x, xv)
    assert mj.t == pytest.approx(FREE_STEPS * h, rel=1e-12)
    np.testing.assert_allclose(mj.q, q_ref, rtol=0.0, atol=FREE_TOL * np.abs(q_ref).max(),
                               err_msg=f"{integrator}: positions after free motion")
    np.testing.assert_allclose(mj.v, v_ref, rtol=0.0, atol=FREE_TOL * np.abs(v_ref).max(),
                               err_msg=f"{integrator}: velocities after free motion")


@pytest.mark.parametrize("coordinate", ["screw_angle", "nut_position"])
@pytest.mark.parametrize("nut_speed, torque", [(0.5, 1.0), (-0.5, 1.0), (-0.5, -1.0),
                                                (0.5, -1.0), (0.5, 0.3), (-0.01, 0.3)],
                         ids=["up+", "down+", "down-", "up-", "up-band", "down-band"])
def test_screw_force_and_lambda_by_direction(coordinate, nut_speed, torque):
    """F = T / (r Lambda), Lambda_u moving up, Lambda_d moving down, and the accelerations
    are Pinocchio's for that force."""
    _, mj, plant = _plants(coordinate=coordinate)
    q = np.array([0.1 * plant.scale, 0.3, -0.4])
    v = np.array([nut_speed * plant.scale, 1.0, -0.5])
    u = np.array([torque, 0.2, -0.1])
    mj.reset(q, v)
    mj.advance(u, 1)
    lam = plant.lambda_up if nut_speed >= 0 else plant.lambda_down
    assert mj.lam == lam, f"Lambda moving {'up' if nut_speed >= 0 else 'down'}"
    assert mj.nut_force == pytest.approx(torque / (plant.radius * lam), rel=FORCE_RTOL)
    acc = (mj.v - v) / mj.timestep
    ref = plant.forward_dynamics(q, v, u, lam=lam)
    np.testing.assert_allclose(acc, ref, rtol=0.0, atol=ACC_RTOL * np.abs(ref).max(),
                               err_msg="MuJoCo's accelerations vs Plant.forward_dynamics")


def test_screw_signed_convention_flips_the_gain_moving_down():
    _, mj, plant = _plants(lambda_convention="signed")
    assert plant.lambda_down < 0
    for speed, torque in ((-0.5, 1.0), (-0.5, -1.0), (0.5, 1.0)):
        mj.reset([0.0, 0.0, 0.0], [speed * plant.scale, 0.0, 0.0])
        mj.advance([torque, 0.0, 0.0], 1)
        lam = plant.lambda_up if speed >= 0 else plant.lambda_down
        assert mj.lam == lam
        assert mj.nut_force == pytest.approx(torque / (plant.radius * lam), rel=FORCE_RTOL)


def test_direct_coordinate_applies_the_nut_force():
    _, mj, plant = _plants(coordinate="direct")
    mj.reset([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    mj.advance([50.0, 0.0, 0.0], 1)
    assert mj.nut_force == 50.0
    assert math.isnan(mj.lam)
    assert mj.v[0] == pytest.approx(mj.timestep * (50.0 / plant.total_mass - plant.g),
                                    rel=1e-12)


@pytest.mark.parametrize("coordinate", ["screw_angle", "nut_position"])
def test_self_locking_band_holds_the_nut(coordinate):
    """At rest under T: held for M g r Lambda_d < T < M g r Lambda_u, moving outside."""
    _, mj, plant = _plants(coordinate=coordinate)
    weight = plant.total_mass * plant.g
    low = weight * plant.radius * plant.lambda_down
    high = weight * plant.radius * plant.lambda_up
    steps = round(0.2 / mj.timestep)
    for torque in (1.01 * low, 0.5 * (low + high), 0.99 * high):
        mj.reset([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        mj.advance([torque, 0.0, 0.0], steps)
        travel = mj.q[0] / plant.scale
        assert abs(travel) < STICK_TRAVEL, f"T = {torque} inside the band moved the nut"
        assert mj.nut_force == pytest.approx(weight, rel=1e-9), "the holding force"
        assert mj.lam == plant.lambda_up, "a nut at rest counts as moving up"
    for torque, direction in ((0.99 * low, -1.0), (1.01 * high, 1.0)):
        mj.reset([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        mj.advance([torque, 0.0, 0.0], steps)
        travel = mj.q[0] / plant.scale
        # slipping: the nut accelerates by (T / (r Lambda) - M g) / M
        lam = plant.lambda_up if direction > 0 else plant.lambda_down
        expect = 0.5 * (torque / (plant.radius * lam) - weight) / plant.total_mass * 0.2 ** 2
        assert travel * direction > 0, f"T = {torque} outside the band: no motion"
        assert travel == pytest.approx(expect, rel=1e-3), "the slipping nut's travel"
        assert mj.lam == lam


def test_aided_step_takes_the_lambda_of_the_direction_over_the_step():
    """T < 0 on a nut creeping up: with Lambda_u the step would end moving down, so the step is
    redone with Lambda_d (pinilc.sim.kernel.step's rule); the accelerations are then Lambda_d's."""
    _, mj, plant = _plants()
    q = np.array([0.0, 0.3, -0.4])
    v = np.array([1e-6 * plant.scale, 0.5, 0.2])
    u = np.array([-0.1, 0.0, 0.0])
    mj.reset(q, v)
    mj.advance(u, 1)
    assert mj.v[0] < 0.0
    assert mj.lam == plant.lambda_down
    assert mj.nut_force == pytest.approx(-0.1 / (plant.radius * plant.lambda_down),
                                         rel=FORCE_RTOL)
    ref = plant.forward_dynamics(q, v, u, lam=plant.lambda_down)
    np.testing.assert_allclose((mj.v - v) / mj.timestep, ref, rtol=0.0,
                               atol=ACC_RTOL * np.abs(ref).max(), err_msg="redone step")


def test_a_nut_at_rest_within_rest_speed_reports_lambda_up():
    _, mj, plant = _plants()
    weight = plant.total_mass * plant.g
    torque = weight * plant.radius * 0.5 * (plant.lambda_up + plant.lambda_down)
    mj.reset([0.0, 0.0, 0.0], [-1e-11 * plant.scale, 0.0, 0.0])
    mj.advance([torque, 0.0, 0.0], 1)
    assert abs(mj.v[0]) < 1e-9
    assert mj.lam == plant.lambda_up


def test_urdf_joint_limits_are_not_enforced():
    """UR5's elbow (URDF range +-pi) passes pi as in pinilc's plant, which has no limits."""
    _, mj, plant = _plants(robot="ur5", g=0.0)
    q0 = np.array([0.0, 0.0, 3.1, 0.0, 0.0, 0.0])
    v0 = np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0])
    mj.reset(q0, v0)
    mj.advance(np.zeros(6), 1000)
    x, xv, h = q0.copy(), v0.copy(), mj.timestep
    for _ in range(1000):
        xv = xv + h * pin.aba(plant.model, plant.data, x, xv, np.zeros(6))
        x = x + h * xv
    assert mj.q[2] > math.pi
    np.testing.assert_allclose(mj.q, x, rtol=0.0, atol=FREE_TOL * np.abs(x).max(),
                               err_msg="past the URDF's limit")


#: the MuJoCo nut against pinilc's rule over a stick-slip motion: the same stick and slip
#: decisions give the same trajectory up to round-off (measured 1e-12 rad after 0.5 s)
STICK_SLIP_TOL = 1e-9


@pytest.mark.parametrize("coordinate", ["screw_angle", "nut_position"])
def test_stick_slip_motion_follows_pinilcs_rule(coordinate):
    """T(t) crossing both edges of the band, a disturbance, the arm moving: MuJoCo's stick and
    slip against pinilc.sim.kernel.step's rule (Lambda of the current direction, else the other,
    else
    the nut holds for the step) written here with Plant.forward_dynamics."""
    _, mj, plant = _plants(coordinate=coordinate)
    h = mj.timestep
    q, v, dm = np.array([0.0, 0.2, -0.3]), np.zeros(3), 0.05
    mj.reset(q, v, dm)
    held = 0
    for k in range(round(0.5 / h)):
        t = k * h
        u = np.array([0.34 + 0.2 * math.sin(6.0 * math.pi * t), 0.3 * math.cos(5.0 * t), -0.1])
        up = v[0] >= 0.0
        for is_up in (up, not up):
            lam = plant.lambda_up if is_up else plant.lambda_down
            v_new = v + h * plant.forward_dynamics(q, v, u + dm * math.sin(t), lam=lam)
            if (v_new[0] >= 0.0) == is_up:
                break
        else:
            held += 1
            v_new[0] = 0.0  # the lift is decoupled: the other joints as computed
        v = v_new
        q = q + h * v
        mj.advance(u, 1)
        np.testing.assert_allclose(mj.q, q, rtol=0.0, atol=STICK_SLIP_TOL * plant.scale,
                                   err_msg=f"stick-slip motion at t = {t}")
    assert held > 100, f"the motion held the nut for {held} steps only"


def test_disturbance_adds_dm_sin_t_to_every_command():
    """UR5, zero command: the motion is pin.aba under tau = d_m sin(t_k) on every joint."""
    _, mj, plant = _plants(robot="ur5")
    q0, v0 = _random_state(mj.n, 3)
    dm = 2.5
    mj.reset(q0, v0, disturbance=dm)
    steps = 4000
    mj.advance(np.zeros(mj.n), steps)
    x, xv, h = q0.copy(), v0.copy(), mj.timestep
    for k in range(steps):
        tau = np.full(mj.n, dm * math.sin(k * h))
        xv = xv + h * pin.aba(plant.model, plant.data, x, xv, tau)
        x = x + h * xv
    np.testing.assert_allclose(mj.q, x, rtol=0.0, atol=FREE_TOL * np.abs(x).max(),
                               err_msg="positions under the disturbance")
    mj.reset(q0, v0)  # without it the motion differs
    mj.advance(np.zeros(mj.n), steps)
    assert np.abs(mj.q - x).max() > 1e-6


def test_disturbance_enters_the_screw_torque():
    _, mj, plant = _plants()
    mj.reset([0.0, 0.0, 0.0], [0.5 * plant.scale, 0.0, 0.0], disturbance=0.7)
    mj.advance([1.0, 0.0, 0.0], 100)
    t_last = 99 * mj.timestep  # the last step's start
    torque = 1.0 + 0.7 * math.sin(t_last)
    assert mj.nut_force == pytest.approx(torque / (plant.radius * plant.lambda_up),
                                         rel=FORCE_RTOL)


@pytest.mark.parametrize("keys, scale", [
    pytest.param({}, [0.6, 1.1, 1.6], id="paper"),
    pytest.param({"robot": "ur5"}, [1.3], id="ur5"),
    pytest.param({"robot": "panda"}, [0.7], id="panda")])
def test_plant_mass_scale(keys, scale):
    """The scenario's plant_mass_scale (one number on a robot: the Scenario refuses n numbers
    for n != 3 today, see test_mass_scale_per_joint_follows_with_inertia_scale)."""
    _, mj, plant = _plants(plant_mass_scale=scale, **keys)
    nominal = build_plant(Scenario(**keys))
    q = np.random.default_rng(4).uniform(-1.5, 1.5, mj.n)
    m_pin = _pin_mass(plant, q)
    m_mj = mj.mass_matrix(q)
    np.testing.assert_allclose(m_mj, m_pin, rtol=0.0, atol=MASS_RTOL * np.abs(m_pin).max(),
                               err_msg="MuJoCo's scaled plant vs pinilc's")
    assert np.abs(m_mj - _pin_mass(nominal, q)).max() > 1e-3 * np.abs(m_pin).max(), \
        "plant_mass_scale changed nothing"


@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_mass_scale_per_joint_follows_with_inertia_scale(robot):
    """A different factor per joint: the bodies each joint moves (the Panda's hand and locked
    fingers with joint 7) scaled as Robot.with_inertia_scale does."""
    nominal = build_plant(Scenario(robot=robot))
    scale = np.linspace(0.6, 1.6, nominal.n)
    scaled = Plant(nominal.arm.with_inertia_scale(scale), None)
    mj = MujocoPlant.from_plant(nominal, timestep=1e-3, mass_scale=scale)
    for q in np.random.default_rng(8).uniform(-1.5, 1.5, (3, nominal.n)):
        m_pin = scaled.mass_matrix(q)
        np.testing.assert_allclose(mj.mass_matrix(q), m_pin, rtol=0.0,
                                   atol=MASS_RTOL * np.abs(m_pin).max(),
                                   err_msg=f"per-joint mass scale on {robot} at q={q}")


def test_panda_fingers_locked():
    _, mj, plant = _plants(robot="panda")
    names = tuple(mj.model.joint(i).name for i in range(mj.model.njnt))
    assert names == plant.arm.joint_names and len(names) == 7, names
    assert set(plant.arm.locked) == {"panda_finger_joint1", "panda_finger_joint2"}


LOCK_URDF = """<?xml version="1.0"?>
<robot name="lockable">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.2 0 0"/><mass value="1.1"/>
    <inertia ixx="1e-3" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <link name="b"><inertial><origin xyz="0.1 0.05 0"/><mass value="0.7"/>
    <inertia ixx="2e-3" ixy="1e-4" ixz="0" iyy="0.01" iyz="0" izz="0.011"/></inertial></link>
  <link name="c"><inertial><origin xyz="0.05 0 0.1"/><mass value="0.5"/>
    <inertia ixx="3e-3" ixy="0" ixz="0" iyy="4e-3" iyz="0" izz="5e-3"/></inertial></link>
  <link name="d"><inertial><origin xyz="0.15 0 0"/><mass value="0.4"/>
    <inertia ixx="1e-3" ixy="0" ixz="0" iyy="6e-3" iyz="0" izz="6e-3"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="slide" type="prismatic"><parent link="a"/><child link="b"/>
    <origin xyz="0.4 0 0" rpy="0.3 -0.2 0.1"/><axis xyz="1 1 0"/>
    <limit lower="0.2" upper="0.6" effort="10" velocity="1"/></joint>
  <joint name="bend" type="revolute"><parent link="b"/><child link="c"/>
    <origin xyz="0.2 0 0" rpy="0 0.4 0"/><axis xyz="0 1 1"/>
    <limit lower="0.5" upper="1.5" effort="10" velocity="1"/></joint>
  <joint name="j4" type="revolute"><parent link="c"/><child link="d"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <dynamics damping="0.7" friction="0.4"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
"""


def test_locked_joints_fixed_at_pinocchios_reference(tmp_path):
    """A prismatic and a revolute joint locked mid-range (0.4 m, 1.0 rad: their neutral 0 is
    outside the limits), on tilted axes: M equals Pinocchio's reduced model."""
    path = tmp_path / "lockable.urdf"
    path.write_text(LOCK_URDF, encoding="utf-8")
    robot = Robot.from_urdf(path, lock=["slide", "bend"])
    assert robot.locked == pytest.approx({"slide": 0.4, "bend": 1.0})
    mj = MujocoPlant.from_plant(Plant(robot, None), timestep=1e-3)
    assert mj.n == 2
    assert float(mj.model.dof_damping.max()) == 0.0, "the URDF's damping is not pinilc's"
    assert float(mj.model.dof_frictionloss.max()) == 0.0, "the URDF's friction is not pinilc's"
    for q in np.random.default_rng(5).uniform(-1.0, 1.0, (5, 2)):
        m_pin = robot.mass_matrix(q)
        np.testing.assert_allclose(mj.mass_matrix(q), m_pin, rtol=0.0,
                                   atol=MASS_RTOL * np.abs(m_pin).max(),
                                   err_msg=f"locked joints: M at q={q}")
    wrong = MujocoPlant.from_plant(
        Plant(Robot.from_urdf(path, lock=["slide", "bend"], reference={"slide": 0.2,
                                                                         "bend": 0.5}), None),
        timestep=1e-3)
    assert np.abs(wrong.mass_matrix([0.1, 0.2]) - robot.mass_matrix([0.1, 0.2])).max() > 1e-4


def test_mujoco_urdf_refuses_unknown_locked_joint():
    with pytest.raises(ModelError, match="cannot lock joint 'nope'"):
        mujoco_urdf(LOCK_URDF, {"nope": 0.0})
    with pytest.raises(ModelError, match="not well-formed XML"):
        mujoco_urdf("<robot", {})


def test_gears_are_dof_properties():
    """Armature N^2 J_m (M equals pinilc's), Coulomb friction with a stick, viscous damping."""
    keys = dict(robot="ur5", g=0.0, gear_ratio=[50.0], gear_rotor_inertia=[2e-4],
                gear_coulomb=[0.5], gear_viscous=[0.2])
    _, mj, plant = _plants(**keys)
    np.testing.assert_allclose(mj.model.dof_armature, 50.0 ** 2 * 2e-4, rtol=1e-15)
    np.testing.assert_allclose(mj.model.dof_damping, 0.2, rtol=1e-15)
    np.testing.assert_allclose(mj.model.dof_frictionloss, 0.5, rtol=1e-15)
    q = np.random.default_rng(6).uniform(-1.0, 1.0, 6)
    m_pin = plant.mass_matrix(q)
    np.testing.assert_allclose(mj.mass_matrix(q), m_pin, rtol=0.0,
                               atol=MASS_RTOL * np.abs(m_pin).max(), err_msg="M with armature")
    u = np.zeros(6)
    u[5] = 0.45  # below the Coulomb friction 0.5: the wrist holds
    mj.reset(q, np.zeros(6))
    mj.advance(u, 1000)
    # the wrist's reaction loads the other (held) joints: noslip's iterations leave ~1e-12 rad
    np.testing.assert_allclose(mj.q, q, rtol=0.0, atol=1e-10, err_msg="held by friction")
    u[5] = 0.55
    mj.reset(q, np.zeros(6))
    mj.advance(u, 1000)
    assert mj.q[5] - q[5] > 1e-6, "a torque above the friction moves the wrist"


def test_torque_limit_clips_the_command():
    _, mj, plant = _plants(torque_limit=[0.6, 0.0, 0.0])
    mj.reset([0.0, 0.0, 0.0], [0.5 * plant.scale, 0.0, 0.0])
    mj.advance([10.0, 0.0, 0.0], 1)
    assert mj.nut_force == pytest.approx(0.6 / (plant.radius * plant.lambda_up), rel=FORCE_RTOL)


def test_timestep_and_integrator():
    scenario = Scenario()
    mj = MujocoPlant.from_scenario(scenario)
    assert mj.timestep == scenario.dt and mj.integrator == "implicitfast"
    mj = MujocoPlant.from_scenario(scenario, timestep=1e-4, integrator="RK4")
    assert mj.model.opt.timestep == 1e-4 and mj.integrator == "RK4"
    # the scenario keys mujoco_timestep / mujoco_integrator, where the scenario has them
    object.__setattr__(scenario, "mujoco_timestep", 2e-4)
    object.__setattr__(scenario, "mujoco_integrator", "Euler")
    mj = MujocoPlant.from_scenario(scenario)
    assert mj.timestep == 2e-4 and mj.integrator == "Euler"


def test_rk4_free_motion_close_to_the_euler_reference():
    """RK4 is another discretisation: within O(h) of semi-implicit Euler over 0.1 s."""
    keys = {"robot": "ur5"}
    euler = MujocoPlant.from_scenario(Scenario(**keys))
    rk4 = MujocoPlant.from_scenario(Scenario(**keys), integrator="RK4")
    q0, v0 = _random_state(6, 7)
    for mj in (euler, rk4):
        mj.reset(q0, v0)
        mj.advance(np.zeros(6), FREE_STEPS)
    gap = np.abs(euler.q - rk4.q).max()
    assert 1e-12 < gap < 1e-4, f"RK4 vs Euler after 0.1 s: {gap}"


def test_bad_inputs_raise_pinilc_errors():
    scenario = Scenario()
    mj = MujocoPlant.from_scenario(scenario)
    with pytest.raises(ShapeError, match="`u`"):
        mj.advance([1.0, 2.0], 1)
    with pytest.raises(ShapeError, match="finite"):
        mj.advance([math.nan, 0.0, 0.0], 1)
    for steps in (0, -3, 1.5, True, "2"):
        with pytest.raises(InvalidParameterError, match="`steps`"):
            mj.advance([0.0, 0.0, 0.0], steps)
    with pytest.raises(ShapeError, match="`q`"):
        mj.reset([0.0, math.inf, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ShapeError, match="`v`"):
        mj.reset([0.0, 0.0, 0.0], [0.0, 0.0])
    with pytest.raises(InvalidParameterError, match="`disturbance`"):
        mj.reset([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], disturbance=math.nan)
    with pytest.raises(InvalidParameterError, match="`integrator`"):
        MujocoPlant.from_scenario(scenario, integrator="rk45")
    with pytest.raises(InvalidParameterError, match="`timestep`"):
        MujocoPlant.from_scenario(scenario, timestep=-1e-3)
    with pytest.raises(InvalidParameterError, match="`rotor_inertia`"):
        MujocoPlant.from_scenario(Scenario(rotor_inertia=1e-5))
    assert math.isnan(mj.nut_force) and math.isnan(mj.lam), "nothing applied before a step"


def test_divergence_raises_simulation_error(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warnings to MUJOCO_LOG.TXT here
    mj = MujocoPlant.from_scenario(Scenario(robot="ur5"))
    mj.reset(np.zeros(6), np.zeros(6))
    with pytest.raises(SimulationError, match="diverged"):
        mj.advance(np.full(6, 1e13), 10)


def test_two_plants_run_side_by_side():
    scenario = Scenario()
    a, b = MujocoPlant.from_scenario(scenario), MujocoPlant.from_scenario(scenario)
    a.reset([0.0, 0.1, 0.2], [0.0, 0.0, 0.0])
    b.reset([0.0, 0.1, 0.2], [0.0, 0.0, 0.0])
    a.advance([1.0, 0.1, 0.0], 50)
    b.advance([1.0, 0.1, 0.0], 25)
    b.advance([1.0, 0.1, 0.0], 25)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.v, b.v)


def test_joint_order_is_mapped_by_name():
    """The plant's joint order, not MuJoCo's: a plant with the UR5's joints reversed is the
    UR5 with its coordinates and commands reversed."""
    _, mj, plant = _plants(robot="ur5")
    names = plant.arm.joint_names
    rev = MujocoPlant(plant.arm.urdf_xml, names[::-1], timestep=mj.timestep)
    q, v = _random_state(6, 9)
    u = np.linspace(-2.0, 3.0, 6)
    np.testing.assert_allclose(rev.mass_matrix(q[::-1]), mj.mass_matrix(q)[::-1, ::-1],
                               rtol=0.0, atol=1e-15, err_msg="reversed mass matrix")
    mj.reset(q, v, disturbance=0.3)
    rev.reset(q[::-1], v[::-1], disturbance=0.3)
    mj.advance(u, 200)
    rev.advance(u[::-1], 200)
    np.testing.assert_allclose(rev.q, mj.q[::-1], rtol=0.0, atol=1e-12, err_msg="positions")
    np.testing.assert_allclose(rev.v, mj.v[::-1], rtol=0.0, atol=1e-12, err_msg="velocities")


def test_length_and_friction_mismatch_reach_the_plant():
    """plant_length_scale (the paper arm's URDF) and plant_friction_scale (the Lambdas)."""
    _, mj, plant = _plants(plant_length_scale=[1.2, 0.9], plant_friction_scale=1.3)
    nominal = build_plant(Scenario())
    assert (mj.lambda_up, mj.lambda_down) == (plant.lambda_up, plant.lambda_down)
    assert mj.lambda_up > nominal.lambda_up
    q = np.array([0.1, 0.4, 1.1])
    m_pin = _pin_mass(plant, q)
    np.testing.assert_allclose(mj.mass_matrix(q), m_pin, rtol=0.0,
                               atol=MASS_RTOL * np.abs(m_pin).max(), err_msg="scaled lengths")
    assert np.abs(m_pin - _pin_mass(nominal, q)).max() > 1e-3
