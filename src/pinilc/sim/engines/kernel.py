"""The trial driver, written out whole as each engine's module: only where ``dynamics`` comes
from differs.

:mod:`pinilc.sim.engines.codegen` writes this file's text with the line marked
``# engine: dynamics`` replaced by the engine's import of ``dynamics(W, nom, par, npar, needs)``
(the plant's record), ``nominal_dynamics(X, nom, npar, needs)`` (the sampled controller's: the
nominal model's terms alone, the function ``dynamics`` ends with) and its name ``ENGINE``, the
only engine-specific line: the SymPy-generated M(q) and bias
evaluated inside the loop
(``compiled``, a generated module of its own), or the call back into Pinocchio (``pinocchio``,
:func:`pinilc.sim.engines.pinocchio.dynamics`). It caches the module under a key of its text and
of every source it compiles. The driver is the same for both engines: everything a step does is
in :mod:`pinilc.sim.kernel.step`. As it stands this file is the Pinocchio engine's text (its line
imports Pinocchio's ``dynamics``), valid Python with no placeholder. An engine's variant for one law
also has its import of ``servo`` and ``step`` redirected to the variant's copies of them.
"""

from __future__ import annotations

import math

from numba import njit

from pinilc.sim.engines.pinocchio import ENGINE, dynamics, nominal_dynamics  # noqa: F401  # engine: dynamics
from pinilc.sim.kernel import servo, step

#: the driver is compiled once per machine and loaded from numba's cache after
cached = njit(cache=True, nogil=True, error_model="numpy")


@cached
def control_sample(S, P, X, nom, mem_prev, mem, state, table, npar, k, q, v):
    """The sampled controller at step k (a multiple of ``S.hold``), on its own record ``X``:
    measure (q, v), the nominal model's terms at the measured state (``nominal_dynamics``: no
    plant terms, the record holds none), the law's command into
    X.u_hold (:mod:`pinilc.sim.kernel.servo`). The simulator's sampled regime and the run-time
    controller (:class:`pinilc.sim.runtime.controller.ServoController`) both call this. Returns a
    status
    of :mod:`pinilc.status`."""
    servo.measure(S, X, k, table, q, v)
    if S.needs != 0:
        nominal_dynamics(X, nom, npar, S.needs)
    return servo.sample(S, P, X, k, table, mem_prev, mem, state, nom)


@cached
def plant_advance(S, W, nom, table, par, k0, steps, dm, rec, theta, mem, k_out, records_theta):
    """``steps`` steps of the plant from step ``k0`` under the held command W.u_hold (sampled
    control), the samples stored every ``S.stride``-th step from row ``k_out``.

    Returns
    -------
    (status, k_done, k_out, joint)
        The status, the steps done (from k0), the rows stored so far and the joint that left
        the bounds (-1).
    """
    bad = -1
    for i in range(steps):
        k = k0 + i
        sin_t = step.begin(S, W, table, k)
        dynamics(W, nom, par, par, 0)
        code = step.held(S, W, dm * sin_t)
        if code != step.OK:
            return code, i, k_out, bad
        if k % S.stride == 0:
            step.record(S, W, rec, theta, mem, k_out, k * S.h, records_theta)
            k_out += 1
        code, bad = step.update(S, W)
        if code != step.OK:
            return code, i + 1, k_out, bad
    return step.OK, steps, k_out, bad


# ------------------------------------------------------------------ called from Python
# The run-time controller and the built-in plant call the entries above once per control
# period. numba unboxes a record argument (a NumPy ``void`` scalar) in about 24 us, a
# one-element array in 0.6 us, so these take each record as its one-element structured array
# (pinilc.records.Record.buffer) and pass element 0 (a view, by reference) on. They are cached
# with the engine, so a new process loads them instead of compiling them (about 9 s).


@cached
def control_sample_array(Sa, Pa, Xa, na, mem_prev, mem, state, table, npar, k, q, v):
    """:func:`control_sample` on one-element arrays: its status, and whether the command
    X.u_hold is finite."""
    code = control_sample(Sa[0], Pa[0], Xa[0], na[0], mem_prev, mem, state, table, npar, k, q,
                          v)
    u = Xa[0].u_hold
    finite = True
    for j in range(u.shape[0]):
        if not math.isfinite(u[j]):
            finite = False
    return code, finite


@cached
def servo_start_array(Sa, Xa):
    """Reset the sampled controller's record for a trial (:func:`pinilc.sim.kernel.servo.start`)."""
    servo.start(Sa[0], Xa[0])


@cached
def plant_start_array(Sa, Wa, table):
    """Reset the plant's record for a trial (the initial state = the desired state at t = 0)."""
    step.start(Sa[0], Wa[0], table)


@cached
def plant_advance_array(Sa, Wa, na, table, par, k0, steps, dm, rec, theta, mem, k_out,
                        records_theta):
    """:func:`plant_advance` on one-element arrays."""
    return plant_advance(Sa[0], Wa[0], na[0], table, par, k0, steps, dm, rec, theta, mem, k_out,
                         records_theta)


@cached
def plant_finish_array(Sa, Wa, status, k_done):
    """The plant's metrics of a finished trial (:func:`pinilc.sim.kernel.step.finish`)."""
    step.finish(Sa[0], Wa[0], status, k_done)


@cached
def run_trial(S, Sc, P, W, X, nom, mem_prev, mem, state, table, rec, theta, par, npar, dm,
              records_theta):
    """One trial of ``S.n_steps`` steps under continuous control (see
    :mod:`pinilc.sim.kernel.step`).
    The sampled regime (``S.hold`` > 0) is :func:`run_sampled`, an entry of its own with the
    same arguments, so that a continuous run never compiles the sampled controller
    (``Sc`` and ``X`` are unused here).

    Returns
    -------
    (status, steps, k_out, k_fail, joint)
        The step status, the steps done, the samples stored, the step where the trial
        stopped (-1) and the joint (0-based) that left the bounds (-1).
    """
    step.start(S, W, table)
    status, k_done, k_out, k_fail, bad = step.OK, 0, 0, -1, -1
    countdown = 1
    for k in range(S.n_steps):
        sin_t = step.begin(S, W, table, k)
        dynamics(W, nom, par, npar, S.needs)
        status = step.advance(S, P, W, k, dm * sin_t, mem_prev, mem, state, nom)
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


@cached
def run_sampled(S, Sc, P, W, X, nom, mem_prev, mem, state, table, rec, theta, par, npar, dm,
                records_theta):
    """One trial of ``S.n_steps`` steps with the sampled controller (settings ``Sc``, record
    ``X``) every ``S.hold`` steps and the plant under its held command in between; the
    arguments and the result are :func:`run_trial`'s."""
    step.start(S, W, table)
    status, k_done, k_out, k_fail, bad = step.OK, 0, 0, -1, -1
    servo.start(Sc, X)
    for k in range(0, S.n_steps, S.hold):
        status = control_sample(Sc, P, X, nom, mem_prev, mem, state, table, npar, k, W.law.q,
                                W.law.v)
        if status != step.OK:
            step.sample_failed(W, X)
            k_fail = k
            break
        step.take_hold(S, W, X, k)
        steps = min(S.hold, S.n_steps - k)
        status, done, k_out, bad = plant_advance(S, W, nom, table, par, k, steps, dm, rec,
                                                 theta, mem, k_out, records_theta)
        k_done = k + done
        if status != step.OK:
            # the held step failed at k_done, or the update after step k_done - 1
            k_fail = k_done - 1 if bad >= 0 else k_done
            break
    step.finish(S, W, status, k_done)
    return status, k_done, k_out, k_fail, bad
