"""Controllers: the paper's adaptive ILC (eq. (7), with its robust variants and psi from the
closed form or the regressor), a full-dynamics regressor ILC, a P-type ILC, and the baselines
the paper's introduction names.

``CONTROLLERS`` maps the scenario's ``controller`` names to classes -- the one registry: the
law dispatch (:mod:`pinilc.control.laws`), the scenario's choices, the engines' cache key and
the memory estimate are derived from it. :func:`make_controller` builds one from a scenario
and the nominal model it may use.
"""

from __future__ import annotations

from pinilc.control.adaptive_ilc import ADAPTATIONS, PSI_FORMS, AdaptiveILC
from pinilc.control.arimoto_ilc import ArimotoILC
from pinilc.control.base import Controller
from pinilc.control.computed_torque import ComputedTorque
from pinilc.control.p_ilc import PILC
from pinilc.control.pd import PD
from pinilc.control.pd_plus import PDPlus
from pinilc.control.regressor_ilc import RegressorILC
from pinilc.control.regressor_psi_ilc import RegressorPsiILC
from pinilc.control.robust_adaptive_ilc import RobustAdaptiveILC
from pinilc.errors import InvalidParameterError

#: the registry: ``controller`` name -> class (a law's ``P.kind`` is its index here)
CONTROLLERS = {cls.name: cls for cls in (AdaptiveILC, PD, PDPlus, ComputedTorque, ArimotoILC,
                                         RegressorILC, RegressorPsiILC, PILC)}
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
    return cls.from_scenario(scenario, model)


__all__ = ["ADAPTATIONS", "CONTROLLERS", "PSI_FORMS", "Controller", "AdaptiveILC", "ArimotoILC",
           "ComputedTorque", "PD", "PDPlus", "PILC", "RegressorILC", "RegressorPsiILC",
           "RobustAdaptiveILC", "make_controller"]
