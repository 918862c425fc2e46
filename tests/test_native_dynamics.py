"""The native engine: Pinocchio's dynamics computed in numba from tables of the model.

pinilc.model.chain against Pinocchio (M, the bias, G, C(q, v) w + G, the RNEA, the regressor)
on every robot `pinilc robots` lists and the paper's arm; the engine's `dynamics` against the
Pinocchio engine's callback for every `needs` flag; runs and the run-time controller on the
native engine against the Pinocchio engine.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pinilc.control.base import (
    NEED_BIAS,
    NEED_CORIOLIS_VD,
    NEED_MASS,
    NEED_PSI,
    NEED_REGRESSOR,
    nominal_dtype,
)
from pinilc.errors import ModelError
from pinilc.model import chain
from pinilc.model.robots import ROBOTS, available_robots, load_robot
from pinilc.model.transmission import efficiency_gain
from pinilc.records import Record
from pinilc.sim.engines import ENGINES, codegen, native, select_engine, sources
from pinilc.sim.engines.pinocchio import Dynamics
from pinilc.sim.kernel import work
from pinilc.sim.plants.build import build_plant
from pinilc.sim.scenario import Scenario

#: ||a - b|| / ||b|| allowed between the native and Pinocchio's numbers
RTOL = 1e-12
NAMES = [name for name, path in available_robots().items() if path is not None] + ["paper"]
NEEDS = (0, NEED_MASS, NEED_BIAS, NEED_CORIOLIS_VD, NEED_REGRESSOR, NEED_PSI,
         NEED_MASS | NEED_BIAS | NEED_CORIOLIS_VD | NEED_PSI)


def rel(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def test_every_listed_robot_is_checked():
    assert set(ROBOTS) <= set(NAMES), "a robot of ROBOTS is not installed: not checked here"


@pytest.mark.parametrize("name", NAMES)
def test_chain_matches_pinocchio(name):
    """M, the bias, G, C(q, v) w + G, tau of the RNEA and the regressor at random states."""
    robot = load_robot(name)
    model = robot.model.copy()
    model.armature[:] = np.linspace(0.01, 0.1, model.nv)  # the gears' rotor inertia
    data = model.createData()
    n = model.nv
    t = chain.pack(model)
    rng = np.random.default_rng(17)
    for _ in range(8):
        theta = rng.uniform(-np.pi, np.pi, n)
        v, a, w = rng.normal(0.0, 2.0, (3, n))
        x = robot.configuration(theta)
        M = np.empty((n, n))
        chain.crba(t, theta, M)
        Mp = pin.crba(model, data, x)
        assert rel(M, np.triu(Mp) + np.triu(Mp, 1).T) < RTOL
        out = np.empty(n)
        chain.nonlinear_effects(t, theta, v, out)
        assert rel(out, pin.nonLinearEffects(model, data, x, v)) < RTOL
        chain.gravity(t, theta, out)
        G = pin.computeGeneralizedGravity(model, data, x).copy()
        assert rel(out, G) < RTOL
        chain.coriolis_gravity(t, theta, v, w, out)
        assert rel(out, pin.computeCoriolisMatrix(model, data, x, v) @ w + G) < RTOL
        chain.rnea(t, theta, v, a, out)
        assert rel(out, pin.rnea(model, data, x, v, a)) < RTOL
        Y = np.empty((n, 10 * n))
        chain.regressor(t, theta, v, a, Y)
        assert rel(Y, pin.computeJointTorqueRegressor(model, data, x, v, a)) < RTOL


def test_a_joint_the_tables_cannot_hold_is_refused():
    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(ModelError, match="revolute, continuous and prismatic"):
        chain.pack(model)


def test_efficiency_gain_is_the_transmissions_definition():
    rng = np.random.default_rng(3)
    x, v = rng.normal(size=(2, 200))
    x[:20] = 0.0
    v[20:40] = 0.0
    alpha, beta = rng.uniform(0.0, 0.2, (2, 200))
    ours = np.array([native.efficiency_gain(*z) for z in zip(x, v, alpha, beta, strict=True)])
    assert np.array_equal(ours, efficiency_gain(x, v, alpha, beta))


def scenarios():
    """(id, scenario): every robot with lossy gears on its revolute joints, and the paper's arm
    in each coordinate, with a nominal model that differs from the plant."""
    out = []
    for name in NAMES:
        if name == "paper":
            for coordinate in ("screw_angle", "nut_position", "direct"):
                out.append((f"paper-{coordinate}", Scenario.paper().replace(
                    coordinate=coordinate, plant_mass_scale=(1.2, 0.9, 1.1))))
            continue
        robot = load_robot(name)
        geared = tuple(0.0 if k == "prismatic" else 40.0 for k in robot.joint_kinds)
        n = robot.n
        out.append((name, Scenario.paper().replace(
            robot=name, gear_ratio=geared, gear_rotor_inertia=(2e-5,) * n,
            gear_coulomb=(0.3,) * n, gear_viscous=(0.05,) * n,
            gear_efficiency_forward=(0.9,) * n, gear_efficiency_backward=(0.8,) * n,
            plant_damping=(0.2,) * n)))
    return out


SCENARIOS = scenarios()


@pytest.mark.parametrize("sc", [s for _, s in SCENARIOS], ids=[i for i, _ in SCENARIOS])
def test_engine_dynamics_match_the_pinocchio_callback(sc):
    """Every field the callback fills, for every needs flag, at random records."""
    plant, nominal = build_plant(sc), build_plant(sc, nominal=True)
    n = plant.n
    cols = list(range(0, 10 * n, 3))
    W, nom = work.make_work(n), Record(nominal_dtype(n))
    Wn, nomn = work.make_work(n), Record(nominal_dtype(n))
    par = native.parameters(np.zeros(6), plant, cols)
    npar = native.parameters(np.zeros(6), nominal, cols)
    cb = Dynamics(plant, nominal, 31, W, nom, cols)
    rng = np.random.default_rng(11)
    for _ in range(4):
        for field in ("qx", "vx", "u", "qxn", "vxn", "vdxn", "adxn"):
            x = rng.normal(0.0, 1.5, n)
            for rec in (W, Wn):  # the command u is in the law's record
                getattr(rec.law if field == "u" else rec, field)[...] = x
        for needs in NEEDS:
            cb.callback(needs)
            M = np.triu(W.Mx) + np.triu(W.Mx, 1).T  # the engine mirrors CRBA's triangle
            native.dynamics(Wn.record, nomn.record, par, npar, needs)
            assert rel(Wn.Mx, M) < RTOL and rel(Wn.bx, W.bx) < RTOL, needs
            if needs & NEED_MASS:
                assert rel(nomn.M, nom.M) < RTOL
            if needs & NEED_BIAS:
                assert rel(nomn.b, nom.b) < RTOL
            if needs & NEED_CORIOLIS_VD:
                assert rel(nomn.c, nom.c) < RTOL
            if needs & (NEED_REGRESSOR | NEED_PSI):
                assert rel(nomn.Y[:, :len(cols)], nom.Y[:, :len(cols)]) < RTOL, needs


def _nominal_fields(nom):
    return {f: np.array(getattr(nom, f)) for f in nom.buffer.dtype.names}


@pytest.mark.parametrize("name", ["paper-direct", "ur5"])
def test_the_controllers_nominal_dynamics_are_the_plant_records_nominal_terms(name):
    """``nominal_dynamics`` on the sampled controller's record (no plant fields) fills ``nom``
    bit for bit as ``dynamics`` does on the plant's record at the same nominal state, for
    every needs flag: the native engine's, the compiled engine's (the paper's arm), and the
    Pinocchio engine's controller callback ``Dynamics(None, nominal, ...)`` against the
    plant's."""
    sc = dict(SCENARIOS)[name]
    plant, nominal = build_plant(sc), build_plant(sc, nominal=True)
    n = plant.n
    cols = list(range(0, 10 * n, 3)) if name != "paper-direct" else list(range(5))
    W, X = work.make_work(n), work.make_controller_work(n)
    assert not {"qx", "vx", "Mx", "bx"} & set(X.buffer.dtype.names)
    rods = np.array([1.0, 0.8, 0.6, 0.5, 0.4, 9.81])
    engines = [(native.dynamics, native.nominal_dynamics, native.parameters(rods, plant, cols),
                native.parameters(0.9 * rods, nominal, cols))]
    if name == "paper-direct":
        compiled = codegen.load_engine("compiled")
        engines.append((compiled.dynamics, compiled.nominal_dynamics, rods, 0.9 * rods))
    rng = np.random.default_rng(23)
    for _ in range(3):
        for field in ("qx", "vx", "u", "qxn", "vxn", "vdxn", "adxn"):
            x = rng.normal(0.0, 1.5, n)
            getattr(W.law if field == "u" else W, field)[...] = x
            if field in ("qxn", "vxn", "vdxn", "adxn"):
                getattr(X, field)[...] = x
        for needs in NEEDS:
            for full, alone, par, npar in engines:
                nw, nx = Record(nominal_dtype(n)), Record(nominal_dtype(n))
                full(W.record, nw.record, par, npar, needs)
                alone(X.record, nx.record, npar, needs)
                a, b = _nominal_fields(nx), _nominal_fields(nw)
                for f in b:
                    np.testing.assert_array_equal(a[f], b[f], err_msg=f"{name} {needs} {f}")
            nw, nx = Record(nominal_dtype(n)), Record(nominal_dtype(n))
            Dynamics(plant, nominal, needs, W, nw, cols).callback(needs)
            Dynamics(None, nominal, needs, X, nx, cols).callback(needs)
            a, b = _nominal_fields(nx), _nominal_fields(nw)
            for f in b:
                np.testing.assert_array_equal(a[f], b[f], err_msg=f"{name} {needs} {f}")
            if needs:
                assert any(np.any(v != 0.0) for v in a.values()), (name, needs)


def test_tables_missing_give_nan_not_a_read_past_the_array():
    W, nom = work.make_work(3), Record(nominal_dtype(3))
    W.qx[...] = 0.1
    native.dynamics(W.record, nom.record, np.zeros(6), np.zeros(6), NEED_MASS | NEED_BIAS)
    assert np.all(np.isnan(W.Mx)) and np.all(np.isnan(W.bx))
    assert np.all(np.isnan(nom.M)) and np.all(np.isnan(nom.b))


def test_native_is_chosen_only_when_named():
    assert "native" in ENGINES
    sc = Scenario.paper()
    assert select_engine(sc) == "compiled"
    assert select_engine(sc.replace(engine="native")) == "native"
    ur5 = sc.replace(robot="ur5")
    assert select_engine(ur5) == "pinocchio"
    assert select_engine(ur5.replace(engine="native")) == "native"


def test_native_engine_module_and_its_key(monkeypatch):
    """The driver with the native line; a change of the native dynamics' code changes the
    module's key (they are not in KERNEL_SOURCES), a docstring edit does not."""
    text = codegen.engine_source("native")
    line = [x for x in text.split("\n") if x.endswith(codegen.ENGINE_MARK)]
    assert line == [f"from pinilc.sim.engines.native import ENGINE, dynamics, nominal_dynamics  "
                    f"{codegen.ENGINE_MARK}"]
    key = codegen.engine_path("native", text)
    real = sources._source_text

    def edited(change):
        def source(name):
            s = real(name)
            return change(s) if name == "pinilc.model.chain" else s
        return source

    monkeypatch.setattr(sources, "_source_text", edited(lambda s: s.replace(
        '"""M(q) (n, n)', '"""The mass matrix M(q) (n, n)')))
    assert codegen.engine_path("native", text) == key
    monkeypatch.setattr(sources, "_source_text", edited(lambda s: s.replace(
        "k = 1.0 - c", "k = 1.0 - 0.5 * c")))
    assert codegen.engine_path("native", text) != key


def trial_arrays(trial):
    return {k: v for k, v in vars(trial).items()
            if isinstance(v, np.ndarray) and v.dtype.kind == "f"}


def assert_arrays_close(a, b, what):
    assert a.keys() == b.keys()
    for key in b:
        x, y = a[key], b[key]
        assert x.shape == y.shape, (what, key)
        nan = np.isnan(y)
        assert np.array_equal(np.isnan(x), nan), (what, key)
        assert rel(x[~nan], y[~nan]) < RTOL if np.any(y[~nan]) else np.all(x[~nan] == 0), \
            (what, key, rel(x[~nan], y[~nan]))


@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_servo_runs_on_the_native_engine_match_the_pinocchio_engine(robot):
    """The sampled (servo) regime and the continuous one: every array of every trial (short
    runs: the trajectories' round-off differences grow with the steps)."""
    if available_robots().get(robot) is None:
        pytest.skip(f"{robot} is not installed")
    for rate in (1000.0, None):
        from pinilc.sim.simulate import run_experiment

        base = Scenario.paper().replace(robot=robot, duration=0.1, dt=1e-4, iterations=2,
                                        control_rate=rate,
                                        servo_law="zoh" if rate is None else "implicit")
        ours = run_experiment(base.replace(engine="native"))
        theirs = run_experiment(base.replace(engine="pinocchio"))
        assert (ours.engine, theirs.engine) == ("native", "pinocchio")
        assert ours.status == theirs.status == "ok"
        assert len(ours.trials) == len(theirs.trials) == 2
        for a, b in zip(ours.trials, theirs.trials, strict=True):
            assert_arrays_close(trial_arrays(a), trial_arrays(b), (robot, rate, a.iteration))


def test_servo_controller_on_the_native_engine_matches_the_pinocchio_engine():
    from pinilc.sim.runtime.controller import ServoController

    base = Scenario.paper().replace(robot="ur5", duration=0.05, dt=1e-4, control_rate=1000.0,
                                    servo_law="implicit")
    ours = ServoController.from_scenario(base.replace(engine="native"))
    theirs = ServoController.from_scenario(base.replace(engine="pinocchio"))
    assert (ours.engine, theirs.engine) == ("native", "pinocchio")
    rng = np.random.default_rng(5)
    for ctrl in (ours, theirs):
        ctrl.start_trial()
    for j in range(ours.samples):
        q, v = ours.desired(j * ours.period)[:2]
        dq, dv = rng.normal(0.0, 1e-3, (2, ours.n))
        u = ours.step(j * ours.period, q + dq, v + dv)
        assert rel(u, theirs.step(j * theirs.period, q + dq, v + dv)) < RTOL, j
