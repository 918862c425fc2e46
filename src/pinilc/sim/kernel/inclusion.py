"""The implicit step's algebraic problem: a linear system with set-valued sign terms.

With the implicit (backward) Euler treatment of the velocity feedback, every controller's
command is, in the end-of-step velocity error w = q'_d(t+h) - q'(t+h),

    u(w) = tau0 + K w + s o Sgn(w) + gamma Sgn(w) sum_l |w_l|,

and the plant's velocity update M (q'(t+h) - q'(t) - h a0) / h = u(w) - tau0 turns into the
inclusion

    0 in A w - beta + s o Sgn(w) + gamma Sgn(w) |w|_1,           A = M / h + K.

For a symmetric positive definite A, s >= 0 and gamma >= 0 it is the optimality condition of the
strictly convex problem

    min_w  f(w) = 1/2 w'Aw - beta'w + sum_j s_j |w_j| + gamma/2 |w|_1^2,

whose unique minimiser is computed exactly. This is the implicit Euler discretisation of
sliding-mode control (Acary & Brogliato, Systems & Control Letters 59, 2010): a component may
land exactly on w_j = 0 (sliding) with a Filippov selection sigma_j in [-1, 1], so there is no
numerical chattering and the result does not depend on the step size through the switching
term.

Both methods below accept a sign pattern p in {-1, 0, 1}^n the same way (:func:`_try_pattern`):
on the face F = {j : p_j != 0}, w_j = 0 off F, f is the quadratic
q_p(w) = 1/2 w'Aw - beta'w + sum_F s_j p_j w_j + gamma/2 (p'w)^2, whose minimiser solves

    (A_FF + gamma p_F p_F') w_F = beta_F - s_F o p_F;

the pattern is the solution's if sign(w_F) agrees with p_F and every j off F has
|beta_j - (A w)_j| <= s_j + gamma |w|_1 (up to ``tol`` (1 + |beta_j|)), sigma_j being their ratio.

* n <= :data:`ENUMERATION_MAX_N` (= 3, the paper's arm; its results are held bit for bit):
  :func:`enumerate_sign_patterns` tries the previous step's pattern, the signs of A^-1 beta,
  then all 3^n patterns (27 at n = 3).
* n > 3: :func:`active_set_sign_inclusion`, a primal active-set method (the feature-sign search
  of Lee, Battle, Raina & Ng, NIPS 2006, with the gamma term; Lawson & Hanson's NNLS for the
  l1 norm). It keeps a point x with pattern p = sign(x) and, from the hinted pattern (or the
  signs of A^-1 beta), repeats: solve the face of p for y; if y has p's signs, x = y, accept
  or add the j off F with the largest violation |g_j| - s_j - gamma |x|_1 (g = Ax - beta)
  with p_j = -sign(g_j); otherwise step from x towards y up to the first component that
  reaches 0 and drop it. The first y, that of the hint, starts it with its contradicting
  components set to 0. Each face solve is O(n^3) in the step's scratch.

Why it terminates. q_p <= f on span(F) with equality on the closed orthant of p, so a y with
p's signs minimises f over all of span(F). A step towards y stays in that orthant and strictly
lowers q_p = f; each partial step removes a component, so at most |F| of them separate two full
steps. At a full step x minimises f on span(F), and for the added j the directional derivative
of q_p along p_j e_j is -(|g_j| - s_j - gamma |x|_1) < 0, which makes y_j p_j > 0 on the enlarged
face (the NNLS lemma: the minimiser of a strictly convex quadratic on the enlarged subspace
moves into the descent direction); so f strictly decreases from one full step to the next, no
support set repeats and the method stops after finitely many face solves at the KKT point, i.e.
the solution. Finitely, not provably polynomially (as for every active-set method): measured,
one face solve when the hint is right and at most ~3 n on the random systems of
tests/test_inclusion.py (which checks <= 4 n + 4; the budget :func:`active_set_max_solves` is
10 n + 20). Only round-off can break the lemma: at an exactly degenerate boundary
(sigma_j = +-1 at w_j = 0) of an ill-conditioned A (seen from cond 1e4 on, in 2 of 750 such
systems at n = 5) a face solution can contradict it; the method then reports NO_SOLUTION and
:func:`solve_sign_inclusion` falls back to the enumeration (exact, up to 3^n face solves).

With the boundary layer (Sgn replaced by tanh(w / eps)) the equation is smooth and is solved by
damped Newton iterations.

The one definition of these solvers: numba functions on a *system record* (:func:`system_dtype`:
the problem A, beta, s, the hint and Newton's start, the solution and the scratch, any n), which
numba passes by pointer: a call that passed the dozen arrays of a system cost about 100 ns,
measured. Both engines run them (:mod:`pinilc.sim.kernel.implicit`); from Python,
:mod:`pinilc.sim.kernel.solvers` wraps them for NumPy arrays. Systems of n <= 3 are solved with the
closed-form (Cramer) formulas, larger ones by Gaussian elimination with partial pivoting.
Nothing here raises: every solver returns a status code
(``SOLVED``, ``NO_SOLUTION``, ``SINGULAR``).
"""

from __future__ import annotations

import math

import numpy as np

from pinilc.jit import jit, jit_inline

#: status codes of the solvers
SOLVED = 1
NO_SOLUTION = 0   # no sign pattern fits / Newton did not converge
SINGULAR = -1     # a zero determinant or pivot

#: sign-pattern tolerance and Newton's settings (the defaults of the step)
SIGN_TOL = 1e-12
TANH_TOL = 1e-13
TANH_MAX_ITER = 60

#: the largest n whose sign inclusion is solved by enumerating the 3^n sign patterns (the
#: paper's arm, n = 3, keeps the enumeration and its results bit for bit); larger systems use
#: the active-set method
ENUMERATION_MAX_N = 3


#: the fields of a system record (:func:`system_dtype`): the problem, its solution, scratch
SYSTEM_VECTORS = ("beta", "s", "w", "sigma", "w0", "rhs", "sol", "F", "sg", "dsig", "dw", "wtry",
                  "Ftry", "sgtry")
SYSTEM_INTS = ("hint", "pattern", "idx")


def system_dtype(n: int) -> np.dtype:
    """One system of the solvers, as a record of fixed-size fields (size n, at least 1).

    The problem ``A`` (n, n), ``beta``, ``s``, the start ``w0`` (Newton's) and the sign pattern
    ``hint``; the solution ``w``, ``sigma`` and the accepted ``pattern``; the scratch of the
    face solves (``idx``, ``sub``, ``rhs``, ``sol``, ``work``) and of Newton's method (``F``,
    ``sg``, ``dsig``, ``dw``, ``wtry``, ``Ftry``, ``sgtry``, ``J``). The solvers take the record
    and scalars only: numba passes a record by pointer, where a call with the dozen arrays
    of a system costs about 100 ns (measured).
    """
    n = max(1, int(n))
    return np.dtype([(f, "f8", (n,)) for f in SYSTEM_VECTORS]
                    + [(f, "i8", (n,)) for f in SYSTEM_INTS]
                    + [("A", "f8", (n, n)), ("sub", "f8", (n, n)), ("J", "f8", (n, n)),
                       ("work", "f8", (n, n + 1))])


@jit_inline
def solve_linear(A, b, n, x, work):
    """Solve A[:n, :n] x = b[:n] into ``x``; returns False if the matrix is singular.

    n <= 3: Cramer's rule (the closed forms below); n > 3: Gaussian elimination with partial
    pivoting in ``work`` (at least (n, n + 1)). Inlined into its callers (which pass a system
    record's fields), so no call boundary takes arrays.
    """
    if n == 0:
        return True
    if n == 1:
        if A[0, 0] == 0.0:
            return False
        x[0] = b[0] / A[0, 0]
        return True
    if n == 2:
        a, c = A[0, 0], A[0, 1]
        d, f = A[1, 0], A[1, 1]
        det = a * f - c * d
        if det == 0.0:
            return False
        x0 = (b[0] * f - c * b[1]) / det
        x1 = (a * b[1] - d * b[0]) / det
        x[0] = x0
        x[1] = x1
        return True
    if n == 3:
        a11, a12, a13 = A[0, 0], A[0, 1], A[0, 2]
        a21, a22, a23 = A[1, 0], A[1, 1], A[1, 2]
        a31, a32, a33 = A[2, 0], A[2, 1], A[2, 2]
        c11 = a22 * a33 - a23 * a32
        c12 = a23 * a31 - a21 * a33
        c13 = a21 * a32 - a22 * a31
        det = a11 * c11 + a12 * c12 + a13 * c13
        if det == 0.0:
            return False
        b1, b2, b3 = b[0], b[1], b[2]
        x1 = (b1 * c11 + a12 * (a23 * b3 - b2 * a33) + a13 * (b2 * a32 - a22 * b3)) / det
        x2 = (a11 * (b2 * a33 - a23 * b3) + b1 * c12 + a13 * (a21 * b3 - b2 * a31)) / det
        x3 = (a11 * (a22 * b3 - b2 * a32) + a12 * (b2 * a31 - a21 * b3) + b1 * c13) / det
        x[0] = x1
        x[1] = x2
        x[2] = x3
        return True
    for i in range(n):
        for j in range(n):
            work[i, j] = A[i, j]
        work[i, n] = b[i]
    for col in range(n):
        piv = col
        big = abs(work[col, col])
        for r in range(col + 1, n):
            if abs(work[r, col]) > big:
                big = abs(work[r, col])
                piv = r
        if big == 0.0:
            return False
        if piv != col:
            for j in range(col, n + 1):
                tmp = work[col, j]
                work[col, j] = work[piv, j]
                work[piv, j] = tmp
        for r in range(col + 1, n):
            f = work[r, col] / work[col, col]
            for j in range(col, n + 1):
                work[r, j] -= f * work[col, j]
    for i in range(n - 1, -1, -1):
        acc = work[i, n]
        for j in range(i + 1, n):
            acc -= work[i, j] * x[j]
        x[i] = acc / work[i, i]
    return True


@jit
def solve_unconstrained(Y, n):
    """Y.sol = A^-1 beta of the system record ``Y``; False if A is singular."""
    return solve_linear(Y.A, Y.beta, n, Y.sol, Y.work)


@jit
def solve_decoupled(Y, n):
    """Solve M x = r of the record ``Y`` (M = Y.A symmetric, r = Y.beta, x into Y.w; n x n),
    joints with no coupling solved alone.

    A joint j whose row and column of M are zero off the diagonal (the paper's lift: a
    prismatic z axis under revolute z axes) is solved by one division; the remaining block by
    :func:`solve_linear` (Y.idx, Y.sub, Y.rhs, Y.sol, Y.work as scratch). Returns False if a
    block is singular.
    """
    M, r, x, idx, sub, rhs, sol = Y.A, Y.beta, Y.w, Y.idx, Y.sub, Y.rhs, Y.sol
    m = 0
    for j in range(n):
        alone = True
        for i in range(n):
            if i != j and (M[i, j] != 0.0 or M[j, i] != 0.0):
                alone = False
                break
        if alone:
            if M[j, j] == 0.0:
                return False
            x[j] = r[j] / M[j, j]
        else:
            idx[m] = j
            m += 1
    if m == 0:
        return True
    for a in range(m):
        for b in range(m):
            sub[a, b] = M[idx[a], idx[b]]
        rhs[a] = r[idx[a]]
    if not solve_linear(sub, rhs, m, sol, Y.work):
        return False
    for a in range(m):
        x[idx[a]] = sol[a]
    return True


@jit
def _pattern_digit(d):
    """Digit of itertools.product((1, -1, 0), ...) -> sign."""
    return 1 if d == 0 else (-1 if d == 1 else 0)


@jit
def _face_solve(Y, p, n, gamma):
    """The minimiser of the inclusion's quadratic on the face of the pattern ``p`` (Y.hint or
    Y.pattern).

    With F = {j : p_j != 0} and w_j = 0 off F, the equations of F are
    (A_FF + gamma p_F p_F') w_F = beta_F - s_F o p_F. Writes the face's indices in increasing
    order to ``Y.idx[:nf]`` and its solution to ``Y.sol[:nf]``; returns nf, or -1 if the
    face's matrix is singular.
    """
    A, beta, s, idx, sub, rhs = Y.A, Y.beta, Y.s, Y.idx, Y.sub, Y.rhs
    nf = 0
    for j in range(n):
        if p[j] != 0:
            idx[nf] = j
            nf += 1
    for a in range(nf):
        ja = idx[a]
        for b in range(nf):
            jb = idx[b]
            sub[a, b] = A[ja, jb] + gamma * float(p[ja]) * float(p[jb])
        rhs[a] = beta[ja] - s[ja] * float(p[ja])
    if not solve_linear(sub, rhs, nf, Y.sol, Y.work):
        return -1
    return nf


@jit
def _row_residual(A, beta, w, j, n):
    """beta_j - (A w)_j: the residual of row j, off the support where w_j = 0."""
    acc = 0.0
    for m in range(n):
        acc += A[j, m] * w[m]
    return beta[j] - acc


@jit
def _accept(Y, p, n, gamma, tol, nf):
    """Check the face solution of :func:`_face_solve` against the inclusion.

    Writes Y.w (the face solution, zeros off the face) and returns NO_SOLUTION at the first
    component whose sign contradicts ``p``; otherwise checks every j off the face,
    |beta_j - (A w)_j| <= s_j + gamma |w|_1 (+ tol (1 + |beta_j|)), writing the selection
    sigma_j in [-1, 1] (sigma_j = p_j on the face) to Y.sigma. Returns SOLVED or NO_SOLUTION.
    """
    A, beta, s, w, sigma, idx, sol = Y.A, Y.beta, Y.s, Y.w, Y.sigma, Y.idx, Y.sol
    for j in range(n):
        w[j] = 0.0
    for a in range(nf):
        ja = idx[a]
        xa = sol[a]
        if xa * float(p[ja]) < 0.0:
            return NO_SOLUTION
        w[ja] = xa
    l1 = 0.0
    for j in range(n):
        l1 += abs(w[j])
    for j in range(n):
        sigma[j] = float(p[j])
    for j in range(n):
        if p[j] != 0:
            continue
        r = _row_residual(A, beta, w, j, n)
        cap = s[j] + gamma * l1
        if abs(r) > cap + tol * (1.0 + abs(beta[j])):
            return NO_SOLUTION
        y = 0.0
        if cap > 0.0:
            y = r / cap
            y = y if y < 1.0 else 1.0
            y = y if y > -1.0 else -1.0
        sigma[j] = y
    return SOLVED


@jit
def _try_pattern(Y, use_hint, n, gamma, tol):
    """Solve the inclusion of the record ``Y`` for the sign pattern Y.hint (``use_hint``) or
    Y.pattern and check it. Returns SOLVED (Y.w, Y.sigma written), NO_SOLUTION (pattern
    rejected) or SINGULAR."""
    p = Y.hint if use_hint else Y.pattern
    nf = _face_solve(Y, p, n, gamma)
    if nf < 0:
        return SINGULAR
    return _accept(Y, p, n, gamma, tol, nf)


@jit
def enumerate_sign_patterns(Y, n, gamma, has_hint, tol):
    """The sign inclusion of the record ``Y`` solved by enumeration: the method of
    :func:`solve_sign_inclusion` for n <= :data:`ENUMERATION_MAX_N` (arguments and return value
    the same).

    Tries the Y.hint pattern (entries -1, 0, 1; if ``has_hint``), then the signs of
    A^-1 beta, then all 3^n patterns in ``itertools.product((1, -1, 0), repeat=n)`` order,
    and returns the first that :func:`_try_pattern` accepts (in Y.pattern).
    """
    pattern = Y.pattern
    if has_hint:
        code = _try_pattern(Y, True, n, gamma, tol)
        if code != NO_SOLUTION:
            for j in range(n):
                pattern[j] = Y.hint[j]
            return code
    if not solve_unconstrained(Y, n):
        return SINGULAR
    for j in range(n):
        x = Y.sol[j]
        pattern[j] = 1 if x > 0 else (-1 if x < 0 else 0)
    code = _try_pattern(Y, False, n, gamma, tol)
    if code != NO_SOLUTION:
        return code
    total = 1
    for _ in range(n):
        total *= 3
    for index in range(total):
        rest = index
        for j in range(n - 1, -1, -1):
            pattern[j] = _pattern_digit(rest % 3)
            rest //= 3
        code = _try_pattern(Y, False, n, gamma, tol)
        if code != NO_SOLUTION:
            return code
    return NO_SOLUTION


@jit
def active_set_sign_inclusion(Y, n, gamma, has_hint, tol):
    """The sign inclusion of the record ``Y`` solved by a primal active-set method (the method
    of :func:`solve_sign_inclusion` for n > :data:`ENUMERATION_MAX_N`; see the module
    docstring).

    Arguments as :func:`solve_sign_inclusion`; returns ``(status, face solves)``. The current
    point x lives in Y.w and its sign pattern in Y.pattern. NO_SOLUTION means that round-off
    broke the descent (a face solution that contradicts the lemma, or
    :func:`active_set_max_solves` face solves): the caller falls back to the enumeration.
    """
    A, beta, s, w, pattern, idx, sol = Y.A, Y.beta, Y.s, Y.w, Y.pattern, Y.idx, Y.sol
    if has_hint:
        for j in range(n):
            pattern[j] = Y.hint[j]
    else:  # cold: the signs of the unconstrained minimiser A^-1 beta, as the enumeration
        if not solve_unconstrained(Y, n):
            return SINGULAR, 0
        for j in range(n):
            x = sol[j]
            pattern[j] = 1 if x > 0 else (-1 if x < 0 else 0)
    limit = active_set_max_solves(n)
    for it in range(limit):
        nf = _face_solve(Y, pattern, n, gamma)
        if nf < 0:
            return SINGULAR, it + 1
        # the step from x (in w) to the face minimiser y (sol at idx) stays in the closed
        # orthant of the pattern up to t = min x_j / (x_j - y_j) over the sign changes
        t_min = 2.0
        j_min = -1
        for a in range(nf):
            ja = idx[a]
            if sol[a] * float(pattern[ja]) < 0.0:
                xa = w[ja]
                t = xa / (xa - sol[a]) if it > 0 else 0.0
                if t < t_min:
                    t_min = t
                    j_min = ja
        if j_min < 0:  # y has the pattern's signs: x = y minimises f on span(F)
            code = _accept(Y, pattern, n, gamma, tol, nf)
            if code == SOLVED:
                return SOLVED, it + 1
            l1 = 0.0
            for j in range(n):
                if w[j] == 0.0:
                    pattern[j] = 0
                l1 += abs(w[j])
            # the largest violation off the support enters with the sign of descent
            j_add = -1
            big = 0.0
            for j in range(n):
                if pattern[j] != 0:
                    continue
                r = _row_residual(A, beta, w, j, n)
                excess = abs(r) - (s[j] + gamma * l1 + tol * (1.0 + abs(beta[j])))
                if excess > big:
                    big = excess
                    j_add = j
            if j_add < 0:
                return NO_SOLUTION, it + 1
            acc = 0.0
            for m in range(n):
                acc += A[j_add, m] * w[m]
            pattern[j_add] = 1 if beta[j_add] - acc > 0.0 else -1
        elif it == 0:  # the start: y with its contradicting components set to 0
            for j in range(n):
                w[j] = 0.0
            for a in range(nf):
                ja = idx[a]
                if sol[a] * float(pattern[ja]) > 0.0:
                    w[ja] = sol[a]
                else:
                    pattern[ja] = 0
        else:
            if t_min <= 0.0:  # a component that entered leaves at once: round-off
                return NO_SOLUTION, it + 1
            for a in range(nf):
                ja = idx[a]
                w[ja] += t_min * (sol[a] - w[ja])
            w[j_min] = 0.0
            for j in range(n):
                if w[j] * float(pattern[j]) <= 0.0:
                    w[j] = 0.0
                    pattern[j] = 0
    return NO_SOLUTION, limit


@jit
def active_set_max_solves(n):
    """The active-set method's budget of face solves (a guard against round-off only)."""
    return 10 * n + 20


@jit
def solve_sign_inclusion(Y, n, gamma, has_hint, tol):
    """Unique solution of 0 in A w - beta + s o Sgn(w) + gamma Sgn(w) |w|_1 (n x n, A SPD) of
    the system record ``Y``.

    n <= :data:`ENUMERATION_MAX_N`: :func:`enumerate_sign_patterns`; larger n: the active-set
    method :func:`active_set_sign_inclusion` started from the Y.hint pattern (entries -1, 0,
    1; if ``has_hint``) or the signs of A^-1 beta, and the enumeration if round-off stops it.
    Writes Y.w, Y.sigma (the selection of Sgn(w): sign of w_j, or in [-1, 1] where w_j = 0)
    and the accepted Y.pattern; returns SOLVED, NO_SOLUTION or SINGULAR.
    """
    if n <= ENUMERATION_MAX_N:
        return enumerate_sign_patterns(Y, n, gamma, has_hint, tol)
    code, _ = active_set_sign_inclusion(Y, n, gamma, has_hint, tol)
    if code != NO_SOLUTION:
        return code
    # the hint was rejected by the first face solve: not again
    return enumerate_sign_patterns(Y, n, gamma, _no(n), tol)


@jit
def _no(n):
    """False, as a run-time value: a solver called with the constant False is compiled again
    for that literal (numba types a constant argument as a literal), here for the one copy of
    the sign inclusion that its run-time calls already compile (less build time)."""
    return n < 0


@jit
def _max_abs(x, n):
    big = abs(x[0])
    for j in range(1, n):
        if abs(x[j]) > big:
            big = abs(x[j])
    return big


@jit
def _tanh_residual(Y, n, gamma, eps, w, F, sg):
    """F(w) = A w - beta + s o tanh(w/eps) + gamma tanh(w/eps) (tanh(w/eps)' w); returns
    sig'w (F and sg = tanh(w/eps) written; w, F, sg fields of the record ``Y``)."""
    A, beta, s = Y.A, Y.beta, Y.s
    for j in range(n):
        sg[j] = math.tanh(w[j] / eps)
    sw = 0.0
    for j in range(n):
        sw += sg[j] * w[j]
    for j in range(n):
        acc = 0.0
        for m in range(n):
            acc += A[j, m] * w[m]
        F[j] = acc - beta[j] + s[j] * sg[j] + gamma * sg[j] * sw
    return sw


@jit
def _residual(Y, n, gamma, eps):
    """:func:`_tanh_residual` at Y.w into Y.F, Y.sg."""
    return _tanh_residual(Y, n, gamma, eps, Y.w, Y.F, Y.sg)


@jit
def _residual_try(Y, n, gamma, eps):
    """:func:`_tanh_residual` at Y.wtry into Y.Ftry, Y.sgtry."""
    return _tanh_residual(Y, n, gamma, eps, Y.wtry, Y.Ftry, Y.sgtry)


@jit
def solve_tanh_equation(Y, n, gamma, eps, tol, max_iter, sign_tol):
    """Damped Newton solution of A w - beta + s o tanh(w/eps) + gamma tanh(w/eps) (tanh' w) = 0
    of the system record ``Y``.

    Starts from Y.w0 and, if that fails, from the exact-sign solution (the limit eps -> 0),
    with backtracking on the residual norm (40 halvings); stops at a residual <= 1e-14 scale,
    a step <= tol (1 + |w|), or at 1e-10 scale when no decrease is possible. Writes Y.w and
    Y.sigma = tanh(w / eps); returns SOLVED, NO_SOLUTION or SINGULAR.
    """
    w, sigma, F, sg, dsig, dw, w_try, F_try, sg_try, J = (Y.w, Y.sigma, Y.F, Y.sg, Y.dsig,
                                                          Y.dw, Y.wtry, Y.Ftry, Y.sgtry, Y.J)
    A, beta, s = Y.A, Y.beta, Y.s
    for start in range(2):
        if start == 0:
            for j in range(n):
                w[j] = Y.w0[j]
        else:
            code = solve_sign_inclusion(Y, n, gamma, _no(n), sign_tol)
            if code == SINGULAR:
                return SINGULAR
            if code == NO_SOLUTION:
                break
        sw = _residual(Y, n, gamma, eps)
        norm = _max_abs(F, n)
        big_s = s[0]
        for j in range(1, n):
            if s[j] > big_s:
                big_s = s[j]
        scale = 1.0 + _max_abs(beta, n) + big_s + gamma
        for _ in range(max_iter):
            if norm <= 1e-14 * scale:
                for j in range(n):
                    sigma[j] = sg[j]
                return SOLVED
            for j in range(n):
                dsig[j] = (1.0 - sg[j] * sg[j]) / eps
            for j in range(n):
                for m in range(n):
                    diag = s[j] * dsig[j] + gamma * dsig[j] * sw if j == m else 0.0
                    J[j, m] = A[j, m] + diag + gamma * sg[j] * (dsig[m] * w[m] + sg[m])
            if not solve_linear(J, F, n, dw, Y.work):
                return SINGULAR
            t = 1.0
            decreased = False
            sw_try = sw
            norm_try = norm
            for _ in range(40):
                for j in range(n):
                    w_try[j] = w[j] - t * dw[j]
                sw_try = _residual_try(Y, n, gamma, eps)
                norm_try = _max_abs(F_try, n)
                if norm_try < norm or norm_try == 0.0:
                    decreased = True
                    break
                t *= 0.5
            if not decreased:
                if norm <= 1e-10 * scale:  # at round-off level: no further decrease possible
                    for j in range(n):
                        sigma[j] = sg[j]
                    return SOLVED
                break  # no decrease: try the next start
            step = abs(t * dw[0])
            for j in range(1, n):
                if abs(t * dw[j]) > step:
                    step = abs(t * dw[j])
            for j in range(n):
                w[j] = w_try[j]
                F[j] = F_try[j]
                sg[j] = sg_try[j]
            sw = sw_try
            norm = norm_try
            if step <= tol * (1.0 + _max_abs(w, n)) or norm == 0.0:
                for j in range(n):
                    sigma[j] = sg[j]
                return SOLVED
    return NO_SOLUTION


# --------------------------------------------------------------------------- the step's problem
@jit
def solve_step(S, Y, n, gamma, has_hint):
    """The implicit step's problem of size n in the system record ``Y``, by the settings ``S``
    (no switching terms: linear; ``S.use_tanh``: the tanh equation from Y.w0; else the exact
    sign inclusion warm-started by Y.hint): returns a solver status. The one dispatch the step
    (:mod:`pinilc.sim.kernel.step`) and the servo law (:mod:`pinilc.sim.kernel.servo`) call, through
    :func:`pinilc.sim.kernel.implicit.solve_directional`."""
    if not S.switching:
        if not solve_linear(Y.A, Y.beta, n, Y.w, Y.work):
            return SINGULAR
        for j in range(n):
            Y.sigma[j] = 0.0
        return 1
    if S.use_tanh:
        return solve_tanh_equation(Y, n, gamma, S.eps, S.tanh_tol, S.tanh_iter, S.sign_tol)
    return solve_sign_inclusion(Y, n, gamma, has_hint, S.sign_tol)


__all__ = ["ENUMERATION_MAX_N", "NO_SOLUTION", "SIGN_TOL", "SINGULAR", "SOLVED", "SYSTEM_INTS",
           "SYSTEM_VECTORS", "TANH_MAX_ITER", "TANH_TOL", "active_set_max_solves",
           "active_set_sign_inclusion", "enumerate_sign_patterns", "solve_decoupled",
           "solve_linear", "solve_sign_inclusion", "solve_step", "solve_tanh_equation",
           "solve_unconstrained", "system_dtype"]
