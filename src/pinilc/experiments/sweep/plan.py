"""The plan of a sweep: grid arguments parsed, seeds checked, every point's scenario built.

:func:`parse_grid_arg` reads one ``--grid`` argument, :func:`plan_sweep` expands a grid and the
seeds into :class:`SweepPoint` s (each scenario built, and so validated, before anything runs)
with their :func:`point_id`, and the size, memory and run-time checks of
:mod:`pinilc.sim.budget` run on the plan before it is expanded or run.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from pinilc.errors import InvalidParameterError, ResourceLimitError, ScenarioError
from pinilc.sim import budget
from pinilc.sim.scenario import SCENARIO_KEYS, SEED_MAX, Scenario, parse_override

#: Significant digits kept by the ``start:stop:count`` ranges of :func:`parse_grid_arg`
#: (so 0.1:0.25:7 gives 0.15, not 0.15000000000000002).
RANGE_DIGITS = 12


# --------------------------------------------------------------------------- grid parsing
def parse_grid_arg(text: str) -> tuple[str, list]:
    """Parse one ``--grid`` argument into ``(key, values)``.

    Three forms (values are TOML scalars; bare words are strings):

    * ``friction=0.10:0.25:7`` -- ``start:stop:count``, ``count`` values evenly spaced from
      ``start`` to ``stop`` inclusive (``numpy.linspace``), rounded to :data:`RANGE_DIGITS`
      significant digits; for an integer key every value must be an integer;
    * ``thread_angle=5,10,15,20`` or ``coordinate=direct,nut_position`` -- a list;
    * ``friction=0.19`` -- a single value.

    A vector key takes a TOML array of arrays, ``kp=[[5,5,5],[10,10,10]]`` (a single array,
    ``kp=[5,5,5]``, is one value); a scalar key may also take a TOML array, ``seed=[1,2]``.
    A key may carry its table, ``screw.friction=...``.

    Parameters
    ----------
    text : str
        ``"key=values"``.

    Returns
    -------
    tuple
        ``(key, values)``, every value checked against the key's allowed values (checks that
        involve other keys, such as ``dt`` dividing ``duration``, are done by :func:`run_sweep`).

    Raises
    ------
    ScenarioError
        Naming the grid argument, for an unknown key (with a "did you mean" suggestion), a
        malformed range or a value the key does not allow.
    """
    where = f"grid {text!r}"
    try:
        key, parsed = parse_override(text)  # checks the key (and its table)
    except ScenarioError as e:
        raise ScenarioError(e.name, e.value, e.allowed, where) from e
    spec = SCENARIO_KEYS[key]
    raw = text.split("=", 1)[1].strip()
    if spec.kind in ("vector", "joints", "list", "names"):
        if not (isinstance(parsed, list) and parsed):
            what = f"{spec.length}-vectors" if spec.kind == "vector" else "vectors"
            raise ScenarioError(key, raw, f"a list of {what} as a TOML array of "
                                "arrays, e.g. [[5, 5, 5], [10, 10, 10]], or one vector "
                                "[5, 5, 5]", where)
        values = parsed if all(isinstance(v, list) for v in parsed) else [parsed]
    elif isinstance(parsed, list):
        values = parsed
    elif isinstance(raw, str) and _is_range(raw) and spec.kind in ("float", "int",
                                                                   "optional_float"):
        values = _parse_range(key, raw, spec.kind, where)
    elif "," in raw:
        values = [_parse_scalar(key, item.strip(), where) for item in raw.split(",")]
    else:
        values = [parsed]
    return key, _check_values(key, values, where)


def _is_range(raw: str) -> bool:
    return raw.count(":") == 2 and "," not in raw and not raw.startswith(("'", '"'))


def _parse_scalar(key: str, item: str, where: str):
    if not item:
        raise ScenarioError(key, item, "a comma-separated list without empty items", where)
    return parse_override(f"{key}={item}")[1]


def _parse_range(key: str, raw: str, kind: str, where: str) -> list:
    parts = [p.strip() for p in raw.split(":")]
    try:
        start, stop = float(parts[0]), float(parts[1])
        count = int(parts[2])
    except ValueError as e:
        raise ScenarioError(key, raw, "start:stop:count with numbers start, stop and an "
                            "integer count >= 1, e.g. 0.10:0.25:7", where) from e
    if count < 1 or not (math.isfinite(start) and math.isfinite(stop)):
        raise ScenarioError(key, raw, "start:stop:count with finite start, stop and an "
                            "integer count >= 1", where)
    if count == 1 and start != stop:
        raise ScenarioError(key, raw, "count >= 2 when start != stop (count 1 needs "
                            "start == stop)", where)
    budget.check_sweep_size(where, count)  # before the values are built
    grid = np.linspace(start, stop, count)
    if kind == "int":
        out = [int(round(x)) for x in grid]
        if any(abs(x - round(x)) > 1e-9 for x in grid):
            raise ScenarioError(key, raw, "a range whose values are all integers (the key is "
                                f"an integer; got {grid.tolist()})", where)
        return out
    return [float(f"{x:.{RANGE_DIGITS}g}") for x in grid]


def _check_values(key: str, values: Sequence, where: str) -> list:
    """Each value checked by the key's spec, normalised; duplicates rejected."""
    spec = SCENARIO_KEYS[key]
    if key == "seed":
        raise ScenarioError("seed", list(values), "not a grid key: give the seeds with `seeds` "
                            "(an int n for 0..n-1, or a list of seeds)", where)
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence) or not values:
        raise ScenarioError(key, values, "a non-empty list of values", where)
    budget.check_sweep_size(where, len(values))
    out, seen = [], set()
    for v in values:
        try:
            norm = spec.check(v)
        except ScenarioError as e:
            raise ScenarioError(e.name, e.value, e.allowed, where) from e
        if norm in seen:
            raise ScenarioError(key, _short(values), f"distinct values ({v!r} is listed twice)",
                                where)
        seen.add(norm)
        out.append(norm)
    return [list(v) if isinstance(v, tuple) else v for v in out]


def _short(values) -> list:
    """A list for messages: the first 20 values."""
    values = list(values)
    return values if len(values) <= 20 else values[:20] + ["..."]


def _check_seeds(seeds) -> list[int]:
    if isinstance(seeds, (bool, np.bool_)):
        raise InvalidParameterError("seeds", seeds, "an int n >= 1 (seeds 0..n-1) or a list "
                                    "of distinct integers >= 0")
    if isinstance(seeds, (int, np.integer)):
        if seeds < 1:
            raise InvalidParameterError("seeds", seeds, "an int n >= 1 (seeds 0..n-1) or a "
                                        "list of distinct integers >= 0")
        budget.check_sweep_size(f"seeds = {int(seeds)}", int(seeds))  # before the list
        return list(range(int(seeds)))
    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, Sequence) or not seeds:
        raise InvalidParameterError("seeds", seeds, "an int n >= 1 (seeds 0..n-1) or a "
                                    "non-empty list of distinct integers >= 0")
    budget.check_sweep_size("seeds", len(seeds))
    out, seen = [], set()
    for s in seeds:
        if isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)) or s < 0:
            raise InvalidParameterError("seeds", _short(seeds), f"integers >= 0 ({s!r} is not)")
        if s > SEED_MAX:
            raise InvalidParameterError("seeds", _short(seeds), f"integers <= {SEED_MAX} = 2^63 "
                                        f"- 1, the largest seed ({s!r} is not)")
        if int(s) in seen:
            raise InvalidParameterError("seeds", _short(seeds), f"distinct seeds ({s!r} is "
                                        "listed twice)")
        seen.add(int(s))
        out.append(int(s))
    return out


# --------------------------------------------------------------------------- the plan
def point_id(scenario: Scenario) -> str:
    """A stable 16-hex-digit id of a scenario: SHA-256 of its sorted-key JSON dict.

    The same scenario (seed included) gives the same id in every process and on every machine,
    so a rerun recognises finished points by their file name.
    """
    return _dict_id(scenario.to_dict())


def _dict_id(d: dict) -> str:
    """The first 16 hex digits of the SHA-256 of ``d`` as sorted-key compact JSON."""
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep: grid values, seed, scenario and id.

    Attributes
    ----------
    index : int
        Position in the plan (grid order, seeds innermost).
    values : dict
        ``{swept key: value}`` (vectors as lists).
    seed : int
        The scenario's seed.
    scenario : Scenario
        The full scenario of the point.
    point_id : str
        :func:`point_id` of ``scenario``.
    """

    index: int
    values: dict
    seed: int
    scenario: Scenario
    point_id: str


def plan_sweep(base: Scenario, grid: Mapping[str, Sequence], seeds) -> list[SweepPoint]:
    """Every point of ``grid`` x ``seeds``, with its scenario built (and so validated).

    The order is that of :func:`itertools.product` over the grid keys in their given order,
    the seeds innermost.

    Parameters
    ----------
    base : Scenario
        The scenario every point starts from.
    grid : mapping
        ``{key: [values]}``; ``{}`` sweeps the seeds only.
    seeds : int or list of int
        ``n`` for seeds 0..n-1, or the seeds.

    Raises
    ------
    ScenarioError
        For an unknown key, a bad value, or a combination the scenario rejects (naming the
        point), before any point runs.
    """
    if not isinstance(base, Scenario):
        raise InvalidParameterError("base", type(base).__name__, "a pinilc Scenario")
    if not isinstance(grid, Mapping):
        raise InvalidParameterError("grid", grid, "a mapping {scenario key: [values]}")
    seed_list = _check_seeds(seeds)
    keys = list(grid)
    checked = {}
    for key in keys:
        if key not in SCENARIO_KEYS:
            base.replace(**{key: grid[key]})  # raises the scenario's unknown-key error
        checked[key] = _check_values(key, grid[key], f"grid {key}")
    size = math.prod(len(v) for v in checked.values()) * len(seed_list)
    budget.check_sweep_size("sweep (" + " x ".join([f"{len(checked[k])} {k}" for k in keys]
                                                   + [f"{len(seed_list)} seeds"]) + ")", size)
    points = []
    combos = itertools.product(*(checked[k] for k in keys)) if keys else [()]
    for combo in combos:
        values = dict(zip(keys, combo, strict=True))
        for seed in seed_list:
            where = ("grid point " + ", ".join(f"{k}={v!r}" for k, v in values.items())
                     + f", seed={seed}")
            try:
                sc = base.replace(**values, seed=seed)
            except ScenarioError as e:
                raise ScenarioError(e.name, e.value, e.allowed, where) from e
            points.append(SweepPoint(len(points), values, seed, sc, point_id(sc)))
    return points




def _check_budget(points: list[SweepPoint], parallel: int, allow_long: bool) -> None:
    """Memory (``parallel`` points at once) and run time of the sweep, before it runs: one
    estimate per grid combination (the seeds do not change it)."""
    seen: dict = {}
    total = 0.0
    for p in points:
        key = json.dumps(p.values, sort_keys=True)
        if key not in seen:
            where = ("sweep point " + ", ".join(f"{k}={v!r}" for k, v in p.values.items())
                     if p.values else "sweep point")
            seen[key] = budget.check(p.scenario, allow_long=True, parallel=min(parallel,
                                                                                len(points)),
                                     what=where)
        total += seen[key].seconds
    wall = total / max(1, parallel)
    tlimit, how = budget.time_limit()
    if not allow_long and wall > tlimit:
        raise ResourceLimitError(
            f"sweep of {len(points)} points", "run time",
            f"at least {budget.duration_text(wall)} on {parallel} worker(s)",
            f"{budget.duration_text(tlimit)} ({how})",
            "sweep fewer points or cheaper scenarios, use more workers, or start it on purpose "
            "(--yes on the command line, allow_long=True in Python)")



__all__ = ["RANGE_DIGITS", "SweepPoint", "parse_grid_arg", "plan_sweep", "point_id"]
