"""Learning from a log: one trial recorded by a loop that ran elsewhere (a real arm, another
simulator) commits its learning update into a learned state (``pinilc learn``).

The log is what real controllers record per control period: the time since the trial began,
the measured positions and velocities and the command applied. It is replayed through the
controller's own :meth:`~pinilc.sim.runtime.ServoController.step` -- the same compiled law,
servo and learning update as every other use -- at each recorded sample, and the trial is
committed (:meth:`~pinilc.sim.runtime.ServoController.end_trial`). So learning from the log of
a trial is identical to having run the controller in that loop (tested bit for bit against the
simulator's own next-trial memory). The applied commands are not needed by the update (the laws
learn from the errors); they are compared with the commands the controller computes and the
largest difference is reported (a loop that saturated or overrode the command shows here).

Formats (one row per control sample, on the controller's time grid t_j = j T):

* CSV: a header ``t, q1..qn, qdot1..qdotn, u1..un``, each name optionally followed by its unit
  in brackets (``q1 [rad]``, ``u1 [N m]``), which must then be the controller's
  (:attr:`~pinilc.sim.runtime.ServoController.units`);
* NPZ: arrays ``t`` (N,), ``q``, ``qdot``, ``u`` (N, n), optionally ``units`` (a JSON text
  ``{"pos": [...], "vel": [...], "cmd": [...]}``).

A log whose time grid, joints or units do not match is refused, naming what differs.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import re
from pathlib import Path

import numpy as np

from pinilc.errors import InvalidParameterError, ResultFormatError

_NAME = re.compile(r"^\s*([A-Za-z_]+)(\d*)\s*(?:\[(.*)\])?\s*$")


@dataclasses.dataclass(frozen=True)
class TrialLog:
    """One recorded trial: times (N,), measured q, q' and applied commands (N, n), and the
    units given with them (None where the log gives none)."""

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    u: np.ndarray
    units: dict | None = None

    def write_csv(self, path) -> Path:
        """Write the log as CSV (with the units in the header when known)."""
        path = Path(path)
        n = self.q.shape[1]
        units = self.units or {}

        def name(base, i, kind):
            u = units.get(kind)
            return f"{base}{i + 1}" + (f" [{u[i]}]" if u else "")

        header = (["t [s]"] + [name("q", i, "pos") for i in range(n)]
                  + [name("qdot", i, "vel") for i in range(n)]
                  + [name("u", i, "cmd") for i in range(n)])
        with path.open("w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(header)
            for row in np.column_stack([self.t, self.q, self.qdot, self.u]):
                w.writerow([repr(float(x)) for x in row])
        return path


def read_log(path) -> TrialLog:
    """A :class:`TrialLog` from a CSV or NPZ file (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise InvalidParameterError("log", str(path), "an existing CSV or NPZ file")
    if path.suffix.lower() == ".npz":
        try:
            with np.load(path, allow_pickle=False) as f:
                missing = {"t", "q", "qdot", "u"} - set(f.files)
                if missing:
                    raise ResultFormatError(f"{path}: the log lacks {sorted(missing)}")
                units = json.loads(str(f["units"])) if "units" in f.files else None
                t, q, qd, u = (np.asarray(f[k], dtype=float) for k in ("t", "q", "qdot", "u"))
        except (OSError, ValueError) as e:
            raise ResultFormatError(f"{path}: not a readable NPZ log ({e})") from e
        return _checked(path, t, q, qd, u, units)
    with path.open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        raise ResultFormatError(f"{path}: a log needs a header and at least one row")
    cols: dict[str, list] = {}
    units: dict[str, dict] = {"pos": {}, "vel": {}, "cmd": {}}
    kinds = {"q": "pos", "qdot": "vel", "u": "cmd"}
    for c, head in enumerate(rows[0]):
        m = _NAME.match(head)
        if m is None or m.group(1) not in ("t", "q", "qdot", "u"):
            raise ResultFormatError(f"{path}: column {c + 1} {head!r} is not t, q<i>, qdot<i> "
                                    "or u<i> (optionally with a [unit])")
        base, idx, unit = m.group(1), m.group(2), m.group(3)
        cols.setdefault(base, []).append((int(idx) if idx else 0, c))
        if unit is not None and base in kinds:
            units[kinds[base]][int(idx)] = unit.strip()
    try:
        data = np.array([[float(x) for x in r] for r in rows[1:]], dtype=float)
    except ValueError as e:
        raise ResultFormatError(f"{path}: a value is not a number ({e})") from e

    def block(base):
        if base not in cols:
            raise ResultFormatError(f"{path}: no {base} column")
        idx = sorted(cols[base])
        return data[:, [c for _, c in idx]], [i for i, _ in idx]

    t = data[:, cols["t"][0][1]] if "t" in cols else None
    if t is None:
        raise ResultFormatError(f"{path}: no t column")
    (q, iq), (qd, iv), (u, iu) = block("q"), block("qdot"), block("u")
    n = q.shape[1]
    for name, ids in (("q", iq), ("qdot", iv), ("u", iu)):
        if ids != list(range(1, n + 1)):
            raise ResultFormatError(f"{path}: the {name} columns are numbered {ids}; expected "
                                    f"1..{n}")
    full = {k: [v.get(i + 1) for i in range(n)] for k, v in units.items()}
    given = {k: v for k, v in full.items() if any(x is not None for x in v)}
    return _checked(path, t, q, qd, u, given or None)


def _checked(path, t, q, qd, u, units) -> TrialLog:
    t = np.asarray(t, dtype=float).reshape(-1)
    N = t.size
    for name, a in (("q", q), ("qdot", qd), ("u", u)):
        if a.ndim != 2 or a.shape[0] != N:
            raise ResultFormatError(f"{path}: {name} has shape {a.shape}; expected ({N}, n)")
    if not (q.shape[1] == qd.shape[1] == u.shape[1]):
        raise ResultFormatError(f"{path}: q, qdot, u have {q.shape[1]}, {qd.shape[1]}, "
                                f"{u.shape[1]} joints")
    return TrialLog(t=t, q=np.asarray(q, float), qdot=np.asarray(qd, float),
                    u=np.asarray(u, float), units=units)


def check_log(ctrl, log: TrialLog, source="log") -> None:
    """Refuse a log whose joints, units or time grid do not match the controller's."""
    if log.q.shape[1] != ctrl.n:
        raise InvalidParameterError(source, f"{log.q.shape[1]} joints",
                                    f"{ctrl.n} joints (the controller's robot)")
    if log.units:
        for kind, given in log.units.items():
            want = ctrl.units.get(kind)
            for i, (a, b) in enumerate(zip(given, want or ())):
                if a is not None and a != b:
                    raise InvalidParameterError(
                        source, f"{kind} unit of joint {i + 1} = {a!r}",
                        f"{b!r} (the controller's {kind} unit in coordinate "
                        f"{ctrl.nominal.coordinate!r})")
    T = ctrl.period
    j = np.rint(log.t / T)
    off = np.abs(log.t - j * T)
    if not np.all(np.isfinite(log.t)) or np.any(off > 1e-6 * T + 1e-12):
        i = int(np.argmax(~np.isfinite(off) | (off > 1e-6 * T + 1e-12)))
        raise InvalidParameterError(source, f"t[{i}] = {log.t[i]!r}",
                                    f"the controller's grid t_j = j T, T = {T:g} s")
    if np.any(np.diff(j) <= 0):
        i = int(np.argmax(np.diff(j) <= 0)) + 1
        raise InvalidParameterError(source, f"t[{i}] = {log.t[i]!r}", "increasing times")
    if j[0] < 0 or j[-1] >= ctrl.samples:
        raise InvalidParameterError(source, f"times {log.t[0]:g} .. {log.t[-1]:g} s",
                                    f"within the trial, 0 .. {(ctrl.samples - 1) * T:g} s")


def learn_from_log(ctrl, log: TrialLog, source="log") -> dict:
    """Commit the learning update of the recorded trial ``log`` into ``ctrl`` (a
    :class:`~pinilc.sim.runtime.ServoController`). Returns ``dict(report=TrialReport,
    max_command_difference=...)`` (the largest |u_logged - u_controller| per joint)."""
    check_log(ctrl, log, source)
    ctrl.start_trial()
    diff = np.zeros(ctrl.n)
    try:
        for t, q, qd, u in zip(log.t, log.q, log.qdot, log.u):
            mine = ctrl.step(float(t), q, qd)
            diff = np.maximum(diff, np.abs(np.asarray(u) - mine))
    except BaseException:
        ctrl.abort_trial()
        raise
    return dict(report=ctrl.end_trial(), max_command_difference=diff)


def memory_table(ctrl) -> tuple[list[str], np.ndarray]:
    """(column names, rows) of the committed memory on the controller's sample grid: t, then
    the law's memory columns (eq. (7): theta; Arimoto: the feed-forward command per joint;
    the regressor ILC: its memory)."""
    mem, _ = ctrl.committed()
    rows = np.arange(ctrl.samples) * ctrl.hold
    t = rows * ctrl.scenario.dt
    names = ["t [s]"] + [f"m{i + 1}" for i in range(mem.shape[1])]
    return names, np.column_stack([t, mem[rows]])


__all__ = ["TrialLog", "check_log", "learn_from_log", "memory_table", "read_log"]
