"""The engine build's bookkeeping in containers (pinilc.sim.engines.build and .cache):
numba's cache in ``NUMBA_CACHE_DIR``, no home directory, and a process that waits for another's
build.

A stand-in engine module (a two-line ``run_trial`` with ``cache=True``, compiled in well under a
second) takes the place of the real engines, as in ``test_build.py``.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path

import pytest

from pinilc.errors import InvalidParameterError
from pinilc.sim.engines import build, cache

FAKE = textwrap.dedent("""\
    from numba import njit

    ENGINE = "compiled"


    @njit(cache=True)
    def run_trial(a, b):
        return a * b + 1.0
    """)

NAME = "pinilc_fake_env_0123"

#: the environment variables that locate a home or cache directory
PLACES = ("HOME", "XDG_CACHE_HOME", cache.CACHE_ENV)


def _fake_engine(directory: Path, name: str = NAME):
    path = directory / f"{name}.py"
    if not path.exists():
        path.write_text(FAKE)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # as codegen.load_engine does: numba's cache data names it
    spec.loader.exec_module(module)
    return module


def _run(code: str, env: dict, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=120, **kw)


def _env_without_places(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in PLACES}
    env.update(extra)
    return env


# --- NUMBA_CACHE_DIR ----------------------------------------------------------------------------

def test_the_index_is_found_in_numba_cache_dir(tmp_path, monkeypatch):
    """With NUMBA_CACHE_DIR set, numba writes the index under it (a folder named after the
    module's folder and its SHA-1), none in __pycache__: the bookkeeping reads that one."""
    from numba.core import config

    numba_dir = tmp_path / "numba-cache"
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "engines"))
    # numba read the variable when imported, and reads it again before each compile: both set
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(numba_dir))
    monkeypatch.setattr(config, "CACHE_DIR", str(numba_dir))
    engines = cache.cache_dir()
    driver = _fake_engine(engines)
    assert not build.is_cached(driver, (2.0, 3.0))
    calls = []
    assert build.ensure_built(driver, (2.0, 3.0), on_build=calls.append) > 0
    assert calls == ["compiled"]
    (index,) = build.index_files(driver.__file__)
    assert index.parent.parent == numba_dir and index.parent.name.startswith("engines_")
    assert not list(engines.glob("__pycache__/*.nbi")), "numba wrote beside the module"
    # the same file by numba's rule, re-implemented (the fallback for another numba)
    assert build._fallback_index_files(Path(driver.__file__), "run_trial") == [index]
    again = _fake_engine(engines)
    assert build.is_cached(again, (2.0, 3.0))
    assert build.ensure_built(again, (2.0, 3.0), on_build=calls.append) is None
    assert calls == ["compiled"], "a build cached in NUMBA_CACHE_DIR was announced again"
    assert build.cached_signatures(driver.__file__) != []


# --- no home directory --------------------------------------------------------------------------

PRINT_CACHE = "from pinilc.sim.engines import cache; print(cache.cache_dir())"
#: a uid without a passwd entry: the lookup Python falls back on without HOME fails
NO_PASSWD = textwrap.dedent("""\
    import pwd

    def _no_entry(uid):
        raise KeyError(f"getpwuid(): uid not found: {uid}")

    pwd.getpwuid = _no_entry
    """)


def test_cache_dir_without_home_has_no_traceback(tmp_path):
    done = _run(PRINT_CACHE, _env_without_places(TMPDIR=str(tmp_path)))
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    path = Path(done.stdout.strip())
    assert path.is_dir() and path.name == "engines", done.stdout


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="a POSIX uid")
def test_cache_dir_without_home_or_passwd_entry_is_a_private_temporary_folder(tmp_path):
    """HOME unset and no passwd entry (a container run as ``--user 12345``): the cache is
    ``<tmp>/pinilc-<uid>/engines``, mode 0700, not a traceback."""
    done = _run(NO_PASSWD + PRINT_CACHE, _env_without_places(TMPDIR=str(tmp_path)))
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    path = Path(done.stdout.strip())
    private = tmp_path / f"pinilc-{os.getuid()}"
    assert path == private / "engines" and path.is_dir()
    assert private.stat().st_mode & 0o777 == 0o700


def _uid_runs_python(uid: int) -> bool:
    try:
        done = subprocess.run([sys.executable, "-c", "import pinilc"], user=uid, group=uid,
                              extra_groups=[], capture_output=True, timeout=60, cwd="/")
    except (OSError, subprocess.SubprocessError):
        return False
    return done.returncode == 0


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                    reason="needs root to run as a uid without a passwd entry")
def test_cache_dir_as_a_uid_without_passwd_entry(tmp_path):
    uid = 12345
    import pwd

    try:
        pwd.getpwuid(uid)
        pytest.skip(f"uid {uid} has a passwd entry here")
    except KeyError:
        pass
    if not _uid_runs_python(uid):
        pytest.skip(f"uid {uid} cannot run this Python (its installation is private)")
    tmp = tmp_path / "tmp"
    tmp.mkdir(mode=0o1777)
    tmp.chmod(0o1777)
    tmp_path.chmod(0o755)
    done = _run(PRINT_CACHE, _env_without_places(TMPDIR=str(tmp)), user=uid, group=uid,
                extra_groups=[], cwd="/")
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    assert Path(done.stdout.strip()) == tmp / f"pinilc-{uid}" / "engines"


def _no_home(monkeypatch, tmp_path):
    for name in PLACES:
        monkeypatch.delenv(name, raising=False)

    def _unknown(cls=None):
        raise RuntimeError("Could not determine home directory.")

    monkeypatch.setattr(Path, "home", classmethod(_unknown))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="a POSIX uid")
def test_a_temporary_folder_not_of_this_user_is_refused_in_one_clear_error(tmp_path,
                                                                           monkeypatch):
    _no_home(monkeypatch, tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    private = tmp_path / f"pinilc-{os.getuid()}"
    private.symlink_to(elsewhere)  # planted by someone else
    with pytest.raises(InvalidParameterError) as err:
        cache.cache_dir()
    text = str(err.value)
    assert "HOME is unset" in text and str(private) in text and "refused" in text, text
    assert f"`{cache.CACHE_ENV}` =" not in text, f"blames an unset {cache.CACHE_ENV}: {text}"
    assert f"set {cache.CACHE_ENV}" in text, text
    assert not list(elsewhere.iterdir()), "wrote into a folder another user may control"
    if os.geteuid() == 0:  # a real folder owned by another uid
        private.unlink()
        private.mkdir(mode=0o700)
        os.chown(private, 12345, 12345)
        with pytest.raises(InvalidParameterError, match="owned by uid 12345"):
            cache.cache_dir()


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="a POSIX uid")
def test_this_users_temporary_folder_is_closed_to_others(tmp_path, monkeypatch):
    _no_home(monkeypatch, tmp_path)
    private = tmp_path / f"pinilc-{os.getuid()}"
    private.mkdir()
    private.chmod(0o777)
    assert cache.cache_dir() == private / "engines"
    assert private.stat().st_mode & 0o777 == 0o700


def test_an_unusable_pinilc_cache_dir_is_named(tmp_path, monkeypatch):
    (tmp_path / "a-file").write_text("")
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "a-file" / "engines"))
    with pytest.raises(InvalidParameterError, match=f"`{cache.CACHE_ENV}`"):
        cache.cache_dir()


# --- a process that waits for another's build ---------------------------------------------------

WAITER = textwrap.dedent("""\
    import importlib.util, sys
    from pinilc.sim.engines import build
    spec = importlib.util.spec_from_file_location({name!r}, {path!r})
    m = sys.modules[{name!r}] = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    build.ensure_built(m, (2.0, 3.0), on_build=lambda e: print("BUILD", e, flush=True))
    print(m.run_trial(2.0, 3.0))
    """)


@pytest.mark.skipif(build.fcntl is None, reason="no build lock without fcntl")
def test_a_process_waiting_for_another_build_says_so(tmp_path):
    """The lock held here, as by a process building: the other process prints the waiting note
    on stderr before it waits, then builds when the lock is free."""
    driver = _fake_engine(tmp_path)
    env = dict(os.environ, **{cache.CACHE_ENV: str(tmp_path)})
    lines, noted = [], threading.Event()

    def read(stream):
        for line in stream:
            lines.append(line)
            if "waiting for another process's build" in line:
                noted.set()

    with build._module_lock(Path(driver.__file__)) as lock:
        lock.announce("compiled")
        assert build.lock_holder(driver.__file__)["pid"] == os.getpid()
        proc = subprocess.Popen(
            [sys.executable, "-c", WAITER.format(name=NAME, path=driver.__file__)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        reader = threading.Thread(target=read, args=(proc.stderr,), daemon=True)
        reader.start()
        said = noted.wait(timeout=90)
    out, _ = proc.communicate(timeout=120)
    reader.join(timeout=10)
    err = "".join(lines)
    assert said, f"the waiting process said nothing while the lock was held:\n{err}"
    assert proc.returncode == 0, err
    note = next(line for line in lines if "waiting for another" in line)
    assert (f"waiting for another process's build of the compiled engine (pid {os.getpid()}, "
            f"started ") in note, note
    assert out.count("BUILD compiled") == 1 and out.strip().endswith("7.0"), out
    assert build.lock_holder(driver.__file__) == {}, "the builder's name outlived its lock"


@pytest.mark.skipif(build.fcntl is None, reason="no build lock without fcntl")
def test_on_wait_is_told_who_builds_and_silence_stays_silent(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path))
    driver = _fake_engine(tmp_path)
    waits, results = [], []

    def wait_in_thread(**kw):
        t = threading.Thread(target=lambda: results.append(
            build.ensure_built(driver, (2.0, 3.0), **kw)))
        t.start()
        return t

    with build._module_lock(Path(driver.__file__)) as lock:
        lock.announce("compiled")
        t = wait_in_thread(on_wait=lambda engine, holder: waits.append((engine, holder)))
        deadline = time.monotonic() + 30
        while not waits and time.monotonic() < deadline:
            time.sleep(0.02)
    t.join(timeout=60)
    assert len(waits) == 1, waits
    engine, holder = waits[0]
    assert engine == "compiled" and holder["pid"] == os.getpid()
    assert holder["build"] == "compiled" and abs(holder["started"] - time.time()) < 60
    assert results and results[0] > 0, "it did not build once the lock was free"
    # neither on_build nor on_wait: nothing printed while waiting
    again = _fake_engine(tmp_path)
    with build._module_lock(Path(driver.__file__)):
        t = threading.Thread(target=lambda: results.append(build.ensure_built(again, (2, 3))))
        t.start()
        time.sleep(build.WAIT_GRACE + 0.5)
    t.join(timeout=60)
    assert capsys.readouterr().err == ""


def test_the_waiting_note_names_the_builder_when_known(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path))
    started = time.time() - 12
    note = build.wait_note("compiled", {"pid": 4242, "started": started, "build": "compiled"})
    clock = time.strftime("%H:%M:%S", time.localtime(started))
    assert note.startswith("waiting for another process's build of the compiled engine "
                           f"(pid 4242, started {clock}, 12 s ago; a build takes about 75 s"), note
    assert build.wait_note("pinocchio", {}).startswith(
        "waiting for another process's build of the pinocchio engine (a build takes about 70 s)")


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="a POSIX uid")
def test_a_tilde_path_without_home_or_passwd_entry_is_refused_naming_it(tmp_path):
    """``pinilc simulate ... --out ~/runs`` in a container without a home directory: a refusal
    naming the option and the path, not a traceback."""
    code = NO_PASSWD + textwrap.dedent("""\
        from pinilc.errors import InvalidParameterError
        from pinilc.files import check_new_file, check_output_dir, output_lock
        for call in (lambda: check_output_dir("~/runs", name="--out"),
                     lambda: check_new_file("~/arm.html", name="--html"),
                     lambda: output_lock("~/runs").__enter__()):
            try:
                call()
            except InvalidParameterError as e:
                print("refused:", e)
        """)
    done = _run(code, _env_without_places(TMPDIR=str(tmp_path)))
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 3 and all(line.startswith("refused:") for line in lines), lines
    assert "--out" in lines[0] and "~/runs" in lines[0] and "home directory" in lines[0]
