"""Running a study: the process pool, the per-experiment summary, workers and cost, and the
few measurements every study shares (metric arrays, the integration floor, engine counts).

A study's ``plan`` gives ``{label: Scenario}``; :func:`run_many` runs them (one process-pool
task each, the longest first) and returns ``{label: summary}`` (:func:`summarise`), which the
study's ``measure`` turns into tables.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from pinilc.sim.scenario import Scenario
from pinilc.sim.scenario.tables import EXTERNAL_PLANTS

#: joint-1 position unit by coordinate
J1_UNIT = {"screw_angle": "rad", "nut_position": "m", "direct": "m"}
#: the reduced setting of quick mode
QUICK = dict(duration=0.5, dt=1e-3, output_rate=200.0)
#: samples kept per stored trial for the figures (decimated)
KEEP_SAMPLES = 800


def default_workers() -> int:
    """Processes for a study: the machine's cores, at most 4."""
    return max(1, min(4, os.cpu_count() or 1))


def with_engine(scenario: Scenario, engine: str = "auto") -> Scenario:
    """``scenario`` on ``engine`` (``"auto"``: :func:`pinilc.sim.engines.select_engine`'s
    choice, made when it runs)."""
    return scenario.replace(engine=engine)


def _decimate(n: int) -> slice:
    return slice(None, None, max(1, n // KEEP_SAMPLES))


def summarise(exp, ctrl=None, keep=(1, -1)) -> dict:
    """The numbers a study needs from one experiment (small enough to pass between processes).

    Per iteration: the four metrics (n_iter x 3), the peak |command| per joint, the fraction of
    stored samples whose law error w_j is exactly 0 (sliding, implicit scheme), and for the
    adaptive ILC max_t |theta_j|, mean_t theta_5 and the mean increment of theta_5 over the
    previous trial. ``keep`` iterations also carry decimated time series (t, e, e', tau,
    theta).
    """
    from pinilc.sim.results.experiment import METRIC_NAMES

    trials = exp.trials
    out = {"scenario": exp.scenario.to_dict(), "status": exp.status, "message": exp.message,
           "wall_time": exp.wall_time, "engine": exp.engine, "plant": exp.plant,
           "iterations": len(trials),
           "metrics": {m: exp.metric_array(m).tolist() for m in METRIC_NAMES},
           "peak_tau": [np.abs(tr.tau).max(axis=0).tolist() if len(tr.tau) else [math.nan] * 3
                        for tr in trials],
           "sliding": [(np.mean(tr.edot_law == 0.0, axis=0).tolist()
                        if tr.edot_law is not None and len(tr.edot_law) else [math.nan] * 3)
                       for tr in trials],
           "disturbance": [tr.disturbance_amplitude for tr in trials]}
    if trials and trials[0].theta is not None:
        th_max, th5_mean, dth5 = [], [], []
        prev = None
        for tr in trials:
            th = tr.theta
            th_max.append(np.abs(th).max(axis=0).tolist() if len(th) else [math.nan] * 5)
            # the switching gain is theta's last entry (theta_5 of eq. (7))
            th5_mean.append(float(th[:, -1].mean()) if len(th) else math.nan)
            if prev is not None and len(prev) == len(th):
                dth5.append(float((th[:, -1] - prev[:, -1]).mean()))
            else:
                dth5.append(float(th[:, -1].mean()) if prev is None and len(th) else math.nan)
            prev = th
        out["theta"] = {"abs_max": th_max, "theta5_mean": th5_mean, "dtheta5_mean": dth5}
    kept = {}
    n = len(trials)
    for i in keep:
        idx = i - 1 if i > 0 else n + i
        if 0 <= idx < n:
            tr = trials[idx]
            sl = _decimate(len(tr.t))
            kept[str(tr.iteration)] = {
                "t": tr.t[sl], "e": tr.e[sl], "edot": tr.edot[sl], "tau": tr.tau[sl],
                "theta": None if tr.theta is None else tr.theta[sl]}
    out["trials"] = kept
    if ctrl is not None:
        if getattr(ctrl, "history", None) is not None:
            out["estimates"] = [np.asarray(p).tolist() for p in ctrl.history]
            out["nominal_parameters"] = np.asarray(ctrl.nominal_parameters).tolist()
            out["parameter_names"] = list(ctrl.parameter_names)
        if hasattr(ctrl, "steps_inside"):
            out["steps_inside_last"] = int(ctrl.steps_inside)
    return out


def _run_task(task) -> tuple[str, dict]:
    """Worker: run one scenario (a dict) and summarise it (announcing an engine build if
    ``announce``)."""
    label, scenario_dict, keep, announce = task
    from pinilc.control import make_controller
    from pinilc.sim.simulate import build_plant, run_experiment

    sc = Scenario.from_dict(scenario_dict)
    if sc.plant in EXTERNAL_PLANTS:  # the controller and the plant both come from the scenario
        exp = run_experiment(sc)
        return label, summarise(exp, None, keep)
    plant = build_plant(sc)
    nominal = build_plant(sc, nominal=True) if sc.mismatched else plant
    ctrl = make_controller(sc, nominal)
    on_build = None
    if announce:
        from pinilc.sim.engines.build import print_note as on_build
    exp = run_experiment(sc, plant=plant, nominal=nominal, controller=ctrl, on_build=on_build)
    return label, summarise(exp, ctrl, keep)


def run_many(scenarios: dict[str, Scenario], *, keep=(1, -1), workers: int | None = None,
             progress: bool = False, desc: str = "study", engine: str = "auto"
             ) -> dict[str, dict]:
    """Run every scenario (one process-pool task each) and return ``{label: summary}``.

    Parameters
    ----------
    scenarios : dict
        ``{label: Scenario}``.
    keep : tuple of int
        Iterations whose time series are kept (1-based; negative counts from the end).
    workers : int, optional
        Processes (default :func:`default_workers`); 1 runs in this process. The workers die
        with this process, and an interruption (Ctrl-C, SIGTERM) or a failed task stops them
        before it propagates.
    progress : bool
        Show a tqdm bar over the experiments, and a note before an engine build
        (:func:`pinilc.sim.engines.build.print_note`).
    engine : {"auto", "pinocchio", "compiled"}
        "auto" (default) runs each scenario the compiled engine covers on it (see
        :func:`with_engine`), the rest on Pinocchio; "pinocchio" runs everything on Pinocchio.
    """
    workers = default_workers() if workers is None else int(workers)
    tasks = [(label, with_engine(sc, engine).to_dict(), tuple(keep), bool(progress))
             for label, sc in scenarios.items()]
    # the longest first, so that the pool's tail is short
    tasks.sort(key=lambda t: -_cost(t[1]))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(tasks), desc=desc, unit="experiment")
    results = {}
    try:
        if workers == 1 or len(tasks) == 1:
            for task in tasks:
                label, summary = _run_task(task)
                results[label] = summary
                if bar is not None:
                    bar.update(1)
        else:
            pool = _pool(workers)
            try:
                with _signals_held():  # every task submitted, every worker launched
                    summaries = pool.map(_run_task, tasks)
                for label, summary in summaries:
                    results[label] = summary
                    if bar is not None:
                        bar.update(1)
            except BaseException:  # Ctrl-C, SIGTERM, a failed task: stop the workers now
                _terminate(pool)
                raise
            pool.shutdown(wait=True)
    finally:
        if bar is not None:
            bar.close()
    return {label: results[label] for label in scenarios}


def _pool(workers: int) -> ProcessPoolExecutor:
    """The study's process pool: the sweep's local pool (a ``forkserver``, each worker tied to
    this process by :func:`pinilc.experiments.sweep.worker._worker_init`: it dies when this
    process is gone, and leaves SIGINT and SIGTERM to it)."""
    from pinilc.experiments.sweep.run import _mp_context
    from pinilc.experiments.sweep.run import _pool as sweep_pool

    return sweep_pool(workers, _mp_context())


def _signals_held():
    """SIGINT and SIGTERM held back while the pool launches its workers
    (:func:`pinilc.experiments.sweep.run._signals_held`)."""
    from pinilc.experiments.sweep.run import _signals_held as held

    return held()


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop ``pool`` now: its workers are terminated, its queued tasks cancelled."""
    from pinilc.experiments.sweep.run import _terminate as stop

    stop(pool)


def _cost(d: dict) -> float:
    """Relative cost of a scenario: its steps (the slower Pinocchio engine counts 5x)."""
    n = d["iterations"] * d["duration"] / d["dt"]
    return n * (5.0 if d.get("engine") == "pinocchio" else 1.0)


def metric_array(summary, metric="max_abs_e") -> np.ndarray:
    """One per-iteration metric of a summary as an (iterations x joints) array."""
    a = np.asarray(summary["metrics"][metric], dtype=float)
    return a if a.ndim == 2 else a.reshape(len(summary["metrics"][metric]), -1)


def integration_floor(sc: Scenario) -> np.ndarray:
    """The O(dt) error floor of the semi-implicit Euler position update for a velocity that
    tracks exactly: dt/2 (max q'_d - q'_d(0) spread), per joint, in the coordinate's units
    (the scenario's desired motion on its robot)."""
    from pinilc.sim.simulate import build_plant
    from pinilc.sim.trajectories.motion import PaperTrajectory, trajectory_of

    tr = (PaperTrajectory() if sc.trajectory_form == "paper"
          else trajectory_of(sc, build_plant(sc, nominal=True)))
    t = np.linspace(0.0, sc.duration, 2001)
    vd = tr.velocity(t)
    spread = np.max(np.abs(vd - vd[0]), axis=0)
    return 0.5 * sc.dt * spread


def engine_counts(runs: dict) -> dict[str, int]:
    """Experiments per engine, ``{engine: count}`` sorted by engine (for the engines line)."""
    by: dict[str, int] = {}
    for s in runs.values():
        by[s["engine"]] = by.get(s["engine"], 0) + 1
    return dict(sorted(by.items()))


#: the digital controller's rate in the long-run and robust studies [Hz]
SAMPLED_RATE = 10000.0

__all__ = ["J1_UNIT", "KEEP_SAMPLES", "QUICK", "SAMPLED_RATE", "default_workers", "engine_counts",
           "integration_floor", "metric_array", "run_many", "summarise", "with_engine"]
