"""The one-time build of an engine: whether it is due, one build per machine, and saying so.

numba compiles an engine's entry points (``run_trial`` for continuous control, ``run_sampled``
for the sampled regime: :data:`ENTRY_POINTS`, each ``cache=True`` and compiled only when a run
uses it) for each new signature of their arguments and stores the machine code where its cache
locator puts it for the engine module that :func:`pinilc.sim.engines.codegen.load_engine`
writes: ``<cache>/__pycache__`` beside the module by default, or, with ``NUMBA_CACHE_DIR`` set,
``$NUMBA_CACHE_DIR/<folder>_<SHA-1 of the module's folder>``. There
``<module>.<entry>-<line>.py<XY>.nbi`` is the index (numba's version, then a pickle of the
module file's stamp and ``{(signature, target, code hashes): data file}``), with one ``.nbc``
data file per signature. :func:`index_files` asks numba's own cache machinery
(``numba.core.caching.FunctionCache`` of a stand-in function with the entry point's file, name
and first line) for that path and stamp, so the two always agree; only if numba's internals
differ does it fall back to the two rules above.

:func:`is_cached` reads that index: a build is due when no entry of a fresh index (this
numba's, stamped with the module's text) has the call's signature. :func:`ensure_built` runs the
build, if due, under a lock on the engine module (``fcntl.flock`` on
``<cache>/locks/<module>.lock``), so that parallel processes (a study's pool, a sweep's
workers, pytest-xdist) build each signature once: the others wait and load it from the cache.
It calls ``on_build(engine)`` first -- where the command line prints :func:`build_note` -- and
keeps the measured time (``<cache>/build_seconds.json``, one entry per variant and entry point,
:func:`build_key`) for the next note's estimate, :func:`expected_seconds`. The builder writes
its pid and start time into the lock file; a process that finds the lock held says so
(``on_wait``, by default :func:`print_wait_note` when ``on_build`` is given) before it waits.
"""

from __future__ import annotations

import ast
import contextlib
import contextvars
import functools
import hashlib
import json
import os
import pickle
import sys
import time
import types
from pathlib import Path

from pinilc.files import atomic_write
from pinilc.sim.engines import cache, codegen

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no lock, parallel builds may repeat
    fcntl = None

#: build time [s] of each engine when none was measured on this machine: a fresh build of the
#: continuous driver in its own process on a quiet 2-core machine (2026-12-20, numba's compile
#: events: compiled 72-76 s, Pinocchio 69 s)
DEFAULT_SECONDS = {"compiled": 75.0, "pinocchio": 70.0, "native": 70.0}
#: build time [s] of an engine's variant for one law (``engine/law/folds``,
#: :func:`pinilc.sim.engines.variants.variant_name`) when none was measured on this machine: the
#: costliest continuous one, eq. (7) implicit, in a fresh cache (2026-12-21, 2-core machine,
#: 38 s of CPU; benchmarks/bench_build.py); the Pinocchio engine's taken to be the same
VARIANT_SECONDS = {"compiled": 40.0, "pinocchio": 40.0, "native": 40.0}
#: the measured build times, in the cache directory
RECORD_NAME = "build_seconds.json"
#: the cached entry points of an engine module (:mod:`pinilc.sim.engines.kernel`): continuous
#: control, the sampled regime (``control_rate``), and the run-time controller's sample
#: (:class:`pinilc.sim.runtime.controller.ServoController`, the array form of ``control_sample``); a
# run
#: compiles the one it calls
ENTRY_POINTS = ("run_trial", "run_sampled", "control_sample_array")
#: the default entry point (continuous control)
ENTRY_POINT = ENTRY_POINTS[0]


#: the first lines of a module's functions, by the SHA-256 of its text
_FIRST_LINES: dict[bytes, dict[str, int]] = {}


def _first_line(text: bytes, entry: str) -> int | None:
    """The first line of the module-level function ``entry`` in the module text ``text`` (that
    of its first decorator, as Python's ``co_firstlineno``), None if it has none."""
    digest = hashlib.sha256(text).digest()
    lines = _FIRST_LINES.get(digest)
    if lines is None:
        try:
            tree = ast.parse(text)
        except (SyntaxError, ValueError):
            tree = ast.Module(body=[], type_ignores=[])
        lines = {node.name: min([node.lineno] + [d.lineno for d in node.decorator_list])
                 for node in tree.body
                 if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))}
        if len(_FIRST_LINES) > 32:
            _FIRST_LINES.clear()
        _FIRST_LINES[digest] = lines
    return lines.get(entry)


def _numba_cache_file(source: Path, text: bytes, entry: str):
    """numba's own index file object for ``entry`` of the module ``source`` (whose text is
    ``text``): its ``FunctionCache`` built for a stand-in function with the entry point's file,
    name and first line, so that the locator (``NUMBA_CACHE_DIR``, ``__pycache__``, the user-wide
    cache, ...), the file name and the source stamp are numba's. None when the module has no
    such function, no locator takes it, or numba's internals are not the expected ones."""
    line = _first_line(text, entry)
    if line is None or not entry.isidentifier():
        return None
    try:
        from numba.core.caching import FunctionCache

        code = (lambda: None).__code__
        fields = {"co_filename": str(source), "co_firstlineno": line, "co_name": entry}
        if hasattr(code, "co_qualname"):  # Python >= 3.11
            fields["co_qualname"] = entry
        stub = types.FunctionType(code.replace(**fields), {}, entry)
        stub.__qualname__ = entry
        cache_file = FunctionCache(stub)._cache_file
        if not (isinstance(cache_file._index_path, str) and hasattr(cache_file, "_source_stamp")):
            return None
    except Exception:  # noqa: BLE001 - another numba, or no locator: the fallback below
        return None
    return cache_file


def _fallback_dirs(source: Path) -> list[Path]:
    """Where numba puts the cache of a module (its rule, for a numba whose internals
    :func:`_numba_cache_file` cannot use): ``$NUMBA_CACHE_DIR/<folder>_<SHA-1 of the folder>``
    if set, else ``__pycache__`` beside the module."""
    dirs = []
    try:
        from numba.core import config

        user_dir = getattr(config, "CACHE_DIR", "")
    except Exception:  # noqa: BLE001
        user_dir = os.environ.get("NUMBA_CACHE_DIR", "")
    if user_dir:
        folder = os.path.dirname(os.path.abspath(source))
        sub = "_".join([os.path.basename(folder), hashlib.sha1(folder.encode()).hexdigest()])
        dirs.append(Path(user_dir) / sub)
    dirs.append(source.parent / "__pycache__")
    return dirs


def _fallback_index_files(source: Path, entry: str) -> list[Path]:
    tag = f"py{sys.version_info[0]}{sys.version_info[1]}{getattr(sys, 'abiflags', '')}"
    found = []
    for folder in _fallback_dirs(source):
        found += sorted(folder.glob(f"{source.stem}.{entry}-*.{tag}.nbi"))
    return found


def index_files(module_path, entry: str = ENTRY_POINT) -> list[Path]:
    """numba's index files of the entry point ``entry`` in the engine module ``module_path``
    (this Python), where numba writes them (``NUMBA_CACHE_DIR`` honoured)."""
    source = Path(module_path)
    try:
        text = source.read_bytes()
    except OSError:
        return []
    cache_file = _numba_cache_file(source, text, entry)
    if cache_file is None:
        return _fallback_index_files(source, entry)
    index = Path(cache_file._index_path)
    return [index] if index.is_file() else []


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
    cache_file = _numba_cache_file(source, text, entry)
    if cache_file is not None:
        indexes = [Path(cache_file._index_path)]
        stamps = (cache_file._source_stamp,)
    else:  # numba's rule and both stamps numba has used (content hash, then mtime and size)
        indexes = _fallback_index_files(source, entry)
        stamps = (hashlib.sha256(text).digest(), (st.st_mtime, st.st_size))
    found = []
    for index in indexes:
        try:
            with open(index, "rb") as f:
                if pickle.load(f) != numba.__version__:
                    continue
                stamp, overloads = pickle.loads(f.read())
        except Exception:  # noqa: BLE001 - absent, damaged or foreign: numba ignores it too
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


def is_built(engine: str, entry: str = ENTRY_POINT, law: str | None = None,
             folds=None) -> bool:
    """Whether numba's cache holds any compiled ``entry`` of ``engine`` (for every law, or its
    variant for ``law`` with ``folds``; a first call of a new signature may still compile:
    :func:`is_cached` tells for given arguments)."""
    return bool(cached_signatures(codegen.engine_path(engine, law=law, folds=folds), entry))


#: how long a process that finds the build lock held, but no builder named in it, keeps trying
#: before it says it waits [s]: the holder may be only loading the machine code
WAIT_GRACE = 0.5


def lock_path(module_path) -> Path:
    """The build lock of the engine module ``module_path``."""
    return Path(module_path).parent / "locks" / f"{Path(module_path).stem}.lock"


def lock_holder(module_path) -> dict:
    """Who builds under the lock of ``module_path``: ``{"pid", "started" (time.time()),
    "build" (a :func:`build_key`)}`` as the builder wrote it, ``{}`` if none is named."""
    try:
        data = json.loads(lock_path(module_path).read_text(encoding="utf-8") or "{}")
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _try_lock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


class _Lock:
    """The held build lock: :meth:`announce` names this process as the builder in it."""

    def __init__(self, f=None):
        self._f = f
        self._named = False

    def announce(self, key: str) -> None:
        if self._f is None:  # pragma: no cover - no fcntl
            return
        with contextlib.suppress(OSError):  # only for the note of a waiting process
            self._f.seek(0)
            self._f.truncate()
            self._f.write(json.dumps({"pid": os.getpid(), "started": time.time(),
                                      "build": key}).encode())
            self._f.flush()
            self._named = True

    def clear(self) -> None:
        if self._named:
            with contextlib.suppress(OSError):
                self._f.seek(0)
                self._f.truncate()
                self._f.flush()
            self._named = False


@contextlib.contextmanager
def _module_lock(module_path: Path, on_wait=None):
    """An exclusive lock on the engine module, across processes (none without fcntl).

    When another process holds it, ``on_wait(holder)`` (:func:`lock_holder`) is called before
    the blocking wait.
    """
    if fcntl is None:  # pragma: no cover
        yield _Lock()
        return
    path = lock_path(module_path)
    path.parent.mkdir(exist_ok=True)
    with open(path, "a+b") as f:
        fd = f.fileno()
        if not _try_lock(fd):
            holder = lock_holder(module_path)
            deadline = time.monotonic() + WAIT_GRACE
            acquired = False
            while not holder and time.monotonic() < deadline:  # maybe only loading
                time.sleep(0.05)
                acquired = _try_lock(fd)
                if acquired:
                    break
                holder = lock_holder(module_path)
            if not acquired:
                if on_wait is not None:
                    on_wait(holder)
                fcntl.flock(fd, fcntl.LOCK_EX)
        lock = _Lock(f)
        if os.fstat(fd).st_size:  # named by a builder that died: no longer true
            lock._named = True
            lock.clear()
        try:
            yield lock
        finally:
            lock.clear()
            fcntl.flock(fd, fcntl.LOCK_UN)


def ensure_built(driver, args, on_build=None, entry: str = ENTRY_POINT,
                 on_wait=None) -> float | None:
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
    on_wait : callable, optional
        ``on_wait(engine, holder)``, called when another process holds the build lock, before
        waiting for it (``holder``: :func:`lock_holder`, ``{}`` if unknown). Default:
        :func:`print_wait_note` (stderr) when ``on_build`` is given, else nothing.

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
    if on_wait is None and on_build is not None:
        on_wait = print_wait_note
    dispatcher = getattr(driver, entry)
    sig = signature(driver, args, entry)
    key = build_key(getattr(driver, "VARIANT", driver.ENGINE), entry)
    waiting = None if on_wait is None else functools.partial(on_wait, driver.ENGINE)
    with _module_lock(Path(driver.__file__), waiting) as lock:
        if sig in cached_signatures(driver.__file__, entry):  # built by another process meanwhile
            dispatcher.compile(sig)  # loads it from the cache
            return None
        lock.announce(key)
        if on_build is not None:
            token = _BUILDING.set(key)  # the note's estimate is this variant's
            try:
                on_build(driver.ENGINE)
            finally:
                _BUILDING.reset(token)
        t0 = time.perf_counter()
        dispatcher.compile(sig)  # numba saves it in the cache, still under the lock
        seconds = time.perf_counter() - t0
    record_build(key, seconds)
    return seconds


#: bytes the cache check writes (and deletes again): more than pinilc's own files of a build
#: (the generated dynamics and the engine modules, ~8 KB each)
CACHE_PROBE_BYTES = 64 * 1024


def check_cache() -> Path:
    """Check, before any work, that the engine cache can take a build; return its directory.

    The directory (:func:`pinilc.sim.engines.cache.cache_dir`) must be a directory or
    creatable, and a file of :data:`CACHE_PROBE_BYTES` must be writable there (so a read-only
    file system, missing permissions and a full disk all count) along with its ``locks``
    folder. Nothing is left behind.

    Raises
    ------
    InvalidParameterError
        The cache cannot be a directory, or is not writable (read-only, permissions): the
        message names the directory and ``PINILC_CACHE_DIR``.
    OutputError
        The disk under the cache is full (or over its quota).
    """
    import errno
    import tempfile

    from pinilc.errors import InvalidParameterError, OutputError

    path = cache.cache_dir()
    name = cache.CACHE_ENV if os.environ.get(cache.CACHE_ENV) else "engine cache directory"
    try:
        (path / "locks").mkdir(exist_ok=True)
        with tempfile.TemporaryFile(dir=path, prefix=".pinilc-probe-") as f:
            f.write(b"\0" * CACHE_PROBE_BYTES)
            f.flush()
    except OSError as e:
        if e.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)):
            raise OutputError(path, "has no room for the compiled engines (no space left on "
                              f"the device); free some space, or set {cache.CACHE_ENV} to a "
                              "directory on another disk") from e
        raise InvalidParameterError(name, str(path), f"a writable directory ({e.strerror or e}; "
                                    f"set {cache.CACHE_ENV} to one)",
                                    "compiled engine cache") from e
    return path


#: the build key of the build whose ``on_build`` runs (for :func:`build_note`'s estimate)
_BUILDING: contextvars.ContextVar = contextvars.ContextVar("pinilc_building", default=None)


def build_key(engine: str, entry: str = ENTRY_POINT) -> str:
    """The name a build's time is kept under: the engine (or its variant, ``engine/law``), or
    ``engine:entry`` for an entry other than the continuous driver."""
    return engine if entry == ENTRY_POINT else f"{engine}:{entry}"


def _records() -> dict[str, float]:
    try:
        data = json.loads((cache.cache_dir() / RECORD_NAME).read_text(encoding="utf-8"))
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
    variant = engine.split(":")[0]
    base, _, law = variant.partition("/")
    return (VARIANT_SECONDS if law else DEFAULT_SECONDS)[base], "measured on a 2-core machine"


def record_build(engine: str, seconds: float) -> None:
    """Keep ``seconds`` as ``engine``'s build time for :func:`expected_seconds`."""
    data = _records()
    data[engine] = round(float(seconds), 1)
    with contextlib.suppress(OSError):  # an estimate only: a read-only cache keeps the default
        atomic_write(cache.cache_dir() / RECORD_NAME, json.dumps(data, sort_keys=True) + "\n")


def build_note(engine: str) -> str:
    """The sentence announcing a build of ``engine`` (within :func:`ensure_built`'s
    ``on_build``, the estimate and the law are those of the variant being built)."""
    key = _BUILDING.get()
    if key is None or key.split(":")[0].partition("/")[0] != engine:
        key = engine
    seconds, source = expected_seconds(key)
    law = key.split(":")[0].partition("/")[2]
    if law:
        source += f", for the law {law!r}"
    return (f"building the {engine} engine once for this machine, about {seconds:.0f} s "
            f"({source}); later runs load it from {cache.cache_dir()}")


def print_note(engine: str, stream=None) -> None:
    """Print :func:`build_note` on ``stream`` (default: stderr), above any tqdm bar."""
    from tqdm import tqdm

    tqdm.write(build_note(engine), file=sys.stderr if stream is None else stream)


def wait_note(engine: str, holder: dict | None = None) -> str:
    """The sentence of a process waiting for another's build of ``engine`` (``holder``: the
    builder as :func:`lock_holder` gives it)."""
    holder = holder or {}
    who = []
    if isinstance(holder.get("pid"), int):
        who.append(f"pid {holder['pid']}")
    started = holder.get("started")
    if isinstance(started, (int, float)):
        ago = max(0.0, time.time() - started)
        who.append(f"started {time.strftime('%H:%M:%S', time.localtime(started))}, "
                   f"{ago:.0f} s ago")
    said = [", ".join(who)] if who else []
    key = holder.get("build") if isinstance(holder.get("build"), str) else engine
    with contextlib.suppress(KeyError, ValueError):
        said.append(f"a build takes about {expected_seconds(key)[0]:.0f} s")
    detail = f" ({'; '.join(said)})" if said else ""
    return (f"waiting for another process's build of the {engine} engine{detail}; "
            f"this one goes on when it is done")


def print_wait_note(engine: str, holder: dict | None = None, stream=None) -> None:
    """Print :func:`wait_note` on ``stream`` (default: stderr), above any tqdm bar."""
    from tqdm import tqdm

    tqdm.write(wait_note(engine, holder), file=sys.stderr if stream is None else stream)


__all__ = ["CACHE_PROBE_BYTES", "DEFAULT_SECONDS", "ENTRY_POINT", "ENTRY_POINTS", "RECORD_NAME",
           "VARIANT_SECONDS",
           "WAIT_GRACE", "build_key", "build_note", "cached_signatures", "check_cache",
           "ensure_built", "expected_seconds",
           "index_files", "is_built", "is_cached", "lock_holder", "lock_path", "print_note",
           "print_wait_note", "record_build", "signature", "wait_note"]
