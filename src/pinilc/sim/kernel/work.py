"""The records the compiled kernels work in: a trial's settings and its work arrays.

Both are NumPy records (:class:`pinilc.records.Record`) with named fields: numba passes a record
by pointer and its nested arrays carry no reference counts, so array accesses in the hot loop
count no references (a tuple of arrays costs an increment and a decrement per access: 11 us per
step instead of 0.4 us, measured). The solvers' systems are nested records of their own
(:func:`pinilc.sim.kernel.inclusion.system_dtype`), passed to the solvers by pointer.

One settings dtype serves the plant's step (:mod:`pinilc.sim.kernel.step`) and the sampled
controller (:mod:`pinilc.sim.kernel.servo`); its fields are the model's whose step it is, the
nested ``nominal`` (:func:`model_dtype`) the controller's nominal model's.

Each record holds what its owner uses:

* the law's record (:func:`law_dtype`): what a law reads and writes and what the solvers of a
  model's step work in, and the failure a message reads (``fail``, :func:`failure_dtype`);
* the plant's record (:func:`work_dtype`): a law record (``W.law``; its q, v are the plant's
  state), the fields the engines' dynamics read and write (q_x, M_x, ...), q_{k+1} and the
  step's diagnostics ``W.diag`` (:func:`diag_dtype`: the nut force, Lambda, the sample whose
  command acts, the state that left the bounds);
* the sampled controller's record (:func:`controller_dtype`): a law record (its q, v the
  measured state), the engines' nominal-model fields (no q_x, M_x, ...: the controller
  computes no plant terms), and its queue, measured and predicted states and
  observer (the ``sv_*`` fields). It never writes the plant's state; a run-time controller
  outside the simulator (:class:`pinilc.sim.runtime.controller.ServoController`) owns one
  exactly like it.

The law and the solvers get the law record (``W.law``, ``X.law``), one type for the plant and
the controller, so numba compiles them once.
"""

from __future__ import annotations

import numpy as np

from pinilc.records import Fields, Record, width
from pinilc.sim.kernel.inclusion import system_dtype

#: the largest ``control_delay`` [samples] (the command queue's length - 1)
MAX_DELAY = 8
SLOTS = MAX_DELAY + 1

def model_dtype() -> np.dtype:
    """A model's screw in the settings: the coordinate's scale y_tj = scale * x_tj and the
    Lambdas Lambda_u, Lambda_d. The settings' own fields of these names are the plant's; the
    nested ``nominal`` record holds the controller's nominal model's (what the law is told)."""
    f = Fields()
    for name in ("scale", "lam_up", "lam_down"):
        f.add(name, "f8")
    return f.dtype()


def settings_dtype(n: int) -> np.dtype:
    """The settings of one trial (the plant's step, or the controller's sample); per-joint
    fields :func:`pinilc.records.width` wide (one layout for every arm of up to WIDTH joints).
    ``S.scale``, ``S.lam_up``, ``S.lam_down`` are the model's whose step this is; ``S.nominal``
    (:func:`model_dtype`) the controller's nominal model's; ``S.servo`` (:func:`servo_dtype`)
    the sampled controller's own."""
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
        ("lam_up", "f8"), ("lam_down", "f8"),    # Lambda_u, Lambda_d
        ("gain_up", "f8"), ("gain_down", "f8"),  # F / (u + d) = 1 / (r Lambda) (1: no screw)
        ("rotor", "f8"),         # J_y [command units s^2 / coordinate unit]
    ):
        f.add(name, kind)
    f.add("nominal", model_dtype())    # the nominal model's scale and Lambdas
    f.add("limits", "f8", (n,), (w,))  # torque limits, 0 = none
    for name, kind in (
        ("limited", "?"),        # any limit set
        ("hold", "i8"),          # samples of the zero-order hold (0: continuous control)
        ("q_limit", "f8"), ("v_limit", "f8"),    # divergence bounds
        ("sign_tol", "f8"), ("tanh_tol", "f8"), ("tanh_iter", "i8"),  # solver settings
        ("needs", "i8"),         # the law's nominal-model needs (pinilc.control.base.NEED_*)
        ("ff_col", "i8"),        # the learned feedforward's first memory column, -1: off
    ):
        f.add(name, kind)
    f.add("servo", servo_dtype(n))  # the sampled controller's own settings
    return f.dtype()


def servo_dtype(n: int) -> np.dtype:
    """The settings the sampled controller alone reads (:mod:`pinilc.sim.kernel.servo`; the
    settings' ``servo``)."""
    w = width(n)
    f = Fields()
    for name, kind in (
        ("implicit", "?"),         # servo_law = "implicit"
        ("delay", "i8"),           # control_delay [samples]
    ):
        f.add(name, kind)
    f.add("quant", "f8", (n,), (w,))  # encoder step per joint [coordinate units], 0 = ideal
    for name, kind in (
        ("hc", "f8"),              # the control period T = hold h [s]
        ("observer", "f8"),        # disturbance_observer gain g in [0, 1] (0: none)
        ("obs_order", "i8"),       # observer_order: 0 held, 1 extrapolated linearly
    ):
        f.add(name, kind)
    return f.dtype()


def failure_dtype(n: int) -> np.dtype:
    """What the message of a failed law or solver needs (the law record's ``fail``): ``value``
    the law's number (LAW_FAILED) or the kind no law has (UNKNOWN_LAW); the unsolved system of
    NO_PATTERN, ``size`` x ``size``: ``A``, ``beta``, ``s`` and ``gamma``."""
    w = width(n)
    f = Fields()
    f.add("value", "f8")
    f.add("gamma", "f8")
    f.add("size", "i8")
    f.add("beta", "f8", (n,), (w,))
    f.add("s", "f8", (n,), (w,))
    f.add("A", "f8", (n, n), (w, w))
    return f.dtype()


def diag_dtype() -> np.dtype:
    """The plant's step, as the record of a trial stores it and the messages read it (the
    plant's record's ``diag``): ``force`` the nut force and ``lam`` the Lambda of the step,
    ``k_ctrl`` the step of the controller's sample whose command acts, ``q_bad``, ``v_bad``
    the state that left the bounds."""
    f = Fields()
    for name, kind in (("force", "f8"), ("lam", "f8"), ("k_ctrl", "i8"), ("q_bad", "f8"),
                       ("v_bad", "f8")):
        f.add(name, kind)
    return f.dtype()


def law_dtype(n: int) -> np.dtype:
    """The law's record: what a law reads and writes (``law(S, P, W, ...)`` gets this record
    as ``W``: q, v, e, e', the desired motion d, and tau0, K, s, u, w, sigma, its scratch
    ``ls``) and what the solvers of a model's step work in (the next desired motion dn,
    w_prev, M_y, the free acceleration a and its work arrays, the new velocity vnew, the
    systems ``sys``, ``red``, ``dec``, the sign pattern's flag, the failure ``fail``). The
    plant's record and the controller's record each hold one (their ``law``), so the laws and
    the solvers are compiled once for both."""
    w = width(n)
    f = Fields()
    for name in ("q", "v", "e", "ed", "tau0", "s", "u", "w", "sigma", "w_prev", "bvec", "taux",
                 "r", "a", "vnew"):
        f.add(name, "f8", (n,), (w,))
    for name in ("K", "My"):
        f.add(name, "f8", (n, n), (w, w))
    # the solvers' systems (pinilc.sim.kernel.inclusion.system_dtype): the implicit step's, the
    # reduced one of a stuck nut, and M x = r of the free acceleration (and of the stick)
    for name in ("sys", "red", "dec"):
        f.add(name, system_dtype(w))
    f.add("d", "f8", (3 * n,), (3 * w,))    # desired (q, q', q'') now: d[j], d[n + j], ...
    f.add("dn", "f8", (3 * n,), (3 * w,))   # and at the next step
    f.add("flags", "i8", (2,))              # flags[0]: a sign pattern is held
    f.add("ls", "f8", (64 + 4 * w * w + 32 * w,))  # the law's scratch
    f.add("fail", failure_dtype(n))
    return f.dtype()


def _model_fields(f: Fields, n: int, w: int, plant: bool) -> None:
    """The fields the engines' dynamics read and write: with ``plant`` the plant's state in
    nut coordinates (q_x, q'_x), its M(q_x) and bias (``dynamics(W, nom, par, npar, needs)``),
    and in both records the nominal model's state (at the measured state and the desired
    motion) that ``nominal_dynamics(X, nom, npar, needs)`` reads, the Pinocchio callback's id;
    and the command this record holds over a sample (u_hold, w_hold, sig_hold) and the error
    metrics (max|e|, max|e'|, sum e^2, sum e'^2)."""
    plant_only = ("qx", "vx", "bx", "Mx")
    for name in ("qx", "vx", "qxn", "vxn", "vdxn", "adxn", "bx", "u_hold", "w_hold",
                 "sig_hold"):
        if plant or name not in plant_only:
            f.add(name, "f8", (n,), (w,))
    if plant:
        f.add("Mx", "f8", (n, n), (w, w))
    f.add("metrics", "f8", (4, n), (4, w))
    f.add("cb", "i8")


def work_dtype(n: int) -> np.dtype:
    """The plant's record: its law record ``law`` (:func:`law_dtype`; its q, v are the
    plant's state), the engines' fields, q_{k+1} (``qnew``) and the step's diagnostics
    ``diag`` (:func:`diag_dtype`); per-joint fields :func:`pinilc.records.width` wide, n of
    them in use."""
    w = width(n)
    f = Fields()
    f.add("law", law_dtype(n))
    _model_fields(f, n, w, plant=True)
    f.add("qnew", "f8", (n,), (w,))
    f.add("diag", diag_dtype())
    return f.dtype()


def controller_dtype(n: int) -> np.dtype:
    """The sampled controller's record (:mod:`pinilc.sim.kernel.servo`): its law record ``law``
    (its q, v the measured state), the nominal model's fields of the engines (their
    ``nominal_dynamics`` evaluates the nominal model at its measured state; none of the
    plant's q_x, q'_x, M_x, b_x), and its own: the command queue (sv_u, sv_w, sv_sig), the measured
    and predicted states, the observer, the command with the disturbance estimate ``cmdx``."""
    w = width(n)
    f = Fields()
    f.add("law", law_dtype(n))
    _model_fields(f, n, w, plant=False)
    f.add("cmdx", "f8", (n,), (w,))
    for name in ("sv_u", "sv_w", "sv_sig"):
        f.add(name, "f8", (SLOTS, n), (SLOTS, w))
    for name in ("sv_qm", "sv_vm", "sv_qp", "sv_vp", "sv_b", "sv_dh", "sv_ds", "sv_vm1", "sv_b1",
                 "sv_est1"):
        f.add(name, "f8", (n,), (w,))
    f.add("sv_My1", "f8", (n, n), (w, w))
    f.add("sv_hist", "i8", (3,))
    return f.dtype()


def make_work(n: int) -> Record:
    """The record of an n-joint plant (see :func:`work_dtype`)."""
    return Record(work_dtype(n))


def make_controller_work(n: int) -> Record:
    """The record of an n-joint sampled controller (see :func:`controller_dtype`)."""
    return Record(controller_dtype(n))


def make_law_work(n: int) -> Record:
    """A law record of n joints alone (see :func:`law_dtype`), for a law called from Python."""
    return Record(law_dtype(n))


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


__all__ = ["MAX_DELAY", "Record", "SLOTS", "controller_dtype", "diag_dtype", "failure_dtype",
           "law_dtype", "make_controller_work", "make_law_work", "make_settings", "make_work",
           "model_dtype", "record_columns", "servo_dtype", "settings_dtype", "work_dtype"]
