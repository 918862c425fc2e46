"""Studies beyond the paper: long-run learning, robust laws, a full-dynamics regressor ILC,
Monte Carlo over disturbances, model mismatch and actuator realism (``pinilc study NAME``).

The paper stops at 5 iterations, one disturbance draw, a nominal model and an ideal actuator.
Each study is one module of this package with three stages:

``plan(quick) -> {label: Scenario}``
    The scenarios, built from ``Scenario.paper()``.
``measure(results, quick) -> tables``
    Plain dicts and lists of numbers (JSON-able, what ``measurements.json`` holds), including
    every verdict a sentence of the report depends on.
``render(tables) -> (lines, [(name, figure, caption)])``
    The markdown section and the figures, drawn from the tables only.

:func:`run_study` runs plan -> run (a local process pool, :mod:`.running`; ``monte_carlo``
brings its own sweep) -> measure -> render -> write, under ``out``:

``out/report.md``
    The study report: setting, tables, verdicts (each with the rule that decides it), figures.
``out/measurements.json``
    The tables, with the wall time, machine and figure paths.
``out/figures/*.png``, ``*.svg``
    The figures.
``out/.pinilc-study-started.json``
    Only while the study runs, or after it was interrupted (:data:`STARTED_MARKER`): it tells
    that the folder's partial output is the study's own, so its rerun is not refused.

=============  ===================================================================
name           what
=============  ===================================================================
long_run       50 iterations of eq. (7) in every joint-1 coordinate, with and
               without disturbance; the mechanism read from theta (theta_5)
robust         100 iterations with random disturbance: eq. (7) against its
               projection, leakage and dead-zone variants
regressor      eq. (7)'s psi against the full-dynamics base-parameter regressor
monte_carlo    >= 100 disturbance seeds of the paper's experiment: median and
               5-95 % band per iteration
mismatch       plant masses, lengths, friction +-20 % with the nominal controller:
               adaptive ILC against computed torque and PD+
actuator       rotor inertia, torque limits and a sampled-data controller
               (1-10 kHz, zero-order hold): which of the paper's gains survive
robots         the paper's experiment on the UR5 and the Panda (eq. (7)
               generalised, regressor ILC, PD+, computed torque, +-20 % masses)
servo_rate     eq. (7) at 1-10 kHz: zero-order hold against the implicit law
               (pinilc.sim.kernel.servo), delay 0 and 1, 100 iterations
mujoco         pinilc.ServoController on MuJoCo against the built-in plant: the
               paper's arm (3 coordinates), the UR5 and the Panda, +-20 % masses
unknown_plant  1 kHz with a one-sample delay on MuJoCo and Drake: masses, damping,
               Coulomb friction and payloads the model does not have, every law
=============  ===================================================================

``quick=True`` shrinks every study (a few iterations of fractions of a second at coarse steps)
to seconds, for the test suite; its numbers are not the study's findings.
"""

from __future__ import annotations

import contextlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pinilc.errors import InvalidParameterError
from pinilc.experiments.studies import (
    actuator,
    long_run,
    mismatch,
    monte_carlo,
    mujoco,
    regressor,
    robots,
    robust,
    servo_rate,
    unknown_plant,
)
from pinilc.experiments.studies.actuator import sampled_gain_bound, torque_need
from pinilc.experiments.studies.mismatch import MISMATCH_CASES, MISMATCH_CONTROLLERS
from pinilc.experiments.studies.robust import RECOMMENDED, ROBUST_SETTINGS
from pinilc.experiments.studies.running import default_workers, run_many, summarise, with_engine
from pinilc.markdown import machine, table

#: every study: name -> (module, one-line description)
STUDIES = {m.__name__.rsplit(".", 1)[1]: (m, m.DESCRIPTION)
           for m in (long_run, robust, regressor, monte_carlo, mismatch, actuator, robots,
                     servo_rate, mujoco, unknown_plant)}


@dataclass
class StudyResult:
    """One study's output: title, report lines, tables and ``{figure: [paths]}``."""

    name: str
    title: str
    lines: list[str] = field(default_factory=list)
    tables: dict = field(default_factory=dict)
    figures: dict[str, list[str]] = field(default_factory=dict)


def _json_default(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return str(x)


def run(name: str, out, quick: bool = False, progress: bool = False,
        workers: int | None = None) -> StudyResult:
    """Plan, run, measure and render study ``name``; the figures are saved under
    ``out/figures`` and shown at the end of the lines."""
    from pinilc.output.plots import save_figure

    module = STUDIES[name][0]
    out = Path(out)
    scenarios = module.plan(quick)
    if hasattr(module, "run"):
        results = module.run(scenarios, out, quick=quick, workers=workers, progress=progress)
    else:
        results = run_many(scenarios, keep=module.KEEP, workers=workers, progress=progress,
                           desc=name)
    tables = module.measure(results, quick)
    lines, figures = module.render(tables)
    res = StudyResult(name, module.TITLE, list(lines), tables)
    for fig_name, fig, caption in figures:
        paths = save_figure(fig, out / "figures" / fig_name)
        res.figures[fig_name] = [str(p) for p in paths]
        res.lines += [f"![{caption}](figures/{fig_name}.png)", "", f"*{caption}*", ""]
    return res


#: what :func:`run_study` writes into its directory (``figures`` is a folder)
STUDY_ENTRIES = ("report.md", "measurements.json", "figures", "STUDIES.md")
#: the file :func:`run_study` writes into its directory before anything else and deletes once
#: the report is written: a directory holding it is a study's output that was interrupted
STARTED_MARKER = ".pinilc-study-started.json"


def _started_study(d: Path) -> bool:
    """``d`` holds the marker of a study pinilc started there (:data:`STARTED_MARKER`)."""
    try:
        doc = json.loads((d / STARTED_MARKER).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(doc, dict) and doc.get("study") in STUDIES


def _is_study_output(d: Path) -> bool:
    """``d`` holds a study pinilc wrote: a measurements.json naming a study, the marker of a
    study started there (an interrupted one), or the index STUDIES.md of ``all`` with such
    subdirectories."""
    try:
        doc = json.loads((d / "measurements.json").read_text(encoding="utf-8"))
        if isinstance(doc, dict) and doc.get("study") in STUDIES and "tables" in doc:
            return True
    except (OSError, UnicodeDecodeError, ValueError):
        pass
    if _started_study(d):
        return True
    index = d / "STUDIES.md"
    return index.is_file() and index.read_text(encoding="utf-8", errors="replace").startswith(
        "# Studies") and any(_is_study_output(d / n) for n in STUDIES)


def _empty_dir(p: Path) -> bool:
    """``p`` is a folder (not a link to one) with nothing in it."""
    try:
        return p.is_dir() and not p.is_symlink() and not any(p.iterdir())
    except OSError:
        return False


def check_study_dir(out, name: str, *, overwrite: bool = False) -> Path:
    """Check, before any work, that study ``name`` may write into ``out``: an existing
    ``report.md``, ``measurements.json``, ``figures/`` or ``STUDIES.md`` there (or in
    ``out/<study>/`` for ``"all"``) is refused unless pinilc wrote it for a study (a finished
    study, or one interrupted there: :data:`STARTED_MARKER`), or ``overwrite``; an empty
    ``figures/`` folder is in nobody's way.

    Raises
    ------
    OutputError
        Naming the directory and the entries in the way.
    """
    from pinilc.errors import OutputError
    from pinilc.files import check_output_dir

    out = check_output_dir(out, name="--out")
    dirs = [out] + ([out / n for n in STUDIES] if name == "all" else [])
    for d in dirs:
        clash = [e for e in STUDY_ENTRIES if ((d / e).exists() or (d / e).is_symlink())
                 and not _empty_dir(d / e)]
        if clash and not overwrite and not _is_study_output(d):
            raise OutputError(d, f"holds {', '.join(clash)}, which pinilc did not write for a "
                              "study; choose another directory, or pass --overwrite to replace "
                              "them")
    return out


def run_study(name: str, out, quick: bool = False, progress: bool = False,
              workers: int | None = None) -> Path:
    """Run study ``name`` and write its report, measurements and figures under ``out``.

    Before anything else it writes :data:`STARTED_MARKER` into ``out`` (deleted once the report
    is written), so that the output of an interrupted run is recognised as a study's by
    :func:`check_study_dir`; an interruption or an error takes back the empty ``figures/`` it
    made and, when nothing else was written, the marker.

    Parameters
    ----------
    name : str
        One of :data:`STUDIES`, or ``"all"`` (each into ``out/<name>/`` plus an index
        ``out/STUDIES.md``).
    out : str or os.PathLike
        Output directory (created).
    quick : bool
        Reduced runs for smoke tests (seconds; not the study's findings).
    progress : bool
        tqdm bars over the experiments.
    workers : int, optional
        Processes (default: the machine's cores, at most 4).

    Returns
    -------
    pathlib.Path
        The report written (``out/report.md``, or ``out/STUDIES.md`` for ``"all"``).
    """
    from pinilc.files import atomic_write as _atomic_write

    out = Path(out)
    if name == "all":
        rows = []
        for n in STUDIES:
            t0 = time.perf_counter()
            run_study(n, out / n, quick=quick, progress=progress, workers=workers)
            rows.append([f"[{n}]({n}/report.md)", STUDIES[n][1],
                         f"{time.perf_counter() - t0:.0f}"])
        text = ("# Studies beyond the paper\n\n"
                f"Generated by `pinilc study all{' --quick' if quick else ''}` on {machine()}."
                "\n\n" + table(["study", "what", "wall time [s]"], rows) + "\n")
        index = out / "STUDIES.md"
        _atomic_write(index, text.encode())
        return index
    if name not in STUDIES:
        raise InvalidParameterError("name", name, "one of " + ", ".join(STUDIES) + ", or 'all'")
    figures = out / "figures"
    made_figures = not figures.exists()
    marker = out / STARTED_MARKER
    out.mkdir(parents=True, exist_ok=True)
    _atomic_write(marker, json.dumps({"study": name}) + "\n")
    try:
        figures.mkdir(exist_ok=True)
        t0 = time.perf_counter()
        res = run(name, out, quick=quick, progress=progress, workers=workers)
        wall = time.perf_counter() - t0
    except BaseException:  # interrupted or failed: take back what this run left empty
        if made_figures and _empty_dir(figures):
            with contextlib.suppress(OSError):
                figures.rmdir()
        if not any((out / e).exists() for e in STUDY_ENTRIES):
            marker.unlink(missing_ok=True)
        raise
    head = [f"# {res.title}", "",
            f"Generated by `pinilc study {name}{' --quick' if quick else ''}` in {wall:.0f} s "
            f"on {machine()}. Every number below was measured by this run; the raw values "
            f"are in `measurements.json`. Code: `pinilc.experiments.studies.{name}`.", ""]
    if quick:
        head += ["> **Quick mode**: reduced runs (a few iterations of 0.5 s at dt = 1 ms) for "
                 "smoke testing. The numbers are NOT the study's findings; run without "
                 "`--quick`.", ""]
    text = "\n".join(head + res.lines) + "\n"
    report = out / "report.md"
    meas = {"study": name, "title": res.title, "quick": quick, "wall_time": wall,
            "machine": machine(), "tables": res.tables, "figures": res.figures}
    _atomic_write(out / "measurements.json",
                  json.dumps(meas, indent=1, default=_json_default).encode())
    _atomic_write(report, text.encode())
    marker.unlink(missing_ok=True)  # finished: measurements.json tells it is a study's
    return report


__all__ = ["MISMATCH_CASES", "STARTED_MARKER", "STUDY_ENTRIES", "check_study_dir",
           "MISMATCH_CONTROLLERS", "RECOMMENDED", "ROBUST_SETTINGS",
           "STUDIES", "StudyResult", "actuator", "default_workers", "long_run", "mismatch",
           "monte_carlo", "regressor", "robots", "robust", "run", "run_many", "run_study",
           "sampled_gain_bound", "servo_rate", "summarise", "torque_need", "with_engine"]
