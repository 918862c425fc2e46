"""The sign inclusion's two methods: the enumeration of the 3^n sign patterns (n <= 3, and the
reference here) and the active-set method (n > 3), against each other and against independent
checks.

0 in A w - beta + s o Sgn(w) + gamma Sgn(w) |w|_1 is the optimality condition of the strictly
convex f(w) = 1/2 w'Aw - beta'w + s'|w| + gamma/2 |w|_1^2, so both methods must return its
unique minimiser.

Tolerances
----------
* ``RTOL_W = 1e-10``: w of the two methods, relative to max|w| (both end with the same face
  solve, so they agree bit for bit when they accept the same pattern; a different pattern is
  accepted only at a degenerate boundary, within the acceptance tolerance).
* ``ATOL_SIGMA = 1e-10``: the selection of Sgn(w) (in [-1, 1]).
* ``RTOL_RESIDUAL = 1e-9``: the inclusion residual A w - beta + s o sigma + gamma sigma |w|_1
  with the returned sigma, relative to 1 + |beta| + |A||w| (round-off of the face solve).
* ``RTOL_OBJECTIVE = 1e-9``: f(w) against scipy's L-BFGS-B on the smooth split w = u - v
  (u, v >= 0), relative to 1 + |f|: ours may not be higher.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from scipy.optimize import minimize

from pinilc.sim.kernel.inclusion import (
    ENUMERATION_MAX_N,
    SIGN_TOL,
    SINGULAR,
    SOLVED,
    active_set_max_solves,
    active_set_sign_inclusion,
    enumerate_sign_patterns,
    solve_sign_inclusion,
)
from pinilc.sim.kernel.solvers import sign_inclusion, system_record

RTOL_W = 1e-10
ATOL_SIGMA = 1e-10
RTOL_RESIDUAL = 1e-9
RTOL_OBJECTIVE = 1e-9
KINDS = ("plain", "ill", "coupled", "s0", "gamma0", "zeros", "w0")

#: sha256 of the outputs of solve_sign_inclusion on :func:`bit_identity_systems`, computed with
#: the solver before the active-set method (commit ed8fbba, enumeration for every n)
DIGEST_N_LE_3 = "2e1f64921c187a0a07c84edcd93a219541222841cb4a73daf11bb5df1b55daf4"


def call(solver, A, beta, s, gamma, hint=None):
    """One numba solver on a fresh system record: (status, w, sigma, pattern[, face solves])."""
    n = len(beta)
    has = hint is not None
    buf = system_record(A, beta, s, hint if has else np.zeros(n, dtype=np.int64))
    out = solver(buf[0], n, float(gamma), has, SIGN_TOL)
    Y = buf[0]
    w, sigma, pattern = Y["w"][:n].copy(), Y["sigma"][:n].copy(), Y["pattern"][:n].copy()
    if isinstance(out, tuple):
        return out[0], w, sigma, pattern, out[1]
    return out, w, sigma, pattern


def random_spd(rng, n, kind):
    """A symmetric positive definite matrix: Wishart-like, ill-conditioned (cond 1e2..1e6)
    or with a large rank-one coupling (off-diagonal terms up to ~50x the smallest eigenvalue)."""
    if kind == "ill":
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        A = (Q * np.logspace(0.0, rng.uniform(2.0, 6.0), n)) @ Q.T
    elif kind == "coupled":
        v = rng.normal(size=n)
        A = rng.uniform(5.0, 50.0) * np.outer(v, v) + rng.uniform(0.01, 1.0) * np.eye(n)
    else:
        B = rng.normal(size=(n, n))
        A = B @ B.T + 0.1 * np.eye(n)
    return 0.5 * (A + A.T)


def random_problem(rng, n, kind):
    """(A, beta, s, gamma) of one kind of KINDS; "zeros" builds beta from a chosen solution
    with about half its components 0 (sigma strictly inside (-1, 1) there), "w0" has the
    solution w = 0 exactly."""
    A = random_spd(rng, n, "plain" if kind in ("s0", "gamma0", "zeros", "w0")
                   else kind)
    scale = float(np.sqrt(np.diag(A)).mean())
    s = rng.uniform(0.0, 3.0, n) * scale * (kind != "s0")
    gamma = float(rng.uniform(0.0, 1.0)) * scale * (kind != "gamma0")
    if kind == "zeros":
        w = rng.normal(size=n) * (rng.uniform(size=n) < 0.5)
        sigma = np.where(w != 0.0, np.sign(w), rng.uniform(-0.9, 0.9, n))
        beta = A @ w + s * sigma + gamma * sigma * np.abs(w).sum()
    elif kind == "w0":
        beta = s * rng.uniform(-0.9, 0.9, n)
    else:
        beta = rng.normal(0.0, 3.0 * scale, n)
    return A, beta, s, gamma


def objective(A, beta, s, gamma, w):
    l1 = np.abs(w).sum()
    return 0.5 * w @ A @ w - beta @ w + s @ np.abs(w) + 0.5 * gamma * l1 * l1


def assert_solves(A, beta, s, gamma, w, sigma, what):
    """The inclusion with the returned selection, sigma in [-1, 1], sigma = sign(w) off 0."""
    l1 = np.abs(w).sum()
    res = A @ w - beta + s * sigma + gamma * sigma * l1
    scale = 1.0 + np.abs(beta).max() + np.abs(A).max() * np.abs(w).max()
    np.testing.assert_allclose(res / scale, 0.0, atol=RTOL_RESIDUAL,
                               err_msg=f"{what}: inclusion residual")
    assert np.all(np.abs(sigma) <= 1.0), f"{what}: |sigma| > 1"
    assert np.all(sigma[w > 0] == 1.0) and np.all(sigma[w < 0] == -1.0), (
        f"{what}: sigma is not sign(w) on the support")


def assert_same_solution(ref, got, what):
    wr, sr = ref[1], ref[2]
    wg, sg = got[1], got[2]
    scale = max(1.0, np.abs(wr).max())
    np.testing.assert_allclose(wg / scale, wr / scale, rtol=0.0, atol=RTOL_W,
                               err_msg=f"{what}: w")
    np.testing.assert_allclose(sg, sr, rtol=0.0, atol=ATOL_SIGMA, err_msg=f"{what}: sigma")


# --------------------------------------------------------------------------- n <= 3
def bit_identity_systems():
    """Deterministic systems of n = 1, 2, 3 built without BLAS (uniform draws, Python sums), so
    that the digest below does not depend on the machine's linear algebra: 2,400 systems, a
    third with s = 0 or gamma = 0, half hinted with a random pattern."""
    rng = np.random.default_rng(20261215)
    out = []
    for n in (1, 2, 3):
        for k in range(800):
            B = rng.uniform(-1.0, 1.0, (n, n)).tolist()
            A = np.array([[sum(B[i][m] * B[j][m] for m in range(n)) + (0.05 if i == j else 0.0)
                           for j in range(n)] for i in range(n)])
            beta = rng.uniform(-3.0, 3.0, n)
            s = rng.uniform(0.0, 2.0, n) * (k % 3 != 0)
            gamma = float(rng.uniform(0.0, 1.0)) * (k % 3 != 1)
            hint = rng.integers(-1, 2, n).astype(np.int64) if k % 2 else None
            out.append((A, beta, s, gamma, hint))
    return out


def test_n_le_3_is_bit_identical_to_the_previous_solver():
    """n <= ENUMERATION_MAX_N = 3 runs the enumeration, whose outputs (status, w, sigma,
    pattern) are hashed and compared with those of the solver before this change."""
    assert ENUMERATION_MAX_N == 3
    digest = hashlib.sha256()
    for A, beta, s, gamma, hint in bit_identity_systems():
        code, w, sigma, pattern = call(solve_sign_inclusion, A, beta, s, gamma, hint)
        for a in (np.int64(code), w, sigma, pattern):
            digest.update(a.tobytes())
    assert digest.hexdigest() == DIGEST_N_LE_3, "n <= 3 results differ from commit ed8fbba"


@pytest.mark.parametrize("n", [1, 2, 3])
def test_n_le_3_is_the_enumeration(n):
    rng = np.random.default_rng(300 + n)
    for k in range(300):
        A, beta, s, gamma = random_problem(rng, n, KINDS[k % len(KINDS)])
        hint = rng.integers(-1, 2, n) if k % 2 else None
        ref = call(enumerate_sign_patterns, A, beta, s, gamma, hint)
        got = call(solve_sign_inclusion, A, beta, s, gamma, hint)
        assert ref[0] == got[0] == SOLVED
        for a, b, name in zip(ref[1:], got[1:], ("w", "sigma", "pattern"), strict=True):
            np.testing.assert_array_equal(b, a, err_msg=f"n={n}, system {k}: {name}")
        # and the active-set method, which n <= 3 does not use, finds the same minimiser
        act = call(active_set_sign_inclusion, A, beta, s, gamma, hint)
        assert act[0] == SOLVED, f"n={n}, system {k}: active set status {act[0]}"
        assert_same_solution(ref, act, f"n={n}, system {k}, active set")


# --------------------------------------------------------------------------- n = 4, 5
@pytest.mark.parametrize("n", [4, 5])
@pytest.mark.parametrize("kind", KINDS)
def test_active_set_equals_the_enumeration(n, kind):
    """400 systems per kind and n (5,600 in all), cold and hinted with a random pattern."""
    rng = np.random.default_rng(1000 * n + KINDS.index(kind))
    zero = 0
    for k in range(400):
        A, beta, s, gamma = random_problem(rng, n, kind)
        hint = rng.integers(-1, 2, n) if k % 2 else None
        ref = call(enumerate_sign_patterns, A, beta, s, gamma, hint)
        got = call(active_set_sign_inclusion, A, beta, s, gamma, hint)
        what = f"n={n}, {kind}, system {k}"
        assert ref[0] == SOLVED and got[0] == SOLVED, f"{what}: status {ref[0]}, {got[0]}"
        assert_same_solution(ref, got, what)
        assert_solves(A, beta, s, gamma, got[1], got[2], what)
        assert got[4] <= 4 * n + 4, f"{what}: {got[4]} face solves"
        full = call(solve_sign_inclusion, A, beta, s, gamma, hint)
        assert full[0] == SOLVED, f"{what}: solve_sign_inclusion status {full[0]}"
        np.testing.assert_array_equal(full[1], got[1], err_msg=f"{what}: solve_sign_inclusion")
        zero += int(np.sum(got[1] == 0.0))
    if kind in ("zeros", "w0"):
        assert zero >= 400 * n // 3, f"n={n}, {kind}: only {zero} zero components"
    if kind == "w0":
        assert zero == 400 * n, "w = 0 is the solution of every 'w0' system"


@pytest.mark.parametrize("n", [4, 5, 7])
def test_the_solution_pattern_as_hint_costs_one_face_solve(n):
    rng = np.random.default_rng(40 + n)
    for k in range(200):
        A, beta, s, gamma = random_problem(rng, n, KINDS[k % len(KINDS)])
        first = call(active_set_sign_inclusion, A, beta, s, gamma)
        again = call(active_set_sign_inclusion, A, beta, s, gamma, first[3])
        assert again[4] == 1, f"n={n}, system {k}: {again[4]} face solves"
        np.testing.assert_array_equal(again[1], first[1], err_msg=f"n={n}, system {k}: w")


@pytest.mark.parametrize("n", [3, 5, 7])
def test_the_hint_is_left_as_it_was(n):
    """The solver reads the hint and writes the accepted pattern to a field of its own (the
    step copies it back as the next hint): the hint field is unchanged, and a second call with
    the same hint gives the same answer bit for bit."""
    rng = np.random.default_rng(70 + n)
    for k in range(100):
        A, beta, s, gamma = random_problem(rng, n, KINDS[k % len(KINDS)])
        hint = rng.integers(-1, 2, n).astype(np.int64)
        buf = system_record(A, beta, s, hint)
        code = solve_sign_inclusion(buf[0], n, float(gamma), True, SIGN_TOL)
        np.testing.assert_array_equal(buf[0]["hint"][:n], hint, err_msg=f"n={n}, system {k}")
        ref = call(solve_sign_inclusion, A, beta, s, gamma, hint)
        assert code == ref[0] == SOLVED, f"n={n}, system {k}: status {code}"
        for a, name in zip(ref[1:], ("w", "sigma", "pattern"), strict=True):
            np.testing.assert_array_equal(buf[0][name][:n], a, err_msg=f"n={n}, system {k}: {name}")


# --------------------------------------------------------------------------- n = 6, 7, 9
def scipy_minimum(A, beta, s, gamma, x0):
    """min f by L-BFGS-B on the smooth split w = u - v, u, v >= 0 (an independent solver)."""
    n = len(beta)

    def fun(z):
        u, v = z[:n], z[n:]
        w = u - v
        l1 = u.sum() + v.sum()
        g = A @ w - beta
        f = 0.5 * w @ A @ w - beta @ w + s @ (u + v) + 0.5 * gamma * l1 * l1
        common = s + gamma * l1
        return f, np.concatenate([g + common, -g + common])

    z0 = np.concatenate([np.maximum(x0, 0.0), np.maximum(-x0, 0.0)])
    res = minimize(fun, z0, jac=True, method="L-BFGS-B", bounds=[(0.0, None)] * (2 * n),
                   options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 20000})
    return res.x[:n] - res.x[n:]


@pytest.mark.parametrize("n", [6, 7, 9])
def test_active_set_against_independent_checks(n):
    """The inclusion residual with the returned selection, the known solution of the "zeros"
    and "w0" systems, and no lower objective found by scipy (started from 0 and from our w
    perturbed)."""
    rng = np.random.default_rng(600 + n)
    for k in range(140):
        kind = KINDS[k % len(KINDS)]
        A, beta, s, gamma = random_problem(rng, n, kind)
        code, w, sigma, pattern, solves = call(active_set_sign_inclusion, A, beta, s, gamma)
        what = f"n={n}, {kind}, system {k}"
        assert code == SOLVED, f"{what}: status {code}"
        assert solves <= 4 * n + 4, f"{what}: {solves} face solves"
        assert_solves(A, beta, s, gamma, w, sigma, what)
        np.testing.assert_array_equal(pattern, np.sign(w).astype(np.int64) * (w != 0.0),
                                      err_msg=f"{what}: pattern")
        if kind == "w0":
            assert np.all(w == 0.0), f"{what}: w != 0"
        f0 = objective(A, beta, s, gamma, w)
        tol = RTOL_OBJECTIVE * (1.0 + abs(f0))
        for x0 in (np.zeros(n), w + 1e-3 * rng.normal(size=n) * (1.0 + np.abs(w).max())):
            ws = scipy_minimum(A, beta, s, gamma, x0)
            assert f0 <= objective(A, beta, s, gamma, ws) + tol, f"{what}: scipy found lower f"


def test_known_solution_with_zeros_is_found_exactly():
    """Systems built from a chosen w* (half of its components 0): the method returns w* to
    the round-off of a well-conditioned face solve."""
    rng = np.random.default_rng(77)
    for n in (6, 7, 9, 12):
        for k in range(60):
            B = rng.normal(size=(n, n))
            A = B @ B.T + n * np.eye(n)
            s, gamma = rng.uniform(0.1, 2.0, n), float(rng.uniform(0.0, 1.0))
            w_star = rng.normal(size=n) * (rng.uniform(size=n) < 0.5)
            sig = np.where(w_star != 0.0, np.sign(w_star), rng.uniform(-0.9, 0.9, n))
            beta = A @ w_star + s * sig + gamma * sig * np.abs(w_star).sum()
            w, sigma, pattern = sign_inclusion(A, beta, s, gamma)
            np.testing.assert_allclose(w, w_star, rtol=0.0, atol=1e-12 * (1 + np.abs(w_star).max()),
                                       err_msg=f"n={n}, system {k}: w")
            np.testing.assert_allclose(sigma, sig, rtol=0.0, atol=1e-10,
                                       err_msg=f"n={n}, system {k}: sigma")
            np.testing.assert_array_equal(w[w_star == 0.0], 0.0)


# --------------------------------------------------------------------------- any n
@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 8, 12, 20])
def test_wrapper_any_n(n):
    rng = np.random.default_rng(n)
    for k in range(20):
        A, beta, s, gamma = random_problem(rng, n, KINDS[k % len(KINDS)])
        w, sigma, pattern = sign_inclusion(A, beta, s, gamma)
        assert_solves(A, beta, s, gamma, w, sigma, f"n={n}, system {k}")
        w2, sigma2, pattern2 = sign_inclusion(A, beta, s, gamma, hint=pattern)
        np.testing.assert_array_equal(w2, w, err_msg=f"n={n}, system {k}: hinted w")


@pytest.mark.parametrize("n", [4, 7])
def test_singular_system_is_reported(n):
    with pytest.raises(ZeroDivisionError, match="singular"):
        sign_inclusion(np.zeros((n, n)), np.ones(n), np.zeros(n), 0.0)
    code, *_ = call(active_set_sign_inclusion, np.zeros((n, n)), np.ones(n), np.zeros(n), 0.0)
    assert code == SINGULAR


def test_face_solve_budget_is_linear_in_n():
    assert [active_set_max_solves(n) for n in (4, 7, 9)] == [60, 90, 110]


def test_degenerate_ill_conditioned_system_falls_back_to_the_enumeration():
    """At an exactly degenerate boundary (sigma_j = +-1 at w_j = 0) of an ill-conditioned A
    (cond 1e8) the computed face solutions can contradict the descent lemma; the active-set
    method then stops (NO_SOLUTION) and solve_sign_inclusion returns the enumeration's
    answer. The seeded search finds such a system among the first few hundred."""
    rng = np.random.default_rng(3)
    n = 4
    for k in range(2000):
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        A = (Q * np.logspace(0.0, 8.0, n)) @ Q.T
        A = 0.5 * (A + A.T)
        w = rng.normal(size=n) * (rng.uniform(size=n) < 0.5)
        sig = np.where(w != 0.0, np.sign(w), rng.choice([-1.0, 1.0], n))
        s = rng.uniform(0.0, 1.0, n) * np.sqrt(np.diag(A))
        gamma = float(rng.uniform(0.0, 1.0))
        beta = A @ w + s * sig + gamma * sig * np.abs(w).sum()
        act = call(active_set_sign_inclusion, A, beta, s, gamma)
        ref = call(enumerate_sign_patterns, A, beta, s, gamma)
        if act[0] != SOLVED and ref[0] == SOLVED:
            got = call(solve_sign_inclusion, A, beta, s, gamma)
            for a, b, name in zip(ref[1:], got[1:], ("w", "sigma", "pattern"), strict=True):
                np.testing.assert_array_equal(b, a, err_msg=f"system {k}: {name}")
            return
    pytest.fail("no degenerate system stopped the active-set method")
