"""The records the compiled kernels work in: a trial's settings and its work arrays.

Both are NumPy records (:class:`pinilc.records.Record`) with named fields: numba passes a record
by pointer and its nested arrays carry no reference counts, so array accesses in the hot loop
count no references (a tuple of arrays costs an increment and a decrement per access: 11 us per
step instead of 0.4 us, measured). The solvers' systems are nested records of their own
(:func:`pinilc.sim.kernel.inclusion.system_dtype`), passed to the solvers by pointer.

One settings dtype serves the plant's step (:mod:`pinilc.sim.kernel.step`) and the sampled
controller (:mod:`pinilc.sim.kernel.servo`); one work dtype serves the plant's state *and* the
controller's own record: in the sampled regime the controller works in a record of its own (measured
state, errors, its law's numbers, its queue), so it never writes the plant's state, and a run-time
controller outside the simulator (:class:`pinilc.sim.runtime.controller.ServoController`) owns one
exactly like it.
"""

from __future__ import annotations

import numpy as np

from pinilc.records import Fields, Record, width
from pinilc.sim.kernel.inclusion import system_dtype

#: the largest ``control_delay`` [samples] (the command queue's length - 1)
MAX_DELAY = 8
SLOTS = MAX_DELAY + 1

#: slots of the work record's ``out`` array
OUT_FORCE, OUT_LAM, OUT_FAIL, OUT_Q_BAD, OUT_V_BAD, OUT_K_CTRL, OUT_GAMMA, OUT_FROM_SAMPLE = \
    range(8)


def settings_dtype(n: int) -> np.dtype:
    """The settings of one trial (the plant's step, or the controller's sample); per-joint
    fields :func:`pinilc.records.width` wide (one layout for every arm of up to WIDTH joints)."""
    w = width(n)
    f = Fields()
    for name, kind in (
        ("n", "i8"),             # joints
        ("n_steps", "i8"),       # steps of a trial
        ("stride", "i8"),        # store every stride-th step
        ("h", "f8"),             # integration step [s]
        ("implicit", "?"),       # scheme
        ("use_tanh", "?"),       # sign law
        ("eps", "f8"),           # boundary layer of tanh
        ("switching", "?"),      # the law has sign terms
        ("symmetric", "?"),      # the law's K is symmetric
        ("transmission", "?"),   # the screw-driven joint has a screw (Lambda by direction)
        ("tj", "i8"),            # the screw-driven joint (0-based), -1 for none
        ("scale", "f8"),         # y_tj = scale * x_tj (plant)
        ("nscale", "f8"),        # the same for the controller's nominal model
        ("lam_up", "f8"), ("lam_down", "f8"),    # Lambda_u, Lambda_d
        ("nlam_up", "f8"), ("nlam_down", "f8"),  # the nominal model's: what the law is told
        ("gain_up", "f8"), ("gain_down", "f8"),  # F / (u + d) = 1 / (r Lambda) (1: no screw)
        ("rotor", "f8"),         # J_y [command units s^2 / coordinate unit]
    ):
        f.add(name, kind)
    f.add("limits", "f8", (n,), (w,))  # torque limits, 0 = none
    for name, kind in (
        ("limited", "?"),        # any limit set
        ("hold", "i8"),          # samples of the zero-order hold (0: continuous control)
        ("q_limit", "f8"), ("v_limit", "f8"),    # divergence bounds
        ("sign_tol", "f8"), ("tanh_tol", "f8"), ("tanh_iter", "i8"),  # solver settings
        ("needs", "i8"),         # the law's nominal-model needs (pinilc.control.base.NEED_*)
        # the sampled controller (pinilc.sim.kernel.servo)
        ("servo_implicit", "?"),   # servo_law = "implicit"
        ("delay", "i8"),           # control_delay [samples]
    ):
        f.add(name, kind)
    f.add("quant", "f8", (n,), (w,))  # encoder step per joint [coordinate units], 0 = ideal
    for name, kind in (
        ("hc", "f8"),              # the control period T = hold h [s]
        ("observer", "f8"),        # disturbance_observer gain g in [0, 1] (0: none)
        ("obs_order", "i8"),       # observer_order: 0 held, 1 extrapolated linearly
        ("ff_col", "i8"),          # the learned feedforward's first memory column, -1: off
    ):
        f.add(name, kind)
    return f.dtype()


def work_dtype(n: int) -> np.dtype:
    """The arrays one trial (or one controller) works in, as one record of fixed-size fields
    (per-joint fields :func:`pinilc.records.width` wide, n of them in use)."""
    w = width(n)
    f = Fields()
    for name in (
        "q", "v", "qx", "vx", "qxn", "vxn", "vdxn", "adxn",   # state; nut coordinates
        "e", "ed", "bx", "tau0", "s", "u", "w", "sigma", "w_prev", "bvec", "taux",
        "r", "a", "vnew", "qnew", "u_hold", "w_hold", "sig_hold", "fail_beta", "fail_s",
            "cmdx"):
        f.add(name, "f8", (n,), (w,))
    for name in ("Mx", "K", "My", "fail_A"):
        f.add(name, "f8", (n, n), (w, w))
    # the solvers' systems (pinilc.sim.kernel.inclusion.system_dtype): the implicit step's, the
    # reduced one of a stuck nut, and M x = r of the free acceleration (and of the stick)
    for name in ("sys", "red", "dec"):
        f.add(name, system_dtype(w))
    f.add("d", "f8", (3 * n,), (3 * w,))    # desired (q, q', q'') now: d[j], d[n + j], ...
    f.add("dn", "f8", (3 * n,), (3 * w,))   # and at the next step
    f.add("flags", "i8", (2,))              # flags[0]: a sign pattern is held
    f.add("metrics", "f8", (4, n), (4, w))  # max|e|, max|e'|, sum e^2, sum e'^2
    f.add("out", "f8", (8,))                # see OUT_*
    f.add("fail_n", "i8")                   # size of a NO_PATTERN system
    f.add("cb", "i8")                       # the Pinocchio engine's callback id
    f.add("ls", "f8", (64 + 4 * w * w + 32 * w,))  # the law's scratch
    # the sampled controller's fields (pinilc.sim.kernel.servo): the command queue, the measured
    # and predicted states, the observer
    for name in ("sv_u", "sv_w", "sv_sig"):
        f.add(name, "f8", (SLOTS, n), (SLOTS, w))
    for name in ("sv_qm", "sv_vm", "sv_qp", "sv_vp", "sv_b", "sv_dh", "sv_ds", "sv_vm1", "sv_b1",
                 "sv_est1"):
        f.add(name, "f8", (n,), (w,))
    f.add("sv_My1", "f8", (n, n), (w, w))
    f.add("sv_hist", "i8", (3,))
    return f.dtype()


def make_work(n: int) -> Record:
    """The work record of an n-joint plant or controller (see :func:`work_dtype`)."""
    return Record(work_dtype(n))


def make_settings(**values) -> Record:
    """The settings record (see :func:`settings_dtype`); every field must be given."""
    dt = settings_dtype(int(values["n"]))
    missing = set(dt.names) - set(values)
    if missing:
        raise TypeError(f"make_settings: missing {sorted(missing)}")
    extra = set(values) - set(dt.names)
    if extra:
        raise TypeError(f"make_settings: unknown {sorted(extra)}")
    return Record(dt, **values)


def record_columns(n: int) -> int:
    """Columns of the record array: t, then q, v, qd, vd, e, e', u, w, sigma (n each), then
    the motor torque, the nut force and Lambda."""
    return 1 + 9 * n + 3


__all__ = ["MAX_DELAY", "OUT_FAIL", "OUT_FORCE", "OUT_FROM_SAMPLE", "OUT_GAMMA", "OUT_K_CTRL",
           "OUT_LAM", "OUT_Q_BAD", "OUT_V_BAD", "Record", "SLOTS", "make_settings", "make_work",
           "record_columns", "settings_dtype", "work_dtype"]
