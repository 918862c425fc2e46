"""Running a sweep: :func:`run_sweep` on a local process pool or a Dask cluster, resumable.

Reliability
-----------
* Every point's scenario is built before anything runs, so a bad grid value fails at once;
  so is each distinct desired motion read from a file or a sine (:func:`_check_motions`): a
  trajectory file that cannot be read, is too short or leaves the joint limits is refused.
* Resume: a rerun skips each planned point whose file exists with status ok or diverged
  (results are deterministic: same scenario, same seed, same result); failed points run again.
* A worker process that dies mid-point loses only the points in flight on it (every finished
  point is already on disk). Those points are not blamed at once -- a neighbour may have caused
  the death -- but re-run *alone*, one point in flight at a time: on the local pool in a fresh
  single-process pool, on Dask one future at a time after the shared phase (where the
  scheduler's own ``distributed.scheduler.allowed-failures`` reschedules apply first and a
  ``KilledWorker`` marks the future lost). A point whose worker dies ``retries + 1`` times while
  it runs alone is recorded as failed with the reason; so a point that kills its worker is
  identified exactly and never blamed on a neighbour. (On the local pool a death with a single
  point in flight already counts as a death alone.)
* An exception raised inside ``run_experiment`` (a bug or a bad combination the validation did
  not catch) is deterministic: the point is recorded as failed with the exception, not retried.
* A point file counts as finished only if its metadata has the point schema, its scenario
  hashes to its name and it holds its rows (every iteration for "ok", at least one for
  "diverged"); anything else is run again.
* Before anything runs: the output directory is checked (not a file, not under a file,
  writable, no files a sweep does not write, unless ``overwrite``), the sweep's size against
  :func:`pinilc.sim.budget.max_sweep_points` (before the grid is expanded) and each grid
  combination's memory and run time against :func:`pinilc.sim.budget.check` (``workers`` of
  them at once).
* The local pool's workers die with the driver: on Linux each sets ``PR_SET_PDEATHSIG``
  (SIGKILL when its parent dies) and every worker watches the driver's process (a pidfd, else
  polling) from a thread and exits when it is gone, so a driver killed by SIGKILL or SIGTERM
  leaves no worker, forkserver or resource tracker behind. Workers ignore SIGINT: Ctrl-C
  reaches the driver, which stops the pool (the command line prints a message, no traceback).
  A SIGINT or SIGTERM that arrives while a worker is being launched takes effect once the
  launch is done, so that the pool it stops holds every worker.
* ``experiment``: the function each worker runs on a point's scenario (default
  :func:`pinilc.sim.simulate.run_experiment`), e.g. to wrap or replace it; it must be
  picklable (a module-level function or an instance of a module-level class).
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import sys
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np

from pinilc.errors import InvalidParameterError, OptionalDependencyError, OutputError
from pinilc.experiments.sweep.plan import (
    SweepPoint,
    _check_budget,
    _check_seeds,
    _check_values,
    plan_sweep,
)
from pinilc.experiments.sweep.store import (
    STATUSES,
    SWEEP_SCHEMA,
    SweepResult,
    _atomic_parquet,
    _check_sweep_dir,
    _combine,
    _finished_status,
    _point_path,
    _point_table,
    _pyarrow,
)
from pinilc.experiments.sweep.worker import _failed_payload, _run_point, _worker_init
from pinilc.files import atomic_write, check_output_dir, output_lock, remove_stale
from pinilc.sim.scenario import Scenario, load_scenario

#: Local pool: futures in flight per worker (bounds the points re-run after a worker death).
IN_FLIGHT_PER_WORKER = 2


def _distributed():
    try:
        import distributed
    except ImportError as e:  # pragma: no cover - installed with the sweep extra
        raise OptionalDependencyError("distributed", "sweep",
                                      "running a sweep on a Dask cluster") from e
    return distributed



# --------------------------------------------------------------------------- running
def run_sweep(base: Scenario, grid: dict[str, list], seeds: int | list[int], out: Path,
              workers: int = 1, scheduler=None, quiet: bool = False,
              retries: int = 1, *, experiment=None, overwrite: bool = False,
              allow_long: bool = False, on_start=None) -> SweepResult:
    """Run every combination of ``grid`` values and ``seeds``; resumable (module docstring).

    Parameters
    ----------
    base : Scenario
        The scenario every point starts from (a path or shipped name is loaded).
    grid : dict
        ``{scenario key: [values]}``, e.g. from :func:`parse_grid_arg`; ``{}`` sweeps seeds only.
    seeds : int or list of int
        ``n`` runs seeds 0..n-1 at every grid point; a list gives them. Each point sets the
        scenario's ``seed`` (the disturbance draws of eq. (6)).
    out : pathlib.Path
        The sweep directory (created); see :mod:`pinilc.experiments.sweep.store` for its files.
    workers : int
        Processes of the local pool (ignored with ``scheduler``).
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``"tcp://127.0.0.1:8786"``) or a connected client; None runs
        on the local pool.
    quiet : bool
        No progress bar and no note of an engine build (both are also off when stderr is not
        a terminal).
    retries : int
        Extra attempts of a point whose worker process died (>= 0).
    experiment : callable, optional
        ``experiment(scenario) -> Experiment`` run on each point in the workers (default
        :func:`pinilc.sim.simulate.run_experiment`); picklable.
    overwrite : bool
        Also run into a directory holding files a sweep does not write (they are kept).
    allow_long : bool
        Lift the run-time limit of :func:`pinilc.sim.budget.check`.
    on_start : callable, optional
        Called with no argument once every check has passed, before the directory is touched
        and the first point runs (the command line marks there where its exit code 2,
        "refused before any work", stops applying).

    Returns
    -------
    SweepResult
        The combined table (also in ``out/results.parquet``) and the counts.

    Raises
    ------
    ScenarioError
        A bad grid key or value, or a point the scenario rejects -- before any point runs.
    InvalidParameterError
        Bad ``seeds``, ``workers``, ``retries`` or ``scheduler``, or an empty ``out``.
    ResourceLimitError
        A sweep larger than the point limit, or a grid combination whose memory (times the
        workers) or run time exceeds the limits -- before any point runs.
    OutputError
        ``out`` is a file, under a file, not writable or holds other files (module
        docstring), the disk fills up, or another process runs a sweep into it (an
        ``fcntl.flock`` on the directory, :func:`pinilc.files.output_lock`).
    """
    out = check_output_dir(out, name="out")
    with output_lock(out, name="out"):  # one sweep per directory at a time
        return _run_sweep(base, grid, seeds, out, workers, scheduler, quiet, retries,
                          experiment=experiment, overwrite=overwrite, allow_long=allow_long,
                          on_start=on_start)


def _run_sweep(base, grid, seeds, out: Path, workers, scheduler, quiet, retries, *, experiment,
               overwrite, allow_long, on_start=None) -> SweepResult:
    t0 = time.perf_counter()
    _pyarrow()
    base = load_scenario(base)
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InvalidParameterError("workers", workers, "an integer >= 1")
    if isinstance(retries, bool) or not isinstance(retries, (int, np.integer)) or retries < 0:
        raise InvalidParameterError("retries", retries, "an integer >= 0")
    if scheduler is not None and not isinstance(scheduler, str) \
            and not isinstance(scheduler, _distributed().Client):
        raise InvalidParameterError("scheduler", scheduler, "None (local pool), a Dask "
                                    "scheduler address such as 'tcp://127.0.0.1:8786', or a "
                                    "distributed.Client")
    if experiment is not None and not callable(experiment):
        raise InvalidParameterError("experiment", experiment, "None or a picklable callable "
                                    "experiment(scenario) -> Experiment")
    points = plan_sweep(base, grid, seeds)
    keys = list(grid)
    grid_values = {k: _check_values(k, grid[k], f"grid {k}") for k in keys}
    _check_budget(points, int(workers) if scheduler is None else 1, allow_long)
    _check_motions(points)
    _check_sweep_dir(out, overwrite)
    if on_start is not None:
        on_start()
    created = [d for d in (out, out / "points") if not d.exists()]
    try:
        (out / "points").mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(out, f"cannot be created: {e.strerror or e}") from e
    remove_stale(out)
    remove_stale(out / "points")
    # a directory holding sweep.json is a finished sweep: drop the previous run's until done
    for name in ("sweep.json", "results.parquet"):
        (out / name).unlink(missing_ok=True)

    counts = {s: 0 for s in STATUSES}
    todo = []
    for p in points:
        done = _finished_status(_point_path(out, p.point_id), p)
        if done is None:
            todo.append(p)
        else:
            counts[done] += 1

    from tqdm import tqdm

    show = not quiet and sys.stderr is not None and sys.stderr.isatty()
    if show and experiment is None:  # the workers announce an engine build on stderr
        from pinilc.sim.engines.build import print_note
        from pinilc.sim.simulate import run_experiment

        experiment = functools.partial(run_experiment, on_build=print_note)
    bar = tqdm(total=len(points), initial=len(points) - len(todo), unit="point",
               desc="sweep", disable=not show, file=sys.stderr)

    def deliver(point: SweepPoint, payload: dict, attempts: int) -> None:
        _atomic_parquet(_point_table(point, payload, attempts), _point_path(out, point.point_id))
        counts[payload["status"]] += 1
        bar.update(1)
        if counts["diverged"] or counts["failed"]:
            bar.set_postfix(diverged=counts["diverged"], failed=counts["failed"], refresh=False)

    try:
        if todo:
            if scheduler is None:
                _run_local(todo, int(workers), int(retries), experiment, deliver)
            else:
                _run_dask(todo, scheduler, int(retries), experiment, deliver)
    except BaseException:
        if sum(counts.values()) == 0:  # nothing finished: leave no empty directory behind
            for d in reversed(created):
                with contextlib.suppress(OSError):
                    d.rmdir()
        raise
    finally:
        bar.close()

    table = _combine(out, points, keys)
    _atomic_parquet(table, out / "results.parquet")
    wall = time.perf_counter() - t0
    info = {"schema": SWEEP_SCHEMA, "base": base.to_dict(), "grid": grid_values,
            "seeds": _check_seeds(seeds), "points": len(points), "rows": table.num_rows,
            "ran": len(todo), "resumed": len(points) - len(todo), "counts": counts,
            "workers": int(workers) if scheduler is None else None,
            "scheduler": None if scheduler is None else _scheduler_text(scheduler),
            "retries": int(retries), "wall_time": wall}
    atomic_write(out / "sweep.json", json.dumps(info, indent=1) + "\n")
    return SweepResult(out=out, table=table, counts=dict(counts), grid=info["grid"],
                       seeds=info["seeds"], points=len(points), ran=len(todo), wall_time=wall)


#: the scenario keys a desired motion depends on (beside the robot's limits)
_MOTION_KEYS = ("trajectory_form", "duration", "robot", "coordinate", "trajectory_center",
                "trajectory_amplitude", "trajectory_frequency", "trajectory_phase")


def _check_motions(points: list[SweepPoint]) -> None:
    """Build, before any point runs, each distinct desired motion of the points that is read
    from a file or is a sine (``paper`` needs no check, ``exciting`` is built inside the
    limits): what the run would refuse once started is refused here.

    Raises
    ------
    InvalidParameterError
        From :func:`pinilc.sim.trajectories.motion.trajectory_of`: the file cannot be read, covers
        less than ``duration``, or the motion leaves a joint's limits.
    """
    seen = set()
    for p in points:
        sc = p.scenario
        if sc.trajectory_form in ("paper", "exciting"):
            continue
        key = repr(tuple(getattr(sc, k) for k in _MOTION_KEYS))
        if key in seen:
            continue
        seen.add(key)
        from pinilc.sim.plants.build import build_plant
        from pinilc.sim.trajectories.motion import trajectory_of

        trajectory_of(sc, build_plant(sc, nominal=True))


def _scheduler_text(scheduler) -> str:
    if isinstance(scheduler, str):
        return scheduler
    return str(getattr(getattr(scheduler, "scheduler", None), "address", scheduler))


def _task_args(point: SweepPoint, experiment) -> tuple:
    return (experiment, point.scenario.to_dict(), point.point_id)



def _terminate(executor) -> None:
    """Stop a process pool now (its workers are terminated, queued work cancelled)."""
    procs = list((getattr(executor, "_processes", None) or {}).values())
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    executor.shutdown(wait=False, cancel_futures=True)


@contextlib.contextmanager
def _signals_held():
    """SIGINT and SIGTERM that arrive inside the block take effect when it ends.

    Around a pool's ``submit``: a submit may launch a worker, and a launch interrupted half-way
    leaves a worker the pool does not know (a forkserver child, forked after this process
    stopped waiting for it), which :func:`_terminate` cannot stop and which fails noisily once
    this process has exited. Held back until the launch is done, the signal finds every worker
    in the pool. Only in the main thread (elsewhere Python delivers no signal anyway).
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    signums = [s for s in (signal.SIGINT, getattr(signal, "SIGTERM", None)) if s is not None]
    previous = {s: signal.signal(s, lambda signum, frame: got.append(signum)) for s in signums}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if got:
            signal.raise_signal(got[0])  # now, to the handler in place before the block


def _submit(executor, fn, *args):
    """``executor.submit(fn, *args)`` with SIGINT and SIGTERM held back while it may launch a
    worker (:func:`_signals_held`)."""
    with _signals_held():
        return executor.submit(fn, *args)


def _mp_context():
    """The multiprocessing context of the local pool.

    ``forkserver`` where available: workers are forked from a clean, thread-free server process
    with :mod:`pinilc.sim.simulate` preloaded, so they start fast and do not inherit the driver's
    threads (a Dask client, a progress bar). Like ``spawn`` it re-imports the main script in each
    worker (guard scripts with ``if __name__ == "__main__":``); when the main script cannot be
    re-imported (code read from stdin) the pool falls back to ``fork``. Elsewhere the platform
    default.
    """
    import multiprocessing as mp

    methods = mp.get_all_start_methods()
    main_file = getattr(sys.modules.get("__main__"), "__file__", None)
    if main_file is not None and not os.path.exists(main_file) and "fork" in methods:
        return mp.get_context("fork")
    if "forkserver" in methods:
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["pinilc.sim.simulate"])
        return ctx
    return None  # pragma: no cover - Windows


def _run_local(todo: list[SweepPoint], workers: int, retries: int, experiment,
               deliver) -> None:
    """Run points on a ProcessPoolExecutor; exact blame for worker deaths (module docstring)."""
    queue = deque(todo)
    attempts = {p.point_id: 0 for p in todo}
    crashes = {p.point_id: 0 for p in todo}
    ctx = _mp_context()
    while queue:
        suspects = _pool_phase(queue, workers, attempts, experiment, deliver, ctx)
        if len(suspects) == 1:  # the only point in flight: it killed its worker
            crashes[suspects[0].point_id] += 1
        isolated = None
        try:
            for p in suspects:
                while True:
                    if crashes[p.point_id] > retries:
                        deliver(p, _failed_payload(p, _death_reason(crashes[p.point_id])),
                                attempts[p.point_id])
                        break
                    if isolated is None:
                        isolated = _pool(1, ctx)
                    attempts[p.point_id] += 1
                    fut = _submit(isolated, _run_point, *_task_args(p, experiment))
                    try:
                        payload = fut.result()
                    except BrokenProcessPool:
                        isolated.shutdown(wait=True)
                        isolated = None
                        crashes[p.point_id] += 1
                        continue
                    deliver(p, payload, attempts[p.point_id])
                    break
        except BaseException:
            if isolated is not None:
                _terminate(isolated)
            raise
        if isolated is not None:
            isolated.shutdown(wait=True)


def _death_reason(n: int) -> str:
    return (f"the worker process died {n} time(s) while running this point (exit without a "
            "Python exception: a crash, os._exit or the OOM killer); rerun the sweep to retry")


def _pool(workers: int, ctx) -> ProcessPoolExecutor:
    """A local pool whose workers die with this process (:func:`_worker_init`)."""
    return ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init,
                               initargs=(os.getpid(),))


def _pool_phase(queue: deque, workers: int, attempts: dict, experiment, deliver,
                ctx) -> list[SweepPoint]:
    """Run queued points until the queue is empty or the pool breaks; return the points in
    flight when it broke (their outcome unknown)."""
    ex = _pool(workers, ctx)
    in_flight: dict = {}
    suspects: list[SweepPoint] = []
    broken = False
    limit = IN_FLIGHT_PER_WORKER * workers
    try:
        while queue or in_flight:
            while not broken and queue and len(in_flight) < limit:
                p = queue.popleft()
                attempts[p.point_id] += 1
                try:
                    fut = _submit(ex, _run_point, *_task_args(p, experiment))
                except BrokenProcessPool:
                    attempts[p.point_id] -= 1
                    queue.appendleft(p)
                    broken = True
                    break
                in_flight[fut] = p
            if not in_flight:
                break
            done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
            for fut in done:
                p = in_flight.pop(fut)
                try:
                    payload = fut.result()
                except BrokenProcessPool:
                    suspects.append(p)
                    broken = True
                    continue
                except Exception as e:  # noqa: BLE001 - e.g. a result that cannot be pickled
                    payload = _failed_payload(p, f"{type(e).__name__}: {e}")
                deliver(p, payload, attempts[p.point_id])
    except BaseException:
        _terminate(ex)
        raise
    ex.shutdown(wait=True)
    return suspects


def _run_dask(todo: list[SweepPoint], scheduler, retries: int, experiment, deliver) -> None:
    """Run points on a Dask distributed cluster (a scheduler address or a Client).

    Shared phase: every point is submitted at once. A future lost there (``KilledWorker`` after
    the scheduler's own ``allowed-failures`` reschedules, a cancelled or lost future) is not
    blamed on its point -- tasks queued on a dying worker are lost with it -- but re-run alone
    after the shared phase, one point in flight at a time; a point lost ``retries + 1`` times
    while alone is recorded as failed with the last error.
    """
    distributed = _distributed()
    own = not isinstance(scheduler, distributed.Client)
    if own:
        if not isinstance(scheduler, str) or not scheduler:
            raise InvalidParameterError("scheduler", scheduler, "a Dask scheduler address such "
                                        "as 'tcp://127.0.0.1:8786' or a distributed.Client")
        try:
            client = distributed.Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as e:
            raise InvalidParameterError("scheduler", scheduler, "the address of a running Dask "
                                        f"scheduler (connecting failed: {e})") from e
    else:
        client = scheduler
    token = os.urandom(4).hex()
    attempts = {p.point_id: 0 for p in todo}
    live: dict = {}

    def submit(p: SweepPoint):
        attempts[p.point_id] += 1
        fut = client.submit(_run_point, *_task_args(p, experiment), pure=False,
                            key=f"pinilc-point-{p.point_id}-{attempts[p.point_id]}-{token}")
        live[fut.key] = fut
        return fut

    def outcome(fut):
        """(payload, None) or (None, the exception of a lost future)."""
        live.pop(fut.key, None)
        try:
            if fut.status == "finished":
                return fut.result(), None
            return None, fut.exception()
        except Exception as e:  # noqa: BLE001 - cancelled / lost between finishing and fetching
            return None, e
        finally:
            fut.release()

    try:
        by_key = {}
        for p in todo:
            by_key[submit(p).key] = p
        suspects = []
        for fut in distributed.as_completed(list(live.values())):
            p = by_key.pop(fut.key)
            payload, _ = outcome(fut)
            if payload is not None:
                deliver(p, payload, attempts[p.point_id])
            else:
                suspects.append(p)
        for p in suspects:
            for _ in range(retries + 1):
                payload, lost = outcome(distributed.wait(submit(p)).done.pop())
                if payload is not None:
                    deliver(p, payload, attempts[p.point_id])
                    break
            else:
                deliver(p, _failed_payload(
                    p, f"lost on the Dask cluster {retries + 1} time(s) while running alone "
                    f"(last: {type(lost).__name__}: {lost}); rerun the sweep to retry"),
                    attempts[p.point_id])
    except BaseException:
        try:
            client.cancel(list(live.values()))
        except Exception:  # noqa: BLE001 - best effort on the way out
            pass
        raise
    finally:
        if own:
            client.close()



__all__ = ["IN_FLIGHT_PER_WORKER", "run_sweep"]
