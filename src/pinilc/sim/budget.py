"""Resource estimates before a run: the memory, disk and wall time a scenario or a sweep needs.

Nothing is run: the estimate follows from the scenario's keys.

Memory of one experiment [B]
    * stored trials: ``iterations x samples x floats per sample x 8``, where ``samples`` =
      ceil(n_steps / output_stride) is the output grid of one trial and ``floats per sample``
      is the sum of :func:`pinilc.sim.results.experiment.array_widths` for the robot's n joints and
      the learning memory's width over the arrays a trial records (theta only for the adaptive
      ILC: 1 + its psi's columns), plus the 4 metrics of each joint;
    * one trial's record buffer (the engines fill a buffer and copy it into the Trial);
    * the learning memory on the integration grid and the law's state: the controller's
      ``memory_floats(n_steps, scenario) x 8`` (:meth:`pinilc.control.base.Controller.
      memory_floats`: theta_{i-1}(t) and theta_i(t) of eq. (7), the Arimoto feedforward, the
      regressor ILC's switching gain and estimates, for the scenario's robot).

Disk [B]: the stored trials (an upper bound of the compressed ``trials.npz``) plus
:data:`FILE_OVERHEAD` for the small files.

Wall time [s]: ``iterations x n_steps x`` :func:`step_seconds`: the compiled engine's measured
per-step cost (:data:`STEP_SECONDS`, the paper's arm only), the Pinocchio engine's
``c0 + c2 n^2`` per part of the step (:data:`PINOCCHIO_STEP_FIT`: the plant's dynamics, and each
nominal-model term the law needs; where and how each was measured is said there); one CPU per
experiment, so a sweep's wall time is the sum over points divided by its workers. A rough
figure, used to refuse what is clearly absurd and to tell a user what to expect.

Worker processes: each process that runs experiments holds the interpreter, Pinocchio, numba
and the loaded engines, :data:`PROCESS_BYTES` (measured RSS), counted once per worker of a
sweep on top of the experiments' own memory.

Limits (read at each check)
    * memory: ``$PINILC_MEMORY_LIMIT`` (bytes, or with a suffix K, M, G, T: powers of 1024),
      else :data:`MEMORY_FRACTION` of the machine's memory (physical memory, or the cgroup
      limit if lower);
    * run time: ``$PINILC_TIME_LIMIT`` [s], else :data:`DEFAULT_TIME_LIMIT` (one day);
      ``allow_long=True`` (``--yes`` on the command line) lifts it;
    * sweep size: ``$PINILC_MAX_SWEEP_POINTS``, else :data:`DEFAULT_MAX_SWEEP_POINTS`.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass

from pinilc.errors import InvalidParameterError, ResourceLimitError
from pinilc.files import bytes_text

#: fraction of the machine's memory one run (or the parallel points of a sweep) may use
MEMORY_FRACTION = 0.8
MEMORY_LIMIT_ENV = "PINILC_MEMORY_LIMIT"
#: [s] a run estimated to take longer is refused unless allowed explicitly
DEFAULT_TIME_LIMIT = 86400.0
TIME_LIMIT_ENV = "PINILC_TIME_LIMIT"
#: [s] the command line prints the estimate of a run longer than this
WARN_SECONDS = 60.0
#: points of one sweep (grid combinations x seeds); each is a file and a plan entry
DEFAULT_MAX_SWEEP_POINTS = 100_000
MAX_SWEEP_POINTS_ENV = "PINILC_MAX_SWEEP_POINTS"
#: [s] cost of one integration step (benchmarks/bench_engine.py on this machine class:
#: Pinocchio engine about 3 us, compiled engine about 0.4 us, paper experiment; rounded up)
STEP_SECONDS = {"pinocchio": 3.0e-6, "compiled": 0.6e-6}
#: [s] per step of the Pinocchio engine, (c0, c2) of c0 + c2 n^2 for each part: the plant's
#: dynamics with the law ("plant"), and each nominal-model term a law asks for (the law's
#: ``needs``: "model" for each of M, the bias, C q'_d + G; "regressor" for Y_b; "psi" for the
#: polarised Y_c of eq. (7) on a robot). Fitted to CPU time per step measured by
#: ``python benchmarks/budget_fit.py`` (3 trials minus 1; 2026-12-20, a quiet 2-core machine,
#: two runs): pd 5.9-11.4 / 9.9-12.5 / 8.7 us on the paper's arm / the UR5 / the Panda (plant),
#: computed torque 27-39 us on the UR5 and 34 us on the Panda (two "model" terms; 61-70 us on the
#: paper's arm), the regressor ILC 17-24 / 6-50 / 71 us, eq. (7) with the regressor psi
#: 19-29 / 21-39 / 59 us. Two runs of one case differ by up to 8x (the UR5's regressor ILC:
#: 6.2 and 50 us, a third run 4.2 us), so the estimate is a rough figure: a run of the benchmark
#: with these coefficients gave measured / estimated 0.08-2.15 (geometric mean 0.81; 0.37-2.15
#: without that case). No test times it (a timed test on a shared machine is a flaky test).
PINOCCHIO_STEP_FIT = {"plant": (9.0e-6, 0.0), "model": (12.0e-6, 0.0),
                      "regressor": (0.0, 1.2e-6), "psi": (0.0, 1.0e-6)}
#: [B] one process that runs experiments (interpreter, Pinocchio, numba, both engines loaded):
#: the peak RSS measured after runs on the paper's arm, 0.8-0.9 GB (1.2 GB after the UR5)
PROCESS_BYTES = 1 << 30
#: [B] the small files of a result (metrics, scenario, summary)
FILE_OVERHEAD = 1 << 16
_FLOAT = 8
_SUFFIX = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


def _learning_floats(scenario) -> int:
    """Floats the scenario's controller allocates for its memory and state (the registry's
    ``memory_floats``)."""
    from pinilc.control import CONTROLLERS
    from pinilc.control.feedforward import form_of

    floats = int(CONTROLLERS[scenario.controller].memory_floats(scenario.n_steps, scenario))
    if form_of(scenario) != "off":
        # the learned feedforward's f and r per joint, in mem_prev and mem
        floats += 2 * scenario.n_steps * 2 * scenario.n_joints
    return floats


def _machine_memory() -> int | None:
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        total = None
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = open(path, encoding="ascii").read().strip()  # noqa: SIM115
        except OSError:
            continue
        if text.isdigit() and (total is None or int(text) < total):
            total = int(text)
    return total


def memory_limit() -> tuple[int | None, str]:
    """(limit [B] or None if unknown, how it was set) -- see the module docstring."""
    text = os.environ.get(MEMORY_LIMIT_ENV, "").strip()
    if text:
        m = re.fullmatch(r"(\d+(?:\.\d*)?)\s*([KMGT]?)(?:i?B)?", text, re.IGNORECASE)
        if m is None:
            raise InvalidParameterError(MEMORY_LIMIT_ENV, text, "a number of bytes, optionally "
                                        "with K, M, G or T (powers of 1024), e.g. 32G")
        return int(float(m[1]) * _SUFFIX[m[2].upper()]), f"set by ${MEMORY_LIMIT_ENV}"
    total = _machine_memory()
    if total is None:  # pragma: no cover
        return None, "machine memory unknown"
    return (int(MEMORY_FRACTION * total),
            f"{MEMORY_FRACTION:.0%} of this machine's {bytes_text(total)}; "
            f"${MEMORY_LIMIT_ENV} sets another")


def time_limit() -> tuple[float, str]:
    """(limit [s], how it was set)."""
    text = os.environ.get(TIME_LIMIT_ENV, "").strip()
    if text:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not value > 0:
            raise InvalidParameterError(TIME_LIMIT_ENV, text, "a number of seconds > 0")
        return value, f"set by ${TIME_LIMIT_ENV}"
    return DEFAULT_TIME_LIMIT, f"the default; ${TIME_LIMIT_ENV} sets another"


def max_sweep_points() -> tuple[int, str]:
    """(limit, how it was set)."""
    text = os.environ.get(MAX_SWEEP_POINTS_ENV, "").strip()
    if text:
        if not text.isdigit() or int(text) < 1:
            raise InvalidParameterError(MAX_SWEEP_POINTS_ENV, text, "an integer >= 1")
        return int(text), f"set by ${MAX_SWEEP_POINTS_ENV}"
    return DEFAULT_MAX_SWEEP_POINTS, f"the default; ${MAX_SWEEP_POINTS_ENV} sets another"


def duration_text(seconds: float) -> str:
    """``"12 s"``, ``"3.5 min"``, ``"6.5 h"``, ``"4.2 days"``."""
    if seconds < 120:
        return f"{seconds:.2g} s"
    if seconds < 7200:
        return f"{seconds / 60:.3g} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.3g} h"
    return f"{seconds / 86400:.3g} days"


@dataclass(frozen=True)
class Estimate:
    """What one experiment needs (module docstring).

    Attributes
    ----------
    iterations : int
        Trials.
    n_steps : int
        Integration steps per trial.
    samples : int
        Stored samples per trial.
    floats_per_sample : int
        Floats recorded per stored sample.
    stored_bytes : int
        [B] the trials held in memory (and written).
    learning_bytes : int
        [B] the learning law's memory on the integration grid.
    buffer_bytes : int
        [B] one trial's record buffer.
    output_bytes : int
        [B] upper bound of the result files.
    seconds : float
        [s] estimated wall time.
    engine : str
        The engine that would run it.
    """

    iterations: int
    n_steps: int
    samples: int
    floats_per_sample: int
    stored_bytes: int
    learning_bytes: int
    buffer_bytes: int
    output_bytes: int
    seconds: float
    engine: str

    @property
    def steps(self) -> int:
        """Integration steps of the whole experiment, iterations x n_steps."""
        return self.iterations * self.n_steps

    @property
    def memory_bytes(self) -> int:
        """[B] stored + learning + buffers."""
        return self.stored_bytes + self.learning_bytes + self.buffer_bytes

    def memory_text(self) -> str:
        """The memory estimate with its parts, for messages."""
        parts = [f"stored trials {bytes_text(self.stored_bytes)} ({self.iterations} x "
                 f"{self.samples} samples x {self.floats_per_sample} floats)"]
        if self.learning_bytes:
            parts.append(f"learning memory on the {self.n_steps}-step grid "
                         f"{bytes_text(self.learning_bytes)}")
        if self.buffer_bytes:
            parts.append(f"buffers {bytes_text(self.buffer_bytes)}")
        return f"{bytes_text(self.memory_bytes)} (" + ", ".join(parts) + ")"


def _law_needs(scenario) -> int:
    """The nominal-model terms the scenario's law asks for each step (``needs`` flags)."""
    from pinilc.control import CONTROLLERS
    from pinilc.control.base import NEED_PSI

    cls = CONTROLLERS[scenario.controller]
    # eq. (7)'s needs are its instance's (a property: they follow its psi)
    needs = cls.needs if isinstance(cls.needs, int) else 0
    if cls.records_theta and (cls.psi_fixed or scenario.psi_form) == "regressor":
        needs |= NEED_PSI
    return needs


def step_seconds(scenario, engine: str) -> float:
    """[s] one integration step of ``scenario`` on ``engine`` (module docstring)."""
    from pinilc.control.base import (
        NEED_BIAS,
        NEED_CORIOLIS_VD,
        NEED_MASS,
        NEED_PSI,
        NEED_REGRESSOR,
    )

    if engine != "pinocchio":
        return STEP_SECONDS.get(engine, max(STEP_SECONDS.values()))
    n2 = scenario.n_joints ** 2
    needs = _law_needs(scenario)
    parts = ["plant"]
    parts += ["model" for flag in (NEED_MASS, NEED_BIAS, NEED_CORIOLIS_VD) if needs & flag]
    parts += ["regressor"] if needs & NEED_REGRESSOR else []
    parts += ["psi"] if needs & NEED_PSI else []
    return sum(PINOCCHIO_STEP_FIT[p][0] + PINOCCHIO_STEP_FIT[p][1] * n2 for p in parts)


def _theta_width(scenario) -> int:
    """Floats per stored sample of theta: the adaptive ILC's learning memory width (the
    registry's ``memory_floats`` grows by 2 x the width per step: mem_prev and mem)."""
    from pinilc.control import CONTROLLERS

    cls = CONTROLLERS[scenario.controller]
    return (cls.memory_floats(2, scenario) - cls.memory_floats(1, scenario)) // 2


def estimate(scenario) -> Estimate:
    """The :class:`~Estimate` of running ``scenario`` (a :class:`~pinilc.sim.scenario.Scenario`)."""
    from pinilc.control import CONTROLLERS
    from pinilc.sim.engines import select_engine
    from pinilc.sim.results.experiment import METRIC_NAMES, array_widths

    n_steps = scenario.n_steps
    n = scenario.n_joints
    samples = -(-n_steps // scenario.output_stride)
    records_theta = CONTROLLERS[scenario.controller].records_theta
    widths = array_widths(n, _theta_width(scenario) if records_theta else None)
    recorded = [name for name in widths if name != "theta" or records_theta]
    per_sample = sum(widths[name] for name in recorded)
    per_trial = samples * per_sample * _FLOAT + len(METRIC_NAMES) * n * _FLOAT
    iterations = scenario.iterations
    stored = iterations * per_trial
    learning = _learning_floats(scenario) * _FLOAT
    engine = select_engine(scenario)
    buffers = per_trial
    return Estimate(iterations=iterations, n_steps=n_steps, samples=samples,
                    floats_per_sample=per_sample,
                    stored_bytes=stored, learning_bytes=learning, buffer_bytes=buffers,
                    output_bytes=stored + FILE_OVERHEAD,
                    seconds=iterations * n_steps * step_seconds(scenario, engine),
                    engine=engine)


_MEMORY_ADVICE = ("use a larger dt or a shorter duration (fewer steps), fewer iterations or a "
                  "lower output_rate")


def check(scenario, *, allow_long: bool = False, parallel: int = 1,
          what: str | None = None) -> Estimate:
    """Refuse ``scenario`` if it cannot fit; return its :class:`Estimate` otherwise.

    Parameters
    ----------
    scenario : Scenario
        The experiment.
    allow_long : bool
        Skip the run-time limit (a long run started on purpose).
    parallel : int
        Experiments like this one running at once (the workers of a sweep).
    what : str, optional
        Names the work in messages (default: ``scenario '<name>'``).

    Raises
    ------
    ResourceLimitError
        Naming the estimate (with its parts), the limit and the keys to change.
    """
    est = estimate(scenario)
    what = what or f"scenario {scenario.name!r}"
    limit, how = memory_limit()
    # a sweep's workers are processes of their own (this one's memory is already in use)
    workers = PROCESS_BYTES * parallel if parallel > 1 else 0
    need = est.memory_bytes * max(1, parallel) + workers
    if limit is not None and need > limit:
        per = f"{parallel} at once x " if parallel > 1 else ""
        procs = (f" + {parallel} worker processes x {bytes_text(PROCESS_BYTES)}"
                 if workers else "")
        raise ResourceLimitError(what, "memory", per + est.memory_text() + procs,
                                 f"{bytes_text(limit)} ({how})",
                                 _MEMORY_ADVICE + (", or fewer workers" if parallel > 1 else ""))
    if not allow_long:
        tlimit, thow = time_limit()
        if est.seconds > tlimit:
            raise ResourceLimitError(
                what, "run time", f"at least {duration_text(est.seconds)} ({est.steps} steps "
                f"on the {est.engine} engine at {est.seconds / max(1, est.steps) * 1e6:.3g} us "
                "per step)", f"{duration_text(tlimit)} ({thow})",
                "use a larger dt, a shorter duration or fewer iterations, or start it on "
                "purpose (--yes on the command line, allow_long=True in Python)")
    return est


def check_sweep_size(what: str, points: int) -> None:
    """Refuse a sweep of more than :func:`max_sweep_points` points (before they are built)."""
    limit, how = max_sweep_points()
    if points > limit:
        raise ResourceLimitError(what, "size", f"{points} points", f"{limit} points ({how})",
                                 "split the sweep into several smaller ones (fewer grid values "
                                 "or seeds per run)")


__all__ = ["DEFAULT_MAX_SWEEP_POINTS", "DEFAULT_TIME_LIMIT", "Estimate",
           "MAX_SWEEP_POINTS_ENV", "MEMORY_FRACTION", "MEMORY_LIMIT_ENV", "PINOCCHIO_STEP_FIT",
           "PROCESS_BYTES", "STEP_SECONDS",
           "TIME_LIMIT_ENV", "WARN_SECONDS", "check", "check_sweep_size",
           "duration_text", "estimate", "max_sweep_points", "memory_limit", "step_seconds",
           "time_limit"]
