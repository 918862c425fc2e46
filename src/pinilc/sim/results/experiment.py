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
    The scenario that produced the result (loadable with ``Scenario.from_toml``); a URDF
    ``robot`` or a trajectory file it names is the copy in the result (below).
``input_robot.urdf``, ``input_trajectory.csv`` / ``.npz``
    Copies of the robot's URDF and of the trajectory file, when the scenario names files
    (:mod:`pinilc.sim.results.files`; the meshes a URDF names are listed by SHA-256 only).
``summary.json``
    ``{"schema": "pinilc.experiment/2", "run_id", "status", "message", "seed", "wall_time",
    "engine", "plant", "external_plant", "iterations", "trial_meta": [{"iteration",
    "status", "message", "steps", "disturbance_amplitude"}...]}``: ``plant`` what simulated
    the plant (one of :data:`KNOWN_PLANTS`, or the name of a plant of the user's with
    ``external_plant`` true), ``engine`` the engine of pinilc's dynamics (one of
    :data:`ENGINE_NAMES`; null when not recorded). Results saved before ``plant`` was written
    held what simulated the plant under ``engine``; they load with that as ``plant`` (and as
    ``engine`` when it names an engine, else None).
``manifest.json``
    Every other file's SHA-256 and size and the run id they share. Written last.

The files are written into a new directory beside the target, which then replaces the target
as a whole (:func:`pinilc.files.replace_dir`): an interrupted or failed save never leaves a
half-written file under a final name, nor a mix of old and new files. :meth:`Experiment.load`
checks the manifest (an edited file or one from another run is refused), reads nothing from
outside the result, reads each array's header before its data, checks what it reads and raises
:class:`~pinilc.errors.ResultFormatError` naming the file and the problem. Results of format
``pinilc.experiment/1`` (no manifest) still load when their scenario names no file outside
them; otherwise they are refused with a message naming the format.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import re
import shutil
import stat
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pinilc.errors import (
    InvalidParameterError,
    OutputError,
    ResultFormatError,
)
from pinilc.files import (
    atomic_open,
    check_output_dir,
    is_temp_name,
    output_lock,
    remove_stale,
    replace_dir,
    temp_dir_beside,
)
from pinilc.files import atomic_write as _atomic_write
from pinilc.model.plant import joint1_units
from pinilc.sim.results import files as rf
from pinilc.sim.results.load import (  # the loading checks and the layout's names
    ARRAY_FIELDS,
    ARRAY_WIDTHS,
    ENGINE_NAMES,
    FINITE_FIELDS,
    KNOWN_PLANTS,
    METRIC_NAMES,
    METRICS_SCHEMA,
    OPTIONAL_FIELDS,
    Q_LIMIT,
    RESULT_FILES,
    STATUSES,
    SUMMARY_SCHEMA,
    SUMMARY_SCHEMA_1,
    V_LIMIT,
    _bad,
    _check_counts,
    _check_values,
    _Expect,
    _read_scenario,
    _read_summary,
    _summary_version,
    _trial_arrays,
    array_widths,
)


# --------------------------------------------------------------------------- metrics
def metric_sums(e, ed) -> np.ndarray:
    """The running record (4, n) of the errors ``e``, ``ed`` (N, n), taken in order: max|e|,
    max|e'|, the sums of e^2 and e'^2, as the compiled step keeps it
    (:func:`pinilc.sim.kernel.step.errors`: a maximum from 0 that a NaN does not enter, sums added
    one sample after the other), equal to it to the bit on the same errors."""
    e, ed = (np.asarray(x, dtype=float) for x in (e, ed))
    e, ed = (x[:, None] if x.ndim == 1 else x for x in (e, ed))
    out = np.zeros((4, e.shape[1]))
    if len(e):
        out[0] = np.fmax.reduce(np.abs(e), axis=0, initial=0.0)
        out[1] = np.fmax.reduce(np.abs(ed), axis=0, initial=0.0)
        out[2] = np.cumsum(e * e, axis=0)[-1]  # in order (numpy's sum pairs terms)
        out[3] = np.cumsum(ed * ed, axis=0)[-1]
    return out


def metrics_from_sums(sums, count: int) -> dict:
    """The metrics (:data:`METRIC_NAMES`: max|e|, max|e'|, RMS of e and e', per joint) of a
    running record (:func:`metric_sums`) over ``count`` samples (at least 1), as the compiled
    :func:`pinilc.sim.kernel.step.finish` writes them: RMS = sqrt(sum / count)."""
    m = np.asarray(sums, dtype=float)
    count = max(1, int(count))
    return {"max_abs_e": m[0].copy(), "max_abs_edot": m[1].copy(),
            "rms_e": np.sqrt(m[2] / count), "rms_edot": np.sqrt(m[3] / count)}


def trial_metrics(e, ed) -> dict:
    """The metrics of a trial's errors ``e``, ``ed`` (N, n) over its N samples: the one
    definition every form computes (the compiled step's :func:`pinilc.sim.kernel.step.errors` and
    :func:`~pinilc.sim.kernel.step.finish`,
    :meth:`pinilc.sim.runtime.controller.ServoController.end_trial`,
    :func:`pinilc.sim.runtime.loop.run_loop` on another plant), equal to each to the bit."""
    return metrics_from_sums(metric_sums(e, ed), len(e))


@dataclass
class Trial:
    """One iteration (trial) of an experiment, on the decimated output grid.

    Arrays are in the scenario's joint-1 coordinate; see :mod:`pinilc.sim.results.experiment` for
    units. Metrics (``max_abs_e`` ...) are over every plant step of the trial, not over the stored
    samples: at the full integration rate for a simulated trial
    (:func:`~pinilc.sim.simulate.run_experiment`, and :func:`~pinilc.sim.runtime.loop.run_loop` on a
    :class:`~pinilc.sim.runtime.loop.BuiltinPlant`). A :func:`~pinilc.sim.runtime.loop.run_loop` on
    another plant (MuJoCo, Drake, the user's) sees the plant only at the controller's samples: there
    they are over those samples, equal to the bit to the trial's
    :class:`~pinilc.sim.runtime.controller.TrialReport` (``max_abs_e_samples`` ...) when the
    controller takes the measurement as given (no ``encoder_counts``: the report's errors are of
    what the controller measured). Each is :func:`trial_metrics`'s definition.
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
    """All trials of one experiment plus the scenario that made them.

    ``engine`` is the engine of pinilc's dynamics that ran the controller (and pinilc's own
    plant): "compiled" or "pinocchio" (None for a result saved before it was recorded apart
    from the plant); ``plant`` is what simulated the plant: the engine for pinilc's own plant,
    else "mujoco", "drake" or the name of a plant of the user's (default: the engine).
    """

    scenario: object
    trials: list[Trial] = field(default_factory=list)
    status: str = "ok"
    message: str = ""
    seed: int = 0
    wall_time: float = 0.0
    engine: str | None = "pinocchio"
    plant: str | None = None

    def __post_init__(self):
        if self.plant is None:
            self.plant = self.engine

    @property
    def ok(self) -> bool:
        """True when every trial ran to its end (status "ok"), as :attr:`Trial.ok`."""
        return self.status == "ok"

    @property
    def success(self) -> bool:
        """Deprecated name of :attr:`ok`."""
        warnings.warn("Experiment.success is deprecated; use Experiment.ok", DeprecationWarning,
                      stacklevel=2)
        return self.ok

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
        with output_lock(d, name=str(directory)):
            state = result_dir_state(d)[0] if state == "absent" else state
            remove_stale(d.parent, d.name)
            tmp = temp_dir_beside(d)
            try:
                if state in ("result", "empty"):
                    with contextlib.suppress(OSError):  # keep the directory's permissions
                        os.chmod(tmp, stat.S_IMODE(d.stat().st_mode))
                try:
                    self._write_files(tmp)
                except (OSError, shutil.Error) as e:
                    if isinstance(e, OutputError):
                        raise
                    raise OutputError(d, f"cannot be written: {e}") from e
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
        run_id = rf.new_run_id()
        changes, inputs = rf.copy_inputs(self.scenario, d)
        arrays = {"run_id": np.array(run_id)}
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
        metrics_doc = {"schema": METRICS_SCHEMA, "run_id": run_id, "coordinate": coordinate,
                       "units": units, "rows": rows}
        _atomic_write(d / "metrics.json", json.dumps(metrics_doc, indent=1).encode())
        to_toml = getattr(self.scenario, "to_toml", None)
        if to_toml is not None:
            text = _with_copies(to_toml(), changes)
            _atomic_write(d / "scenario.toml", f"{rf.RUN_ID_LINE}{run_id}\n{text}".encode())
        summary = {
            "schema": SUMMARY_SCHEMA, "run_id": run_id, "status": self.status,
            "message": self.message, "seed": int(self.seed), "wall_time": float(self.wall_time),
            "engine": self.engine, "plant": self.plant,
            "external_plant": self.plant not in KNOWN_PLANTS,
            "iterations": self.iterations,
            "trial_meta": [{"iteration": tr.iteration, "status": tr.status, "message": tr.message,
                            "steps": int(tr.steps),
                            "disturbance_amplitude": float(tr.disturbance_amplitude)}
                           for tr in self.trials],
        }
        _atomic_write(d / "summary.json", json.dumps(summary, indent=1).encode())
        rf.write_manifest(d, run_id, inputs)

    @classmethod
    def load(cls, directory) -> Experiment:
        """Read a directory written by :meth:`save`, checking it on the way.

        Checked, before any array is read: ``manifest.json`` lists every file with the size
        and SHA-256 it has (a file edited or from another run is refused, naming which);
        ``summary.json`` is an object of schema ``pinilc.experiment/2`` with every key of the
        right type (statuses from :data:`STATUSES`, ``wall_time`` >= 0, ``plant`` one of
        :data:`KNOWN_PLANTS` or a plant name marked ``external_plant``, ``engine`` one of
        :data:`ENGINE_NAMES` or null; a summary without ``plant``, saved before it was
        written: ``engine`` one of :data:`KNOWN_PLANTS` or such a name), ``trial_meta``
        numbered 1..n with n = ``iterations`` (all of the scenario's iterations when the status
        is "ok", the last trial's status equal to the experiment's), ``steps`` = the scenario's
        (or its controller samples) for a trial that ran to its end and at most that
        otherwise; ``scenario.toml`` is a valid
        scenario whose files are the copies in the result. Then ``trials.npz``: each array's
        header first (shape and dtype against the summary and the scenario: the output grid's
        samples for a trial that ran to its end, at most the samples of its ``steps`` otherwise, the
        widths of :func:`array_widths`; no more bytes are decompressed than that), no arrays of
        unlisted trials; the time increasing on the output grid; for trials with status "ok"
        finite arrays (:data:`FINITE_FIELDS`), e = q_d - q and e' = q'_d - q' to round-off,
        the state inside the simulator's divergence bounds and the stored max |e|, max |e'|
        within the full-rate metrics; ``metrics.json`` and ``metrics.csv`` equal to the
        trials' metrics and statuses, to the last bit.

        Results of format ``pinilc.experiment/1`` (before the manifest) load with the same
        data checks when their scenario names no file; otherwise they are refused.

        Raises
        ------
        ResultFormatError
            Naming the file and the problem; never a partial load.
        """
        d = Path(directory)
        if not d.is_dir():
            raise ResultFormatError(f"{d} is not a directory holding a pinilc result "
                                    "(expected summary.json, trials.npz, scenario.toml)")
        for name in ("summary.json", "trials.npz", "scenario.toml"):
            if not (d / name).is_file():
                raise ResultFormatError(f"{d} is not a complete pinilc result: {name} is missing")
        version = _summary_version(d / "summary.json")
        if version == 2:
            manifest = rf.read_manifest(d)
            rf.check_manifest(d, manifest, ("summary.json", "trials.npz", "scenario.toml"))
        summary = _read_summary(d / "summary.json", version)
        if version == 2 and summary["run_id"] != manifest["run_id"]:
            raise _bad(d / "summary.json", f"is of run {summary['run_id']}, the manifest of "
                       f"run {manifest['run_id']}: the files do not belong together")
        scenario = _read_scenario(d, version)
        _check_counts(d / "summary.json", summary, scenario)
        n_out = -(-scenario.n_steps // scenario.output_stride)
        expect = _Expect(d / "trials.npz", summary, scenario, n_out, version)
        data = rf.read_arrays(d / "trials.npz", expect)
        if version == 2:
            got = str(data.pop("run_id", ""))
            if got != summary["run_id"]:
                raise _bad(d / "trials.npz", f"is of run {got or '(none)'}, the summary of run "
                           f"{summary['run_id']}: the files do not belong together")
        trials = []
        for meta in summary["trial_meta"]:
            i = meta["iteration"]
            kw = _trial_arrays(d / "trials.npz", data, i, meta["status"], n_out,
                               scenario.n_joints)
            _check_values(d / "trials.npz", i, meta["status"], kw, scenario)
            trials.append(Trial(iteration=i, disturbance_amplitude=meta["disturbance_amplitude"],
                                status=meta["status"], message=meta["message"],
                                steps=meta["steps"], **kw))
        return cls(scenario=scenario, trials=trials, status=summary["status"],
                   message=summary["message"], seed=summary["seed"],
                   wall_time=summary["wall_time"], engine=summary["engine"],
                   plant=summary["plant"])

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
    return isinstance(doc, dict) and doc.get("schema") in (SUMMARY_SCHEMA, SUMMARY_SCHEMA_1)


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
        (d / rf.MANIFEST).unlink(missing_ok=True)
        (d / "summary.json").unlink(missing_ok=True)
        last = {"summary.json": 1, rf.MANIFEST: 2}
        for name in sorted(os.listdir(tmp), key=lambda n: last.get(n, 0)):
            os.replace(tmp / name, d / name)
        tmp.rmdir()
    except OSError as e:
        raise OutputError(d, f"cannot be written: {e.strerror or e}") from e
    remove_stale(d)


# --------------------------------------------------------------------------- load checks
def _with_copies(text: str, changes: dict) -> str:
    """The scenario's TOML text with the file keys naming the copies in the result."""
    from pinilc.sim.scenario.toml import toml_value

    for key, value in changes.items():
        text = re.sub(rf"(?m)^{key} = .*$", lambda m, k=key, v=value:
                      f"{k} = {toml_value(v)}  # the copy in this result", text)
    return text


def _rows_to_csv(rows: list[dict]) -> str:
    out = io.StringIO()
    if rows:
        w = csv.DictWriter(out, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return out.getvalue()


#: the public names (the layout's constants live in :mod:`pinilc.sim.results.load` with the
#: checks that use them, and are re-exported here)
__all__ = ["ARRAY_FIELDS", "ARRAY_WIDTHS", "ENGINE_NAMES", "Experiment", "FINITE_FIELDS",
           "KNOWN_PLANTS", "METRIC_NAMES", "OPTIONAL_FIELDS", "Q_LIMIT", "STATUSES",
           "SUMMARY_SCHEMA", "SUMMARY_SCHEMA_1", "Trial", "V_LIMIT", "array_widths",
           "check_result_dir", "metric_sums", "metrics_from_sums", "result_dir_state",
           "trial_metrics"]


def __getattr__(name):
    if name == "KNOWN_ENGINES":
        warnings.warn("pinilc.sim.results.experiment.KNOWN_ENGINES is deprecated; use "
                      "KNOWN_PLANTS (what may simulate a plant) or ENGINE_NAMES (pinilc's "
                      "engines)",
                      DeprecationWarning, stacklevel=2)
        return KNOWN_PLANTS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
