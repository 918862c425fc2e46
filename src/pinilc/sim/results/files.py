"""What makes a saved result stand alone and trustworthy: its manifest, its copied inputs, and
the checked reading of its arrays.

* **Inputs copied in.** A URDF ``robot`` given as a file is copied to ``input_robot.urdf``, a
  trajectory file to ``input_trajectory.csv`` / ``.npz``; the saved ``scenario.toml`` names the
  copies (relative to the result, so it opens from any folder) and the manifest the paths they
  came from. The meshes a copied URDF names are not copied: the manifest holds each one's
  SHA-256 (or null where it was not found at save time).
* **The manifest** (``manifest.json``, schema :data:`MANIFEST_SCHEMA`, written last) lists every
  file with its SHA-256 and size, and a run id (32 random hex digits) that ``summary.json``,
  ``metrics.json``, ``trials.npz`` (array ``run_id``) and ``scenario.toml`` (its first line)
  carry too. :func:`check_manifest` refuses a file whose hash differs, naming it as edited, or
  as from another run when its own run id differs.
* **Arrays read after their headers** (:func:`read_arrays`): each ``.npy`` member's header is
  read first (``numpy.lib.format``) and its shape and dtype checked against what the summary
  and the scenario allow, so no more than the expected bytes are ever decompressed.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import secrets
import shutil
import zipfile
import zlib
from pathlib import Path

import numpy as np

from pinilc.errors import ResultFormatError

MANIFEST = "manifest.json"
MANIFEST_SCHEMA = "pinilc.manifest/1"
INPUT_ROBOT = "input_robot.urdf"
#: the trajectory copy keeps the original's suffix (the reader picks CSV or NPZ by it)
INPUT_TRAJECTORIES = ("input_trajectory.csv", "input_trajectory.npz")
_RUN_ID = re.compile(r"^[0-9a-f]{32}$")
RUN_ID_LINE = "# pinilc run "
_CHUNK = 1 << 20


def new_run_id() -> str:
    """32 random hex digits naming one save of a result."""
    return secrets.token_hex(16)


def sha256_of(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(_CHUNK), b""):
            h.update(block)
    return h.hexdigest()


# --------------------------------------------------------------------------- inputs
def _mesh_hashes(urdf: Path, package_dirs=()) -> list[dict]:
    """Every mesh file the URDF names, resolved as Pinocchio would (relative to the URDF's
    folder, absolute, ``file://``, ``package://`` in ``package_dirs``), with its SHA-256."""
    try:
        text = urdf.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return []
    out = []
    for uri in sorted(set(re.findall(r"<mesh\b[^>]*\bfilename\s*=\s*[\"']([^\"']+)[\"']", text))):
        cands = []
        if uri.startswith("package://"):
            rest = uri[len("package://"):]
            cands = [Path(d) / rest for d in package_dirs] + \
                [Path(d) / rest.split("/", 1)[-1] for d in package_dirs]
        elif uri.startswith("file://"):
            cands = [Path(uri[len("file://"):])]
        else:
            cands = [Path(uri) if Path(uri).is_absolute() else urdf.parent / uri]
        found = next((c for c in cands if c.is_file()), None)
        out.append({"uri": uri, "path": None if found is None else str(found.resolve()),
                    "sha256": None if found is None else sha256_of(found)})
    return out


def copy_inputs(scenario, folder: Path) -> tuple[dict, dict]:
    """Copy the scenario's input files into ``folder``; returns (changes to the scenario's
    keys naming the copies, the manifest's ``inputs`` entry)."""
    from pinilc.sim.scenario.robot import TRAJECTORY_WORDS, _is_urdf_path

    changes, inputs = {}, {}
    robot = getattr(scenario, "robot", "paper")
    if _is_urdf_path(robot):
        src = Path(robot)
        shutil.copyfile(src, folder / INPUT_ROBOT)
        changes["robot"] = INPUT_ROBOT
        dirs = []
        try:
            dirs = list(scenario.load_robot().package_dirs)
        except Exception:  # noqa: BLE001 - the mesh list is informative; the copy is what loads
            pass
        inputs["robot"] = {"source": str(src), "file": INPUT_ROBOT,
                           "meshes": _mesh_hashes(src, dirs or [str(src.parent)])}
    traj = getattr(scenario, "trajectory", "auto")
    if traj not in TRAJECTORY_WORDS:
        src = Path(traj)
        name = INPUT_TRAJECTORIES[1] if src.suffix.lower() == ".npz" else INPUT_TRAJECTORIES[0]
        shutil.copyfile(src, folder / name)
        changes["trajectory"] = name
        inputs["trajectory"] = {"source": str(src), "file": name}
    return changes, inputs


def external_inputs(flat: dict) -> list[str]:
    """The keys of a (flattened) scenario that name files outside a result."""
    from pinilc.sim.scenario.robot import TRAJECTORY_WORDS, _is_urdf_path

    out = []
    robot = flat.get("robot", "paper")
    if isinstance(robot, str) and _is_urdf_path(robot):
        out.append(f"robot = {robot!r}")
    traj = flat.get("trajectory", "auto")
    if isinstance(traj, str) and traj not in TRAJECTORY_WORDS:
        out.append(f"trajectory = {traj!r}")
    return out


# --------------------------------------------------------------------------- manifest
def write_manifest(folder: Path, run_id: str, inputs: dict) -> dict:
    files = {}
    for p in sorted(folder.iterdir()):
        if p.name != MANIFEST and p.is_file():
            files[p.name] = {"sha256": sha256_of(p), "bytes": p.stat().st_size}
    doc = {"schema": MANIFEST_SCHEMA, "run_id": run_id, "files": files, "inputs": inputs}
    from pinilc.files import atomic_write

    atomic_write(folder / MANIFEST, json.dumps(doc, indent=1) + "\n")
    return doc


def read_manifest(d: Path) -> dict:
    path = d / MANIFEST
    if not path.is_file():
        raise ResultFormatError(f"{d} is not a complete pinilc result: {MANIFEST} is missing")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise ResultFormatError(f"{path} cannot be read: {e}") from e
    ok = (isinstance(doc, dict) and doc.get("schema") == MANIFEST_SCHEMA
          and isinstance(doc.get("run_id"), str) and _RUN_ID.match(doc["run_id"])
          and isinstance(doc.get("files"), dict) and isinstance(doc.get("inputs", {}), dict)
          and all(isinstance(k, str) and "/" not in k and k not in ("", ".", "..")
                  and isinstance(v, dict) and isinstance(v.get("sha256"), str)
                  and isinstance(v.get("bytes"), int) for k, v in doc["files"].items()))
    if not ok:
        raise ResultFormatError(f"{path}: not a manifest of schema {MANIFEST_SCHEMA!r} (a run "
                                "id of 32 hex digits and files with their sha256 and bytes)")
    return doc


def embedded_run_id(path: Path) -> str | None:
    """The run id a result file carries itself (None where it carries none or is unreadable)."""
    try:
        if path.name in ("summary.json", "metrics.json"):
            v = json.loads(path.read_text(encoding="utf-8")).get("run_id")
        elif path.name == "scenario.toml":
            with open(path, encoding="utf-8") as f:
                first = f.readline()
            v = first[len(RUN_ID_LINE):].strip() if first.startswith(RUN_ID_LINE) else None
        elif path.name == "trials.npz":
            with zipfile.ZipFile(path) as z, z.open("run_id.npy") as f:
                shape, _, dtype = _header(f)
                if dtype.kind != "U" or shape != () or dtype.itemsize > 256:
                    return None
                v = str(np.frombuffer(f.read(dtype.itemsize), dtype=dtype)[0])
        else:
            return None
    except (OSError, ValueError, KeyError, AttributeError, zipfile.BadZipFile, zlib.error):
        return None
    return v if isinstance(v, str) else None


def check_manifest(d: Path, doc: dict, needed: tuple) -> None:
    """Every file the manifest lists is there, with its size and hash; ``needed`` are listed.

    Raises
    ------
    ResultFormatError
        Naming the file: missing, from another run (its run id differs), or edited.
    """
    run_id = doc["run_id"]
    for name in needed:
        if name not in doc["files"]:
            raise ResultFormatError(f"{d / MANIFEST} does not list {name}: the files do not "
                                    "belong together")
    for name, entry in doc["files"].items():
        p = d / name
        if not p.is_file() or p.is_symlink():
            raise ResultFormatError(f"{p} is missing (the manifest lists it): the result is "
                                    "incomplete")
        if p.stat().st_size == entry["bytes"] and sha256_of(p) == entry["sha256"]:
            continue
        other = embedded_run_id(p)
        if other is not None and other != run_id:
            raise ResultFormatError(f"{p} comes from another run (run {other}; this result is "
                                    f"run {run_id}): the files do not belong together")
        raise ResultFormatError(f"{p} was changed after the result was saved (its SHA-256 "
                                f"differs from {MANIFEST}'s): refused")


# --------------------------------------------------------------------------- arrays
def _header(f):
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(f)
    if version in ((2, 0), (3, 0)):
        return np.lib.format.read_array_header_2_0(f)
    raise ValueError(f"unsupported .npy format version {version}")


_NPZ_ERRORS = (OSError, ValueError, EOFError, KeyError, RuntimeError, NotImplementedError,
               zipfile.BadZipFile, zlib.error)


def read_arrays(path: Path, expect) -> dict:
    """The arrays of a ``.npz`` archive, each checked before it is read.

    ``expect(key, shape, dtype)`` returns None for an acceptable header, else the problem in
    words; a key it does not know it refuses. Only the bytes the accepted headers announce are
    decompressed (plus one to detect trailing data).

    Raises
    ------
    ResultFormatError
        Naming the file and the member.
    """
    try:
        zf = zipfile.ZipFile(path)
    except _NPZ_ERRORS as e:
        if path.is_file() and path.read_bytes()[:6] == b"\x93NUMPY":
            raise ResultFormatError(f"{path}: is a single .npy array, not the .npz archive of "
                                    "a result") from e
        raise ResultFormatError(f"{path} cannot be read (damaged or not an .npz archive): "
                                f"{type(e).__name__}: {e}") from e
    out = {}
    with zf:
        for info in zf.infolist():
            if not info.filename.endswith(".npy"):
                raise ResultFormatError(f"{path}: holds {info.filename!r}, not an array")
            key = info.filename[:-4]
            try:
                with zf.open(info) as f:
                    shape, fortran, dtype = _header(f)
                    problem = expect(key, shape, dtype)
                    if problem is not None:
                        raise ResultFormatError(f"{path}: array {key!r} {problem}")
                    count = math.prod(shape)
                    nbytes = count * dtype.itemsize
                    data = f.read(nbytes)
                    if len(data) != nbytes:
                        raise ResultFormatError(f"{path}: array {key!r} is truncated ({len(data)} "
                                                f"of {nbytes} bytes)")
                    if f.read(1):
                        raise ResultFormatError(f"{path}: array {key!r} holds more data than "
                                                "its header says")
            except ResultFormatError:
                raise
            except _NPZ_ERRORS as e:
                raise ResultFormatError(f"{path} cannot be read (damaged archive): "
                                        f"{type(e).__name__}: {e}") from e
            a = np.frombuffer(data, dtype=dtype, count=count)
            out[key] = a.reshape(shape, order="F" if fortran else "C").copy()
    return out


__all__ = ["INPUT_ROBOT", "INPUT_TRAJECTORIES", "MANIFEST", "MANIFEST_SCHEMA", "RUN_ID_LINE",
           "check_manifest", "copy_inputs", "embedded_run_id", "external_inputs",
           "new_run_id", "read_arrays", "read_manifest", "sha256_of", "write_manifest"]
