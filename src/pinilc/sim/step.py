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
:mod:`pinilc.sim.inclusion` -- for sgn(e') the implicit Euler discretisation of sliding-mode
control (Acary & Brogliato 2010): no numerical chattering, and a switching component can rest
exactly on e'_j = 0. Why: in ``screw_angle`` coordinates m11 = M r^2 Lambda tan(delta) ~ 3.7e-5
kg m^2, so the PD loop alone has a pole near -Kd / m11 ~ -2.7e5 1/s; an explicit scheme needs
h < 7 us for mere stability and its sgn(e') chatters with an amplitude proportional to h.

The engines differ only in where M(q) and the bias C(q, q') q' + G(q) come from (nut
coordinates, q1 = nut travel): Pinocchio's CRBA and ``nonLinearEffects``, or the code generated
from the SymPy model (:mod:`pinilc.sim.engines`). The free acceleration is M^-1 (tau - bias),
solved with a decoupled joint (the lift) alone when M's structure shows it
(:func:`~pinilc.sim.inclusion.solve_decoupled`). The applied command and the accelerations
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
  ``servo_law = "implicit"``, ``control_delay``, ``encoder_counts`` (issue 13): the sample's
  work is done by :func:`pinilc.sim.servo.sample` (the implicit discrete-time law with the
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

from pinilc.control import laws
from pinilc.control.base import LAW_OK, mass_in_command_units
from pinilc.jit import jit, jit_inline
from pinilc.records import Record
from pinilc.sim import servo
from pinilc.sim.inclusion import (
    NO_SOLUTION,
    solve_decoupled,
    solve_step,
)
from pinilc.sim.inclusion import SINGULAR as SOLVER_SINGULAR

#: the schemes and sign laws (scenario keys ``scheme`` and ``sign``)
SCHEMES = ("implicit", "explicit")
SIGNS = ("exact", "tanh")

#: status codes of a step
OK = 0
LEFT_BOUNDS = 1      # |q_j| >= q_limit or |q'_j| >= v_limit or non-finite
LAW_FAILED = 2       # the law refused (the adaptive law's theta_5 < 0)
NO_PATTERN = 3       # no sign pattern solves the implicit step
NEWTON_FAILED = 4    # Newton's method did not converge (tanh layer)
SINGULAR = 5         # a zero determinant (Python would divide by zero)

#: slots of the work record's ``out`` array
OUT_FORCE, OUT_LAM, OUT_FAIL, OUT_Q_BAD, OUT_V_BAD, OUT_K_CTRL, OUT_GAMMA = range(7)


def settings_dtype(n: int) -> np.dtype:
    """The step's settings of one trial, as a NumPy record (numba reads its fields by name;
    a record carries no reference counts, so the hot loop touches no counter)."""
    return np.dtype([
        ("n", "i8"),             # joints
        ("n_steps", "i8"),       # steps of a trial
        ("stride", "i8"),        # store every stride-th step
        ("h", "f8"),             # integration step [s]
        ("implicit", "?"),       # scheme
        ("use_tanh", "?"),       # sign law
        ("eps", "f8"),           # boundary layer of tanh
        ("switching", "?"),      # the law has sign terms
        ("symmetric", "?"),      # the law's K is symmetric
        ("transmission", "?"),   # the screw-driven joint has a screw (Lambda by direction)
        ("tj", "i8"),            # the screw-driven joint (0-based), -1 for none
        ("scale", "f8"),         # y_tj = scale * x_tj (plant)
        ("nscale", "f8"),        # the same for the controller's nominal model
        ("lam_up", "f8"), ("lam_down", "f8"),    # Lambda_u, Lambda_d
        ("gain_up", "f8"), ("gain_down", "f8"),  # F / (u + d) = 1 / (r Lambda) (1: no screw)
        ("rotor", "f8"),         # J_y [command units s^2 / coordinate unit]
        ("limits", "f8", (n,)),  # torque limits, 0 = none
        ("limited", "?"),        # any limit set
        ("hold", "i8"),          # samples of the zero-order hold (0: continuous control)
        ("q_limit", "f8"), ("v_limit", "f8"),    # divergence bounds
        ("sign_tol", "f8"), ("tanh_tol", "f8"), ("tanh_iter", "i8"),  # solver settings
        ("needs", "i8"),         # the law's nominal-model needs (pinilc.control.base.NEED_*)
    ] + servo.settings_fields_dtype(n))


def work_dtype(n: int) -> np.dtype:
    """The arrays one trial works in, as one NumPy record of fixed-size fields."""
    m2 = max(1, n - 1)
    vec = [(name, "f8", (n,)) for name in (
        "q", "v", "qx", "vx", "qxn", "vxn", "vdxn", "adxn",   # state; nut coordinates
        "e", "ed", "bx", "tau0", "s", "u", "w", "sigma", "w_prev", "beta", "bvec", "taux",
        "r", "a", "vnew", "qnew", "u_hold", "w_hold", "sig_hold", "fail_beta", "fail_s",
        "ws_rhs", "ws_sol", "dec_rhs", "dec_sol", "ts_F", "ts_sg", "ts_dsig", "ts_dw",
        "ts_wtry", "ts_Ftry", "ts_sgtry")]
    mat = [(name, "f8", (n, n)) for name in ("Mx", "K", "My", "A", "fail_A", "ws_sub",
                                              "dec_sub", "ts_J")]
    red = [(name, "f8", (m2,)) for name in ("beta2", "s2", "w2", "sig2", "w02")]
    ints = [(name, "i8", (n,)) for name in ("pattern", "pattern2", "ws_idx", "dec_idx",
                                             "ts_pat")]
    return np.dtype(vec + mat + red + ints + [
        ("d", "f8", (3 * n,)), ("dn", "f8", (3 * n,)),  # desired (q, q', q'') now and next
        ("A2", "f8", (m2, m2)),                        # the reduced (stuck) system
        ("flags", "i8", (2,)),                         # flags[0]: a sign pattern is held
        ("metrics", "f8", (4, n)),                     # max|e|, max|e'|, sum e^2, sum e'^2
        ("out", "f8", (7,)),                           # see OUT_*
        ("fail_n", "i8"),                              # size of a NO_PATTERN system
        ("ws_work", "f8", (n, n + 1)), ("dec_work", "f8", (n, n + 1)),
        ("ls", "f8", (64 + 4 * n * n + 32 * n,)),      # the law's scratch
    ] + servo.work_fields_dtype(n))


def make_work(n: int) -> Record:
    """The work record of an n-joint plant (see :func:`work_dtype`)."""
    return Record(work_dtype(n))


def make_settings(**values) -> Record:
    """The settings record (see :func:`settings_dtype`); every field must be given."""
    dt = settings_dtype(int(values["n"]))
    missing = set(dt.names) - set(values)
    if missing:
        raise TypeError(f"make_settings: missing {sorted(missing)}")
    return Record(dt, **values)


# --------------------------------------------------------------------------- small pieces
@jit
def _sign(x):
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


@jit
def _sign_of(S, x):
    """The sign law: 0 without switching terms, tanh(x / eps) or sgn(x)."""
    if not S.switching:
        return 0.0
    return math.tanh(x / S.eps) if S.use_tanh else _sign(x)


@jit
def _gain(S, up):
    return S.gain_up if up else S.gain_down


@jit
def _lam(S, up):
    return S.lam_up if up else S.lam_down


@jit
def _clip(S, u):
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
def begin(S, W, table, k):
    """Step k's desired values (rows k, k + 1 of ``table``), errors, full-rate metrics, and the
    nut coordinates the dynamics are evaluated at. Returns sin(t_k)."""
    n = S.n
    for j in range(3 * n):
        W.dn[j] = table[k + 1, j]
    for j in range(n):
        e = W.d[j] - W.q[j]
        ed = W.d[n + j] - W.v[j]
        W.e[j] = e
        W.ed[j] = ed
        m = W.metrics
        if abs(e) > m[0, j]:
            m[0, j] = abs(e)
        if abs(ed) > m[1, j]:
            m[1, j] = abs(ed)
        m[2, j] += e * e
        m[3, j] += ed * ed
    for j in range(n):
        if j == S.tj:
            W.qx[j] = W.q[j] / S.scale
            W.vx[j] = W.v[j] / S.scale
            W.qxn[j] = W.q[j] / S.nscale
            W.vxn[j] = W.v[j] / S.nscale
            W.vdxn[j] = W.d[n + j] / S.nscale
            W.adxn[j] = W.d[2 * n + j] / S.nscale
        else:
            W.qx[j] = W.q[j]
            W.vx[j] = W.v[j]
            W.qxn[j] = W.q[j]
            W.vxn[j] = W.v[j]
            W.vdxn[j] = W.d[n + j]
            W.adxn[j] = W.d[2 * n + j]
    return table[k, 3 * n]


@jit_inline
def _free_acceleration(S, W, dist, gain, cmd):
    """W.a = M^-1 (tau - bias) in nut coordinates (x'', not yet scaled to y'') for the command
    ``cmd`` (plus the disturbance on every joint; through the screw with ``gain``)."""
    n = S.n
    for j in range(n):
        if j == S.tj:
            W.taux[j] = gain * (cmd[j] + dist)
        else:
            W.taux[j] = cmd[j] + dist
        W.r[j] = W.taux[j] - W.bx[j]
    if S.rotor > 0.0 and S.tj >= 0:
        # the rotor's inertia seen at the nut: J_y scale gain (M_y = M_x / (gain scale))
        for i in range(n):
            for j in range(n):
                W.My[i, j] = W.Mx[i, j]
        W.My[S.tj, S.tj] = W.Mx[S.tj, S.tj] + S.rotor * S.scale * gain
        ok = solve_decoupled(W.My, W.r, n, W.a, W.dec_idx, W.dec_sub, W.dec_rhs, W.dec_sol,
                             W.dec_work)
    else:
        ok = solve_decoupled(W.Mx, W.r, n, W.a, W.dec_idx, W.dec_sub, W.dec_rhs, W.dec_sol,
                             W.dec_work)
    return ok


@jit_inline
def _mass_in_coordinate(S, W, gain):
    """W.My = M in the coordinate's command units, plus the rotor's J_y on the screw joint."""
    mass_in_command_units(W.Mx, S.n, S.tj, gain, S.scale, W.My)
    if S.tj >= 0:
        W.My[S.tj, S.tj] = W.My[S.tj, S.tj] + S.rotor


@jit_inline
def _drop_joint(src, n, tj, dst):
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
def _explicit_step(S, W, dist, up, cmd):
    """W.vnew after one step under the constant command ``cmd`` (Lambda over the step, or the
    nut sticks). Returns (force, lam)."""
    n = S.n
    h = S.h
    for attempt in range(2):
        if attempt == 1 and not S.transmission:
            break
        is_up = up if attempt == 0 else not up
        gain = _gain(S, is_up)
        _free_acceleration(S, W, dist, gain, cmd)
        if S.tj >= 0:
            W.a[S.tj] = S.scale * W.a[S.tj]
        for j in range(n):
            W.vnew[j] = W.v[j] + h * W.a[j]
        if S.tj < 0 or not S.transmission or (W.vnew[S.tj] >= 0.0) == is_up:
            force = 0.0
            if S.tj >= 0:
                force = gain * (cmd[S.tj] + dist - S.rotor * W.a[S.tj])
            return force, _lam(S, is_up)
    # the nut sticks (self-locking band)
    return _stick(S, W, dist, cmd), _lam(S, up)


@jit_inline
def _stick(S, W, dist, cmd):
    """The nut holds for the step: v_tj = 0, the other joints under the locked dynamics.
    W.vnew written; returns the nut force that holds it."""
    n = S.n
    h = S.h
    tj = S.tj
    a_tj = (0.0 - W.vx[tj]) / h
    m = 0
    for j in range(n):
        if j != tj:
            W.w02[m] = cmd[j] + dist - W.bx[j] - W.Mx[j, tj] * a_tj
            m += 1
    sub, rhs, sol = W.dec_sub, W.dec_rhs, W.dec_sol
    _drop_joint(W.Mx, n, tj, W.A2)
    solve_decoupled(W.A2, W.w02, n - 1, W.w2, W.ws_idx, sub, rhs, sol, W.dec_work)
    ia = 0
    for j in range(n):
        if j == tj:
            W.vnew[j] = 0.0
        else:
            W.vnew[j] = W.v[j] + h * W.w2[ia]
            ia += 1
    force = W.Mx[tj, tj] * (0.0 - W.vx[tj]) / h
    for j in range(n):
        if j != tj:
            force += W.Mx[tj, j] * (W.vnew[j] - W.v[j]) / h
    return force + W.bx[tj]


@jit_inline
def _store_failure(W, A, beta, s, gamma, n):
    W.fail_n = n
    for i in range(n):
        for j in range(n):
            W.fail_A[i, j] = A[i, j]
        W.fail_beta[i] = beta[i]
        W.fail_s[i] = s[i]
    W.out[OUT_GAMMA] = gamma


@jit
def _failure_code(S, code):
    if code == SOLVER_SINGULAR:
        return SINGULAR
    return NEWTON_FAILED if (S.switching and S.use_tanh) else NO_PATTERN


@jit_inline
def _implicit(S, P, W, k, dist, up, lam_c, gamma, mem_prev, mem, state, nom):
    """The implicit step: returns (status, stuck, gain, lam)."""
    n = S.n
    h = S.h
    tj = S.tj
    has = W.flags[0] != 0
    gain = _gain(S, up)
    lam = lam_c
    for attempt in range(2):
        if attempt == 1 and not S.transmission:
            break
        is_up = up if attempt == 0 else not up
        gain = _gain(S, is_up)
        lam = _lam(S, is_up)
        if not _free_acceleration(S, W, dist, gain, W.tau0):
            return SINGULAR, False, gain, lam
        if tj >= 0:
            W.a[tj] = S.scale * W.a[tj]
        _mass_in_coordinate(S, W, gain)
        for i in range(n):
            W.bvec[i] = W.dn[n + i] - W.v[i] - h * W.a[i]
        for i in range(n):
            acc = 0.0
            for j in range(n):
                W.A[i, j] = W.My[i, j] / h + W.K[i, j]
                acc += W.My[i, j] * W.bvec[j]
            W.beta[i] = acc / h
        if S.switching and not S.use_tanh and not S.symmetric:
            return NO_PATTERN, False, gain, lam
        code = solve_step(S, W, n, W.A, W.beta, W.s, gamma, W.w, W.sigma, W.w_prev, W.pattern2,
                      W.pattern, has)
        if code != 1:
            if code == NO_SOLUTION and not S.use_tanh:
                _store_failure(W, W.A, W.beta, W.s, gamma, n)
            return _failure_code(S, code), False, gain, lam
        if S.switching and not S.use_tanh:
            for j in range(n):
                W.pattern[j] = W.pattern2[j]
            W.flags[0] = 1
            has = True
        if tj < 0 or not S.transmission or ((W.dn[n + tj] - W.w[tj]) >= 0.0) == is_up:
            return OK, False, gain, lam
    # the nut sticks for this step: v_tj,k+1 = 0, the other joints solved alone (the last
    # attempt's system without row and column tj; the lift's coupling enters through K)
    w1 = W.dn[n + tj]
    _drop_joint(W.A, n, tj, W.A2)
    m = 0
    for i in range(n):
        if i == tj:
            continue
        W.beta2[m] = W.beta[i] - W.A[i, tj] * w1
        W.s2[m] = W.s[i] + gamma * abs(w1)
        W.w02[m] = W.w_prev[i]
        W.pattern2[m] = W.pattern[i]
        m += 1
    code = solve_step(S, W, n - 1, W.A2, W.beta2, W.s2, gamma, W.w2, W.sig2, W.w02,
                  W.pattern2, W.pattern2, W.flags[0] != 0)
    if code != 1:
        if code == NO_SOLUTION and not S.use_tanh:
            _store_failure(W, W.A2, W.beta2, W.s2, gamma, n - 1)
        return _failure_code(S, code), True, gain, lam
    m = 0
    for j in range(n):
        if j == tj:
            W.w[j] = w1
            W.sigma[j] = _sign_of(S, w1)
        else:
            W.w[j] = W.w2[m]
            W.sigma[j] = W.sig2[m]
            m += 1
    if S.switching and not S.use_tanh:
        # the pattern of the full system: sgn(w1), then the reduced one's
        m = 0
        for j in range(n):
            if j == tj:
                W.pattern[j] = 1 if w1 > 0 else (-1 if w1 < 0 else 0)
            else:
                W.pattern[j] = W.pattern2[m]
                m += 1
        W.flags[0] = 1
    return OK, True, _gain(S, up), lam_c


@jit_inline
def advance(S, P, W, k, dist, mem_prev, mem, state, nom, table):
    """Law, solve, commit and the new velocities of step k: W.u, W.w, W.sigma, W.vnew,
    W.out[force, lam, k_ctrl] written. Returns a status. (``table``: the desired motion, for
    the servo laws' look-ahead.)"""
    n = S.n
    h = S.h
    tj = S.tj
    up = W.v[tj] >= 0.0 if tj >= 0 else True
    lam_c = _lam(S, up)
    if S.hold > 0:
        if k % S.hold == 0 and S.servo:
            # the servo laws (implicit, delay, quantisation): pinilc.sim.servo
            code, value = servo.sample(S, P, W, k, table, mem_prev, mem, state, nom)
            if code != servo.SAMPLE_OK:
                if code == servo.SAMPLE_LAW_FAILED:
                    W.out[OUT_FAIL] = value
                    return LAW_FAILED
                if code == NO_SOLUTION and not S.use_tanh:
                    _store_failure(W, W.A, W.beta, W.s, 0.0, n)
                if code == -1:
                    W.fail_n = 0
                    return NO_PATTERN
                return _failure_code(S, code)
            W.out[OUT_K_CTRL] = k
        elif k % S.hold == 0:
            gamma, code, value = laws.law(P, k, W, up, lam_c, mem_prev, mem, state, nom)
            if code != LAW_OK:
                W.out[OUT_FAIL] = value
                return LAW_FAILED
            for j in range(n):
                W.sigma[j] = _sign_of(S, W.ed[j])
                W.w[j] = W.ed[j]
            laws.commit(P, k, W, gamma, up, lam_c, mem_prev, mem, state, nom)
            _clip(S, W.u)
            for j in range(n):
                W.u_hold[j] = W.u[j]
                W.w_hold[j] = W.w[j]
                W.sig_hold[j] = W.sigma[j]
            W.out[OUT_K_CTRL] = k
        for j in range(n):
            W.u[j] = W.u_hold[j]
            W.w[j] = W.w_hold[j]
            W.sigma[j] = W.sig_hold[j]
        force, lam = _explicit_step(S, W, dist, up, W.u)
        W.out[OUT_FORCE] = force
        W.out[OUT_LAM] = lam
        return OK
    W.out[OUT_K_CTRL] = k
    gamma, code, value = laws.law(P, k, W, up, lam_c, mem_prev, mem, state, nom)
    if code != LAW_OK:
        W.out[OUT_FAIL] = value
        return LAW_FAILED
    if S.implicit:
        status, stuck, gain, lam = _implicit(S, P, W, k, dist, up, lam_c, gamma, mem_prev, mem,
                                             state, nom)
        if status != OK:
            return status
        laws.commit(P, k, W, gamma, up, lam_c, mem_prev, mem, state, nom)
        for j in range(n):
            W.vnew[j] = W.dn[n + j] - W.w[j]
        if stuck:
            W.vnew[tj] = 0.0
            force = W.Mx[tj, tj] * (0.0 - W.vx[tj]) / h + W.bx[tj]
        elif tj >= 0:
            if S.rotor > 0.0:
                force = gain * (W.u[tj] + dist - S.rotor * (W.vnew[tj] - W.v[tj]) / h)
            else:
                force = gain * (W.u[tj] + dist)
        else:
            force = 0.0
        if S.limited and _clip(S, W.u):
            # saturated: the clipped command as an explicit constant for the step, and the
            # memory updated with the error the step really ends with (the command that
            # commit computes then is not applied: the clipped one is put back)
            force, lam = _explicit_step(S, W, dist, up, W.u)
            for j in range(n):
                W.w[j] = W.dn[n + j] - W.vnew[j]
                W.sigma[j] = _sign_of(S, W.w[j])
                W.r[j] = W.u[j]
            laws.commit(P, k, W, gamma, up, lam_c, mem_prev, mem, state, nom)
            for j in range(n):
                W.u[j] = W.r[j]
            W.flags[0] = 0
        W.out[OUT_FORCE] = force
        W.out[OUT_LAM] = lam
        return OK
    # explicit scheme: the law at the measured state
    for j in range(n):
        W.w[j] = W.ed[j]
        W.sigma[j] = _sign_of(S, W.ed[j])
    laws.commit(P, k, W, gamma, up, lam_c, mem_prev, mem, state, nom)
    _clip(S, W.u)
    gain = _gain(S, up)
    if not _free_acceleration(S, W, dist, gain, W.u):
        return SINGULAR
    for j in range(n):
        if j == tj and S.rotor > 0.0:
            W.a[j] = S.scale * W.a[j]
            W.vnew[j] = W.v[j] + h * W.a[j]
        elif j == tj:
            W.vnew[j] = W.v[j] + h * S.scale * W.a[j]
        else:
            W.vnew[j] = W.v[j] + h * W.a[j]
    force = 0.0
    if tj >= 0:
        force = gain * (W.u[tj] + dist)
        if S.rotor > 0.0:
            force = gain * (W.u[tj] + dist - S.rotor * W.a[tj])
    W.out[OUT_FORCE] = force
    W.out[OUT_LAM] = lam_c
    return OK


@jit_inline
def record(S, W, rec, theta, mem, row, t, records_theta):
    """Store step k's sample in row ``row`` of the record arrays."""
    n = S.n
    rec[row, 0] = t
    for j in range(n):
        rec[row, 1 + j] = W.q[j]
        rec[row, 1 + n + j] = W.v[j]
        rec[row, 1 + 2 * n + j] = W.d[j]
        rec[row, 1 + 3 * n + j] = W.d[n + j]
        rec[row, 1 + 4 * n + j] = W.e[j]
        rec[row, 1 + 5 * n + j] = W.ed[j]
        rec[row, 1 + 6 * n + j] = W.u[j]
        rec[row, 1 + 7 * n + j] = W.w[j]
        rec[row, 1 + 8 * n + j] = W.sigma[j]
    base = 1 + 9 * n
    tj = S.tj
    rec[row, base] = W.u[tj] if (tj >= 0 and S.transmission) else np.nan
    rec[row, base + 1] = W.out[OUT_FORCE]
    rec[row, base + 2] = W.out[OUT_LAM] if S.transmission else np.nan
    if records_theta:
        kc = int(W.out[OUT_K_CTRL])
        for j in range(theta.shape[1]):
            theta[row, j] = mem[kc, j]


@jit_inline
def update(S, W):
    """q_{k+1} = q_k + h v_{k+1}, the divergence bounds, and the shift to step k + 1.
    Returns OK or LEFT_BOUNDS (W.out[q_bad, v_bad] and the joint)."""
    n = S.n
    h = S.h
    for j in range(n):
        W.qnew[j] = W.q[j] + h * W.vnew[j]
    for j in range(n):
        if not (abs(W.qnew[j]) < S.q_limit and abs(W.vnew[j]) < S.v_limit):
            W.out[OUT_Q_BAD] = W.qnew[j]
            W.out[OUT_V_BAD] = W.vnew[j]
            return LEFT_BOUNDS, j
    for j in range(n):
        W.q[j] = W.qnew[j]
        W.v[j] = W.vnew[j]
        W.w_prev[j] = W.w[j]
    for j in range(3 * n):
        W.d[j] = W.dn[j]
    return OK, -1


@jit_inline
def start(S, W, table):
    """Reset the work arrays for a trial: the initial state = the desired state at t = 0."""
    n = S.n
    for j in range(3 * n):
        W.d[j] = table[0, j]
    for j in range(n):
        W.q[j] = W.d[j]
        W.v[j] = W.d[n + j]
        W.w_prev[j] = 0.0
        W.pattern[j] = 0
        for r in range(4):
            W.metrics[r, j] = 0.0
    W.flags[0] = 0
    W.fail_n = 0
    for j in range(W.out.shape[0]):
        W.out[j] = 0.0


@jit_inline
def finish(S, W, status, k_done):
    """The final state t_N enters the metrics of a trial that ran to its end; max and RMS
    written into W.metrics (rows 2, 3 become RMS)."""
    n = S.n
    if status == OK:
        for j in range(n):
            e = W.d[j] - W.q[j]
            ed = W.d[n + j] - W.v[j]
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


#: columns of the record array: t, then q, v, qd, vd, e, e', u, w, sigma (n each), then the
#: motor torque, the nut force and Lambda
def record_columns(n: int) -> int:
    return 1 + 9 * n + 3


__all__ = ["LAW_FAILED", "LEFT_BOUNDS", "NEWTON_FAILED", "NO_PATTERN", "OK", "SCHEMES", "SIGNS",
           "SINGULAR", "Record", "advance", "begin", "finish", "make_settings", "make_work",
           "record", "record_columns", "settings_dtype", "start", "update", "work_dtype"]
