"""Progress and the engine-build note: shown on a terminal, silent on a pipe and with --quiet.

The terminal is a pseudo-terminal (``os.openpty``: ``isatty()`` is true on its slave end; given
a window size, which tqdm reads), the other case a pipe; the command line runs in this process
with ``sys.stdout`` / ``sys.stderr`` on one or the other, and a thread drains what arrives.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import struct
import sys
import termios
import threading

import pytest

from pinilc.cli import main
from pinilc.experiments import reproduce as rep
from pinilc.experiments.studies import run_many
from pinilc.sim.engines import build
from pinilc.sim.scenario import Scenario

TINY = ["--set", "iterations=2", "--set", "duration=0.05", "--set", "dt=1e-3",
        "--set", "output_rate=100"]
#: tqdm's "[elapsed<remaining" (the time left)
TIME_LEFT = re.compile(r"\[\d\d:\d\d<\d\d:\d\d")


@contextlib.contextmanager
def attached(kind: str):
    """``sys.stdout`` and ``sys.stderr`` on a pseudo-terminal or a pipe; yields a list that
    holds, after the block, everything written (as text)."""
    read_fd, write_fd = os.openpty() if kind == "terminal" else os.pipe()
    if kind == "terminal":  # 24 x 120, as a terminal window has (a new pty is 0 x 0)
        fcntl.ioctl(write_fd, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))
    chunks: list[bytes] = []

    def drain():
        while True:
            try:
                data = os.read(read_fd, 65536)
            except OSError:  # EIO: the terminal's last writer closed
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    out = open(os.dup(write_fd), "w", buffering=1)  # noqa: SIM115 - closed below
    err = open(os.dup(write_fd), "w", buffering=1)  # noqa: SIM115
    os.close(write_fd)
    assert out.isatty() is (kind == "terminal")
    text: list[str] = []
    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(sys, "stdout", out)
            mp.setattr(sys, "stderr", err)
            yield text
    finally:
        out.close()
        err.close()
        reader.join(timeout=30)
        os.close(read_fd)
        text.append(b"".join(chunks).decode(errors="replace"))


@pytest.fixture
def build_due(monkeypatch):
    """The engine looks unbuilt (the run itself loads it as usual); no time is recorded."""
    monkeypatch.setattr(build, "is_cached", lambda driver, args, entry="run_trial": False)
    monkeypatch.setattr(build, "cached_signatures", lambda path, entry="run_trial": [])
    monkeypatch.setattr(build, "record_build", lambda engine, seconds: None)


def _simulate(tmp_path, *extra):
    return main(["simulate", "paper", *TINY, "--out", str(tmp_path / "run"), *extra])


def test_simulate_on_a_terminal_shows_iterations_and_the_time_left(tmp_path):
    with attached("terminal") as text:
        assert _simulate(tmp_path) == 0
    shown = text[0]
    assert "sim s" in shown and "iteration 2/2" in shown, shown
    assert TIME_LEFT.search(shown), f"no time left in {shown!r}"
    assert "wrote" in shown


@pytest.mark.parametrize("kind, extra", [("pipe", ()), ("terminal", ("--quiet",))],
                         ids=["pipe", "quiet"])
def test_simulate_is_silent_on_a_pipe_and_with_quiet(tmp_path, build_due, kind, extra):
    with attached(kind) as text:
        assert _simulate(tmp_path, *extra) == 0
    shown = text[0]
    assert "sim s" not in shown and "building" not in shown, shown
    assert "wrote" in shown  # the result lines stay


def test_a_due_build_is_announced_with_its_estimate(tmp_path, build_due):
    with attached("terminal") as text:
        assert _simulate(tmp_path) == 0
    shown = text[0]
    assert re.search(r"building the compiled engine once for this machine, about \d+ s \(",
                     shown), shown
    assert shown.count("building the") == 1, shown


def test_reproduce_names_its_stage_and_counts_experiments(tmp_path):
    with attached("terminal") as text:
        rep.reproduce(tmp_path / "rep", quick=True, progress=True, studies=("main",))
    shown = text[0]
    assert "reproduce: main" in shown and "3/3" in shown, shown
    assert TIME_LEFT.search(shown), shown


def test_a_study_counts_its_experiments():
    base = Scenario.paper().replace(iterations=1, duration=0.05, dt=1e-3, output_rate=100.0)
    scenarios = {"a": base, "b": base.replace(friction=0.1)}
    with attached("terminal") as text:
        run_many(scenarios, workers=1, progress=True, desc="tiny")
    assert "tiny" in text[0] and "2/2" in text[0], text[0]
    with attached("pipe") as text:
        run_many(scenarios, workers=1, progress=False, desc="tiny")
    assert text[0] == ""


def test_a_sweep_counts_its_points(tmp_path):
    from pinilc.experiments.sweep import run_sweep

    base = Scenario.paper().replace(iterations=1, duration=0.05, dt=1e-3, output_rate=100.0)
    with attached("terminal") as text:
        run_sweep(base, {"friction": [0.1, 0.2]}, 1, tmp_path / "sweep", workers=1)
    assert "sweep" in text[0] and "2/2" in text[0], text[0]
