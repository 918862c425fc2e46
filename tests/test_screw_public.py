"""The screw's physics as public functions a user's own simulator loop calls.

``pinilc.model.transmission.screw_force_coefficients`` / ``screw_nut_force`` /
``self_locking_band`` and ``Plant.nut_force_split`` (with ``Plant.to_nut`` / ``from_nut``, the
coordinate map) are what :class:`pinilc.sim.plants.mujoco_plant.MujocoPlant` applies to the screw
joint: checked bit for bit against it, and against eq. (3) (``ScrewNut.nut_force``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pinilc.model.transmission import (
    ScrewNut,
    screw_force_coefficients,
    screw_nut_force,
    self_locking_band,
)
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import build_plant

mujoco = pytest.importorskip("mujoco")

from pinilc.sim.plants.mujoco_plant import MujocoPlant  # noqa: E402
from pinilc.sim.plants.simulator_urdf import mujoco_urdf  # noqa: E402

#: the split a T / r - (b T / r) sgn(x') against T / (r Lambda) (a few roundings apart)
SPLIT_RTOL = 1e-12
TORQUES = (-0.3, -1e-3, 0.0, 0.1, 0.228, 0.33, 0.45, 0.6, 2.0)


def _user_model(plant, timestep):
    """A raw MjModel of the plant's URDF set up as a user would for the screw (the settings
    MujocoPlant uses: no contacts or limits, the URDF's joint friction replaced, a nearly hard
    friction constraint and the noslip solver)."""
    arm = plant.arm
    model = mujoco.MjModel.from_xml_string(mujoco_urdf(arm.urdf_xml, arm.locked))
    model.opt.timestep = timestep
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    model.opt.gravity[:] = (0.0, 0.0, -plant.g)
    model.opt.disableflags |= (mujoco.mjtDisableBit.mjDSBL_CONTACT
                               | mujoco.mjtDisableBit.mjDSBL_LIMIT
                               | mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.dof_armature[:] = 0.0
    model.dof_solref[:] = (2.0 * timestep / 0.9999, 1.0)
    model.dof_solimp[:] = (0.9999, 0.9999, 0.001, 0.5, 2.0)
    model.opt.noslip_iterations = 50
    model.opt.noslip_tolerance = 1e-12
    dadr = np.array([model.joint(name).dofadr[0] for name in arm.joint_names])
    qadr = np.array([model.joint(name).qposadr[0] for name in arm.joint_names])
    return model, mujoco.MjData(model), qadr, dadr


@pytest.mark.parametrize("lambdas", [None, (0.3064, 0.1428), (0.2067, -0.1047)],
                         ids=["eq4", "quoted", "signed"])
@pytest.mark.parametrize("torque", TORQUES)
@pytest.mark.parametrize("velocity", [1.0, -1.0])
def test_the_split_is_eq3_by_the_direction(lambdas, torque, velocity):
    screw = ScrewNut.paper()
    lam_u, lam_d = (screw.lambda_up, screw.lambda_down) if lambdas is None else lambdas
    a, b = screw_force_coefficients(lam_u, lam_d)
    assert 1.0 / lam_u == pytest.approx(a - b, rel=SPLIT_RTOL)
    assert 1.0 / lam_d == pytest.approx(a + b, rel=SPLIT_RTOL)
    force, friction = screw_nut_force(torque, screw.radius, lam_u, lam_d, velocity)
    assert friction >= 0.0
    expected = torque / (screw.radius * (lam_u if velocity >= 0.0 else lam_d))
    # sliding, the friction opposes the motion: F = force - friction sgn(x')
    assert force - friction * math.copysign(1.0, velocity) == pytest.approx(
        expected, rel=SPLIT_RTOL, abs=1e-300)
    if lambdas is None:
        assert force - friction * math.copysign(1.0, velocity) == pytest.approx(
            screw.nut_force(torque, velocity), rel=SPLIT_RTOL, abs=1e-300)


def test_self_locking_band_is_the_weights_torques():
    plant = build_plant(Scenario())
    load = plant.total_mass * plant.g
    low, high = self_locking_band(load, plant.radius, plant.lambda_up, plant.lambda_down)
    assert low == pytest.approx(plant.joint1_gravity(plant.lambda_down), rel=1e-14)
    assert high == pytest.approx(plant.joint1_gravity(plant.lambda_up), rel=1e-14)
    assert (round(low, 3), round(high, 3)) == (0.228, 0.450)
    # at both edges the applied force and the whole friction balance the weight
    for torque, sign in ((low, 1.0), (high, -1.0)):  # friction up at the low edge
        force, friction = plant.nut_force_split(torque)
        assert force + sign * friction == pytest.approx(load, rel=1e-12)


@pytest.mark.parametrize("coordinate", ["screw_angle", "nut_position"])
@pytest.mark.parametrize("torque", TORQUES)
def test_what_mujoco_plant_applies_is_nut_force_split(coordinate, torque):
    scenario = Scenario(coordinate=coordinate)
    plant, mj = build_plant(scenario), MujocoPlant.from_scenario(scenario)
    tj, dof = plant.tj, int(mj._dadr[plant.tj])
    assert (mj._a, mj._b) == screw_force_coefficients(plant.lambda_up, plant.lambda_down)
    # moving up fast: an aided step (b T < 0) keeps its direction, no redo
    q, v = np.array([0.1, 0.2, -0.3]), np.zeros(3)
    v[tj] = plant.from_nut(np.zeros(3), np.array([0.05, 0.0, 0.0]))[1][tj]
    mj.reset(q, v)
    u = np.array([0.0, 0.4, 0.1])
    u[tj] = torque
    nut_velocity = float(mj.data.qvel[dof])
    mj.advance(u, 1)
    force, friction = plant.nut_force_split(torque, nut_velocity)
    assert float(mj.data.qfrc_applied[dof]) == force
    assert float(mj.model.dof_frictionloss[dof]) == friction
    assert (force, friction) == screw_nut_force(torque, plant.radius, plant.lambda_up,
                                                plant.lambda_down, nut_velocity)


def test_direct_splits_into_the_force_itself():
    plant = build_plant(Scenario(coordinate="direct"))
    assert plant.nut_force_split(-12.5, 1.0) == (-12.5, 0.0)
    assert plant.nut_force_split(130.0, -1.0) == (130.0, 0.0)


@pytest.mark.parametrize("coordinate", ["screw_angle", "nut_position", "direct"])
def test_the_coordinate_map_is_mujoco_plants(coordinate):
    scenario = Scenario(coordinate=coordinate)
    plant, mj = build_plant(scenario), MujocoPlant.from_scenario(scenario)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v = rng.uniform(-2.0, 2.0, 3), rng.normal(size=3)
        mj.reset(q, v)
        x, xv = plant.to_nut(q, v)
        assert np.array_equal(mj.data.qpos[mj._qadr], x)
        assert np.array_equal(mj.data.qvel[mj._dadr], xv)
        y, yv = plant.from_nut(mj.data.qpos[mj._qadr], mj.data.qvel[mj._dadr])
        assert np.array_equal(mj.q, y) and np.array_equal(mj.v, yv)


def test_a_users_mj_step_loop_reproduces_mujoco_plant_bit_for_bit():
    """The screw arm in ``screw_angle``: a raw MjModel from the URDF, the user's loop (the
    coordinate map and the nut's force and friction from the public functions, per mj_step)
    against MujocoPlant.advance under the same commands, across the self-locking band."""
    scenario = Scenario(dt=1e-4)
    plant, mj = build_plant(scenario), MujocoPlant.from_scenario(scenario)
    model, data, qadr, dadr = _user_model(plant, scenario.dt)
    nut = int(dadr[plant.tj])
    q0, v0 = np.array([0.5, 0.3, -0.2]), np.array([2.0, 0.0, 0.1])
    mj.reset(q0, v0)
    data.qpos[qadr], data.qvel[dadr] = plant.to_nut(q0, v0)
    rng = np.random.default_rng(4)
    moved = []
    for k in range(300):
        u = rng.normal(scale=0.5, size=3)
        u[plant.tj] = (0.33, 0.1, 0.6)[k // 100]  # inside, below, above the band
        mj.advance(u, 10)
        data.qfrc_applied[dadr] = u
        for _ in range(10):
            data.qfrc_applied[nut], model.dof_frictionloss[nut] = plant.nut_force_split(
                u[plant.tj], data.qvel[nut])
            mujoco.mj_step(model, data)
        q, v = plant.from_nut(data.qpos[qadr], data.qvel[dadr])
        assert np.array_equal(q, mj.q) and np.array_equal(v, mj.v), k
        moved.append(float(data.qpos[qadr[plant.tj]]))
    # the nut's travel [m] over the last 50 periods of each phase: held inside the band only
    held, down, up = (np.ptp(moved[i + 50:i + 100]) for i in (0, 100, 200))
    assert held < 1e-12 and down > 1e-3 and up > 1e-3, (held, down, up)
    assert moved[199] < moved[150] and moved[299] > moved[250]
