"""Parameter sweeps: every combination of a grid of scenario keys and seeds, resumable.

The paper concludes (§III.C, §IV) that the screw's friction coefficient, thread angle, pitch and
radius shape the tracking error: a claim about a parameter space. :func:`run_sweep` runs
:func:`pinilc.sim.simulate.run_experiment` at every point of a grid (any scenario key can be swept)
and every seed, on a local process pool or on a Dask distributed cluster, and gathers one tidy
table of the per-iteration metrics.

The package in the order the data flows:

* :mod:`~pinilc.experiments.sweep.plan` -- ``--grid`` arguments, seeds, :func:`plan_sweep`
  (every point's scenario built and checked before anything runs), :func:`point_id`;
* :mod:`~pinilc.experiments.sweep.run` -- :func:`run_sweep`: resume, the local process pool
  or Dask, retries of points whose worker died (its docstring lists the guarantees);
* :mod:`~pinilc.experiments.sweep.worker` -- what runs in a worker process;
* :mod:`~pinilc.experiments.sweep.store` -- the sweep directory (point files,
  ``results.parquet``, ``sweep.json``; its docstring gives the table's columns) and
  :class:`SweepResult`;
* :mod:`~pinilc.experiments.sweep.plots` -- :func:`plot_sweep`.

Every public name is importable from here.
"""

from pinilc.experiments.sweep.plan import (
    RANGE_DIGITS,
    SweepPoint,
    parse_grid_arg,
    plan_sweep,
    point_id,
)
from pinilc.experiments.sweep.plots import plot_sweep
from pinilc.experiments.sweep.run import (
    IN_FLIGHT_PER_WORKER,
    _run_local,  # noqa: F401 - still settable here, but run_sweep reads run._run_local
    run_sweep,
)
from pinilc.experiments.sweep.store import (
    METRIC_COLUMNS,
    POINT_SCHEMA,
    STATUSES,
    SWEEP_SCHEMA,
    SweepResult,
    metric_columns,
)
from pinilc.experiments.sweep.worker import DRIVER_GONE_EXIT

__all__ = [
    "DRIVER_GONE_EXIT", "IN_FLIGHT_PER_WORKER", "METRIC_COLUMNS", "POINT_SCHEMA", "RANGE_DIGITS",
    "STATUSES", "SWEEP_SCHEMA", "SweepPoint", "SweepResult", "metric_columns", "parse_grid_arg",
    "plan_sweep", "plot_sweep", "point_id", "run_sweep",
]
