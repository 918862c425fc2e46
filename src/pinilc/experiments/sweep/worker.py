"""The worker side of a sweep: what runs in each worker process of the local pool or on Dask.

:func:`_worker_init` ties a local-pool worker (a sweep's or a study's) to its driver
(PDEATHSIG, a driver watch, SIGINT left to the driver, SIGTERM's default action);
:func:`_run_point` runs one point's experiment and returns a plain payload dict, never an
exception.
"""

from __future__ import annotations

import ctypes
import os
import select
import signal
import socket
import sys
import threading
import time

from pinilc.experiments.sweep.plan import SweepPoint
from pinilc.experiments.sweep.store import STATUSES
from pinilc.sim.results.experiment import METRIC_NAMES
from pinilc.sim.scenario import Scenario

#: Exit code of a local-pool worker that found its driver gone.
DRIVER_GONE_EXIT = 70


# --------------------------------------------------------------------------- the worker side
_PR_SET_PDEATHSIG = 1


def _worker_init(driver_pid: int) -> None:
    """Initializer of the local pool's workers: die with the driver, leave Ctrl-C to it, die
    at once on SIGTERM (the driver's ``terminate``).

    On Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` kills the worker when its parent dies (the
    driver, or the forkserver the worker was forked from); a daemon thread waits on a pidfd
    of the driver (polls it where pidfds are missing) and exits the process when the driver is
    gone -- the forkserver, and then the resource tracker, exit once no worker holds them.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver handles Ctrl-C
    # a worker forked from the driver (the fork fallback) has the command line's SIGTERM
    # handler: the driver's terminate() must end it at once
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL),
                                                    0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl in this libc
            pass
    threading.Thread(target=_watch_driver, args=(driver_pid,), name="pinilc-driver-watch",
                     daemon=True).start()


def _watch_driver(pid: int) -> None:
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        os._exit(DRIVER_GONE_EXIT)
    except (AttributeError, OSError):  # pragma: no cover - Python < 3.9, Linux < 5.3, not Linux
        fd = None
    if fd is not None:
        select.select([fd], [], [])  # readable once the driver has exited
        os._exit(DRIVER_GONE_EXIT)
    while True:  # pragma: no cover - fallback
        time.sleep(0.5)
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            os._exit(DRIVER_GONE_EXIT)
        except PermissionError:
            pass


def _run_point(experiment, scenario_dict: dict, pid: str) -> dict:
    """Run one point in a worker process; never raises (exceptions become status "failed").

    ``experiment`` is the function of the scenario that returns its Experiment (None:
    :func:`pinilc.sim.simulate.run_experiment`).
    """
    worker = f"{socket.gethostname()}:{os.getpid()}"
    t0 = time.perf_counter()
    try:
        if experiment is None:
            from pinilc.sim.simulate import run_experiment as experiment

        scenario = Scenario.from_dict(scenario_dict)
        exp = experiment(scenario)
        trials = [{"iteration": int(tr.iteration), "status": tr.status, "message": tr.message,
                   **{m: [float(x) for x in getattr(tr, m)] for m in METRIC_NAMES}}
                  for tr in exp.trials]
        status = exp.status if exp.status in STATUSES else "diverged"
        return {"point_id": pid, "status": status, "message": exp.message,
                "wall_time": float(exp.wall_time), "engine": exp.engine, "trials": trials,
                "worker": worker}
    except Exception as e:  # noqa: BLE001 - recorded as the point's failure reason
        return {"point_id": pid, "status": "failed", "message": f"{type(e).__name__}: {e}",
                "wall_time": time.perf_counter() - t0,
                "engine": scenario_dict.get("engine", ""), "trials": [], "worker": worker}


def _failed_payload(point: SweepPoint, reason: str) -> dict:
    return {"point_id": point.point_id, "status": "failed", "message": reason,
            "wall_time": None, "engine": point.scenario.engine, "trials": [], "worker": ""}



__all__ = ["DRIVER_GONE_EXIT"]
