"""What loading a saved result checks before it hands the data out: the summary's
fields and format version, the scenario read from the result's own folder (a missing robot
named as such), step and row counts, every array's ``.npy`` header before its data, and the
values (time grid, finiteness, e = q_d - q, bounds, metrics), and ``metrics.json`` and
``metrics.csv`` against the trials they summarise (their rows equal to the last bit to the
metrics in ``trials.npz``, and the statuses, run id, coordinate and units). Every refusal is one
:class:`~pinilc.errors.ResultFormatError` line.
:meth:`pinilc.sim.results.experiment.Experiment.load` calls these; the layout on disk is
:mod:`pinilc.sim.results.files`.
"""

from __future__ import annotations

import json
import math
import numbers
import re
from pathlib import Path

import numpy as np

from pinilc.errors import (
    ModelError,
    OptionalDependencyError,
    PinilcError,
    ResultFormatError,
    ScenarioError,
)
from pinilc.sim.results import files as rf

METRIC_NAMES = ("max_abs_e", "max_abs_edot", "rms_e", "rms_edot")
ARRAY_FIELDS = ("t", "q", "v", "qd", "vd", "e", "edot", "tau", "motor_torque", "nut_force", "lam",
                "theta", "edot_law", "sigma")
OPTIONAL_FIELDS = ("theta", "edot_law", "sigma")
#: finite in every trial that ran to its end (motor_torque, nut_force and lam are NaN without
#: a screw, the optional fields may hold NaN where a law has no such number)
FINITE_FIELDS = ("t", "q", "v", "qd", "vd", "e", "edot", "tau", "max_abs_e", "max_abs_edot",
                 "rms_e", "rms_edot")
#: floats per stored sample of each array of :data:`ARRAY_FIELDS` (1: shape (n,), else (n, w));
#: the shapes :meth:`Experiment.load` checks and the sizes :mod:`pinilc.sim.budget` estimates
def array_widths(n: int = 3, theta: int | None = 5) -> dict:
    """Floats per stored sample of each array for an n-joint robot (``theta``: the learning
    memory's width, None = any)."""
    w = {name: n for name in ("q", "v", "qd", "vd", "e", "edot", "tau", "edot_law", "sigma")}
    w.update(t=1, motor_torque=1, nut_force=1, lam=1, theta=theta)
    return {name: w[name] for name in ARRAY_FIELDS}


#: the paper's arm (3 joints, theta of eq. (7) with 5 entries)
ARRAY_WIDTHS = array_widths(3, 5)
#: statuses of a trial or an experiment
STATUSES = ("ok", "diverged", "failed")
#: the files of a result directory
RESULT_FILES = ("trials.npz", "metrics.csv", "metrics.json", "scenario.toml", "summary.json",
                rf.MANIFEST, rf.INPUT_ROBOT, *rf.INPUT_TRAJECTORIES)
METRICS_SCHEMA = "pinilc.metrics/1"
SUMMARY_SCHEMA = "pinilc.experiment/2"
#: the format before manifests (read when it names no file outside the result)
SUMMARY_SCHEMA_1 = "pinilc.experiment/1"
#: a trial is declared diverged when |q_j| or |q'_j| exceeds these (coordinate units), or when
#: anything becomes non-finite (the step's bounds, :mod:`pinilc.sim.trial`); a trial with
#: status "ok" stored no state outside them
Q_LIMIT = 1.0e4
V_LIMIT = 1.0e6
#: pinilc's engines (a result's ``engine``: what computed the dynamics of pinilc's controller)
ENGINE_NAMES = ("compiled", "pinocchio")
#: what may simulate a result's plant (its ``plant``): pinilc's engines, MuJoCo, Drake; a
#: run_loop plant of the user's is saved under its name as external_plant
KNOWN_PLANTS = (*ENGINE_NAMES, "mujoco", "drake")
_PLANT_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.-]{0,63}$")
#: the widest learning memory a stored theta may have (eq. (7) with p + 1 base parameters)
MAX_THETA_WIDTH = 4096
_KEY = re.compile(r"^it(\d+)_(" + "|".join(ARRAY_FIELDS + METRIC_NAMES) + r")$")


def _bad(path, problem: str) -> ResultFormatError:
    return ResultFormatError(f"{path}: {problem}")


def _summary_version(path: Path) -> int:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise ResultFormatError(f"{path} cannot be read: {e}") from e
    if not isinstance(doc, dict):
        raise _bad(path, f"holds a JSON {type(doc).__name__}, expected an object with "
                   f"schema {SUMMARY_SCHEMA!r}")
    schema = doc.get("schema")
    if schema == SUMMARY_SCHEMA:
        return 2
    if schema == SUMMARY_SCHEMA_1:
        return 1
    raise ResultFormatError(f"{path} has schema {schema!r}, expected {SUMMARY_SCHEMA!r} (or "
                            f"the older {SUMMARY_SCHEMA_1!r})")


def _read_summary(path: Path, version: int = 2) -> dict:
    summary = json.loads(path.read_text(encoding="utf-8"))
    spec = {"status": "status", "message": str, "seed": "int", "wall_time": "number",
            "iterations": "int", "trial_meta": list}
    if version == 2:
        spec.update(run_id=str, external_plant=bool)
    if not isinstance(summary, dict) or "plant" not in summary:
        spec["engine"] = str  # saved before "plant": "engine" named what simulated the plant
    else:
        spec["plant"] = str
        if "engine" not in summary:
            raise _bad(path, "lacks the key 'engine'")
    _check_keys(path, summary, spec, "")
    if summary["wall_time"] < 0:
        raise _bad(path, f"wall_time is {summary['wall_time']!r}, expected a time >= 0 [s]")
    key = "plant" if "plant" in summary else "engine"
    plant = summary[key]
    if plant not in KNOWN_PLANTS and not (summary.get("external_plant")
                                          and _PLANT_NAME.match(plant)):
        raise _bad(path, f"{key} is {plant!r}, expected one of "
                   + ", ".join(map(repr, KNOWN_PLANTS))
                   + " (or a plant's name with external_plant = true)")
    if version == 2 and summary["external_plant"] == (plant in KNOWN_PLANTS):
        raise _bad(path, f"external_plant is {summary['external_plant']} for {key} {plant!r}")
    if key == "plant":
        engine = summary["engine"]
        if engine is not None and engine not in ENGINE_NAMES:
            raise _bad(path, f"engine is {engine!r}, expected one of "
                       + ", ".join(map(repr, ENGINE_NAMES)) + " or null")
    else:
        summary["plant"] = plant
        summary["engine"] = plant if plant in ENGINE_NAMES else None
    for k, meta in enumerate(summary["trial_meta"]):
        where = f"trial_meta[{k}]"
        if not isinstance(meta, dict):
            raise _bad(path, f"{where} is {meta!r}, expected an object")
        _check_keys(path, meta, {"iteration": "int", "status": "status", "message": str,
                                 "steps": "int", "disturbance_amplitude": "number"}, where + ".")
    numbers_ = [m["iteration"] for m in summary["trial_meta"]]
    n = len(numbers_)
    if numbers_ != list(range(1, n + 1)):
        raise _bad(path, f"trial_meta lists iterations {numbers_[:10]}, expected 1..{n} in order")
    if summary["iterations"] != n:
        raise _bad(path, f"'iterations' is {summary['iterations']} but trial_meta lists {n} "
                   "trial(s)")
    return summary


def _read_scenario(d: Path, version: int):
    """The saved scenario, its files taken from the result's folder only."""
    from pinilc.sim.scenario import Scenario
    from pinilc.sim.scenario.toml import flatten, read_toml

    path = d / "scenario.toml"
    try:
        flat = flatten(read_toml(path.read_bytes().decode("utf-8"), str(path)))
    except (OSError, UnicodeDecodeError, PinilcError) as e:
        raise ResultFormatError(f"{path} is not a valid scenario: {e}") from e
    if version == 1:
        outside = rf.external_inputs(flat)
        if outside:
            raise ResultFormatError(
                f"{d} was saved in format {SUMMARY_SCHEMA_1!r}, which names files outside the "
                f"result ({', '.join(outside)}); this pinilc reads such results only in format "
                f"{SUMMARY_SCHEMA!r} (the files copied in): run the scenario again to save it")
    else:
        for key, value in flat.items():
            if key in ("robot", "trajectory") and isinstance(value, str) and \
                    rf.external_inputs({key: value}) and \
                    value not in (rf.INPUT_ROBOT, *rf.INPUT_TRAJECTORIES):
                raise _bad(path, f"{key} = {value!r} names a file outside the result (a saved "
                           f"scenario names only its copies, {rf.INPUT_ROBOT} or "
                           f"{' / '.join(rf.INPUT_TRAJECTORIES)})")
    try:
        return Scenario.from_dict(flat, context=str(path), folder=d)
    except ScenarioError as e:
        cause = e.__cause__
        while isinstance(cause, ScenarioError):  # a key error re-raised with the file's name
            cause = cause.__cause__
        if e.name == "robot" and isinstance(cause, (ModelError, OptionalDependencyError)):
            raise ModelError(str(d), f"the result's robot {e.value!r} is not installed or "
                             f"cannot be loaded here ({cause}); the result files are "
                             "fine: install the robot (or restore its URDF) to load them"
                             ) from e
        raise ResultFormatError(f"{path} is not a valid scenario: {e}") from e
    except PinilcError as e:
        raise ResultFormatError(f"{path} is not a valid scenario: {e}") from e


def _check_keys(path, doc: dict, spec: dict, prefix: str) -> None:
    for key, kind in spec.items():
        if key not in doc:
            raise _bad(path, f"lacks the key {prefix}{key!r}")
        v = doc[key]
        if kind == "int":
            ok = isinstance(v, int) and not isinstance(v, bool) and v >= 0
            text = "an integer >= 0"
        elif kind == "number":
            ok = (isinstance(v, numbers.Real) and not isinstance(v, bool)
                  and math.isfinite(float(v)))
            text = "a finite number"
        elif kind == "status":
            ok = v in STATUSES
            text = "one of " + ", ".join(map(repr, STATUSES))
        else:
            ok = isinstance(v, kind)
            text = {str: "a string", list: "a list", bool: "true or false"}[kind]
        if not ok:
            raise _bad(path, f"{prefix}{key} is {v!r}, expected {text}")


def _check_counts(path: Path, summary: dict, scenario) -> None:
    """The trials listed agree with the scenario and the experiment's status."""
    metas = summary["trial_meta"]
    n = len(metas)
    if n > scenario.iterations:
        raise _bad(path, f"lists {n} trials but scenario.toml has iterations = "
                   f"{scenario.iterations}")
    if summary["status"] == "ok" and n != scenario.iterations:
        raise _bad(path, f"status 'ok' with {n} of {scenario.iterations} trials: the result is "
                   "incomplete")
    for meta in metas[:-1]:
        if meta["status"] != "ok":
            raise _bad(path, f"trial {meta['iteration']} has status {meta['status']!r} but later "
                       "trials follow (an experiment stops at its first trial that is not ok)")
    if metas and summary["status"] == "ok" and metas[-1]["status"] != "ok":
        raise _bad(path, f"status 'ok' but trial {n} has status {metas[-1]['status']!r}")
    if metas and summary["status"] != "ok" and metas[-1]["status"] == "ok" \
            and n == scenario.iterations:
        raise _bad(path, f"status {summary['status']!r} but every trial has status 'ok'")
    want = scenario.n_steps
    # a loop around a ServoController (plant = "mujoco", run_loop) counts controller samples
    hold = _hold(scenario)
    counts = (want,) if hold == 1 else (want, want // hold)
    for meta in metas:
        steps = meta["steps"]
        if meta["status"] == "ok" and steps not in counts:
            raise _bad(path, f"trial {meta['iteration']} (status 'ok') ran {steps} steps, the "
                       f"scenario's trial has {' or '.join(map(str, counts))}")
        if steps > want:
            raise _bad(path, f"trial {meta['iteration']} ran {steps} steps, more than the "
                       f"scenario's {want}")
    _note_metrics(path.parent, summary, scenario)


#: the metric files of the results being loaded, {(folder, id(scenario)): entry}: noted by
#: _check_counts (the trials listed, the run id), read at the first trial _check_values
#: compares, dropped after the last trial (those of loads refused midway: at most
#: _METRIC_FILES_KEPT kept)
_METRIC_FILES: dict = {}
_METRIC_FILES_KEPT = 16
_METRIC_ROW_KEYS = ("iteration", "joint", *METRIC_NAMES, "status")


def _note_metrics(d: Path, summary: dict, scenario) -> None:
    """Note what ``metrics.json`` / ``metrics.csv`` of result ``d`` must list (compared with
    the trials by :func:`_check_metrics`); a result without trials: no rows, checked here."""
    key = (str(d), id(scenario))
    _METRIC_FILES.pop(key, None)
    while len(_METRIC_FILES) >= _METRIC_FILES_KEPT:
        try:
            _METRIC_FILES.pop(next(iter(_METRIC_FILES)), None)
        except (StopIteration, RuntimeError):  # emptied or changed by another load
            break
    entry = {"trials": len(summary["trial_meta"]), "run_id": summary.get("run_id"),
             "rows": None}
    _METRIC_FILES[key] = entry
    if entry["trials"] == 0:
        _metric_rows(d, entry, scenario)


def _metric_rows(d: Path, entry: dict, scenario) -> dict:
    """{file name: rows} of the metric files there, each row (iteration, joint, the metrics,
    status), their layout checked (schema, run id, coordinate and units, the keys, one row
    per trial and joint in order)."""
    if entry["rows"] is not None:
        return entry["rows"]
    nj = scenario.n_joints
    out = {}
    for name in ("metrics.json", "metrics.csv"):
        path = d / name
        if not path.is_file():
            continue
        try:
            text = path.read_text(encoding="utf-8")
            raw = _json_rows(path, text, entry, scenario) if name.endswith(".json") \
                else _csv_rows(path, text)
        except (OSError, UnicodeDecodeError, ValueError, OverflowError, RecursionError) as e:
            raise ResultFormatError(f"{path} cannot be read: {e}") from e
        rows = []
        for k, row in enumerate(raw):
            it, joint = k // nj + 1, k % nj + 1
            if row[0] != it or row[1] != joint:
                raise _bad(path, f"row {k + 1} is of iteration {row[0]!r}, joint {row[1]!r}; "
                           f"expected iteration {it}, joint {joint} (one row per trial and "
                           f"joint, {nj} joints, in order)")
            rows.append(row)
        if len(rows) != entry["trials"] * nj:
            raise _bad(path, f"holds {len(rows)} rows; the result's {entry['trials']} trial(s) "
                       f"of {nj} joints have {entry['trials'] * nj}")
        out[name] = rows
    entry["rows"] = out
    return out


def _json_rows(path: Path, text: str, entry: dict, scenario) -> list:
    from pinilc.model.plant import joint1_units

    doc = json.loads(text)
    if not isinstance(doc, dict) or doc.get("schema") != METRICS_SCHEMA:
        raise _bad(path, f"is not a metrics file of schema {METRICS_SCHEMA!r}")
    if entry["run_id"] is not None and doc.get("run_id") != entry["run_id"]:
        raise _bad(path, f"is of run {doc.get('run_id')!r}, the summary of run "
                   f"{entry['run_id']}: the files do not belong together")
    coordinate = getattr(scenario, "coordinate", "screw_angle")
    pos, vel = joint1_units(coordinate)
    units = {"joint1": {"e": pos, "edot": vel}, "joint2": {"e": "rad", "edot": "rad/s"},
             "joint3": {"e": "rad", "edot": "rad/s"}}
    for field, want in (("coordinate", coordinate), ("units", units)):
        if doc.get(field) != want:
            raise _bad(path, f"{field} is {_short(doc.get(field))}, the scenario's is "
                       f"{_short(want)}")
    rows = doc.get("rows")
    if not isinstance(rows, list):
        raise _bad(path, f"rows is {_short(rows)}, expected a list")
    out = []
    for k, row in enumerate(rows):
        if not isinstance(row, dict) or tuple(row) != _METRIC_ROW_KEYS:
            raise _bad(path, f"row {k + 1} is {_short(row)}, expected an object with the keys "
                       + ", ".join(_METRIC_ROW_KEYS))
        out.append(_row(path, k, [row[c] for c in _METRIC_ROW_KEYS]))
    return out


def _csv_rows(path: Path, text: str) -> list:
    import csv
    import io

    lines = list(csv.reader(io.StringIO(text)))
    if not lines:
        return []
    if tuple(lines[0]) != _METRIC_ROW_KEYS:
        raise _bad(path, f"has the columns {_short(lines[0])}, expected "
                   + ", ".join(_METRIC_ROW_KEYS))
    out = []
    for k, cells in enumerate(lines[1:]):
        if len(cells) != len(_METRIC_ROW_KEYS):
            raise _bad(path, f"row {k + 1} has {len(cells)} cells, expected "
                       f"{len(_METRIC_ROW_KEYS)}")
        try:
            values = [int(cells[0]), int(cells[1]), *(float(c) for c in cells[2:-1]),
                      cells[-1]]
        except ValueError:
            raise _bad(path, f"row {k + 1} is {_short(cells)}, expected two integers, four "
                       "numbers and a status") from None
        out.append(_row(path, k, values))
    return out


def _row(path: Path, k: int, values: list) -> tuple:
    """(iteration, joint, max_abs_e, max_abs_edot, rms_e, rms_edot, status), types checked."""
    it, joint, *metrics, status = values
    ok = (all(isinstance(v, int) and not isinstance(v, bool) for v in (it, joint))
          and all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in metrics)
          and status in STATUSES)
    if not ok:
        raise _bad(path, f"row {k + 1} is {_short(values)}, expected integer iteration and "
                   "joint, numbers for " + ", ".join(METRIC_NAMES) + " and a status (one of "
                   + ", ".join(map(repr, STATUSES)) + ")")
    return (it, joint, *(float(v) for v in metrics), status)


def _short(x) -> str:
    import reprlib

    return reprlib.repr(x)


def _check_metrics(d: Path, i: int, status: str, kw: dict, scenario) -> None:
    """The rows of trial ``i`` in ``metrics.json`` and ``metrics.csv`` are its metrics as
    trials.npz holds them, equal to the last bit (both are written from the same arrays), and
    its status."""
    key = (str(d), id(scenario))
    entry = _METRIC_FILES.get(key)
    if entry is None:  # not within Experiment.load
        return
    nj = scenario.n_joints
    for name, rows in _metric_rows(d, entry, scenario).items():
        for j, row in enumerate(rows[(i - 1) * nj:i * nj]):
            if row[-1] != status:
                raise _bad(d / name, f"gives trial {i} the status {row[-1]!r}, summary.json "
                           f"{status!r}: the metrics do not match the trials they summarise")
            for m, metric in enumerate(METRIC_NAMES):
                have, want = row[2 + m], float(kw[metric][j])
                if not (have == want or (math.isnan(have) and math.isnan(want))):
                    raise _bad(d / name, f"{metric} of trial {i}, joint {j + 1} is {have!r}, "
                               f"trials.npz holds {want!r}: the metrics do not match the "
                               "trials they summarise")
    if i >= entry["trials"]:
        _METRIC_FILES.pop(key, None)


def _hold(scenario) -> int:
    """Plant steps per controller sample (1 without a sampled controller)."""
    rate = getattr(scenario, "control_rate", None)
    return max(1, int(round(1.0 / (rate * scenario.dt)))) if rate else 1


class _Expect:
    """What each array's header may say: shape and dtype from the summary and the scenario."""

    def __init__(self, path, summary, scenario, n_out, version):
        self.path = path
        self.n = scenario.n_joints
        self.stride = scenario.output_stride
        self.hold = _hold(scenario)
        self.n_out = n_out
        self.version = version
        self.metas = {m["iteration"]: m for m in summary["trial_meta"]}
        self.samples: dict = {}
        self.theta: int | None = None
        widths = array_widths(self.n, None)
        self.widths = widths

    def __call__(self, key, shape, dtype):
        if key == "run_id" and self.version == 2:
            return None if (dtype.kind == "U" and shape == () and dtype.itemsize <= 256) \
                else f"has shape {shape} and dtype {dtype}, expected a run id string"
        m = _KEY.match(key)
        if m is None:
            return "is not an array of a result (expected it<i>_<field>)"
        i, name = int(m[1]), m[2]
        if i not in self.metas:
            return (f"belongs to iteration {i}, which summary.json's trial_meta does not list "
                    f"(it lists {len(self.metas)}): the files do not belong together")
        if dtype.kind not in "fiu" or dtype.itemsize > 8 or dtype.hasobject:
            return f"has dtype {dtype}, expected real numbers"
        if name in METRIC_NAMES:
            return None if shape == (self.n,) else \
                f"has shape {shape}, expected ({self.n},)"
        width = self.widths[name]
        if width == 1:
            if len(shape) != 1:
                return f"has shape {shape}, expected (n,)"
        elif len(shape) != 2 or (width is not None and shape[1] != width):
            return f"has shape {shape}, expected (n, {width if width is not None else 'w'})"
        if name == "theta":
            if not 1 <= shape[1] <= MAX_THETA_WIDTH:
                return f"has {shape[1]} columns, expected 1..{MAX_THETA_WIDTH}"
            if self.theta is not None and shape[1] != self.theta:
                return f"has {shape[1]} columns, another trial's theta {self.theta}"
            self.theta = shape[1]
        meta = self.metas[i]
        most = self.n_out if meta["status"] == "ok" else \
            min(self.n_out, meta["steps"] * self.hold // self.stride + 1)
        if shape[0] > most:
            return (f"has {shape[0]} samples; trial {i} ({meta['steps']} steps, status "
                    f"{meta['status']!r}) stores at most {most}")
        first, count = self.samples.setdefault(i, (key, shape[0]))
        if count != shape[0]:
            return f"has {shape[0]} samples, {first} has {count}"
        return None


def _trial_arrays(path: Path, data: dict, i: int, status: str, n_out: int,
                  n_joints: int = 3) -> dict:
    """The arrays of trial ``i`` (their headers checked by :class:`_Expect`): every field
    there (the optional ones may be absent), and a trial that ran to its end on the whole
    output grid."""
    kw: dict = {}
    for name in ARRAY_FIELDS + METRIC_NAMES:
        key = f"it{i}_{name}"
        if key not in data:
            if name in OPTIONAL_FIELDS:
                kw[name] = None
                continue
            raise ResultFormatError(f"{path} lacks array {key!r}")
        kw[name] = data[key]
    n = kw["t"].shape[0]
    if status == "ok" and n != n_out:
        raise _bad(path, f"trial {i} (status 'ok') holds {n} samples, the scenario's output "
                   f"grid has {n_out}")
    return kw


def _check_values(path: Path, i: int, status: str, kw: dict, scenario) -> None:
    """The numbers of trial ``i`` are what a simulation writes (see :meth:`Experiment.load`),
    and ``metrics.json`` / ``metrics.csv`` hold its metrics and status (:func:`_check_metrics`)."""
    _check_arrays(path, i, status, kw, scenario)
    _check_metrics(path.parent, i, status, kw, scenario)


def _check_arrays(path: Path, i: int, status: str, kw: dict, scenario) -> None:
    """The arrays of trial ``i``: the output grid, and for a trial that ran to its end finite
    values inside the simulator's bounds, e = q_d - q and the stored errors within the
    metrics."""
    t = kw["t"]
    if t.size:
        grid = np.arange(t.size) * (scenario.output_stride * scenario.dt)
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0) or \
                not np.allclose(t, grid, rtol=1e-9, atol=1e-12 * scenario.duration):
            raise _bad(path, f"it{i}_t is not the scenario's output grid (0, "
                       f"{scenario.output_stride * scenario.dt:g}, ... s, increasing): "
                       f"{t[:3].tolist()} ...")
    if status != "ok":
        return
    for name in FINITE_FIELDS:
        a = kw[name]
        if not np.all(np.isfinite(a)):
            raise _bad(path, f"array 'it{i}_{name}' of trial {i} (status 'ok') is not finite")
    if np.any(np.abs(kw["q"]) >= Q_LIMIT) or np.any(np.abs(kw["v"]) >= V_LIMIT):
        raise _bad(path, f"trial {i} (status 'ok') holds a state outside the simulator's "
                   f"bounds |q| < {Q_LIMIT:g}, |q'| < {V_LIMIT:g}")
    for err, want, have in (("e", "qd", "q"), ("edot", "vd", "v")):
        scale = 1.0 + np.abs(kw[want]) + np.abs(kw[have])
        if np.any(np.abs(kw[err] - (kw[want] - kw[have])) > 1e-9 * scale):
            raise _bad(path, f"it{i}_{err} of trial {i} is not it{i}_{want} - it{i}_{have}")
    for err, metric in (("e", "max_abs_e"), ("edot", "max_abs_edot")):
        stored = np.max(np.abs(kw[err]), axis=0) if kw[err].size else 0.0
        if np.any(stored > kw[metric] * (1 + 1e-9) + 1e-300):
            raise _bad(path, f"trial {i}'s stored |{err}| exceeds its full-rate {metric} "
                       f"{kw[metric].tolist()}: the arrays and metrics disagree")




def __getattr__(name):
    if name == "KNOWN_ENGINES":
        import warnings

        warnings.warn("pinilc.sim.results.load.KNOWN_ENGINES is deprecated; use KNOWN_PLANTS "
                      "(what may simulate a plant) or ENGINE_NAMES (pinilc's engines)",
                      DeprecationWarning, stacklevel=2)
        return KNOWN_PLANTS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
