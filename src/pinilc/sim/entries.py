"""Calling the engines' compiled entry points from Python at servo rate.

numba unboxes a record argument (a NumPy ``void`` scalar) slowly: about 24 us per record per
call, measured, against 0.6 us for an array. The run-time controller and the built-in plant
call an entry point once per control period, so they pass each record as its one-element
structured array (:attr:`pinilc.records.Record.buffer`) to a thin compiled wrapper that takes
element 0 (a view, by reference) and calls the engine's function itself. The wrappers are
built once per process and engine; the engine's functions keep their own cached machine code.
"""

from __future__ import annotations

import functools
import math

from numba import njit


@njit(nogil=True)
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


@functools.lru_cache(maxsize=8)
def array_entries(module):
    """The wrappers of ``module``'s (an engine's) ``control_sample``, ``servo_start``,
    ``plant_start``, ``plant_advance`` and ``plant_finish`` taking the records as arrays."""
    cs, ss = module.control_sample, module.servo_start
    ps, pa, pf = module.plant_start, module.plant_advance, module.plant_finish

    @njit(nogil=True)
    def control_sample(Sa, Pa, Xa, na, mem_prev, mem, state, table, npar, k, q, v):
        """The sample's status, and whether its command X.u_hold is finite."""
        code = cs(Sa[0], Pa[0], Xa[0], na[0], mem_prev, mem, state, table, npar, k, q, v)
        u = Xa[0].u_hold
        finite = True
        for j in range(u.shape[0]):
            if not math.isfinite(u[j]):
                finite = False
        return code, finite

    @njit(nogil=True)
    def servo_start(Sa, Xa):
        ss(Sa[0], Xa[0])

    @njit(nogil=True)
    def plant_start(Sa, Wa, table):
        ps(Sa[0], Wa[0], table)

    @njit(nogil=True)
    def plant_advance(Sa, Wa, na, table, par, k0, steps, dm, rec, theta, mem, k_out,
                      records_theta):
        return pa(Sa[0], Wa[0], na[0], table, par, k0, steps, dm, rec, theta, mem, k_out,
                  records_theta)

    @njit(nogil=True)
    def plant_finish(Sa, Wa, status, k_done):
        pf(Sa[0], Wa[0], status, k_done)

    return dict(measurement=measurement, control_sample=control_sample, servo_start=servo_start,
                plant_start=plant_start, plant_advance=plant_advance,
                plant_finish=plant_finish)


__all__ = ["array_entries", "measurement"]
