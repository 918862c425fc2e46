"""Writing files safely: atomic files, whole-directory replacement, output checks before work.

* :func:`atomic_open` / :func:`atomic_write`: a file appears under its final name complete, or
  not at all (temporary name beside it, fsync, ``os.replace``).
* :func:`replace_dir`: a directory written under a temporary sibling name takes the place of
  the old one as a whole (``renameat2(RENAME_EXCHANGE)`` on Linux), so the old one stays
  complete until the new one is.
* :func:`check_output_dir`: before any work, an output location that is a file, lies under a
  file, is not writable or lacks the disk space needed is refused with an :class:`OutputError`
  naming the path and the problem.
* :func:`remove_stale`: temporary files and directories left by an interrupted write (by a
  process that no longer runs) are deleted.
* :func:`output_lock`: one writer per output directory (``fcntl.flock`` on the directory);
  a second is refused with an :class:`OutputError`; the lock ends with its process (forked
  children do not keep it).

Temporary names are ``.<name>.pinilc-<pid>-<token>.part`` (files) and
``.<name>.pinilc-<pid>-<token>.tmp`` / ``.old`` (directories), ``<token>`` 16 random hex
digits (:func:`temp_name`); the process id tells a live writer's temporary from a stale one.
Only names of exactly that form, owned by the current user, are ever cleaned: a user's
``.notes.999999-abc.part`` is left alone.
A disk that fills up (``ENOSPC``, ``EDQUOT``, ``EFBIG``), a read-only file system or an I/O
error while writing raises :class:`~pinilc.errors.OutputError` (an ``OSError``).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import os
import re
import secrets
import shutil
import tempfile
from pathlib import Path

from pinilc.errors import InvalidParameterError, OutputError

#: errno values that mean "the disk cannot take this write" (turned into OutputError)
DISK_ERRNOS = frozenset(e for e in (errno.ENOSPC, getattr(errno, "EDQUOT", None), errno.EFBIG,
                                    errno.EROFS, errno.EIO) if e is not None)

_TEMP = re.compile(r"^\.(?P<name>.+)\.pinilc-(?P<pid>\d+)-[0-9a-f]{16}\.(?P<kind>part|tmp|old)$")
#: characters a temporary name adds to the target's (``.`` + ``.pinilc-<pid>-<16>.part``)
TEMP_NAME_EXTRA = len(".") + len(".pinilc-") + 10 + len("-") + 16 + len(".part")


def temp_name(name: str, kind: str) -> str:
    """``.<name>.pinilc-<pid>-<16 random hex>.<kind>`` (``kind``: part, tmp or old)."""
    return f".{name}.pinilc-{os.getpid()}-{secrets.token_hex(8)}.{kind}"


def is_temp_name(name: str) -> bool:
    """True for the name of a temporary file or directory of pinilc's writes."""
    return bool(_TEMP.match(name))


def bytes_text(n: float) -> str:
    """A byte count for messages: ``"1.2 MiB"``, ``"298 GiB"``."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024.0 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1024.0
    return f"{n:.3g} PiB"  # pragma: no cover


def _disk_error(path, e: OSError) -> OutputError:
    what = "no space left on the device" if e.errno == errno.ENOSPC else (e.strerror or str(e))
    return OutputError(path, f"cannot be written: {what}")


@contextlib.contextmanager
def atomic_open(path, mode: str = "wb", **kwargs):
    """Open a temporary file beside ``path``; on a clean exit it is flushed, fsynced and renamed
    onto ``path`` (``os.replace``), on an error it is deleted. The file gets the permissions of
    a plain ``open`` (0666 less the umask), not ``mkstemp``'s 0600.

    ``mode`` is ``"wb"`` or ``"w"``; ``kwargs`` go to :func:`os.fdopen` (encoding, newline).

    Raises
    ------
    OutputError
        If the temporary file cannot be created (missing or unwritable directory), or the disk
        or the file system refuses the write or the rename (full, read-only, I/O error,
        permissions); ``path`` is then unchanged.
    """
    path = Path(path)
    try:
        tmp = path.parent / temp_name(path.name, "part")
        # O_EXCL: never an existing file; mode 0666 less the umask, as a plain open
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0),
                     0o666)
    except OSError as e:
        raise OutputError(path, f"cannot be written: {e.strerror or e}") from e
    try:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(e, OutputError):
            raise
        raise _disk_error(path, e) from e
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write(path, data: bytes | str) -> Path:
    """Write ``data`` (bytes, or text as UTF-8 with ``\\n`` newlines) to ``path`` atomically."""
    if isinstance(data, str):
        with atomic_open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(data)
    else:
        with atomic_open(path, "wb") as fh:
            fh.write(data)
    return Path(path)


# --------------------------------------------------------------------------- directories
def temp_dir_beside(target) -> Path:
    """A new empty directory ``.<name>.pinilc-<pid>-<token>.tmp`` beside ``target`` (for
    :func:`replace_dir`); the parent is created if needed."""
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.parent / temp_name(target.name, "tmp")
        os.mkdir(tmp, 0o777)  # a plain mkdir's permissions (less the umask)
        return tmp
    except OSError as e:
        raise OutputError(target, f"cannot be written: {e.strerror or e}") from e


def _exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where
    the call or the flag is not available."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_uint]
    renameat2.restype = ctypes.c_int
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP, getattr(errno, "ENOTSUP", -1)):
        return False
    raise OSError(err, os.strerror(err), str(b))


def replace_dir(new, target) -> Path:
    """Put the complete directory ``new`` at ``target`` and delete the old ``target``.

    ``new`` must be a sibling of ``target`` (see :func:`temp_dir_beside`). Where the kernel
    can swap two directories (Linux >= 3.15) the swap is one atomic step: a reader sees either
    the old or the new directory, and an interruption leaves one of them at ``target`` and the
    other under a temporary name that :func:`remove_stale` deletes. Elsewhere the old
    directory is first renamed aside (a short window with no ``target``).
    """
    new, target = Path(new), Path(target)
    try:
        if not target.exists():
            os.rename(new, target)
            return target
        if _exchange(new, target):
            shutil.rmtree(new)  # now the old directory
            return target
        old = target.parent / temp_name(target.name, "old")
        os.rename(target, old)
        os.rename(new, target)
        shutil.rmtree(old)
    except OSError as e:
        raise OutputError(target, f"cannot be replaced: {e.strerror or e}") from e
    return target


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale(directory, name: str | None = None) -> list[Path]:
    """Delete the temporary files and directories in ``directory`` left by interrupted writes
    of processes that no longer run (``.<name>.pinilc-<pid>-<token>.part/.tmp/.old``, owned by
    the current user); only those of ``name`` if given. Nothing else is touched.

    Returns the paths removed. Errors while removing are ignored (the next call retries).
    """
    d = Path(directory)
    removed = []
    try:
        entries = list(d.iterdir())
    except OSError:
        return removed
    for p in entries:
        m = _TEMP.match(p.name)
        if m is None or (name is not None and m["name"] != name) or _pid_alive(int(m["pid"])):
            continue
        try:
            if p.lstat().st_uid != os.getuid():
                continue
        except OSError:
            continue
        with contextlib.suppress(OSError):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
            removed.append(p)
    return removed


# --------------------------------------------------------------------------- checks
def _probe(directory: Path) -> OSError | None:
    """None if a file can be created in ``directory``, else the error."""
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".pinilc-probe-")
    except OSError as e:
        return e
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(tmp)
    return None



def user_path(path, name: str = "path") -> Path:
    """A path the user gave, ``~`` expanded; a ``~`` path without a known home directory (no
    ``HOME`` and no passwd entry, as in a container run with ``--user``) is refused naming it,
    not a traceback."""
    try:
        return Path(os.fsdecode(path)).expanduser()
    except RuntimeError as e:  # Path.expanduser: "Could not determine home directory."
        raise InvalidParameterError(name, os.fsdecode(path), "a path without '~' (the home "
                                    "directory is unknown here: HOME is not set and the user "
                                    "has no passwd entry)") from e


def check_output_dir(path, *, name: str = "out", need_bytes: int = 0,
                     beside: bool = False) -> Path:
    """Check an output directory before any work is done; return it as a Path.

    Checks: ``path`` is not empty; it is a directory or does not exist yet; no part of it is a
    file; the directory (or the nearest existing ancestor it would be created in) is writable,
    tried by creating a file there (so read-only file systems and ACLs count, and so does
    root's exemption); and, for ``need_bytes`` > 0, that much disk is free there.

    Parameters
    ----------
    path : str or os.PathLike
        The output directory.
    name : str
        The parameter's name in messages (``"out"``, ``"--out"``).
    need_bytes : int
        [B] estimated size of the output (0: no disk check).
    beside : bool
        The output is written beside ``path`` and swapped in (:func:`replace_dir`): the parent
        must be writable too.

    Raises
    ------
    InvalidParameterError
        For an empty path (it would mean the current directory).
    OutputError
        Naming the path and the problem.
    """
    if path is None or (isinstance(path, (str, bytes)) and not str(path).strip()):
        raise InvalidParameterError(name, path, "a directory path (an empty path would write "
                                    "into the current directory; write . for that)")
    p = user_path(path, name)
    check_path_usable(p, temp=beside)
    if p.exists() and not p.is_dir():
        raise OutputError(p, "exists and is not a directory")
    probe_dirs = []
    if p.is_dir():
        probe_dirs.append(p)
    ancestor = p.parent if (beside or not p.is_dir()) else p
    for a in (ancestor, *ancestor.parents):
        if a.exists():
            if not a.is_dir():
                raise OutputError(p, f"cannot be created: {a} is a file, not a directory")
            break
    else:  # pragma: no cover - the root always exists
        a = Path(p.anchor or ".")
    if a not in probe_dirs:
        probe_dirs.append(a)
    for d in probe_dirs:
        err = _probe(d)
        if err is not None:
            where = "is not writable" if d == p else f"cannot be created: {d} is not writable"
            if d != p and p.is_dir():
                where = f"cannot be replaced: its directory {d} is not writable"
            raise OutputError(p, f"{where} ({err.strerror or err})")
    if need_bytes > 0:
        free = shutil.disk_usage(a).free
        if free < need_bytes:
            raise OutputError(p, f"needs about {bytes_text(need_bytes)} of disk for its output, "
                              f"only {bytes_text(free)} free on {a}")
    return p


def name_max(directory) -> int:
    """The longest file name the file system of ``directory`` (or its nearest existing
    ancestor) takes (``PC_NAME_MAX``; 255 where it cannot be asked)."""
    for a in (Path(directory), *Path(directory).parents):
        try:
            return int(os.pathconf(a, "PC_NAME_MAX"))
        except (OSError, ValueError):
            continue
    return 255  # pragma: no cover


def check_path_usable(p: Path, *, temp: bool = True) -> None:
    """Refuse, before any work, a path whose save would fail: a symbolic link (the path or an
    ancestor) that dangles or loops, or a name longer than the file system allows (with the
    characters a temporary name adds, :data:`TEMP_NAME_EXTRA`, when ``temp``).

    Raises
    ------
    OutputError
        Naming the path, the problem and what is allowed.
    """
    p = Path(p)
    for a in (p, *p.parents):
        if not os.path.islink(a):
            continue
        target = os.readlink(a)
        try:
            os.stat(a)
        except FileNotFoundError:
            raise OutputError(p, f"{a} is a symbolic link to {target}, which does not exist; "
                              "create its target or give another path") from None
        except OSError as e:
            if e.errno == errno.ELOOP:
                raise OutputError(p, f"{a} is a symbolic link that loops ({a} -> {target}); "
                                  "give another path") from None
            raise OutputError(p, f"{a} cannot be followed: {e.strerror or e}") from None
    limit = name_max(p.parent)
    extra = TEMP_NAME_EXTRA if temp else 0
    for part in p.parts:
        if len(os.fsencode(part)) + (extra if part == p.name else 0) > limit:
            allowed = limit - (extra if part == p.name else 0)
            note = (', less the temporary name pinilc writes first' if part == p.name and extra
                    else '')
            raise OutputError(p, f"the name {part[:40]!r}... is {len(os.fsencode(part))} bytes "
                              f"long; this file system allows {allowed} here (its limit is "
                              f"{limit}{note})")


def check_new_file(path, *, overwrite: bool = False, name: str = "path") -> Path:
    """Check, before any work, that a file can be written at ``path``: not a directory, its
    folder usable (:func:`check_output_dir`), and, unless ``overwrite``, no existing file there
    (pinilc replaces no file it is not told to).

    Raises
    ------
    InvalidParameterError
        For an empty path.
    OutputError
        Naming the path and the problem.
    """
    if path is None or not str(path).strip():
        raise InvalidParameterError(name, path, "a file path")
    p = user_path(path, name)
    check_path_usable(p)
    if p.is_dir():
        raise OutputError(p, f"is a directory; give a file name for {name}")
    check_output_dir(p.parent if str(p.parent) else Path("."), name=name)
    if (p.exists() or p.is_symlink()) and not overwrite:
        raise OutputError(p, "exists; pinilc does not replace it unless told to (--overwrite)")
    return p


def same_file(a, b) -> bool:
    """True when ``a`` and ``b`` name one file: the same path once links are resolved, or the
    same file on disk (a hard link); False when either cannot be looked at."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def check_outputs_apart(outputs, inputs, *, overwrite: bool = False,
                        in_place: tuple[str, str] | None = None) -> None:
    """Check, before any work, the files a command writes against the files it reads and
    against each other: no output names an input (an input is never written), no two outputs
    name one file, each output's folder exists, and each is a new file (:func:`check_new_file`)
    unless ``overwrite``.

    Parameters
    ----------
    outputs : sequence of (name, path, what)
        The outputs in order, each by its option's name (``"--out"``), its path (None: not
        written) and what it holds (named in the message of a later output that equals it).
    inputs : mapping of str to Path
        What each input is (``"the log"``, ``"--state"``) -> its path.
    overwrite : bool
        An existing output file may be replaced.
    in_place : (output name, input name) or None
        The one output that may be the input of that name, an update in place (it replaces
        the input without ``overwrite``).

    Raises
    ------
    InvalidParameterError
        For an output that names an input or an earlier output.
    OutputError
        For an output whose folder does not exist or that cannot be written
        (:func:`check_new_file`).
    """
    outputs = [(name, None if path is None else Path(path), what)
               for name, path, what in outputs]
    may_update = dict([in_place]) if in_place else {}
    for what, path in inputs.items():
        for name, out, _ in outputs:
            if out is not None and may_update.get(name) != what and same_file(out, path):
                raise InvalidParameterError(name, str(out), f"a path other than {what}'s "
                                            "(an input is never written)")
    for i, (name, out, _) in enumerate(outputs):
        for earlier, other, held in outputs[:i]:
            if out is not None and other is not None and same_file(out, other):
                raise InvalidParameterError(name, str(out), f"a path other than {earlier}'s "
                                            f"({held})")
    for name, out, _ in outputs:
        if out is None:
            continue
        folder = out.parent if str(out.parent) else Path(".")
        if not folder.is_dir():
            raise OutputError(out, f"its folder {folder} does not exist (or is not a folder); "
                              f"create it first or give another {name}")
        updates = name in may_update and same_file(out, inputs[may_update[name]])
        check_new_file(out, overwrite=overwrite or updates, name=name)


#: output locks held by this process: (st_dev, st_ino) of the directory -> its descriptor
_HELD: dict = {}


def _forget_locks_in_child() -> None:
    """In a child forked while this process holds output locks: close its copies of their
    descriptors (never unlock: that would free the parent's lock), so that a child outliving
    its parent does not keep the directory locked."""
    for fd in _HELD.values():
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_locks_in_child)


@contextlib.contextmanager
def output_lock(path, *, name: str = "out"):
    """Hold an exclusive lock on the output directory ``path`` (``fcntl.flock`` on the
    directory itself, created if absent and removed again on exit if left empty) while a
    command writes there; a lock already held by this process is re-entered.

    The lock belongs to this process alone: its descriptor is close-on-exec, and a child
    forked meanwhile (a process pool's worker) closes its copy at once, so the kernel frees
    the lock when this process ends, however it ends, and the next writer takes it.

    Raises
    ------
    OutputError
        If another process holds the lock (another pinilc writing there), or the directory
        cannot be created or opened.
    """
    p = user_path(path, name)
    created = not p.exists()
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise OutputError(p, f"cannot be created or opened: {e.strerror or e}") from e
    st = os.fstat(fd)
    key = (st.st_dev, st.st_ino)
    if key in _HELD:
        os.close(fd)
        yield p
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as e:
        os.close(fd)
        if created:
            with contextlib.suppress(OSError):
                os.rmdir(p)
        if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            raise OutputError(p, f"another process is writing into it ({name} is locked); "
                              "wait until it has finished, or choose another directory") from None
        raise OutputError(p, f"cannot be locked: {e.strerror or e}") from e
    _HELD[key] = fd
    try:
        yield p
    finally:
        # False in a child forked meanwhile that unwinds here: its copy is closed already,
        # and the directory is the parent's
        mine = _HELD.pop(key, None) == fd
        if created and mine:
            with contextlib.suppress(OSError):
                os.rmdir(p)  # only succeeds while empty: nothing was written
        if mine:
            os.close(fd)


__all__ = ["DISK_ERRNOS", "TEMP_NAME_EXTRA", "atomic_open", "atomic_write", "bytes_text",
           "check_new_file", "check_output_dir", "check_path_usable", "is_temp_name",
           "name_max", "output_lock", "remove_stale", "replace_dir", "temp_dir_beside",
           "temp_name", "user_path"]
