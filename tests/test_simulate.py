"""The simulator and the controllers on Pinocchio's ABA.

Short experiments (0.3-0.5 s) keep the file fast; the full experiment lives in the benchmark and
in `pinilc reproduce`.
"""

from __future__ import annotations

import numpy as np
import pytest

from pinilc.control import AdaptiveILC, make_controller
from pinilc.model import paper
from pinilc.model.plant import Plant
from pinilc.sim.kernel.solvers import sign_inclusion
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import build_plant, run_experiment
from pinilc.sim.trial import evaluate_law

COORDS = ("screw_angle", "nut_position", "direct")


def short(**kw) -> Scenario:
    base = dict(iterations=2, duration=0.4, dt=1e-4, output_rate=10000.0)
    base.update(kw)
    return Scenario.paper().replace(**base)


@pytest.mark.parametrize("coordinate", COORDS)
def test_gamma_zero_equals_pd(coordinate):
    """With Gamma = 0 the adaptive ILC is exactly the PD law (same trajectory, bit for bit)."""
    a = run_experiment(short(coordinate=coordinate, gamma=[0.0] * 5))
    p = run_experiment(short(coordinate=coordinate, controller="pd"))
    for ta, tp in zip(a.trials, p.trials, strict=True):
        np.testing.assert_allclose(ta.q, tp.q, rtol=0, atol=1e-13,
                                   err_msg=f"{coordinate}: q of adaptive(Gamma=0) vs PD")
        np.testing.assert_allclose(ta.tau, tp.tau, rtol=0, atol=1e-11,
                                   err_msg=f"{coordinate}: commands of adaptive(Gamma=0) vs PD")


@pytest.mark.parametrize("coordinate", COORDS)
@pytest.mark.parametrize("controller", ["computed_torque", "pd_plus"])
def test_exact_model_laws_track(controller, coordinate):
    """With the exact model, no disturbance and e(0) = e'(0) = 0, the error dynamics of computed
    torque (e'' + Kd e' + Kp e = 0) and of PD+ (M e'' + (C + Kd) e' + Kp e = 0) keep e = 0;
    what remains is the O(dt) discretisation error: max|e| < 1e-3 (coordinate units) at
    dt = 1e-4 s, against 2e-2..2e-1 for plain PD."""
    exp = run_experiment(short(coordinate=coordinate, controller=controller,
                               disturbance_amplitude=0.0, iterations=1))
    assert exp.ok, exp.message
    err = exp.trials[0].max_abs_e
    assert np.all(err < 1e-3), f"{controller} in {coordinate}: max|e| = {err}"
    pd = run_experiment(short(coordinate=coordinate, controller="pd",
                              disturbance_amplitude=0.0, iterations=1))
    assert np.max(pd.trials[0].max_abs_e) > 10 * np.max(err), "PD should be far worse"


@pytest.mark.parametrize("scheme", ["implicit", "explicit"])
@pytest.mark.parametrize("coordinate", COORDS)
def test_applied_commands_reproduce_accelerations_through_rnea(coordinate, scheme):
    """The plant really runs on the model: RNEA(q_k, v_k, (v_{k+1}-v_k)/h), mapped to the
    coordinate's command units, equals the command plus the disturbance at every step."""
    dt = 1e-4 if scheme == "implicit" or coordinate == "direct" else 2e-6
    sc = short(coordinate=coordinate, scheme=scheme, dt=dt, duration=200 * dt,
               output_rate=1.0 / dt, iterations=1)
    exp = run_experiment(sc)
    assert exp.ok, exp.message
    tr = exp.trials[0]
    plant = build_plant(sc)
    acc = np.diff(tr.v, axis=0) / dt
    worst = 0.0
    for k in range(len(acc)):
        lam = tr.lam[k] if coordinate != "direct" else None
        if lam is not None and (tr.v[k + 1, 0] == 0.0):
            continue  # a step where the nut stuck: the reaction, not the law, holds it
        u = plant.inverse_dynamics(tr.q[k], tr.v[k], acc[k], lam=lam)
        d = tr.disturbance_amplitude * np.sin(tr.t[k])
        scale = np.maximum(1.0, np.abs(tr.tau[k]))
        worst = max(worst, float(np.max(np.abs(u - (tr.tau[k] + d)) / scale)))
    assert worst < 1e-8, f"{coordinate}/{scheme}: RNEA vs applied command, rel dev {worst:.2e}"


@pytest.mark.parametrize("coordinate", COORDS)
def test_energy_conserved_without_gravity_torque_friction(coordinate):
    """g = 0, no disturbance, zero command (PD with zero gains), f = 0: kinetic energy is
    conserved up to the symplectic Euler scheme's O(h) bounded error: the drift halves when h
    halves (ratio in [1.7, 2.3]) and is below 1e-3 relative at h = 1e-4 s."""
    drift = []
    for dt in (1e-4, 5e-5):
        sc = short(coordinate=coordinate, controller="pd", kp=[0, 0, 0], kd=[0, 0, 0], g=0.0,
                   friction=0.0, disturbance_amplitude=0.0, iterations=1, dt=dt, duration=0.4,
                   output_rate=1000.0)
        exp = run_experiment(sc)
        assert exp.ok, exp.message
        tr = exp.trials[0]
        plant = build_plant(sc)
        ke = np.array([plant.kinetic_energy(q, v) for q, v in zip(tr.q, tr.v, strict=True)])
        drift.append(float(np.max(np.abs(ke - ke[0])) / ke[0]))
    assert drift[0] < 1e-3, f"{coordinate}: kinetic-energy drift {drift[0]:.2e} at h=1e-4"
    ratio = drift[0] / drift[1]
    assert 1.7 < ratio < 2.3, f"{coordinate}: drift ratio h/(h/2) = {ratio:.3f} (first order: 2)"


def pinocchio_psi(plant, params, q, v, lam):
    """psi of eq. (2) from Pinocchio, not from the law's closed form: G + C q'_d = psi zeta with
    zeta = [k q'2d, k q'3d, M, 0], k = -l1 l2 m3 / 2, gives psi = [C[:, 1] / k, C[:, 2] / k,
    G / M, 0] (C[:, 0] = 0: the lift is decoupled), G in command units (row 1 / (F / u))."""
    k = -0.5 * params.l1 * params.l2 * params.m3
    C = plant.coriolis_matrix(q, v)
    G = plant.gravity(q, lam)
    return np.column_stack([C[:, 1] / k, C[:, 2] / k, G / params.total_mass, np.zeros(3)])


@pytest.mark.parametrize("scheme", ["implicit", "explicit"])
def test_theta_update_law_at_stored_samples(scheme):
    """theta_i(t) = theta_{i-1}(t) + Gamma phi^T e' (eq. (7)) at every stored sample, with
    phi = [psi(q, q'), sgn(e')] and psi from Pinocchio's C and G (independent of the law)."""
    coordinate = "direct" if scheme == "explicit" else "screw_angle"
    sc = short(coordinate=coordinate, scheme=scheme, iterations=3, output_rate=2000.0)
    exp = run_experiment(sc)
    assert exp.ok, exp.message
    gamma = np.diag(sc.gamma)
    params = sc.arm_parameters()
    plant = build_plant(sc)
    for i in (1, 2):
        prev, cur = exp.trials[i - 1], exp.trials[i]
        for k in range(0, len(cur.t), 7):
            psi = pinocchio_psi(plant, params, cur.q[k], cur.v[k], cur.lam[k])
            phi = np.column_stack([psi, cur.sigma[k]])
            expected = prev.theta[k] + gamma @ phi.T @ cur.edot_law[k]
            np.testing.assert_allclose(cur.theta[k], expected, rtol=1e-10, atol=1e-12,
                                       err_msg=f"theta law at iteration {i + 1}, sample {k}")
            if scheme == "explicit":
                np.testing.assert_array_equal(cur.edot_law[k], cur.edot[k])
                np.testing.assert_array_equal(cur.sigma[k], np.sign(cur.edot[k]))


def test_theta_starts_at_zero_and_theta5_never_decreases():
    exp = run_experiment(short(iterations=3))
    t5 = np.array([tr.theta[:, 4] for tr in exp.trials])
    assert np.all(np.diff(t5, axis=0) >= -1e-15), "theta_5 decreased between iterations"
    first = exp.trials[0]
    np.testing.assert_allclose(first.theta[0] - 0.0,
                               np.diag(exp.scenario.gamma) @ np.column_stack(
                                   [paper.psi(first.q[0], first.v[0], exp.scenario.arm_parameters(),
                                              exp.scenario.screw(), coordinate="screw_angle",
                                              lam=first.lam[0]), first.sigma[0]]).T
                               @ first.edot_law[0], rtol=1e-10, atol=1e-14,
                               err_msg="theta_1 = 0 + Gamma phi^T e' at t = 0")


@pytest.mark.parametrize("coordinate", COORDS)
def test_psi_of_controller_matches_paper_identity(coordinate):
    """The controller's psi (per coordinate) satisfies G + C q'_d = psi zeta (eq. (2))."""
    sc = short(coordinate=coordinate)
    plant = build_plant(sc)
    ctrl = AdaptiveILC(sc.kp, sc.kd, sc.gamma, plant)
    ctrl.begin_experiment(10, 1)
    rng = np.random.default_rng(3)
    params = sc.arm_parameters()
    for _ in range(50):
        q, v, vd = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        lam = plant.lam(v[0])
        out = evaluate_law(ctrl, plant, 0, q, v, np.zeros(3), np.zeros(3), np.zeros(3), vd,
                          np.zeros(3))
        psi = out["scratch"][:12].reshape(3, 4)  # the law's psi (row-major), then the zone flag
        lhs = plant.gravity(q, lam) + plant.coriolis_matrix(q, v) @ vd
        np.testing.assert_allclose(lhs, psi @ paper.zeta(params, vd), rtol=1e-12, atol=1e-12,
                                   err_msg=f"G + C q'_d = psi zeta in {coordinate}")


@pytest.mark.parametrize("coordinate", COORDS)
def test_step_independence_of_implicit_scheme(coordinate):
    """The implicit scheme (first order) changes the per-iteration max|e| by < 5 % when dt
    halves, where the error is above 1e-4 (coordinate units); below that (joint 1 while it
    slides, e ~ 1e-6 rad of screw rotation, i.e. the O(h) error of integrating q'_d) by < 1e-5
    absolute. screw_angle is where an explicit scheme is unstable at these steps."""
    a = run_experiment(short(dt=1e-4, iterations=2, output_rate=1000.0, coordinate=coordinate))
    b = run_experiment(short(dt=5e-5, iterations=2, output_rate=1000.0, coordinate=coordinate))
    ea, eb = a.metric_array("max_abs_e"), b.metric_array("max_abs_e")
    big = eb > 1e-4
    rel = np.max(np.abs(ea - eb)[big] / eb[big])
    assert rel < 0.05, f"{coordinate}: max rel change {rel:.3g}"
    assert np.all(np.abs(ea - eb)[~big] < 1e-5), f"{coordinate}: {ea} vs {eb}"


def test_explicit_scheme_diverges_in_screw_angle_with_a_status():
    """The stiff joint-1 loop (pole ~ -Kd/m11 ~ -2.7e5 1/s) makes explicit Euler at 1e-4 s
    blow up: the result is a status naming iteration, time and joint, not NaN arrays."""
    exp = run_experiment(short(scheme="explicit", iterations=2))
    assert exp.status == "diverged"
    assert "iteration 1" in exp.message and "joint 1" in exp.message and "t = " in exp.message
    tr = exp.trials[-1]
    assert tr.status == "diverged" and len(tr.t) < int(0.4 / 1e-4)
    for name in ("q", "v", "tau", "e", "edot"):
        assert np.all(np.isfinite(getattr(tr, name))), f"{name} holds non-finite values"


def test_disturbance_draw_recorded_and_reproducible():
    a = run_experiment(short(seed=7, iterations=3, duration=0.1))
    b = run_experiment(short(seed=7, iterations=3, duration=0.1))
    c = run_experiment(short(seed=8, iterations=3, duration=0.1))
    da = [t.disturbance_amplitude for t in a.trials]
    assert da == [t.disturbance_amplitude for t in b.trials]
    assert da != [t.disturbance_amplitude for t in c.trials]
    assert all(-1 <= x <= 1 for x in da) and a.seed == 7
    np.testing.assert_array_equal(a.trials[-1].q, b.trials[-1].q)


def test_no_disturbance_when_amplitude_zero():
    exp = run_experiment(short(disturbance_amplitude=0.0, iterations=2, duration=0.1))
    assert all(t.disturbance_amplitude == 0.0 for t in exp.trials)


def test_sign_inclusion_solver_is_the_convex_minimiser():
    """The implicit step's solver returns the unique minimiser of the convex problem: compare
    with a brute-force grid refinement around it at seeded random instances."""
    rng = np.random.default_rng(11)
    for _ in range(100):
        B = rng.normal(size=(3, 3))
        A = B @ B.T + 0.1 * np.eye(3)
        beta, s, g = rng.normal(size=3) * 2, np.abs(rng.normal(size=3)), abs(rng.normal())
        w, sigma, _ = sign_inclusion(A, beta, s, g)
        w = np.array(w)

        def f(x, A=A, beta=beta, s=s, g=g):
            return 0.5 * x @ A @ x - beta @ x + s @ np.abs(x) + 0.5 * g * np.sum(np.abs(x))**2

        f0 = f(w)
        for d in rng.normal(size=(200, 3)) * 1e-3:
            assert f(w + d) >= f0 - 1e-12, "a nearby point has a lower objective"
        # inclusion residual with the returned selection
        res = A @ w - beta + s * np.array(sigma) + g * np.array(sigma) * np.sum(np.abs(w))
        np.testing.assert_allclose(res, 0, atol=1e-10, err_msg="inclusion residual")
        assert np.all(np.abs(sigma) <= 1 + 1e-12)


def test_tanh_boundary_layer_runs_and_is_close_to_exact_sign():
    a = run_experiment(short(sign="tanh", sign_epsilon=1e-4, iterations=2))
    b = run_experiment(short(sign="exact", iterations=2))
    assert a.ok and b.ok
    ea, eb = a.metric_array("max_abs_e"), b.metric_array("max_abs_e")
    # within 1 % where the error is large; joint 1 slides at ~1e-6 rad where tanh's layer shows
    np.testing.assert_allclose(ea, eb, rtol=0.01, atol=1e-5,
                               err_msg="tanh(e'/1e-4) vs exact sgn: max|e| per iteration")


@pytest.mark.parametrize("name", ["pd", "pd_plus", "computed_torque", "arimoto_ilc",
                                  "adaptive_ilc"])
def test_every_controller_runs(name):
    exp = run_experiment(short(controller=name, iterations=2, duration=0.2))
    assert exp.ok, exp.message
    assert exp.iterations == 2


def test_arimoto_learning_reduces_error():
    exp = run_experiment(short(controller="arimoto_ilc", coordinate="direct", iterations=4,
                               disturbance_amplitude=0.0, duration=1.0, dt=1e-3,
                               output_rate=100.0))
    e = exp.metric_array("max_abs_e")
    assert np.all(e[-1, 1:] < e[0, 1:]), f"Arimoto ILC did not reduce joint 2-3 errors: {e}"


def test_signed_lambda_convention_applies_the_negative_lambda_down():
    """Eq. (4)'s literal negative Lambda_d flips the plant gain while the nut moves down: the
    step applies it (recorded Lambda < 0 there, > 0 under the magnitude convention) and the
    stored data stay finite whatever the run's status."""
    kw = dict(coordinate="nut_position", duration=4.0, dt=1e-4, iterations=1,
              output_rate=100.0)
    signed = run_experiment(short(lambda_convention="signed", **kw))
    plain = run_experiment(short(**kw))
    tr = signed.trials[-1]
    assert np.all(np.isfinite(tr.q)) and np.all(np.isfinite(tr.tau))
    assert tr.lam.min() < 0.0 < plain.trials[-1].lam.min(), (
        f"recorded Lambda: signed {tr.lam.min()}, magnitude {plain.trials[-1].lam.min()}")
    assert signed.status == "ok" or signed.message, "a stopped run says why"


def test_plant_rejects_bad_coordinate():
    sc = short()
    with pytest.raises(ValueError, match="coordinate"):
        Plant(build_plant(sc).arm, sc.screw(), coordinate="motor")


def test_make_controller_names_unknown():
    sc = short()
    with pytest.raises(ValueError, match="controller"):
        make_controller(type("S", (), {"controller": "lqr"})(), build_plant(sc))
