"""The one-time build of an engine: whether it is due, one build per machine, and saying so.

numba compiles an engine's entry points (``run_trial`` for continuous control, ``run_sampled``
for the sampled regime: :data:`ENTRY_POINTS`, each ``cache=True`` and compiled only when a run
uses it) for each new signature of their arguments and stores the machine code beside the
engine module that :func:`pinilc.sim.engines.codegen.load_engine` writes:
``<cache>/__pycache__/<module>.<entry>-<line>.py<XY>.nbi`` is the index (numba's
version, then a pickle of the module file's SHA-256 stamp and ``{(signature, target, code
hashes): data file}``), with one ``.nbc`` data file per signature.

:func:`is_cached` reads that index: a build is due when no entry of a fresh index (this
numba's, stamped with the module's text) has the call's signature. :func:`ensure_built` runs the
build, if due, under a lock on the engine module (``fcntl.flock`` on
``<cache>/locks/<module>.lock``), so that parallel processes (a study's pool, a sweep's
workers, pytest-xdist) build each signature once: the others wait and load it from the cache.
It calls ``on_build(engine)`` first -- where the command line prints :func:`build_note` -- and
keeps the measured time (``<cache>/build_seconds.json``) for the next note's estimate,
:func:`expected_seconds`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import pickle
import sys
import time
from pathlib import Path

from pinilc.files import atomic_write
from pinilc.sim.engines import codegen

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no lock, parallel builds may repeat
    fcntl = None

#: build time [s] of each engine when none was measured on this machine: a fresh build of the
#: continuous driver in its own process on a quiet 2-core machine (session 6, numba's compile
#: events: compiled 72-76 s, Pinocchio 69 s)
DEFAULT_SECONDS = {"compiled": 75.0, "pinocchio": 70.0}
#: the measured build times, in the cache directory
RECORD_NAME = "build_seconds.json"
#: the cached entry points of an engine module (:mod:`pinilc.sim.engines.kernel`): continuous
#: control, the sampled regime (``control_rate``), and the run-time controller's sample
#: (:class:`pinilc.sim.runtime.ServoController`, the array form of ``control_sample``); a run
#: compiles the one it calls
ENTRY_POINTS = ("run_trial", "run_sampled", "control_sample_array")
#: the default entry point (continuous control)
ENTRY_POINT = ENTRY_POINTS[0]


def index_files(module_path, entry: str = ENTRY_POINT) -> list[Path]:
    """numba's index files of the entry point ``entry`` in the engine module ``module_path``
    (this Python)."""
    path = Path(module_path)
    tag = f"py{sys.version_info[0]}{sys.version_info[1]}{getattr(sys, 'abiflags', '')}"
    return sorted((path.parent / "__pycache__").glob(f"{path.stem}.{entry}-*.{tag}.nbi"))


def cached_signatures(module_path, entry: str = ENTRY_POINT) -> list[tuple]:
    """The argument signatures of the entry point ``entry`` numba's cache holds for
    ``module_path``.

    Only a fresh index counts: this numba's version and the module file's stamp (numba ignores
    any other).
    """
    import numba

    source = Path(module_path)
    try:
        text = source.read_bytes()
        st = source.stat()
    except OSError:
        return []
    stamps = (hashlib.sha256(text).digest(), (st.st_mtime, st.st_size))
    found = []
    for index in index_files(source, entry):
        try:
            with open(index, "rb") as f:
                if pickle.load(f) != numba.__version__:
                    continue
                stamp, overloads = pickle.loads(f.read())
        except Exception:  # noqa: BLE001 - a damaged or foreign index: numba ignores it too
            continue
        if stamp in stamps:
            found += [key[0] for key in overloads]
    return found


def signature(driver, args, entry: str = ENTRY_POINT) -> tuple:
    """numba's signature of ``driver.<entry>(*args)`` (the types it compiles for)."""
    dispatcher = getattr(driver, entry)
    return tuple(dispatcher.typeof_pyval(a) for a in args)


def is_cached(driver, args, entry: str = ENTRY_POINT) -> bool:
    """Whether ``driver.<entry>(*args)`` runs without compiling (in memory or on disk)."""
    sig = signature(driver, args, entry)
    return (sig in getattr(driver, entry).overloads
            or sig in cached_signatures(driver.__file__, entry))


def is_built(engine: str, entry: str = ENTRY_POINT) -> bool:
    """Whether numba's cache holds any compiled ``entry`` of ``engine`` (a first call of a new
    signature may still compile; :func:`is_cached` tells for given arguments)."""
    return bool(cached_signatures(codegen.engine_path(engine), entry))


@contextlib.contextmanager
def _module_lock(module_path: Path):
    """An exclusive lock on the engine module, across processes (none without fcntl)."""
    if fcntl is None:  # pragma: no cover
        yield
        return
    locks = Path(module_path).parent / "locks"
    locks.mkdir(exist_ok=True)
    with open(locks / f"{Path(module_path).stem}.lock", "a+b") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def ensure_built(driver, args, on_build=None, entry: str = ENTRY_POINT) -> float | None:
    """Compile ``driver.<entry>`` for ``args`` unless numba's cache holds it.

    Parameters
    ----------
    driver : module
        An engine module (:func:`pinilc.sim.engines.codegen.load_engine`).
    args : tuple
        The arguments of a ``run_trial`` (or ``run_sampled``) call.
    on_build : callable, optional
        ``on_build(engine)``, called before a build starts (not when another process has just
        built it).
    entry : str
        The entry point, one of :data:`ENTRY_POINTS`.

    Returns
    -------
    float or None
        The build's duration [s] (also kept for :func:`expected_seconds`), None if nothing was
        built here.
    """
    if entry not in ENTRY_POINTS:
        raise ValueError(f"entry must be one of {ENTRY_POINTS}, got {entry!r}")
    if is_cached(driver, args, entry):
        return None
    dispatcher = getattr(driver, entry)
    sig = signature(driver, args, entry)
    with _module_lock(Path(driver.__file__)):
        if sig in cached_signatures(driver.__file__, entry):  # built by another process meanwhile
            dispatcher.compile(sig)  # loads it from the cache
            return None
        if on_build is not None:
            on_build(driver.ENGINE)
        t0 = time.perf_counter()
        dispatcher.compile(sig)  # numba saves it in the cache, still under the lock
        seconds = time.perf_counter() - t0
    record_build(build_key(driver.ENGINE, entry), seconds)
    return seconds


def build_key(engine: str, entry: str = ENTRY_POINT) -> str:
    """The name a build's time is kept under: the engine, or ``engine:entry`` for an entry
    other than the continuous driver."""
    return engine if entry == ENTRY_POINT else f"{engine}:{entry}"


def _records() -> dict[str, float]:
    try:
        data = json.loads((codegen.cache_dir() / RECORD_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict):
        return {}
    return {k: float(v) for k, v in data.items() if isinstance(v, (int, float)) and v > 0}


def expected_seconds(engine: str) -> tuple[float, str]:
    """How long a build of ``engine`` (a :func:`build_key`) takes [s], and where the figure
    comes from."""
    measured = _records().get(engine)
    if measured is not None:
        return measured, "its last build on this machine"
    return DEFAULT_SECONDS[engine.split(":")[0]], "measured on a 2-core machine"


def record_build(engine: str, seconds: float) -> None:
    """Keep ``seconds`` as ``engine``'s build time for :func:`expected_seconds`."""
    data = _records()
    data[engine] = round(float(seconds), 1)
    with contextlib.suppress(OSError):  # an estimate only: a read-only cache keeps the default
        atomic_write(codegen.cache_dir() / RECORD_NAME, json.dumps(data, sort_keys=True) + "\n")


def build_note(engine: str) -> str:
    """The sentence announcing a build of ``engine``."""
    seconds, source = expected_seconds(engine)
    return (f"building the {engine} engine once for this machine, about {seconds:.0f} s "
            f"({source}); later runs load it from {codegen.cache_dir()}")


def print_note(engine: str, stream=None) -> None:
    """Print :func:`build_note` on ``stream`` (default: stderr), above any tqdm bar."""
    from tqdm import tqdm

    tqdm.write(build_note(engine), file=sys.stderr if stream is None else stream)


__all__ = ["DEFAULT_SECONDS", "ENTRY_POINT", "ENTRY_POINTS", "RECORD_NAME", "build_key",
           "build_note", "cached_signatures",
           "ensure_built", "expected_seconds", "index_files", "is_built", "is_cached",
           "print_note", "record_build", "signature"]
