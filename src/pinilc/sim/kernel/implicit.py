"""The pieces of one step of a model, defined once: the plant's step (:mod:`pinilc.sim.kernel.step`)
and the sampled controller's prediction with its nominal model (:mod:`pinilc.sim.kernel.servo`) both
call them.

A *model* here is what the caller hands in: the inertia matrix ``Mx`` and the bias ``bx`` in nut
coordinates (q1 = nut travel), the coordinate's scale y = ``scale`` x of the screw joint, the
velocity ``v`` the step starts from and its length ``h``, and the law record ``L`` the step
works in (:func:`pinilc.sim.kernel.work.law_dtype`). The step passes the plant (W.Mx, W.bx,
S.scale, its velocity, S.h, W.law); the servo law its nominal model (nom.M, nom.b,
S.nominal.scale, its predicted velocity, the control period T, X.law).

* :func:`free_acceleration`: a = M^-1 (tau - bias) for a command, through the screw's force
  gain F / (u + d) = 1 / (r Lambda) (eq. (3)), the rotor's inertia seen at the nut.
* :func:`implicit_system`: the inclusion 0 in A w - beta + s o Sgn(w) + gamma Sgn(w) |w|_1
  of the implicit step, A = M_y / h + K, beta = M_y (q'_d(t + h) - v - h a) / h.
* :func:`solve_directional`: the direction search of the screw's Lambda over the step (the
  current direction, then the other, else the nut sticks), each direction's system solved by
  :func:`pinilc.sim.kernel.inclusion.solve_step`, and the stuck reduction (v_tj = 0, the system
  without row and column tj).
* :func:`explicit_step`: the new velocity under a constant command with the same direction
  search (or the nut sticks: :func:`stick`).
* :func:`sign_of`, :func:`clip`, :func:`gain`, :func:`lam`: the small pieces.

Nothing here raises; results are codes of :mod:`pinilc.status` (:func:`failure_code` maps the
solvers' own codes).
"""

from __future__ import annotations

import math

from pinilc import status
from pinilc.control.base import mass_in_command_units
from pinilc.jit import jit, jit_inline
from pinilc.sim.kernel.inclusion import NO_SOLUTION, solve_decoupled, solve_step
from pinilc.sim.kernel.inclusion import SINGULAR as SOLVER_SINGULAR


@jit
def sign(x):
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


@jit
def sign_of(S, x):
    """The sign law: 0 without switching terms, tanh(x / eps) or sgn(x)."""
    if not S.switching:
        return 0.0
    return math.tanh(x / S.eps) if S.use_tanh else sign(x)


@jit
def gain(S, up):
    """The screw's F / (u + d) for the direction ``up`` (1 without a screw)."""
    return S.gain_up if up else S.gain_down


@jit
def lam(S, up):
    """The model's Lambda for the direction ``up`` (the plant's in the plant's settings)."""
    return S.lam_up if up else S.lam_down


@jit
def law_lam(S, up):
    """The Lambda the law is told for the direction ``up``: its nominal model's, never the
    simulated plant's (equal unless the scenario sets a mismatch)."""
    return S.nominal.lam_up if up else S.nominal.lam_down


@jit
def clip(S, u):
    """Clip u to the torque limits in place; True if anything changed."""
    changed = False
    for j in range(S.n):
        lim = S.limits[j]
        if lim > 0.0:
            x = max(-lim, min(lim, u[j]))
            if x != u[j]:
                changed = True
            u[j] = x
    return changed


@jit_inline
def free_acceleration(S, L, Mx, bx, scale, g, cmd, dist):
    """L.a = M^-1 (tau - bias) in nut coordinates (x'', not yet scaled to y'') for the command
    ``cmd`` plus the disturbance ``dist`` on every joint (through the screw with gain ``g``)."""
    n = S.n
    D = L.dec
    for j in range(n):
        if j == S.tj:
            L.taux[j] = g * (cmd[j] + dist)
        else:
            L.taux[j] = cmd[j] + dist
        L.r[j] = L.taux[j] - bx[j]
        D.beta[j] = L.r[j]
    if S.rotor > 0.0 and S.tj >= 0:
        # the rotor's inertia seen at the nut: J_y scale gain (M_y = M_x / (gain scale))
        for i in range(n):
            for j in range(n):
                L.My[i, j] = Mx[i, j]
        L.My[S.tj, S.tj] = Mx[S.tj, S.tj] + S.rotor * scale * g
        for i in range(n):
            for j in range(n):
                D.A[i, j] = L.My[i, j]
    else:
        for i in range(n):
            for j in range(n):
                D.A[i, j] = Mx[i, j]
    ok = solve_decoupled(D, n)
    for j in range(n):
        L.a[j] = D.w[j]
    return ok


@jit_inline
def acceleration(S, L, Mx, bx, scale, g, cmd, dist):
    """L.a = the free acceleration in the coordinate (:func:`free_acceleration`, the screw
    joint's scaled to y''); False if M is singular."""
    ok = free_acceleration(S, L, Mx, bx, scale, g, cmd, dist)
    if S.tj >= 0:
        L.a[S.tj] = scale * L.a[S.tj]
    return ok


@jit_inline
def mass_in_coordinate(S, L, Mx, scale, g):
    """L.My = M in the coordinate's command units, plus the rotor's J_y on the screw joint."""
    mass_in_command_units(Mx, S.n, S.tj, g, scale, L.My)
    if S.tj >= 0:
        L.My[S.tj, S.tj] = L.My[S.tj, S.tj] + S.rotor


@jit_inline
def drop_joint(src, n, tj, dst):
    """dst = src without row and column tj (n x n -> (n - 1) x (n - 1))."""
    ia = 0
    for i in range(n):
        if i == tj:
            continue
        ib = 0
        for j in range(n):
            if j == tj:
                continue
            dst[ia, ib] = src[i, j]
            ib += 1
        ia += 1


@jit_inline
def stick(S, L, Mx, bx, scale, v, h, dist, cmd):
    """The nut holds for the step: v_tj = 0, the other joints under the locked dynamics.
    L.vnew written; returns the nut force that holds it."""
    n = S.n
    tj = S.tj
    vx_tj = v[tj] / scale
    a_tj = (0.0 - vx_tj) / h
    D = L.dec
    m = 0
    for j in range(n):
        if j != tj:
            D.beta[m] = cmd[j] + dist - bx[j] - Mx[j, tj] * a_tj
            m += 1
    drop_joint(Mx, n, tj, D.A)
    solve_decoupled(D, n - 1)
    ia = 0
    for j in range(n):
        if j == tj:
            L.vnew[j] = 0.0
        else:
            L.vnew[j] = v[j] + h * D.w[ia]
            ia += 1
    force = Mx[tj, tj] * (0.0 - vx_tj) / h
    for j in range(n):
        if j != tj:
            force += Mx[tj, j] * (L.vnew[j] - v[j]) / h
    return force + bx[tj]


@jit_inline
def directions(S):
    """How many directions the step's direction search tries: the current one, then the other
    where a transmission's Lambda depends on it (the search of :func:`explicit_step` and
    :func:`solve_directional`)."""
    return 2 if S.transmission else 1


@jit_inline
def explicit_step(S, L, Mx, bx, scale, v, h, dist, up, cmd):
    """L.vnew after a step of length h from v under the constant command ``cmd`` (Lambda over
    the step: the direction ``up`` first, then the other, else the nut sticks). Returns
    (status, force, lam)."""
    n = S.n
    for attempt in range(directions(S)):
        is_up = up if attempt == 0 else not up
        g = gain(S, is_up)
        if not acceleration(S, L, Mx, bx, scale, g, cmd, dist):
            return status.SINGULAR, 0.0, lam(S, is_up)
        for j in range(n):
            L.vnew[j] = v[j] + h * L.a[j]
        if S.tj < 0 or not S.transmission or (L.vnew[S.tj] >= 0.0) == is_up:
            force = 0.0
            if S.tj >= 0:
                force = g * (cmd[S.tj] + dist - S.rotor * L.a[S.tj])
            return status.OK, force, lam(S, is_up)
    # the nut sticks (self-locking band)
    return status.OK, stick(S, L, Mx, bx, scale, v, h, dist, cmd), lam(S, up)


@jit_inline
def implicit_system(S, L, v, h):
    """The system record L.sys: A = M_y / h + K, beta = M_y (q'_d(t + h) - v - h a) / h
    (M_y = L.My, a = L.a, q'_d(t + h) from L.dn), and the law's s, Newton's start w_prev."""
    n = S.n
    Y = L.sys
    for i in range(n):
        L.bvec[i] = L.dn[n + i] - v[i] - h * L.a[i]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            Y.A[i, j] = L.My[i, j] / h + L.K[i, j]
            acc += L.My[i, j] * L.bvec[j]
        Y.beta[i] = acc / h
        Y.s[i] = L.s[i]
        Y.w0[i] = L.w_prev[i]


@jit
def store_failure(L, Y, gamma, n):
    """The unsolved system of the record ``Y`` into L.fail (the message shows it)."""
    F = L.fail
    F.size = n
    for i in range(n):
        for j in range(n):
            F.A[i, j] = Y.A[i, j]
        F.beta[i] = Y.beta[i]
        F.s[i] = Y.s[i]
    F.gamma = gamma


@jit
def failure_code(S, code):
    """A solver's failure as a status of :mod:`pinilc.status`."""
    if code == SOLVER_SINGULAR:
        return status.SINGULAR
    return status.NEWTON_FAILED if (S.switching and S.use_tanh) else status.NO_PATTERN


@jit_inline
def solve_directional(S, L, up, gamma, Mx, bx, scale, v, h, cmd, dist):
    """The implicit step of the model (``Mx``, ``bx``, ``scale``) from ``v`` over ``h`` under
    the law's affine-plus-sign form (L.tau0 = ``cmd`` plus ``dist``, L.K, L.s, ``gamma``):
    L.w, L.sigma written, the sign pattern kept as the next hint. Lambda by the direction over
    the step: ``up`` first, then the other, else the nut sticks (v_tj = 0, the other joints
    from the last attempt's system without row and column tj; the lift's coupling enters
    through K). Returns (status, stuck, is_up)."""
    n = S.n
    tj = S.tj
    Y = L.sys
    has = L.flags[0] != 0
    is_up = up
    for attempt in range(directions(S)):
        is_up = up if attempt == 0 else not up
        g = gain(S, is_up)
        if not acceleration(S, L, Mx, bx, scale, g, cmd, dist):
            return status.SINGULAR, False, is_up
        mass_in_coordinate(S, L, Mx, scale, g)
        implicit_system(S, L, v, h)
        if S.switching and not S.use_tanh and not S.symmetric:
            return status.NEEDS_SYMMETRIC_GAIN, False, is_up
        code = solve_step(S, Y, n, gamma, has)
        for j in range(n):
            L.w[j] = Y.w[j]
            L.sigma[j] = Y.sigma[j]
        if code != 1:
            if code == NO_SOLUTION and not S.use_tanh:
                store_failure(L, Y, gamma, n)
            return failure_code(S, code), False, is_up
        if S.switching and not S.use_tanh:
            for j in range(n):
                Y.hint[j] = Y.pattern[j]
            L.flags[0] = 1
            has = True
        if tj < 0 or not S.transmission or ((L.dn[n + tj] - L.w[tj]) >= 0.0) == is_up:
            return status.OK, False, is_up
    # the nut sticks for this step
    R = L.red
    w1 = L.dn[n + tj]
    drop_joint(Y.A, n, tj, R.A)
    m = 0
    for i in range(n):
        if i == tj:
            continue
        R.beta[m] = Y.beta[i] - Y.A[i, tj] * w1
        R.s[m] = L.s[i] + gamma * abs(w1)
        R.w0[m] = L.w_prev[i]
        R.hint[m] = Y.hint[i]
        m += 1
    code = solve_step(S, R, n - 1, gamma, L.flags[0] != 0)
    if code != 1:
        if code == NO_SOLUTION and not S.use_tanh:
            store_failure(L, R, gamma, n - 1)
        return failure_code(S, code), True, is_up
    m = 0
    for j in range(n):
        if j == tj:
            L.w[j] = w1
            L.sigma[j] = sign_of(S, w1)
        else:
            L.w[j] = R.w[m]
            L.sigma[j] = R.sigma[m]
            m += 1
    if S.switching and not S.use_tanh:
        # the pattern of the full system: sgn(w1), then the reduced one's
        m = 0
        for j in range(n):
            if j == tj:
                Y.hint[j] = 1 if w1 > 0 else (-1 if w1 < 0 else 0)
            else:
                Y.hint[j] = R.pattern[m]
                m += 1
        L.flags[0] = 1
    return status.OK, True, up


@jit
def plant_explicit_step(S, W, dist, up):
    """:func:`explicit_step` of the plant (W.Mx, W.bx, S.scale, from its velocity over S.h
    under its command, in its law record W.law): a compiled function of its own that the
    step's held and saturated steps share (records and scalars only, so the call costs a few
    ns and the body is compiled once)."""
    L = W.law
    return explicit_step(S, L, W.Mx, W.bx, S.scale, L.v, S.h, dist, up, L.u)


@jit
def nominal_explicit_step(S, X, nom, T, up):
    """:func:`explicit_step` of the sampled controller's nominal model (nom.M, nom.b,
    S.nominal.scale, from the predicted X.sv_vp over the period T under X.cmdx, no
    disturbance), in its law record X.law."""
    return explicit_step(S, X.law, nom.M, nom.b, S.nominal.scale, X.sv_vp, T, 0.0, up, X.cmdx)


@jit
def plant_directional(S, W, up, gamma, dist):
    """:func:`solve_directional` of the plant (W.Mx, W.bx, S.scale, from its velocity over
    S.h, the law's tau0, in its law record W.law): the continuous regime's implicit step,
    compiled once."""
    L = W.law
    return solve_directional(S, L, up, gamma, W.Mx, W.bx, S.scale, L.v, S.h, L.tau0, dist)


@jit
def nominal_directional(S, X, nom, up, gamma, T):
    """:func:`solve_directional` of the sampled controller's nominal model (nom.M, nom.b,
    S.nominal.scale, from X.sv_vp over T, the law's affine part with the disturbance estimate
    in X.cmdx, in its law record X.law): the implicit servo law's prediction, compiled once."""
    return solve_directional(S, X.law, up, gamma, nom.M, nom.b, S.nominal.scale, X.sv_vp, T,
                             X.cmdx, 0.0)


__all__ = ["acceleration", "clip", "directions", "drop_joint", "explicit_step", "failure_code",
           "free_acceleration", "gain", "implicit_system", "lam", "law_lam", "mass_in_coordinate",
           "nominal_directional", "nominal_explicit_step", "plant_directional",
           "plant_explicit_step", "sign",
           "sign_of", "solve_directional", "stick", "store_failure"]
