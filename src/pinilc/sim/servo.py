"""Servo-rate control: the sampled-data laws beyond the zero-order hold of eq. (7) (issue 13).

With ``control_rate`` f_c the controller runs every m = 1 / (f_c dt) plant steps, period
T = m dt, and its command is held in between (:mod:`pinilc.sim.step`). ``servo_law`` picks
what it computes at a sample t_k:

``"zoh"`` (default)
    eq. (7) evaluated at the measured e(t_k), e'(t_k) (explicitly: sgn(e'(t_k)), the memory
    updated with e'(t_k)). Without delay or quantisation this is the step's own sampled branch,
    unchanged; with them it runs here (the same law, delayed / quantised).
``"implicit"``
    the implicit discrete-time sliding-mode implementation (Acary, Brogliato & Orlov, IEEE TAC
    2012; Huber, Acary & Brogliato, IEEE TAC 2016) of eq. (7) at the control rate. The law is
    affine in the velocity error w plus sign terms, u(w) = tau0 + K w + s o Sgn(w) +
    gamma Sgn(w) |w|_1 (:mod:`pinilc.control.base`); the controller predicts the velocity
    error at the *next sample* with its nominal model (M^, b^ = C^ q' + G^ at the measured
    state, in the coordinate's command units, plus the rotor's J_y; d^ the observer's
    disturbance estimate, 0 without it), held command u over T:

        M^ (v_{k+1} - v_k) / T = u - b^ + d^,   w = q'_d(t_{k+1}) - v_{k+1}

    which gives the inclusion 0 in A w - beta + s o Sgn(w) + gamma Sgn(w) |w|_1 with
    A = M^ / T + K, beta = M^ (q'_d(t_{k+1}) - v_k - T a^) / T, a^ = M^-1 (tau0 - b^ + d^): the one
    the simulator's implicit step solves, with T for h and the nominal model for the plant,
    solved exactly by the same solvers (:mod:`pinilc.sim.inclusion`). Its linear part is
    stable at any T (A is SPD for every T > 0) and the sign term does not chatter: it can rest
    on w = 0. ``commit`` gets the solved w, sigma, so theta_i(t_k) = theta_{i-1}(t_k) +
    Gamma phi^T w (the learning update at the sample rate, with the predicted error, as the
    continuous-time implicit step updates with its end-of-step error). At f_c = 1/dt, no delay
    and a nominal model equal to the plant (``direct``, no disturbance) it *is* the
    continuous-time implicit step (tested).

The screw's Lambda (and so M^, b^ in command units) is taken for the predicted direction over
the sample as the step takes it: the measured direction first, then the other, else the nut is
predicted to stick (v_tj = 0 at the next sample, the other joints from the reduced system).

The disturbance observer (``disturbance_observer`` g > 0, implicit law only): d^ is added to the
prediction, M^ a^ = u - b^ + d^, with d^ <- (1 - g) d^ + g (M^ (v_k - v_{k-1}) / T -
(u_{k-1} - b^)), the last sample's prediction error (M^, b^ of the last sample, so that the
estimate is not biased by T db/dt); held over a sample in which the screw turned. With
``observer_order = 1`` its filtered slope per sample is added once per sample ahead (only
while the screw keeps its direction).

``control_delay`` d (whole samples): the command computed at t_k is applied from t_{k+d}.
The implicit law compensates it with its model (a predictor): from the measured state it
integrates the nominal model (M^, b^ at the measured state, the Lambda and the stick chosen
per sample as above, d^ extrapolated) over the d commands already queued, and
solves the law for row t_{k+d} of the memory at the predicted state. So theta_i(t_{k+d}) is
built from theta_{i-1}(t_{k+d}) -- the previous trial's error d samples ahead (ILC's
look-ahead). At t = 0 the pipeline is filled from the initial state (the controller runs from
t = -d T holding q_d(0)). The ``zoh`` law is simply delayed (its command queued d samples).

Encoder quantisation ``encoder_counts`` (counts per motor revolution, 0 = ideal): the
controller sees q rounded to the encoder's step (joint 1: 2 pi / counts of motor angle, i.e.
2 pi r tan(delta) / counts of nut travel, in the coordinate; joints 2-3 direct drive) and the
velocity as the backward difference of the quantised positions over T.

The Q-filter (``q_filter_cutoff``, Bristow, Tharayil & Alleyne, IEEE CSM 2006): between
trials, the memory theta_i(t) on the sample grid is low-pass filtered forward and backward
(first order, pole a = exp(-2 pi f_Q T)): zero phase, unit DC gain; a = 0 is the identity.

Gains by bandwidth (``servo_bandwidth`` f_b [Hz], ``servo_damping`` zeta per joint, with the
nominal model's m_jj at q_d(0) in the coordinate's command units): Kp = m_jj (2 pi f_b)^2,
Kd = 2 zeta (2 pi f_b) m_jj, so a gain means the same closed-loop pole pair in every
coordinate. The paper's Kp = Kd = 10 is f_b = sqrt(10 / m_jj) / (2 pi), zeta = sqrt(10 / m_jj)
/ 2 (:func:`bandwidth_of`).
"""

from __future__ import annotations

import math

import numpy as np

from pinilc.control import laws
from pinilc.control.base import (
    LAW_OK,
    NEED_BIAS,
    NEED_MASS,
    mass_in_command_units,
)
from pinilc.jit import jit, jit_inline
from pinilc.sim.inclusion import SINGULAR as SOLVER_SINGULAR
from pinilc.sim.inclusion import solve_linear, solve_step

#: the sampled-data laws (scenario key ``servo_law``)
SERVO_LAWS = ("zoh", "implicit")
#: the largest ``control_delay`` [samples] (the command queue's length - 1)
MAX_DELAY = 8
SLOTS = MAX_DELAY + 1

#: codes of :func:`sample` besides 1 = solved (the solver's codes otherwise)
SAMPLE_OK = 1
SAMPLE_LAW_FAILED = -100


# --------------------------------------------------------------------------- records
def settings_fields_dtype(n: int) -> list:
    """The step settings' fields of this module (appended to ``step.settings_dtype``)."""
    return [
        ("servo", "?"),            # the sampled branch runs here (implicit, delay or counts)
        ("servo_implicit", "?"),   # servo_law = "implicit"
        ("delay", "i8"),           # control_delay [samples]
        ("quant", "f8", (n,)),     # encoder step per joint [coordinate units], 0 = ideal
        ("hc", "f8"),              # the control period T = hold h [s]
        ("observer", "f8"),        # disturbance_observer gain g in [0, 1] (0: none)
        ("obs_order", "i8"),       # observer_order: 0 held, 1 extrapolated linearly
    ]


def work_fields_dtype(n: int) -> list:
    """The work record's fields of this module (appended to ``step.work_dtype``)."""
    q = [(name, "f8", (SLOTS, n)) for name in ("sv_u", "sv_w", "sv_sig")]
    vec = [(name, "f8", (n,)) for name in (
        "sv_q", "sv_v", "sv_e", "sv_ed", "sv_qm", "sv_vm", "sv_qp", "sv_vp", "sv_b", "sv_a",
        "sv_rhs", "sv_bvec", "sv_dh", "sv_vm1", "sv_b1", "sv_ds", "sv_est1")]
    return q + vec + [("sv_d", "f8", (3 * n,)), ("sv_dn", "f8", (3 * n,)),
                      ("sv_My", "f8", (n, n)), ("sv_My1", "f8", (n, n)),
                      ("sv_hist", "i8", (3,))]


def encoder_steps(scenario, plant, n: int) -> np.ndarray:
    """The quantisation step of each joint's measured position in the coordinate's units
    (0 = ideal): 2 pi / counts of motor angle; joint 1's motor turns the screw, y = scale x,
    x = r tan(delta) phi."""
    counts = int(scenario.encoder_counts)
    out = np.zeros(n)
    if counts <= 0:
        return out
    out[:] = 2.0 * math.pi / counts
    # the screw joint: the encoder on the screw's motor shaft (in `direct` too: the screw
    # turns)
    if plant.tj >= 0 and plant.screw is not None:
        out[plant.tj] = (2.0 * math.pi / counts * plant.screw.radius * plant.screw.tan_lead
                         * plant.scale)
    return out


def settings_fields(scenario, plant, h: float, n: int) -> dict:
    """The values of :func:`settings_fields_dtype` for a scenario."""
    rate = scenario.control_rate
    hold = max(1, int(round(1.0 / (rate * h)))) if rate is not None else 0
    implicit = rate is not None and scenario.servo_law == "implicit"
    quant = encoder_steps(scenario, plant, n) if rate is not None else np.zeros(n)
    delay = int(scenario.control_delay) if rate is not None else 0
    return dict(servo=bool(implicit or delay > 0 or np.any(quant > 0.0)),
                servo_implicit=bool(implicit), delay=delay, quant=quant,
                hc=float(hold * h), observer=float(scenario.disturbance_observer),
                obs_order=int(scenario.observer_order))


def needs(scenario) -> int:
    """What the implicit servo law needs from the nominal model (M and the bias), else 0."""
    if scenario.control_rate is not None and scenario.servo_law == "implicit":
        return NEED_MASS | NEED_BIAS
    return 0


# --------------------------------------------------------------------------- the Q-filter
def q_pole(cutoff: float, period: float) -> float:
    """The pole a = exp(-2 pi f_Q T) of the first-order Q-filter (0: no filter)."""
    if cutoff <= 0.0:
        return 0.0
    return math.exp(-2.0 * math.pi * cutoff * period)


@jit
def q_filter(mem, stride, n_rows, pole):
    """Zero-phase first-order low pass of the memory rows 0, stride, 2 stride, ... < n_rows,
    each column, forward then backward, in place (started at the end values: unit DC gain).
    ``pole`` = 0 leaves ``mem`` unchanged."""
    if pole == 0.0:
        return
    b = 1.0 - pole
    last = ((n_rows - 1) // stride) * stride
    for c in range(mem.shape[1]):
        y = mem[0, c]
        for r in range(0, n_rows, stride):
            y = b * mem[r, c] + pole * y
            mem[r, c] = y
        y = mem[last, c]
        for r in range(last, -1, -stride):
            y = b * mem[r, c] + pole * y
            mem[r, c] = y


# --------------------------------------------------------------------------- gains
def bandwidth_gains(scenario, nominal) -> tuple[list[float], list[float]] | None:
    """(Kp, Kd) from ``servo_bandwidth`` / ``servo_damping`` with the nominal model's m_jj at
    q_d(0) (command units), or None where every bandwidth is 0 (the scenario's kp, kd kept;
    a joint with bandwidth 0 keeps its kp, kd)."""
    n = nominal.n
    fb = np.asarray(scenario.per_joint("servo_bandwidth", n), dtype=float)
    if not np.any(fb > 0.0):
        return None
    m = _diagonal_mass(nominal, scenario)
    zeta = np.asarray(scenario.per_joint("servo_damping", n), dtype=float)
    kp, kd = list(scenario.per_joint("kp", n)), list(scenario.per_joint("kd", n))
    for j in range(fb.size):
        if fb[j] > 0.0:
            wb = 2.0 * math.pi * fb[j]
            kp[j] = float(m[j] * wb * wb)
            kd[j] = float(2.0 * zeta[j] * wb * m[j])
    return kp, kd


def bandwidth_of(kp, kd, nominal, scenario=None) -> tuple[np.ndarray, np.ndarray]:
    """The (bandwidth [Hz], damping) a PD pair means with the nominal m_jj at q_d(0) (of the
    scenario's desired motion; the paper's without one)."""
    m = _diagonal_mass(nominal, scenario)
    kp, kd = np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)
    wb = np.sqrt(kp / m)
    return wb / (2.0 * math.pi), kd / (2.0 * np.sqrt(kp * m))


def _diagonal_mass(nominal, scenario=None) -> np.ndarray:
    from pinilc.sim.trajectory import PaperTrajectory, trajectory_of

    tr = PaperTrajectory() if scenario is None else trajectory_of(scenario, nominal)
    q0 = tr.position(np.array([0.0]))[0]
    v0 = tr.velocity(np.array([0.0]))[0]
    lam = nominal.lam(float(v0[nominal.tj])) if nominal.tj >= 0 else None
    return np.diag(nominal.mass_matrix(q0, lam=lam)).copy()


def apply_gains(ctrl, scenario, nominal) -> None:
    """Set the controller's Kp, Kd from the bandwidth keys (nothing if they are 0)."""
    g = bandwidth_gains(scenario, nominal)
    if g is not None and hasattr(ctrl, "kp"):
        ctrl.kp, ctrl.kd = g


def end_trial(setup, ctrl) -> None:
    """Between trials: the Q-filter on the memory of the trial that ran (sample rows)."""
    if setup.q_pole > 0.0 and ctrl.memory_width:
        stride = max(1, int(setup.settings.hold))
        q_filter(ctrl.mem, stride, int(setup.n_steps), float(setup.q_pole))


# --------------------------------------------------------------------------- numba
@jit
def _sgn(x):
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


@jit_inline
def _clip(S, u):
    for j in range(S.n):
        lim = S.limits[j]
        if lim > 0.0:
            u[j] = max(-lim, min(lim, u[j]))


@jit_inline
def _measure(S, W, k):
    """W.sv_qm, W.sv_vm: the measured position (quantised) and velocity (backward difference
    of the quantised positions over T; the true one at t = 0 or without quantisation)."""
    for j in range(S.n):
        dq = S.quant[j]
        if dq > 0.0:
            qm = math.floor(W.q[j] / dq + 0.5) * dq
            if k == 0:
                W.sv_vm[j] = W.v[j]
            else:
                W.sv_vm[j] = (qm - W.sv_qm[j]) / S.hc
            W.sv_qm[j] = qm
        else:
            W.sv_qm[j] = W.q[j]
            W.sv_vm[j] = W.v[j]


@jit_inline
def _save(S, W):
    n = S.n
    for j in range(n):
        W.sv_q[j] = W.q[j]
        W.sv_v[j] = W.v[j]
        W.sv_e[j] = W.e[j]
        W.sv_ed[j] = W.ed[j]
    for j in range(3 * n):
        W.sv_d[j] = W.d[j]
        W.sv_dn[j] = W.dn[j]


@jit_inline
def _restore(S, W):
    n = S.n
    for j in range(n):
        W.q[j] = W.sv_q[j]
        W.v[j] = W.sv_v[j]
        W.e[j] = W.sv_e[j]
        W.ed[j] = W.sv_ed[j]
    for j in range(3 * n):
        W.d[j] = W.sv_d[j]
        W.dn[j] = W.sv_dn[j]


@jit_inline
def _nominal(S, W, nom, up):
    """W.sv_My, W.sv_b: the nominal M and bias (nut coordinates) in the coordinate's command
    units (the screw's F / u for the direction ``up``, the nominal scale), plus the rotor's
    J_y."""
    n = S.n
    tj = S.tj
    gain = (S.gain_up if up else S.gain_down) if tj >= 0 else 1.0
    mass_in_command_units(nom.M, n, tj, gain, S.nscale, W.sv_My)
    for j in range(n):
        W.sv_b[j] = nom.b[j] / gain if j == tj else nom.b[j]
    if tj >= 0:
        W.sv_My[tj, tj] += S.rotor


@jit_inline
def _accel(S, W, cmd, i):
    """W.sv_a = M^-1 (cmd - b + d^) with the nominal model and the disturbance estimate over
    the i-th sample from now; False if singular."""
    for j in range(S.n):
        W.sv_rhs[j] = cmd[j] - W.sv_b[j] + _dist(S, W, j, i)
    return solve_linear(W.sv_My, W.sv_rhs, S.n, W.sv_a, W.ws_work)


@jit_inline
def _inclusion(S, W, jj, gamma):
    """A = M^ / T + K, beta = M^ (q'_d(t + T) - v - T a^) / T at the predicted state, solved
    for w, sigma (the pattern kept as the next hint). Returns the solver's status."""
    n = S.n
    T = S.hc
    if not _accel(S, W, W.tau0, jj):
        return SOLVER_SINGULAR
    for i in range(n):
        W.sv_bvec[i] = W.dn[n + i] - W.sv_vp[i] - T * W.sv_a[i]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            W.A[i, j] = W.sv_My[i, j] / T + W.K[i, j]
            acc += W.sv_My[i, j] * W.sv_bvec[j]
        W.beta[i] = acc / T
    code = solve_step(S, W, n, W.A, W.beta, W.s, gamma, W.w, W.sigma, W.w_prev, W.pattern2,
                      W.pattern, W.flags[0] != 0)
    if code == 1 and S.switching and not S.use_tanh:
        for j in range(n):
            W.pattern[j] = W.pattern2[j]
        W.flags[0] = 1
    return code


@jit_inline
def _stuck(S, W, gamma):
    """The prediction with the nut held (v_tj = 0 at the next sample: the self-locking band),
    the other joints from the last system without row and column tj (as the step does)."""
    n = S.n
    tj = S.tj
    w1 = W.dn[n + tj]
    ia = 0
    for i in range(n):
        if i == tj:
            continue
        ib = 0
        for j in range(n):
            if j == tj:
                continue
            W.A2[ia, ib] = W.A[i, j]
            ib += 1
        W.beta2[ia] = W.beta[i] - W.A[i, tj] * w1
        W.s2[ia] = W.s[i] + gamma * abs(w1)
        W.w02[ia] = W.w_prev[i]
        ia += 1
    code = solve_step(S, W, n - 1, W.A2, W.beta2, W.s2, gamma, W.w2, W.sig2, W.w02, W.pattern2,
                      W.pattern2, False)
    if code != 1:
        return code
    ia = 0
    for j in range(n):
        if j == tj:
            W.w[j] = w1
            W.sigma[j] = (_sgn(w1) if not S.use_tanh else math.tanh(w1 / S.eps)) \
                if S.switching else 0.0
        else:
            W.w[j] = W.w2[ia]
            W.sigma[j] = W.sig2[ia]
            ia += 1
    W.flags[0] = 0
    return 1


@jit_inline
def _observe(S, W, k, nom):
    """W.sv_dh: the disturbance estimate, the last sample's prediction error of the nominal
    model (M^, b^ of the last sample's measured state, as that sample's prediction used),
    M^ (v_k - v_{k-1}) / T - (u_{k-1} - b^), filtered d^ <- (1 - g) d^ + g estimate
    (g = S.observer; d^ = 0 at t = 0); with ``observer_order`` 1 also its slope per sample
    W.sv_ds (filtered the same way; 0 unless the screw's direction was the same over the last
    two samples: a Lambda switch is a jump, not a trend). Then M^, b^ of this sample are kept
    for the next."""
    n = S.n
    tj = S.tj
    up = W.sv_vm[tj] >= 0.0 if tj >= 0 else True
    hist = W.sv_hist
    if k > 0:
        slot = (k // S.hold - 1) % SLOTS
        g = S.observer
        steady = hist[2] >= 2 and hist[0] == hist[1] and hist[0] == (1 if up else 0)
        turned = hist[0] != (1 if up else 0)
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += W.sv_My1[i, j] * (W.sv_vm[j] - W.sv_vm1[j])
            est = acc / S.hc - W.sv_u[slot, i] + W.sv_b1[i]
            if turned and S.transmission and i == tj:
                # the screw turned over the last sample: its Lambda switched inside it, the
                # estimate is of the switch, not of a disturbance; d^ is held
                est = W.sv_dh[i]
            W.sv_dh[i] = (1.0 - g) * W.sv_dh[i] + g * est
            if S.obs_order == 1:
                slope = est - W.sv_est1[i] if steady else 0.0
                W.sv_ds[i] = (1.0 - g) * W.sv_ds[i] + g * slope if steady else 0.0
            W.sv_est1[i] = est
    hist[1] = hist[0]
    hist[0] = 1 if up else 0
    hist[2] = hist[2] + 1 if k > 0 else 1
    _nominal(S, W, nom, up)
    for i in range(n):
        W.sv_vm1[i] = W.sv_vm[i]
        W.sv_b1[i] = W.sv_b[i]
        for j in range(n):
            W.sv_My1[i, j] = W.sv_My[i, j]


@jit
def _dist(S, W, j, i):
    """The disturbance estimate of joint j over the i-th sample from now (0: [t_k, t_k+1]):
    d^, plus (i + 1) slopes with observer_order 1 (d^ is of the last sample)."""
    return W.sv_dh[j] + (i + 1.0) * W.sv_ds[j]


@jit_inline
def _implicit_command(S, P, W, k, jj, table, mem_prev, mem, state, nom):
    """The implicit law's command for the sample jj samples after t_k (row r = k + jj m), from
    the state predicted over the jj queued commands; stored in its queue slot. Returns
    (code, value): SAMPLE_OK, SAMPLE_LAW_FAILED (value: the law's number) or a solver code."""
    n = S.n
    m = S.hold
    T = S.hc
    r = k + jj * m
    rn = min(r + m, S.n_steps)
    tj = S.tj
    # the prediction: the measured state, the nominal model frozen at t_k, the queued commands
    for j in range(n):
        W.sv_qp[j] = W.sv_qm[j]
        W.sv_vp[j] = W.sv_vm[j]
    up = W.sv_vm[tj] >= 0.0 if tj >= 0 else True
    lam = (S.lam_up if up else S.lam_down) if S.transmission else S.lam_up
    _nominal(S, W, nom, up)
    base = k // m
    for i in range(jj):
        slot = (base + i) % SLOTS
        is_up = up
        stuck = False
        for attempt in range(3):
            # the screw's direction over the sample as the step picks it (the measured one,
            # the other, else the nut holds: v_tj = 0; the lift is decoupled in M)
            if attempt == 1 and not S.transmission:
                break
            if attempt == 2:
                stuck = True
                break
            is_up = up if attempt == 0 else not up
            _nominal(S, W, nom, is_up)
            if not _accel(S, W, W.sv_u[slot], i):
                return SOLVER_SINGULAR, 0.0
            if tj < 0 or not S.transmission or (W.sv_vp[tj] + T * W.sv_a[tj] >= 0.0) == is_up:
                break
        for j in range(n):
            if stuck and j == tj:
                W.sv_qp[j] += 0.5 * T * W.sv_vp[j]
                W.sv_vp[j] = 0.0
            else:
                W.sv_qp[j] += T * W.sv_vp[j] + 0.5 * T * T * W.sv_a[j]
                W.sv_vp[j] += T * W.sv_a[j]
        if tj >= 0:
            up = W.sv_vp[tj] >= 0.0
    if jj > 0 and tj >= 0:
        up = W.sv_vp[tj] >= 0.0
        lam = (S.lam_up if up else S.lam_down) if S.transmission else S.lam_up
        _nominal(S, W, nom, up)
    # the law at the predicted state and the desired motion at t_r (and q'_d at t_r + T)
    for j in range(3 * n):
        W.d[j] = table[r, j]
        W.dn[j] = table[rn, j]
    for j in range(n):
        W.q[j] = W.sv_qp[j]
        W.v[j] = W.sv_vp[j]
        W.e[j] = W.d[j] - W.sv_qp[j]
        W.ed[j] = W.d[n + j] - W.sv_vp[j]
    gamma, code, value = laws.law(P, r, W, up, lam, mem_prev, mem, state, nom)
    if code != LAW_OK:
        return SAMPLE_LAW_FAILED, value
    if S.switching and not S.use_tanh and not S.symmetric:
        return -1, 0.0
    # the screw's Lambda by the predicted direction over the sample, as the step picks it:
    # the measured direction first, then the other, else the nut is predicted to stick
    for attempt in range(2):
        if attempt == 1 and not S.transmission:
            break
        is_up = up if attempt == 0 else not up
        if attempt == 1:
            _nominal(S, W, nom, is_up)
        code = _inclusion(S, W, jj, gamma)
        if code != 1:
            return code, 0.0
        if tj < 0 or not S.transmission or ((W.dn[n + tj] - W.w[tj]) >= 0.0) == is_up:
            break
        if attempt == 1:
            code = _stuck(S, W, gamma)
            if code != 1:
                return code, 0.0
    laws.commit(P, r, W, gamma, up, lam, mem_prev, mem, state, nom)
    _clip(S, W.u)
    slot = (r // m) % SLOTS
    for j in range(n):
        W.sv_u[slot, j] = W.u[j]
        W.sv_w[slot, j] = W.w[j]
        W.sv_sig[slot, j] = W.sigma[j]
    return SAMPLE_OK, 0.0


@jit_inline
def _zoh_command(S, P, W, k, mem_prev, mem, state, nom):
    """Eq. (7) at the measured (quantised) state of t_k, queued d samples ahead (at t = 0 also
    into the d slots before)."""
    n = S.n
    tj = S.tj
    for j in range(n):
        W.q[j] = W.sv_qm[j]
        W.v[j] = W.sv_vm[j]
        W.e[j] = W.d[j] - W.sv_qm[j]
        W.ed[j] = W.d[n + j] - W.sv_vm[j]
    up = W.v[tj] >= 0.0 if tj >= 0 else True
    lam = (S.lam_up if up else S.lam_down) if S.transmission else S.lam_up
    gamma, code, value = laws.law(P, k, W, up, lam, mem_prev, mem, state, nom)
    if code != LAW_OK:
        return SAMPLE_LAW_FAILED, value
    for j in range(n):
        W.w[j] = W.ed[j]
        W.sigma[j] = _sgn(W.ed[j]) if S.switching else 0.0
        if S.switching and S.use_tanh:
            W.sigma[j] = math.tanh(W.ed[j] / S.eps)
    laws.commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom)
    _clip(S, W.u)
    base = k // S.hold
    first = 0 if k == 0 else S.delay
    for i in range(first, S.delay + 1):
        slot = (base + i) % SLOTS
        for j in range(n):
            W.sv_u[slot, j] = W.u[j]
            W.sv_w[slot, j] = W.w[j]
            W.sv_sig[slot, j] = W.sigma[j]
    return SAMPLE_OK, 0.0


@jit_inline
def sample(S, P, W, k, table, mem_prev, mem, state, nom):
    """The controller's work at the sample t_k (k a multiple of S.hold): measure, compute the
    command(s) of the law (:data:`SERVO_LAWS`), and put the command of *this* sample into
    W.u_hold, W.w_hold, W.sig_hold. Returns (code, value) as :func:`_implicit_command`."""
    n = S.n
    _measure(S, W, k)
    if k == 0:
        for j in range(n):
            W.sv_dh[j] = 0.0
            W.sv_ds[j] = 0.0
            W.sv_est1[j] = 0.0
    _save(S, W)
    code = SAMPLE_OK
    value = 0.0
    if S.servo_implicit and S.observer > 0.0:
        _observe(S, W, k, nom)
    if S.servo_implicit:
        first = 0 if k == 0 else S.delay
        for jj in range(first, S.delay + 1):
            if k + jj * S.hold >= S.n_steps:
                break
            code, value = _implicit_command(S, P, W, k, jj, table, mem_prev, mem, state, nom)
            if code != SAMPLE_OK:
                break
    else:
        code, value = _zoh_command(S, P, W, k, mem_prev, mem, state, nom)
    _restore(S, W)
    if code != SAMPLE_OK:
        return code, value
    slot = (k // S.hold) % SLOTS
    for j in range(n):
        W.u_hold[j] = W.sv_u[slot, j]
        W.w_hold[j] = W.sv_w[slot, j]
        W.sig_hold[j] = W.sv_sig[slot, j]
    return SAMPLE_OK, 0.0


__all__ = ["MAX_DELAY", "SERVO_LAWS", "apply_gains", "bandwidth_gains", "bandwidth_of",
           "encoder_steps", "end_trial", "needs", "q_filter", "q_pole", "sample",
           "settings_fields", "settings_fields_dtype", "work_fields_dtype"]
