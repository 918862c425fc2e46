"""The metadata of a setting (:class:`KeySpec`) and the checks of a single value.

A setting (a scenario key) is declared once, where its concept lives: as a field of a table
class in :mod:`pinilc.sim.scenario.tables`, or by a law or a shared piece of the laws in
:mod:`pinilc.control` (a law's own settings in :attr:`pinilc.control.base.Controller.settings`):
``friction: float = key(0.15, "float", "sliding friction ...", low=0.0)``. :func:`key` stores
a :class:`KeySpec` in the field's metadata; :data:`pinilc.sim.scenario.SCENARIO_KEYS` collects
them, with the field's name, table and default filled in. A spec checks one value on its own
(:meth:`KeySpec.check`: type, bounds, choices); rules between keys live in
:mod:`pinilc.sim.scenario.rules` and :mod:`pinilc.sim.scenario.robot`. This module imports
nothing of :mod:`pinilc.sim`, so the laws can declare their settings with it.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from pinilc.errors import ScenarioError

#: The most joints a per-joint key may list.
MAX_JOINTS = 64


@dataclass(frozen=True)
class KeySpec:
    """Metadata of one scenario key: used for validation and for the documentation.

    Attributes
    ----------
    name : str
        The flat key (the field's name).
    table : str
        The TOML table it may be grouped in (the table class that declares the field).
    kind : {"str", "int", "float", "vector", "joints", "optional_float", "optional_int", "names"}
        Value type. An int is accepted where a float is expected; bools are never numbers.
        ``"joints"``: one number per joint, or one number for all (the paper's defaults, the
        same number for each of its 3 joints, apply to any robot), resolved against the robot
        by :meth:`Scenario.per_joint`. ``"names"``: a list
        of strings, or none.
    default : object
        Default value (that of the :class:`Scenario` field).
    unit : str
        SI unit, "" if dimensionless or not a quantity.
    doc : str
        Meaning, with the paper's section or equation.
    choices : tuple of str
        Allowed values of a string key (empty: any non-empty string).
    length : int
        Length of a vector key.
    low, high : float or None
        Bounds of a number (None: unbounded).
    low_open, high_open : bool
        True for a strict bound (``> low``), False for an inclusive one (``>= low``).
    note : str
        Constraints involving other keys (shown in the docs and in errors).
    broadcast : bool
        For a vector key: a single number is accepted and repeated ``length`` times.
    none_means : str
        For an optional key: what the value none (unset) means (docs and errors).
    role : {"controller", "plant", "run"}
        What the key changes (:data:`ROLES`): ``"controller"`` = what the controller computes
        (its law and settings, its nominal model, the desired motion), ``"plant"`` = only the
        simulated plant, ``"run"`` = only how an experiment is run and stored. Filled in by
        :func:`specs_of` from :func:`role_of` unless the declaration gives one.
    """

    name: str
    table: str
    kind: str
    unit: str
    doc: str
    choices: tuple = ()
    length: int = 0
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    note: str = ""
    default: object = None
    broadcast: bool = False
    none_means: str = "use eq. (4)"
    role: str = ""

    @property
    def type_text(self) -> str:
        """Short type name for the docs: str, int, float, "3 floats", "float or none"."""
        if self.kind == "vector":
            return f"{self.length} floats" + (" or 1" if self.broadcast else "")
        if self.kind == "joints":
            return "floats (per joint) or 1"
        if self.kind == "list":
            return "floats or 1"
        if self.kind == "optional_float":
            return "float or none"
        if self.kind == "optional_int":
            return "int or none"
        if self.kind == "names":
            return "list of str or none"
        return self.kind

    @property
    def range_text(self) -> str:
        """The allowed values, without the type: "> 0", "1..100000", "one of 'a', 'b'"."""
        if self.kind == "str":
            return ("one of " + ", ".join(repr(c) for c in self.choices) if self.choices
                    else "non-empty")
        if self.kind == "int" and self.low is not None and self.high is not None:
            return f"{_num(self.low)}..{_num(self.high)}"
        if self.low is not None and self.high is not None:
            lb = "(" if self.low_open else "["
            hb = ")" if self.high_open else "]"
            return f"{lb}{_num(self.low)}, {_num(self.high)}{hb}"
        if self.low is not None:
            return f"{'>' if self.low_open else '>='} {_num(self.low)}"
        return "any"

    @property
    def allowed(self) -> str:
        """A sentence saying what is allowed, used in error messages."""
        unit = f" [{self.unit}]" if self.unit else ""
        rng = self.range_text
        if self.kind == "str":
            text = (rng if self.choices else "a non-empty string")
        elif self.kind == "int":
            text = f"an integer in {rng}" if ".." in rng else f"an integer {rng}"
        elif self.kind == "vector":
            text = f"a list of {self.length} numbers, each {rng}{unit}"
            if self.broadcast:
                text += " (or one number for all)"
            unit = ""
        elif self.kind in ("joints", "list"):
            per = "per joint" if self.kind == "joints" else "per entry"
            text = f"one number {per} (or one for all), each {rng}{unit}"
            unit = ""
        elif self.kind == "optional_int":
            text = f"an integer {rng}, or none ({self.none_means})"
        elif self.kind == "names":
            text = f"a list of names, or none ({self.none_means})"
        elif self.kind == "optional_float":
            text = f"a number {rng}{unit}, or none ({self.none_means})"
            unit = ""
        else:
            text = f"a number in {rng}" if rng[0] in "([" else f"a finite number {rng}"
        text += unit
        if self.note:
            text += f"; {self.note}"
        return text

    def check(self, value):
        """Return ``value`` normalised (float, int, str, tuple of floats or None), or raise.

        Raises
        ------
        ScenarioError
            Naming the key, the value and :attr:`allowed`.
        """
        if self.kind == "str":
            if not isinstance(value, str) or not value:
                raise self.error(value)
            value = str(value)
            if self.choices and value not in self.choices:
                raise self.error(value, _suggest(value, self.choices))
            return value
        if self.kind == "optional_int" and value is None:
            return None
        if self.kind in ("int", "optional_int"):
            if not _is_int(value):
                hint = (" (write an integer without a decimal point)"
                        if _is_number(value) else "")
                raise self.error(value, hint)
            value = int(value)
            self._check_bounds(value, value)
            return value
        if self.kind == "names":
            if value is None:
                return None
            if isinstance(value, str) or not isinstance(value, (list, tuple)) or not all(
                    isinstance(x, str) and x for x in value):
                raise self.error(_show(value))
            return tuple(value)
        if self.kind in ("joints", "list"):
            if _is_number(value):
                value = [value]
            least = 1 if self.kind == "joints" else 0
            return self._floats(value, lambda count: least <= count <= MAX_JOINTS)
        if self.kind == "vector":
            if self.broadcast and _is_number(value):
                value = [value] * self.length
            return self._floats(value, lambda count: count == self.length)
        if self.kind == "optional_float" and value is None:
            return None
        # float or optional_float
        if not _is_number(value) or not math.isfinite(float(value)):
            raise self.error(value)
        out = float(value)
        self._check_bounds(out, value)
        return out

    def _floats(self, value, count_ok) -> tuple[float, ...]:
        """The entries of a 1-D array, list or tuple as finite floats within the bounds, their
        count accepted by ``count_ok``; else the key's error showing ``value``."""
        if isinstance(value, np.ndarray):
            items = value.tolist() if value.ndim == 1 else None
        elif isinstance(value, (list, tuple)):
            items = list(value)
        else:
            items = None
        if items is None or not count_ok(len(items)) or not all(
                _is_number(x) and math.isfinite(float(x)) for x in items):
            raise self.error(_show(value))
        out = tuple(float(x) for x in items)
        for x in out:
            self._check_bounds(x, _show(value))
        return out

    def _check_bounds(self, x, shown) -> None:
        if self.low is not None and (x < self.low or (self.low_open and x == self.low)):
            raise self.error(shown)
        if self.high is not None and (x > self.high or (self.high_open and x == self.high)):
            raise self.error(shown)

    def error(self, value, hint: str = "") -> ScenarioError:
        """A :class:`ScenarioError` for this key (``hint`` is appended to the allowed text)."""
        return ScenarioError(self.name, value, self.allowed + hint)


def _num(x) -> str:
    return str(int(x)) if float(x).is_integer() else repr(float(x))


def _is_number(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


def _is_int(x) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, (bool, np.bool_))


def _show(value):
    """A vector value as a plain list for messages."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    return value


def _suggest(word: str, candidates: Iterable[str]) -> str:
    """" (did you mean 'x'?)" for the closest candidate, or ""."""
    cands = list(candidates)
    lowered = {c.lower(): c for c in cands}
    match = difflib.get_close_matches(str(word).lower(), list(lowered), n=1, cutoff=0.6)
    return f" (did you mean {lowered[match[0]]!r}?)" if match else ""


def key(default, kind: str, doc: str, *, unit: str = "", **options):
    """A scenario key's dataclass field: ``default`` plus its :class:`KeySpec` as metadata.

    Parameters
    ----------
    default : object
        The default value (immutable: a tuple for a vector).
    kind : str
        :attr:`KeySpec.kind`.
    doc : str
        :attr:`KeySpec.doc`: the meaning, with the paper's section or equation.
    unit : str
        SI unit, "" if dimensionless.
    **options
        The other :class:`KeySpec` attributes (``choices``, ``low``, ``high``, ``note``, ...).
    """
    spec = KeySpec("", "", kind, unit, doc, **options)
    return dataclasses.field(default=default, metadata={"spec": spec})


#: What a key changes (:attr:`KeySpec.role`): what the controller computes, only the simulated
#: plant, or only how an experiment is run and stored.
ROLES = ("controller", "plant", "run")
#: The keys that change only the simulated plant, besides every ``plant_*`` key (the model
#: mismatch and what only the plant has, :attr:`Scenario.plant_only
#: <pinilc.sim.scenario.Scenario.plant_only>`): the simulator running it and its settings, the
#: plant step's time discretisation, the rotor inertia the controllers do not know, and the
#: disturbance of eq. (6) with its seed.
PLANT_KEYS = frozenset({"plant", "mujoco_timestep", "mujoco_integrator", "scheme",
                        "rotor_inertia", "disturbance_amplitude", "seed"})
#: The keys that change only how an experiment is run and stored: its label, the number of
#: trials, the integration step, the output rate and the engine.
RUN_KEYS = frozenset({"name", "iterations", "dt", "output_rate", "engine"})


def role_of(name: str) -> str:
    """The role (:data:`ROLES`) of the key ``name``: ``"plant"`` for a ``plant_*`` key and
    :data:`PLANT_KEYS`, ``"run"`` for :data:`RUN_KEYS`, else ``"controller"``."""
    if name.startswith("plant_") or name in PLANT_KEYS:
        return "plant"
    return "run" if name in RUN_KEYS else "controller"


def specs_of(cls, table: str) -> dict[str, KeySpec]:
    """``{name: KeySpec}`` of the fields of the table class ``cls``, with the field's name and
    default, the ``table`` it is grouped in and its role (:func:`role_of`, unless declared)."""
    out = {}
    for f in dataclasses.fields(cls):
        spec = f.metadata["spec"]
        role = spec.role or role_of(f.name)
        if role not in ROLES:
            raise ValueError(f"key {f.name!r}: role {role!r} is not one of {ROLES}")
        out[f.name] = dataclasses.replace(spec, name=f.name, table=table, default=f.default,
                                          role=role)
    return out


#: Shorthands of the common bounds: ``>= 0`` and ``> 0``.
NONNEG = {"low": 0.0}
POS = {"low": 0.0, "low_open": True}

__all__ = ["MAX_JOINTS", "NONNEG", "PLANT_KEYS", "POS", "ROLES", "RUN_KEYS", "KeySpec",
           "key", "role_of", "specs_of"]
