"""The ``pinilc`` command line: parse, build the scenario, call the library, write files.

Sub-commands: ``check``, ``robots``, ``simulate``, ``reproduce``, ``view``, ``export``,
``sweep``, ``learn``, ``study``.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from pathlib import Path

from pinilc import __version__
from pinilc.errors import InvalidParameterError, PinilcError
from pinilc.sim.engines import ENGINES

DESCRIPTION = ("pinilc: adaptive iterative learning control of a screw-driven three-joint arm, "
               "reproduced with Pinocchio. Cross-check the model, simulate a scenario, "
               "reproduce the paper's section III, view a result, sweep a grid, run a study.")

EPILOG = """\
examples:
  pinilc check
  pinilc simulate paper --set iterations=10 --out runs/paper
  pinilc view runs/paper --html runs/paper.html
  pinilc sweep paper --grid friction=0.10:0.25:7 --seeds 10 --workers 2 --out sweeps/f --plot
  pinilc study monte_carlo --quick --out studies/mc
  pinilc reproduce --out reproduction

exit status:
  0  done
  1  the run diverged (simulate), some sweep points failed, a cross-check failed, or the
     work ran and stopped on an error
  2  refused before any work: bad input, an unusable or locked output location, a damaged
     result, or a resource limit; nothing was run and nothing written
  3  the work ran, but its output could not be saved (a full disk, a location that went
     away); the message names the path
  130, 143  interrupted by Ctrl-C (SIGINT) or terminated (SIGTERM)

limits: a run is refused before it starts when its estimated memory exceeds 80 % of the
machine's ($PINILC_MEMORY_LIMIT), its run time a day ($PINILC_TIME_LIMIT, or --yes), or a
sweep 100000 points ($PINILC_MAX_SWEEP_POINTS).
"""

#: exit codes (see EPILOG): each means one thing
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_NOT_SAVED = 0, 1, 2, 3
EXIT_SIGINT, EXIT_SIGTERM = 128 + signal.SIGINT, 128 + signal.SIGTERM


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that the running command unwinds as on Ctrl-C."""


#: how long a SIGTERM may take to unwind the command before the process ends at once [s]
TERM_GRACE = 3.0
_term = {"received": False, "unwound": threading.Event()}


def _on_sigterm(signum, frame):
    """Raise _Terminated; where it is swallowed (inside a ctypes callback, as numba's LLVM
    build calls Python), end the process with 143 after :data:`TERM_GRACE` seconds anyway."""
    if not _term["received"]:
        _term["received"] = True

        def watch():
            if not _term["unwound"].wait(TERM_GRACE):
                print("pinilc: terminated (SIGTERM)", file=sys.stderr, flush=True)
                os._exit(EXIT_SIGTERM)

        threading.Thread(target=watch, name="pinilc-sigterm", daemon=True).start()
    raise _Terminated


#: the commands that run simulations, and so build or load the engines from their cache
SIMULATING = ("simulate", "reproduce", "sweep", "study")


def _started(args) -> None:
    """Every check before the work has passed: from here an output error is "ran, but could
    not save" (exit 3), not a refusal (exit 2).

    The last check, for a command that simulates here (:data:`SIMULATING`; a sweep on a Dask
    cluster simulates there): the engine cache takes a build
    (:func:`pinilc.sim.engines.build.check_cache`), so a read-only or full cache is a refusal.
    """
    if args.command in SIMULATING and getattr(args, "scheduler", None) is None:
        from pinilc.sim.engines.build import check_cache

        check_cache()
    args.started = True


def _check_motion(scenario) -> None:
    """Refuse, before any work, a desired motion the run would refuse only once it runs: a
    trajectory file that cannot be read, covers less than ``duration`` or leaves the joint
    limits, or a sine motion outside them (an ``exciting`` one is built inside them)."""
    if scenario.trajectory_form in ("paper", "exciting"):
        return
    from pinilc.sim.plants.build import build_plant
    from pinilc.sim.trajectories.motion import trajectory_of

    trajectory_of(scenario, build_plant(scenario, nominal=True))


def _progress_enabled(args) -> bool:
    """Progress bars and build notes: on a terminal (stdout and stderr), unless ``--quiet``."""
    return (not getattr(args, "quiet", False) and sys.stdout.isatty()
            and sys.stderr.isatty())


def _int_at_least(low: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{value} is not an integer >= {low}")
        return value

    parse.__name__ = f"integer >= {low}"
    return parse


def _int_in(low: int, high: int, why: str = ""):
    def parse(text: str) -> int:
        value = _int_at_least(low)(text)
        if value > high:
            raise argparse.ArgumentTypeError(f"{value} is more than {high}{why}")
        return value

    parse.__name__ = f"integer in {low}..{high}"
    return parse


def _fps(text: str) -> float:
    from pinilc.output.viz.animation import MAX_FPS

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 < value <= MAX_FPS:
        raise argparse.ArgumentTypeError(f"{text} is not a frame rate in (0, {MAX_FPS:g}]")
    return value


_fps.__name__ = "frame rate"


def _budget_note(command: str, est) -> None:
    """Print the estimate of a long run on stderr (the run goes ahead)."""
    from pinilc.sim import budget

    if est.seconds > budget.WARN_SECONDS:
        print(f"pinilc {command}: estimated run time at least {budget.duration_text(est.seconds)} "
              f"({est.steps} steps on the {est.engine} engine)", file=sys.stderr, flush=True)


def cmd_check(args) -> int:
    from pinilc.model.check import run_checks

    report = run_checks(n_states=args.states, seed=args.seed)
    print(report.format())
    print("\nall corrected cross-checks within tolerance" if report.passed else
          "\nSOME CORRECTED CROSS-CHECKS EXCEED THEIR TOLERANCE")
    return 0 if report.passed else 1


def cmd_robots(args) -> int:
    from pinilc.model.robots import ROBOTS, available_robots

    found = available_robots()
    print("robot names for `--set robot=NAME` (example-robot-data; 'paper' is always there):")
    for name, path in found.items():
        where = str(path) if path is not None else "not installed (pip install 'pinilc[robots]')"
        print(f"  {name:28s} {ROBOTS[name].description}\n  {'':28s} {where}")
    return 0 if any(p is not None for p in found.values()) else 1


def cmd_learn(args) -> int:
    """Learn one logged trial into a state. Every output is checked against every input and
    against each other before any work (``--out`` equal to ``--state`` is the in-place update;
    ``--table`` equal to an input or to ``--out`` is refused, and so is an existing output other
    than the state unless ``--overwrite``); a log already learnt into the state is refused. The
    learning is computed in memory; then the table is written, and the state last, atomically."""
    import csv
    import io
    import math

    from pinilc.errors import ResultFormatError
    from pinilc.files import atomic_write, check_outputs_apart, remove_stale, user_path
    from pinilc.sim.runtime import learned_state
    from pinilc.sim.runtime.controller import ServoController
    from pinilc.sim.runtime.log_learning import learn_from_log, memory_table, read_log
    from pinilc.sim.scenario import load_scenario

    log = user_path(args.log, "log")
    state = user_path(args.state, "--state")
    out = user_path(args.out, "--out") if args.out else state
    table = user_path(args.table, "--table") if args.table else None
    if args.set and not args.scenario:
        raise InvalidParameterError("--set", args.set, "--set together with --scenario (without "
                                    "one the state's own scenario is used)")
    if not log.is_file():
        raise InvalidParameterError("log", str(args.log), "an existing CSV or NPZ file")
    inputs = {"the log": log, "--state": state}
    scenario = None
    if args.scenario:
        if Path(args.scenario).is_file():
            inputs["--scenario"] = Path(args.scenario)
        scenario = load_scenario(args.scenario, args.set or [])
        for key in ("robot", "trajectory"):
            value = getattr(scenario, key)
            if isinstance(value, str) and Path(value).is_file():
                inputs[f"the scenario's {key} file"] = Path(value)
    if state.exists() and not state.is_file():
        raise InvalidParameterError("--state", str(state), "a state file (.npz), not a "
                                    "directory")
    check_outputs_apart([("--out", out, "the new state"), ("--table", table, None)], inputs,
                        overwrite=args.overwrite, in_place=("--out", "--state"))
    if args.units_factor is not None and not (math.isfinite(args.units_factor)
                                              and args.units_factor > 0):
        raise InvalidParameterError("--units-factor", args.units_factor, "a finite number > 0")
    # the state and the log
    if state.exists():
        ctrl = ServoController.load(state, scenario)
    elif scenario is not None:
        ctrl = ServoController.from_scenario(scenario)  # the first trial: nothing learnt yet
    else:
        raise InvalidParameterError("--state", str(state), "an existing state file, or a "
                                    "--scenario to start learning from")
    try:
        trial_log = read_log(log, ctrl)
    except (OSError, ValueError, UnicodeDecodeError, csv.Error) as e:
        if isinstance(e, PinilcError):
            raise
        raise ResultFormatError(f"{log}: not a readable log ({type(e).__name__}: {e})") from e
    sha = learned_state.log_sha256(trial_log)
    before = ctrl.learnt_as(sha)
    if before is not None:
        raise InvalidParameterError("log", str(args.log), "a log not yet learnt into this state",
                                    f"{state}: this log (data SHA-256 {sha[:16]}...) was "
                                    f"already learnt as trial {before}")
    # the learning, in memory
    options = {} if args.units_factor is None else {"units_factor": float(args.units_factor)}
    res = learn_from_log(ctrl, trial_log, source=str(args.log), force=bool(args.force),
                         **options)
    ctrl.record_log(sha, log.name)
    state_data = ctrl.state_bytes()
    table_text = None
    if table is not None:
        names, rows = memory_table(ctrl)
        buf = io.StringIO(newline="")
        w = csv.writer(buf)
        w.writerow(names)
        w.writerows([[repr(float(x)) for x in r] for r in rows])
        table_text = buf.getvalue()
    # the writes: the table first, the state last (atomically)
    written = []
    _started(args)
    try:
        if table is not None:
            remove_stale(table.parent if str(table.parent) else Path("."), table.name)
            atomic_write(table, table_text)
            written.append(str(table))
        learned_state.write(out, state_data)
        written.append(str(out))
    except BaseException:
        if written:  # the table, before the state could not be written
            print("wrote " + " and ".join(written), flush=True)
        raise
    rep = res["report"]
    print(f"learnt trial {rep.iteration} from {args.log}: {rep.samples} samples "
          f"({rep.missed} missed); max|e| = "
          + ", ".join(f"{x:.3g}" for x in rep.max_abs_e_samples)
          + "; max |u_log - u_controller| = "
          + ", ".join(f"{x:.3g}" for x in res["max_command_difference"]))
    print("wrote " + " and ".join(written))
    return 0


def cmd_simulate(args) -> int:
    from pinilc.sim import budget
    from pinilc.sim.progress import ProgressBar
    from pinilc.sim.results.experiment import check_result_dir
    from pinilc.sim.scenario import load_scenario
    from pinilc.sim.simulate import run_experiment

    scenario = load_scenario(args.scenario, args.set or [])
    est = budget.check(scenario, allow_long=args.yes)
    _check_motion(scenario)
    from pinilc.files import output_lock

    out = check_result_dir(args.out, overwrite=args.overwrite, need_bytes=est.output_bytes,
                           name="--out")
    _budget_note("simulate", est)
    with output_lock(out, name="--out"):  # a second writer is refused, not silently replaced
        _started(args)
        with ProgressBar(scenario, enabled=_progress_enabled(args)) as bar:
            exp = run_experiment(scenario, progress=bar.update, on_build=bar.on_build)
        exp.save(out, overwrite=args.overwrite)
    rows = exp.metric_array("max_abs_e")
    print(f"{scenario.name}: {exp.status} {exp.message}".rstrip())
    for i, row in enumerate(rows, 1):
        print(f"  iteration {i}: max|e| = " + ", ".join(f"{x:.4g}" for x in row))
    print(f"wrote {out}")
    return EXIT_OK if exp.ok else EXIT_FAILED


def cmd_reproduce(args) -> int:
    from pinilc.experiments.reproduce import reproduce
    from pinilc.files import check_output_dir

    check_output_dir(args.out, name="--out")
    if args.gallery is not None:
        check_output_dir(args.gallery, name="--gallery")
    _started(args)
    summary = reproduce(args.out, quick=args.quick, engine=args.engine,
                        progress=_progress_enabled(args), gallery=args.gallery)
    print(f"wrote {summary['report']}")
    return 0


def cmd_export(args) -> int:
    from pinilc.files import check_new_file, check_output_dir
    from pinilc.output import export
    from pinilc.sim.results.experiment import Experiment

    if args.csv is None and args.mat is None:
        print("pinilc export: give --csv DIR and/or --mat FILE", file=sys.stderr)
        return 2
    if args.csv is not None:
        check_output_dir(args.csv, name="--csv")
    if args.mat is not None:
        check_new_file(args.mat, overwrite=args.overwrite, name="--mat")
    exp = Experiment.load(args.result)
    if args.csv is not None:
        names = ([export.CSV_NAME] if not args.per_iteration else
                 [f"timeseries_it{tr.iteration}.csv" for tr in exp.trials])
        for name in names:
            check_new_file(Path(args.csv) / name, overwrite=args.overwrite, name="--csv")
    _started(args)
    if args.csv is not None:
        for p in export.to_csv(exp, args.csv, per_iteration=args.per_iteration):
            print(f"wrote {p}")
    if args.mat is not None:
        print(f"wrote {export.to_mat(exp, args.mat)}")
    return 0


def cmd_view(args) -> int:
    import signal

    from pinilc.output.viz import Viewer, auto_lift_scale, experiment_robot, export_html
    from pinilc.sim.results.experiment import Experiment

    exp = Experiment.load(args.result)
    arm = experiment_robot(exp)  # the paper's arm, or the URDF robot the result ran on
    scale = auto_lift_scale(exp, arm) if args.lift_scale is None else args.lift_scale
    how = "automatic; set it with --lift-scale" if args.lift_scale is None else "--lift-scale"
    lifted = exp.scenario.screw_index >= 0  # a screw joint whose travel is drawn scaled
    if args.html is None:
        def stop(signum, frame):  # SIGHUP ends the serving loop like Ctrl-C
            raise KeyboardInterrupt

        # SIGTERM: main's handler, so that the command ends with 143 once the server is stopped
        if hasattr(signal, "SIGHUP"):
            signal.signal(signal.SIGHUP, stop)
        try:
            with Viewer(arm, lift_scale=scale, tool_frame=args.tool_frame) as viewer:
                viewer.animate(exp, iteration=args.iteration, fps=args.fps)
                if lifted:
                    print(f"nut travel drawn x{viewer.lift_scale:g} ({how})")
                print(f"meshcat viewer at {viewer.url}")
                print("serving until interrupted (Ctrl-C or SIGTERM)", flush=True)
                if not viewer.serve():
                    print("the meshcat server stopped", file=sys.stderr)
                    return 1
        except KeyboardInterrupt as e:  # Ctrl-C or SIGHUP: the end of serving
            if isinstance(e, _Terminated):
                raise  # SIGTERM: the viewer is closed; main reports it, exit 143
        return 0
    from pinilc.files import check_new_file

    check_new_file(args.html, overwrite=args.overwrite, name="--html")
    _started(args)
    path = export_html(exp, args.html, iteration=args.iteration, fps=args.fps, lift_scale=scale,
                       tool_frame=args.tool_frame)
    if lifted:
        print(f"nut travel drawn x{scale:g} ({how})")
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return 0


def cmd_sweep(args) -> int:
    from pinilc.experiments.sweep import parse_grid_arg, plot_sweep, run_sweep
    from pinilc.files import check_output_dir
    from pinilc.sim.scenario import load_scenario

    out = check_output_dir(args.out, name="--out")
    if args.plot and not args.scenario:
        for p in plot_sweep(out):
            print(f"wrote {p}")
        return 0
    from pinilc.errors import ScenarioError

    if not args.scenario:
        raise InvalidParameterError("scenario", None, "a scenario TOML file or 'paper' (only "
                                    "--plot without a scenario draws an existing sweep)",
                                    "pinilc sweep")
    base = load_scenario(args.scenario, args.set or [])
    grid = {}
    for text in args.grid or []:
        key, values = parse_grid_arg(text)
        if key in grid:
            raise ScenarioError("--grid", text, f"each key once (`{key}` is given twice)")
        grid[key] = values
    try:
        seeds = ([int(s) for s in args.seeds.split(",")] if "," in args.seeds
                 else int(args.seeds))
    except ValueError as e:
        raise ScenarioError("--seeds", args.seeds, "a count (10) or a comma list (0,3,7)") from e
    res = run_sweep(base, grid, seeds, out, workers=args.workers, scheduler=args.scheduler,
                    quiet=not _progress_enabled(args), retries=args.retries,
                    overwrite=args.overwrite, allow_long=args.yes,
                    on_start=lambda: _started(args))
    print(f"wrote {out}: " + ", ".join(f"{k} {v}" for k, v in res.counts.items()))
    if args.plot:
        for p in plot_sweep(out):
            print(f"wrote {p}")
    return EXIT_FAILED if res.counts.get("failed") else EXIT_OK


def cmd_study(args) -> int:
    from pinilc.experiments.studies import STUDIES, check_study_dir, run_study
    from pinilc.files import output_lock

    if args.name not in STUDIES and args.name != "all":
        raise InvalidParameterError("name", args.name, "one of " + ", ".join(STUDIES)
                                    + ", or 'all'", "pinilc study")
    out = check_study_dir(args.out, args.name, overwrite=args.overwrite)
    with output_lock(out, name="--out"):
        _started(args)
        path = run_study(args.name, out, quick=args.quick, progress=_progress_enabled(args))
    print(f"wrote {path}")
    return 0


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose epilog may be computed when help is shown (``epilog_factory``),
    so that listing the studies does not import them for every command."""

    def __init__(self, *args, epilog_factory=None, **kwargs):
        super().__init__(*args, **kwargs)
        self._epilog_factory = epilog_factory

    def format_help(self) -> str:
        if self._epilog_factory is not None:
            self.epilog = self._epilog_factory()
        return super().format_help()


def _study_epilog() -> str:
    from pinilc.experiments.studies import STUDIES

    width = max(len(name) for name in STUDIES)
    lines = ["studies:"] + [f"  {name:<{width}}  {text}" for name, (_, text) in STUDIES.items()]
    lines += [f"  {'all':<{width}}  every study above, each into OUT/<name>/", "",
              "examples:", "  pinilc study monte_carlo --quick --out studies/mc",
              "  pinilc study all --out studies"]
    return "\n".join(lines) + "\n"


def _examples(*lines: str) -> str:
    return "examples:\n" + "".join(f"  {line}\n" for line in lines)


def _command(sub, name: str, func, help: str, *examples: str, **kwargs) -> argparse.ArgumentParser:
    """The parser of sub-command ``name``: its ``help``, the ``examples`` as its epilog (printed
    as written), ``func`` to run."""
    c = sub.add_parser(name, help=help, formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog=_examples(*examples) if examples else None, **kwargs)
    c.set_defaults(func=func)
    return c


def _run_options(c: argparse.ArgumentParser, what: str, overwrite: str) -> None:
    """The options of a command that starts a long run (``simulate``, ``sweep``): --overwrite
    (its help ``overwrite``), --yes and --quiet."""
    c.add_argument("--overwrite", action="store_true", help=overwrite)
    c.add_argument("--yes", action="store_true",
                   help=f"start a {what} estimated to take longer than the time limit")
    c.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pinilc", description=DESCRIPTION, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"pinilc {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    c = _command(sub, "check", cmd_check, "cross-check Pinocchio, SymPy and the paper's equations",
                 "pinilc check --states 1000")
    c.add_argument("--states", type=_int_in(1, 100_000, " (about 4 ms per state)"),
                   default=200, help="random states, 1..100000 (default 200)")
    c.add_argument("--seed", type=_int_at_least(0), default=0,
                   help="seed of the random states (an integer >= 0, default 0)")

    _command(sub, "robots", cmd_robots, "list the robots known by name and where they are",
             "pinilc robots", "pinilc simulate paper --set robot=ur5 --out out/ur5")

    s = _command(sub, "simulate", cmd_simulate, "run one scenario and save its result",
                 "pinilc simulate paper --out runs/paper",
                 "pinilc simulate paper --set coordinate=direct --set iterations=10 "
                 "--out runs/direct")
    s.add_argument("scenario", help="scenario TOML file, or 'paper'")
    s.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario key (repeatable), e.g. --set friction=0.19")
    s.add_argument("--out", required=True,
                   help="result directory (created; a previous result there is replaced once "
                        "the new one is complete)")
    _run_options(s, "run", "also write into a directory holding files pinilc did not write "
                 "(they are kept; same-named result files are replaced)")

    r = _command(sub, "reproduce", cmd_reproduce,
                 "reproduce the paper's §III: figures, tables, REPORT.md",
                 "pinilc reproduce --out reproduction", "pinilc reproduce --quick --out /tmp/repro")
    r.add_argument("--out", default="reproduction", help="output directory")
    r.add_argument("--quick", action="store_true", help="reduced runs (smoke test)")
    r.add_argument("--engine", choices=ENGINES, default=None,
                   help="simulation engine (default auto: the fastest engine that covers each "
                        "scenario)")
    r.add_argument("--gallery", default=None, metavar="DIR",
                   help="also copy the README's figures into DIR (docs/gallery)")
    r.add_argument("--quiet", action="store_true", help="no progress bars")

    v = _command(sub, "view", cmd_view, "animate a saved result with meshcat / export static HTML")
    v.add_argument("result", help="result directory written by simulate")
    v.add_argument("--html", default=None, help="write a self-contained HTML file instead")
    v.add_argument("--overwrite", action="store_true", help="replace an existing --html file")
    v.add_argument("--iteration", type=int, default=None, help="1-based iteration (default all)")
    v.add_argument("--fps", type=_fps, default=30.0,
                   help="animation frames per second, in (0, 240] (default 30)")
    v.add_argument("--lift-scale", type=float, default=None,
                   help="factor on the drawn nut travel (default: automatic, so that the lift "
                        "is seen; screw_angle moves the nut < 1 mm); the factor used is printed")
    v.add_argument("--tool-frame", default=None, metavar="FRAME",
                   help="frame drawn as the tool tip (default: the paper arm's 'tool', else the "
                        "last joint's child link; e.g. tool0 on the UR5)")

    x = _command(sub, "export", cmd_export, "write a saved result's time series as CSV and/or .mat",
                 "pinilc export runs/paper --csv runs/paper/csv",
                 "pinilc export runs/paper --mat paper.mat --csv csv --per-iteration")
    x.add_argument("result", help="directory written by `pinilc simulate --out`")
    x.add_argument("--csv", default=None, help="directory for CSV files (units in the headers)")
    x.add_argument("--per-iteration", action="store_true",
                   help="one CSV file per iteration (default: one long table)")
    x.add_argument("--mat", default=None, help="MATLAB .mat file to write")
    x.add_argument("--overwrite", action="store_true",
                   help="replace existing files of the same names (refused otherwise)")

    w = _command(sub, "sweep", cmd_sweep, "run a scenario over a grid of values and seeds",
                 "pinilc sweep paper --grid friction=0.10:0.25:7 --grid "
                 "thread_angle=5,10,15,20 --seeds 10 --workers 2 --out sweeps/screw",
                 "pinilc sweep --plot --out sweeps/screw",
                 "(an interrupted sweep resumes: run the same command again)")
    w.add_argument("scenario", nargs="?",
                   help="scenario TOML file, or 'paper' (omit with --plot to draw an existing "
                        "sweep)")
    w.add_argument("--grid", action="append", metavar="KEY=SPEC",
                   help="key=start:stop:count or key=a,b,c (repeatable)")
    w.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a key of the base scenario (repeatable)")
    w.add_argument("--seeds", default="1", help="number of seeds, or a comma list")
    w.add_argument("--out", required=True,
                   help="sweep directory (created; finished points there are resumed)")
    w.add_argument("--workers", type=_int_at_least(1), default=1,
                   help="processes of the local pool (default 1)")
    w.add_argument("--scheduler", default=None, help="Dask scheduler address")
    w.add_argument("--retries", type=_int_at_least(0), default=1,
                   help="re-runs of a point whose worker died")
    w.add_argument("--plot", action="store_true", help="draw the sweep's figures")
    _run_options(w, "sweep", "also run into a directory holding files a sweep did not write "
                 "(they are kept)")

    lr = _command(sub, "learn", cmd_learn, "commit the learning of a trial logged elsewhere into "
                  "a learned state (pinilc.ServoController)",
                  "pinilc learn trial3.csv --state learned.npz --scenario paper "
                  "--set control_rate=1000 --table next.csv")
    lr.add_argument("log", help="the recorded trial: CSV or NPZ of t, q, v (or qdot), u per sample")
    lr.add_argument("--state", required=True, help="the learned state file (.npz; created "
                    "with --scenario when absent)")
    lr.add_argument("--scenario", help="the scenario (name or TOML) the state must match")
    lr.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key")
    lr.add_argument("--out", help="where to write the new state (default: --state itself)")
    lr.add_argument("--table", help="also write the next trial's memory on the sample grid "
                    "(CSV)")
    lr.add_argument("--overwrite", action="store_true", help="replace an existing --out (other "
                    "than the state) or --table")
    lr.add_argument("--force", action="store_true", help="learn a log whose commands look like "
                    "other units than the controller's (refused otherwise)")
    lr.add_argument("--units-factor", type=float, default=None, metavar="F",
                    help="the refusal's threshold: median |u_log - u_controller| above F times the "
                    "median |u_controller| (default 10)")

    t = _command(sub, "study", cmd_study, "run a study beyond the paper (see docs/studies.md)",
                 epilog_factory=_study_epilog)
    t.add_argument("name", help="the study (listed below), or 'all'")
    t.add_argument("--out", required=True, help="output directory (created)")
    t.add_argument("--quick", action="store_true",
                   help="reduced runs for a smoke test (seconds; not the study's findings)")
    t.add_argument("--overwrite", action="store_true",
                   help="replace a report.md, measurements.json, figures/ or STUDIES.md there "
                        "that pinilc did not write (refused otherwise)")
    t.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def _interrupt_note(args) -> str:
    if args.command == "sweep" and getattr(args, "scenario", None):
        return (f"; the points finished so far are kept in {args.out}: run the same command "
                "again to resume")
    if args.command == "simulate":
        return "; nothing was written"
    return ""


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    on_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if on_main_thread else None
    args.started = False
    _term["received"] = False
    _term["unwound"].clear()
    try:
        code = args.func(args)
        if _term["received"]:  # a SIGTERM swallowed where Python could not raise it
            print(f"pinilc {args.command}: terminated", file=sys.stderr)
            return EXIT_SIGTERM
        return code
    except (PinilcError, OSError) as e:
        from pinilc.errors import OutputError

        if getattr(args, "started", False) and isinstance(e, (OutputError, OSError)):
            print(f"pinilc {args.command}: error: the work ran, but its output could not be "
                  f"saved: {e}", file=sys.stderr)
            return EXIT_NOT_SAVED
        if not isinstance(e, PinilcError):
            raise
        print(f"pinilc {args.command}: error: {e}", file=sys.stderr)
        return EXIT_FAILED if getattr(args, "started", False) else EXIT_BAD_INPUT
    except KeyboardInterrupt as e:
        _term["unwound"].set()
        term = isinstance(e, _Terminated)
        print(f"pinilc {args.command}: {'terminated' if term else 'interrupted'}"
              f"{_interrupt_note(args)}", file=sys.stderr)
        return EXIT_SIGTERM if term else EXIT_SIGINT
    finally:
        if on_main_thread:
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
