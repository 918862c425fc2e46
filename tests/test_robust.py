"""Robust adaptive laws, the regressor ILC, model mismatch and the actuator settings.

Each test runs short trials (fractions of a second at coarse steps) so the file stays fast.
"""

import math

import numpy as np
import pytest

from pinilc.control import (
    CONTROLLERS,
    AdaptiveILC,
    RegressorILC,
    RobustAdaptiveILC,
    make_controller,
)
from pinilc.control.adaptive_ilc import DEADZONE, LEAKAGE, PLAIN, PSI_PAPER, PSI_REGRESSOR
from pinilc.errors import InvalidParameterError, ScenarioError
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import build_plant, run_experiment

#: a short version of the paper's experiment: 3 trials of 0.4 s at dt = 1 ms, every step stored
SHORT = dict(iterations=3, duration=0.4, dt=1e-3, output_rate=1000.0)
THETA_TOL = 1e-12      # [units of theta] projection box and update identity
DYNAMICS_TOL = 1e-9    # [relative] regressor and motor equation against the model
FIELDS = ("q", "v", "tau", "theta", "e", "edot", "nut_force", "edot_law", "sigma", "max_abs_e",
          "rms_e")


def short(**kw) -> Scenario:
    return Scenario.paper().replace(**SHORT).replace(**kw)


def assert_identical(a, b, what):
    assert a.status == b.status == "ok", (a.message, b.message)
    for ta, tb in zip(a.trials, b.trials, strict=True):
        for f in FIELDS:
            x, y = getattr(ta, f), getattr(tb, f)
            if x is None and y is None:
                continue
            np.testing.assert_array_equal(x, y, err_msg=f"{what}: {f} of trial {ta.iteration}")


@pytest.fixture(scope="module")
def plain():
    return {c: run_experiment(short(coordinate=c)) for c in ("screw_angle", "direct")}


# ----------------------------------------------------------------------------- variants
@pytest.mark.parametrize("coordinate", ["screw_angle", "direct"])
@pytest.mark.parametrize("changes", [dict(adaptation="leakage", leakage=0.0),
                                     dict(adaptation="deadzone", deadzone=(0.0, 0.0, 0.0)),
                                     dict(adaptation="projection", theta_bound=1e12)],
                         ids=["leakage-0", "deadzone-0", "projection-huge"])
def test_neutral_variants_equal_the_paper_law_bit_for_bit(plain, coordinate, changes):
    exp = run_experiment(short(coordinate=coordinate, **changes))
    assert_identical(exp, plain[coordinate], f"{changes} vs plain eq. (7)")


def test_variants_build_the_one_eq7_controller():
    model = build_plant(Scenario.paper())
    ctrl = make_controller(Scenario.paper(), model)
    assert type(ctrl) is AdaptiveILC and ctrl.variant == PLAIN and ctrl.psi == PSI_PAPER
    ctrl = make_controller(Scenario.paper().replace(adaptation="leakage", leakage=0.1), model)
    assert type(ctrl) is AdaptiveILC and ctrl.variant == LEAKAGE and ctrl.leakage == 0.1
    ctrl = make_controller(Scenario.paper().replace(psi="regressor", adaptation="deadzone"),
                           model)
    assert ctrl.psi == PSI_REGRESSOR and ctrl.variant == DEADZONE and ctrl.memory_width == 6
    assert ctrl.law_params(model).kind == CONTROLLERS["adaptive_ilc"].kind
    with pytest.raises(InvalidParameterError, match="adaptation"):
        RobustAdaptiveILC([10] * 3, [10] * 3, [15] * 5, model, "plain")
    with pytest.raises(InvalidParameterError, match="adaptation"):
        AdaptiveILC([10] * 3, [10] * 3, [15] * 5, model, "forgetting")
    with pytest.raises(InvalidParameterError, match="psi"):
        AdaptiveILC([10] * 3, [10] * 3, [15] * 5, model, psi="closed")


@pytest.mark.parametrize("coordinate", ["screw_angle", "direct"])
def test_projection_keeps_theta_in_its_box(coordinate):
    bound = np.array([2.0, 1.5, 1.0, 1.0, 3.0])
    sc = short(coordinate=coordinate, adaptation="projection", theta_bound=tuple(bound))
    plant = build_plant(sc)
    ctrl = make_controller(sc, plant)
    exp = run_experiment(sc, plant=plant, controller=ctrl)
    assert exp.status == "ok", exp.message
    reached = np.zeros(5)
    for tr in exp.trials:
        excess = np.abs(tr.theta) - bound
        assert excess.max() <= THETA_TOL, (
            f"stored theta leaves the box in trial {tr.iteration}: max excess {excess.max()}")
        reached = np.maximum(reached, np.abs(tr.theta).max(axis=0))
    # the memory on the full grid as well (what the next trial would use)
    assert (np.abs(ctrl.theta) - bound).max() <= THETA_TOL
    # the box is active (otherwise the test could not fail)
    assert np.any(np.isclose(reached, bound, rtol=0, atol=THETA_TOL)), reached


def _phi_T_w(tr, psi13):
    """phi^T w at the stored samples (phi = [psi, sigma], eq. (7)), psi's entries typed here
    (psi21 = s3 q'3, psi22 = s3 (q'2 + q'3), psi31 = -s3 q'2), not the law's."""
    q, v, w, sig = tr.q, tr.v, tr.edot_law, tr.sigma
    out = np.zeros((len(tr.t), 5))
    for k in range(len(tr.t)):
        p13 = psi13[k]
        s3 = math.sin(q[k, 2])
        p21, p22, p31 = s3 * v[k, 2], s3 * (v[k, 1] + v[k, 2]), -s3 * v[k, 1]
        out[k] = [p21 * w[k, 1] + p31 * w[k, 2], p22 * w[k, 1], p13 * w[k, 0], 0.0,
                  sig[k] @ w[k]]
    return out


def test_leakage_update_at_the_stored_samples():
    lk = 0.2
    sc = short(adaptation="leakage", leakage=lk)
    plant = build_plant(sc)
    exp = run_experiment(sc, plant=plant)
    gam = np.array(sc.gamma)
    g_r = sc.arm_parameters().g * sc.screw().radius  # psi13 = g r Lambda in screw_angle
    prev = np.zeros_like(exp.trials[0].theta)
    for tr in exp.trials:
        psi13 = [g_r * plant.lam(v1) for v1 in tr.v[:, 0]]
        expected = (1.0 - lk) * prev + gam * _phi_T_w(tr, psi13)
        np.testing.assert_allclose(tr.theta, expected, rtol=1e-12, atol=THETA_TOL,
                                   err_msg=f"leakage update, trial {tr.iteration}")
        prev = tr.theta
    # the forgetting factor makes theta_5 smaller than under eq. (7)
    plain = run_experiment(short())
    assert exp.trials[-1].theta[:, 4].max() < plain.trials[-1].theta[:, 4].max()


def test_deadzone_freezes_theta_inside_the_zone():
    width = (0.05, 0.05, 0.05)
    sc = short(adaptation="deadzone", deadzone=width)
    plant = build_plant(sc)
    ctrl = make_controller(sc, plant)
    exp = run_experiment(sc, plant=plant, controller=ctrl)
    assert exp.status == "ok", exp.message
    prev = np.zeros_like(exp.trials[0].theta)
    n_inside = 0
    for tr in exp.trials:
        inside = np.all(np.abs(tr.edot) < np.array(width), axis=1)
        n_inside += int(inside.sum())
        np.testing.assert_array_equal(tr.theta[inside], prev[inside],
                                      err_msg=f"theta changed inside the dead zone, trial "
                                              f"{tr.iteration}")
        prev = tr.theta
    outside = ~inside
    assert n_inside > 0 and outside.any(), "the dead zone should be both entered and left"
    assert np.any(exp.trials[-1].theta[outside] != exp.trials[-2].theta[outside])


def test_robust_controller_rejects_bad_settings():
    model = build_plant(Scenario.paper())
    with pytest.raises(InvalidParameterError, match="leakage"):
        RobustAdaptiveILC([10] * 3, [10] * 3, [15] * 5, model, "leakage", leakage=1.0)
    with pytest.raises(InvalidParameterError, match="theta_bound"):
        RobustAdaptiveILC([10] * 3, [10] * 3, [15] * 5, model, "projection",
                          theta_bound=[1, 1, 0, 1, 1])
    with pytest.raises(ScenarioError, match="leakage"):
        Scenario.paper().replace(leakage=1.0)
    with pytest.raises(ScenarioError, match="theta_bound"):
        Scenario.paper().with_overrides(["theta_bound=[1, 2]"])
    assert Scenario.paper().with_overrides(["theta_bound=7"]).per_entry("theta_bound", 5) == \
        (7.0,) * 5


# ----------------------------------------------------------------------------- regressor ILC
@pytest.mark.parametrize("coordinate", ["screw_angle", "nut_position", "direct"])
def test_regressor_times_base_parameters_is_the_inverse_dynamics(coordinate):
    sc = short(coordinate=coordinate, controller="regressor_ilc")
    plant = build_plant(sc)
    ctrl = make_controller(sc, plant)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, v, a = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        for lam in (plant.lambda_up, plant.lambda_down):
            lhs = ctrl.regressor(q, v, a, lam) @ ctrl.nominal_parameters
            rhs = plant.inverse_dynamics(q, v, a, lam=lam)
            np.testing.assert_allclose(lhs, rhs, rtol=DYNAMICS_TOL, atol=DYNAMICS_TOL,
                                       err_msg=f"Y_b p vs RNEA in {coordinate}")


def test_regressor_gain_is_symmetric_positive_definite():
    sc = short(controller="regressor_ilc")
    ctrl = make_controller(sc, build_plant(sc))
    np.testing.assert_allclose(ctrl.gain, ctrl.gain.T, rtol=0, atol=0,
                               err_msg="Gamma_p symmetric")
    assert np.linalg.eigvalsh(ctrl.gain).min() > 0.0


def test_regressor_ilc_with_the_true_parameters_tracks():
    from pinilc.sim.trajectories.motion import PaperTrajectory

    sc = short(controller="regressor_ilc", disturbance_amplitude=0.0, gamma=(15.0,) * 4 + (0.0,),
               iterations=1, dt=1e-4, output_rate=100.0)
    plant = build_plant(sc)
    probe = make_controller(sc, plant)
    ctrl = RegressorILC(sc.kp, sc.kd, 0.0, 1e-6, plant, sc.dt, sc.duration,
                        trajectory=PaperTrajectory(), initial=probe.nominal_parameters)
    exp = run_experiment(sc, plant=plant, controller=ctrl)
    # u = Kp e + Kd e' + M q''_d + C q' + G: the error stays at the integrator's O(dt) floor
    floor = sc.dt * np.array([math.pi / 4, 2 * math.pi, 2 * math.pi])
    assert np.all(exp.final_max_abs_e <= 2.0 * floor), exp.final_max_abs_e
    zero = run_experiment(sc.replace(controller="pd"))
    assert np.all(zero.final_max_abs_e[1:] > 10.0 * exp.final_max_abs_e[1:])


def test_regressor_ilc_estimates_move_towards_the_model():
    sc = short(controller="regressor_ilc", coordinate="nut_position", iterations=3, dt=1e-3,
               regressor_rate=5.0, disturbance_amplitude=0.0)
    plant = build_plant(sc)
    ctrl = make_controller(sc, plant)
    exp = run_experiment(sc, plant=plant, controller=ctrl)
    assert exp.status == "ok", exp.message
    true = ctrl.nominal_parameters
    errors = [np.linalg.norm(p - true) for p in ctrl.history]
    assert errors[-1] < np.linalg.norm(true), errors
    assert len(ctrl.history) == sc.iterations


# ----------------------------------------------------------------------------- mismatch
def test_mismatch_perturbs_the_plant_not_the_controller():
    sc = Scenario.paper().replace(plant_mass_scale=(1.2, 1.2, 1.2), plant_length_scale=0.8,
                                  plant_friction_scale=1.2)
    plant, nominal = build_plant(sc), build_plant(sc, nominal=True)
    ref = build_plant(Scenario.paper())
    assert math.isclose(plant.total_mass, 1.2 * ref.total_mass, rel_tol=1e-12)
    assert math.isclose(nominal.total_mass, ref.total_mass, rel_tol=1e-12)
    assert plant.lambda_up > ref.lambda_up and nominal.lambda_up == ref.lambda_up
    assert plant.arm.parameters.l2 == pytest.approx(0.8 * ref.arm.parameters.l2, rel=1e-12)
    a = run_experiment(short(controller="pd_plus", disturbance_amplitude=0.0))
    b = run_experiment(short(controller="pd_plus", disturbance_amplitude=0.0,
                             plant_mass_scale=(1.2, 1.2, 1.2)))
    assert np.all(b.final_max_abs_e > 2.0 * a.final_max_abs_e), (a.final_max_abs_e,
                                                                 b.final_max_abs_e)


def test_mismatch_and_actuator_keys_are_validated():
    with pytest.raises(ScenarioError, match="plant_friction_scale"):
        Scenario.paper().replace(lambda_up=0.3, plant_friction_scale=1.1)
    with pytest.raises(ScenarioError, match="plant_friction_scale"):
        Scenario.paper().replace(plant_friction_scale=500.0)
    with pytest.raises(ScenarioError, match="rotor_inertia"):
        Scenario.paper().replace(coordinate="direct", rotor_inertia=1e-5)
    with pytest.raises(ScenarioError, match="control_rate"):
        Scenario.paper().replace(control_rate=3000.0)
    with pytest.raises(ScenarioError, match="plant_mass_scale"):
        Scenario.paper().replace(plant_mass_scale=(1.0, 0.0, 1.0))
    assert Scenario.paper().with_overrides(["control_rate=none"]).control_rate is None


# ----------------------------------------------------------------------------- actuator
@pytest.mark.parametrize("coordinate", ["screw_angle", "nut_position"])
def test_rotor_inertia_adds_to_the_joint1_inertia(coordinate):
    J = 2e-5
    sc = short(coordinate=coordinate, controller="pd", iterations=1, rotor_inertia=J,
               disturbance_amplitude=0.0)
    plant = build_plant(sc)
    exp = run_experiment(sc, plant=plant)
    tr = exp.trials[0]
    h = sc.dt
    J_y = J if coordinate == "screw_angle" else J / (sc.radius * sc.screw().tan_lead)
    acc = np.diff(tr.v[:, 0]) / h
    T = tr.tau[:-1, 0]
    moving = tr.v[1:, 0] != 0.0
    lam = np.where(tr.v[1:, 0] >= 0.0, plant.lambda_up, plant.lambda_down)
    m11 = np.array([plant.joint1_mass(x) for x in lam]) + J_y
    G1 = np.array([plant.joint1_gravity(x) for x in lam])
    np.testing.assert_allclose((m11 * acc + G1)[moving], T[moving], rtol=DYNAMICS_TOL,
                               atol=DYNAMICS_TOL, err_msg="T = (m11 + J_y) y1'' + G1")
    # and the recorded nut force is what reaches the screw: F = (T - J_y y1'') / (r Lambda)
    F = tr.nut_force[:-1]
    np.testing.assert_allclose(F[moving], ((T - J_y * acc) / (plant.radius * lam))[moving],
                               rtol=DYNAMICS_TOL, err_msg="nut force with the rotor")


def test_torque_limit_saturates_every_applied_command():
    limit = np.array([1.0, 40.0, 12.0])
    exp = run_experiment(short(torque_limit=tuple(limit)))
    peak = np.max([np.abs(tr.tau).max(axis=0) for tr in exp.trials], axis=0)
    assert np.all(peak <= limit + 1e-12), peak
    assert np.any(np.isclose(peak, limit, rtol=0, atol=1e-12)), "no limit was reached"
    free = run_experiment(short())
    assert np.any(np.max([np.abs(tr.tau).max(axis=0) for tr in free.trials], axis=0)
                  > limit), "without the limit some command exceeds it"


def test_sampled_controller_holds_its_command():
    m = 2  # 5 kHz at dt = 0.1 ms (the paper's gains diverge at 2 kHz: see the actuator study)
    sc = short(coordinate="direct", dt=1e-4, output_rate=1e4, duration=0.2, iterations=2,
               control_rate=1.0 / (m * 1e-4))
    exp = run_experiment(sc)
    assert exp.status == "ok", exp.message
    for tr in exp.trials:
        tau = tr.tau
        blocks = tau[: (len(tau) // m) * m].reshape(-1, m, 3)
        np.testing.assert_array_equal(blocks, np.repeat(blocks[:, :1], m, axis=1),
                                      err_msg="command not held between samples")
        theta = tr.theta[: (len(tau) // m) * m].reshape(-1, m, 5)
        np.testing.assert_array_equal(theta, np.repeat(theta[:, :1], m, axis=1))
        assert np.any(blocks[1:, 0] != blocks[:-1, 0]), "the command should change per sample"


def test_sampled_controller_at_every_step_is_the_explicit_scheme():
    # without a screw both use the same explicit Euler step, so the results agree exactly
    base = short(coordinate="direct", scheme="explicit", iterations=2, dt=1e-4, duration=0.2)
    assert_identical(run_experiment(base.replace(control_rate=1.0 / base.dt)),
                     run_experiment(base), "control_rate = 1/dt vs scheme = explicit")
