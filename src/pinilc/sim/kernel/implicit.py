"""The pieces of one step of a model, defined once: the plant's step (:mod:`pinilc.sim.kernel.step`)
and the sampled controller's prediction with its nominal model (:mod:`pinilc.sim.kernel.servo`) both
call them.

A *model* here is what the caller hands in: the inertia matrix ``Mx`` and the bias ``bx`` in nut
coordinates (q1 = nut travel), the coordinate's scale y = ``scale`` x of the screw joint, the
velocity ``v`` the step starts from and its length ``h``. The step passes the plant (W.Mx, W.bx,
S.scale, W.v, S.h); the servo law its nominal model (nom.M, nom.b, S.nscale, its predicted
velocity, the control period T).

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
from pinilc.sim.kernel.work import OUT_GAMMA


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
    return S.nlam_up if up else S.nlam_down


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
def free_acceleration(S, W, Mx, bx, scale, g, cmd, dist):
    """W.a = M^-1 (tau - bias) in nut coordinates (x'', not yet scaled to y'') for the command
    ``cmd`` plus the disturbance ``dist`` on every joint (through the screw with gain ``g``)."""
    n = S.n
    D = W.dec
    for j in range(n):
        if j == S.tj:
            W.taux[j] = g * (cmd[j] + dist)
        else:
            W.taux[j] = cmd[j] + dist
        W.r[j] = W.taux[j] - bx[j]
        D.beta[j] = W.r[j]
    if S.rotor > 0.0 and S.tj >= 0:
        # the rotor's inertia seen at the nut: J_y scale gain (M_y = M_x / (gain scale))
        for i in range(n):
            for j in range(n):
                W.My[i, j] = Mx[i, j]
        W.My[S.tj, S.tj] = Mx[S.tj, S.tj] + S.rotor * scale * g
        for i in range(n):
            for j in range(n):
                D.A[i, j] = W.My[i, j]
    else:
        for i in range(n):
            for j in range(n):
                D.A[i, j] = Mx[i, j]
    ok = solve_decoupled(D, n)
    for j in range(n):
        W.a[j] = D.w[j]
    return ok


@jit_inline
def acceleration(S, W, Mx, bx, scale, g, cmd, dist):
    """W.a = the free acceleration in the coordinate (:func:`free_acceleration`, the screw
    joint's scaled to y''); False if M is singular."""
    ok = free_acceleration(S, W, Mx, bx, scale, g, cmd, dist)
    if S.tj >= 0:
        W.a[S.tj] = scale * W.a[S.tj]
    return ok


@jit_inline
def mass_in_coordinate(S, W, Mx, scale, g):
    """W.My = M in the coordinate's command units, plus the rotor's J_y on the screw joint."""
    mass_in_command_units(Mx, S.n, S.tj, g, scale, W.My)
    if S.tj >= 0:
        W.My[S.tj, S.tj] = W.My[S.tj, S.tj] + S.rotor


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
def stick(S, W, Mx, bx, scale, v, h, dist, cmd):
    """The nut holds for the step: v_tj = 0, the other joints under the locked dynamics.
    W.vnew written; returns the nut force that holds it."""
    n = S.n
    tj = S.tj
    vx_tj = v[tj] / scale
    a_tj = (0.0 - vx_tj) / h
    D = W.dec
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
            W.vnew[j] = 0.0
        else:
            W.vnew[j] = v[j] + h * D.w[ia]
            ia += 1
    force = Mx[tj, tj] * (0.0 - vx_tj) / h
    for j in range(n):
        if j != tj:
            force += Mx[tj, j] * (W.vnew[j] - v[j]) / h
    return force + bx[tj]


@jit_inline
def directions(S):
    """How many directions the step's direction search tries: the current one, then the other
    where a transmission's Lambda depends on it (the search of :func:`explicit_step` and
    :func:`solve_directional`)."""
    return 2 if S.transmission else 1


@jit_inline
def explicit_step(S, W, Mx, bx, scale, v, h, dist, up, cmd):
    """W.vnew after a step of length h from v under the constant command ``cmd`` (Lambda over
    the step: the direction ``up`` first, then the other, else the nut sticks). Returns
    (status, force, lam)."""
    n = S.n
    for attempt in range(directions(S)):
        is_up = up if attempt == 0 else not up
        g = gain(S, is_up)
        if not acceleration(S, W, Mx, bx, scale, g, cmd, dist):
            return status.SINGULAR, 0.0, lam(S, is_up)
        for j in range(n):
            W.vnew[j] = v[j] + h * W.a[j]
        if S.tj < 0 or not S.transmission or (W.vnew[S.tj] >= 0.0) == is_up:
            force = 0.0
            if S.tj >= 0:
                force = g * (cmd[S.tj] + dist - S.rotor * W.a[S.tj])
            return status.OK, force, lam(S, is_up)
    # the nut sticks (self-locking band)
    return status.OK, stick(S, W, Mx, bx, scale, v, h, dist, cmd), lam(S, up)


@jit_inline
def implicit_system(S, W, v, h):
    """The system record W.sys: A = M_y / h + K, beta = M_y (q'_d(t + h) - v - h a) / h
    (M_y = W.My, a = W.a, q'_d(t + h) from W.dn), and the law's s, Newton's start w_prev."""
    n = S.n
    Y = W.sys
    for i in range(n):
        W.bvec[i] = W.dn[n + i] - v[i] - h * W.a[i]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            Y.A[i, j] = W.My[i, j] / h + W.K[i, j]
            acc += W.My[i, j] * W.bvec[j]
        Y.beta[i] = acc / h
        Y.s[i] = W.s[i]
        Y.w0[i] = W.w_prev[i]


@jit
def store_failure(W, Y, gamma, n):
    """The unsolved system of the record ``Y`` into W.fail_* (the message shows it)."""
    W.fail_n = n
    for i in range(n):
        for j in range(n):
            W.fail_A[i, j] = Y.A[i, j]
        W.fail_beta[i] = Y.beta[i]
        W.fail_s[i] = Y.s[i]
    W.out[OUT_GAMMA] = gamma


@jit
def failure_code(S, code):
    """A solver's failure as a status of :mod:`pinilc.status`."""
    if code == SOLVER_SINGULAR:
        return status.SINGULAR
    return status.NEWTON_FAILED if (S.switching and S.use_tanh) else status.NO_PATTERN


@jit_inline
def solve_directional(S, W, up, gamma, Mx, bx, scale, v, h, cmd, dist):
    """The implicit step of the model (``Mx``, ``bx``, ``scale``) from ``v`` over ``h`` under
    the law's affine-plus-sign form (W.tau0 = ``cmd`` plus ``dist``, W.K, W.s, ``gamma``):
    W.w, W.sigma written, the sign pattern kept as the next hint. Lambda by the direction over
    the step: ``up`` first, then the other, else the nut sticks (v_tj = 0, the other joints
    from the last attempt's system without row and column tj; the lift's coupling enters
    through K). Returns (status, stuck, is_up)."""
    n = S.n
    tj = S.tj
    Y = W.sys
    has = W.flags[0] != 0
    is_up = up
    for attempt in range(directions(S)):
        is_up = up if attempt == 0 else not up
        g = gain(S, is_up)
        if not acceleration(S, W, Mx, bx, scale, g, cmd, dist):
            return status.SINGULAR, False, is_up
        mass_in_coordinate(S, W, Mx, scale, g)
        implicit_system(S, W, v, h)
        if S.switching and not S.use_tanh and not S.symmetric:
            return status.NEEDS_SYMMETRIC_GAIN, False, is_up
        code = solve_step(S, Y, n, gamma, has)
        for j in range(n):
            W.w[j] = Y.w[j]
            W.sigma[j] = Y.sigma[j]
        if code != 1:
            if code == NO_SOLUTION and not S.use_tanh:
                store_failure(W, Y, gamma, n)
            return failure_code(S, code), False, is_up
        if S.switching and not S.use_tanh:
            for j in range(n):
                Y.hint[j] = Y.pattern[j]
            W.flags[0] = 1
            has = True
        if tj < 0 or not S.transmission or ((W.dn[n + tj] - W.w[tj]) >= 0.0) == is_up:
            return status.OK, False, is_up
    # the nut sticks for this step
    R = W.red
    w1 = W.dn[n + tj]
    drop_joint(Y.A, n, tj, R.A)
    m = 0
    for i in range(n):
        if i == tj:
            continue
        R.beta[m] = Y.beta[i] - Y.A[i, tj] * w1
        R.s[m] = W.s[i] + gamma * abs(w1)
        R.w0[m] = W.w_prev[i]
        R.hint[m] = Y.hint[i]
        m += 1
    code = solve_step(S, R, n - 1, gamma, W.flags[0] != 0)
    if code != 1:
        if code == NO_SOLUTION and not S.use_tanh:
            store_failure(W, R, gamma, n - 1)
        return failure_code(S, code), True, is_up
    m = 0
    for j in range(n):
        if j == tj:
            W.w[j] = w1
            W.sigma[j] = sign_of(S, w1)
        else:
            W.w[j] = R.w[m]
            W.sigma[j] = R.sigma[m]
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
        W.flags[0] = 1
    return status.OK, True, up


@jit
def plant_explicit_step(S, W, dist, up):
    """:func:`explicit_step` of the plant (W.Mx, W.bx, S.scale, from W.v over S.h under W.u):
    a compiled function of its own that the step's held and saturated steps share (records
    and scalars only, so the call costs a few ns and the body is compiled once)."""
    return explicit_step(S, W, W.Mx, W.bx, S.scale, W.v, S.h, dist, up, W.u)


@jit
def nominal_explicit_step(S, X, nom, T, up):
    """:func:`explicit_step` of the sampled controller's nominal model (nom.M, nom.b, S.nscale,
    from the predicted X.sv_vp over the period T under X.cmdx, no disturbance)."""
    return explicit_step(S, X, nom.M, nom.b, S.nscale, X.sv_vp, T, 0.0, up, X.cmdx)


@jit
def plant_directional(S, W, up, gamma, dist):
    """:func:`solve_directional` of the plant (W.Mx, W.bx, S.scale, from W.v over S.h, the
    law's W.tau0): the continuous regime's implicit step, compiled once."""
    return solve_directional(S, W, up, gamma, W.Mx, W.bx, S.scale, W.v, S.h, W.tau0, dist)


@jit
def nominal_directional(S, X, nom, up, gamma, T):
    """:func:`solve_directional` of the sampled controller's nominal model (nom.M, nom.b,
    S.nscale, from X.sv_vp over T, the law's affine part with the disturbance estimate in
    X.cmdx): the implicit servo law's prediction, compiled once."""
    return solve_directional(S, X, up, gamma, nom.M, nom.b, S.nscale, X.sv_vp, T, X.cmdx, 0.0)


__all__ = ["acceleration", "clip", "directions", "drop_joint", "explicit_step", "failure_code",
           "free_acceleration", "gain", "implicit_system", "lam", "law_lam", "mass_in_coordinate",
           "nominal_directional", "nominal_explicit_step", "plant_directional",
           "plant_explicit_step", "sign",
           "sign_of", "solve_directional", "stick", "store_failure"]
