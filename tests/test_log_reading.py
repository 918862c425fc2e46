"""Reading the log of a trial recorded outside pinilc (``pinilc learn``, ``read_log``).

A log is read in bounded memory (the CSV line by line, an NPZ's headers before its data, row
and file-size limits from the controller), every malformed log is refused with one pinilc
error, and a log that disagrees with the controller's commands by far is refused as probably
in other units before anything is committed.
"""

from __future__ import annotations

import dataclasses
import io
import json
import time
import zipfile

import numpy as np
import pytest

from pinilc.errors import (
    InvalidParameterError,
    PinilcError,
    ResourceLimitError,
    ResultFormatError,
)
from pinilc.sim.runtime.controller import ServoController
from pinilc.sim.runtime.log_learning import (
    LOG_ROW_MARGIN,
    TrialLog,
    check_log,
    learn_from_log,
    read_log,
)
from pinilc.sim.scenario import Scenario

SAFE = dict(duration=0.3, dt=5e-5, iterations=3, control_rate=2000.0, servo_law="implicit")


@pytest.fixture(scope="module")
def ctrl():
    return ServoController.from_scenario(Scenario.paper().replace(**SAFE))


def _fresh():
    return ServoController.from_scenario(Scenario.paper().replace(**SAFE))


def _log(ctrl, samples=8) -> TrialLog:
    """A log of the first ``samples`` samples near the desired trajectory, its commands the
    controller's own (what a loop running it records)."""
    t = np.arange(samples) * ctrl.period
    des = [ctrl.desired(x) for x in t]
    q = np.array([d[0] for d in des]) + 1e-3 * np.sin(7 * t)[:, None] * [1.0, 0.5, -0.5]
    qd = np.array([d[1] for d in des])
    ctrl.start_trial()
    u = np.array([ctrl.step(x, a, b) for x, a, b in zip(t, q, qd)])
    ctrl.abort_trial()
    return TrialLog(t=t, q=q, v=qd, u=u, units={k: list(v) for k, v in ctrl.units.items()})


def _same(a: TrialLog, b: TrialLog) -> bool:
    return (all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("t", "q", "v", "u"))
            and (a.units or None) == (b.units or None))


def _npz(path, log: TrialLog, compressed=False, **extra):
    arrays = dict(t=log.t, q=log.q, v=log.v, u=log.u)
    if log.units:
        arrays["units"] = json.dumps(log.units)
    arrays.update(extra)
    (np.savez_compressed if compressed else np.savez)(path, **arrays)
    return path


def _npz_headers(path, shapes: dict, data=b"\0" * 64):
    """An NPZ whose members' .npy headers announce ``shapes`` but hold only ``data``."""
    with zipfile.ZipFile(path, "w") as z:
        for key, shape in shapes.items():
            b = io.BytesIO()
            np.lib.format.write_array_header_1_0(
                b, {"descr": "<f8", "fortran_order": False, "shape": shape})
            z.writestr(key + ".npy", b.getvalue() + data)
    return path


# --------------------------------------------------------------------------- foreign content
def test_binary_and_latin1_files_are_refused_in_one_line(tmp_path, ctrl):
    log = _log(ctrl)
    binary = tmp_path / "binary.csv"
    binary.write_bytes(bytes(range(256)) * 8)
    latin = tmp_path / "latin.csv"
    log.write_csv(latin)
    latin.write_bytes(latin.read_bytes().replace(b"[rad]", "[°]".encode("latin-1"), 1))
    npz_as_csv = _npz(tmp_path / "log.npz", log).rename(tmp_path / "npz.csv")
    for path in (binary, latin, npz_as_csv):
        with pytest.raises(ResultFormatError) as e:
            read_log(path)
        assert "\n" not in str(e.value) and str(path) in str(e.value)
    with pytest.raises(ResultFormatError, match=r"line 1 is not UTF-8"):
        read_log(latin)
    text_as_npz = tmp_path / "text.npz"
    text_as_npz.write_text("t,q1\n0,0\n")
    with pytest.raises(ResultFormatError, match="not an NPZ archive"):
        read_log(text_as_npz)


def test_a_utf8_bom_crlf_and_trailing_blank_lines_are_accepted(tmp_path, ctrl):
    log = _log(ctrl)
    plain = log.write_csv(tmp_path / "plain.csv")
    text = plain.read_text(encoding="utf-8")
    sheet = tmp_path / "sheet.csv"
    sheet.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode() + b"\r\n,,,\r\n\r\n")
    assert _same(read_log(sheet), log)
    assert _same(read_log(sheet, ctrl=ctrl), log)
    # a blank line inside the rows is not an end
    lines = text.splitlines()
    middle = tmp_path / "middle.csv"
    middle.write_text("\n".join(lines[:3] + [""] + lines[3:]) + "\n")
    with pytest.raises(ResultFormatError, match=r"line 4 is blank but rows follow"):
        read_log(middle)


def test_duplicate_columns_are_refused_naming_them(tmp_path, ctrl):
    log = _log(ctrl)
    lines = log.write_csv(tmp_path / "log.csv").read_text().splitlines()
    cases = {
        "second t": (lines[0] + ",t", ",0.0", r"column 11 't' repeats column 1 't \[s\]'"),
        "q1 twice": (lines[0] + ",q1", ",0.0", r"column 11 'q1' repeats column 2 'q1 \[rad\]'"),
    }
    for name, (head, extra, message) in cases.items():
        path = tmp_path / f"{name}.csv"
        path.write_text("\n".join([head] + [r + extra for r in lines[1:]]) + "\n")
        with pytest.raises(ResultFormatError, match=message):
            read_log(path)
    # an NPZ holding a member twice
    dup = _npz(tmp_path / "dup.npz", log)
    with zipfile.ZipFile(dup, "a") as z, pytest.warns(UserWarning, match="Duplicate name"):
        z.writestr("t.npy", z.read("t.npy"))
    with pytest.raises(ResultFormatError, match="'t' appears twice"):
        read_log(dup)


def test_complex_and_non_finite_values_are_refused_naming_column_and_row(tmp_path, ctrl):
    log = _log(ctrl)
    cplx = _npz(tmp_path / "complex.npz", dataclasses.replace(log, q=log.q + 1e-3j))
    with pytest.raises(ResultFormatError, match="'q' has dtype complex128: complex numbers"):
        read_log(cplx)
    lines = log.write_csv(tmp_path / "log.csv").read_text().splitlines()
    for value, message in (("nan", r"line 6, column q3: nan is not finite"),
                           ("-inf", r"line 6, column q3: -inf is not finite"),
                           ("1e999", r"line 6, column q3: inf is not finite"),
                           ("1+2j", r"line 6, column q3: '1\+2j' is a complex number"),
                           ("", r"line 6, column q3: '' is not a number")):
        fields = lines[5].split(",")
        fields[3] = value
        path = tmp_path / "bad.csv"
        path.write_text("\n".join(lines[:5] + [",".join(fields)] + lines[6:]) + "\n")
        with pytest.raises(ResultFormatError, match=message):
            read_log(path)
    q = log.q.copy()
    q[4, 1] = np.nan
    with pytest.raises(ResultFormatError, match=r"q2 at row 5 is nan"):
        read_log(_npz(tmp_path / "nan.npz", dataclasses.replace(log, q=q)))


def test_npz_logs_without_samples_or_with_wrong_units_are_refused(tmp_path, ctrl):
    log = _log(ctrl)
    empty = TrialLog(t=np.zeros(0), q=np.zeros((0, 3)), v=np.zeros((0, 3)),
                     u=np.zeros((0, 3)))
    with pytest.raises(ResultFormatError, match="holds no samples"):
        read_log(_npz(tmp_path / "empty.npz", empty))
    with pytest.raises(InvalidParameterError, match="at least one sample"):
        check_log(ctrl, empty)
    bare = dataclasses.replace(log, units=None)
    for units, error, message in (
            ("[1, 2]", InvalidParameterError, r"`units` = '\[1, 2\]' is invalid"),
            ('{"pos": 3}', InvalidParameterError, r"`units.pos` = '3' is invalid"),
            ('{"pos": ["rad", "rad"]}', InvalidParameterError, r"`units.pos`"),
            ('{"time": ["s"]}', InvalidParameterError, r"`units`"),
            ("{'pos': }", ResultFormatError, "units is not JSON text"),
            (np.arange(3), ResultFormatError, "array 'units' has shape")):
        path = _npz(tmp_path / "units.npz", bare, units=units)
        with pytest.raises(error, match=message):
            read_log(path)
    ok = _npz(tmp_path / "ok.npz", bare, units=json.dumps({"pos": ["rad", None, "rad"]}))
    assert read_log(ok).units == {"pos": ["rad", None, "rad"]}
    other = _npz(tmp_path / "other.npz", bare, extra=np.zeros(3))
    with pytest.raises(ResultFormatError, match="'extra' is not one of a log's arrays"):
        read_log(other)
    ms = tmp_path / "ms.csv"
    dataclasses.replace(log, units=None).write_csv(ms)
    ms.write_text(ms.read_text().replace("t [s]", "t [ms]", 1))
    with pytest.raises(InvalidParameterError, match="t unit = 'ms'"):
        read_log(ms)


# --------------------------------------------------------------------------- bounded memory
def test_npz_headers_are_read_before_their_data(tmp_path, ctrl):
    """A header announcing 10^11 rows is refused before anything is allocated; one beyond the
    controller's samples per trial too; a member holding more than its header announces is
    refused after reading one byte past it."""
    huge = _npz_headers(tmp_path / "huge.npz", {"t": (10 ** 11,), "q": (10 ** 11, 3),
                                                "v": (10 ** 11, 3), "u": (10 ** 11, 3)})
    t0 = time.perf_counter()
    with pytest.raises(ResourceLimitError, match=r"array 't': estimated size 100000000000 rows "
                       r"exceeds the limit 2500000 rows; a log read without its controller"):
        read_log(huge)
    rows = ctrl.samples + LOG_ROW_MARGIN + 1
    long = _npz_headers(tmp_path / "long.npz", {"t": (rows,)}, data=b"\0" * (8 * rows))
    with pytest.raises(ResourceLimitError, match=f"{rows} rows exceeds the limit {rows - 1} "
                       r"rows; the controller's trial has 600 control samples"):
        read_log(long, ctrl=ctrl)
    assert time.perf_counter() - t0 < 5.0
    log = _log(ctrl)
    bomb = tmp_path / "bomb.npz"  # t's header says 8 rows, its data go on for 50 MB
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        for key in ("t", "q", "v", "u"):
            buf = io.BytesIO()
            np.save(buf, getattr(log, key))
            z.writestr(key + ".npy", buf.getvalue() + (bytes(50_000_000) if key == "t" else b""))
    assert bomb.stat().st_size < 1_000_000
    with pytest.raises(ResultFormatError, match="'t' holds more data than its header says"):
        read_log(bomb, ctrl=ctrl)


def test_csv_logs_are_read_up_to_a_row_limit_and_a_file_size_limit(tmp_path, ctrl):
    log = _log(ctrl)
    lines = log.write_csv(tmp_path / "log.csv").read_text().splitlines()
    head = lines[0]
    rows = ctrl.samples + LOG_ROW_MARGIN
    # short rows: within the size limit, beyond the row limit
    many = tmp_path / "many.csv"
    many.write_text(head + "\n" + "0,0,0,0,0,0,0,0,0,0\n" * (rows + 200))
    with pytest.raises(ResourceLimitError, match=rf"estimated size more than {rows} rows "
                       rf"exceeds the limit {rows} rows; the controller's trial has 600 control "
                       "samples"):
        read_log(many, ctrl=ctrl)
    # read without the controller, and then refused by check_log, naming the times
    assert read_log(many).t.shape == (rows + 200,)
    # a file larger than the limit is refused by its size, before its data are read
    sparse = tmp_path / "sparse.csv"
    with sparse.open("wb") as f:
        f.write(head.encode() + b"\n")
        f.truncate(10 ** 9)
    t0 = time.perf_counter()
    with pytest.raises(ResourceLimitError, match=r"estimated size 1000000000 bytes exceeds the "
                       r"limit \d+ bytes; the controller's trial has 600 control samples, one "
                       "row each.*40 characters a number"):
        read_log(sparse, ctrl=ctrl)
    with pytest.raises(ResourceLimitError, match=r"1000000000 bytes.*a log read without its "
                       r"controller holds at most 10000000 numbers in all \(10 a row\)"):
        read_log(sparse)
    assert time.perf_counter() - t0 < 1.0
    # a line longer than its numbers can be
    wide = tmp_path / "wide.csv"
    wide.write_text(head + "\n" + "0," * 500 + "0\n")
    with pytest.raises(ResultFormatError, match="line 2 is longer than 402 bytes"):
        read_log(wide)
    # a log of other joints than the controller's, refused at its header
    two = tmp_path / "two.csv"
    two.write_text("t,q1,q2,v1,v2,u1,u2\n0,0,0,0,0,0,0\n")
    with pytest.raises(InvalidParameterError, match="2 joints"):
        read_log(two, ctrl=ctrl)
    two_npz = _npz(tmp_path / "two.npz", TrialLog(t=log.t, q=log.q[:, :2], v=log.v[:, :2],
                                                  u=log.u[:, :2]))
    with pytest.raises(InvalidParameterError, match="2 joints"):
        read_log(two_npz, ctrl=ctrl)
    with pytest.raises(InvalidParameterError, match=r"u of shape \(8, 2\)"):
        check_log(ctrl, dataclasses.replace(log, u=log.u[:, :2]))


# --------------------------------------------------------------------------- units
def test_a_log_in_other_command_units_is_refused_before_anything_is_committed(tmp_path):
    ctrl = _fresh()
    good = dataclasses.replace(_log(ctrl, 60), units=None)
    learn_from_log(ctrl, good)  # a first trial learnt: a memory that is not zero
    before = ctrl.committed()
    assert np.any(before[0])
    good2 = dataclasses.replace(_log(ctrl, 60), units=None)
    milli = dataclasses.replace(good2, u=good2.u * 1000.0)  # commands in mN m
    with pytest.raises(InvalidParameterError, match=r"median \|u_log - u_controller\| = "
                       r"\d.*e\+03.*units_factor = 10 times the median \|u_controller\| = "
                       r".*probably in other units") as e:
        learn_from_log(ctrl, milli, source="trial.csv")
    assert "\n" not in str(e.value) and "trial.csv" in str(e.value)
    assert ctrl.iteration == 1
    for a, b in zip(ctrl.committed(), before):
        np.testing.assert_array_equal(a, b)
    # the refused log left nothing behind: learning the right log gives what a controller
    # that never saw the refused one learns from it
    res = learn_from_log(ctrl, good2)
    ref = _fresh()
    learn_from_log(ref, good)
    learn_from_log(ref, good2)
    np.testing.assert_array_equal(ctrl.committed()[0], ref.committed()[0])
    np.testing.assert_array_equal(ctrl.committed()[1], ref.committed()[1])
    np.testing.assert_array_equal(res["max_command_difference"], np.zeros(3))
    # the factor is the user's; force learns it anyway
    forced = _fresh()
    learn_from_log(forced, good)
    out = learn_from_log(forced, milli, force=True)
    assert forced.iteration == 2
    np.testing.assert_allclose(out["max_command_difference"],
                               np.max(np.abs(milli.u - good2.u), axis=0))
    learn_from_log(forced, milli, units_factor=1e4)
    # positions of joint 1 x 1000 (mrad for rad): the commands are of the controller's own
    # size, the positions far from the desired motion: refused by the motion's scale
    whole = dataclasses.replace(_log(ctrl, ctrl.samples), units=None)
    mrad = dataclasses.replace(whole, q=whole.q * [1000.0, 1.0, 1.0])
    with pytest.raises(InvalidParameterError, match=r"joint 1's position .* from the desired "
                       r"motion.*units_factor = 10 times its range over the trial"):
        learn_from_log(_fresh(), mrad)
    fast = dataclasses.replace(whole, v=whole.v * [1.0, 1000.0, 1.0])
    with pytest.raises(InvalidParameterError, match=r"joint 2's velocity"):
        learn_from_log(_fresh(), fast)
    forced_mrad = _fresh()
    learn_from_log(forced_mrad, mrad, force=True)
    assert forced_mrad.iteration == 1
    # the log of the controller's own run is accepted at the default factor
    learn_from_log(_fresh(), whole)
    for bad in (0.0, -1.0, float("nan"), float("inf"), "x", True):
        with pytest.raises(InvalidParameterError, match="units_factor"):
            learn_from_log(ctrl, good, units_factor=bad)


def test_declared_units_are_checked_against_the_controllers(tmp_path):
    ctrl = _fresh()
    log = _log(ctrl, 20)
    path = log.write_csv(tmp_path / "log.csv")
    wrong = tmp_path / "wrong.csv"
    wrong.write_text(path.read_text().replace("u2 [N m]", "u2 [N mm]", 1))
    with pytest.raises(InvalidParameterError, match=r"cmd unit of joint 2 = 'N mm'"):
        learn_from_log(ctrl, read_log(wrong))
    # a log that declares every unit, each the controller's, is taken in them
    scaled = dataclasses.replace(log, u=log.u * 1000.0)
    learn_from_log(ctrl, scaled)
    assert ctrl.iteration == 1
    with pytest.raises(InvalidParameterError, match="probably in other units"):
        learn_from_log(ctrl, dataclasses.replace(scaled, units={"pos": list(ctrl.units["pos"])}))


# --------------------------------------------------------------------------- fuzz
def _mutate(rng, data: bytes) -> bytes:
    b = bytearray(data)
    kind = rng.integers(5) if b else 3
    i = int(rng.integers(len(b))) if b else 0
    if kind == 0:  # flip a bit
        b[i] ^= 1 << int(rng.integers(8))
    elif kind == 1:  # overwrite bytes
        k = int(rng.integers(1, 9))
        b[i:i + k] = rng.integers(256, size=k, dtype=np.uint8).tobytes()
    elif kind == 2:  # truncate
        del b[i:]
    elif kind == 3:  # insert bytes
        b[i:i] = rng.integers(256, size=int(rng.integers(1, 9)), dtype=np.uint8).tobytes()
    else:  # delete bytes
        del b[i:i + int(rng.integers(1, 17))]
    return bytes(b)


@pytest.mark.parametrize("fmt", ["csv", "npz", "npz_deflated"])
def test_fuzzed_logs_read_equal_or_are_refused_with_a_pinilc_error(tmp_path, ctrl, fmt):
    """1,000 random byte mutations of a small valid log (500 for each NPZ layout): each reads
    into the original log or is refused with a pinilc error; one that reads but differs is
    refused by check_log or learnt, never another exception."""
    log = _log(ctrl)
    name = "log.csv" if fmt == "csv" else "log.npz"
    src = tmp_path / ("src_" + name)
    if fmt == "csv":
        log.write_csv(src)
    else:
        _npz(src, log, compressed=fmt == "npz_deflated")
    data = src.read_bytes()
    assert _same(read_log(src, ctrl=ctrl), log)
    learner = _fresh()
    rng = np.random.default_rng({"csv": 1, "npz": 2, "npz_deflated": 3}[fmt])
    path = tmp_path / name
    count = 1000 if fmt == "csv" else 500
    outcomes = {"equal": 0, "refused": 0, "differs": 0}
    t0 = time.perf_counter()
    for k in range(count):
        mutated = _mutate(rng, data)
        path.write_bytes(mutated)
        try:
            got = read_log(path, ctrl=ctrl if k % 2 else None)
        except PinilcError as e:
            assert "\n" not in str(e), (k, str(e))
            outcomes["refused"] += 1
            continue
        if _same(got, log):
            outcomes["equal"] += 1
            continue
        outcomes["differs"] += 1
        try:
            check_log(learner, got)
            learn_from_log(learner, got)
        except PinilcError as e:
            assert "\n" not in str(e), (k, str(e))
    assert outcomes["refused"] > count // 4, outcomes
    assert time.perf_counter() - t0 < 30.0


def test_velocity_columns_named_v_or_the_older_qdot_are_read_and_both_refused(tmp_path, ctrl):
    """A log's velocities are v1..vn (array v): write_csv writes them so; logs naming them
    qdot1..qdotn (array qdot), as written before, read to the same TrialLog; a log naming both
    is refused in one line."""
    import warnings

    log = _log(ctrl)
    new = log.write_csv(tmp_path / "new.csv")
    header = new.read_text().splitlines()[0]
    assert "v1 [" in header and "qdot" not in header
    old = tmp_path / "old.csv"
    old.write_text(new.read_text().replace(header, header.replace("v", "qdot")))
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        for path in (new, old, _npz(tmp_path / "new.npz", log)):
            assert _same(read_log(path, ctrl), log), path
        arrays = dict(t=log.t, q=log.q, qdot=log.v, u=log.u, units=json.dumps(log.units))
        np.savez(tmp_path / "old.npz", **arrays)
        assert _same(read_log(tmp_path / "old.npz", ctrl), log)
    both = tmp_path / "both.csv"
    both.write_text("t,q1,q2,q3,v1,v2,v3,qdot1,qdot2,qdot3,u1,u2,u3\n" + ",".join("0" * 13)
                    + "\n")
    with pytest.raises(ResultFormatError, match="both v<i> and qdot<i>"):
        read_log(both)
    with pytest.raises(ResultFormatError, match="both v and qdot"):
        read_log(_npz(tmp_path / "both.npz", log, qdot=log.v))


def test_trial_log_qdot_is_a_deprecated_name_of_v(ctrl):
    log = _log(ctrl)
    with pytest.warns(DeprecationWarning, match="TrialLog.v"):
        assert log.qdot is log.v
    with pytest.warns(DeprecationWarning, match="use v="):
        again = TrialLog(log.t, log.q, qdot=log.v, u=log.u, units=log.units)
    assert _same(again, log)
    with pytest.warns(DeprecationWarning, match="use v="):
        fast = dataclasses.replace(log, qdot=2.0 * log.v)
    np.testing.assert_array_equal(fast.v, 2.0 * log.v)
    with pytest.raises(TypeError):
        TrialLog(log.t, log.q)
