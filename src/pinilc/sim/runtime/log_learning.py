"""Learning from a log: one trial recorded by a loop that ran elsewhere (a real arm, another
simulator) commits its learning update into a learned state (``pinilc learn``).

The log is what real controllers record per control period: the time since the trial began,
the measured positions and velocities and the command applied. It is replayed through the
controller's own :meth:`~pinilc.sim.runtime.controller.ServoController.step` -- the same compiled
law, servo and learning update as every other use -- at each recorded sample, and the trial is
committed (:meth:`~pinilc.sim.runtime.controller.ServoController.end_trial`). So learning from the
log of a trial is identical to having run the controller in that loop (tested bit for bit against
the simulator's own next-trial memory). The applied commands are not needed by the update (the laws
learn from the errors); they are compared with the commands the controller computes and the
largest difference is reported (a loop that saturated or overrode the command shows here).

Formats (one row per control sample, on the controller's time grid t_j = j T):

* CSV: a header ``t, q1..qn, v1..vn, u1..un``, each name optionally followed by its unit
  in brackets (``q1 [rad]``, ``u1 [N m]``), which must then be the controller's
  (:attr:`~pinilc.sim.runtime.controller.ServoController.units`);
* NPZ: arrays ``t`` (N,), ``q``, ``v``, ``u`` (N, n), optionally ``units`` (a JSON text
  ``{"pos": [...], "vel": [...], "cmd": [...]}``).

The velocity columns may also be named ``qdot1..qdotn`` (the array ``qdot``), as logs written
before ``v`` was pinilc's name are; a log naming both is refused. :meth:`TrialLog.write_csv`
writes ``v``.

A log whose time grid, joints or units do not match is refused, naming what differs.

**Reading in bounded memory.** A CSV is read line by line (:mod:`csv`), its header checked
before any data, up to a row limit: the controller's samples per trial plus
:data:`LOG_ROW_MARGIN` when :func:`read_log` is given the controller, else
:data:`MAX_LOG_NUMBERS` numbers in all. The file's size is checked against what that many
rows can take (:data:`CHARS_PER_NUMBER` characters a number) before the data are read. An NPZ's
``.npy`` headers are read first (:func:`pinilc.sim.results.files.read_arrays`), so no more than
the accepted shapes are decompressed. A UTF-8 byte-order mark and blank lines at the end are
accepted. Every malformed log is one pinilc error: :class:`~pinilc.errors.ResultFormatError`
for damaged or foreign content (not UTF-8, not CSV or NPZ, a repeated column, a complex, a
non-finite or a missing number, naming its column and row),
:class:`~pinilc.errors.InvalidParameterError` for wrong values (``units``),
:class:`~pinilc.errors.ResourceLimitError` beyond a size limit.

**Units.** Units the log declares must be the controller's. When it does not declare them all,
:func:`learn_from_log` refuses a log whose commands disagree with the controller's by more than
``units_factor`` times their size (medians over samples and joints): a log probably recorded in
other units (``force=True`` learns it anyway).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
import struct
import warnings
from pathlib import Path

import numpy as np

from pinilc.errors import (
    InvalidParameterError,
    ResourceLimitError,
    ResultFormatError,
)

_NAME = re.compile(r"^\s*([A-Za-z_]+)(\d*)\s*(?:\[([^\[\]]*)\])?\s*$")
#: rows a log may hold beyond the controller's samples per trial (check_log then names the
#: times outside the trial)
LOG_ROW_MARGIN = 16
#: the numbers a log read without its controller may hold (80 MB as float64)
MAX_LOG_NUMBERS = 10_000_000
#: the joints a log may have
MAX_LOG_JOINTS = 64
#: the characters one number of a CSV log may take, its separator included (a float's
#: shortest repr has at most 24)
CHARS_PER_NUMBER = 40
#: the longest header line of a CSV log, and the longest ``units`` text of an NPZ log
MAX_HEADER_BYTES = 65_536
#: the older name of the velocity columns, still read
_OLD_V = "qdot"
_KINDS = {"q": "pos", "v": "vel", _OLD_V: "vel", "u": "cmd"}
_NPZ_KEYS = ("t", "q", "v", _OLD_V, "u", "units")
_MISSING = object()


@dataclasses.dataclass(frozen=True, init=False)
class TrialLog:
    """One recorded trial: times ``t`` (N,), measured ``q``, ``v`` (= q') and applied commands
    ``u`` (N, n), and the units given with them (None where the log gives none). ``qdot`` is a
    deprecated name of ``v`` (as a keyword and as an attribute)."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    units: dict | None = None

    def __init__(self, t, q, v=_MISSING, u=_MISSING, units=None, *, qdot=_MISSING):
        if qdot is not _MISSING:  # (replaces v: dataclasses.replace(log, qdot=...) gives both)
            warnings.warn("TrialLog(qdot=...) is deprecated; use v=...", DeprecationWarning,
                          stacklevel=2)
            v = qdot
        if v is _MISSING or u is _MISSING:
            raise TypeError("TrialLog() needs t, q, v and u")
        for name, value in (("t", t), ("q", q), ("v", v), ("u", u), ("units", units)):
            object.__setattr__(self, name, value)

    @property
    def qdot(self) -> np.ndarray:
        """Deprecated name of :attr:`v`."""
        warnings.warn("TrialLog.qdot is deprecated; use TrialLog.v", DeprecationWarning,
                      stacklevel=2)
        return self.v

    def write_csv(self, path) -> Path:
        """Write the log as CSV (with the units in the header when known)."""
        path = Path(path)
        n = self.q.shape[1]
        units = self.units or {}

        def name(base, i, kind):
            u = units.get(kind)
            return f"{base}{i + 1}" + (f" [{u[i]}]" if u else "")

        header = (["t [s]"] + [name("q", i, "pos") for i in range(n)]
                  + [name("v", i, "vel") for i in range(n)]
                  + [name("u", i, "cmd") for i in range(n)])
        with path.open("w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(header)
            for row in np.column_stack([self.t, self.q, self.v, self.u]):
                w.writerow([repr(float(x)) for x in row])
        return path


def row_limit(ctrl=None, columns: int | None = None) -> tuple[int, str]:
    """(the most rows a log may hold, why): the controller's samples per trial plus
    :data:`LOG_ROW_MARGIN` when the controller is known, else :data:`MAX_LOG_NUMBERS` numbers
    in all (``columns`` a row)."""
    if ctrl is not None:
        rows = int(ctrl.samples) + LOG_ROW_MARGIN
        return rows, (f"the controller's trial has {int(ctrl.samples)} control samples, one "
                      f"row each, and a log may hold {LOG_ROW_MARGIN} more")
    cols = max(4, int(columns or 4))
    return MAX_LOG_NUMBERS // cols, (f"a log read without its controller holds at most "
                                     f"{MAX_LOG_NUMBERS} numbers in all ({cols} a row)")


def read_log(path, ctrl=None) -> TrialLog:
    """A :class:`TrialLog` from a CSV or NPZ file (see the module docstring), read in bounded
    memory: with ``ctrl`` (the :class:`~pinilc.sim.runtime.controller.ServoController` it is for) at
    most its samples per trial plus :data:`LOG_ROW_MARGIN` rows, and its number of joints; without,
    at most :data:`MAX_LOG_NUMBERS` numbers.

    Raises
    ------
    ResultFormatError
        Damaged or foreign content, naming the line (CSV) or array (NPZ) and what is allowed.
    InvalidParameterError
        A path that is not a file, wrong ``units``, joints other than the controller's.
    ResourceLimitError
        More rows than the limit, or a file larger than that many rows can take.
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidParameterError("log", str(path), "an existing CSV or NPZ file")
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            if path.suffix.lower() == ".npz":
                return _read_npz(path, f, size, ctrl)
            return _read_csv(path, f, size, ctrl)
    except OSError as e:
        raise ResultFormatError(f"{path} cannot be read: {e.strerror or e}") from e


def _too_many_rows(path, rows: int, why: str) -> ResourceLimitError:
    return ResourceLimitError(str(path), "size", f"more than {rows} rows", f"{rows} rows", why)


def _check_size(path, size: int, most: int, why: str) -> None:
    if size > most:
        raise ResourceLimitError(str(path), "size", f"{size} bytes", f"{most} bytes", why)


def _check_joints(path, n: int, ctrl) -> None:
    if n > MAX_LOG_JOINTS:
        raise ResultFormatError(f"{path}: the log has {n} joints; at most {MAX_LOG_JOINTS}")
    if ctrl is not None and n != ctrl.n:
        raise InvalidParameterError(str(path), f"{n} joints",
                                    f"{ctrl.n} joints (the controller's robot)")


def _header(path, fields: list[str]) -> tuple[dict, dict, int]:
    """(column of each (base, joint), declared units, joints) from a CSV header."""
    where: dict[tuple, int] = {}
    units: dict[str, dict] = {"pos": {}, "vel": {}, "cmd": {}}
    if len(fields) == 1 and (";" in fields[0] or "\t" in fields[0]):
        raise ResultFormatError(f"{path}: the header {fields[0][:80]!r} is one column; a log's "
                                "columns are separated by commas")
    for c, head in enumerate(fields):
        m = _NAME.match(head)
        if m is None or m.group(1) not in _KINDS and m.group(1) != "t":
            raise ResultFormatError(f"{path}: column {c + 1} {head[:80]!r} is not t, q<i>, "
                                    f"v<i> (or {_OLD_V}<i>) or u<i> (optionally with a [unit])")
        base, idx, unit = m.group(1), m.group(2), m.group(3)
        if (base == "t") != (idx == ""):
            raise ResultFormatError(f"{path}: column {c + 1} {head[:80]!r}: "
                                    + ("t has no joint number" if base == "t" else
                                       f"{base} needs a joint number ({base}1, {base}2, ...)"))
        key = (base, int(idx) if idx else 0)
        if key in where:
            raise ResultFormatError(f"{path}: column {c + 1} {head[:80]!r} repeats column "
                                    f"{where[key] + 1} {fields[where[key]][:80]!r}; each of t, "
                                    "q<i>, v<i>, u<i> appears once")
        where[key] = c
        if unit is None:
            continue
        unit = unit.strip()
        if base == "t":
            if unit != "s":
                raise InvalidParameterError(str(path), f"t unit = {unit!r}",
                                            "'s' (times in seconds since the trial began)")
        else:
            units[_KINDS[base]][key[1]] = unit
    if ("t", 0) not in where:
        raise ResultFormatError(f"{path}: no t column")
    n = sum(1 for b, _ in where if b == "q")
    if {b for b, _ in where} >= {"v", _OLD_V}:
        raise ResultFormatError(f"{path}: the header names the velocities both v<i> and "
                                f"{_OLD_V}<i> (the older name of v); a log holds them once")
    for base in ("q", _velocity_name(where), "u"):
        ids = sorted(i for b, i in where if b == base)
        if not ids:
            raise ResultFormatError(f"{path}: no {base} column")
        if ids != list(range(1, n + 1)):
            raise ResultFormatError(f"{path}: the {base} columns are numbered {ids[:20]}; "
                                    f"expected 1..{n} (the q columns' joints)")
    full = {k: [v.get(i + 1) for i in range(n)] for k, v in units.items()}
    given = {k: v for k, v in full.items() if any(x is not None for x in v)}
    return where, given, n


def _velocity_name(where: dict) -> str:
    """The name of a CSV header's velocity columns: v, or the older qdot."""
    return _OLD_V if any(b == _OLD_V for b, _ in where) else "v"


def _name_of(where: dict) -> list[str]:
    """The column names (t, q1, ..., u<n>) by column index."""
    names = [""] * len(where)
    for (base, i), c in where.items():
        names[c] = base if base == "t" else f"{base}{i}"
    return names


def _number(path, text: str, line: int, column: str) -> float:
    try:
        return float(text)
    except ValueError:
        pass
    try:
        complex(text.strip())
        what = "is a complex number; a log holds real numbers"
    except ValueError:
        what = "is not a number"
    raise ResultFormatError(f"{path}: line {line}, column {column}: {text[:40]!r} {what}")


def _read_csv(path, f, size: int, ctrl) -> TrialLog:
    first = f.readline(MAX_HEADER_BYTES + 1)
    if len(first) > MAX_HEADER_BYTES:
        raise ResultFormatError(f"{path}: the first line is longer than {MAX_HEADER_BYTES} "
                                "bytes; a log begins with a header line t, q1.., v1.., u1..")
    try:
        text = first.decode("utf-8-sig")  # a byte-order mark (spreadsheets write one) dropped
    except UnicodeDecodeError as e:
        raise _not_utf8(path, 1, e) from e
    try:
        fields = next(csv.reader([text]), [])
    except csv.Error as e:
        raise ResultFormatError(f"{path}: line 1 is not a CSV header ({e})") from e
    if not any(x.strip() for x in fields):
        raise ResultFormatError(f"{path}: no header; a log begins with a line t, q1.., "
                                "v1.., u1.. (optionally with [units]) and has one row per "
                                "sample")
    where, units, n = _header(path, fields)
    _check_joints(path, n, ctrl)
    ncols = len(fields)
    rows, why = row_limit(ctrl, ncols)
    line_bytes = ncols * CHARS_PER_NUMBER + 2
    _check_size(path, size, len(first) + rows * line_bytes,
                f"{why}, at most {CHARS_PER_NUMBER} characters a number")
    names = _name_of(where)
    lineno = [1]

    def lines():
        while True:
            b = f.readline(line_bytes + 1)
            if not b:
                return
            lineno[0] += 1
            if len(b) > line_bytes:
                raise ResultFormatError(f"{path}: line {lineno[0]} is longer than {line_bytes} "
                                        f"bytes ({ncols} numbers of at most {CHARS_PER_NUMBER} "
                                        "characters)")
            try:
                yield b.decode("utf-8")
            except UnicodeDecodeError as e:
                raise _not_utf8(path, lineno[0], e) from e

    data = np.empty((rows, ncols))  # pages are touched only as rows are filled in
    chunk, chunk_lines = [], []
    count, blank = 0, 0
    reader = csv.reader(lines())
    try:
        for row in reader:
            line = lineno[0]
            if not any(x.strip() for x in row):
                blank = blank or line
                continue
            if blank:
                raise ResultFormatError(f"{path}: line {blank} is blank but rows follow (line "
                                        f"{line}); blank lines may only end a log")
            if len(row) != ncols:
                raise ResultFormatError(f"{path}: line {line} has {len(row)} fields; the header "
                                        f"has {ncols}")
            if count == rows:
                raise _too_many_rows(path, rows, why)
            try:
                chunk.append([float(x) for x in row])
            except ValueError:
                for x, name in zip(row, names):
                    _number(path, x, line, name)
            chunk_lines.append(line)
            count += 1
            if len(chunk) == 4096:
                data[count - len(chunk):count] = _finite_rows(path, chunk, chunk_lines, names)
                chunk, chunk_lines = [], []
    except csv.Error as e:
        raise ResultFormatError(f"{path}: line {lineno[0]} is not CSV ({e})") from e
    if chunk:
        data[count - len(chunk):count] = _finite_rows(path, chunk, chunk_lines, names)
    if not count:
        raise ResultFormatError(f"{path}: the log has a header but no rows; a log has one row "
                                "per sample")
    data = data[:count]

    def block(base):
        return data[:, [where[(base, i)] for i in range(1, n + 1)]]

    return _checked(path, data[:, where[("t", 0)]].copy(), block("q"), block(_velocity_name(where)),
                    block("u"), units or None)


def _not_utf8(path, line: int, e: UnicodeDecodeError) -> ResultFormatError:
    return ResultFormatError(f"{path}: line {line} is not UTF-8 text (byte "
                             f"0x{e.object[e.start]:02x} at byte {e.start + 1} of the line); a "
                             "log is a UTF-8 CSV (or an NPZ named .npz)")


def _finite_rows(path, chunk, lines, names) -> np.ndarray:
    a = np.array(chunk, dtype=float)
    ok = np.isfinite(a)
    if not ok.all():
        r, c = np.argwhere(~ok)[0]
        raise ResultFormatError(f"{path}: line {lines[r]}, column {names[c]}: "
                                f"{float(a[r, c])!r} is not finite; a log holds finite numbers")
    return a


#: what reading an NPZ may raise beyond the errors :func:`read_arrays` names (a damaged zip
#: or .npy header)
_NPZ_MORE = (struct.error, OverflowError, TypeError, SyntaxError, RecursionError, LookupError,
             EOFError, ValueError)


def _read_npz(path, f, size: int, ctrl) -> TrialLog:
    from pinilc.sim.results.files import read_arrays

    magic = f.read(6)
    if magic.startswith(b"\x93NUMPY"):
        raise ResultFormatError(f"{path}: is a single .npy array; a log is an NPZ archive of "
                                "arrays t, q, v, u (numpy.savez)")
    if not magic.startswith(b"PK"):
        raise ResultFormatError(f"{path}: not an NPZ archive (a zip of arrays t, q, v, u, as "
                                "numpy.savez writes)")
    n_most = ctrl.n if ctrl is not None else MAX_LOG_JOINTS
    rows, why = row_limit(ctrl, 1 + 3 * n_most)
    numbers = rows * (1 + 3 * n_most) if ctrl is not None else MAX_LOG_NUMBERS
    _check_size(path, size, numbers * 8 + 4 * MAX_HEADER_BYTES + 65_536,
                f"{why}" if ctrl is not None else
                f"a log read without its controller holds at most {MAX_LOG_NUMBERS} numbers"
                + ", 8 bytes a number, the units and the archive's headers")
    seen: set = set()
    over: list = []
    other: list = []  # joints other than the controller's

    def expect(key, shape, dtype):
        if key not in _NPZ_KEYS:
            return f"is not one of a log's arrays {', '.join(_NPZ_KEYS)}"
        if key in seen:
            return "appears twice"
        seen.add(key)
        if any(d < 0 for d in shape):
            return f"has shape {shape}"
        if key == "units":
            if dtype.kind != "U" or shape != () or dtype.itemsize > 4 * MAX_HEADER_BYTES:
                return (f"has shape {shape} and dtype {dtype}; expected a JSON text (a string "
                        f"of at most {MAX_HEADER_BYTES} characters)")
            return None
        if dtype.kind == "c":
            return f"has dtype {dtype}: complex numbers; a log holds real numbers"
        if dtype.kind not in "fiu" or dtype.itemsize > 8 or dtype.hasobject:
            return f"has dtype {dtype}; expected real numbers"
        if key == "t":
            if len(shape) != 1:
                return f"has shape {shape}; expected (N,)"
            width = 1
        else:
            if len(shape) != 2:
                return f"has shape {shape}; expected (N, n)"
            width = shape[1]
            if ctrl is not None and 1 <= width <= MAX_LOG_JOINTS and width != ctrl.n:
                other.append(width)
            if not 1 <= width <= n_most or (ctrl is not None and width != ctrl.n):
                return (f"has {width} columns; expected "
                        + (f"{ctrl.n} (the controller's joints)" if ctrl is not None
                           else f"1..{MAX_LOG_JOINTS} joints"))
        most = rows if ctrl is not None else MAX_LOG_NUMBERS // (1 + 3 * width)
        if shape[0] > most:
            over.append((key, shape[0], most, why if ctrl is not None else row_limit(
                None, 1 + 3 * width)[1]))
            return f"has {shape[0]} rows"
        return None

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numpy's note on headers written by Python 2
            arrays = read_arrays(path, expect)
    except ResultFormatError as e:
        if over:
            key, got, most, reason = over[0]
            raise ResourceLimitError(f"{path}: array {key!r}", "size", f"{got} rows",
                                     f"{most} rows", reason) from e
        if other:
            _check_joints(path, other[0], ctrl)
        raise
    except _NPZ_MORE as e:
        raise ResultFormatError(f"{path} cannot be read (damaged or not an NPZ archive): "
                                f"{type(e).__name__}: {str(e)[:200]}") from e
    if "v" in arrays and _OLD_V in arrays:
        raise ResultFormatError(f"{path}: the log holds both v and {_OLD_V} (the older name of "
                                "v); a log holds the velocities once")
    if _OLD_V in arrays:
        arrays["v"] = arrays.pop(_OLD_V)
    missing = [k for k in ("t", "q", "v", "u") if k not in arrays]
    if missing:
        raise ResultFormatError(f"{path}: the log lacks the array(s) {', '.join(missing)}; a log "
                                f"holds t (N,), q, v (or {_OLD_V}), u (N, n) and optionally "
                                "units")
    t, q, qd, u = (arrays[k].astype(float) for k in ("t", "q", "v", "u"))
    units = None
    if "units" in arrays:
        units = _units(path, str(arrays["units"][()]), q.shape[1])
    return _checked(path, t, q, qd, u, units)


def _units(path, text: str, n: int) -> dict | None:
    """The units an NPZ log declares: a JSON object of "pos", "vel", "cmd" to n names (or
    null) each."""
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as e:
        raise ResultFormatError(f"{path}: units is not JSON text ({str(e)[:120]})") from e
    allowed = (f'a JSON object {{"pos": [...], "vel": [...], "cmd": [...]}} of {n} unit names '
               "(or null) each")
    if not isinstance(doc, dict) or not set(doc) <= set(_KINDS.values()):
        raise InvalidParameterError("units", text[:120], allowed, str(path))
    out = {}
    for kind, names in doc.items():
        if names is None:
            continue
        if not isinstance(names, list) or len(names) != n or \
                not all(x is None or isinstance(x, str) for x in names):
            raise InvalidParameterError(f"units.{kind}", str(names)[:120], allowed, str(path))
        if any(x is not None for x in names):
            out[kind] = [x.strip() if isinstance(x, str) else None for x in names]
    return out or None


def _checked(path, t, q, qd, u, units) -> TrialLog:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ResultFormatError(f"{path}: t has shape {t.shape}; expected (N,)")
    N = t.size
    if N == 0:
        raise ResultFormatError(f"{path}: the log holds no samples; a log has one row per "
                                "sample")
    for name, a in (("q", q), ("v", qd), ("u", u)):
        if a.ndim != 2 or a.shape[0] != N:
            raise ResultFormatError(f"{path}: {name} has shape {a.shape}; expected ({N}, n)")
    if not (q.shape[1] == qd.shape[1] == u.shape[1]):
        raise ResultFormatError(f"{path}: q, v, u have {q.shape[1]}, {qd.shape[1]}, "
                                f"{u.shape[1]} joints")
    if q.shape[1] == 0:
        raise ResultFormatError(f"{path}: the log has no joints")
    for name, a in (("t", t[:, None]), ("q", q), ("v", qd), ("u", u)):
        bad = ~np.isfinite(a)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            col = name if name == "t" else f"{name}{c + 1}"
            raise ResultFormatError(f"{path}: {col} at row {r + 1} is {float(a[r, c])!r}; a log "
                                    "holds finite numbers")
    return TrialLog(t=t, q=np.asarray(q, float), v=np.asarray(qd, float),
                    u=np.asarray(u, float), units=units)


def check_log(ctrl, log: TrialLog, source="log") -> None:
    """Refuse a log whose joints, units or time grid do not match the controller's."""
    if log.t.ndim != 1 or log.t.size == 0:
        raise InvalidParameterError(source, f"t of shape {log.t.shape}",
                                    "one time per sample, at least one sample")
    if log.q.shape[1] != ctrl.n:
        raise InvalidParameterError(source, f"{log.q.shape[1]} joints",
                                    f"{ctrl.n} joints (the controller's robot)")
    for name in ("q", "v", "u"):
        shape = np.shape(getattr(log, name))
        if shape != (log.t.size, ctrl.n):
            raise InvalidParameterError(source, f"{name} of shape {shape}",
                                        f"({log.t.size}, {ctrl.n}): one row per time, one "
                                        "column per joint")
    if log.units:
        for kind, given in log.units.items():
            want = ctrl.units.get(kind)
            if want is None or len(given) != ctrl.n:
                raise InvalidParameterError(source, f"units {kind!r} = {list(given)!r}",
                                            f"{ctrl.n} units each of 'pos', 'vel', 'cmd'")
            for i, (a, b) in enumerate(zip(given, want)):
                if a is not None and a != b:
                    raise InvalidParameterError(
                        source, f"{kind} unit of joint {i + 1} = {a!r}",
                        f"{b!r} (the controller's {kind} unit in coordinate "
                        f"{ctrl.nominal.coordinate!r})")
    T = ctrl.period
    with np.errstate(all="ignore"):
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


def learn_from_log(ctrl, log: TrialLog, source="log", *, force: bool = False,
                   units_factor: float = 10.0) -> dict:
    """Commit the learning update of the recorded trial ``log`` into ``ctrl`` (a
    :class:`~pinilc.sim.runtime.controller.ServoController`). Returns ``dict(report=TrialReport,
    max_command_difference=...)`` (the largest |u_logged - u_controller| per joint).

    The log is replayed through ``ctrl.step`` first; nothing is committed until it is accepted.
    Unless ``force`` is set or the log declares every unit (checked against the controller's
    by :func:`check_log`), a log whose median |u_log - u_controller| over samples and joints
    exceeds ``units_factor`` times the median |u_controller| is refused as probably in other
    units (:class:`~pinilc.errors.InvalidParameterError`), and so is a log whose positions
    (velocities) stray from the desired motion by more than ``units_factor`` times that
    joint's range of q_d (largest |q'_d|) over the trial; a refused log leaves ``ctrl`` as it
    was."""
    try:
        factor = float(units_factor)
    except (TypeError, ValueError):
        factor = math.nan
    if isinstance(units_factor, bool) or not (math.isfinite(factor) and factor > 0):
        raise InvalidParameterError("units_factor", units_factor, "a finite number > 0")
    check_log(ctrl, log, source)
    if not force and not _declares_all_units(log, ctrl.n):
        _check_motion_scale(ctrl, log, factor, source)
    ctrl.start_trial()
    mine = np.zeros((log.t.size, ctrl.n))
    try:
        for k, (t, q, qd) in enumerate(zip(log.t, log.q, log.v)):
            mine[k] = ctrl.step(float(t), q, qd)
        with np.errstate(all="ignore"):
            diff = np.abs(np.asarray(log.u, dtype=float) - mine)
        if not force and not _declares_all_units(log, ctrl.n):
            off, size = float(np.median(diff)), float(np.median(np.abs(mine)))
            if not off <= factor * size:
                raise InvalidParameterError(
                    source, f"median |u_log - u_controller| = {off:.3g}",
                    f"at most units_factor = {factor:g} times the median |u_controller| = "
                    f"{size:.3g}: the log is probably in other units than the controller's "
                    f"(q in {_unit_list(ctrl.units.get('pos'))}, u in "
                    f"{_unit_list(ctrl.units.get('cmd'))}); declare its units in the header, "
                    "or force learning it")
    except BaseException:
        ctrl.abort_trial()
        raise
    return dict(report=ctrl.end_trial(), max_command_difference=np.max(diff, axis=0))


def _check_motion_scale(ctrl, log: TrialLog, factor: float, source) -> None:
    """Refuse a log whose positions (velocities) stray from the desired motion by more than
    ``factor`` times that joint's range of q_d (largest |q'_d|) over the trial: a position or
    velocity in other units (mrad for rad, mm for m) whose commands the replay alone cannot
    tell, since the controller's own commands grow with the error it is shown."""
    grid = np.arange(ctrl.samples) * ctrl.period
    des = [ctrl.desired(t) for t in grid]
    qd_all = np.array([d[0] for d in des])
    vd_all = np.array([d[1] for d in des])
    rows = np.rint(log.t / ctrl.period).astype(np.int64)
    checks = (("position", log.q, qd_all, np.ptp(qd_all, axis=0), ctrl.units.get("pos")),
              ("velocity", log.v, vd_all, np.max(np.abs(vd_all), axis=0),
               ctrl.units.get("vel")))
    for what, x, ref, scale, units in checks:
        with np.errstate(all="ignore"):
            stray = np.max(np.abs(np.asarray(x, dtype=float) - ref[rows]), axis=0)
        for j in range(ctrl.n):
            if scale[j] > 0.0 and not stray[j] <= factor * scale[j]:
                unit = units[j] if units else ""
                raise InvalidParameterError(
                    source, f"joint {j + 1}'s {what} {stray[j]:.3g} {unit} from the desired "
                    "motion", f"at most units_factor = {factor:g} times its "
                    f"{'range' if what == 'position' else 'largest value'} over the trial, "
                    f"{scale[j]:.3g} {unit}: the log is probably in other units than the "
                    f"controller's ({what} in {_unit_list(units)}); declare its units in the "
                    "header, or force learning it")


def _declares_all_units(log: TrialLog, n: int) -> bool:
    units = log.units or {}
    return all(kind in units and len(units[kind]) == n
               and all(x is not None for x in units[kind]) for kind in ("pos", "vel", "cmd"))


def _unit_list(units) -> str:
    return ", ".join(units or ()) or "?"


def memory_table(ctrl) -> tuple[list[str], np.ndarray]:
    """(column names, rows) of the committed memory on the controller's sample grid: t, then
    the law's memory columns (eq. (7): theta; Arimoto: the feed-forward command per joint;
    the regressor ILC: its memory)."""
    mem, _ = ctrl.committed()
    rows = np.arange(ctrl.samples) * ctrl.hold
    t = rows * ctrl.scenario.dt
    names = ["t [s]"] + [f"m{i + 1}" for i in range(mem.shape[1])]
    return names, np.column_stack([t, mem[rows]])


__all__ = ["CHARS_PER_NUMBER", "LOG_ROW_MARGIN", "MAX_HEADER_BYTES", "MAX_LOG_JOINTS",
           "MAX_LOG_NUMBERS", "TrialLog", "check_log", "learn_from_log", "memory_table",
           "read_log", "row_limit"]
