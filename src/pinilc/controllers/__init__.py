"""Controllers: the paper's adaptive ILC (eq. (7)) and the baselines its introduction names.

``CONTROLLERS`` maps the scenario's ``controller`` names to classes; :func:`make_controller`
builds one from a scenario and the nominal model it may use.
"""

from __future__ import annotations

from ..errors import InvalidParameterError
from .adaptive_ilc import AdaptiveILC, psi_rows
from .arimoto_ilc import ArimotoILC
from .base import Controller
from .computed_torque import ComputedTorque
from .pd import PD
from .pd_plus import PDPlus

CONTROLLERS = {
    "adaptive_ilc": AdaptiveILC,
    "pd": PD,
    "pd_plus": PDPlus,
    "computed_torque": ComputedTorque,
    "arimoto_ilc": ArimotoILC,
}


def make_controller(scenario, model) -> Controller:
    """The controller named by ``scenario.controller`` with the scenario's gains.

    ``model`` is the nominal :class:`~pinilc.plant.Plant` for model-based laws.
    """
    name = scenario.controller
    if name == "adaptive_ilc":
        return AdaptiveILC(scenario.kp, scenario.kd, scenario.gamma, model)
    if name == "pd":
        return PD(scenario.kp, scenario.kd)
    if name == "pd_plus":
        return PDPlus(scenario.kp, scenario.kd, model)
    if name == "computed_torque":
        return ComputedTorque(scenario.kp, scenario.kd, model)
    if name == "arimoto_ilc":
        return ArimotoILC(scenario.kp, scenario.kd, scenario.ilc_learning_gain,
                          scenario.ilc_position_gain)
    raise InvalidParameterError("controller", name, "one of " + ", ".join(CONTROLLERS))


__all__ = ["CONTROLLERS", "Controller", "AdaptiveILC", "ArimotoILC", "ComputedTorque", "PD",
           "PDPlus", "make_controller", "psi_rows"]
