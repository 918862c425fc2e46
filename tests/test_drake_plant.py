"""The Drake plant (pinilc.sim.plants.drake_plant): the scenario's true plant in a second
independent simulator, driven by pinilc.ServoController through run_loop as MuJoCo's is.

Its references are Pinocchio's CRBA / RNEA / ABA (the rigid-body dynamics), the MuJoCo plant
(the same experiments on another simulator) and pinilc's own plant (what MuJoCo cannot model).
"""

from __future__ import annotations

import sys

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("pydrake")
pytest.importorskip("mujoco")

from pinilc.errors import InvalidParameterError, OptionalDependencyError  # noqa: E402
from pinilc.model.robots import available_robots  # noqa: E402
from pinilc.sim.plants.drake_plant import DrakePlant  # noqa: E402
from pinilc.sim.results.experiment import Experiment  # noqa: E402
from pinilc.sim.scenario import Scenario  # noqa: E402
from pinilc.sim.simulate import build_plant, run_experiment  # noqa: E402

#: Drake's mass matrix and bias against Pinocchio's, relative to their largest magnitude (two
#: rigid-body codes on the same inertial data: round-off only)
DYNAMICS_RTOL = 1e-9
#: free motion against pin.aba integrated by semi-implicit Euler at the same step
FREE_TOL = 1e-9
#: max|e_j| of every iteration on Drake against the same run on MuJoCo (or the built-in plant)
AGREEMENT = 0.05

needs_ur5 = pytest.mark.skipif(available_robots().get("ur5") is None,
                               reason="example-robot-data missing")
ROBOTS = [pytest.param({"coordinate": "direct"}, id="paper-direct"),
          pytest.param({"robot": "ur5"}, id="ur5", marks=needs_ur5)]


def _pin(plant, q, v):
    x = plant.arm.configuration(q)
    m = pin.crba(plant.model, plant.data, x)
    m = np.triu(m) + np.triu(m, 1).T
    return m, pin.rnea(plant.model, plant.data, x, v, np.zeros(plant.n)).copy()


@pytest.mark.parametrize("keys", ROBOTS)
def test_mass_matrix_and_bias_equal_pinocchio(keys):
    scenario = Scenario(**keys)
    drake, plant = DrakePlant.from_scenario(scenario), build_plant(scenario)
    assert drake.n == plant.n
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, v = rng.uniform(-2.0, 2.0, plant.n), rng.normal(size=plant.n)
        m_pin, b_pin = _pin(plant, q, v)
        np.testing.assert_allclose(drake.mass_matrix(q), m_pin, rtol=0.0,
                                   atol=DYNAMICS_RTOL * np.abs(m_pin).max(),
                                   err_msg=f"CalcMassMatrix vs pin.crba at q={q}")
        np.testing.assert_allclose(drake.bias(q, v), b_pin, rtol=0.0,
                                   atol=DYNAMICS_RTOL * np.abs(b_pin).max(),
                                   err_msg=f"CalcBiasTerm - gravity vs pin.rnea at q={q}")


@pytest.mark.parametrize("keys", ROBOTS)
def test_free_motion_matches_pinocchio_aba(keys):
    scenario = Scenario(**keys)
    drake, plant = DrakePlant.from_scenario(scenario), build_plant(scenario)
    rng = np.random.default_rng(2)
    q0, v0 = rng.uniform(-1.0, 1.0, plant.n), rng.normal(size=plant.n)
    drake.reset(q0, v0)
    steps = 1000
    drake.advance(np.zeros(plant.n), steps)
    x, xv, h = q0.copy(), v0.copy(), drake.timestep
    for _ in range(steps):
        xv = xv + h * pin.aba(plant.model, plant.data, plant.arm.configuration(x), xv,
                              np.zeros(plant.n))
        x = x + h * xv
    assert drake.t == pytest.approx(steps * h, rel=1e-12)
    np.testing.assert_allclose(drake.q, x, rtol=0.0, atol=FREE_TOL * np.abs(x).max())
    np.testing.assert_allclose(drake.v, xv, rtol=0.0, atol=FREE_TOL * np.abs(xv).max())


def _runs(keys, plants=("mujoco", "drake")):
    out = {}
    for plant in plants:
        ex = run_experiment(Scenario.paper().replace(plant=plant, **keys))
        assert ex.status == "ok", (plant, ex.message)
        out[plant] = ex
    return out


def _agree(ref, other, tol=AGREEMENT):
    assert len(ref.trials) == len(other.trials)
    worst = []
    for a, b in zip(ref.trials, other.trials, strict=True):
        rel = np.abs(b.max_abs_e - a.max_abs_e) / a.max_abs_e
        worst.append(float(rel.max()))
        assert np.all(rel < tol), (a.iteration, a.max_abs_e, b.max_abs_e)
    return worst


@needs_ur5
@pytest.mark.parametrize("controller", ["pd", "adaptive_ilc"])
def test_ur5_on_drake_agrees_with_mujoco(controller):
    """The same servo loop on two independent simulators: every iteration's max|e_j|."""
    keys = dict(robot="ur5", controller=controller, control_rate=1000.0, servo_law="implicit",
                iterations=3, duration=1.0, dt=1e-4, disturbance_amplitude=0.0)
    runs = _runs(keys)
    assert runs["drake"].plant == "drake"
    _agree(runs["mujoco"], runs["drake"])
    if controller == "adaptive_ilc":  # it learns on Drake too
        e = np.array([tr.max_abs_e for tr in runs["drake"].trials])
        assert np.all(e[-1] * 2.0 < e[0]), e


@pytest.mark.parametrize("coordinate", ["direct", "nut_position"])
def test_the_paper_arm_runs_on_drake(coordinate, tmp_path):
    """Two iterations through run_experiment (``plant = "drake"``), with the seeded
    disturbance; the result saves and loads back naming Drake."""
    sc = Scenario.paper().replace(plant="drake", coordinate=coordinate, duration=1.0,
                                  dt=1e-4, iterations=2, control_rate=1000.0,
                                  servo_law="implicit")
    ex = run_experiment(sc)
    assert ex.status == "ok", ex.message
    assert ex.plant == "drake" and len(ex.trials) == 2
    ex.save(tmp_path / "run")
    back = Experiment.load(tmp_path / "run")
    assert back.plant == "drake" and back.engine == ex.engine
    np.testing.assert_array_equal(back.trials[-1].q, ex.trials[-1].q)
    lam = ex.trials[-1].lam
    if coordinate == "direct":
        assert np.all(np.isnan(lam))
    else:  # Lambda of the nut's direction after the first sample (NaN before a step)
        plant = build_plant(sc)
        assert np.isnan(lam[0]) and lam[1:].size
        assert set(np.unique(lam[1:])) <= {plant.lambda_up, plant.lambda_down}


@pytest.mark.parametrize("coordinate", ["nut_position", "screw_angle"])
def test_screw_self_locking_band_and_lambda_by_direction(coordinate):
    """Inside M g r Lambda_d <= T <= M g r Lambda_u the nut holds (its joint locked each step,
    the holding force M g); outside it moves with F = T / (r Lambda) of its direction."""
    sc = Scenario(coordinate=coordinate)
    plant = build_plant(sc)
    drake = DrakePlant.from_scenario(sc)
    mg = plant.total_mass * plant.g
    low, high = mg * plant.radius * plant.lambda_down, mg * plant.radius * plant.lambda_up
    for torque, moves in ((1.02 * low, 0), (0.5 * (low + high), 0), (0.98 * high, 0),
                          (1.05 * high, 1), (0.95 * low, -1)):
        drake.reset(np.array([0.0, 0.3, -0.2]), np.zeros(3))
        drake.advance(np.array([torque, 0.0, 0.0]), 2000)
        if moves == 0:
            assert drake.q[0] == 0.0 and drake.v[0] == 0.0
            assert drake.nut_force == pytest.approx(mg, rel=1e-9)
        else:
            assert np.sign(drake.v[0]) == moves
            lam = plant.lambda_up if moves > 0 else plant.lambda_down
            assert drake.lam == lam
            assert drake.nut_force == pytest.approx(torque / (plant.radius * lam), rel=1e-12)


@needs_ur5
def test_plant_only_friction_and_payload_match_mujoco_and_builtin():
    """plant_damping (joint damping), plant_coulomb (explicit -Fc sgn(q')), a payload (a
    welded body): a PD trial on Drake against MuJoCo and pinilc's own plant."""
    base = dict(robot="ur5", controller="pd", control_rate=1000.0, servo_law="implicit",
                iterations=1, duration=0.5, dt=1e-4, disturbance_amplitude=0.0)
    for extra in (dict(plant_damping=(2.0, 3.0, 1.0, 0.5, 0.5, 0.2)),
                  dict(plant_coulomb=(1.0, 2.0, 1.0, 0.3, 0.3, 0.1)),
                  dict(plant_payload_mass=1.5, plant_payload_com=(0.0, 0.05, 0.1))):
        runs = _runs({**base, **extra}, ("builtin", "mujoco", "drake"))
        _agree(runs["mujoco"], runs["drake"])
        _agree(runs["builtin"], runs["drake"])
        plain = run_experiment(Scenario.paper().replace(plant="drake", **base))
        assert not np.allclose(plain.trials[0].max_abs_e, runs["drake"].trials[0].max_abs_e,
                               rtol=1e-3), f"{extra} changed nothing"


def test_damping_on_the_paper_arm_matches():
    keys = dict(coordinate="direct", controller="pd", control_rate=1000.0,
                servo_law="implicit", iterations=2, duration=0.5, dt=1e-4,
                plant_damping=(20.0, 0.5, 0.3))
    runs = _runs(keys, ("builtin", "mujoco", "drake"))
    _agree(runs["mujoco"], runs["drake"])
    _agree(runs["builtin"], runs["drake"])


@needs_ur5
def test_gears_and_mass_scale_match_mujoco():
    base = dict(robot="ur5", controller="pd", control_rate=1000.0, servo_law="implicit",
                iterations=1, duration=0.5, dt=1e-4, disturbance_amplitude=0.0)
    gears = dict(gear_ratio=(50.0,), gear_rotor_inertia=(1e-5,), gear_viscous=(0.5,),
                 gear_coulomb=(0.2,), gear_efficiency_forward=(0.9,),
                 gear_efficiency_backward=(0.8,))
    for extra in (gears, dict(plant_mass_scale=1.2)):
        runs = _runs({**base, **extra})
        _agree(runs["mujoco"], runs["drake"])


def test_rotor_inertia_matches_the_builtin_plant():
    """What MuJoCo refuses: the rotor J as the nut's reflected inertia J / (r^2 Lambda
    tan(delta)), Lambda of the step's direction."""
    keys = dict(coordinate="nut_position", rotor_inertia=1e-4, control_rate=1000.0,
                servo_law="implicit", iterations=2, duration=0.5, dt=1e-4)
    runs = _runs(keys, ("builtin", "drake"))
    _agree(runs["builtin"], runs["drake"])
    drake = DrakePlant.from_scenario(Scenario(coordinate="nut_position", rotor_inertia=1e-4))
    plain = DrakePlant.from_scenario(Scenario(coordinate="nut_position"))
    q = np.array([0.0, 0.3, -0.2])
    plant = build_plant(Scenario(coordinate="nut_position"))
    added = 1e-4 / (plant.radius ** 2 * plant.lambda_up * plant.screw.tan_lead)
    assert drake.mass_matrix(q)[0, 0] - plain.mass_matrix(q)[0, 0] == pytest.approx(added)


@needs_ur5
def test_refusals_name_the_key():
    with pytest.raises(InvalidParameterError, match="plant_length_scale"):
        DrakePlant.from_scenario(Scenario(robot="ur5", plant_length_scale=1.1))
    with pytest.raises(InvalidParameterError, match="approximation"):
        DrakePlant.from_scenario(Scenario(), approximation="euler")
    with pytest.raises(InvalidParameterError, match="rotor_inertia"):
        DrakePlant.from_scenario(Scenario(coordinate="nut_position", rotor_inertia=1e-4,
                                          lambda_convention="signed"))


def test_missing_drake_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pydrake.multibody.plant", None)
    with pytest.raises(OptionalDependencyError, match=r"pinilc\[drake\]"):
        run_experiment(Scenario.paper().replace(plant="drake", control_rate=1000.0,
                                                servo_law="implicit"))


@pytest.mark.skipif(available_robots().get("panda") is None, reason="example-robot-data missing")
def test_mass_scale_per_joint_follows_with_inertia_scale():
    """The bodies a joint moves (welded ones included: the Panda's locked fingers) scaled by
    its factor, as Robot.with_inertia_scale scales Pinocchio's."""
    plant = build_plant(Scenario(robot="panda"))
    scale = np.linspace(0.7, 1.3, plant.n)
    drake = DrakePlant.from_plant(plant, timestep=1e-4, mass_scale=scale)
    scaled = plant.arm.with_inertia_scale(scale)
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = rng.uniform(-2.0, 2.0, plant.n)
        m = pin.crba(scaled.model, scaled.data, scaled.configuration(q))
        m = np.triu(m) + np.triu(m, 1).T
        np.testing.assert_allclose(drake.mass_matrix(q), m, rtol=0.0,
                                   atol=DYNAMICS_RTOL * np.abs(m).max())
