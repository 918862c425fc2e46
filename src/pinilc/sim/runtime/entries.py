"""Calling the engines' compiled entry points from Python at servo rate.

numba unboxes a record argument (a NumPy ``void`` scalar) slowly: about 24 us per record per
call, measured, against 0.6 us for an array. The run-time controller and the built-in plant
call an entry point once per control period, so they pass each record as its one-element
structured array (:attr:`pinilc.records.Record.buffer`) to a thin compiled wrapper that takes
element 0 (a view, by reference) and calls the engine's function itself. The wrappers are the
engine module's ``*_array`` functions (:mod:`pinilc.sim.engines.kernel`), cached on disk with
it: a new process loads them (compiling them in every process would cost 9 s before a
``ServoController``'s first step, measured).
"""

from __future__ import annotations

import math

from numba import njit


@njit(nogil=True, cache=True)
def measurement(q, v, lower, upper, q_out, v_out):
    """Copy a measurement (q, q') into the controller's arrays if it is finite and inside the
    limits: 0, else 1 (q not finite), 2 (q' not finite) or 3 + j (joint j outside)."""
    n = q_out.shape[0]
    for j in range(n):
        if not math.isfinite(q[j]):
            return 1
        if not math.isfinite(v[j]):
            return 2
    for j in range(n):
        if q[j] < lower[j] or q[j] > upper[j]:
            return 3 + j
    for j in range(n):
        q_out[j] = q[j]
        v_out[j] = v[j]
    return 0


def array_entries(module):
    """The entry points of ``module`` (an engine) that take the records as one-element arrays,
    by the names the callers use: ``control_sample``, ``servo_start``, ``plant_start``,
    ``plant_advance``, ``plant_finish`` (the engine's ``*_array`` functions, cached with it),
    and :func:`measurement`."""
    return dict(measurement=measurement, control_sample=module.control_sample_array,
                servo_start=module.servo_start_array, plant_start=module.plant_start_array,
                plant_advance=module.plant_advance_array,
                plant_finish=module.plant_finish_array)


__all__ = ["array_entries", "measurement"]
