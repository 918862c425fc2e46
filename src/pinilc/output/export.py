"""Time series of an :class:`~pinilc.sim.results.experiment.Experiment` for other tools: CSV,
MATLAB, pandas.

:meth:`Experiment.save <pinilc.sim.results.experiment.Experiment.save>` keeps pinilc's own format
(npz and metrics); the functions here write the stored samples of every trial in formats that
spreadsheets, MATLAB/Simulink (the paper's environment) and pandas read directly.

Columns
-------
One row per stored sample of a trial (the scenario's ``output_rate``), in this order:
``iteration``, ``t [s]``, then for j = 1..3 ``q{j}``, ``v{j}``, ``qd{j}``, ``vd{j}``,
``e{j}``, ``edot{j}``, ``tau{j}``, then ``motor_torque [N m]``, ``nut_force [N]``,
``lambda [-]`` and, where the trials carry them, ``edot_law{j}``, ``sigma{j} [-]`` and
``theta_{k}`` (k = 1..5). Every header gives its unit in brackets: joint 1's position and
velocity are in the experiment's joint-1 coordinate (rad and rad/s of screw rotation for
``screw_angle``, m and m/s of nut travel otherwise); joints 2-3 in rad and rad/s; ``tau1`` is
the motor torque [N m] through the screw or the nut force [N] in ``direct``, ``tau2``,
``tau3`` [N m]. The components of theta (eq. (7)) multiply columns of phi with different
units per row, so their header says ``[eq. (7)]`` instead of a unit. ``lambda`` is NaN in
``direct`` (no screw). Floats are written with ``repr`` (they read back bit for bit).

Functions
---------
``time_series(experiment)``
    ``{header: numpy array}`` of the long table (all iterations stacked).
``to_csv(experiment, directory, per_iteration=False)``
    ``timeseries.csv`` (long table), or ``timeseries_it{i}.csv`` per iteration (the same
    columns without ``iteration``).
``to_mat(experiment, path)``
    A MATLAB ``.mat`` file (v5, :func:`scipy.io.savemat`); see :func:`to_mat` for its layout.
``to_pandas(experiment)``
    A tidy DataFrame (iteration, t, quantity, joint, value, unit); needs pandas.

Every file is written atomically (:mod:`pinilc.files`).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from pinilc.errors import (
    InvalidParameterError,
    OptionalDependencyError,
    OutputError,
    ResultFormatError,
)
from pinilc.files import atomic_open, atomic_write
from pinilc.model.plant import joint1_units

#: Schema name written into the ``.mat`` file.
MAT_SCHEMA = "pinilc.timeseries/1"
#: File name of the long CSV table; per-iteration files are ``timeseries_it{i}.csv``.
CSV_NAME = "timeseries.csv"
#: Header text of theta's components, whose units differ per row of phi (eq. (7)).
THETA_UNIT = "eq. (7)"

# (field of Trial, column stem, kind): kind is "pos", "vel" or "cmd" (per joint), or a unit
_JOINT_FIELDS = (("q", "q", "pos"), ("v", "v", "vel"), ("qd", "qd", "pos"),
                 ("vd", "vd", "vel"), ("e", "e", "pos"), ("edot", "edot", "vel"),
                 ("tau", "tau", "cmd"))
_SCALAR_FIELDS = (("motor_torque", "motor_torque", "N m"), ("nut_force", "nut_force", "N"),
                  ("lam", "lambda", "-"))
_OPTIONAL_JOINT_FIELDS = (("edot_law", "edot_law", "vel"), ("sigma", "sigma", "-"))


def _coordinate(experiment) -> str:
    return getattr(experiment.scenario, "coordinate", "screw_angle")


def joint_units(coordinate: str) -> dict[str, tuple[str, str, str]]:
    """Units of joints 1-3 for the kinds "pos", "vel", "cmd" in a joint-1 coordinate.

    Parameters
    ----------
    coordinate : {"screw_angle", "nut_position", "direct"}

    Returns
    -------
    dict
        e.g. ``{"pos": ("rad", "rad", "rad"), "vel": (...), "cmd": ("N m", "N m", "N m")}``
        for ``screw_angle``.
    """
    if coordinate not in ("screw_angle", "nut_position", "direct"):
        raise InvalidParameterError("coordinate", coordinate,
                                    "one of 'screw_angle', 'nut_position', 'direct'")
    pos, vel = joint1_units(coordinate)
    cmd = "N" if coordinate == "direct" else "N m"
    return {"pos": (pos, "rad", "rad"), "vel": (vel, "rad/s", "rad/s"),
            "cmd": (cmd, "N m", "N m")}


def _units(experiment) -> dict:
    """Per-joint units of an experiment: the paper's arm by its joint-1 coordinate, another
    robot by its joint kinds."""
    sc = experiment.scenario
    if getattr(sc, "paper_robot", True):
        return joint_units(_coordinate(experiment))
    from pinilc.model.plant import coordinate_units

    robot = sc.load_robot()
    return coordinate_units(robot.joint_kinds, sc.screw_index, sc.coordinate)


def _trials(experiment) -> list:
    trials = list(getattr(experiment, "trials", None) or [])
    if not trials:
        raise InvalidParameterError("experiment", f"{len(trials)} trials",
                                    "an Experiment holding at least one trial")
    return trials


def _field(trial, name: str, k: int, width: int | None) -> np.ndarray:
    """``trial.<name>`` as float (k,) or (k, width); NaN if the trial lacks it."""
    value = getattr(trial, name, None)
    shape = (k,) if width is None else (k, width)
    if value is None:
        return np.full(shape, np.nan)
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ResultFormatError(f"iteration {trial.iteration}: `{name}` has shape {arr.shape}, "
                                f"expected {shape} (as many samples as `t`)")
    return arr


def _columns(experiment) -> list[tuple[str, str, str, int | None, int | None]]:
    """(header, Trial field, unit, joint or None, column index or None), in table order."""
    trials = _trials(experiment)
    units = _units(experiment)
    nj = len(units["pos"])
    cols = []
    for name, stem, kind in _JOINT_FIELDS:
        cols += [(f"{stem}{j + 1}", name, units[kind][j], j + 1, j) for j in range(nj)]
    cols += [(stem, name, unit, 1, None) for name, stem, unit in _SCALAR_FIELDS]
    for name, stem, kind in _OPTIONAL_JOINT_FIELDS:
        if any(getattr(tr, name, None) is not None for tr in trials):
            cols += [(f"{stem}{j + 1}", name, kind if kind == "-" else units[kind][j], j + 1, j)
                     for j in range(nj)]
    thetas = [np.asarray(tr.theta) for tr in trials if getattr(tr, "theta", None) is not None]
    if thetas:
        n = thetas[0].shape[1]
        cols += [(f"theta_{c + 1}", "theta", THETA_UNIT, None, c) for c in range(n)]
    return cols


def _trial_block(trial, cols) -> dict[str, np.ndarray]:
    """``{"t": ..., header stem: column}`` of one trial, columns as listed by :func:`_columns`."""
    t = np.asarray(trial.t, dtype=float)
    if t.ndim != 1:
        raise ResultFormatError(f"iteration {trial.iteration}: `t` has shape {t.shape}, "
                                "expected (K,)")
    widths: dict[str, int | None] = {}
    for _, name, _, _, index in cols:
        widths[name] = None if index is None else max(widths.get(name) or 0, index + 1)
    fields = {name: _field(trial, name, t.size, width) for name, width in widths.items()}
    out = {"t": t}
    for stem, name, _, _, index in cols:
        out[stem] = fields[name] if index is None else fields[name][:, index]
    return out


def header(name: str, unit: str) -> str:
    """Column header with its unit in brackets: ``"q1 [rad]"``."""
    return f"{name} [{unit}]"


def time_series(experiment) -> dict[str, np.ndarray]:
    """The long table of every stored sample of every trial, as ``{header: array}``.

    Parameters
    ----------
    experiment : Experiment
        Any experiment holding at least one trial.

    Returns
    -------
    dict
        Ordered as in the module docstring: ``"iteration"`` (int), ``"t [s]"`` and one float
        array per column, all of the same length (the sum of the trials' sample counts).
    """
    cols = _columns(experiment)
    blocks = [_trial_block(tr, cols) for tr in _trials(experiment)]
    table = {"iteration": np.concatenate([np.full(b["t"].size, tr.iteration, dtype=np.int64)
                                          for b, tr in zip(blocks, experiment.trials,
                                                           strict=True)]),
             header("t", "s"): np.concatenate([b["t"] for b in blocks])}
    for name, _, unit, _, _ in cols:
        table[header(name, unit)] = np.concatenate([b[name] for b in blocks])
    return table


def _csv_text(table: dict[str, np.ndarray]) -> str:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(list(table))
    columns = [a.tolist() for a in table.values()]
    for row in zip(*columns, strict=True):
        w.writerow([repr(x) if isinstance(x, float) else x for x in row])
    return out.getvalue()


def to_csv(experiment, directory, *, per_iteration: bool = False) -> list[Path]:
    """Write the time series as CSV into ``directory`` (created if needed), or, for a path
    ending in ``.csv`` that is not a directory, the long table into that file.

    Parameters
    ----------
    experiment : Experiment
    directory : str or os.PathLike
        Target directory, or a ``.csv`` file for the long table.
    per_iteration : bool
        False: one long table :data:`CSV_NAME` with an ``iteration`` column. True: one file
        ``timeseries_it{i}.csv`` per trial, without the ``iteration`` column.

    Returns
    -------
    list of pathlib.Path
        The files written.

    Raises
    ------
    OutputError
        If the directory or a file cannot be written (read-only disk, permissions, full disk).
    """
    if not isinstance(per_iteration, bool):
        raise InvalidParameterError("per_iteration", per_iteration, "True or False")
    d = Path(directory)
    if d.suffix.lower() == ".csv" and not d.is_dir():
        if per_iteration:
            raise InvalidParameterError("directory", str(directory), "a directory for "
                                        "per_iteration=True (one file per trial), not a .csv "
                                        "file")
        return [atomic_write(d, _csv_text(time_series(experiment)))]
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(d, f"cannot be created: {e.strerror or e}") from e
    table = time_series(experiment)
    if not per_iteration:
        return [atomic_write(d / CSV_NAME, _csv_text(table))]
    written = []
    its = table["iteration"]
    for tr in _trials(experiment):
        sel = its == tr.iteration
        part = {k: v[sel] for k, v in table.items() if k != "iteration"}
        written.append(atomic_write(d / f"timeseries_it{tr.iteration}.csv", _csv_text(part)))
    return written


def to_mat(experiment, path) -> Path:
    """Write the experiment as a MATLAB ``.mat`` file (format 5, readable by ``load``).

    Layout (``S = load(path)``):

    * ``S.schema`` = ``'pinilc.timeseries/1'``, ``S.coordinate``, ``S.status``, ``S.message``,
      ``S.seed``, ``S.engine``, ``S.plant`` (:class:`~pinilc.sim.results.experiment.Experiment`'s),
      ``S.scenario`` (the scenario as TOML text, if available);
    * ``S.trials`` -- a 1 x n cell array; ``S.trials{i}`` is a struct with ``iteration``,
      ``status``, ``message``, ``disturbance_amplitude``, ``t`` (K x 1) and one field per
      Trial array: ``q``, ``v``, ``qd``, ``vd``, ``e``, ``edot``, ``tau`` (K x 3),
      ``motor_torque``, ``nut_force``, ``lambda`` (K x 1), and ``edot_law``, ``sigma``
      (K x 3), ``theta`` (K x 5) where the trial carries them; the full-rate metrics
      ``max_abs_e``, ``max_abs_edot``, ``rms_e``, ``rms_edot`` (1 x 3);
    * ``S.units`` -- a struct with the unit of each field, a 1 x 3 cell for per-joint fields
      (e.g. ``S.units.q = {'rad', 'rad', 'rad'}``).

    Parameters
    ----------
    experiment : Experiment
    path : str or os.PathLike
        Target file (``.mat``); its directory must exist.

    Returns
    -------
    pathlib.Path
    """
    from scipy.io import savemat

    trials = _trials(experiment)
    coordinate = _coordinate(experiment)
    units = _units(experiment)
    nj = len(units["pos"])
    unit_struct: dict[str, object] = {"t": "s"}
    for _, stem, kind in _JOINT_FIELDS:
        unit_struct[stem] = np.array(units[kind], dtype=object)
    for _, stem, unit in _SCALAR_FIELDS:
        unit_struct[stem] = unit
    for _, stem, kind in _OPTIONAL_JOINT_FIELDS:
        unit_struct[stem] = np.array((kind,) * nj if kind == "-" else units[kind], dtype=object)
    unit_struct["theta"] = THETA_UNIT
    unit_struct["max_abs_e"] = unit_struct["rms_e"] = unit_struct["e"]
    unit_struct["max_abs_edot"] = unit_struct["rms_edot"] = unit_struct["edot"]

    cells = np.empty((1, len(trials)), dtype=object)
    for i, tr in enumerate(trials):
        t = np.asarray(tr.t, dtype=float)
        k = t.size
        s: dict[str, object] = {"iteration": int(tr.iteration), "status": tr.status,
                                "message": tr.message,
                                "disturbance_amplitude": float(tr.disturbance_amplitude),
                                "t": t.reshape(k, 1)}
        for name, stem, _ in _JOINT_FIELDS:
            s[stem] = _field(tr, name, k, nj)
        for name, stem, _ in _SCALAR_FIELDS:
            s[stem] = _field(tr, name, k, None).reshape(k, 1)
        for name, stem, _ in _OPTIONAL_JOINT_FIELDS:
            if getattr(tr, name, None) is not None:
                s[stem] = _field(tr, name, k, nj)
        if getattr(tr, "theta", None) is not None:
            theta = np.asarray(tr.theta, dtype=float)
            s["theta"] = _field(tr, "theta", k, theta.shape[1] if theta.ndim == 2 else 1)
        for metric in ("max_abs_e", "max_abs_edot", "rms_e", "rms_edot"):
            s[metric] = np.asarray(getattr(tr, metric), dtype=float).reshape(1, -1)
        cells[0, i] = s
    to_toml = getattr(experiment.scenario, "to_toml", None)
    data = {"schema": MAT_SCHEMA, "coordinate": coordinate, "status": experiment.status,
            "message": experiment.message, "seed": int(experiment.seed),
            "engine": str(experiment.engine),
            "plant": str(experiment.plant), "units": unit_struct, "trials": cells}
    if to_toml is not None:
        data["scenario"] = to_toml()
    path = Path(path)
    with atomic_open(path, "wb") as fh:
        savemat(fh, data, do_compression=True, oned_as="column")
    return path


def to_pandas(experiment):
    """The time series as a tidy :class:`pandas.DataFrame`, one row per value.

    Columns: ``iteration`` (int), ``t`` [s], ``quantity`` (the column stem: ``"q"``,
    ``"edot"``, ``"motor_torque"``, ``"lambda"``, ``"theta_1"``...), ``joint`` (1..3; 1 for
    the joint-1 scalars motor_torque, nut_force, lambda; missing (``<NA>``) for theta),
    ``value`` (float) and ``unit`` (as in the CSV headers).

    Raises
    ------
    OptionalDependencyError
        If pandas is not installed (extra ``pandas``).
    """
    try:
        import pandas as pd
    except ImportError as e:
        raise OptionalDependencyError("pandas", "pandas", "to_pandas") from e
    cols = _columns(experiment)
    trials = _trials(experiment)
    blocks = [_trial_block(tr, cols) for tr in trials]
    frames = []
    for (name, field, unit, joint, _) in cols:
        stem = name.rstrip("0123456789") if field != "theta" else name
        values = np.concatenate([b[name] for b in blocks])
        frames.append(pd.DataFrame({
            "iteration": np.concatenate([np.full(b["t"].size, tr.iteration, dtype=np.int64)
                                         for b, tr in zip(blocks, trials, strict=True)]),
            "t": np.concatenate([b["t"] for b in blocks]),
            "quantity": stem,
            "joint": pd.array([joint] * values.size, dtype="Int64"),
            "value": values,
            "unit": unit,
        }))
    return pd.concat(frames, ignore_index=True)


__all__ = ["CSV_NAME", "MAT_SCHEMA", "THETA_UNIT", "header", "joint_units", "time_series",
           "to_csv", "to_mat", "to_pandas"]
