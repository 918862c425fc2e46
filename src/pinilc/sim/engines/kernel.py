"""Template of an engine module: the trial driver, and a block for where the dynamics come from.

:mod:`pinilc.sim.engines.codegen` replaces the block between the ``# >>> dynamics`` and
``# <<< dynamics`` markers with the engine's ``dynamics(W, nom, par, npar, needs)`` -- the
SymPy-generated M(q) and bias evaluated inside the loop (``compiled``), or a call back into
Pinocchio (``pinocchio``) -- and caches the module under a key of its text and of every source
it compiles. The driver below is the same for both engines: everything a step does is in
:mod:`pinilc.sim.step`. Importing this file directly gives only the placeholder, which fails.
"""

from __future__ import annotations

import math  # noqa: F401  (the generated block's functions)

from numba import njit, objmode  # noqa: F401  (objmode: the Pinocchio block)

from pinilc.control.base import (  # noqa: F401  (the generated block)
    NEED_BIAS,
    NEED_CORIOLIS_VD,
    NEED_MASS,
    NEED_PSI,
    NEED_REGRESSOR,
)
from pinilc.jit import jit  # noqa: F401  (the generated block's decorator)
from pinilc.sim import step

#: the driver is compiled once per machine and loaded from numba's cache after
cached = njit(cache=True, nogil=True, error_model="numpy")

# >>> dynamics
ENGINE = None


def dynamics(W, nom, par, npar, needs):
    """Placeholder: codegen writes the engine's dynamics here."""
    raise NotImplementedError("kernel.py is a template: use pinilc.sim.engines.codegen")
# <<< dynamics


@cached
def run_trial(S, P, W, nom, mem_prev, mem, state, table, rec, theta, par, npar, dm,
              records_theta):
    """One trial of ``S.n_steps`` steps (see :mod:`pinilc.sim.step`).

    Returns
    -------
    (status, steps, k_out, k_fail, joint)
        The step status, the steps done, the samples stored, the step where the trial
        stopped (-1) and the joint (0-based) that left the bounds (-1).
    """
    step.start(S, W, table)
    status = step.OK
    k_done = 0
    k_out = 0
    k_fail = -1
    bad = -1
    countdown = 1
    for k in range(S.n_steps):
        sin_t = step.begin(S, W, table, k)
        dynamics(W, nom, par, npar, S.needs)
        status = step.advance(S, P, W, k, dm * sin_t, mem_prev, mem, state, nom, table)
        if status != step.OK:
            k_fail = k
            break
        countdown -= 1
        if countdown == 0:  # k % stride == 0 without an integer division per step
            countdown = S.stride
            step.record(S, W, rec, theta, mem, k_out, k * S.h, records_theta)
            k_out += 1
        status, bad = step.update(S, W)
        k_done = k + 1
        if status != step.OK:
            k_fail = k
            break
    step.finish(S, W, status, k_done)
    return status, k_done, k_out, k_fail, bad
