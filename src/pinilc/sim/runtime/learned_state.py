"""The learned-state file of :class:`pinilc.ServoController` (``save``, ``load``, ``pinilc
learn``): its format, the identity of the controller it was made for, its digest, and every
check made before anything in it is used.

A state file is an ``.npz`` archive of three arrays:

* ``meta``: UTF-8 JSON text (uint8), an object of exactly the fields of :data:`FIELDS`:
  ``format`` (:data:`STATE_FORMAT`), ``schema`` (:data:`STATE_SCHEMA`), ``iteration`` (the
  trials committed), ``identity`` (:func:`identity`), ``scenario`` (the scenario as TOML),
  ``logs`` (the logs learnt into it, in order: ``trial``, ``sha256`` of the log's data
  (:func:`log_sha256`), ``name``) and ``digest``;
* ``mem``: the learning memory on the control grid, one row per control sample t_j = j T
  (float64; one row for a law without memory);
* ``state``: the law's state (float64).

**Identity.** What changes what the controller computes: the robot (SHA-256 of its URDF, its
locked joints, the screw joint, the coordinate), the desired motion q_d, q'_d, q''_d sampled at
the control instants t_j = j / control_rate, the samples per trial, the law, the shapes of the
memory and the state, and the value of every scenario key of role ``"controller"``
(:func:`pinilc.sim.scenario.keys.role_of`: the law and its gains, the servo law and its
settings, the nominal model with the screw's pitch, radius, friction and thread angle, the
Lambdas, the sign function, the adaptation, the control rate, ...). Keys of role ``"plant"``
or ``"run"`` (``dt``, every ``plant_*`` key, the disturbance, the engine, the simulator running
the plant) are not part of it, so one state moves between plants, integration steps and a real
loop at the same control rate. A URDF or trajectory file counts by its content (the hashes), not
its path.

**Digest.** SHA-256 of the canonical JSON of every field but ``digest`` and of the arrays
(:func:`digest`).

**Checks.** :func:`read_state` reads each array's ``.npy`` header before its data
(:func:`pinilc.sim.results.files.read_arrays`, sizes bounded by :data:`MAX_META_BYTES` and
:data:`MAX_STATE_FLOATS`), then checks the format and schema, every field's type and bounds, the
arrays' shapes against the identity, the digest, and that every number is finite and within
:data:`MAX_ABS`. Anything else is one :class:`~pinilc.errors.ResultFormatError` line naming the
file and what is wrong.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import re
from pathlib import Path

import numpy as np

from pinilc.errors import InvalidParameterError, ResultFormatError

#: the state file's format name and schema version
STATE_FORMAT = "pinilc-learned-state"
STATE_SCHEMA = 2
#: what each older schema lacks (such files are refused, naming it)
OLDER_SCHEMAS = {
    1: ("the controller's settings in its identity (servo_law, sign, adaptation, the screw, "
        "the nominal model and every other key that changes the law), the SHA-256 of the logs "
        "learnt into it, and a digest over its metadata"),
}
#: the fields of ``meta``, of its ``identity``, of the identity's ``robot`` and of a log entry
FIELDS = ("format", "schema", "iteration", "identity", "scenario", "logs", "digest")
IDENTITY_FIELDS = ("robot", "trajectory_sha256", "samples", "law", "memory_shape",
                   "state_size", "keys")
ROBOT_FIELDS = ("urdf_sha256", "locked", "joints", "screw_joint", "coordinate")
LOG_FIELDS = ("trial", "sha256", "name")
#: bounds of what a state file may hold: the metadata's bytes, the memory's floats, the law's
#: state, trials, logs, and |x| of every number
MAX_META_BYTES = 32 * 2**20
MAX_STATE_FLOATS = 2**28
MAX_STATE_SIZE = 2**20
MAX_ITERATION = 10**9
MAX_LOGS = 100_000
MAX_ABS = 1.0e12
#: the value a key naming a file (a URDF ``robot``, a ``trajectory`` file) has in the
#: identity: its content is identified by ``robot.urdf_sha256`` / ``trajectory_sha256``
FILE_VALUE = "file"

_HEX64 = re.compile(r"^[0-9a-f]{64}$")


# --------------------------------------------------------------------------- identity
def canonical(obj) -> str:
    """The canonical JSON text of ``obj`` (sorted keys, no spaces, ASCII, no NaN)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False)


def controller_keys(scenario, n: int) -> dict:
    """``{key: value}`` of every scenario key of role ``"controller"``, as plain JSON values:
    per-joint keys resolved for ``n`` joints, a key naming a file as :data:`FILE_VALUE`."""
    from pinilc.errors import ScenarioError
    from pinilc.model.robots import ROBOTS
    from pinilc.sim.scenario import SCENARIO_KEYS
    from pinilc.sim.scenario.robot import TRAJECTORY_WORDS

    values = scenario.role_values("controller")
    for name in values:
        if SCENARIO_KEYS[name].kind == "joints":
            try:
                values[name] = list(scenario.per_joint(name, n))
            except ScenarioError:
                pass
    if "robot" in values and values["robot"] != "paper" and values["robot"] not in ROBOTS:
        values["robot"] = FILE_VALUE
    if "trajectory" in values and values["trajectory"] not in TRAJECTORY_WORDS:
        values["trajectory"] = FILE_VALUE
    return json.loads(canonical(values))


def trajectory_sha256(trajectory, control_rate: float, samples: int) -> str:
    """SHA-256 of q_d, q'_d and q''_d at the control instants t_j = j / control_rate,
    j = 0 .. samples - 1 (float64), independent of the integration step."""
    t = np.arange(int(samples)) / float(control_rate)
    h = hashlib.sha256(b"pinilc-trajectory\0")
    for a in (trajectory.position(t), trajectory.velocity(t), trajectory.acceleration(t)):
        a = np.ascontiguousarray(a, dtype="<f8")
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def identity(scenario, robot: dict, trajectory, n: int, samples: int, law: str,
             memory_shape, state_size: int) -> dict:
    """The identity of a controller (see the module docstring): ``robot`` as
    :func:`pinilc.sim.runtime.controller.robot_identity` gives it, ``trajectory`` its desired
    motion,
    ``memory_shape`` its memory on the control grid."""
    return dict(robot=json.loads(canonical(robot)),
                trajectory_sha256=trajectory_sha256(trajectory, scenario.control_rate, samples),
                samples=int(samples), law=str(law),
                memory_shape=[int(x) for x in memory_shape], state_size=int(state_size),
                keys=controller_keys(scenario, n))


def grid_rows(memory_rows: int, samples: int, hold: int) -> np.ndarray:
    """The rows of a full-rate memory (one row per integration step) at the control instants
    (every ``hold``-th); row 0 alone for a law without memory (its one row)."""
    if memory_rows == 1:
        return np.zeros(1, dtype=np.intp)
    return np.arange(int(samples), dtype=np.intp) * int(hold)


def differences(mine: dict, theirs: dict, prefix: str = "") -> list[str]:
    """What differs between this controller's identity and a file's, one text per field:
    ``"servo_law: the file has 'implicit', this controller 'zoh'"`` (scenario keys by their
    own name, the robot's fields as ``robot.<field>``)."""
    out = []
    for key in sorted(set(mine) | set(theirs)):
        a, b = mine.get(key), theirs.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += differences(a, b, "" if key == "keys" and not prefix else f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key}: the file has {b!r}, this controller {a!r}")
    return out


def log_sha256(log) -> str:
    """SHA-256 of a recorded trial's data (t, q, v, u as float64, with their shapes): the
    same trial gives the same hash in CSV and in NPZ."""
    h = hashlib.sha256(b"pinilc-log\0")
    for a in (log.t, log.q, log.v, log.u):
        a = np.ascontiguousarray(a, dtype="<f8")
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def digest(meta: dict, mem, state) -> str:
    """SHA-256 of the canonical JSON of every field of ``meta`` but ``digest``, and of the
    arrays (shapes and float64 bytes)."""
    body = {k: v for k, v in meta.items() if k != "digest"}
    h = hashlib.sha256(b"pinilc-learned-state\0")
    h.update(canonical(body).encode("ascii"))
    for a in (mem, state):
        a = np.ascontiguousarray(a, dtype="<f8")
        h.update(b"\0" + repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


# --------------------------------------------------------------------------- writing
def encode(*, iteration: int, identity: dict, scenario: str, logs, mem, state,
           where="state") -> bytes:
    """The bytes of a state file; checked as :func:`read_state` checks a file, so that what is
    written always loads.

    Raises
    ------
    InvalidParameterError
        For a memory or state that is not finite or exceeds :data:`MAX_ABS`.
    """
    mem = np.ascontiguousarray(mem, dtype=np.float64)
    state = np.ascontiguousarray(state, dtype=np.float64)
    for name, a in (("memory", mem), ("state", state)):
        if not np.all(np.isfinite(a)) or (a.size and float(np.max(np.abs(a))) > MAX_ABS):
            raise InvalidParameterError(
                "learned state", f"a {name} with {_bad_count(a)} value(s) not finite or beyond "
                f"{MAX_ABS:g}", f"finite numbers within +-{MAX_ABS:g} (nothing was written)",
                str(where))
    meta = dict(format=STATE_FORMAT, schema=STATE_SCHEMA, iteration=int(iteration),
                identity=identity, scenario=str(scenario), logs=[dict(e) for e in logs])
    meta = json.loads(canonical(meta))
    meta["digest"] = digest(meta, mem, state)
    check_meta(where, meta)
    check_arrays(where, meta, mem, state)
    buf = io.BytesIO()
    text = canonical(meta).encode("ascii")
    np.savez_compressed(buf, meta=np.frombuffer(text, np.uint8), mem=mem, state=state)
    return buf.getvalue()


def _bad_count(a) -> int:
    with np.errstate(invalid="ignore"):
        return int(np.count_nonzero(~np.isfinite(a) | (np.abs(a) > MAX_ABS)))


def write(path, data: bytes) -> Path:
    """Write the bytes of a state file to ``path`` atomically (:func:`pinilc.files.atomic_open`),
    after removing the temporaries of ``path`` that a killed save left (those of processes that
    no longer run, owned by this user: :func:`pinilc.files.remove_stale`)."""
    from pinilc.files import atomic_write, remove_stale

    path = Path(path)
    remove_stale(path.parent if str(path.parent) else Path("."), path.name)
    atomic_write(path, data)
    return path


# --------------------------------------------------------------------------- reading
def _expect(key, shape, dtype):
    """What :func:`pinilc.sim.results.files.read_arrays` may read of a state file: None, or the
    problem."""
    if key == "meta":
        if dtype != np.uint8 or len(shape) != 1 or not 2 <= shape[0] <= MAX_META_BYTES:
            return (f"has shape {shape} and dtype {dtype}, expected JSON text (uint8) of at "
                    f"most {MAX_META_BYTES} bytes")
        return None
    if key in ("mem", "state"):
        if dtype.kind != "f" or dtype.itemsize != 8 or dtype.hasobject:
            return f"has dtype {dtype}, expected float64 (real numbers)"
        dims = 2 if key == "mem" else 1
        if len(shape) != dims or any(x < 1 for x in shape):
            return f"has shape {shape}, expected {dims} dimension(s) of at least 1"
        if math.prod(shape) > (MAX_STATE_FLOATS if key == "mem" else MAX_STATE_SIZE):
            return f"has shape {shape}: more numbers than a learned state holds"
        return None
    return "is not an array of a learned state (it holds meta, mem and state)"


def _no_constant(name):
    raise ValueError(f"{name} is not a number a learned state holds")


def _finite_float(text):
    x = float(text)
    if not math.isfinite(x):
        raise ValueError(f"{text} is not a finite number")
    return x


def read_state(path):
    """(meta, memory on the control grid, state) of a state file, every field checked (see
    the module docstring).

    Raises
    ------
    ResultFormatError
        One line naming the file and what is wrong: missing, damaged, foreign, of another
        schema, a field of the wrong type or out of bounds, arrays that do not match the
        identity or the digest, numbers not finite.
    """
    from pinilc.sim.results.files import read_arrays

    path = Path(path)
    if not path.exists():
        raise ResultFormatError(f"{path}: no such state file")
    if not path.is_file():
        raise ResultFormatError(f"{path}: not a file (a learned state is an .npz file)")
    try:
        arrays = read_arrays(path, _expect)
    except ResultFormatError as e:
        if "\n" in str(e) or "\r" in str(e):  # one line, whatever the archive's names hold
            raise ResultFormatError(" ".join(str(e).split())) from e
        raise
    except Exception as e:  # the bytes are the file's: any failure to decode them is damage
        raise ResultFormatError(f"{path}: a damaged or foreign state file "
                                f"({type(e).__name__}: {' '.join(str(e).split())})") from e
    missing = [k for k in ("meta", "mem", "state") if k not in arrays]
    if missing:
        raise ResultFormatError(f"{path}: not a pinilc learned state (it lacks the array(s) "
                                f"{', '.join(missing)})")
    try:
        text = arrays["meta"].tobytes().decode("utf-8")
        meta = json.loads(text, parse_constant=_no_constant, parse_float=_finite_float)
    except (UnicodeDecodeError, ValueError, RecursionError) as e:
        raise ResultFormatError(f"{path}: its metadata is not valid JSON "
                                f"({type(e).__name__}: {e})") from e
    mem = arrays["mem"].astype(np.float64)
    state = arrays["state"].astype(np.float64)
    check_meta(path, meta)
    check_arrays(path, meta, mem, state)
    if meta["digest"] != digest(meta, mem, state):
        raise ResultFormatError(f"{path}: its contents do not match their digest (the file is "
                                "damaged or was edited)")
    for name, a in (("mem", mem), ("state", state)):
        if not np.all(np.isfinite(a)):
            raise ResultFormatError(f"{path}: array {name!r} holds {_bad_count(a)} number(s) "
                                    "that are not finite")
        if float(np.max(np.abs(a))) > MAX_ABS:
            raise ResultFormatError(f"{path}: array {name!r} holds numbers beyond +-{MAX_ABS:g}")
    return meta, mem, state


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def is_sha256(v) -> bool:
    """True for a SHA-256 as the state file holds it: 64 lowercase hex digits."""
    return isinstance(v, str) and bool(_HEX64.match(v))


_is_hex = is_sha256


def _is_name(v, longest: int = 255) -> bool:
    return isinstance(v, str) and len(v) <= longest and v.isprintable()


def _fields(where, obj, names, what) -> None:
    """``obj`` is an object holding exactly ``names``."""
    if not isinstance(obj, dict):
        raise ResultFormatError(f"{where}: {what} is {_show(obj)}, expected an object")
    missing = [k for k in names if k not in obj]
    if missing:
        raise ResultFormatError(f"{where}: {what} lacks the field(s) {', '.join(missing)}")
    extra = sorted(str(k) for k in obj if k not in names)
    if extra:
        raise ResultFormatError(f"{where}: {what} has field(s) schema {STATE_SCHEMA} does not "
                                f"have: {', '.join(extra[:5])}")


def _show(v) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _need(where, ok: bool, field: str, value, allowed: str) -> None:
    if not ok:
        raise ResultFormatError(f"{where}: {field} is {_show(value)}, expected {allowed}")


def _key_value_ok(v) -> bool:
    if v is None or isinstance(v, (bool, int, float)):
        return True
    if isinstance(v, str):
        return len(v) <= 4096
    if isinstance(v, list):
        return len(v) <= 4096 and all(
            isinstance(x, (int, float, str)) and not isinstance(x, bool) for x in v)
    return False


def check_meta(where, meta) -> None:
    """Every field of a state file's metadata: types, bounds, consistency.

    Raises
    ------
    ResultFormatError
        Naming ``where`` and the field.
    """
    if not isinstance(meta, dict):
        raise ResultFormatError(f"{where}: not a pinilc learned state (its metadata is a JSON "
                                f"{type(meta).__name__}, not an object)")
    fmt = meta.get("format")
    if fmt != STATE_FORMAT:
        raise ResultFormatError(f"{where}: not a pinilc learned state (format {_show(fmt)}, "
                                f"expected {STATE_FORMAT!r})")
    schema = meta.get("schema")
    if _is_int(schema) and schema in OLDER_SCHEMAS:
        raise ResultFormatError(
            f"{where}: a learned state of schema {schema} (an older pinilc), which lacks "
            f"{OLDER_SCHEMAS[schema]}; it cannot be checked against a controller, so it is "
            f"refused: this pinilc reads schema {STATE_SCHEMA} (learn the trials again to make "
            "one)")
    if schema != STATE_SCHEMA or not _is_int(schema):
        raise ResultFormatError(f"{where}: schema {_show(schema)}; this pinilc reads schema "
                                f"{STATE_SCHEMA}")
    _fields(where, meta, FIELDS, "the metadata")
    it = meta["iteration"]
    _need(where, _is_int(it) and 0 <= it <= MAX_ITERATION, "iteration", it,
          f"an integer in 0..{MAX_ITERATION} (the trials committed)")
    _need(where, isinstance(meta["scenario"], str) and 0 < len(meta["scenario"]) <= 2**20,
          "scenario", meta["scenario"], "the scenario's TOML text")
    _need(where, _is_hex(meta["digest"]), "digest", meta["digest"], "64 hex digits (SHA-256)")
    _check_identity(where, meta["identity"])
    logs = meta["logs"]
    _need(where, isinstance(logs, list) and len(logs) <= MAX_LOGS, "logs", logs,
          f"a list of at most {MAX_LOGS} logs")
    last, seen = 0, set()
    for i, entry in enumerate(logs):
        what = f"logs[{i}]"
        _fields(where, entry, LOG_FIELDS, what)
        trial = entry["trial"]
        _need(where, _is_int(trial) and last < trial <= it, f"{what}.trial", trial,
              f"a trial in {last + 1}..{it} (after the log before it, at most the iteration)")
        _need(where, _is_hex(entry["sha256"]) and entry["sha256"] not in seen,
              f"{what}.sha256", entry["sha256"], "64 hex digits, each log once")
        _need(where, _is_name(entry["name"]), f"{what}.name", entry["name"],
              "a printable name of at most 255 characters")
        last = trial
        seen.add(entry["sha256"])


def _check_identity(where, ident) -> None:
    from pinilc.model.plant import COORDINATES
    from pinilc.sim.scenario import SCENARIO_KEYS
    from pinilc.sim.scenario.keys import MAX_JOINTS

    _fields(where, ident, IDENTITY_FIELDS, "identity")
    robot = ident["robot"]
    _fields(where, robot, ROBOT_FIELDS, "identity.robot")
    _need(where, _is_hex(robot["urdf_sha256"]), "identity.robot.urdf_sha256",
          robot["urdf_sha256"], "64 hex digits (SHA-256)")
    for field, least in (("locked", 0), ("joints", 1)):
        v = robot[field]
        _need(where, isinstance(v, list) and least <= len(v) <= 4096
              and all(_is_name(x) for x in v), f"identity.robot.{field}", v,
              f"a list of at least {least} joint names")
    _need(where, _is_int(robot["screw_joint"]) and -1 <= robot["screw_joint"] < MAX_JOINTS,
          "identity.robot.screw_joint", robot["screw_joint"],
          f"an integer in -1..{MAX_JOINTS - 1}")
    _need(where, robot["coordinate"] in COORDINATES, "identity.robot.coordinate",
          robot["coordinate"], "one of " + ", ".join(map(repr, COORDINATES)))
    _need(where, _is_hex(ident["trajectory_sha256"]), "identity.trajectory_sha256",
          ident["trajectory_sha256"], "64 hex digits (SHA-256)")
    samples = ident["samples"]
    _need(where, _is_int(samples) and 1 <= samples <= MAX_STATE_FLOATS, "identity.samples",
          samples, f"an integer in 1..{MAX_STATE_FLOATS}")
    _need(where, _is_name(ident["law"], 100) and bool(ident["law"]), "identity.law",
          ident["law"], "the law's name")
    shape = ident["memory_shape"]
    _need(where, isinstance(shape, list) and len(shape) == 2
          and all(_is_int(x) and x >= 1 for x in shape)
          and shape[0] * shape[1] <= MAX_STATE_FLOATS, "identity.memory_shape", shape,
          f"[rows, columns], at most {MAX_STATE_FLOATS} numbers")
    _need(where, shape[0] == samples or shape == [1, 1], "identity.memory_shape", shape,
          f"one row per sample ({samples}), or [1, 1] for a law without memory")
    size = ident["state_size"]
    _need(where, _is_int(size) and 1 <= size <= MAX_STATE_SIZE, "identity.state_size", size,
          f"an integer in 1..{MAX_STATE_SIZE}")
    keys = ident["keys"]
    _need(where, isinstance(keys, dict), "identity.keys", keys, "an object of scenario keys")
    known = [k for k, spec in SCENARIO_KEYS.items() if spec.role == "controller"]
    missing = [k for k in known if k not in keys]
    if missing:
        raise ResultFormatError(f"{where}: its identity is incomplete: it lacks the key(s) "
                                f"{', '.join(missing[:8])}" + (" ..." if len(missing) > 8 else ""))
    extra = sorted(k for k in keys if k not in known)
    if extra:
        raise ResultFormatError(f"{where}: its identity names key(s) this pinilc does not know "
                                f"as controller keys: {', '.join(map(_show, extra[:5]))}")
    for k in known:
        _need(where, _key_value_ok(keys[k]), f"identity.keys.{k}", keys[k],
              "a number, a string, a list of them, or null")


def check_arrays(where, meta, mem, state) -> None:
    """The arrays' shapes are the identity's."""
    ident = meta["identity"]
    want = tuple(ident["memory_shape"])
    if mem.shape != want:
        raise ResultFormatError(f"{where}: array 'mem' has shape {mem.shape}; its identity says "
                                f"{want}")
    if state.shape != (ident["state_size"],):
        raise ResultFormatError(f"{where}: array 'state' has shape {state.shape}; its identity "
                                f"says ({ident['state_size']},)")


__all__ = ["FIELDS", "FILE_VALUE", "IDENTITY_FIELDS", "LOG_FIELDS", "MAX_ABS",
           "MAX_ITERATION", "MAX_LOGS", "MAX_META_BYTES", "MAX_STATE_FLOATS", "MAX_STATE_SIZE",
           "OLDER_SCHEMAS", "ROBOT_FIELDS", "STATE_FORMAT", "STATE_SCHEMA", "canonical",
           "check_arrays", "check_meta", "controller_keys", "differences", "digest", "encode",
           "grid_rows", "identity", "is_sha256", "log_sha256", "read_state",
           "trajectory_sha256", "write"]
