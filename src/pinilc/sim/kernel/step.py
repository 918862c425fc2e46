"""The one definition of a trial step, run by both engines (numba; any number of joints).

The discretisation
------------------
Semi-implicit (symplectic) Euler with the velocity feedback treated implicitly, step h:

    M(q_k) (v_{k+1} - v_k) / h = u_k + d(t_k) - C(q_k, v_k) v_k - G(q_k)          (eq. (6))
    q_{k+1} = q_k + h v_{k+1}

where the command u_k is the controller's law evaluated at the measured position error
e_k = q_d(t_k) - q_k and at the *end-of-step* velocity error w = q'_d(t_{k+1}) - v_{k+1}
(``scheme = "implicit"``, the default). Every law is affine in w plus sign terms
(:mod:`pinilc.control.base`), so the step is the algebraic inclusion solved exactly in
:mod:`pinilc.sim.kernel.inclusion` -- for sgn(e') the implicit Euler discretisation of sliding-mode
control (Acary & Brogliato 2010): no numerical chattering, and a switching component can rest
exactly on e'_j = 0. Why: in ``screw_angle`` coordinates m11 = M r^2 Lambda tan(delta) ~ 3.7e-5
kg m^2, so the PD loop alone has a pole near -Kd / m11 ~ -2.7e5 1/s; an explicit scheme needs
h < 7 us for mere stability and its sgn(e') chatters with an amplitude proportional to h.

The engines differ only in where M(q) and the bias C(q, q') q' + G(q) come from (nut
coordinates, q1 = nut travel): Pinocchio's CRBA and ``nonLinearEffects``, or the code generated
from the SymPy model (:mod:`pinilc.sim.engines`). The free acceleration is M^-1 (tau - bias),
solved with a decoupled joint (the lift) alone when M's structure shows it
(:func:`~pinilc.sim.kernel.inclusion.solve_decoupled`). The applied command and the accelerations
satisfy RNEA(q_k, v_k, (v_{k+1} - v_k) / h) = u_k + d_k (tested).

The screw-driven joint ``tj`` (the lift; none in a plant without screw): its coordinate is
y = scale x and its command u enters the nut as the force F = gain (u + d), gain = 1 / (r
Lambda) (eq. (3)). Lambda_u / Lambda_d is chosen by the direction of the nut's motion *over
the step* (v_{k+1}): the step is solved with the Lambda of the current direction and, if the new
velocity has the other sign, with the other Lambda; if neither is consistent the nut sticks for
the step (v_{tj,k+1} = 0, which happens where M g r Lambda_d < T < M g r Lambda_u: the model's
self-locking band).

``scheme = "explicit"`` evaluates the whole law at (q_k, v_k) (forward Euler in the feedback,
symplectic in the positions) for comparison.

Settings beyond the paper (all off by default)
----------------------------------------------
* ``rotor_inertia`` J [kg m^2] on the screw's motor shaft: T + d = J phi'' + r Lambda F. In the
  coordinate it adds J_y = J / (r tan(delta) scale) to m_{tj,tj}; the recorded nut force is
  F = gain (u + d - J_y y'').
* ``torque_limit`` (per joint, 0 = none): the step is solved as usual; if the command exceeds a
  limit, the clipped command is applied as an explicit constant for that step (the implicit
  step's affine form does not hold across a saturation) and the controller's memory is updated
  again with the velocity error the step really ends with.
* ``control_rate`` f_c: a sampled-data controller. Every m = 1 / (f_c dt) steps the law is
  evaluated from the measured e(t_k), e'(t_k) (explicitly: sgn(e'(t_k)), the memory updated
  with e'(t_k)) and the command held (zero-order hold) and applied explicitly in between; the
  plant keeps its integration step dt.
  ``servo_law = "implicit"``, ``control_delay``, ``encoder_counts``: the sample's
  work is done by :func:`pinilc.sim.kernel.servo.sample` (the implicit discrete-time law with the
  controller's nominal model, a delay queue, a quantised measurement); the held command is
  applied the same way.

The held (zero-order-hold) and the saturated steps pick Lambda by the direction over the step,
like the implicit scheme (current direction first, then the other, else the nut sticks); the
explicit scheme takes the Lambda of the measured direction.

The settings, the work arrays and the law's parameters are NumPy records with named fields
(:func:`settings_dtype`, :func:`work_dtype`, :func:`pinilc.control.base.law_params_dtype`):
numba passes a record by pointer and its nested arrays carry no reference counts, so array
accesses in the hot loop count no references (a tuple of arrays costs an increment and a
decrement per access: 11 us per step instead of 0.4 us, measured).

Nothing here raises: a step returns a status code (:data:`OK`, :data:`LEFT_BOUNDS`,
:data:`LAW_FAILED`, :data:`NO_PATTERN`, :data:`NEWTON_FAILED`, :data:`SINGULAR`) and the numbers
the message needs (:mod:`pinilc.sim.trial` writes it).
"""

from __future__ import annotations

import math

import numpy as np

from pinilc import status
from pinilc.control import laws
from pinilc.jit import jit_inline
from pinilc.sim.kernel.implicit import (
    clip,
    free_acceleration,
    gain,
    lam,
    law_lam,
    plant_directional,
    plant_explicit_step,
    sign_of,
)
from pinilc.sim.kernel.work import (
    Record,
    make_settings,
    make_work,
    record_columns,
    settings_dtype,
    work_dtype,
)

#: the schemes and sign laws (scenario keys ``scheme`` and ``sign``)
SCHEMES = ("implicit", "explicit")
SIGNS = ("exact", "tanh")

#: the step's status codes (the one namespace, :mod:`pinilc.status`)
OK = status.OK
LEFT_BOUNDS = status.LEFT_BOUNDS
LAW_FAILED = status.LAW_FAILED
NO_PATTERN = status.NO_PATTERN
NEWTON_FAILED = status.NEWTON_FAILED
SINGULAR = status.SINGULAR


@jit_inline
def begin(S, W, table, k):
    """Step k's desired values (rows k, k + 1 of ``table``), errors, full-rate metrics, and the
    nut coordinates the dynamics are evaluated at. Returns sin(t_k)."""
    n = S.n
    L = W.law
    for j in range(3 * n):
        L.dn[j] = table[k + 1, j]
    errors(S, W)
    nut_coordinates(S, W)
    return table[k, 3 * n]


@jit_inline
def errors(S, W):
    """e = q_d - q, e' = q'_d - q' into the law record W.law (from its d, q, v), and their
    metrics W.metrics (max|e|, max|e'|, sums of squares): the plant's at every step, the
    sampled controller's at its samples."""
    n = S.n
    L = W.law
    for j in range(n):
        e = L.d[j] - L.q[j]
        ed = L.d[n + j] - L.v[j]
        L.e[j] = e
        L.ed[j] = ed
        m = W.metrics
        if abs(e) > m[0, j]:
            m[0, j] = abs(e)
        if abs(ed) > m[1, j]:
            m[1, j] = abs(ed)
        m[2, j] += e * e
        m[3, j] += ed * ed


@jit_inline
def nut_coordinates(S, W):
    """W.qx, W.vx (the plant's) and the nominal model's (:func:`nominal_coordinates`) in nut
    coordinates from the law record's q, v, d: the dynamics are evaluated there."""
    n = S.n
    L = W.law
    for j in range(n):
        if j == S.tj:
            W.qx[j] = L.q[j] / S.scale
            W.vx[j] = L.v[j] / S.scale
        else:
            W.qx[j] = L.q[j]
            W.vx[j] = L.v[j]
    nominal_coordinates(S, W)


@jit_inline
def nominal_coordinates(S, X):
    """X.qxn, X.vxn, X.vdxn, X.adxn: the nominal model's state and desired motion in nut
    coordinates from the law record's q, v, d (the plant's record and the sampled
    controller's: the engines' ``nominal_dynamics`` evaluates the nominal model there)."""
    n = S.n
    L = X.law
    nscale = S.nominal.scale
    for j in range(n):
        if j == S.tj:
            X.qxn[j] = L.q[j] / nscale
            X.vxn[j] = L.v[j] / nscale
            X.vdxn[j] = L.d[n + j] / nscale
            X.adxn[j] = L.d[2 * n + j] / nscale
        else:
            X.qxn[j] = L.q[j]
            X.vxn[j] = L.v[j]
            X.vdxn[j] = L.d[n + j]
            X.adxn[j] = L.d[2 * n + j]


@jit_inline
def _implicit(S, W, dist, up, gamma):
    """The continuous-time implicit step with the plant's model: returns (status, stuck,
    gain, lam)."""
    code, stuck, is_up = plant_directional(S, W, up, gamma, dist)
    return code, stuck, gain(S, is_up), lam(S, is_up)


@jit_inline
def advance(S, P, W, k, dist, mem_prev, mem, state, nom):
    """Continuous control (the law at every step): law, solve, commit and the new velocities
    of step k; the law record's u, w, sigma, vnew and W.diag's force, lam, k_ctrl written.
    Returns a status. The implicit scheme (the default) solves the law's inclusion with the
    step; the explicit one evaluates the law at the measured state."""
    tj = S.tj
    L = W.law
    up = L.v[tj] >= 0.0 if tj >= 0 else True
    lam_c = law_lam(S, up)  # the nominal model's Lambda: the law never sees the plant's
    W.diag.k_ctrl = k
    gamma, code, value = laws.law(P, k, L, up, lam_c, mem_prev, mem, state, nom)
    if code != OK:
        L.fail.value = value
        return code
    if S.implicit:
        return _advance_implicit(S, P, W, k, dist, mem_prev, mem, state, nom, up, lam_c, gamma)
    return _advance_explicit(S, P, W, k, dist, mem_prev, mem, state, nom, up, lam_c, gamma)


@jit_inline
def _advance_implicit(S, P, W, k, dist, mem_prev, mem, state, nom, up, lam_c, gamma):
    n = S.n
    h = S.h
    tj = S.tj
    L = W.law
    code, stuck, g, lam_s = _implicit(S, W, dist, up, gamma)
    if code != OK:
        return code
    laws.commit(P, k, L, gamma, up, lam_c, mem_prev, mem, state, nom)
    for j in range(n):
        L.vnew[j] = L.dn[n + j] - L.w[j]
    if stuck:
        L.vnew[tj] = 0.0
        force = W.Mx[tj, tj] * (0.0 - W.vx[tj]) / h + W.bx[tj]
    elif tj >= 0:
        if S.rotor > 0.0:
            force = g * (L.u[tj] + dist - S.rotor * (L.vnew[tj] - L.v[tj]) / h)
        else:
            force = g * (L.u[tj] + dist)
    else:
        force = 0.0
    if S.limited and clip(S, L.u):
        # saturated: the clipped command as an explicit constant for the step, and the
        # memory updated with the error the step really ends with (the command that
        # commit computes then is not applied: the clipped one is put back)
        code, force, lam_s = plant_explicit_step(S, W, dist, up)
        if code != OK:
            return code
        for j in range(n):
            L.w[j] = L.dn[n + j] - L.vnew[j]
            L.sigma[j] = sign_of(S, L.w[j])
            L.r[j] = L.u[j]
        laws.commit(P, k, L, gamma, up, lam_c, mem_prev, mem, state, nom)
        for j in range(n):
            L.u[j] = L.r[j]
        L.flags[0] = 0
    W.diag.force = force
    W.diag.lam = lam_s
    return OK


@jit_inline
def _advance_explicit(S, P, W, k, dist, mem_prev, mem, state, nom, up, lam_c, gamma):
    n = S.n
    h = S.h
    tj = S.tj
    L = W.law
    for j in range(n):
        L.w[j] = L.ed[j]
        L.sigma[j] = sign_of(S, L.ed[j])
    laws.commit(P, k, L, gamma, up, lam_c, mem_prev, mem, state, nom)
    clip(S, L.u)
    g = gain(S, up)
    if not free_acceleration(S, L, W.Mx, W.bx, S.scale, g, L.u, dist):
        return SINGULAR
    for j in range(n):
        if j == tj and S.rotor > 0.0:
            L.a[j] = S.scale * L.a[j]
            L.vnew[j] = L.v[j] + h * L.a[j]
        elif j == tj:
            L.vnew[j] = L.v[j] + h * S.scale * L.a[j]
        else:
            L.vnew[j] = L.v[j] + h * L.a[j]
    force = 0.0
    if tj >= 0:
        force = g * (L.u[tj] + dist)
        if S.rotor > 0.0:
            force = g * (L.u[tj] + dist - S.rotor * L.a[tj])
    W.diag.force = force
    W.diag.lam = lam(S, up)
    return OK


@jit_inline
def take_hold(S, W, X, k):
    """Sampled control: the controller's command of the sample at step k (its record X's
    u_hold, w_hold, sig_hold) becomes the plant's held command."""
    for j in range(S.n):
        W.u_hold[j] = X.u_hold[j]
        W.w_hold[j] = X.w_hold[j]
        W.sig_hold[j] = X.sig_hold[j]
    W.diag.k_ctrl = k


@jit_inline
def sample_failed(W, X):
    """A sample that failed: what the message needs (the law's number, the unsolved system)
    from the controller's law record X.law.fail into the plant's W.law.fail."""
    F = W.law.fail
    G = X.law.fail
    F.value = G.value
    F.gamma = G.gamma
    F.size = G.size
    for i in range(G.beta.shape[0]):
        F.beta[i] = G.beta[i]
        F.s[i] = G.s[i]
        for j in range(G.beta.shape[0]):
            F.A[i, j] = G.A[i, j]


@jit_inline
def held(S, W, dist):
    """Sampled control: the plant's step under the held command (an explicit constant for the
    step; Lambda by the direction over the step, or the nut sticks). Returns a status."""
    n = S.n
    tj = S.tj
    L = W.law
    up = L.v[tj] >= 0.0 if tj >= 0 else True
    for j in range(n):
        L.u[j] = W.u_hold[j]
        L.w[j] = W.w_hold[j]
        L.sigma[j] = W.sig_hold[j]
    code, force, lam_s = plant_explicit_step(S, W, dist, up)
    W.diag.force = force
    W.diag.lam = lam_s
    return code


@jit_inline
def record(S, W, rec, theta, mem, row, t, records_theta):
    """Store step k's sample in row ``row`` of the record arrays."""
    n = S.n
    L = W.law
    rec[row, 0] = t
    for j in range(n):
        rec[row, 1 + j] = L.q[j]
        rec[row, 1 + n + j] = L.v[j]
        rec[row, 1 + 2 * n + j] = L.d[j]
        rec[row, 1 + 3 * n + j] = L.d[n + j]
        rec[row, 1 + 4 * n + j] = L.e[j]
        rec[row, 1 + 5 * n + j] = L.ed[j]
        rec[row, 1 + 6 * n + j] = L.u[j]
        rec[row, 1 + 7 * n + j] = L.w[j]
        rec[row, 1 + 8 * n + j] = L.sigma[j]
    base = 1 + 9 * n
    tj = S.tj
    rec[row, base] = L.u[tj] if (tj >= 0 and S.transmission) else np.nan
    rec[row, base + 1] = W.diag.force
    rec[row, base + 2] = W.diag.lam if S.transmission else np.nan
    if records_theta:
        kc = W.diag.k_ctrl
        for j in range(theta.shape[1]):
            theta[row, j] = mem[kc, j]


@jit_inline
def update(S, W):
    """q_{k+1} = q_k + h v_{k+1}, the divergence bounds, and the shift to step k + 1.
    Returns OK or LEFT_BOUNDS (W.diag's q_bad, v_bad) and the joint."""
    n = S.n
    h = S.h
    L = W.law
    for j in range(n):
        W.qnew[j] = L.q[j] + h * L.vnew[j]
    for j in range(n):
        if not (abs(W.qnew[j]) < S.q_limit and abs(L.vnew[j]) < S.v_limit):
            W.diag.q_bad = W.qnew[j]
            W.diag.v_bad = L.vnew[j]
            return LEFT_BOUNDS, j
    for j in range(n):
        L.q[j] = W.qnew[j]
        L.v[j] = L.vnew[j]
        L.w_prev[j] = L.w[j]
    for j in range(3 * n):
        L.d[j] = L.dn[j]
    return OK, -1


@jit_inline
def clear_failure(L):
    """No failure recorded in the law record ``L`` (a trial's start)."""
    F = L.fail
    F.value = 0.0
    F.gamma = 0.0
    F.size = 0


@jit_inline
def start(S, W, table):
    """Reset the plant's record for a trial: the initial state = the desired state at t = 0, no
    command before it (u = 0: the gears' efficiency reads the command of the step before)."""
    n = S.n
    L = W.law
    for j in range(3 * n):
        L.d[j] = table[0, j]
    for j in range(n):
        L.q[j] = L.d[j]
        L.v[j] = L.d[n + j]
        L.u[j] = 0.0
        L.w_prev[j] = 0.0
        L.sys.hint[j] = 0
        for r in range(4):
            W.metrics[r, j] = 0.0
    L.flags[0] = 0
    clear_failure(L)
    D = W.diag
    D.force = 0.0
    D.lam = 0.0
    D.k_ctrl = 0
    D.q_bad = 0.0
    D.v_bad = 0.0


@jit_inline
def finish(S, W, status, k_done):
    """The final state t_N enters the metrics of a trial that ran to its end; max and RMS
    written into W.metrics (rows 2, 3 become RMS)."""
    n = S.n
    L = W.law
    if status == OK:
        for j in range(n):
            e = L.d[j] - L.q[j]
            ed = L.d[n + j] - L.v[j]
            W.metrics[0, j] = max(W.metrics[0, j], abs(e))
            W.metrics[1, j] = max(W.metrics[1, j], abs(ed))
            W.metrics[2, j] += e * e
            W.metrics[3, j] += ed * ed
        n_metric = S.n_steps + 1
    else:
        n_metric = max(1, k_done)
    for j in range(n):
        W.metrics[2, j] = math.sqrt(W.metrics[2, j] / n_metric)
        W.metrics[3, j] = math.sqrt(W.metrics[3, j] / n_metric)


__all__ = ["LAW_FAILED", "LEFT_BOUNDS", "NEWTON_FAILED", "NO_PATTERN", "OK", "SCHEMES", "SIGNS",
           "SINGULAR", "Record", "advance", "begin", "clear_failure", "finish", "held",
           "make_settings", "make_work", "record", "record_columns", "settings_dtype", "start",
           "take_hold", "sample_failed", "update", "work_dtype"]
