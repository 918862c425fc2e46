"""From a scenario to the step's settings, and from the driver's records to a Trial.

Both engines run the same driver on the same records -- the step's settings and work arrays
(:func:`pinilc.sim.kernel.work.settings_dtype`, the plant's
:func:`~pinilc.sim.kernel.work.work_dtype` and the sampled controller's
:func:`~pinilc.sim.kernel.work.controller_dtype`) and the
law's parameters (:func:`pinilc.control.base.law_params_dtype`); this module builds
them (:class:`TrialSetup`), turns a finished trial's record array into a
:class:`~pinilc.sim.results.experiment.Trial` and writes the message of a trial that stopped.
"""

from __future__ import annotations

import numpy as np

from pinilc import status
from pinilc.control import laws
from pinilc.control.base import fill_record, nominal_dtype
from pinilc.control.feedforward import LearnedFeedforward
from pinilc.records import Record
from pinilc.sim.kernel import servo, step, work
from pinilc.sim.kernel.inclusion import SIGN_TOL, TANH_MAX_ITER, TANH_TOL
from pinilc.sim.results.experiment import Q_LIMIT, V_LIMIT, Trial  # noqa: F401 (the step's bounds)
from pinilc.sim.trajectories.motion import trajectory_of


def _rod_parameters(arm) -> np.ndarray:
    """(m1, m2, m3, l1, l2, g) of the paper's arm for the generated dynamics (zeros for another
    robot: the compiled engine does not run it, :func:`pinilc.sim.engines.compiled_refusal`)."""
    p = getattr(arm, "parameters", None)
    if p is None:
        return np.zeros(6)
    return np.array([p.m1, p.m2, p.m3, p.l1, p.l2, p.g])


def steps_of(scenario) -> tuple[int, int]:
    """(steps per trial N = duration / dt, the output stride)."""
    n_steps = int(round(scenario.duration / scenario.dt))
    stride = max(1, int(round(1.0 / (scenario.output_rate * scenario.dt))))
    return n_steps, stride


def settings_for(scenario, model, nominal, ctrl, n_steps: int, stride: int, ff_col: int = -1):
    """The settings record (:func:`pinilc.sim.kernel.work.settings_dtype`) of a trial whose screw,
    Lambdas, coordinate scale and rotor are ``model``'s (the plant for the step, the nominal
    model for the sampled controller) and whose controller believes in ``nominal``;
    ``ff_col`` the learned feedforward's first memory column (-1: off)."""
    n = model.n
    h = float(scenario.dt)
    tr = model.transmission
    lam_up, lam_down = model.lambda_up, model.lambda_down
    r = model.radius
    rotor = float(scenario.rotor_inertia)
    j_y = rotor / (model.screw.radius * model.screw.tan_lead * model.scale) if tr else 0.0
    limits = np.array(scenario.per_joint("torque_limit", n), dtype=float)
    rate = scenario.control_rate
    hold = max(1, int(round(1.0 / (rate * h)))) if rate is not None else 0
    return work.make_settings(
        n=n, n_steps=n_steps, stride=stride, h=h,
        implicit=scenario.scheme == "implicit", use_tanh=scenario.sign == "tanh",
        eps=float(scenario.sign_epsilon), switching=bool(ctrl.switching),
        symmetric=bool(ctrl.symmetric_gain), transmission=bool(tr), tj=model.tj,
        scale=float(model.scale), lam_up=float(lam_up), lam_down=float(lam_down),
        nominal=dict(scale=float(nominal.scale), lam_up=float(nominal.lambda_up),
                     lam_down=float(nominal.lambda_down)),
        gain_up=1.0 / (r * lam_up) if tr else 1.0,
        gain_down=1.0 / (r * lam_down) if tr else 1.0, rotor=float(j_y), limits=limits,
        limited=bool(np.any(limits > 0.0)), hold=hold, q_limit=Q_LIMIT, v_limit=V_LIMIT,
        sign_tol=SIGN_TOL, tanh_tol=TANH_TOL, tanh_iter=TANH_MAX_ITER,
        needs=int(ctrl.needs) | servo.needs(scenario), ff_col=int(ff_col),
        **servo.settings_fields(scenario, model, h, n))


class TrialSetup:
    """Everything the driver needs for the trials of one experiment.

    Parameters
    ----------
    scenario : pinilc.sim.scenario.Scenario
    plant, nominal : pinilc.model.plant.Plant
        The simulated plant and the model the controller believes in.
    ctrl : pinilc.control.base.Controller
    """

    def __init__(self, scenario, plant, nominal, ctrl, trajectory=None):
        n = plant.n
        self.n = n
        self.n_steps, self.stride = steps_of(scenario)
        self.n_out = (self.n_steps + self.stride - 1) // self.stride
        h = float(scenario.dt)
        rate = scenario.control_rate
        self.hold = max(1, int(round(1.0 / (rate * h)))) if rate is not None else 0
        traj = trajectory_of(scenario, nominal) if trajectory is None else trajectory
        self.trajectory = traj
        self.table = traj.table(self.n_steps, h)
        #: the learned feedforward (its memory columns follow the law's: the controller
        #: allocates them in begin_experiment)
        self.feedforward = LearnedFeedforward.from_scenario(
            scenario, ctrl, n, self.n_steps, self.hold, h)
        ctrl.extra_columns = self.feedforward.columns
        ff_col = self.feedforward.settings_column
        #: the plant's step settings (its screw's Lambdas)
        self.settings = settings_for(scenario, plant, nominal, ctrl, self.n_steps, self.stride,
                                     ff_col)
        #: the sampled controller's settings: everything from the nominal model (the
        #: controller sees only what it believes, never the plant's Lambdas)
        self.controller_settings = settings_for(scenario, nominal, nominal, ctrl, self.n_steps,
                                                self.stride, ff_col)
        self.q_pole = servo.q_pole(float(scenario.q_filter_cutoff), max(1, self.hold) * h)
        self.law = ctrl.law_params(plant)
        self.work = work.make_work(n)
        #: the sampled controller's own record (measured state, its law's numbers, its queue)
        self.controller_work = work.make_controller_work(n)
        self.nominal_arrays = Record(nominal_dtype(n))
        p, pn = plant.arm, nominal.arm
        self.par = _rod_parameters(p)
        self.npar = _rod_parameters(pn)
        if scenario.engine == "native":  # its tables follow the rods (engines.native)
            from pinilc.sim.engines.native import parameters
            self.par = parameters(self.par, plant, ctrl.columns)
            self.npar = parameters(self.npar, nominal, ctrl.columns)
        self.records_theta = bool(ctrl.records_theta)
        self.theta_width = ctrl.memory_width if ctrl.records_theta else 1
        self.scenario = scenario

    def new_records(self):
        """(rec, theta) arrays of one trial."""
        rec = np.empty((self.n_out, work.record_columns(self.n)))
        theta = np.empty((self.n_out if self.records_theta else 1, self.theta_width))
        return rec, theta

    def trial(self, iteration, dm, result, rec, theta) -> Trial:
        """The :class:`Trial` from the driver's result tuple and records."""
        code, steps, k_out, k_fail, bad = (int(x) for x in result)
        W, n = self.work, self.n
        rec = rec[:k_out]

        def cols(block):
            c = 1 + block * n
            return np.ascontiguousarray(rec[:, c:c + n])

        base = 1 + 9 * n
        return Trial(
            iteration=iteration, t=rec[:, 0].copy(), q=cols(0), v=cols(1), qd=cols(2),
            vd=cols(3), e=cols(4), edot=cols(5), tau=cols(6), edot_law=cols(7), sigma=cols(8),
            motor_torque=rec[:, base].copy(), nut_force=rec[:, base + 1].copy(),
            lam=rec[:, base + 2].copy(),
            theta=theta[:k_out].copy() if self.records_theta else None,
            disturbance_amplitude=dm, max_abs_e=W.metrics[0].copy(),
            max_abs_edot=W.metrics[1].copy(), rms_e=W.metrics[2].copy(),
            rms_edot=W.metrics[3].copy(), status="ok" if code == step.OK else "diverged",
            message=self.message(code, iteration, k_fail, bad), steps=steps)

    def message(self, code, iteration, k_fail, bad) -> str:
        """What stopped a trial, in words ("" for a trial that ran to its end)."""
        h = self.settings.h
        t = k_fail * h
        return status_message(code, self.work, float(self.settings.eps),
                              f"iteration {iteration}, t = {t:.6g} s: ",
                              f"iteration {iteration}, t = {t + h:.6g} s: ", bad,
                              kind=int(self.law.kind))


def status_message(code, W, eps, where="", where_next="", bad=-1, kind=None) -> str:
    """The message of each status of :mod:`pinilc.status` ("" for OK): its template in
    :data:`pinilc.status.TABLE`, filled with the numbers the record ``W`` holds for it (the
    plant's or the sampled controller's: the failure in ``W.law.fail``, the state that left
    the bounds in the plant's ``W.diag``);
    ``where`` / ``where_next`` prefix it with the time of the step (of the step after, for a
    state that left the bounds); ``kind`` is the law's (its own words for a refusal,
    :func:`pinilc.control.laws.failure_message`)."""
    code = int(code)
    if code == status.OK:
        return ""
    if code == status.LEFT_BOUNDS:
        return where_next + status.message(
            code, joint=bad + 1, q_limit=Q_LIMIT, v_limit=V_LIMIT,
            q=float(W.diag.q_bad), v=float(W.diag.v_bad))
    F = W.law.fail
    if code == status.LAW_FAILED:
        value = float(F.value)
        if kind is None:
            return where + status.message(code, value=value)
        return where + laws.failure_message(kind, value)
    if code == status.UNKNOWN_LAW:
        return where + status.message(code, kind=int(F.value),
                                      last=len(laws.LAWS) - 1, laws=", ".join(laws.LAWS))
    if code == status.NO_PATTERN:
        m = int(F.size)
        return where + status.message(
            code, A=[[float(F.A[a, b]) for b in range(m)] for a in range(m)],
            beta=[float(F.beta[a]) for a in range(m)],
            s=[float(F.s[a]) for a in range(m)], gamma=float(F.gamma))
    if code == status.NEWTON_FAILED:
        return where + status.message(code, iterations=TANH_MAX_ITER, eps=eps)
    return where + status.message(code)


def evaluate_law(ctrl, plant, k, q, v, e, ed, qd, vd, ad, nominal=None) -> dict:
    """Evaluate a controller's law once from Python (tests, studies, notebooks): the numba law
    at step ``k`` of its memory (``ctrl.begin_experiment`` must have run), for the measured
    state, with the simulated ``plant``'s Lambda of the measured direction.

    ``nominal`` (fields of a :func:`pinilc.control.base.nominal_dtype` record, as a dict)
    supplies what model-based laws need. Returns ``dict(tau0, K, s, gamma, code, value,
    scratch)``.
    """
    n = ctrl.n
    P = ctrl.law_params(plant)
    nom = fill_record(nominal_dtype(n), nominal or {})
    W = work.make_law_work(n)  # the law's record (pinilc.sim.kernel.work.law_dtype)
    W.e[:], W.ed[:], W.q[:], W.v[:] = e, ed, q, v
    W.d[:n], W.d[n:2 * n], W.d[2 * n:3 * n] = qd, vd, ad
    up = float(v[plant.tj]) >= 0.0 if plant.tj >= 0 else True
    lam = plant.lambda_up if up else plant.lambda_down
    gamma, code, value = laws.law(P.record, int(k), W.record, up, lam, ctrl.mem_prev, ctrl.mem,
                                  ctrl.state, nom.record)
    return dict(tau0=W.tau0.copy(), K=W.K.copy(), s=W.s.copy(), gamma=gamma, code=code,
                value=value, scratch=W.ls.copy())


__all__ = ["Q_LIMIT", "V_LIMIT", "TrialSetup", "evaluate_law", "settings_for", "status_message",
           "steps_of"]
