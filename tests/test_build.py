"""The one-time engine build (pinilc.sim.engines.build): numba's cache read right, one build
across processes, the note and its estimate.

A stand-in engine module (a two-line ``run_trial`` with ``cache=True``, compiled in well under a
second) takes the place of the real engines, whose builds take minutes on a loaded machine; the
cache layout and locking are the same.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pinilc.sim.engines import build
from pinilc.sim.engines.cache import CACHE_ENV

FAKE = textwrap.dedent("""\
    from numba import njit

    ENGINE = "compiled"


    @njit(cache=True)
    def run_trial(a, b):
        return a * b + 1.0
    """)


def _fake_engine(directory: Path, name: str = "pinilc_fake_0123"):
    path = directory / f"{name}.py"
    if not path.exists():
        path.write_text(FAKE)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # as codegen.load_engine does: numba's cache data names it
    spec.loader.exec_module(module)
    return module


@pytest.fixture(params=["__pycache__", "NUMBA_CACHE_DIR"])
def cache(request, tmp_path, monkeypatch):
    """An empty engine cache directory, with numba's cache beside the module (``__pycache__``)
    or in an empty ``NUMBA_CACHE_DIR`` (the variable for subprocesses and for this process's
    numba, which reads it again before each compile; its setting too, read when imported)."""
    from numba.core import config

    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    if request.param == "NUMBA_CACHE_DIR":
        numba_dir = tmp_path / "numba-cache"
        numba_dir.mkdir()
        monkeypatch.setenv("NUMBA_CACHE_DIR", str(numba_dir))
        monkeypatch.setattr(config, "CACHE_DIR", str(numba_dir))
    else:
        monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
        monkeypatch.setattr(config, "CACHE_DIR", "")
    return tmp_path


def test_a_build_is_due_until_numba_cached_the_signature(cache):
    driver = _fake_engine(cache)
    assert build.index_files(driver.__file__) == []
    assert not build.is_cached(driver, (2.0, 3.0))
    calls = []
    seconds = build.ensure_built(driver, (2.0, 3.0), on_build=calls.append)
    assert calls == ["compiled"], "on_build was not called before the build"
    assert seconds is not None and seconds > 0
    indexes = build.index_files(driver.__file__)
    assert len(indexes) == 1, "numba wrote no index file"
    assert str(indexes[0]) == driver.run_trial._cache._cache_file._index_path, (
        "not the index numba itself reads and writes")
    assert build.is_cached(driver, (2.0, 3.0))
    assert driver.run_trial(2.0, 3.0) == 7.0
    # a fresh module object (another process would see the same): from the disk index
    again = _fake_engine(cache)
    assert not again.run_trial.overloads
    assert build.is_cached(again, (2.0, 3.0))
    assert build.ensure_built(again, (2.0, 3.0), on_build=calls.append) is None
    assert calls == ["compiled"], "a cached driver was announced as a build"
    # another signature is another build
    assert not build.is_cached(again, (2, 3))
    # the module edited: numba's stamp no longer matches, so nothing is cached
    Path(driver.__file__).write_text(FAKE.replace("+ 1.0", "+ 2.0"))
    assert build.cached_signatures(driver.__file__) == []


def test_the_note_gives_the_measured_build_time_once_there_is_one(cache):
    note = build.build_note("compiled")
    assert note.startswith("building the compiled engine once for this machine, about 75 s "
                           "(measured on a 2-core machine)"), note
    build.record_build("compiled", 12.34)
    assert build.expected_seconds("compiled") == (12.3, "its last build on this machine")
    assert "about 12 s (its last build on this machine)" in build.build_note("compiled")
    assert build.expected_seconds("pinocchio") == (70.0, "measured on a 2-core machine")
    # the sampled entry's build is kept under its own name, estimated by the engine's default
    assert build.build_key("compiled", "run_sampled") == "compiled:run_sampled"
    assert build.expected_seconds("compiled:run_sampled")[0] == 75.0
    (cache / build.RECORD_NAME).write_text("not json")
    assert build.expected_seconds("compiled")[0] == 75.0


def test_parallel_processes_build_a_signature_once(cache):
    """Two processes start on an empty cache at once: one builds, the other waits for its lock
    and loads the machine code (whichever order they run in)."""
    _fake_engine(cache)  # writes the module
    script = textwrap.dedent(f"""\
        import importlib.util, sys
        from pinilc.sim.engines import build
        spec = importlib.util.spec_from_file_location("pinilc_fake_0123",
                                                      {str(cache / "pinilc_fake_0123.py")!r})
        m = sys.modules["pinilc_fake_0123"] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(m)
        build.ensure_built(m, (2.0, 3.0), on_build=lambda e: print("BUILD", e))
        print(m.run_trial(2.0, 3.0), m.run_trial.stats.cache_misses.total())
        """)
    env = dict(os.environ, **{CACHE_ENV: str(cache)})
    procs = [subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err
    text = "".join(out for out, _ in outs)
    assert text.count("BUILD compiled") == 1, f"expected one build:\n{text}"
    misses = sorted(int(out.split()[-1]) for out, _ in outs)
    assert misses == [0, 1], f"numba compiled in both processes (cache misses {misses})"
