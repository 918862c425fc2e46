"""Controllers: the paper's adaptive ILC (eq. (7), with its robust variants and psi from the
closed form or the regressor), a full-dynamics regressor ILC, a P-type ILC, and the baselines
the paper's introduction names.

``CONTROLLERS`` maps the scenario's ``controller`` names to classes -- the one registry: the
law dispatch (:mod:`pinilc.control.laws`), the law record (:func:`~pinilc.control.base.
law_params_dtype`), the scenario's choices and law tables, the engines' cache key and the
memory estimate are derived from it. It holds the built-in laws (:data:`BUILT_IN`), then the
laws other packages register under the entry-point group ``pinilc.laws`` (:data:`ENTRY_POINT_
GROUP`: ``name = "package.module:Class"``, a :class:`Controller` subclass whose :attr:`~pinilc.
control.base.Controller.name` is the entry point's name), in the order of their names.
:func:`make_controller` builds one from a scenario and the nominal model it may use.
"""

from __future__ import annotations

import importlib.metadata
import keyword

from pinilc.control.adaptive_ilc import ADAPTATIONS, PSI_FORMS, AdaptiveILC
from pinilc.control.arimoto_ilc import ArimotoILC
from pinilc.control.base import REGISTRY, Controller, law_params_dtype
from pinilc.control.computed_torque import ComputedTorque
from pinilc.control.p_ilc import PILC
from pinilc.control.pd import PD
from pinilc.control.pd_plus import PDPlus
from pinilc.control.regressor_ilc import RegressorILC
from pinilc.control.regressor_psi_ilc import RegressorPsiILC
from pinilc.control.robust_adaptive_ilc import RobustAdaptiveILC
from pinilc.errors import InvalidParameterError
from pinilc.records import WIDTH

#: the laws pinilc ships, in the registry's order (their kinds 0, 1, ...)
BUILT_IN = (AdaptiveILC, PD, PDPlus, ComputedTorque, ArimotoILC, RegressorILC, RegressorPsiILC,
            PILC)
#: the entry-point group of the laws of other packages
ENTRY_POINT_GROUP = "pinilc.laws"


def _entry_point_laws(points) -> list:
    """``(entry point, class)`` of each entry point (duplicates of one name and target once),
    loaded; a target that does not load or is not a :class:`Controller` is refused."""
    out, seen = [], set()
    for ep in sorted(points, key=lambda e: (e.name, e.value)):
        if (ep.name, ep.value) in seen:
            continue
        seen.add((ep.name, ep.value))
        what = f"entry point {ep.name!r} of group {ENTRY_POINT_GROUP!r}"
        try:
            cls = ep.load()
        except Exception as e:  # any failure of a foreign module's import
            raise InvalidParameterError(what, ep.value, "a 'module:Class' that loads "
                                        f"({type(e).__name__}: {e})") from e
        if not (isinstance(cls, type) and issubclass(cls, Controller)):
            raise InvalidParameterError(what, ep.value, "a subclass of pinilc.control.Controller")
        if cls.name != ep.name:
            raise InvalidParameterError(what, ep.value, f"a class whose name is the entry "
                                        f"point's, {ep.name!r} (the class's is {cls.name!r})")
        out.append((ep, cls))
    return out


def build_registry(built_in=BUILT_IN, points=None) -> dict:
    """The registry ``{name: class}``: the ``built_in`` classes, then those of the entry points
    ``points`` (default: the installed ones of :data:`ENTRY_POINT_GROUP`); each class's
    ``kind`` is set to its index.

    Raises
    ------
    InvalidParameterError
        For an entry point that does not load, is not a :class:`Controller` subclass, names a
        class of another name, or a name already registered (or not an identifier).
    ModelError
        If two laws declare one law-record field differently (:func:`~pinilc.control.base.
        record_layout`).
    """
    if points is None:
        points = importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
    registry = {cls.name: cls for cls in built_in}
    for ep, cls in _entry_point_laws(points):
        what = f"entry point {ep.name!r} of group {ENTRY_POINT_GROUP!r}"
        if not cls.name.isidentifier() or keyword.iskeyword(cls.name):
            raise InvalidParameterError(what, cls.name, "a law name that is a Python identifier")
        if cls.name in registry:
            raise InvalidParameterError(what, ep.value, f"a law name not registered yet "
                                        f"({cls.name!r} is {registry[cls.name].__module__}."
                                        f"{registry[cls.name].__qualname__})")
        registry[cls.name] = cls
    for kind, cls in enumerate(registry.values()):
        cls.kind = kind  # the law's index in pinilc.control.laws.LAWS (the registry's order)
    law_params_dtype(WIDTH, registry)  # refuses two declarations of one field that differ
    return registry


#: the registry: ``controller`` name -> class (a law's ``P.kind`` is its index here)
CONTROLLERS = REGISTRY
CONTROLLERS.update(build_registry())


def make_controller(scenario, model) -> Controller:
    """The controller named by ``scenario.controller`` with the scenario's gains.

    ``model`` is the nominal :class:`~pinilc.model.plant.Plant` for model-based laws.
    """
    cls = CONTROLLERS.get(scenario.controller)
    if cls is None:
        raise InvalidParameterError("controller", scenario.controller,
                                    "one of " + ", ".join(CONTROLLERS))
    return cls.from_scenario(scenario, model)


__all__ = ["ADAPTATIONS", "BUILT_IN", "CONTROLLERS", "ENTRY_POINT_GROUP", "PSI_FORMS",
           "build_registry", "Controller", "AdaptiveILC", "ArimotoILC",
           "ComputedTorque", "PD", "PDPlus", "PILC", "RegressorILC", "RegressorPsiILC",
           "RobustAdaptiveILC", "make_controller"]
