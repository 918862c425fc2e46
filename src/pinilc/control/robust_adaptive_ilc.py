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

The updates are written once, in the one law of :mod:`pinilc.control.adaptive_ilc`
(``P.variant``, for either psi provider), and validated once there (:class:`AdaptiveILC`); this
module holds their explanation, the variant names and :class:`RobustAdaptiveILC`, eq. (7) with
the closed-form psi and a robust update required.
"""

from __future__ import annotations

from pinilc.control.adaptive_ilc import ADAPTATIONS, AdaptiveILC
from pinilc.errors import InvalidParameterError

#: the variants this module describes (the scenario's ``adaptation`` minus "plain")
VARIANTS = ADAPTATIONS[1:]


class RobustAdaptiveILC(AdaptiveILC):
    """Eq. (7) with a projection, leakage or dead-zone modification of the theta update.

    Parameters
    ----------
    kp, kd, gamma, model
        As in :class:`~pinilc.control.adaptive_ilc.AdaptiveILC`.
    variant : {"projection", "leakage", "deadzone"}
        The modification (module docstring).
    theta_bound, leakage, deadzone, psi, base
        As in :class:`~pinilc.control.adaptive_ilc.AdaptiveILC`.
    """

    name = "adaptive_ilc"  # the same controller (and theta) as eq. (7), with another update

    def __init__(self, kp, kd, gamma, model, variant: str, theta_bound=100.0,
                 leakage: float = 0.0, deadzone=0.0, psi: str | None = None, base=None):
        if variant not in VARIANTS:
            raise InvalidParameterError("adaptation", variant, "one of " + ", ".join(VARIANTS),
                                        "RobustAdaptiveILC")
        super().__init__(kp, kd, gamma, model, variant, theta_bound=theta_bound,
                         leakage=leakage, deadzone=deadzone, psi=psi, base=base)

    @property
    def variant_name(self) -> str:
        """The update's name (the scenario's ``adaptation``)."""
        return self.adaptation


__all__ = ["RobustAdaptiveILC", "VARIANTS"]
