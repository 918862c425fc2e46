"""The engine cache directory: where the engine modules, the generated dynamics and numba's
machine code are kept (:mod:`pinilc.sim.engines.codegen`).

The cache directory is ``$PINILC_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/pinilc/engines``
(default ``~/.cache/pinilc/engines``); without a usable home directory (``HOME`` unset and a
uid without a passwd entry, as in a container run with ``--user``) or a writable one, a folder
of this user's own in the temporary directory, ``<tmp>/pinilc-<uid>/engines`` (mode 0700,
refused if another user owns it). The generated dynamics module is kept there too, keyed by
its generator. Deleting the directory is always safe.
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

from pinilc.errors import InvalidParameterError

#: environment variable naming the cache directory
CACHE_ENV = "PINILC_CACHE_DIR"


def cache_dir() -> Path:
    """The engine cache directory (created if needed); see the module docstring.

    Raises
    ------
    InvalidParameterError
        If ``PINILC_CACHE_DIR`` names a directory that cannot be created, or, without it, no
        place (the XDG or home cache, the temporary folder) can hold the cache: the message
        names each place tried and why it failed.
    """
    env = os.environ.get(CACHE_ENV)
    if env:
        try:
            path = Path(env).expanduser()
        except RuntimeError as e:  # "~/..." without a known home directory
            raise InvalidParameterError(CACHE_ENV, env, f"a writable directory ({_no_home()})",
                                        "compiled engine cache") from e
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InvalidParameterError(CACHE_ENV, str(path), f"a writable directory ({e})",
                                        "compiled engine cache") from e
        return path
    tried = []
    for path in _default_cache_dirs(tried):
        problem = _usable_dir(path)
        if problem is None:
            return path
        tried.append(f"{path}: {problem}")
    raise InvalidParameterError(
        "engine cache directory", None,
        f"a writable directory: set {CACHE_ENV} to one",
        f"no place for the compiled engine cache (tried {'; '.join(tried)})")


def _default_cache_dirs(tried: list):
    """The cache directories tried in turn without ``PINILC_CACHE_DIR`` (a place that cannot be
    one is described in ``tried``)."""
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg and os.path.isabs(xdg):  # the XDG rule: a relative value is ignored
        yield Path(xdg) / "pinilc" / "engines"
    home = _home()
    if home is not None:
        yield home / ".cache" / "pinilc" / "engines"
    else:
        tried.append(f"~/.cache/pinilc/engines: {_no_home()}")
    try:
        tmp = Path(tempfile.gettempdir())
    except OSError as e:  # no usable temporary directory at all
        tried.append(f"the temporary directory: {e}")
        return
    private = _private_dir(tmp, tried)
    if private is not None:
        yield private / "engines"


def _home() -> Path | None:
    """The home directory, None when it cannot be known (``HOME`` unset or not absolute, and
    no passwd entry for this uid)."""
    try:
        home = Path.home()
    except (RuntimeError, KeyError, OSError):
        return None
    return home if home.is_absolute() else None


def _no_home() -> str:
    """Why the home directory is unknown, in words."""
    uid = getattr(os, "getuid", lambda: None)()
    home = os.environ.get("HOME")
    said = "HOME is unset" if home is None else f"HOME = {home!r} is not an absolute path"
    return (f"the home directory is unknown: {said} and uid {uid} has no passwd entry"
            if uid is not None else f"the home directory is unknown: {said}")


def _user_tag() -> str:
    """This user's name in a shared folder: the uid, else the login name."""
    if hasattr(os, "getuid"):
        return str(os.getuid())
    try:  # pragma: no cover - Windows
        import getpass

        return getpass.getuser()
    except Exception:  # noqa: BLE001
        return "user"


def _private_dir(tmp: Path, tried: list) -> Path | None:
    """``<tmp>/pinilc-<uid>``, created with mode 0700; None (described in ``tried``) when it is
    not a directory of this user's own."""
    path = tmp / f"pinilc-{_user_tag()}"
    try:
        path.mkdir(mode=0o700, exist_ok=True)
        st = path.lstat()
    except OSError as e:
        tried.append(f"{path}: {e.strerror or e}")
        return None
    if not stat.S_ISDIR(st.st_mode):
        tried.append(f"{path}: not a directory (a symlink or a file), refused")
        return None
    if hasattr(os, "getuid"):
        if st.st_uid != os.getuid():
            tried.append(f"{path}: owned by uid {st.st_uid}, not by this user (uid "
                         f"{os.getuid()}), refused")
            return None
        if st.st_mode & 0o077:
            try:
                os.chmod(path, 0o700)
            except OSError as e:
                tried.append(f"{path}: open to other users and cannot be closed ({e})")
                return None
    return path


def _usable_dir(path: Path) -> str | None:
    """None when ``path`` is (made) a writable directory, else why not."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        return e.strerror or str(e)
    if not os.access(path, os.W_OK | os.X_OK):
        return "not writable"
    return None


__all__ = ["CACHE_ENV", "cache_dir"]
