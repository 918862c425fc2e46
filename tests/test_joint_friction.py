"""Joint friction columns of the regressor laws (pinilc.control.joint_friction) and the
least-squares identification of base parameters and friction (pinilc.model.identification)."""

import numpy as np
import pytest
from numba import njit

from pinilc.control.base import fill_record, law_params_dtype
from pinilc.control.joint_friction import (
    FRICTION_COLUMNS,
    fill_friction_columns,
    friction_count,
    friction_flags,
    friction_names,
    friction_regressor,
)
from pinilc.errors import InvalidParameterError, ScenarioError
from pinilc.sim.scenario import load_scenario
from pinilc.sim.simulate import run_experiment


@njit
def _fill(P, v, n, m, y):
    fill_friction_columns(P, v, n, m, y)


@pytest.mark.parametrize("kind", FRICTION_COLUMNS)
def test_the_compiled_columns_equal_the_numpy_ones(kind):
    rng = np.random.default_rng(3)
    n, nb, width = 6, 5, 0.02
    nf = friction_count(kind, n)
    m = nb + nf
    P = fill_record(law_params_dtype(n), dict(n=n, fric=friction_flags(kind), fwidth=width))
    for _ in range(5):
        v = rng.normal(scale=0.05, size=n)
        y = np.full(n * m, 7.0)  # the base columns are the caller's: left as they are
        _fill(P.record, v, n, m, y)
        Y = y.reshape(n, m)
        assert np.all(Y[:, :nb] == 7.0)
        # numba's tanh and NumPy's may differ in the last bit
        np.testing.assert_allclose(Y[:, nb:], friction_regressor(v, kind, width), rtol=4e-16,
                                   atol=0.0)
    assert len(friction_names(kind, [f"j{i}" for i in range(n)])) == nf


def test_unknown_friction_columns_are_refused_naming_the_choices():
    with pytest.raises(InvalidParameterError, match="viscous"):
        friction_flags("dry")


@pytest.mark.parametrize("sets, match", [
    (["controller=pd", "friction_columns=viscous"], "regressor to extend"),
    (["friction_columns=both"], "psi 'paper'"),  # the paper's arm: the closed-form psi
])
def test_friction_columns_without_a_regressor_law_are_refused(sets, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario("paper", sets)


def test_friction_columns_are_accepted_by_the_regressor_laws():
    for sets in (["controller=regressor_ilc"], ["psi=regressor"],
                 ["controller=adaptive_ilc_regressor"]):
        s = load_scenario("paper", sets + ["friction_columns=both"])
        assert s.friction_columns == "both"


def _paper_arm(fc, **extra):
    sets = ["psi=regressor", "coordinate=direct", "plant_damping=1.0", "iterations=10",
            "duration=1", "disturbance_amplitude=0", f"friction_columns={fc}"]
    return load_scenario("paper", sets + [f"{k}={v}" for k, v in extra.items()])


def test_viscous_columns_learn_damping_the_model_lacks():
    """Eq. (7) generalised on the paper's arm (direct), the plant with 1 N m s/rad of joint
    damping the model does not know, continuous control: with the viscous columns joints 2-3
    end 10 trials >= 3x lower than without (measured 7.1x / 3.4x)."""
    without = run_experiment(_paper_arm("none"))
    with_ = run_experiment(_paper_arm("viscous"))
    assert without.status == with_.status == "ok"
    a, b = without.trials[-1].max_abs_e, with_.trials[-1].max_abs_e
    assert np.all(b[1:] * 3.0 <= a[1:]), (a, b)
    # theta carries the friction columns: base parameters + 3 viscous + the sign gain
    assert with_.trials[-1].theta.shape[1] == without.trials[-1].theta.shape[1] + 3


def test_the_memory_estimate_counts_the_friction_columns():
    from pinilc.control import make_controller
    from pinilc.sim.simulate import build_plant

    s = _paper_arm("both")
    ctrl = make_controller(s, build_plant(s, nominal=True))
    n_steps = int(round(s.duration / s.dt))
    ctrl.begin_experiment(n_steps, s.iterations)
    allocated = ctrl.mem_prev.size + ctrl.mem.size + ctrl.state.size
    assert type(ctrl).memory_floats(n_steps, s) == allocated
    assert ctrl.n_params == 5 + 6


def test_the_regressor_ilc_names_and_sizes_its_friction_estimates():
    from pinilc.control import make_controller
    from pinilc.sim.simulate import build_plant

    s = load_scenario("paper", ["controller=regressor_ilc", "coordinate=direct",
                                "friction_columns=coulomb", "friction_width=0.05"])
    ctrl = make_controller(s, build_plant(s, nominal=True))
    assert ctrl.n_params == 5 + 3
    names = ctrl.parameter_names
    assert len(names) == ctrl.n_params and len(set(names)) == len(names)
    assert all(n.endswith(".coulomb") for n in names[-3:])
    Y = ctrl.regressor(np.zeros(3), np.array([0.1, -0.02, 0.0]), np.zeros(3), 1.0)
    np.testing.assert_array_equal(Y[:, 5:], np.diag(np.tanh(np.array([0.1, -0.02, 0.0])
                                                            / 0.05)))
    assert len(ctrl.nominal_parameters) == ctrl.n_params


# ---------------------------------------------------------------------- identification
def _exciting_ur5(plant="builtin", controller="pd"):
    return load_scenario("paper", [
        "robot=ur5", f"controller={controller}", "trajectory=exciting", "duration=4",
        "iterations=1", "disturbance_amplitude=0", "plant_damping=0.5", "plant_coulomb=0.3",
        f"plant={plant}"])


def _identified(s):
    from pinilc.model.identification import identify_trial

    ex = run_experiment(s)
    assert ex.status == "ok", ex.message
    return identify_trial(ex.trials[-1], s.load_robot(), friction="both", width=0.01)


def test_identification_recovers_the_plant_only_friction_and_the_base_parameters():
    """The UR5 on the exciting motion under PD, the built-in plant with 0.5 N m s/rad and
    0.3 N m per joint that the model does not know: least squares on the trial recovers every
    joint's
    damping and dry friction within 5 % (measured 2.2 % / 3.3 %) and the base parameters above
    0.01 within 5 % (measured 3.1 %), condition number 30."""
    from pinilc.model.regressor import robot_base_parameters

    s = _exciting_ur5()
    idn = _identified(s)
    est = idn.as_dict()
    robot = s.load_robot()
    for j in robot.joint_names:
        assert est[f"{j}.viscous"] == pytest.approx(0.5, rel=0.05), j
        assert est[f"{j}.coulomb"] == pytest.approx(0.3, rel=0.05), j
    base = robot_base_parameters(robot)
    true = base.project(robot.inertial_parameters())
    big = np.abs(true) > 1e-2
    np.testing.assert_allclose(idn.estimate[:base.rank][big], true[big], rtol=0.05)
    assert idn.condition < 100.0
    assert "reference" in idn.report({"elbow_joint.viscous": 0.5})


def test_identification_on_mujoco_recovers_the_damping_and_dry_friction():
    """MuJoCo (its dof_damping and stick-slip dof_frictionloss) under computed torque (PD
    at these gains leaves the velocity limits there): joints 1-5 within 5 % (measured <= 3.8
    %); the wrist 3, which the model-based law hardly moves against the dry friction its model
    lacks, is not identified (0.12 / 0.20 against 0.5 / 0.3) and its standard
    error says so (> 20x the others', measured 69x)."""
    pytest.importorskip("mujoco")
    idn = _identified(_exciting_ur5("mujoco", "computed_torque"))
    est = idn.as_dict()
    names = list(idn.names)
    joints = [n.removesuffix(".viscous") for n in names if n.endswith(".viscous")]
    for j in joints[:5]:
        assert est[f"{j}.viscous"] == pytest.approx(0.5, rel=0.05), j
        assert est[f"{j}.coulomb"] == pytest.approx(0.3, rel=0.05), j
    se = dict(zip(names, idn.std_error, strict=True))
    w3 = se[f"{joints[5]}.viscous"]
    assert all(w3 > 20.0 * se[f"{j}.viscous"] for j in joints[:5])


def test_identification_refuses_bad_input_in_one_line():
    from pinilc.model.identification import identify

    robot = load_scenario("paper", ["robot=ur5"]).load_robot()
    z = np.zeros((4, 6))
    with pytest.raises(InvalidParameterError, match="samples"):
        identify(robot, z, z, z, z)
    with pytest.raises(InvalidParameterError, match="shape"):
        identify(robot, z[:, :3], z, z, z)
    bad = z.copy()
    bad[0, 0] = np.nan
    with pytest.raises(InvalidParameterError, match="finite"):
        identify(robot, bad, z, z, z)
