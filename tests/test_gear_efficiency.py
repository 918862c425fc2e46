"""A gear's efficiency by the direction of power: the textbook's worm gear,
the law's forms, the plant's dynamics, the Pinocchio engine's step and the MuJoCo plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pinilc.errors import InvalidParameterError, ScenarioError
from pinilc.model.robots import available_robots
from pinilc.model.transmission import Gear, ScrewNut
from pinilc.sim.plants.build import build_plant
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import run_experiment

HAVE_UR5 = available_robots().get("ur5") is not None
needs_ur5 = pytest.mark.skipif(not HAVE_UR5, reason="example-robot-data missing")
ETA_F, ETA_B = 0.8, 0.6


def shigley_worm(lead_deg, friction, pressure_deg):
    """Shigley's worm-gear efficiencies (worm driving, gear driving), written from the
    textbook's own formulas: (cos phi_n - f tan l) / (cos phi_n + f cot l) and
    (cos phi_n - f cot l) / (cos phi_n + f tan l)."""
    lam, phi = math.radians(lead_deg), math.radians(pressure_deg)
    t, c, f = math.tan(lam), math.cos(phi), friction
    return (c - f * t) / (c + f / t), (c - f / t) / (c + f * t)


@pytest.mark.parametrize("lead, friction, pressure", [
    (10.0, 0.05, 20.0), (25.0, 0.1, 14.5), (5.0, 0.02, 0.0), (40.0, 0.3, 25.0)])
def test_a_worm_gear_has_the_textbook_efficiencies(lead, friction, pressure):
    gear = Gear.worm(40.0, lead, friction, pressure)
    forward, backward = shigley_worm(lead, friction, pressure)
    assert gear.efficiency_forward == pytest.approx(forward, rel=1e-12)
    assert gear.efficiency_backward == pytest.approx(backward, rel=1e-12)
    # a square-thread worm (phi_n = 0): tan(l) / tan(l + phi) and tan(l - phi) / tan(l)
    if pressure == 0.0:
        lam, phi = math.radians(lead), math.atan(friction)
        assert gear.efficiency_forward == pytest.approx(math.tan(lam) / math.tan(lam + phi),
                                                        rel=1e-12)
        assert gear.efficiency_backward == pytest.approx(math.tan(lam - phi) / math.tan(lam),
                                                         rel=1e-12)


def test_a_worm_is_the_screw_and_a_self_locking_one_is_refused():
    """The worm's efficiencies are the screw's (one eq. (4)): the same geometry as a ScrewNut
    gives efficiency_up / efficiency_down."""
    lam = math.radians(12.0)
    screw = ScrewNut(pitch=2 * math.pi * 0.01 * math.tan(lam), radius=0.01,
                     thread_angle=math.degrees(math.atan(math.tan(math.radians(20.0))
                                                         / math.cos(lam))),
                     friction=0.08, lead_angle_mode="exact")
    gear = Gear.worm(30.0, 12.0, 0.08, 20.0)
    assert gear.efficiency_forward == pytest.approx(screw.efficiency_up, rel=1e-12)
    assert gear.efficiency_backward == pytest.approx(screw.efficiency_down, rel=1e-12)
    with pytest.raises(InvalidParameterError, match="self-locking"):
        Gear.worm(30.0, 3.0, 0.1)  # tan(3 deg) = 0.052 < f: no load back-drives it
    for bad in (0.0, -0.1, 1.5, float("nan"), True):
        with pytest.raises(InvalidParameterError, match=r"\(0, 1\]"):
            Gear(10.0, efficiency_backward=bad)


def test_the_joint_receives_eta_f_u_driven_and_u_over_eta_b_back_driven():
    gear = Gear(50.0, efficiency_forward=ETA_F, efficiency_backward=ETA_B)
    u = np.array([2.0, 2.0, -2.0, -2.0, 2.0, 0.0])
    v = np.array([1.0, -1.0, 1.0, -1.0, 0.0, 1.0])
    expect = np.array([ETA_F * 2, 2 / ETA_B, -2 / ETA_B, -ETA_F * 2, ETA_F * 2, 0.0])
    np.testing.assert_allclose(gear.transmitted(u, v), expect, rtol=1e-15)
    np.testing.assert_allclose(gear.command_for(gear.transmitted(u, v), v), u, rtol=1e-15)
    # off rest the law is the split the MuJoCo plant applies: a gain and a Coulomb friction
    moving = v != 0
    split = ((1 - gear.efficiency_linear) * u
             - gear.efficiency_coulomb * np.abs(u) * np.sign(v))
    np.testing.assert_allclose(gear.transmitted(u, v)[moving], split[moving], rtol=1e-15)
    assert Gear(5.0).lossless and not gear.lossless
    np.testing.assert_array_equal(Gear(5.0).transmitted(u, v), u)


def test_a_gear_never_makes_power():
    """(u - tau_joint) q' >= 0: the loss dissipates, whatever the signs, for any efficiencies."""
    rng = np.random.default_rng(3)
    u, v = rng.normal(size=2000), rng.normal(size=2000)
    for eta_f, eta_b in rng.uniform(0.05, 1.0, (20, 2)):
        gear = Gear(10.0, efficiency_forward=eta_f, efficiency_backward=eta_b)
        assert gear.efficiency_coulomb >= 0.0
        assert np.all((u - gear.transmitted(u, v)) * v >= -1e-15)


@needs_ur5
def test_the_plant_model_applies_the_efficiency():
    sc = Scenario.paper().replace(robot="ur5", gear_ratio=[50.0],
                                  gear_efficiency_forward=[ETA_F],
                                  gear_efficiency_backward=[ETA_B], g=0.0)
    plant, lossless = build_plant(sc), build_plant(sc.replace(
        gear_efficiency_forward=[1.0], gear_efficiency_backward=[1.0]))
    assert plant.has_efficiency and not lossless.has_efficiency
    q = np.random.default_rng(1).uniform(-1, 1, 6)
    v = np.array([1.0, -1.0, 0.5, -0.5, 2.0, -2.0])
    u = np.array([1.0, 1.0, -1.0, -1.0, -3.0, -3.0])
    gain = np.where(u * v > 0, ETA_F, 1 / ETA_B)
    np.testing.assert_allclose(plant.forward_dynamics(q, v, u),
                               lossless.forward_dynamics(q, v, gain * u), rtol=1e-12)
    a = plant.forward_dynamics(q, v, u)
    np.testing.assert_allclose(plant.inverse_dynamics(q, v, a), u, rtol=1e-12, atol=1e-12)


def test_an_efficiency_needs_a_gear_and_a_number_in_the_unit_interval():
    with pytest.raises(ScenarioError, match="no gear"):
        Scenario.paper().replace(robot="ur5" if HAVE_UR5 else "paper",
                                 gear_efficiency_forward=[0.9])
    with pytest.raises(ScenarioError, match=r"\(0, 1\]"):
        Scenario.paper().replace(gear_ratio=[0.0, 10.0, 10.0], gear_efficiency_backward=[0.0])


def _geared(**kw):
    kw = dict(robot="ur5", gear_ratio=[50.0], gear_efficiency_forward=[ETA_F],
              gear_efficiency_backward=[ETA_B], controller="pd", iterations=1, duration=1.0,
              dt=1e-3, disturbance_amplitude=0.0, output_rate=1000.0) | kw
    return Scenario.paper().replace(**kw)


@needs_ur5
def test_a_lossless_gear_takes_no_efficiency_path():
    """Efficiencies of 1 (the default) leave the plant without an efficiency (the engine's and
    the model's efficiency code is skipped, so the default numbers cannot move: the geared
    UR5 case of benchmarks/numbers_matrix.py is bit-identical to the code without efficiencies) and
    the gain is exactly 1 for every sign of u and q'."""
    plant = build_plant(_geared(gear_efficiency_forward=[1.0], gear_efficiency_backward=[1.0]))
    assert plant.gears and not plant.has_efficiency
    u = np.array([2.0, -2.0, 2.0, -2.0, 0.0, 1.0])
    v = np.array([1.0, 1.0, -1.0, -1.0, 1.0, 0.0])
    assert np.array_equal(plant.gear_gain(u, v), np.ones(6))


@needs_ur5
@pytest.mark.parametrize("control_rate", [None, 1000.0], ids=["continuous", "sampled"])
def test_the_engine_and_mujoco_agree_on_a_lossy_gear(control_rate):
    """PD on the UR5 with lossy gears on every joint: the Pinocchio engine's step (the
    efficiency at the step's start) against the MuJoCo plant (the efficiency's split in its
    friction constraint, the command of the same step) in pinilc's loop; both far from the
    lossless run. The sampled regime is the servo loop MuJoCo runs."""
    pytest.importorskip("mujoco")
    from pinilc.sim.plants.mujoco_plant import MujocoPlant
    from pinilc.sim.runtime.controller import ServoController
    from pinilc.sim.runtime.loop import run_loop

    sc = _geared(control_rate=1000.0, dt=1e-4)
    regime = sc if control_rate else sc.replace(control_rate=None)
    sim = run_experiment(regime)
    mj = run_loop(ServoController.from_scenario(sc), MujocoPlant.from_scenario(sc))
    lossless = run_experiment(regime.replace(gear_efficiency_forward=[1.0],
                                             gear_efficiency_backward=[1.0]))
    assert sim.ok and mj.status == "ok", mj.message
    e_sim, e_mj, e_0 = (ex.trials[0].max_abs_e for ex in (sim, mj, lossless))
    # the loss is seen: every joint's error moves by more than 5 % from the lossless run ...
    assert np.all(np.abs(e_sim - e_0) > 0.05 * e_0), (e_sim, e_0)
    # ... and the two plants agree on it within 0.2 % of the error (measured: 0.05 % at most)
    np.testing.assert_allclose(e_sim, e_mj, rtol=2e-3)


@needs_ur5
def test_each_trial_starts_without_a_command_before_it():
    """The efficiency reads the command of the step before; at a trial's first step there is
    none (step.start zeroes W.u), so PD trials without a disturbance repeat bit for bit
    (before, the second trial's first step used the first trial's last command)."""
    exp = run_experiment(_geared(iterations=2, duration=0.2))
    assert exp.ok
    np.testing.assert_array_equal(exp.trials[0].q, exp.trials[1].q)
    np.testing.assert_array_equal(exp.trials[0].tau, exp.trials[1].tau)
