"""Scenario text: TOML tables flattened to keys, ``key=value`` overrides, values written as TOML,
and the markdown table of every key.

A TOML file may group keys in the tables of :data:`TABLES` purely for readability;
:func:`flatten` turns it into flat ``{key: value}``, and a key in the wrong table, or given twice,
is an error. A law's own keys are in its table ``[controller.<law>]`` (:data:`LAW_TABLES`); such
a key written in ``[controller]`` (the form before the law tables) is read with a
:class:`DeprecationWarning` naming its table. Nothing here builds a
:class:`~pinilc.sim.scenario.model.Scenario`: the constructor validates the values.
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Mapping

from pinilc.errors import PinilcError, ScenarioError
from pinilc.sim.scenario.keys import KeySpec, _num, _suggest
from pinilc.sim.scenario.tables import LAW_TABLES, SCENARIO_KEYS, TABLE_CLASSES

try:  # Python >= 3.11
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    try:
        import tomli as _toml
    except ModuleNotFoundError:
        _toml = None

#: The optional tables of a scenario file, in the order :meth:`Scenario.to_toml` writes them.
TABLES = tuple(TABLE_CLASSES)

_NONE_WORDS = ("none", "null")


def toml_module():
    """:mod:`tomllib` (or ``tomli`` on Python 3.10).

    Raises
    ------
    PinilcError
        On Python 3.10 without ``tomli``.
    """
    if _toml is None:  # pragma: no cover - Python 3.10 without tomli
        raise PinilcError("reading TOML on Python 3.10 needs the package `tomli` "
                          "(pip install tomli); Python >= 3.11 has it built in as tomllib")
    return _toml


def read_toml(text: str, source: str = "<string>") -> dict:
    """The mapping of TOML ``text``; ``source`` names it in the error.

    Raises
    ------
    ScenarioError
        For text that is not valid TOML (with a hint when a key and a table share a name).
    """
    toml = toml_module()
    try:
        return toml.loads(text)
    except toml.TOMLDecodeError as e:
        hint = ""
        for name in ("controller", "plant"):
            if f"[{name}]" in text and "overwrite" in str(e):
                hint = (f"; the key `{name}` and the table [{name}] share a name: put "
                        f"`{name} = ...` in [{SCENARIO_KEYS[name].table}] when the file has a "
                        f"[{name}] table")
                break
        raise ScenarioError("path", source, f"valid TOML ({e}){hint}") from e


class context:
    """``with context(prefix):`` re-raises a ScenarioError with ``prefix`` (a file, an override)
    in front of its message, once."""

    def __init__(self, prefix: str):
        self.prefix = prefix

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if self.prefix and exc_type is not None and issubclass(exc_type, ScenarioError) \
                and not getattr(exc, "_has_context", False):
            new = ScenarioError(exc.name, exc.value, exc.allowed, self.prefix)
            new._has_context = True
            raise new from exc
        return False


def unknown_key(key, value, table: str | None = None) -> ScenarioError:
    """The error of a key that is not a scenario key, with a "did you mean" suggestion."""
    where = f" in table [{table}]" if table else ""
    return ScenarioError(str(key), value,
                         f"a known key (`{key}`{where} is not a scenario key"
                         f"{_suggest(str(key), SCENARIO_KEYS).replace(' (', '; ').rstrip(')')}); "
                         "the keys are listed by pinilc.sim.scenario.describe_keys()")


def moved_to_law_table(key: str, table: str | None) -> bool:
    """True (with a :class:`DeprecationWarning` naming the key and its table) for a law's own
    key given in ``[controller]``: read as if it were in its ``[controller.<law>]`` table."""
    if table != "controller" or key not in SCENARIO_KEYS:
        return False
    home = SCENARIO_KEYS[key].table
    if home not in LAW_TABLES:
        return False
    warnings.warn(f"scenario key `{key}` in [controller]: it is a setting of the law "
                  f"{LAW_TABLES[home]!r} and belongs in its table [{home}] (read from "
                  f"[controller] as if written there; write it in [{home}])",
                  DeprecationWarning, stacklevel=4)
    return True


def flatten(data: Mapping, origin: dict | None = None) -> dict:
    """Flat ``{key: value}`` from a mapping of keys and tables; rejects misplaced keys.

    A table ``[controller.<law>]`` is the mapping ``{"controller": {"<law>": {...}}}`` (or the
    key ``"controller.<law>"``). ``origin``, if given, receives ``{key: table}`` of the keys
    read from a law table (:func:`pinilc.sim.scenario.rules.check_law_tables` refuses those
    of another law than the controller's).
    """
    if not isinstance(data, Mapping):
        raise ScenarioError("scenario", data, "a mapping of keys (and tables of keys)")
    flat: dict = {}
    where: dict = {}

    def put(key, value, table):
        if key not in SCENARIO_KEYS:
            raise unknown_key(key, value, table)
        spec = SCENARIO_KEYS[key]
        if table is not None and spec.table != table and not moved_to_law_table(key, table):
            raise ScenarioError(key, value, f"`{key}` in table [{spec.table}] or at top level, "
                                f"not in [{table}]")
        if key in flat:
            first = f"table [{where[key]}]" if where[key] else "top level"
            second = f"table [{table}]" if table else "top level"
            raise ScenarioError(key, value, f"each key given once (it is also set at {first}; "
                                f"here at {second})")
        flat[key] = value
        where[key] = table
        if origin is not None and table in LAW_TABLES:
            origin[key] = table

    def put_table(table, value):
        for sub, v in value.items():
            if isinstance(v, Mapping):
                nested = f"{table}.{sub}"
                if nested in LAW_TABLES:
                    put_table(nested, v)
                    continue
                if table == "controller":
                    raise ScenarioError(f"[{nested}]", v, "a law table: one of "
                                        + (", ".join(f"[{t}]" for t in LAW_TABLES) or "none")
                                        + _suggest(nested, LAW_TABLES))
                raise ScenarioError(f"{table}.{sub}", v, "a key = value; tables do not nest "
                                    "(except the law tables [controller.<law>])")
            put(sub, v, table)

    for key, value in data.items():
        if isinstance(value, Mapping):
            # A mapping is a table ([controller] is a table, controller = "pd" a key).
            if key not in TABLES and key in SCENARIO_KEYS:
                raise ScenarioError(key, value, f"{SCENARIO_KEYS[key].allowed} (a value, not a "
                                    "table)")
            if key not in TABLES:
                raise ScenarioError(f"[{key}]", value,
                                    "one of the tables " + ", ".join(f"[{t}]" for t in TABLES)
                                    + _suggest(key, TABLES))
            put_table(key, value)
        else:
            put(key, value, None)
    return flat


def parse_override(text: str, origin: dict | None = None) -> tuple[str, object]:
    """Split ``"key=value"`` and parse the value as TOML (bare strings allowed).

    ``origin``, if given, receives ``{key: table}`` for a key written with its law table
    (``controller.<law>.key=value``), as :func:`flatten` gives for a file's law table (so that
    :func:`pinilc.sim.scenario.rules.check_law_tables` refuses both alike).

    Returns
    -------
    tuple
        ``(key, value)``; ``value`` is not validated yet (the constructor does that), except that
        the key must exist.
    """
    if not isinstance(text, str) or "=" not in text:
        raise ScenarioError("override", text,
                            "a string 'key=value', e.g. 'friction=0.19' or 'kp=[5, 5, 5]'")
    key, raw = (part.strip() for part in text.split("=", 1))
    if "." in key:
        table, key = key.rsplit(".", 1)
        if key in SCENARIO_KEYS and SCENARIO_KEYS[key].table != table \
                and not moved_to_law_table(key, table):
            raise ScenarioError(f"{table}.{key}", raw,
                                f"key `{key}` in table [{SCENARIO_KEYS[key].table}] "
                                f"(write {SCENARIO_KEYS[key].table}.{key} or just {key})")
        if origin is not None and table in LAW_TABLES and key in SCENARIO_KEYS:
            origin[key] = table
    if key not in SCENARIO_KEYS:
        raise unknown_key(key, raw)
    if not raw:
        raise ScenarioError(key, raw, "a value after '=': " + SCENARIO_KEYS[key].allowed)
    if SCENARIO_KEYS[key].kind in ("optional_float", "optional_int", "names") and \
            raw.lower() in _NONE_WORDS:
        return key, None
    toml = toml_module()
    try:
        parsed = toml.loads(f"v = {raw}")
    except toml.TOMLDecodeError:
        return key, raw
    if list(parsed) != ["v"]:
        return key, raw
    return key, parsed["v"]


def toml_value(value) -> str:
    """A Python value (str, int, float, bool, list/tuple of them) as TOML text."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        x = float(value)
        if not math.isfinite(x):
            return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
        return repr(x)
    if isinstance(value, str):
        out = []
        for ch in value:
            if ch in '"\\':
                out.append("\\" + ch)
            elif ord(ch) < 0x20 or ord(ch) == 0x7F:
                out.append(f"\\u{ord(ch):04x}")
            else:
                out.append(ch)
        return '"' + "".join(out) + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"toml_value: cannot write {value!r} ({type(value).__name__})")


def _default_text(spec: KeySpec) -> str:
    if spec.default is None:
        return "none"
    if spec.kind in ("vector", "joints", "list"):
        return "[" + ", ".join(_num(x) for x in spec.default) + "]"
    if spec.kind == "float":
        return _num(spec.default) if abs(spec.default) >= 1e-3 else repr(spec.default)
    return toml_value(spec.default)


def describe_keys() -> str:
    """Markdown table of every scenario key: table, type, default, allowed, unit, meaning."""
    rows = ["| key | table | type | default | allowed | unit | meaning |",
            "|---|---|---|---|---|---|---|"]
    for spec in SCENARIO_KEYS.values():
        allowed = spec.range_text + (f"; {spec.note}" if spec.note else "")
        if spec.kind == "optional_float":
            allowed += ", or none"
        cells = [f"`{spec.name}`", spec.table, spec.type_text, f"`{_default_text(spec)}`",
                 allowed, spec.unit, spec.doc]
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows) + "\n"


__all__ = ["TABLES", "context", "describe_keys", "flatten", "moved_to_law_table",
           "parse_override", "read_toml", "toml_module", "toml_value", "unknown_key"]
