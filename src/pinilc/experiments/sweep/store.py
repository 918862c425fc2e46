"""What a sweep keeps on disk: per-point Parquet files, the combined table and ``sweep.json``.

Written by :func:`pinilc.experiments.sweep.run.run_sweep`, read back by :meth:`SweepResult.load`
(which checks that the files belong together).

A sweep directory ``out/``
--------------------------
``points/<point_id>.parquet``
    One small file per finished point, written by the driver as soon as the point returns (to a
    temporary name, then ``os.replace``): an interrupted sweep keeps every finished point. The
    file holds the point's rows in the core columns below (no swept columns) and, in the Parquet
    schema metadata, ``pinilc.sim.scenario`` (the point's full scenario as JSON),
    ``pinilc.point_status`` and ``pinilc.schema`` = ``"pinilc.experiments.sweep-point/1"``.
``results.parquet``
    All planned points combined, in plan order, with the swept columns added.
``sweep.json``
    ``{"schema": "pinilc.experiments.sweep/1", "base": {scenario keys}, "grid": {key: [values]},
    "seeds": [...], "points", "rows", "ran", "resumed", "counts": {"ok", "diverged",
    "failed"}, "workers", "scheduler", "retries", "wall_time"}``. Written last, and both it and
    ``results.parquet`` are removed when a (re)run starts: a directory holding ``sweep.json`` is
    a finished sweep.

The results table (one row per point and iteration)
---------------------------------------------------
==================  =========  ===========================================================
column              type       meaning
==================  =========  ===========================================================
point_id            string     :func:`~.plan.point_id` of the point's scenario (seed included)
<swept key>...      per key    the swept value (float, int, string, list<double> for vectors)
seed                int64      the scenario's ``seed`` (disturbance draws, eq. (6))
iteration           int64      1-based trial number; null on the row of a failed point
status              string     the row's trial: "ok", "diverged", or "failed" (no trial ran)
message             string     the trial's message (divergence reason) or the failure reason
point_status        string     the experiment's status: "ok", "diverged" or "failed"
max_abs_e_1..n      double     max |e_j| of the trial (n = the robot's joints; the paper's
                               arm: j = 1 lift, 2 shoulder, 3 elbow)
max_abs_edot_1..n   double     max |e'_j|
rms_e_1..n          double     RMS of e_j
rms_edot_1..n       double     RMS of e'_j
wall_time           double     [s] the point's run_experiment wall time (null if failed)
attempts            int64      attempts the point took (> 1 after a worker died)
engine              string     the engine that ran the point
worker              string     "host:pid" of the process that ran it (empty if failed)
==================  =========  ===========================================================

Metrics are those of :class:`pinilc.sim.results.experiment.Trial` (full-rate, joint 1 in the
scenario's joint-1 coordinate units). A diverged experiment gives its trials up to the diverged one
(that row has status "diverged" and the metrics up to the divergence); a failed point (an exception
in the experiment, or a worker that died ``retries + 1`` times) gives one row with null
iteration and metrics. Convert with :meth:`SweepResult.to_rows` (a list of dicts) or, if
pandas is installed, ``result.table.to_pandas()``.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from pinilc.errors import OptionalDependencyError, OutputError, ResultFormatError
from pinilc.experiments.sweep.plan import SweepPoint, _dict_id
from pinilc.files import atomic_open, is_temp_name
from pinilc.sim.results.experiment import METRIC_NAMES
from pinilc.sim.scenario import SCENARIO_KEYS

SWEEP_SCHEMA = "pinilc.experiments.sweep/1"
POINT_SCHEMA = "pinilc.experiments.sweep-point/1"
STATUSES = ("ok", "diverged", "failed")



def metric_columns(n: int) -> tuple[str, ...]:
    """The per-joint metric columns of an n-joint robot: ``max_abs_e_1`` .. ``rms_edot_n``."""
    return tuple(f"{m}_{j}" for m in METRIC_NAMES for j in range(1, n + 1))


#: the paper's arm's metric columns (3 joints); a sweep on a robot has n per metric
METRIC_COLUMNS = metric_columns(3)
#: entries of a sweep directory a sweep writes (besides temporaries)
_SWEEP_ENTRY = re.compile(r"^(points|results\.parquet|sweep\.json|"
                          r"sweep_(heatmap|convergence)_[A-Za-z0-9_]+\.(png|svg))$")
_POINT_FILE = re.compile(r"^[0-9a-f]{16}\.parquet$")


# --------------------------------------------------------------------------- optional imports
def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as e:  # pragma: no cover - pyarrow is installed with the sweep extra
        raise OptionalDependencyError("pyarrow", "sweep", "a sweep's results table") from e
    return pa, pq



# --------------------------------------------------------------------------- tables and files
def _core_schema(pa, n: int = 3):
    """The columns of every row, with the metric columns of n joints."""
    fields = [("point_id", pa.string()), ("seed", pa.int64()), ("iteration", pa.int64()),
              ("status", pa.string()), ("message", pa.string()), ("point_status", pa.string())]
    fields += [(c, pa.float64()) for c in metric_columns(n)]
    fields += [("wall_time", pa.float64()), ("attempts", pa.int64()), ("engine", pa.string()),
               ("worker", pa.string())]
    return pa.schema(fields)


def _key_type(pa, key: str):
    kind = SCENARIO_KEYS[key].kind
    return {"float": pa.float64(), "optional_float": pa.float64(), "int": pa.int64(),
            "optional_int": pa.int64(), "str": pa.string(), "vector": pa.list_(pa.float64()),
            "joints": pa.list_(pa.float64()), "list": pa.list_(pa.float64()),
            "names": pa.list_(pa.string())}[kind]


def _point_table(point: SweepPoint, payload: dict, attempts: int):
    """The core-column table of one finished point."""
    pa, _ = _pyarrow()
    trials = payload["trials"]
    n = point.scenario.n_joints
    schema = _core_schema(pa, n)
    cols: dict[str, list] = {name: [] for name in schema.names}
    base = {"point_id": point.point_id, "seed": point.seed, "point_status": payload["status"],
            "wall_time": payload["wall_time"], "attempts": attempts,
            "engine": payload["engine"], "worker": payload["worker"]}
    if trials:
        for tr in trials:
            row = dict(base, iteration=tr["iteration"], status=tr["status"],
                       message=tr["message"])
            for m in METRIC_NAMES:
                for j in range(1, n + 1):
                    row[f"{m}_{j}"] = tr[m][j - 1]
            for name in cols:
                cols[name].append(row[name])
    else:
        row = dict(base, iteration=None, status="failed" if payload["status"] == "failed"
                   else payload["status"], message=payload["message"])
        for name in cols:
            cols[name].append(row.get(name))
    meta = {"pinilc.schema": POINT_SCHEMA, "pinilc.point_status": payload["status"],
            "pinilc.point_message": payload["message"],
            "pinilc.sim.scenario": json.dumps(point.scenario.to_dict(), sort_keys=True)}
    return pa.table(cols, schema=schema.with_metadata(meta))


def _atomic_parquet(table, path: Path) -> None:
    """Write ``table`` to ``path`` atomically (see :func:`pinilc.files.atomic_open`)."""
    _, pq = _pyarrow()
    with atomic_open(path, "wb") as fh:
        pq.write_table(table, fh)


def _point_path(out: Path, pid: str) -> Path:
    return out / "points" / f"{pid}.parquet"


def _finished_status(path: Path, point: SweepPoint) -> str | None:
    """The point status stored in a point file, or None if the point must run (again): file
    absent, unreadable, of another schema or scenario, failed, or short of its rows (all
    iterations for "ok", at least one for "diverged")."""
    if not path.is_file():
        return None
    _, pq = _pyarrow()
    try:
        info = pq.read_metadata(path)
        meta = info.metadata or {}
        rows = info.num_rows
    except Exception:  # noqa: BLE001 - an unreadable point file is simply run again
        return None
    if meta.get(b"pinilc.schema") != POINT_SCHEMA.encode():
        return None
    try:
        stored = json.loads(meta.get(b"pinilc.sim.scenario", b"").decode())
        same = isinstance(stored, dict) and _dict_id(stored) == point.point_id
    except (ValueError, UnicodeDecodeError):
        same = False
    status = meta.get(b"pinilc.point_status", b"").decode()
    if not same or status not in ("ok", "diverged"):
        return None
    expected = point.scenario.iterations
    if (status == "ok" and rows != expected) or not 1 <= rows <= expected:
        return None
    return status


def _combine(out: Path, points: list[SweepPoint], keys: list[str]):
    """Read every planned point's file and add the swept columns, in plan order."""
    pa, pq = _pyarrow()
    tables, values = [], {k: [] for k in keys}
    # robots of different n in one sweep (``robot`` swept): the widest, null where a robot
    # has fewer joints
    n = max((p.scenario.n_joints for p in points), default=3)
    schema = _core_schema(pa, n)
    for p in points:
        path = _point_path(out, p.point_id)
        try:
            t = pq.read_table(path)
        except Exception as e:  # noqa: BLE001
            raise ResultFormatError(f"{path}: cannot read the point file of point "
                                    f"{p.point_id} ({e})") from e
        t = t.replace_schema_metadata(None)
        tables.append(_widened(t, schema, pa))
        for k in keys:
            values[k].extend([p.values[k]] * t.num_rows)
    table = pa.concat_tables(tables) if tables else schema.empty_table()
    for pos, k in enumerate(keys, start=1):
        table = table.add_column(pos, pa.field(k, _key_type(pa, k)),
                                 pa.array(values[k], type=_key_type(pa, k)))
    return table.replace_schema_metadata({"pinilc.schema": SWEEP_SCHEMA})


def _widened(t, schema, pa):
    """``t`` with the columns of ``schema`` it lacks (a robot's missing joints) as nulls."""
    cols = [t[f.name] if f.name in t.column_names else pa.nulls(t.num_rows, f.type)
            for f in schema]
    return pa.table(cols, schema=schema)


def table_joints(table) -> int:
    """The number of joints whose metric columns ``table`` has (``max_abs_e_1`` ..)."""
    n = 0
    while f"{METRIC_NAMES[0]}_{n + 1}" in table.column_names:
        n += 1
    return n


# --------------------------------------------------------------------------- result object
@dataclass
class SweepResult:
    """The combined result of a sweep (see the module docstring for the table's columns).

    Attributes
    ----------
    out : pathlib.Path
        The sweep directory.
    table : pyarrow.Table
        One row per (point, iteration); a failed point has one row with null iteration.
    counts : dict
        Points per point status: ``{"ok": n, "diverged": n, "failed": n}``.
    grid : dict
        ``{key: [values]}`` swept.
    seeds : list of int
        Seeds of every grid point.
    points : int
        Points planned (grid combinations x seeds).
    ran : int
        Points run by this call (the rest were resumed from their files).
    wall_time : float
        [s] wall time of this call.
    """

    out: Path
    table: object
    counts: dict
    grid: dict = field(default_factory=dict)
    seeds: list = field(default_factory=list)
    points: int = 0
    ran: int = 0
    wall_time: float = 0.0

    @property
    def resumed(self) -> int:
        """Points skipped because their files were already there."""
        return self.points - self.ran

    def to_rows(self) -> list[dict]:
        """The table as a list of ``{column: value}`` dicts (no pandas needed)."""
        return self.table.to_pylist()

    @classmethod
    def load(cls, out) -> SweepResult:
        """Read a finished sweep directory (``results.parquet`` and ``sweep.json``).

        Checked: ``sweep.json`` (see :func:`_read_info`); ``results.parquet`` is readable, has
        the core columns and the swept ones, ``rows`` rows over ``points`` distinct point ids,
        statuses from ``ok``/``diverged``/``failed``, and per point status the number of
        points ``counts`` gives.

        Raises
        ------
        ResultFormatError
            Naming the file and the problem.
        """
        pa, pq = _pyarrow()
        out = Path(out)
        info = _read_info(out)
        path = out / "results.parquet"
        try:
            table = pq.read_table(path)
        except Exception as e:  # noqa: BLE001 - any pyarrow error: a damaged file
            raise ResultFormatError(f"{path} cannot be read: {e}") from e
        _check_table(path, table, info, pa)
        return cls(out=out, table=table, counts=dict(info["counts"]), grid=info["grid"],
                   seeds=info["seeds"], points=info["points"], ran=info["ran"],
                   wall_time=info["wall_time"])


def _check_table(path: Path, table, info: dict, pa) -> None:
    import pyarrow.compute as pc

    n = max(1, table_joints(table))
    missing = [c for c in [*_core_schema(pa, n).names, *info["grid"]] if c not in
               table.column_names]
    if missing:
        raise ResultFormatError(f"{path} lacks the column(s) {missing}")
    if table.num_rows != info["rows"]:
        raise ResultFormatError(f"{path} has {table.num_rows} rows, sweep.json says "
                                f"{info['rows']}: the files do not belong together")
    statuses = set(pc.unique(table["status"]).to_pylist()) | set(
        pc.unique(table["point_status"]).to_pylist())
    if not statuses <= set(STATUSES):
        raise ResultFormatError(f"{path} has statuses {sorted(map(str, statuses))}, allowed: "
                                + ", ".join(STATUSES))
    firsts = {}
    for pid, status in zip(table["point_id"].to_pylist(), table["point_status"].to_pylist(),
                           strict=True):
        firsts.setdefault(pid, status)
    if len(firsts) != info["points"]:
        raise ResultFormatError(f"{path} holds {len(firsts)} points, sweep.json says "
                                f"{info['points']}")
    counts = {s: 0 for s in STATUSES}
    for status in firsts.values():
        counts[status] += 1
    if counts != {s: info["counts"].get(s, 0) for s in STATUSES}:
        raise ResultFormatError(f"{path} has {counts} points per status, sweep.json says "
                                f"{info['counts']}")


#: keys of sweep.json and their types ("int": an integer >= 0)
_INFO_KEYS = {"base": dict, "grid": dict, "seeds": list, "points": "int", "rows": "int",
              "ran": "int", "counts": dict, "wall_time": (int, float)}


def _read_info(out: Path) -> dict:
    path = out / "sweep.json"
    if not path.is_file():
        raise ResultFormatError(f"{out} is not a finished sweep directory: sweep.json is "
                                "missing (run the sweep again to finish it)")
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise ResultFormatError(f"{path} cannot be read: {e}") from e
    if not isinstance(info, dict):
        raise ResultFormatError(f"{path}: holds a JSON {type(info).__name__}, expected an "
                                f"object with schema {SWEEP_SCHEMA!r}")
    if info.get("schema") != SWEEP_SCHEMA:
        raise ResultFormatError(f"{path} has schema {info.get('schema')!r}, expected "
                                f"{SWEEP_SCHEMA!r}")
    for key, kind in _INFO_KEYS.items():
        if key not in info:
            raise ResultFormatError(f"{path}: lacks the key {key!r}")
        v = info[key]
        ok = (isinstance(v, int) and not isinstance(v, bool) and v >= 0 if kind == "int"
              else isinstance(v, kind) and not isinstance(v, bool))
        if not ok:
            text = {"int": "an integer >= 0", dict: "an object", list: "a list"}.get(kind,
                                                                                   "a number")
            raise ResultFormatError(f"{path}: {key} is {v!r}, expected {text}")
    bad_counts = {k: v for k, v in info["counts"].items()
                  if k not in STATUSES or not isinstance(v, int) or isinstance(v, bool) or v < 0}
    if bad_counts or sum(info["counts"].values()) != info["points"]:
        raise ResultFormatError(f"{path}: counts {info['counts']} are not point counts per "
                                f"status ({', '.join(STATUSES)}) summing to points = "
                                f"{info['points']}")
    if not all(isinstance(v, list) and v for v in info["grid"].values()) \
            or not all(k in SCENARIO_KEYS for k in info["grid"]):
        raise ResultFormatError(f"{path}: grid is not {{scenario key: [values]}}")
    if "coordinate" not in info["base"] or "iterations" not in info["base"]:
        raise ResultFormatError(f"{path}: base is not a scenario (no coordinate / iterations)")
    return info




def _check_sweep_dir(out: Path, overwrite: bool) -> None:
    """Refuse a directory holding files a sweep does not write (unless ``overwrite``)."""
    if not out.is_dir():
        return
    foreign = [p.name for p in out.iterdir()
               if not (is_temp_name(p.name) or _SWEEP_ENTRY.match(p.name))]
    info = out / "sweep.json"
    if info.is_file():
        try:
            ours = json.loads(info.read_text(encoding="utf-8")).get("schema") == SWEEP_SCHEMA
        except (OSError, UnicodeDecodeError, ValueError, AttributeError):
            ours = False
        if not ours:
            foreign.append("sweep.json")
    table = out / "results.parquet"
    if table.is_file() and not info.is_file():
        _, pq = _pyarrow()
        try:
            meta = pq.read_schema(table).metadata or {}
        except Exception:  # noqa: BLE001 - unreadable: not known to be ours
            meta = {}
        if meta.get(b"pinilc.schema") != SWEEP_SCHEMA.encode():
            foreign.append("results.parquet")
    pts = out / "points"
    if pts.exists():
        if not pts.is_dir():
            foreign.append("points")
        else:
            foreign += [f"points/{p.name}" for p in pts.iterdir()
                        if not (is_temp_name(p.name) or _POINT_FILE.match(p.name))]
    if foreign and not overwrite:
        shown = ", ".join(sorted(foreign)[:5]) + (f" and {len(foreign) - 5} more"
                                                  if len(foreign) > 5 else "")
        raise OutputError(out, f"holds files a pinilc sweep did not write ({shown}); choose "
                          "another directory, or overwrite (--overwrite) to run there anyway "
                          "(those files are kept; sweep.json and results.parquet are replaced)")



__all__ = ["METRIC_COLUMNS", "POINT_SCHEMA", "STATUSES", "SWEEP_SCHEMA", "SweepResult"]
