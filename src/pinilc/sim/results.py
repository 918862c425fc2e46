"""Result objects of a simulated experiment: per-iteration trials, metrics, save and load.

Files written by :meth:`Experiment.save` into a result directory
-----------------------------------------------------------------
``trials.npz``
    Arrays of every trial, keys ``it{i}_{field}`` for ``i`` = 1..n (fields of :class:`Trial`
    that are arrays), decimated to the scenario's ``output_rate``.
``metrics.csv`` / ``metrics.json``
    One row per (iteration, joint): ``iteration`` (1-based), ``joint`` (1..3), ``max_abs_e``,
    ``max_abs_edot``, ``rms_e``, ``rms_edot`` (full-rate metrics, in the joint-1 coordinate's
    units for joint 1 and rad, rad/s for joints 2-3), ``status``. The JSON file is
    ``{"schema": "pinilc.metrics/1", "coordinate": ..., "units": {...}, "rows": [...]}``.
``scenario.toml``
    The scenario that produced the result (loadable with ``Scenario.from_toml``).
``summary.json``
    ``{"schema": "pinilc.experiment/1", "status", "message", "seed", "wall_time", "engine",
    "iterations", "trial_meta": [{"iteration", "status", "message", "steps",
    "disturbance_amplitude"}...]}``. Written last: a directory holding it is complete.

The files are written into a new directory beside the target, which then replaces the target
as a whole (:func:`pinilc.files.replace_dir`): an interrupted or failed save never leaves a
half-written file under a final name, nor a mix of old and new files. :meth:`Experiment.load`
checks what it reads and raises :class:`~pinilc.errors.ResultFormatError` naming the file and
the problem.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import numbers
import os
import re
import shutil
import stat
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pinilc.errors import (
    InvalidParameterError,
    ModelError,
    OptionalDependencyError,
    OutputError,
    PinilcError,
    ResultFormatError,
    ScenarioError,
)
from pinilc.files import (
    atomic_open,
    check_output_dir,
    is_temp_name,
    remove_stale,
    replace_dir,
    temp_dir_beside,
)
from pinilc.files import atomic_write as _atomic_write
from pinilc.model.plant import joint1_units

METRIC_NAMES = ("max_abs_e", "max_abs_edot", "rms_e", "rms_edot")
ARRAY_FIELDS = ("t", "q", "v", "qd", "vd", "e", "edot", "tau", "motor_torque", "nut_force", "lam",
                "theta", "edot_law", "sigma")
OPTIONAL_FIELDS = ("theta", "edot_law", "sigma")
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
RESULT_FILES = ("trials.npz", "metrics.csv", "metrics.json", "scenario.toml", "summary.json")
METRICS_SCHEMA = "pinilc.metrics/1"
SUMMARY_SCHEMA = "pinilc.experiment/1"
_KEY = re.compile(r"^it(\d+)_(" + "|".join(ARRAY_FIELDS + METRIC_NAMES) + r")$")


@dataclass
class Trial:
    """One iteration (trial) of an experiment, on the decimated output grid.

    Arrays are in the scenario's joint-1 coordinate; see :mod:`pinilc.sim.results` for units.
    Metrics (``max_abs_e`` ...) are computed at the full integration rate, not from the
    stored samples.
    """

    iteration: int
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    qd: np.ndarray
    vd: np.ndarray
    e: np.ndarray
    edot: np.ndarray
    tau: np.ndarray
    motor_torque: np.ndarray
    nut_force: np.ndarray
    lam: np.ndarray
    theta: np.ndarray | None
    disturbance_amplitude: float
    max_abs_e: np.ndarray
    max_abs_edot: np.ndarray
    rms_e: np.ndarray
    rms_edot: np.ndarray
    status: str = "ok"
    message: str = ""
    steps: int = 0
    #: the velocity error that entered the law at each stored step (the end-of-step error
    #: under the implicit scheme, = edot under the explicit one), and the Sgn selection used
    edot_law: np.ndarray | None = None
    sigma: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        """True when the trial ran to its end without diverging."""
        return self.status == "ok"


@dataclass
class Experiment:
    """All trials of one experiment plus the scenario that made them."""

    scenario: object
    trials: list[Trial] = field(default_factory=list)
    status: str = "ok"
    message: str = ""
    seed: int = 0
    wall_time: float = 0.0
    engine: str = "pinocchio"

    @property
    def success(self) -> bool:
        """True when every trial ran to its end."""
        return self.status == "ok"

    @property
    def iterations(self) -> int:
        """Number of trials held (fewer than requested if the experiment diverged)."""
        return len(self.trials)

    def trial(self, iteration: int) -> Trial:
        """The trial of a 1-based ``iteration`` number (negative counts from the end)."""
        n = len(self.trials)
        if not isinstance(iteration, (int, np.integer)) or isinstance(iteration, bool):
            raise InvalidParameterError("iteration", iteration, f"an integer in 1..{n} or -1..-{n}")
        if 1 <= iteration <= n:
            return self.trials[iteration - 1]
        if -n <= iteration <= -1:
            return self.trials[iteration]
        raise InvalidParameterError("iteration", iteration, f"an integer in 1..{n} or -1..-{n}")

    def metric_array(self, name: str) -> np.ndarray:
        """Metric ``name`` as an (n_iterations, n_joints) array."""
        if name not in METRIC_NAMES:
            raise InvalidParameterError("name", name, "one of " + ", ".join(METRIC_NAMES))
        return np.array([getattr(tr, name) for tr in self.trials]).reshape(len(self.trials), -1)

    @property
    def final_max_abs_e(self) -> np.ndarray:
        """max |e| per joint in the last trial held."""
        return self.trials[-1].max_abs_e.copy()

    def metrics(self) -> list[dict]:
        """One row per (iteration, joint) with the full-rate metrics and the trial's status."""
        rows = []
        for tr in self.trials:
            for j in range(len(tr.max_abs_e)):
                row = {"iteration": tr.iteration, "joint": j + 1}
                for name in METRIC_NAMES:
                    row[name] = float(getattr(tr, name)[j])
                row["status"] = tr.status
                rows.append(row)
        return rows

    # ------------------------------------------------------------------ files
    def save(self, directory, *, overwrite: bool = False) -> Path:
        """Write the result into ``directory``; see the module docstring for the files.

        The files are written into a new directory beside ``directory`` (summary last) that
        then takes its place as a whole (:func:`pinilc.files.replace_dir`): a save that fails
        midway (a full disk, an interruption) leaves the previous result, if any, complete
        and loadable. A directory that holds files pinilc did not write for a result is
        refused unless ``overwrite``; then pinilc's files are replaced one by one (the old
        ``summary.json`` removed first, the new one written last) and the other files kept.

        Parameters
        ----------
        directory : str or os.PathLike
            The result directory (created with its parents if needed).
        overwrite : bool
            Also write into a directory holding other files (see above).

        Raises
        ------
        OutputError
            If the directory cannot be used (see :func:`check_result_dir`) or the disk refuses
            the write.
        """
        d, state = _result_target(directory, overwrite=overwrite,
                                  need_bytes=self._stored_bytes() + (1 << 16))
        remove_stale(d.parent, d.name)
        tmp = temp_dir_beside(d)
        try:
            if state in ("result", "empty"):
                with contextlib.suppress(OSError):  # keep the directory's permissions
                    os.chmod(tmp, stat.S_IMODE(d.stat().st_mode))
            self._write_files(tmp)
            if state == "foreign" or d.is_symlink():
                _move_files_into(tmp, d)
            else:
                replace_dir(tmp, d)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return d

    def _stored_bytes(self) -> int:
        return sum(np.asarray(getattr(tr, name)).nbytes for tr in self.trials
                   for name in ARRAY_FIELDS + METRIC_NAMES if getattr(tr, name) is not None)

    def _write_files(self, d: Path) -> None:
        arrays = {}
        for tr in self.trials:
            for name in ARRAY_FIELDS:
                val = getattr(tr, name)
                if val is not None:
                    arrays[f"it{tr.iteration}_{name}"] = np.asarray(val)
            for name in METRIC_NAMES:
                arrays[f"it{tr.iteration}_{name}"] = np.asarray(getattr(tr, name))
        with atomic_open(d / "trials.npz", "wb") as fh:
            np.savez_compressed(fh, **arrays)
        rows = self.metrics()
        _atomic_write(d / "metrics.csv", _rows_to_csv(rows).encode())
        coordinate = getattr(self.scenario, "coordinate", "screw_angle")
        pos, vel = joint1_units(coordinate)
        units = {"joint1": {"e": pos, "edot": vel}, "joint2": {"e": "rad", "edot": "rad/s"},
                 "joint3": {"e": "rad", "edot": "rad/s"}}
        metrics_doc = {"schema": METRICS_SCHEMA, "coordinate": coordinate, "units": units,
                       "rows": rows}
        _atomic_write(d / "metrics.json", json.dumps(metrics_doc, indent=1).encode())
        to_toml = getattr(self.scenario, "to_toml", None)
        if to_toml is not None:
            _atomic_write(d / "scenario.toml", to_toml().encode())
        summary = {
            "schema": SUMMARY_SCHEMA, "status": self.status, "message": self.message,
            "seed": int(self.seed), "wall_time": float(self.wall_time), "engine": self.engine,
            "iterations": self.iterations,
            "trial_meta": [{"iteration": tr.iteration, "status": tr.status, "message": tr.message,
                            "steps": int(tr.steps),
                            "disturbance_amplitude": float(tr.disturbance_amplitude)}
                           for tr in self.trials],
        }
        _atomic_write(d / "summary.json", json.dumps(summary, indent=1).encode())

    @classmethod
    def load(cls, directory) -> Experiment:
        """Read a directory written by :meth:`save`, checking it on the way.

        Checked: the three files exist; ``summary.json`` is an object of schema
        ``pinilc.experiment/1`` with every key of the right type, statuses from
        :data:`STATUSES`, ``trial_meta`` numbered 1..n with n = ``iterations`` (all of the
        scenario's iterations when the status is "ok", the last trial's status equal to the
        experiment's); ``scenario.toml`` is a valid scenario; ``trials.npz`` is readable, holds
        every array of each listed trial with the shape of :data:`ARRAY_WIDTHS` on a common
        number of samples (the scenario's output grid for a trial that ran to its end, at most
        that otherwise) and real dtype, no arrays of unlisted trials, and finite metrics for
        trials with status "ok".

        Raises
        ------
        ResultFormatError
            Naming the file and the problem; never a partial load.
        """
        from pinilc.sim.scenario import Scenario

        d = Path(directory)
        if not d.is_dir():
            raise ResultFormatError(f"{d} is not a directory holding a pinilc result "
                                    "(expected summary.json, trials.npz, scenario.toml)")
        for name in ("summary.json", "trials.npz", "scenario.toml"):
            if not (d / name).is_file():
                raise ResultFormatError(f"{d} is not a complete pinilc result: {name} is missing")
        summary = _read_summary(d / "summary.json")
        try:
            scenario = Scenario.from_toml(d / "scenario.toml")
        except ScenarioError as e:
            if e.name == "robot" and isinstance(e.__cause__, (ModelError, OptionalDependencyError)):
                raise ModelError(str(d), f"the result's robot {e.value!r} is not installed or "
                                 f"cannot be loaded here ({e.__cause__}); the result files are "
                                 "fine: install the robot (or restore its URDF) to load them"
                                 ) from e
            raise ResultFormatError(f"{d / 'scenario.toml'} is not a valid scenario: {e}") from e
        except PinilcError as e:
            raise ResultFormatError(f"{d / 'scenario.toml'} is not a valid scenario: {e}") from e
        _check_counts(d / "summary.json", summary, scenario)
        data = _read_npz(d / "trials.npz")
        n_out = -(-scenario.n_steps // scenario.output_stride)
        n_joints = scenario.n_joints
        trials = []
        listed = set()
        for meta in summary["trial_meta"]:
            i = meta["iteration"]
            listed.add(i)
            kw = _trial_arrays(d / "trials.npz", data, i, meta["status"], n_out, n_joints)
            trials.append(Trial(iteration=i, disturbance_amplitude=meta["disturbance_amplitude"],
                                status=meta["status"], message=meta["message"],
                                steps=meta["steps"], **kw))
        extra = sorted({int(m[1]) for m in map(_KEY.match, data) if m} - listed)
        unknown = sorted(k for k in data if not _KEY.match(k))
        if extra or unknown:
            what = (f"arrays of iteration(s) {extra} that summary.json's trial_meta does not "
                    f"list (it lists {len(listed)})" if extra else f"unknown arrays {unknown[:5]}")
            raise ResultFormatError(f"{d / 'trials.npz'} holds {what}: the files do not belong "
                                    "together")
        return cls(scenario=scenario, trials=trials, status=summary["status"],
                   message=summary["message"], seed=summary["seed"],
                   wall_time=summary["wall_time"], engine=summary["engine"])

    def plot(self, kind: str = "position_errors", **kwargs):
        """Draw a figure of this experiment (delegates to :mod:`pinilc.output.plots`)."""
        from pinilc.output import plots

        kinds = {"position_errors": plots.position_errors, "velocity_errors": plots.velocity_errors,
                 "max_errors": plots.max_errors, "theta": plots.theta_history,
                 "control_input": plots.control_input}
        if kind not in kinds:
            raise InvalidParameterError("kind", kind, "one of " + ", ".join(kinds))
        return kinds[kind](self, **kwargs)

    def to_csv(self, directory, *, per_iteration: bool = False):
        """The time series as CSV with units (delegates to :func:`pinilc.output.export.to_csv`)."""
        from pinilc.output import export

        return export.to_csv(self, directory, per_iteration=per_iteration)

    def to_mat(self, path):
        """The time series as a MATLAB ``.mat`` file (:func:`pinilc.output.export.to_mat`)."""
        from pinilc.output import export

        return export.to_mat(self, path)

    def to_pandas(self):
        """The time series as a tidy DataFrame (:func:`pinilc.output.export.to_pandas`)."""
        from pinilc.output import export

        return export.to_pandas(self)


# --------------------------------------------------------------------------- directories
def result_dir_state(directory) -> tuple[str, list[str]]:
    """What ``directory`` holds: ``("absent", [])``, ``("empty", [])``, ``("result", [])`` (a
    pinilc result: its ``summary.json`` has pinilc's schema and every other entry is a result
    file or a temporary of an interrupted write) or ``("foreign", names)`` with the entries
    pinilc did not write."""
    d = Path(directory)
    if not d.exists():
        return "absent", []
    entries = sorted(p.name for p in d.iterdir() if not is_temp_name(p.name))
    if not entries:
        return "empty", []
    ours = _has_pinilc_summary(d / "summary.json")
    foreign = [n for n in entries if not (ours and n in RESULT_FILES)]
    return ("foreign", foreign) if foreign else ("result", [])


def _has_pinilc_summary(path: Path) -> bool:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(doc, dict) and doc.get("schema") == SUMMARY_SCHEMA


def check_result_dir(directory, *, overwrite: bool = False, need_bytes: int = 0,
                     name: str = "directory") -> Path:
    """Check, before any work, that a result can be saved into ``directory``.

    Refused: an empty path, a file, a path under a file, an unwritable location or parent,
    less free disk than ``need_bytes`` (:func:`pinilc.files.check_output_dir`), and, unless
    ``overwrite``, a directory holding files pinilc did not write for a result
    (:func:`result_dir_state`).

    Raises
    ------
    InvalidParameterError
        For an empty path (naming ``name``).
    OutputError
        Naming the path and the problem.
    """
    return _result_target(directory, overwrite=overwrite, need_bytes=need_bytes, name=name)[0]


def _result_target(directory, *, overwrite: bool, need_bytes: int = 0,
                   name: str = "directory") -> tuple[Path, str]:
    d = check_output_dir(directory, name=name, need_bytes=need_bytes, beside=True)
    state, foreign = result_dir_state(d)
    if state == "foreign" and not overwrite:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5
                                          else "")
        raise OutputError(d, f"holds files pinilc did not write for a result ({shown}); choose "
                          "another directory, or overwrite (--overwrite) to replace pinilc's "
                          "result files there and keep the others")
    return d, state


def _move_files_into(tmp: Path, d: Path) -> None:
    """Overwrite mode: the old summary goes first, the new one comes last; other files stay."""
    try:
        d.mkdir(parents=True, exist_ok=True)
        (d / "summary.json").unlink(missing_ok=True)
        for name in sorted(os.listdir(tmp), key=lambda n: n == "summary.json"):
            os.replace(tmp / name, d / name)
        tmp.rmdir()
    except OSError as e:
        raise OutputError(d, f"cannot be written: {e.strerror or e}") from e
    remove_stale(d)


# --------------------------------------------------------------------------- load checks
def _bad(path, problem: str) -> ResultFormatError:
    return ResultFormatError(f"{path}: {problem}")


def _read_summary(path: Path) -> dict:
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise ResultFormatError(f"{path} cannot be read: {e}") from e
    if not isinstance(summary, dict):
        raise _bad(path, f"holds a JSON {type(summary).__name__}, expected an object with "
                   f"schema {SUMMARY_SCHEMA!r}")
    if summary.get("schema") != SUMMARY_SCHEMA:
        raise ResultFormatError(f"{path} has schema {summary.get('schema')!r}, "
                                f"expected {SUMMARY_SCHEMA!r}")
    _check_keys(path, summary, {"status": "status", "message": str, "seed": "int",
                                "wall_time": "number", "engine": str, "iterations": "int",
                                "trial_meta": list}, "")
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
            text = {str: "a string", list: "a list"}[kind]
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


_NPZ_ERRORS = (OSError, ValueError, EOFError, KeyError, RuntimeError, NotImplementedError,
               zipfile.BadZipFile, zlib.error)


def _read_npz(path: Path) -> dict:
    try:
        z = np.load(path, allow_pickle=False)
    except _NPZ_ERRORS as e:
        raise ResultFormatError(f"{path} cannot be read (damaged or not an .npz archive): "
                                f"{type(e).__name__}: {e}") from e
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise _bad(path, "is a single .npy array, not the .npz archive of a result")
    try:
        with z:
            return {k: z[k] for k in z.files}
    except _NPZ_ERRORS as e:
        raise ResultFormatError(f"{path} cannot be read (damaged archive): "
                                f"{type(e).__name__}: {e}") from e


def _trial_arrays(path: Path, data: dict, i: int, status: str, n_out: int,
                  n_joints: int = 3) -> dict:
    """The arrays of trial ``i``, checked (shapes, dtypes, sample counts, finite metrics)."""
    kw: dict = {}
    n = None
    # the paper's theta has 5 entries; eq. (7) with psi from the regressor has p + 1
    widths = ARRAY_WIDTHS if n_joints == 3 and f"it{i}_theta" in data and \
        np.ndim(data[f"it{i}_theta"]) == 2 and data[f"it{i}_theta"].shape[1] == 5 \
        else array_widths(n_joints, None)
    for name in ARRAY_FIELDS + METRIC_NAMES:
        key = f"it{i}_{name}"
        if key not in data:
            if name in OPTIONAL_FIELDS:
                kw[name] = None
                continue
            raise ResultFormatError(f"{path} lacks array {key!r}")
        a = data[key]
        if a.dtype.kind not in "fiu":
            raise _bad(path, f"array {key!r} has dtype {a.dtype}, expected real numbers")
        if name in METRIC_NAMES:
            if a.shape != (n_joints,):
                raise _bad(path, f"array {key!r} has shape {a.shape}, expected ({n_joints},)")
            if status == "ok" and not np.all(np.isfinite(a)):
                raise _bad(path, f"array {key!r} of trial {i} (status 'ok') is not finite: "
                           f"{a.tolist()}")
            kw[name] = a
            continue
        width = widths[name]
        good = a.ndim == 1 if width == 1 else (a.ndim == 2 and (width is None
                                                                 or a.shape[1] == width))
        if not good:
            want = "(n,)" if width == 1 else f"(n, {width if width is not None else 'w'})"
            raise _bad(path, f"array {key!r} has shape {a.shape}, expected {want}")
        if n is None:
            n = a.shape[0]
        elif a.shape[0] != n:
            raise _bad(path, f"array {key!r} has {a.shape[0]} samples, it{i}_t has {n}")
        kw[name] = a
    if status == "ok" and n != n_out:
        raise _bad(path, f"trial {i} (status 'ok') holds {n} samples, the scenario's output "
                   f"grid has {n_out}")
    if n is not None and n > n_out:
        raise _bad(path, f"trial {i} holds {n} samples, more than the scenario's output grid "
                   f"of {n_out}")
    return kw


def _rows_to_csv(rows: list[dict]) -> str:
    out = io.StringIO()
    if rows:
        w = csv.DictWriter(out, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return out.getvalue()
