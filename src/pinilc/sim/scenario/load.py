"""Scenario files by path or by name: the shipped ``pinilc/data/*.toml`` and :func:`load_scenario`.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from pinilc.errors import ScenarioError
from pinilc.sim.scenario.keys import _suggest
from pinilc.sim.scenario.model import Scenario
from pinilc.sim.scenario.robot import resolve_paths
from pinilc.sim.scenario.rules import check_law_tables
from pinilc.sim.scenario.toml import context as _prefix
from pinilc.sim.scenario.toml import flatten, parse_override, toml_module

#: Names accepted by :func:`load_scenario` for the scenarios shipped in ``pinilc/data``.
SHIPPED_SCENARIOS = ("paper",)


def shipped_scenario_path(name: str):
    """The :class:`importlib.resources` path of a scenario shipped in ``pinilc/data``."""
    if name not in SHIPPED_SCENARIOS:
        raise ScenarioError("name", name, "one of the shipped scenarios "
                            + ", ".join(map(repr, SHIPPED_SCENARIOS)) + _suggest(name,
                                                                                  SHIPPED_SCENARIOS))
    return resources.files("pinilc").joinpath("data", f"{name}.toml")


def load_scenario(path_or_name, overrides=()) -> Scenario:
    """Load a scenario file, or a shipped scenario by name, with ``key=value`` overrides.

    Parameters
    ----------
    path_or_name : str, os.PathLike or Scenario
        A name of :data:`SHIPPED_SCENARIOS` (``"paper"``) always means the shipped file (write
        ``./paper`` for a local file of that name); anything else is a path to a TOML file. A
        :class:`Scenario` is taken as it is.
    overrides : iterable of str
        Applied as :meth:`Scenario.with_overrides` does (a relative path in an override is
        taken from the working directory, one in the file from the file's folder). A file that
        is invalid on its own but valid with the overrides (``--set`` repairing a bad key)
        loads; otherwise the file's own error is raised.
    """
    overrides = [overrides] if isinstance(overrides, str) else list(overrides)
    if isinstance(path_or_name, Scenario):
        return path_or_name.with_overrides(overrides) if overrides else path_or_name
    if isinstance(path_or_name, str) and path_or_name in SHIPPED_SCENARIOS:
        text = shipped_scenario_path(path_or_name).read_text(encoding="utf-8")
        source, folder = f"pinilc/data/{path_or_name}.toml", None  # it names no files
    else:
        p = Path(path_or_name)
        if not p.is_file():
            raise ScenarioError("scenario", str(path_or_name),
                                "a path to an existing TOML file or a shipped name: "
                                + ", ".join(map(repr, SHIPPED_SCENARIOS))
                                + _suggest(str(path_or_name), SHIPPED_SCENARIOS))
        try:
            text = p.read_bytes().decode("utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise ScenarioError("path", str(p), f"a readable UTF-8 TOML file ({e})") from e
        source, folder = str(p), p.parent
    try:
        scenario = Scenario.from_toml_string(text, source=source, folder=folder)
    except ScenarioError as own:
        if not overrides:
            raise
        try:  # the overrides may repair the file: merge them before validating
            data = toml_module().loads(text)
            origin: dict = {}
            with _prefix(source):
                flat = flatten(data, origin)
                if folder is not None:
                    flat = resolve_paths(flat, folder)
            for item in overrides:
                law_table: dict = {}
                with _prefix(f"override {item!r}"):
                    key, value = parse_override(item, law_table)
                flat[key] = value
                origin.pop(key, None)  # the last setting of a key decides its table
                origin.update(law_table)
            with _prefix(f"{source} with the overrides"):
                scenario = Scenario(**flat)
                check_law_tables(scenario, origin)
                return scenario
        except (ScenarioError, toml_module().TOMLDecodeError):
            raise own from None
    return scenario.with_overrides(overrides) if overrides else scenario


__all__ = ["SHIPPED_SCENARIOS", "load_scenario", "shipped_scenario_path"]
