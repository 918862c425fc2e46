"""The learned feedforward: the torque the nominal model lacks, learnt from trial to trial.

Eq. (7) learns theta(t) along the rows of psi(t); what those rows do not span (a joint whose row
of C q'_d + G is near zero, friction and damping the model lacks) it cannot learn, and under the
sampled implicit law (``servo_law = "implicit"``) a wrong model leaves an error that learning
never removes: the law predicts the velocity error of the next sample with its nominal model and
its sign term holds that *prediction* at zero, so the learning update, which is driven by the
predicted error, stops while the real velocity error per sample stays T M^-1 tau_r (tau_r the
torque the model lacks: (M - M^) q'' + b - b^). Summed over a trial this is a position error
proportional to T, the floor ``docs/studies.md`` measures against the control rate.

The learned feedforward removes it, whatever the law: on the controller's sample grid it
measures, after each sample, the torque the nominal model lacked over it,

    r_i(t_j) = u_i(t_j) - b^(t_j) - M^(t_j) (v(t_j+1) - v(t_j)) / T

(u the command applied over the sample, M^ and b^ = C^ q' + G^ the nominal model at the
measured state t_j, in the coordinate's command units: :func:`pinilc.sim.kernel.servo.sample`), and
adds its learned estimate f to the command of every later trial::

    u_i(t_j) = law_i(t_j) + f_i(t_j),     f_{i+1} = Q[(1 - g) f_i + g r_i]

with g = ``feedforward_gain`` and Q the zero-phase first-order low pass (``feedforward_cutoff``,
forward and backward over the sample rows, unit DC gain). The implicit law's prediction and the
disturbance observer take the command *without* f, since f is the torque the model lacks, not a
command that accelerates the nominal model: with f equal to what the model lacks, the plant
answers the law's command as the nominal model does, and every law performs as it does on its
nominal plant. It is an ILC that identifies the model's error along the repeated motion (in the
sense of Bristow, Tharayil & Alleyne, IEEE CSM 2006: a learning operator L = the nominal
inverse dynamics applied to the measured motion, with a Q-filter), and it needs no gain tuning
against the feedback law, because r does not depend on f for a given motion.

Convergence. Write R(q) for the torque the model lacks along a motion q(t) and q(f) for the
motion the closed loop makes when the feedforward is f; q(f) answers the remaining error
R - f through the nominal closed loop's sensitivity S_cl (the map from a torque to the motion it
causes, under the law on its nominal plant). The update is f_{i+1} = Q[(1 - g) f_i + g R(q(f_i))]
and contracts where

    |1 - g| + g || Q (dR/dq) S_cl || < 1,

dR/dq = (M - M^) s^2 + d(b - b^)/dq. Under the implicit law S_cl is small (the sign term
corrects a velocity error within a sample), so the second term is small and the condition is
g < 2; under a PD-like loop (``"zoh"``, S_cl = (M^ s^2 + Kd s + Kp)^-1 with the joint's nominal
m_jj) the term tends to ||(M - M^) M^-1|| at high frequency, so for mass errors up to +-30 %
(||Delta|| <= 0.3) it holds for every g <= 1 below the Q-filter's cut-off. With the default
g = 0.5, f is a geometric average of the trials' r (weights 1/2, 1/4, ...; the update test
checks the arithmetic), which matters because one trial's r carries the noise of a second
difference of the measured positions over T (with an encoder of step dq, about dq / T^2); the
default cut-off, 20 Hz, keeps Q's band far below a 1 kHz control rate.

Where it lives: the residual r is measured in :func:`pinilc.sim.kernel.servo.sample` (the sampled
controller, which has the nominal model's M^, b^ at every sample), f is added to the command
there (:func:`add`) and taken out of the prediction (:func:`remove`); :class:`LearnedFeedforward`
owns the settings and the update between trials (NumPy). The memory holds 2 n columns after the
law's own: f (n) and r (n), on the sample rows of the time grid (a row indexed by the time its
command is applied, so a control delay needs no lead).
"""

from __future__ import annotations

import math

import numpy as np

from pinilc.jit import jit_inline
from pinilc.settings import NONNEG, key

#: the learned feedforward's forms (scenario key ``learned_feedforward``): "auto" is "model" for
#: a sampled controller (a ``control_rate``) on a robot from a URDF, "off" on the paper's arm
#: (which keeps the paper's law) and under continuous control
FEEDFORWARD_FORMS = ("auto", "off", "model")

#: the learned feedforward's settings, shared by every law (the scenario's [controller])
FEEDFORWARD_SETTINGS = {
    "learned_feedforward": key(
        "auto", "str", "a learned feedforward beside the law: the torque the nominal model "
        "lacked over each sample, r = u - b^ - M^ (v_(j+1) - v_j) / T, learnt from trial to "
        "trial, f_(i+1) = Q[(1 - g) f_i + g r_i], added to the command and kept out of the "
        "servo law's prediction (pinilc.control.feedforward); 'model' = on, 'off' = none, "
        "'auto' = on for a sampled controller on a robot from a URDF, off on the paper's arm "
        "(the paper's law) and under continuous control", note="'model' needs control_rate",
        choices=FEEDFORWARD_FORMS),
    "feedforward_gain": key(
        0.5, "float", "learning gain g of the learned feedforward", low=0.0, high=2.0,
        low_open=True, high_open=True),
    "feedforward_cutoff": key(
        20.0, "float", "cut-off of the learned feedforward's zero-phase Q-filter (first "
        "order, forward-backward, unit DC gain); 0 = no filter", unit="Hz", **NONNEG),
}


def form_of(scenario) -> str:
    """The scenario's learned feedforward, "model" or "off" ("auto" resolved)."""
    form = scenario.learned_feedforward
    if form == "auto":
        on = scenario.control_rate is not None and not scenario.paper_robot
        return "model" if on else "off"
    return form


@jit_inline
def value(S, mem_prev, r, j):
    """f_j(t_r), 0 when the learned feedforward is off (``S.ff_col`` < 0)."""
    c0 = S.ff_col
    if c0 < 0:
        return 0.0
    return mem_prev[r, c0 + j]


@jit_inline
def add(S, X, r, mem_prev):
    """X.u += f(t_r): the command the law committed plus the learned feedforward of the row it
    is applied at (nothing when off)."""
    c0 = S.ff_col
    if c0 < 0:
        return
    for j in range(S.n):
        X.u[j] += mem_prev[r, c0 + j]


@jit_inline
def remove(S, X, r, mem_prev):
    """X.cmdx -= f(t_r): a queued command as the servo law's prediction of its nominal model
    takes it, without the learned feedforward (nothing when off)."""
    c0 = S.ff_col
    if c0 < 0:
        return
    for j in range(S.n):
        X.cmdx[j] -= mem_prev[r, c0 + j]


def q_pole(cutoff: float, period: float) -> float:
    """The pole exp(-2 pi f_Q T) of the first-order Q-filter (0: no filter)."""
    if cutoff <= 0.0:
        return 0.0
    return math.exp(-2.0 * math.pi * cutoff * period)


def zero_phase(x: np.ndarray, pole: float) -> np.ndarray:
    """The first-order low pass of the rows of ``x`` run forward then backward (zero phase,
    unit DC gain, started at the end values); ``pole`` = 0 returns a copy."""
    y = np.array(x, dtype=float, copy=True)
    if pole == 0.0 or y.shape[0] < 2:
        return y
    b = 1.0 - pole
    acc = y[0].copy()
    for r in range(y.shape[0]):
        acc = b * y[r] + pole * acc
        y[r] = acc
    acc = y[-1].copy()
    for r in range(y.shape[0] - 1, -1, -1):
        acc = b * y[r] + pole * acc
        y[r] = acc
    return y


class LearnedFeedforward:
    """The learned feedforward of one run: its settings, its memory columns, the update between
    trials.

    Parameters
    ----------
    form : str
        One of :data:`FEEDFORWARD_FORMS` (``"off"``: nothing is learnt, no memory).
    n : int
        Joints.
    column : int
        The first memory column of f (the law's own memory width).
    stride, n_rows : int
        The sample rows 0, stride, 2 stride, ... < n_rows of the memory (stride = the hold).
    period : float
        The sample period T [s].
    gain : float
        g of the update, in (0, 2).
    cutoff : float
        The Q-filter's cut-off f_Q [Hz] (0: no filter).
    """

    def __init__(self, form, n, column, stride, n_rows, period, gain, cutoff):
        self.form = form
        self.n = int(n)
        self.column = int(column)
        self.stride = max(1, int(stride))
        self.n_rows = int(n_rows)
        self.period = float(period)
        self.gain = float(gain)
        self.cutoff = float(cutoff)
        self.pole = q_pole(self.cutoff, self.period)

    @property
    def on(self) -> bool:
        """Whether anything is learnt."""
        return self.form != "off"

    @property
    def columns(self) -> int:
        """The memory columns it adds after the law's: f and r (0 when off)."""
        return 2 * self.n if self.on else 0

    @property
    def settings_column(self) -> int:
        """``ff_col`` of the settings record: the first column of f, -1 when off."""
        return self.column if self.on else -1

    @classmethod
    def from_scenario(cls, scenario, ctrl, n: int, n_steps: int, hold: int, h: float):
        """The scenario's learned feedforward beside controller ``ctrl`` (its memory columns
        follow the law's), for trials of ``n_steps`` steps of ``h`` sampled every ``hold``."""
        stride = max(1, int(hold))
        return cls(form_of(scenario), n, ctrl.memory_width, stride, n_steps,
                   stride * h, scenario.feedforward_gain, scenario.feedforward_cutoff)

    def rows(self) -> np.ndarray:
        """The memory rows of the samples."""
        return np.arange(0, self.n_rows, self.stride)

    def update(self, mem_prev: np.ndarray, mem: np.ndarray) -> None:
        """After a trial: f_{i+1} = Q[(1 - g) f_i + g r_i] into ``mem``'s f columns (f_i is in
        ``mem_prev``, r_i in ``mem``, which is the next trial's ``mem_prev``). The last sample's
        r, which no later sample measured, is the one before it."""
        if not self.on:
            return
        n, c = self.n, self.column
        rows = self.rows()
        f = mem_prev[rows, c:c + n]
        r = mem[rows, c + n:c + 2 * n].copy()
        if rows.size > 1:
            r[-1] = r[-2]
        mem[rows, c:c + n] = zero_phase((1.0 - self.gain) * f + self.gain * r, self.pole)

    def skip(self, mem_prev: np.ndarray, mem: np.ndarray, rows: np.ndarray) -> None:
        """Rows no sample reached: their r is the f they had, so the update keeps it."""
        if not self.on:
            return
        n, c = self.n, self.column
        mem[rows, c + n:c + 2 * n] = mem_prev[rows, c:c + n]

    def learned(self, mem: np.ndarray) -> np.ndarray:
        """f on the sample rows of ``mem`` (samples x n)."""
        c = self.column
        return mem[self.rows(), c:c + self.n].copy()


__all__ = ["FEEDFORWARD_FORMS", "FEEDFORWARD_SETTINGS", "LearnedFeedforward", "add", "form_of",
           "q_pole", "remove",
           "value", "zero_phase"]
