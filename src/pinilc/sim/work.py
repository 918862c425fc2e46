"""The records the compiled kernels work in: a trial's settings and its work arrays.

Both are NumPy records (:class:`pinilc.records.Record`) with named fields: numba passes a record
by pointer and its nested arrays carry no reference counts, so array accesses in the hot loop
count no references (a tuple of arrays costs an increment and a decrement per access: 11 us per
step instead of 0.4 us, measured).

One settings dtype serves the plant's step (:mod:`pinilc.sim.step`) and the sampled controller
(:mod:`pinilc.sim.servo`); one work dtype serves the plant's state *and* the controller's own
record: in the sampled regime the controller works in a record of its own (measured state,
errors, its law's numbers, its queue), so it never writes the plant's state, and a run-time
controller outside the simulator (:class:`pinilc.sim.runtime.ServoController`) owns one exactly
like it.
"""

from __future__ import annotations

import numpy as np

from pinilc.records import Record

#: the largest ``control_delay`` [samples] (the command queue's length - 1)
MAX_DELAY = 8
SLOTS = MAX_DELAY + 1

#: slots of the work record's ``out`` array
OUT_FORCE, OUT_LAM, OUT_FAIL, OUT_Q_BAD, OUT_V_BAD, OUT_K_CTRL, OUT_GAMMA, OUT_FROM_SAMPLE = \
    range(8)


def settings_dtype(n: int) -> np.dtype:
    """The settings of one trial (the plant's step, or the controller's sample)."""
    return np.dtype([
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
        ("gain_up", "f8"), ("gain_down", "f8"),  # F / (u + d) = 1 / (r Lambda) (1: no screw)
        ("rotor", "f8"),         # J_y [command units s^2 / coordinate unit]
        ("limits", "f8", (n,)),  # torque limits, 0 = none
        ("limited", "?"),        # any limit set
        ("hold", "i8"),          # samples of the zero-order hold (0: continuous control)
        ("q_limit", "f8"), ("v_limit", "f8"),    # divergence bounds
        ("sign_tol", "f8"), ("tanh_tol", "f8"), ("tanh_iter", "i8"),  # solver settings
        ("needs", "i8"),         # the law's nominal-model needs (pinilc.control.base.NEED_*)
        # the sampled controller (pinilc.sim.servo)
        ("servo_implicit", "?"),   # servo_law = "implicit"
        ("delay", "i8"),           # control_delay [samples]
        ("quant", "f8", (n,)),     # encoder step per joint [coordinate units], 0 = ideal
        ("hc", "f8"),              # the control period T = hold h [s]
        ("observer", "f8"),        # disturbance_observer gain g in [0, 1] (0: none)
        ("obs_order", "i8"),       # observer_order: 0 held, 1 extrapolated linearly
    ])


def work_dtype(n: int) -> np.dtype:
    """The arrays one trial (or one controller) works in, as one record of fixed-size fields."""
    m2 = max(1, n - 1)
    vec = [(name, "f8", (n,)) for name in (
        "q", "v", "qx", "vx", "qxn", "vxn", "vdxn", "adxn",   # state; nut coordinates
        "e", "ed", "bx", "tau0", "s", "u", "w", "sigma", "w_prev", "beta", "bvec", "taux",
        "r", "a", "vnew", "qnew", "u_hold", "w_hold", "sig_hold", "fail_beta", "fail_s",
        "ws_rhs", "ws_sol", "dec_rhs", "dec_sol", "ts_F", "ts_sg", "ts_dsig", "ts_dw",
        "ts_wtry", "ts_Ftry", "ts_sgtry", "cmdx")]
    mat = [(name, "f8", (n, n)) for name in ("Mx", "K", "My", "A", "fail_A", "ws_sub",
                                              "dec_sub", "ts_J")]
    red = [(name, "f8", (m2,)) for name in ("beta2", "s2", "w2", "sig2", "w02")]
    ints = [(name, "i8", (n,)) for name in ("pattern", "pattern2", "ws_idx", "dec_idx",
                                             "ts_pat")]
    # the sampled controller's fields (pinilc.sim.servo): the command queue, the measured
    # and predicted states, the observer
    queue = [(name, "f8", (SLOTS, n)) for name in ("sv_u", "sv_w", "sv_sig")]
    servo = [(name, "f8", (n,)) for name in (
        "sv_qm", "sv_vm", "sv_qp", "sv_vp", "sv_b", "sv_dh", "sv_ds", "sv_vm1", "sv_b1",
        "sv_est1")]
    return np.dtype(vec + mat + red + ints + [
        ("d", "f8", (3 * n,)), ("dn", "f8", (3 * n,)),  # desired (q, q', q'') now and next
        ("A2", "f8", (m2, m2)),                        # the reduced (stuck) system
        ("flags", "i8", (2,)),                         # flags[0]: a sign pattern is held
        ("metrics", "f8", (4, n)),                     # max|e|, max|e'|, sum e^2, sum e'^2
        ("out", "f8", (8,)),                           # see OUT_*
        ("fail_n", "i8"),                              # size of a NO_PATTERN system
        ("cb", "i8"),                                  # the Pinocchio engine's callback id
        ("ws_work", "f8", (n, n + 1)), ("dec_work", "f8", (n, n + 1)),
        ("ls", "f8", (64 + 4 * n * n + 32 * n,)),      # the law's scratch
    ] + queue + servo + [("sv_My1", "f8", (n, n)), ("sv_hist", "i8", (3,))])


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
