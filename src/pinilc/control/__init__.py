"""Controllers: the paper's adaptive ILC (eq. (7)), its robust variants, a full-dynamics
regressor ILC, and the baselines the paper's introduction names.

``CONTROLLERS`` maps the scenario's ``controller`` names to classes; :func:`make_controller`
builds one from a scenario and the nominal model it may use.
"""

from __future__ import annotations

from pinilc.control.adaptive_ilc import AdaptiveILC
from pinilc.control.arimoto_ilc import ArimotoILC
from pinilc.control.base import Controller
from pinilc.control.computed_torque import ComputedTorque
from pinilc.control.pd import PD
from pinilc.control.pd_plus import PDPlus
from pinilc.control.regressor_ilc import RegressorILC
from pinilc.control.regressor_psi_ilc import RegressorPsiILC
from pinilc.control.robust_adaptive_ilc import VARIANTS, RobustAdaptiveILC
from pinilc.errors import InvalidParameterError

#: the scenario's ``adaptation`` choices: eq. (7) as printed, then its robust variants
ADAPTATIONS = ("plain",) + VARIANTS

#: the registry: ``controller`` name -> class (the order of pinilc.control.laws.LAWS)
CONTROLLERS = {cls.name: cls for cls in (AdaptiveILC, PD, PDPlus, ComputedTorque, ArimotoILC,
                                         RegressorILC, RegressorPsiILC)}
for _kind, _cls in enumerate(CONTROLLERS.values()):
    _cls.kind = _kind  # the law's index in pinilc.control.laws.LAWS (the registry's order)


def make_controller(scenario, model) -> Controller:
    """The controller named by ``scenario.controller`` with the scenario's gains.

    ``model`` is the nominal :class:`~pinilc.model.plant.Plant` for model-based laws.
    """
    cls = CONTROLLERS.get(scenario.controller)
    if cls is None:
        raise InvalidParameterError("controller", scenario.controller,
                                    "one of " + ", ".join(CONTROLLERS))
    if cls is AdaptiveILC and scenario.psi_form == "regressor":
        cls = RegressorPsiILC  # eq. (7) with psi from the regressor (key ``psi``; any robot)
    elif cls is AdaptiveILC and scenario.adaptation != "plain":
        cls = RobustAdaptiveILC  # eq. (7) with a robust update (key ``adaptation``)
    return cls.from_scenario(scenario, model)


__all__ = ["ADAPTATIONS", "CONTROLLERS", "Controller", "AdaptiveILC", "ArimotoILC",
           "ComputedTorque", "PD", "PDPlus", "RegressorILC", "RegressorPsiILC",
           "RobustAdaptiveILC",
           "make_controller"]
