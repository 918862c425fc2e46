"""What only the simulated plant has: joint damping and Coulomb friction, a payload.

``plant_damping``, ``plant_coulomb``, ``plant_payload_mass`` and ``plant_payload_com`` perturb
the true plant (:func:`pinilc.sim.plants.build.build_plant`) and never the nominal model the
controller believes in. References: Pinocchio's RNEA / CRBA on a model to which the payload is
added by hand, and MuJoCo's passive forces and mass matrix.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pinilc.errors import InvalidParameterError, ScenarioError
from pinilc.model.robot import PAYLOAD_RADIUS
from pinilc.model.robots import available_robots, load_robot
from pinilc.sim.engines import compiled_refusal, select_engine
from pinilc.sim.plants.build import build_plant
from pinilc.sim.scenario import SCENARIO_KEYS, Scenario

needs_ur5 = pytest.mark.skipif(available_robots().get("ur5") is None,
                               reason="example-robot-data missing")

KEYS = ("plant_damping", "plant_coulomb", "plant_payload_mass", "plant_payload_com")
#: a UR5 plant with every plant-only key set (one number per joint, or one for all)
UR5_KEYS = dict(robot="ur5", plant_damping=[0.5, 0.4, 0.3, 0.2, 0.1, 0.05], plant_coulomb=0.2,
                plant_payload_mass=1.5, plant_payload_com=(0.02, -0.03, 0.08))
#: the paper's arm with every key: on joint 1 (the nut) in N s/m and N
PAPER_KEYS = dict(plant_damping=[30.0, 0.5, 0.2], plant_coulomb=[5.0, 0.1, 0.0],
                  plant_payload_mass=1.0, plant_payload_com=(0.28, 0.0, -0.01))


def _hand_payload(model, mass, com):
    """``model`` (a copy) with the payload added by hand to its last joint's inertia."""
    m = model.copy()
    j = m.njoints - 1
    m.inertias[j] = m.inertias[j] + pin.Inertia(
        mass, np.array(com, dtype=float), np.eye(3) * 0.4 * mass * PAYLOAD_RADIUS ** 2)
    return m


# ------------------------------------------------------------------ (1) the keys
def test_the_keys_are_declared_once_in_the_plant_table():
    for key in KEYS:
        spec = SCENARIO_KEYS[key]
        assert spec.table == "plant" and spec.doc and spec.unit, key
    assert SCENARIO_KEYS["plant_damping"].kind == SCENARIO_KEYS["plant_coulomb"].kind == "joints"
    assert SCENARIO_KEYS["plant_payload_com"].length == 3
    s = Scenario.paper()
    assert (s.plant_damping, s.plant_coulomb) == ((0.0,), (0.0,))
    assert s.plant_payload_mass == 0.0 and s.plant_payload_com == (0.0, 0.0, 0.0)
    assert not s.mismatched and s.plant_only == ()


@pytest.mark.parametrize("keys", [pytest.param(PAPER_KEYS, id="paper"),
                                  pytest.param(UR5_KEYS, id="ur5", marks=needs_ur5)])
def test_the_keys_parse_and_round_trip_through_toml(keys):
    s = Scenario.paper().replace(**keys)
    assert s.mismatched
    assert set(s.plant_only) == {"plant_damping", "plant_coulomb", "plant_payload_mass"}
    back = Scenario.from_toml_string(s.to_toml())
    assert back == s
    for key in KEYS:
        assert getattr(back, key) == getattr(s, key)
    # grouped in their table, and as --set overrides
    table = {"plant": {k: getattr(s, k) for k in KEYS}}
    if "robot" in keys:
        table["robot"] = {"robot": "ur5"}
    assert Scenario.from_dict(table) == s
    over = Scenario.paper().with_overrides(
        [f"{k}={v!r}".replace("(", "[").replace(")", "]") for k, v in keys.items()
         if k != "robot"] + ([f"robot={keys['robot']!r}"] if "robot" in keys else []))
    assert over == s
    # one number is every joint's
    n = 6 if "robot" in keys else 3
    assert len(s.per_joint("plant_coulomb", n)) == n


@pytest.mark.parametrize("key, value, allowed", [
    ("plant_damping", -0.1, r">= 0 \[N m s/rad"),
    ("plant_damping", [0.1, float("inf"), 0.0], ">= 0"),
    ("plant_coulomb", [0.1, 0.2], "3 numbers .*or one number for all"),
    ("plant_coulomb", [-1.0, 0.0, 0.0], ">= 0"),
    ("plant_payload_mass", -1.0, r"a finite number >= 0 \[kg\]"),
    ("plant_payload_mass", float("nan"), "finite"),
    ("plant_payload_com", [0.1, 0.2], "a list of 3 numbers"),
    ("plant_payload_com", [0.1, float("nan"), 0.0], "a list of 3 numbers"),
    ("plant_payload_com", [0.0, 0.0, 0.1], "while plant_payload_mass = 0"),
])
def test_bad_values_name_the_key_and_what_is_allowed(key, value, allowed):
    with pytest.raises(ScenarioError, match=f"`{key}`.*{allowed}") as info:
        Scenario.paper().replace(**{key: value})
    assert isinstance(info.value, InvalidParameterError)


# ------------------------------------------------------------------ (2) the plant has them
@needs_ur5
def test_the_true_plant_has_them_and_the_nominal_model_does_not():
    cached = load_robot("ur5")
    inertia_before = [cached.model.inertias[j].copy() for j in range(cached.model.njoints)]
    s = Scenario.paper().replace(gear_ratio=50.0, gear_viscous=0.1, gear_coulomb=0.3,
                                 **UR5_KEYS)
    plant, nominal = build_plant(s), build_plant(s, nominal=True)
    damping = np.array(UR5_KEYS["plant_damping"])
    np.testing.assert_array_equal(plant.extra_viscous, damping)
    np.testing.assert_array_equal(plant.extra_coulomb, 0.2)
    np.testing.assert_allclose(plant.viscous, damping + 0.1, rtol=1e-15)
    np.testing.assert_allclose(plant.coulomb, 0.5, rtol=1e-15)
    assert plant.payload == (1.5, (0.02, -0.03, 0.08))
    # the gears are the model's (the controller knows them), unchanged by the plant-only keys
    assert {j: (g.viscous, g.coulomb) for j, g in plant.gears.items()} == {
        j: (0.1, 0.3) for j in range(6)}
    assert plant.gears == nominal.gears
    np.testing.assert_array_equal(nominal.viscous, 0.1)
    np.testing.assert_array_equal(nominal.coulomb, 0.3)
    assert nominal.payload is None
    np.testing.assert_array_equal(nominal.extra_viscous, 0.0)
    j = plant.model.njoints - 1
    assert plant.model.inertias[j].mass == pytest.approx(nominal.model.inertias[j].mass + 1.5,
                                                          rel=1e-14)
    assert plant.arm.model.inertias[j].mass == plant.model.inertias[j].mass
    assert plant.total_mass == pytest.approx(nominal.total_mass + 1.5, rel=1e-14)
    # the cached robot is not changed
    assert cached is load_robot("ur5")
    for j in range(cached.model.njoints):
        assert cached.model.inertias[j] == inertia_before[j]
    assert nominal.model.inertias[j] == inertia_before[j]


def test_the_paper_arms_plant_has_them_on_the_nut():
    s = Scenario.paper().replace(**PAPER_KEYS)
    plant, nominal = build_plant(s), build_plant(s, nominal=True)
    np.testing.assert_array_equal(plant.viscous, [30.0, 0.5, 0.2])
    np.testing.assert_array_equal(plant.coulomb, [5.0, 0.1, 0.0])
    assert not nominal.has_friction and nominal.payload is None
    # joint-side on the nut, in every coordinate: the nut's friction force through the screw
    q, v = np.array([0.1, 0.3, -0.2]), np.array([2.0, 0.4, -0.1])  # v1 in rad/s of the screw
    x, vn = plant.to_nut(q, v)
    extra = plant.bias(q, v) - nominal.bias(q, v)
    # row 1: (30 x' + 5) N of nut force plus the payload's gravity, as the motor torque T
    weight = 1.0 * plant.g
    assert extra[0] == pytest.approx((30.0 * vn[0] + 5.0 + weight) * plant.radius
                                     * plant.lambda_up, rel=1e-12)


def test_the_engine_policy():
    paper = Scenario.paper()
    for key, value in (("plant_damping", 0.5), ("plant_coulomb", [1.0, 0.0, 0.0]),
                       ("plant_payload_mass", 0.5)):
        s = paper.replace(**{key: value})
        assert select_engine(s) == "pinocchio"
        plant, nominal = build_plant(s), build_plant(s, nominal=True)
        assert select_engine(s, plant=plant, nominal=nominal) == "pinocchio"
        assert key in compiled_refusal(s, plant, nominal)
        with pytest.raises(InvalidParameterError, match=f"engine.*{key}"):
            select_engine(s.replace(engine="compiled"))
        with pytest.raises(InvalidParameterError, match=f"engine.*{key}"):
            select_engine(s.replace(engine="compiled"), plant=plant, nominal=nominal)
        # a controller given its nominal model as its plant keeps the engine it has without
        assert select_engine(s, plant=nominal, nominal=nominal) == select_engine(paper)


# ------------------------------------------------------------------ (3) the controller
def _controller_view(scenario, q, v):
    """The controller's records and its command at one state (ServoController), and the
    records run_experiment gives the controller (TrialSetup with the nominal model)."""
    from pinilc.control import make_controller
    from pinilc.sim.runtime.controller import ServoController
    from pinilc.sim.trial import TrialSetup

    ctrl = ServoController.from_scenario(scenario)
    setup = ctrl._setup
    records = {name: bytes(getattr(setup, name).buffer.tobytes()) for name in (
        "controller_settings", "law", "settings")}
    ctrl.start_trial()
    u = [ctrl.step(k * ctrl.period, q + 1e-3 * k, v) for k in range(3)]
    ctrl.abort_trial()
    plant = build_plant(scenario)
    nominal = build_plant(scenario, nominal=True)
    law = make_controller(scenario, nominal)
    trial = TrialSetup(scenario, plant, nominal, law)
    records.update({f"run_{name}": bytes(getattr(trial, name).buffer.tobytes()) for name in (
        "controller_settings", "law")})
    records["trajectory"] = trial.table.tobytes()
    return ctrl.engine, records, np.array(u), nominal


@pytest.mark.parametrize("keys", [pytest.param(PAPER_KEYS, id="paper"),
                                  pytest.param(UR5_KEYS, id="ur5", marks=needs_ur5)])
def test_the_controller_never_sees_them(keys):
    base = Scenario.paper().replace(robot=keys.get("robot", "paper"), control_rate=1000.0,
                                    servo_law="implicit", duration=0.05, dt=1e-4,
                                    iterations=1, controller="adaptive_ilc")
    with_keys = base.replace(**{k: v for k, v in keys.items() if k != "robot"})
    n = 6 if "robot" in keys else 3
    rng = np.random.default_rng(3)
    q, v = rng.uniform(-0.3, 0.3, n), rng.uniform(-0.5, 0.5, n)
    if n == 3:
        q[0] = 0.0
    e0, rec0, u0, nom0 = _controller_view(base, q, v)
    e1, rec1, u1, nom1 = _controller_view(with_keys, q, v)
    assert e0 == e1
    for name in rec0:
        assert rec0[name] == rec1[name], f"the controller's {name} record depends on the plant"
    np.testing.assert_array_equal(u0, u1)
    assert np.all(np.isfinite(u1))
    for j in range(nom0.model.njoints):
        assert nom0.model.inertias[j] == nom1.model.inertias[j]
    np.testing.assert_array_equal(nom1.viscous, nom0.viscous)
    np.testing.assert_array_equal(nom1.coulomb, nom0.coulomb)


# ------------------------------------------------------------------ (4) the dynamics
@needs_ur5
def test_inverse_dynamics_with_a_payload_equals_rnea_on_a_model_loaded_by_hand():
    s = Scenario.paper().replace(**UR5_KEYS)
    plant = build_plant(s)
    hand = _hand_payload(load_robot("ur5").model, 1.5, UR5_KEYS["plant_payload_com"])
    data = hand.createData()
    damping = np.array(UR5_KEYS["plant_damping"])
    rng = np.random.default_rng(4)
    for _ in range(5):
        q, v, a = rng.uniform(-2, 2, 6), rng.normal(size=6), rng.normal(size=6)
        ref = pin.rnea(hand, data, q, v, a) + damping * v + 0.2 * np.sign(v)
        tau = plant.inverse_dynamics(q, v, a)
        np.testing.assert_allclose(tau, ref, rtol=0.0, atol=1e-12 * np.abs(ref).max())
        np.testing.assert_allclose(plant.forward_dynamics(q, v, tau), a, rtol=0.0,
                                   atol=1e-9 * np.abs(a).max())
        m_ref = pin.crba(hand, data, q)
        m_ref = np.triu(m_ref) + np.triu(m_ref, 1).T
        np.testing.assert_allclose(plant.mass_matrix(q), m_ref, rtol=0.0,
                                   atol=1e-13 * np.abs(m_ref).max())


def test_the_paper_arms_payload_in_direct_coordinates():
    """On the paper's arm (q1 = x, the nut force in) the payload at the tool point."""
    s = Scenario.paper().replace(coordinate="direct", **PAPER_KEYS)
    plant, nominal = build_plant(s), build_plant(s, nominal=True)
    hand = _hand_payload(nominal.model, 1.0, PAPER_KEYS["plant_payload_com"])
    data = hand.createData()
    rng = np.random.default_rng(5)
    q, v, a = rng.uniform(-1, 1, 3), rng.normal(size=3), rng.normal(size=3)
    ref = (pin.rnea(hand, data, q, v, a) + np.array([30.0, 0.5, 0.2]) * v
           + np.array([5.0, 0.1, 0.0]) * np.sign(v))
    np.testing.assert_allclose(plant.inverse_dynamics(q, v, a), ref, rtol=1e-12, atol=1e-12)
    # m11 is the whole moving mass, the payload's included
    assert plant.mass_matrix(q)[0, 0] == pytest.approx(nominal.total_mass + 1.0, rel=1e-13)


# ------------------------------------------------------------------ (5) MuJoCo
@needs_ur5
def test_mujoco_has_the_same_friction_and_payload():
    pytest.importorskip("mujoco")
    import mujoco

    from pinilc.sim.plants.mujoco_plant import MujocoPlant

    s = Scenario.paper().replace(**UR5_KEYS)
    plant, mj = build_plant(s), MujocoPlant.from_scenario(s)
    np.testing.assert_array_equal(mj.model.dof_damping[mj._dadr], plant.viscous)
    np.testing.assert_array_equal(mj.model.dof_frictionloss[mj._dadr], plant.coulomb)
    rng = np.random.default_rng(6)
    for _ in range(3):
        q, v = rng.uniform(-2, 2, 6), rng.normal(size=6)
        # damping: MuJoCo's passive force is the plant's viscous friction, opposed
        mj.reset(q, v)
        mujoco.mj_forward(mj.model, mj.data)
        passive = mj.data.qfrc_passive[mj._dadr]
        ref = plant.viscous * v
        np.testing.assert_allclose(-passive, ref, rtol=0.0, atol=1e-9 * np.abs(ref).max())
        # the payload: mass matrix, and the bias (gravity and Coriolis: its centre of mass)
        m_ref = plant.mass_matrix(q)
        np.testing.assert_allclose(mj.mass_matrix(q), m_ref, rtol=0.0,
                                   atol=1e-9 * np.abs(m_ref).max())
        bias = mj.data.qfrc_bias[mj._dadr]
        b_ref = plant.bias(q, v) - plant.friction(v)
        np.testing.assert_allclose(bias, b_ref, rtol=0.0, atol=1e-9 * np.abs(b_ref).max())
    nominal = MujocoPlant.from_plant(build_plant(s, nominal=True), timestep=s.dt)
    assert not np.any(nominal.model.dof_damping) and not np.any(nominal.model.dof_frictionloss)
    assert not np.allclose(nominal.mass_matrix(q), plant.mass_matrix(q), rtol=1e-3)


def test_mujoco_paper_arm_payload_and_the_nuts_dry_friction():
    """The paper's arm: the payload at the tool point, the nut's damping on MuJoCo's slide,
    and the nut's Coulomb friction under the screw's: 200 N hold the nut (weight about 135 N)
    with no motor torque in screw_angle."""
    pytest.importorskip("mujoco")
    from pinilc.sim.plants.mujoco_plant import MujocoPlant

    s = Scenario.paper().replace(**PAPER_KEYS)
    plant, mj = build_plant(s), MujocoPlant.from_scenario(s)
    q = np.array([0.0, 0.4, -0.7])
    x, _ = plant.to_nut(q, np.zeros(3))
    m_ref = build_plant(s.replace(coordinate="direct")).mass_matrix(x)
    np.testing.assert_allclose(mj.mass_matrix(q), m_ref, rtol=0.0,
                               atol=1e-9 * np.abs(m_ref).max())
    assert mj.model.dof_damping[mj._tdof] == 30.0
    weight = plant.total_mass * plant.g
    assert 100.0 < weight < 200.0
    held = MujocoPlant.from_scenario(s.replace(plant_coulomb=[200.0, 0.0, 0.0]))
    held.reset(q, np.zeros(3))
    held.advance(np.zeros(3), 2000)
    assert abs(held.q[0] - q[0]) * plant.radius * plant.screw.tan_lead < 1e-9
    free = MujocoPlant.from_scenario(s.replace(plant_coulomb=[100.0, 0.0, 0.0]))
    free.reset(q, np.zeros(3))
    free.advance(np.zeros(3), 2000)
    assert free.q[0] < q[0] - 1e-3, "a nut heavier than its dry friction falls"


@needs_ur5
def test_pd_on_the_builtin_plant_and_on_mujoco_agree_with_damping():
    """PD at 1 kHz on the UR5 with 0.5 N m s/rad of plant damping on every joint: the two
    simulators' max |e| per joint agree within a few per cent."""
    pytest.importorskip("mujoco")
    from pinilc.sim.simulate import run_experiment

    base = Scenario.paper().replace(robot="ur5", controller="pd", control_rate=1000.0,
                                    duration=0.5, dt=1e-4, iterations=1, plant_damping=0.5,
                                    disturbance_amplitude=0.0)
    out = {}
    for name in ("builtin", "mujoco"):
        ex = run_experiment(base.replace(plant=name))
        assert ex.status == "ok", ex.message
        out[name] = ex.trials[-1].max_abs_e
    undamped = run_experiment(base.replace(plant_damping=0.0)).trials[-1].max_abs_e
    rel = np.abs(out["mujoco"] - out["builtin"]) / np.abs(out["builtin"])
    assert rel.max() < 0.03, rel
    # the damping matters more than the two simulators differ
    assert (np.abs(undamped - out["builtin"]) / np.abs(out["builtin"])).max() > 3 * rel.max()
