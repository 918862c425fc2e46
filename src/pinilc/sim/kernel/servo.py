"""Servo-rate control: the sampled-data laws beyond the zero-order hold of eq. (7).

With ``control_rate`` f_c the controller runs every m = 1 / (f_c dt) plant steps, period
T = m dt, and its command is held in between (:mod:`pinilc.sim.kernel.step`). ``servo_law`` picks
what it computes at a sample t_k:

``"zoh"`` (default)
    eq. (7) (or any law) evaluated at the measured e(t_k), e'(t_k) (explicitly: sgn(e'(t_k)),
    the memory updated with e'(t_k)), delayed and quantised as the settings say.

The controller works in a record of its own (:mod:`pinilc.sim.kernel.work`): :func:`measure` writes
the measured state into it, the engine evaluates the nominal model's terms there, and
:func:`sample` computes the command. It never writes the plant's state; the simulator's
sampled regime (:mod:`pinilc.sim.engines.kernel`) and the run-time controller
(:class:`pinilc.sim.runtime.controller.ServoController`) call the same compiled ``control_sample``.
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
    solved exactly by the same solvers (:mod:`pinilc.sim.kernel.inclusion`). Its linear part is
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

from pinilc.control import feedforward, laws
from pinilc.control.base import NEED_BIAS, NEED_MASS
from pinilc.jit import jit, jit_inline
from pinilc.sim.kernel.implicit import (
    clip,
    gain,
    law_lam,
    mass_in_coordinate,
    nominal_directional,
    nominal_explicit_step,
    sign_of,
)
from pinilc.sim.kernel.step import OK, clear_failure, errors, nominal_coordinates
from pinilc.sim.kernel.work import MAX_DELAY, SLOTS

#: the sampled-data laws (scenario key ``servo_law``)
SERVO_LAWS = ("zoh", "implicit")


# --------------------------------------------------------------------------- settings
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
    """The sampled controller's settings (the settings record's ``servo``,
    :func:`pinilc.sim.kernel.work.servo_dtype`) for a scenario."""
    rate = scenario.control_rate
    hold = max(1, int(round(1.0 / (rate * h)))) if rate is not None else 0
    implicit = rate is not None and scenario.servo_law == "implicit"
    quant = encoder_steps(scenario, plant, n) if rate is not None else np.zeros(n)
    delay = int(scenario.control_delay) if rate is not None else 0
    return dict(servo=dict(implicit=bool(implicit), delay=delay, quant=quant,
                           hc=float(hold * h), observer=float(scenario.disturbance_observer),
                           obs_order=int(scenario.observer_order)))


def needs(scenario) -> int:
    """What the implicit servo law and the learned feedforward need from the nominal model (M
    and the bias), else 0."""
    if scenario.control_rate is not None and (scenario.servo_law == "implicit"
                                              or feedforward.form_of(scenario) != "off"):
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
    from pinilc.sim.trajectories.motion import PaperTrajectory, trajectory_of

    tr = PaperTrajectory() if scenario is None else trajectory_of(scenario, nominal)
    q0 = tr.position(np.array([0.0]))[0]
    v0 = tr.velocity(np.array([0.0]))[0]
    lam = nominal.lam(float(v0[nominal.tj])) if nominal.tj >= 0 else None
    return np.diag(nominal.mass_matrix(q0, lam=lam)).copy()


def apply_gains(ctrl, scenario, nominal) -> None:
    """Set the controller's Kp, Kd from the bandwidth keys (nothing if they are 0)."""
    g = bandwidth_gains(scenario, nominal)
    if g is not None and ctrl.pd_gains:
        ctrl.kp, ctrl.kd = g


def end_trial(setup, ctrl) -> None:
    """Between trials: the Q-filter on the law's memory of the trial that ran (sample rows),
    then the learned feedforward's update (:class:`pinilc.control.feedforward.
    LearnedFeedforward`; nothing when it is off)."""
    if setup.q_pole > 0.0 and ctrl.memory_width:
        stride = max(1, int(setup.settings.hold))
        mem = ctrl.mem if ctrl.mem.shape[1] == ctrl.memory_width else \
            ctrl.mem[:, :ctrl.memory_width]
        q_filter(mem, stride, int(setup.n_steps), float(setup.q_pole))
    setup.feedforward.update(ctrl.mem_prev, ctrl.mem)


# --------------------------------------------------------------------------- numba
@jit_inline
def start(S, X):
    """Reset the controller's record X for a trial (the queue is filled by the first sample)."""
    for j in range(S.n):
        X.law.w_prev[j] = 0.0
        X.law.sys.hint[j] = 0
        X.sv_dh[j] = 0.0
        X.sv_ds[j] = 0.0
        X.sv_est1[j] = 0.0
        for r in range(4):
            X.metrics[r, j] = 0.0
    for j in range(3):
        X.sv_hist[j] = 0
    X.law.flags[0] = 0
    clear_failure(X.law)


@jit_inline
def measure(S, X, k, table, q, v):
    """The controller's view of the sample at step k: the measured position (quantised to the
    encoder's step) and velocity (the backward difference of the quantised positions over T;
    the given one at t = 0 or without quantisation) into its law record's q, v (and X.sv_qm,
    X.sv_vm), the desired motion X.law.d = q_d(t_k), the errors X.law.e, X.law.ed, their metrics
    over the samples (X.metrics, as :func:`pinilc.sim.kernel.step.begin` keeps the plant's) and
    the nut coordinates the nominal model is evaluated at."""
    n = S.n
    for j in range(3 * n):
        X.law.d[j] = table[k, j]
    for j in range(n):
        dq = S.servo.quant[j]
        if dq > 0.0:
            qm = math.floor(q[j] / dq + 0.5) * dq
            if k == 0:
                X.sv_vm[j] = v[j]
            else:
                X.sv_vm[j] = (qm - X.sv_qm[j]) / S.servo.hc
            X.sv_qm[j] = qm
        else:
            X.sv_qm[j] = q[j]
            X.sv_vm[j] = v[j]
        X.law.q[j] = X.sv_qm[j]
        X.law.v[j] = X.sv_vm[j]
    errors(S, X)
    nominal_coordinates(S, X)


@jit_inline
def _in_command_units(S, X, nom, up):
    """X.law.My, X.sv_b: the nominal M (plus the rotor's J_y) and bias in the coordinate's
    command units, for the screw's direction ``up``."""
    tj = S.tj
    g = gain(S, up) if tj >= 0 else 1.0
    mass_in_coordinate(S, X.law, nom.M, S.nominal.scale, g)
    for j in range(S.n):
        X.sv_b[j] = nom.b[j] / g if j == tj else nom.b[j]


@jit
def _dist(S, X, j, i):
    """The disturbance estimate of joint j over the i-th sample from now (0: [t_k, t_k+1]):
    d^, plus (i + 1) slopes with observer_order 1 (d^ is of the last sample)."""
    return X.sv_dh[j] + (i + 1.0) * X.sv_ds[j]


@jit_inline
def _with_estimate(S, X, cmd, i):
    """X.cmdx = cmd + the disturbance estimate over the i-th sample from now."""
    for j in range(S.n):
        X.cmdx[j] = cmd[j] + _dist(S, X, j, i)


@jit_inline
def _observe(S, X, k, nom, mem_prev):
    """X.sv_dh: the disturbance estimate, the last sample's prediction error of the nominal
    model (M^, b^ of the last sample's measured state, as that sample's prediction used),
    M^ (v_k - v_{k-1}) / T - (u_{k-1} - b^), filtered d^ <- (1 - g) d^ + g estimate
    (g = S.servo.observer; d^ = 0 at t = 0; u_{k-1} without its learned feedforward, which is the
    torque the model lacks, not a disturbance); with ``observer_order`` 1 also its slope per sample
    X.sv_ds (filtered the same way; 0 unless the screw's direction was the same over the last
    two samples: a Lambda switch is a jump, not a trend). Then M^, b^ of this sample are kept
    for the next."""
    n = S.n
    tj = S.tj
    up = X.sv_vm[tj] >= 0.0 if tj >= 0 else True
    hist = X.sv_hist
    if k > 0:
        slot = (k // S.hold - 1) % SLOTS
        g = S.servo.observer
        steady = hist[2] >= 2 and hist[0] == hist[1] and hist[0] == (1 if up else 0)
        turned = hist[0] != (1 if up else 0)
        for i in range(n):
            est = (_model_error(S, X, slot, i)
                   + feedforward.value(S, mem_prev, k - S.hold, i))
            if turned and S.transmission and i == tj:
                # the screw turned over the last sample: its Lambda switched inside it, the
                # estimate is of the switch, not of a disturbance; d^ is held
                est = X.sv_dh[i]
            X.sv_dh[i] = (1.0 - g) * X.sv_dh[i] + g * est
            if S.servo.obs_order == 1:
                slope = est - X.sv_est1[i] if steady else 0.0
                X.sv_ds[i] = (1.0 - g) * X.sv_ds[i] + g * slope if steady else 0.0
            X.sv_est1[i] = est
    hist[1] = hist[0]
    hist[0] = 1 if up else 0
    hist[2] = hist[2] + 1 if k > 0 else 1
    _keep_model(S, X, nom, up)


@jit_inline
def _model_error(S, X, slot, i):
    """Joint i's prediction error of the nominal model over the last sample, M^ (v_k -
    v_{k-1}) / T - (u_{k-1} - b^) (M^, b^ kept from the last sample, u_{k-1} the command of
    queue ``slot``): what the observer estimates, minus what the learned feedforward learns."""
    acc = 0.0
    for j in range(S.n):
        acc += X.sv_My1[i, j] * (X.sv_vm[j] - X.sv_vm1[j])
    return acc / S.servo.hc - X.sv_u[slot, i] + X.sv_b1[i]


@jit_inline
def _keep_model(S, X, nom, up):
    """M^, b^ of this sample's measured state (command units, Lambda for ``up``) and its
    velocity into X.sv_My1, X.sv_b1, X.sv_vm1, for the next sample's estimates."""
    n = S.n
    _in_command_units(S, X, nom, up)
    for i in range(n):
        X.sv_vm1[i] = X.sv_vm[i]
        X.sv_b1[i] = X.sv_b[i]
        for j in range(n):
            X.sv_My1[i, j] = X.law.My[i, j]


@jit_inline
def _learn_residual(S, X, k, nom, mem):
    """The learned feedforward's measurement (:mod:`pinilc.control.feedforward`): the torque
    the nominal model lacked over the last sample, r = u_{k-1} - b^ - M^ (v_k - v_{k-1}) / T
    (the command applied over it, learned feedforward included; M^, b^ of the last sample's
    measured state) into the memory row of that command. Over a sample in which the screw
    turned (its Lambda switched inside it) joint tj keeps the row before's value. Nothing
    when the learned feedforward is off; keeps the model for the next sample unless the
    observer does."""
    c0 = S.ff_col
    if c0 < 0:
        return
    n = S.n
    tj = S.tj
    up = X.sv_vm[tj] >= 0.0 if tj >= 0 else True
    if k > 0:
        row = k - S.hold
        slot = (k // S.hold - 1) % SLOTS
        turned = tj >= 0 and S.transmission and (X.sv_vm1[tj] >= 0.0) != up
        for i in range(n):
            r = -_model_error(S, X, slot, i)
            if turned and i == tj:
                r = mem[row - S.hold, c0 + n + i] if row > 0 else 0.0
            mem[row, c0 + n + i] = r
    if not (S.servo.implicit and S.servo.observer > 0.0):
        _keep_model(S, X, nom, up)  # (the observer keeps it otherwise)


@jit_inline
def _queue(S, X, r):
    """The solved command, w, sigma of the sample at step r into its queue slot."""
    slot = (r // S.hold) % SLOTS
    for j in range(S.n):
        X.sv_u[slot, j] = X.law.u[j]
        X.sv_w[slot, j] = X.law.w[j]
        X.sv_sig[slot, j] = X.law.sigma[j]


@jit_inline
def _implicit_command(S, P, X, k, jj, table, mem_prev, mem, state, nom):
    """The implicit law's command for the sample jj samples after t_k (row r = k + jj m), from
    the state predicted over the jj queued commands (the nominal model's explicit step over T
    per queued command, :func:`pinilc.sim.kernel.implicit.explicit_step`); queued. Returns a
    status."""
    n = S.n
    m = S.hold
    T = S.servo.hc
    r = k + jj * m
    rn = min(r + m, S.n_steps)
    tj = S.tj
    # the prediction: the measured state, the nominal model frozen at t_k, the queued commands
    for j in range(n):
        X.sv_qp[j] = X.sv_qm[j]
        X.sv_vp[j] = X.sv_vm[j]
    up = X.sv_vm[tj] >= 0.0 if tj >= 0 else True
    base = k // m
    for i in range(jj):
        _with_estimate(S, X, X.sv_u[(base + i) % SLOTS], i)
        feedforward.remove(S, X, k + i * m, mem_prev)
        code, force, lam_s = nominal_explicit_step(S, X, nom, T, up)
        if code != OK:
            return code
        for j in range(n):
            X.sv_qp[j] += 0.5 * T * (X.sv_vp[j] + X.law.vnew[j])
            X.sv_vp[j] = X.law.vnew[j]
        if tj >= 0:
            up = X.sv_vp[tj] >= 0.0
    lam_c = law_lam(S, up)
    # the law at the predicted state and the desired motion at t_r (and q'_d at t_r + T)
    for j in range(3 * n):
        X.law.d[j] = table[r, j]
        X.law.dn[j] = table[rn, j]
    for j in range(n):
        X.law.q[j] = X.sv_qp[j]
        X.law.v[j] = X.sv_vp[j]
        X.law.e[j] = X.law.d[j] - X.sv_qp[j]
        X.law.ed[j] = X.law.d[n + j] - X.sv_vp[j]
    gamma, code, value = laws.law(P, r, X.law, up, lam_c, mem_prev, mem, state, nom)
    if code != OK:
        X.law.fail.value = value
        return code
    # the implicit step of the nominal model over T, Lambda by the predicted direction
    _with_estimate(S, X, X.law.tau0, jj)
    code, stuck, is_up = nominal_directional(S, X, nom, up, gamma, T)
    if code != OK:
        return code
    laws.commit(P, r, X.law, gamma, up, lam_c, mem_prev, mem, state, nom)
    # the learned feedforward joins the command and not the prediction: it is the torque the
    # nominal model lacks
    feedforward.add(S, X.law, r, mem_prev)
    clip(S, X.law.u)
    _queue(S, X, r)
    return OK


@jit_inline
def _zoh_command(S, P, X, k, mem_prev, mem, state, nom):
    """Eq. (7) (any law) at the measured state of t_k, explicitly (w = e', sigma = sgn(e')),
    queued d samples ahead (at t = 0 also into the d slots before)."""
    n = S.n
    tj = S.tj
    up = X.law.v[tj] >= 0.0 if tj >= 0 else True
    lam_c = law_lam(S, up)
    gamma, code, value = laws.law(P, k, X.law, up, lam_c, mem_prev, mem, state, nom)
    if code != OK:
        X.law.fail.value = value
        return code
    for j in range(n):
        X.law.w[j] = X.law.ed[j]
        X.law.sigma[j] = sign_of(S, X.law.ed[j])
    laws.commit(P, k, X.law, gamma, up, lam_c, mem_prev, mem, state, nom)
    # the learned feedforward of the row the command is applied at (d samples on)
    r = k + S.servo.delay * S.hold
    feedforward.add(S, X.law, r if r < S.n_steps else k, mem_prev)
    clip(S, X.law.u)
    first = 0 if k == 0 else S.servo.delay
    for i in range(first, S.servo.delay + 1):
        _queue(S, X, k + i * S.hold)
    return OK


@jit_inline
def sample(S, P, X, k, table, mem_prev, mem, state, nom):
    """The controller's work at the sample t_k (k a multiple of S.hold), after :func:`measure`
    and the nominal model's terms at the measured state: the command(s) of the law
    (:data:`SERVO_LAWS`), and the command of *this* sample into X.u_hold, X.w_hold,
    X.sig_hold. Returns a status of :mod:`pinilc.status`."""
    n = S.n
    code = OK
    _learn_residual(S, X, k, nom, mem)
    if S.servo.implicit:
        if S.servo.observer > 0.0:
            _observe(S, X, k, nom, mem_prev)
        first = 0 if k == 0 else S.servo.delay
        for jj in range(first, S.servo.delay + 1):
            if k + jj * S.hold >= S.n_steps:
                break
            code = _implicit_command(S, P, X, k, jj, table, mem_prev, mem, state, nom)
            if code != OK:
                break
    else:
        code = _zoh_command(S, P, X, k, mem_prev, mem, state, nom)
    if code != OK:
        return code
    slot = (k // S.hold) % SLOTS
    for j in range(n):
        X.u_hold[j] = X.sv_u[slot, j]
        X.w_hold[j] = X.sv_w[slot, j]
        X.sig_hold[j] = X.sv_sig[slot, j]
        X.law.w_prev[j] = X.w_hold[j]
    return OK


__all__ = ["MAX_DELAY", "SERVO_LAWS", "apply_gains", "bandwidth_gains", "bandwidth_of",
           "encoder_steps", "end_trial", "measure", "needs", "q_filter", "q_pole", "sample",
           "settings_fields", "start"]
