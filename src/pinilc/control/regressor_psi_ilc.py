"""Eq. (7) for any robot, as its own registry entry: psi from the joint-torque regressor.

:class:`RegressorPsiILC` is :class:`~pinilc.control.adaptive_ilc.AdaptiveILC` with the
``regressor`` psi provider (psi = Y_cb, the regressor of C(q, q') q'_d + G(q) on the base
parameters; the law, its robust updates and their validation are that module's). It is the
controller ``adaptive_ilc`` becomes with ``psi = "regressor"`` (the default on a robot other
than the paper's), and the registry name ``adaptive_ilc_regressor``.
"""

from __future__ import annotations

from pinilc.control.adaptive_ilc import AdaptiveILC


class RegressorPsiILC(AdaptiveILC):
    """Eq. (7) with psi from the regressor of C(q, q') q'_d + G(q).

    Parameters
    ----------
    kp, kd, gamma, model, adaptation, theta_bound, leakage, deadzone, base, friction_columns,
    friction_width
        As in :class:`~pinilc.control.adaptive_ilc.AdaptiveILC` (p + 1 entries of gamma and
        theta_bound, p the number of base parameters; n dead-zone widths).
    """

    name = "adaptive_ilc_regressor"
    psi_fixed = "regressor"
    law_module = "pinilc.control.adaptive_ilc"  # the one eq. (7)

    def __init__(self, kp, kd, gamma, model, adaptation: str = "plain", theta_bound=100.0,
                 leakage: float = 0.0, deadzone=0.0, base=None, psi: str = "regressor",
                 friction_columns: str = "none", friction_width: float = 0.01):
        if psi != "regressor":
            from pinilc.errors import InvalidParameterError

            raise InvalidParameterError("psi", psi, "'regressor' (controller "
                                        "'adaptive_ilc_regressor' is eq. (7) with the "
                                        "regressor psi)")
        super().__init__(kp, kd, gamma, model, adaptation, theta_bound=theta_bound,
                         leakage=leakage, deadzone=deadzone, psi="regressor", base=base,
                         friction_columns=friction_columns, friction_width=friction_width)


__all__ = ["RegressorPsiILC"]
