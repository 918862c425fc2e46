"""Robust variants of the paper's adaptive ILC update, eq. (7): projection, leakage, dead zone.

Eq. (7) updates theta_i(t) = theta_{i-1}(t) + Gamma phi^T e'_i(t) with nothing that bounds it:
its fifth component (the gain of sgn(e')) grows by gamma_5 |e'|_1 >= 0 at every t of every
trial, and with a disturbance that changes from trial to trial the other components drift
(the classical parameter drift of adaptive control; Ioannou & Sun, *Robust Adaptive Control*,
1996, ch. 8). The three standard modifications, selected by the scenario key ``adaptation``:

``projection``
    theta is kept in the box Theta = {|theta_j| <= b_j} (``theta_bound``). The law is
    evaluated with P(theta_{i-1}(t)) (P the projection onto Theta) and the memory carried to
    the next trial is P(theta_i(t)):

        tau_i     = Kp e + Kd e' + phi (P(theta_{i-1}) + Gamma phi^T e')
        theta_i   = P(P(theta_{i-1}) + Gamma phi^T e')                  (stored)

    Why this form: the implicit step (:mod:`pinilc.sim.simulate`) needs the command affine in the
    end-of-step velocity error w plus sign terms with s >= 0 and a symmetric K. Projecting
    inside the command, u = phi P(theta_{i-1} + Gamma phi^T w), would make u piecewise affine
    in w across the box boundary, which the exact sign-inclusion solver does not handle. The
    current-trial term phi Gamma phi^T e' acts as extra damping (psi Gamma psi^T) and a
    sliding gain gamma_5 |e'|_1 within the trial; what must stay bounded is what is *learnt*
    -- the memory passed from trial to trial -- and that is projected. Since theta_5 >= 0
    always, its box is effectively [0, b_5], so s = P(theta_{i-1})_5 >= 0.
``leakage``
    Forgetting factor gamma_l in [0, 1) (``leakage``):

        theta_i = (1 - gamma_l) theta_{i-1} + Gamma phi^T e'

    (sigma-modification in the iteration domain). The command uses (1 - gamma_l) theta_{i-1}
    in place of theta_{i-1}; the form stays affine-plus-sign with s = (1 - gamma_l) theta_5 >=
    0. gamma_l = 0 is eq. (7) exactly (bit for bit; tested).
``deadzone``
    No learning while the measured velocity error is inside the dead zone, i.e. every
    |e'_j(t_k)| < delta_j (``deadzone``, per joint, in the coordinate's units): then
    theta_i(t_k) = theta_{i-1}(t_k) and the command is Kp e + Kd e' + phi theta_{i-1}
    (no current-trial term). Outside the zone the step is eq. (7). The zone is decided on the
    error measured at the start of the step, e'(t_k), not on the implicit step's end-of-step
    error w: the switch is then fixed for the step and the law stays affine in w (a per-joint
    gate inside the implicit step would make K asymmetric and the l1 coupling of the sign term
    weighted, outside the solver's form). A zone on the whole vector, as in the classical
    dead zone on |e| (Peterson & Narendra 1982), keeps joints from learning on each other's
    account. delta = 0 is eq. (7) exactly.

Everything else (psi of the joint-1 coordinate, theta_1 = 0, Gamma, the current-iteration
reading of eq. (7)) is :class:`~pinilc.control.adaptive_ilc.AdaptiveILC`'s. The update itself is
the one law of :mod:`pinilc.control.adaptive_ilc` (``P.variant``); this module holds the
settings and their validation.
"""

from __future__ import annotations

import numpy as np

from pinilc.control import adaptive_ilc
from pinilc.control.adaptive_ilc import AdaptiveILC
from pinilc.errors import InvalidParameterError
from pinilc.validation import as_vector

#: the variants this module implements (the scenario's ``adaptation`` minus "plain")
VARIANTS = ("projection", "leakage", "deadzone")
_CODES = {"projection": adaptive_ilc.PROJECTION, "leakage": adaptive_ilc.LEAKAGE,
          "deadzone": adaptive_ilc.DEADZONE}


class RobustAdaptiveILC(AdaptiveILC):
    """Eq. (7) with a projection, leakage or dead-zone modification of the theta update.

    Parameters
    ----------
    kp, kd : sequence of 3 floats
        Kp, Kd diagonals (the paper: 10).
    gamma : sequence of 5 floats
        Gamma diagonal (the paper: 15), each >= 0.
    model : pinilc.model.plant.Plant
        Nominal model (only psi13 = G1 / M is used).
    variant : {"projection", "leakage", "deadzone"}
        The modification (module docstring).
    theta_bound : float or sequence of 5 floats, optional
        Box half-widths b_j > 0 of ``projection`` [units of theta_j].
    leakage : float, optional
        Forgetting factor gamma_l in [0, 1) of ``leakage`` [-].
    deadzone : float or sequence of 3 floats, optional
        Widths delta_j >= 0 of ``deadzone`` [joint-1 coordinate units/s, rad/s, rad/s].
    """

    name = "adaptive_ilc"  # the same controller (and theta) as eq. (7), with another update

    def __init__(self, kp, kd, gamma, model, variant: str, theta_bound=100.0,
                 leakage: float = 0.0, deadzone=0.0):
        super().__init__(kp, kd, gamma, model)
        if variant not in VARIANTS:
            raise InvalidParameterError("adaptation", variant, "one of " + ", ".join(VARIANTS),
                                        "RobustAdaptiveILC")
        self.variant_name = variant
        self.variant = _CODES[variant]
        b = np.broadcast_to(np.asarray(theta_bound, dtype=float), (5,)).copy()
        b = as_vector("theta_bound", b, 5)
        if np.any(~(b > 0)):
            raise InvalidParameterError("theta_bound", b.tolist(), "five numbers > 0")
        self.theta_bound = b
        lk = float(leakage)
        if not 0.0 <= lk < 1.0:
            raise InvalidParameterError("leakage", leakage, "a number in [0, 1)")
        self.leakage = lk
        dz = np.broadcast_to(np.asarray(deadzone, dtype=float), (3,)).copy()
        dz = as_vector("deadzone", dz, 3)
        if np.any(~(dz >= 0)):
            raise InvalidParameterError("deadzone", dz.tolist(), "three numbers >= 0")
        self.deadzone = [float(x) for x in dz]

    @classmethod
    def from_scenario(cls, scenario, model):
        """Eq. (7) with the scenario's gains and its ``adaptation`` update."""
        return cls(scenario.per_joint("kp", 3), scenario.per_joint("kd", 3),
                   scenario.per_entry("gamma", 5, "the diagonal of Gamma"), model,
                   scenario.adaptation, theta_bound=scenario.per_entry("theta_bound", 5),
                   leakage=scenario.leakage, deadzone=scenario.per_joint("deadzone", 3))

    @property
    def steps_inside(self) -> int:
        """Steps of the current (or last) trial spent inside the dead zone."""
        return int(self.state[0])

    def begin_trial(self, iteration):
        super().begin_trial(iteration)
        self.state[0] = 0.0

    def _fill(self, fields, plant):
        super()._fill(fields, plant)
        fields.update(bound=self.theta_bound, leak=self.leakage, dz=self.deadzone)
