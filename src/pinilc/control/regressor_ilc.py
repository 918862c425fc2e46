"""Adaptive ILC on the full-dynamics regressor: time-invariant base-parameter estimates.

The paper's eq. (7) parameterises only G + C q'_d = psi zeta (eq. (2)) and leaves the inertia
term M q''_d -- the largest torque of the experiment on joints 2-3 -- to be absorbed by the
time-varying theta(t) and the switching gain. This controller uses instead the whole
rigid-body model, linear in its base parameters p (for this arm five: M = m1 + m2 + m3,
ZZ2R, MX3, MY3, ZZ3, :func:`pinilc.model.regressor.arm_base_parameters_closed_form`):

    tau_i(t)   = Kp e + Kd e' + Y_b(q, q', q''_d) p_i(t) + sgn(e') theta_{s,i}(t)
    p_i'(t)    = Gamma_p Y_b^T(q, q', q''_d) e'_i(t),      p_i(0) = p_{i-1}(T),  p_1(0) = 0
    theta_{s,i}(t) = theta_{s,i-1}(t) + gamma_5 sgn(e')^T e',                    theta_{s,0} = 0

* Y_b is Pinocchio's joint-torque regressor (``pin.computeJointTorqueRegressor``, i.e.
  M(q) q''_d + C(q, q') q' + G(q) = Y(q, q', q''_d) pi) reduced to the base parameters
  (:meth:`pinilc.model.regressor.BaseParameters.reduced_regressor`), evaluated in nut coordinates
  (q1 = nut travel). Its joint-1 row is a nut force; it is multiplied by r Lambda (eq. (3),
  Lambda of the measured direction, the nominal screw's) to give motor torque, and the nut
  acceleration is q''_1d / (r tan(delta)) in ``screw_angle``: the screw's Lambda enters
  through this row scaling, the estimated parameter stays the mass M [kg].
* The parameters are time-invariant, so they are learnt by the *differential* law (in time,
  within a trial) with the alignment condition p_i(0) = p_{i-1}(T) across trials -- the
  learning law for constant parameters (J.-X. Xu & Y. Tan, *Linear and Nonlinear Iterative
  Learning Control*, 2003, ch. 7; A. Tayebi, Automatica 40, 2004) -- while the switching gain
  keeps the paper's pointwise *difference* law (the sgn(e') column of phi in eq. (7)), so the
  comparison with eq. (7) changes only psi -> Y_b.
* Gain: Gamma_p = lambda_p Fbar^+ with Fbar = (1/N) sum_k Y_b^T Kd^-1 Y_b along the desired
  trajectory (q = q_d, q' = q'_d) and lambda_p = ``regressor_rate`` [1/s] (unset: 20 1/s on the
  paper's arm, 100 1/s on a URDF robot, ``DEFAULT_RATES``). In the quasi-static loop
  e' ~ Kd^-1 Y_b p~ this makes the estimation error decay at about lambda_p on average,
  whatever the joint-1 coordinate's units (which change the joint-1 row by 3 orders of
  magnitude). The update is explicit in p: p(t_{k+1}) = p(t_k) + h_c Gamma_p Y_b^T w, with w
  the step's velocity error and h_c the control period.
* Fbar^+ is the truncated inverse (:class:`Conditioning`): the eigen-directions of Fbar below
  ``FBAR_RCOND`` x its largest eigenvalue are those the motion barely excites; the update does
  not move the estimate along them (Gamma_p has no component there), so a motion that excites
  a few parameter combinations only (a constant, one slow sine) learns those and leaves the
  rest at p_1(0). With every direction kept Fbar^+ = Fbar^-1 (computed as the inverse). The
  spectrum is :attr:`RegressorILC.conditioning`; a run that drops directions says so in its
  message (:attr:`RegressorILC.setup_note`). This is computed once, in Python, at setup; the
  numba law applies Gamma_p only.
* The step is normalised (:data:`STEP_RHO_MAX`): a step whose r = h_c (Y_b^T w)^T Gamma_p
  (Y_b^T w) / (w^T Kd w) exceeds 1.9 is scaled down to it, so that the quasi-static loop's
  V = p~^T Gamma_p^-1 p~ does not grow in a step. The largest eigenvalue rho of
  h_c Gamma_p Y_b^T Kd^-1 Y_b along the desired motion (:attr:`RegressorILC.step_rho`, which
  bounds r there) is reported in the message when it exceeds 1.9.

The law is affine in w plus the paper's sign terms (s = theta_{s,i-1} >= 0, coupled gain
gamma_5, K = Kd symmetric), the form the implicit step solves exactly. :func:`law` and
:func:`commit` are its one definition (numba); the engine supplies Y_b each step (Pinocchio's
regressor, or the one generated from the SymPy model in the compiled engine), and this class's
:meth:`RegressorILC.regressor` (Pinocchio) is used for the gain normalisation and as the
reference the generated regressor is tested against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pinilc.control.base import (
    LAW_OK,
    NEED_REGRESSOR,
    Controller,
    allocated_floats,
    base_parameter_count,
    base_parameters_of,
    diagonal_gain,
    regressor_rows,
)
from pinilc.control.joint_friction import (
    friction_count,
    friction_flags,
    friction_record_fields,
    friction_regressor,
)
from pinilc.errors import InvalidParameterError
from pinilc.jit import jit
from pinilc.settings import POS, key
from pinilc.validation import as_vector, check_positive

#: samples of the desired trajectory used to build the gain normalisation Fbar
GAIN_SAMPLES = 400
#: Fbar's eigen-directions below FBAR_RCOND x its largest eigenvalue are not adapted (the
#: truncated inverse, :class:`Conditioning`); the kept part's condition number is at most
#: 1 / FBAR_RCOND. Measured: cond(Fbar) of the paper's arm 5.8e6 at most (4 s, any coordinate:
#: every direction kept, the gain bit for bit the inverse), the UR5 6.1e6 (4 s, all kept), the
#: Panda 3.6e7 (4 s, 42 of 43 kept), so100 inf. The Panda's 1 s motion (1.3e10, 39 of 43 kept)
#: learns at 20 1/s; at 100 1/s it diverged in iteration 2 until the step was normalised
#: (:data:`STEP_RHO_MAX`), and learns now.
FBAR_RCOND = 1e-7
#: the largest step of the explicit update. In the quasi-static loop Kd w = Y_b p~ a step
#: p~ <- p~ - h_c Gamma_p Y_b^T w changes V = p~^T Gamma_p^-1 p~ by
#: -h_c w^T Kd w (2 - r), r = h_c (Y_b^T w)^T Gamma_p (Y_b^T w) / (w^T Kd w): it grows where
#: r > 2. :func:`commit` scales a step with r > STEP_RHO_MAX down to r = STEP_RHO_MAX (the
#: normalised gradient step). 1.9: a 5 % margin below 2. r is at most the largest eigenvalue
#: of h_c Gamma_p Y_b^T Kd^-1 Y_b at the same state; on the desired motion that is rho(t)
#: (:meth:`RegressorILC.step_size`), whose maximum is, at dt = 1 ms: the Panda's 4 s motion
#: 1.85, the UR5's 1.0, the Panda's 1 s motion 3.83 (it diverged in iteration 2 before); the
#: paper's arm 4.1e-3 at dt = 50 us (the normalisation never acts there: its numbers are
#: unchanged bit for bit)
STEP_RHO_MAX = 1.9
#: lambda_p when ``regressor_rate`` is unset [1/s]: the paper's arm's tuned value; on a URDF
#: robot 100, at which the UR5's and the Panda's joints learn in 10 iterations (at 20 the UR5's
#: shoulder lift falls 1.4x only: docs/studies.md, study ``robots``)
DEFAULT_RATES = {"paper": 20.0, "robot": 100.0}


@dataclass(frozen=True)
class Conditioning:
    """How well the desired motion excites the base parameters: the spectrum of Fbar.

    Fbar is symmetric positive semi-definite, so its singular values are its eigenvalues.
    ``kept`` marks the directions the update adapts (eigenvalue > ``rcond`` x the largest);
    in the others the estimate keeps its initial value.
    """

    #: eigenvalues of Fbar, ascending (units of Y_b^2 / Kd)
    singular_values: np.ndarray
    #: eigenvectors, one column per eigenvalue
    directions: np.ndarray
    #: which directions are adapted
    kept: np.ndarray
    rcond: float

    @classmethod
    def of(cls, F: np.ndarray, rcond: float) -> Conditioning:
        ev, V = np.linalg.eigh(0.5 * (F + F.T))
        kept = ev > rcond * ev[-1] if ev[-1] > 0.0 else np.zeros(ev.size, bool)
        return cls(ev, V, kept, float(rcond))

    @property
    def full_rank(self) -> bool:
        return bool(self.kept.all())

    @property
    def n_kept(self) -> int:
        return int(self.kept.sum())

    @property
    def cond(self) -> float:
        """cond(Fbar) (inf when an eigenvalue is <= 0)."""
        ev = self.singular_values
        return float(ev[-1] / ev[0]) if ev[0] > 0.0 else float("inf")

    @property
    def cond_kept(self) -> float:
        """The condition number of the kept part (1 / rcond at most)."""
        ev = self.singular_values[self.kept]
        return float(ev[-1] / ev[0]) if ev.size else float("nan")

    def truncated_inverse(self) -> np.ndarray:
        """sum over the kept directions of v v^T / sigma (the pseudo-inverse of the kept part)."""
        V = self.directions[:, self.kept]
        return (V / self.singular_values[self.kept]) @ V.T

    def text(self) -> str:
        """One line for a result's message."""
        ev = self.singular_values
        dropped = ev[~self.kept]
        line = (f"regressor_ilc: Fbar keeps {self.n_kept} of {ev.size} directions "
                f"(cond of the kept part {self.cond_kept:.3g}, singular values "
                f"{ev[self.kept][0]:.3g} .. {ev[-1]:.3g})")
        if dropped.size:
            line += (f"; {dropped.size} not adapted, the motion barely excites them (singular "
                     f"values {dropped[0]:.3g} .. {dropped[-1]:.3g} < {self.rcond:g} x the "
                     "largest)")
        return line


@jit
def law(P, k, W, up, lam, mem_prev, mem, state, nom):
    """tau0 = Kp e + Y_b p_i(t_k), s = theta_{s,i-1}(t_k), gamma = gamma_5, K = Kd.

    ``state`` holds p (the current estimate) then p_i(t_k); ``ls`` Y_b in command units
    (row-major n x p) then the feed-forward Y_b p.
    """
    e, tau0, K, s, ls = W.e, W.tau0, W.K, W.s, W.ls
    n = P.n
    npar = P.p
    for j in range(npar):
        state[npar + j] = state[j]
        mem[k, 1 + j] = state[j]
    regressor_rows(P, W, lam, nom, n, npar, ls)
    off = n * npar
    for i in range(n):
        acc = 0.0
        for j in range(npar):
            acc += ls[i * npar + j] * state[npar + j]
        ls[off + i] = acc
        tau0[i] = P.kp[i] * e[i] + acc
    sg = mem_prev[k, 0]
    for i in range(n):
        s[i] = sg
    diagonal_gain(P.kd, n, K)
    return P.gam[4], LAW_OK, 0.0


@jit
def commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom):
    """theta_s update (pointwise), p(t_{k+1}) = p(t_k) + h_c Gamma_p Y_b^T w, the command."""
    e, w, sigma, s, ls, u = W.e, W.w, W.sigma, W.s, W.ls, W.u
    n = P.n
    npar = P.p
    off = n * npar
    acc = 0.0
    for j in range(n):
        acc += sigma[j] * w[j]
    new = s[0] + gamma * acc
    mem[k, 0] = new
    # the differential law for the constant parameters (explicit in p; idempotent in w),
    # normalised: where r = h_c (Y^T w)^T Gamma_p (Y^T w) / (w^T Kd w) exceeds P.rho_max
    # (STEP_RHO_MAX) the step is scaled down to it, so that the quasi-static loop's
    # V = p~^T Gamma_p^-1 p~ never grows in a step
    quad = 0.0
    for a in range(npar):
        ga = 0.0
        for b in range(npar):
            ytw = 0.0
            for i in range(n):
                ytw += ls[i * npar + b] * w[i]
            ga += P.gmat[a, b] * ytw
        state[a] = state[npar + a] + P.hc * ga
        ytw = 0.0
        for i in range(n):
            ytw += ls[i * npar + a] * w[i]
        quad += ga * ytw
    damp = 0.0
    for i in range(n):
        damp += P.kd[i] * w[i] * w[i]
    r = P.hc * quad
    if r > P.rho_max * damp and damp > 0.0:
        scale = P.rho_max * damp / r
        for a in range(npar):
            state[a] = state[npar + a] + scale * (state[a] - state[npar + a])
        state[2 * npar] += 1.0  # the normalised commits of the trial, for the run's message
    for i in range(n):
        u[i] = P.kp[i] * e[i] + P.kd[i] * w[i] + ls[off + i] + sigma[i] * new



def default_rate(scenario) -> float:
    """lambda_p of a scenario [1/s]: ``regressor_rate``, else ``DEFAULT_RATES`` by robot."""
    if scenario.regressor_rate is not None:
        return float(scenario.regressor_rate)
    return DEFAULT_RATES["paper" if scenario.robot == "paper" else "robot"]


class RegressorILC(Controller):
    """Adaptive ILC with the full-dynamics base-parameter regressor (module docstring).

    Parameters
    ----------
    kp, kd : sequence of 3 floats
        Kp, Kd diagonals (kd > 0: the gain normalisation divides by it).
    gamma_sign : float
        Learning gain gamma_5 >= 0 of the switching gain (the paper: 15); 0 removes the
        sgn(e') term.
    rate : float
        lambda_p [1/s] > 0, the mean decay rate of the parameter errors.
    model : pinilc.model.plant.Plant
        The nominal model: its arm gives the regressor and the base parameters, its screw
        r, Lambda and the coordinate scale.
    dt : float
        Control period h_c [s] of the parameter update (the integration step, or
        1 / control_rate for a sampled-data controller).
    duration : float
        Trial length T [s] (for the gain normalisation along the desired trajectory).
    trajectory : object, optional
        The desired motion in the model's coordinates: ``position(t)``, ``velocity(t)`` and
        ``acceleration(t)`` of an array of times, each (len(t), n) (the scenario's is
        ``scenario.desired_motion(model)``, which :meth:`from_scenario` uses). Required: the
        gain is computed along it.
    base : pinilc.model.regressor.BaseParameters, optional
        Precomputed base parameters of ``model.arm``.
    initial : array_like, optional
        p_1(0), the estimate the first trial starts from (default 0, like theta_1 = 0 in
        eq. (7)); units of the base parameters (kg, kg m^2, kg m).
    rcond : float, optional
        Fbar's directions below ``rcond`` x its largest eigenvalue are not adapted (default
        ``FBAR_RCOND``; in (0, 1)).
    friction_columns : {"none", "viscous", "coulomb", "both"}
        Joint friction columns appended to Y_b (:mod:`pinilc.control.joint_friction`): the
        estimate p gains the joints' viscous and Coulomb coefficients in command units.
    friction_width : float
        The Coulomb column's smooth-sign width w > 0 [coordinate units/s].
    """

    name = "regressor_ilc"
    switching = True
    needs = NEED_REGRESSOR
    settings = {
        "regressor_rate": key(
            None, "optional_float", "mean decay rate of the base-parameter errors of "
            "controller = 'regressor_ilc' (sets its adaptation gain; see "
            "pinilc.control.regressor_ilc)", unit="1/s",
            none_means="20 on the paper's arm, 100 on a URDF robot", **POS),
    }

    @classmethod
    def extends_regressor(cls, scenario) -> bool:
        """Always: Y_b is the law's."""
        return True

    def __init__(self, kp, kd, gamma_sign, rate, model, dt, duration, trajectory=None,
                 base=None, initial=None, rcond=FBAR_RCOND, friction_columns: str = "none",
                 friction_width: float = 0.01):
        n = model.n
        self.n = n
        self.kp = [float(x) for x in as_vector("kp", kp, n)]
        kd_ = as_vector("kd", kd, n)
        if np.any(~(kd_ > 0)):
            raise InvalidParameterError("kd", kd_.tolist(), f"{n} numbers > 0 (the regressor "
                                        "ILC's gain normalisation uses Kd^-1)", "regressor_ilc")
        self.kd = [float(x) for x in kd_]
        gs = float(gamma_sign)
        if not gs >= 0.0:
            raise InvalidParameterError("gamma", gs, "gamma_5 >= 0", "regressor_ilc")
        self.gamma_sign = gs
        self.rate = check_positive("regressor_rate", rate, context="regressor_ilc")
        self.h = check_positive("dt", dt, context="regressor_ilc")
        self.duration = check_positive("duration", duration, context="regressor_ilc")
        self.rcond = float(rcond)
        if not 0.0 < self.rcond < 1.0:
            raise InvalidParameterError("rcond", rcond, "a number in (0, 1)", "regressor_ilc")
        self.model = model
        if trajectory is None:
            raise InvalidParameterError("trajectory", None, "the desired motion (an object with "
                                        "position, velocity and acceleration of t; "
                                        "scenario.desired_motion(model))", "regressor_ilc")
        self.trajectory = trajectory
        self.base = base_parameters_of(model) if base is None else base
        self._cols = list(self.base.independent)
        self._pin_model = model.model
        self._pin_data = model.model.createData()
        self.fric = friction_flags(friction_columns)
        self.friction_columns = friction_columns
        self.friction_width = check_positive("friction_width", friction_width,
                                             context="regressor_ilc")
        nf = friction_count(friction_columns, n)
        self.n_params = self.base.rank + nf
        #: true base parameters of the nominal model (for reports), shape (n_params,): the
        #: rigid body's, then the nominal model's joint friction in the friction columns
        self.nominal_parameters = np.concatenate(
            [self.base.project(model.arm.inertial_parameters()), self._nominal_friction()])
        self.gain = self._gain_matrix()
        self.initial = (np.zeros(self.n_params) if initial is None else
                        as_vector("initial", initial, self.n_params).copy())

    # ------------------------------------------------------------------ regressor
    @classmethod
    def from_scenario(cls, scenario, model):
        """The scenario's gains; the update period is the control period (1 / control_rate
        for a sampled-data controller, else dt); the desired motion is the scenario's
        (``scenario.desired_motion(model)``)."""
        rate = scenario.control_rate
        period = scenario.dt if rate is None else 1.0 / rate
        n = model.n
        return cls(scenario.per_joint("kp", n), scenario.per_joint("kd", n), scenario.gamma[-1],
                   default_rate(scenario), model, period, scenario.duration,
                   trajectory=scenario.desired_motion(model),
                   friction_columns=scenario.friction_columns,
                   friction_width=scenario.friction_width)

    @property
    def setup_note(self) -> str:
        """What a result's message says of the controller: the conditioning line when the
        update leaves directions of Fbar unadapted, the step line when the update's step
        exceeds :data:`STEP_RHO_MAX` on the desired motion, and how many commits of each
        finished trial were normalised (if any); else nothing."""
        notes = [] if self.conditioning.full_rank else [self.conditioning.text()]
        if self.step_rho > STEP_RHO_MAX:
            notes.append(f"regressor_ilc: the update's step reaches rho = {self.step_rho:.3g} "
                         f"on the desired motion at regressor_rate {self.rate:g} 1/s (> "
                         f"{STEP_RHO_MAX:g}, where the explicit update can overshoot)")
        counts = getattr(self, "normalised_steps", [])
        if any(counts):
            notes.append("regressor_ilc: the update's step was normalised to r = "
                         f"{STEP_RHO_MAX:g} at {sum(counts)} commits (per trial: "
                         f"{', '.join(map(str, counts))})")
        return "; ".join(notes)

    def regressor(self, q, v, ad, lam) -> np.ndarray:
        """Y_b(q, q', q''_d) in the coordinate's command units, shape (n, n_params).

        The screw joint's row is the nut-force row times r Lambda (motor torque, eq. (3)); in
        ``direct`` it is the nut force itself.
        """
        m = self.model
        qn, vn = m.to_nut(q, v)
        an, _ = m.to_nut(ad, ad)
        x = m.arm.configuration(qn)
        Y = pin.computeJointTorqueRegressor(self._pin_model, self._pin_data, x, vn, an)
        Yb = Y[:, self._cols]
        if m.tj >= 0:
            Yb[m.tj] /= m.force_gain(lam)
        if self.fric:
            Yb = np.hstack([Yb, friction_regressor(v, self.friction_columns,
                                                   self.friction_width)])
        return Yb

    def _nominal_friction(self) -> np.ndarray:
        """The nominal model's joint friction in the friction columns' order (its viscous
        and Coulomb coefficients of the joints, 0 where it models none)."""
        n, kind = self.n, self.friction_columns
        out = []
        if self.fric & 1:
            out.append(np.broadcast_to(np.asarray(getattr(self.model, "viscous", 0.0),
                                                  dtype=float), (n,)))
        if self.fric & 2:
            out.append(np.broadcast_to(np.asarray(getattr(self.model, "coulomb", 0.0),
                                                  dtype=float), (n,)))
        assert sum(a.size for a in out) == friction_count(kind, n)
        return np.concatenate(out) if out else np.zeros(0)

    @property
    def parameter_names(self) -> list[str]:
        """Names of p's entries: the base parameters, then the friction columns'."""
        from pinilc.control.joint_friction import friction_names

        joints = getattr(self.model.arm, "joint_names", None) or [
            f"joint{j + 1}" for j in range(self.n)]
        return list(self.base.names) + friction_names(self.friction_columns, joints)

    def _samples(self) -> list[np.ndarray]:
        """Y_b at the ``GAIN_SAMPLES`` samples of [0, T) along the desired motion (q = q_d,
        q' = q'_d)."""
        tr = self.trajectory
        t = np.linspace(0.0, self.duration, GAIN_SAMPLES, endpoint=False)
        qd, vd, ad = tr.position(t), tr.velocity(t), tr.acceleration(t)
        tj = self.model.tj
        return [self.regressor(qd[k], vd[k], ad[k],
                               self.model.lam(float(vd[k, tj])) if tj >= 0 else 1.0)
                for k in range(t.size)]

    def excitation(self, samples=None) -> np.ndarray:
        """Fbar = (1/N) sum_k Y_b^T Kd^-1 Y_b along the desired motion (N = ``GAIN_SAMPLES``
        samples of [0, T), q = q_d, q' = q'_d), shape (n_params, n_params)."""
        samples = self._samples() if samples is None else samples
        w = 1.0 / np.asarray(self.kd)
        F = np.zeros((self.n_params, self.n_params))
        for Y in samples:
            F += Y.T @ (w[:, None] * Y)
        F /= len(samples)
        return F

    def step_size(self, gain, samples=None) -> float:
        """rho = max_k of the largest eigenvalue of h_c Gamma_p Y_b^T Kd^-1 Y_b along the desired
        motion (the samples of :meth:`excitation`): the explicit update's step in the
        quasi-static loop p~(t_{k+1}) = (I - h_c Gamma_p Y_b^T Kd^-1 Y_b) p~(t_k). Computed as
        the largest eigenvalue of the n x n matrix h_c Kd^-1/2 Y_b Gamma_p Y_b^T Kd^-1/2 (the
        same nonzero spectrum)."""
        samples = self._samples() if samples is None else samples
        w = np.sqrt(1.0 / np.asarray(self.kd))
        rho = 0.0
        for Y in samples:
            Z = w[:, None] * Y
            S = self.h * (Z @ gain @ Z.T)
            rho = max(rho, float(np.linalg.eigvalsh(0.5 * (S + S.T))[-1]))
        return rho

    def _gain_matrix(self) -> np.ndarray:
        samples = self._samples()
        F = self.excitation(samples)
        self.conditioning = Conditioning.of(F, self.rcond)
        if self.conditioning.full_rank:
            # every direction kept: the plain inverse, as before the truncation existed
            Finv = np.linalg.inv(F)
            Finv = 0.5 * (Finv + Finv.T)
        else:
            Finv = self.conditioning.truncated_inverse()
        gain = self.rate * Finv
        #: rho of the gain along the desired motion (:meth:`step_size`): above STEP_RHO_MAX
        #: the law's normalisation acts there (:func:`commit`)
        self.step_rho = self.step_size(gain, samples)
        return gain

    # ------------------------------------------------------------------ interface
    @classmethod
    def memory_floats(cls, n_steps, scenario):
        """theta_s and p_i(t_k) on the grid (1 + p each), the state p and p_i(t_k) and the
        count of normalised steps."""
        p = (base_parameter_count(scenario)
             + friction_count(scenario.friction_columns, scenario.n_joints))
        return allocated_floats(n_steps, 1 + p, 2 * p + 1)

    @property
    def memory_width(self):
        return 1 + self.n_params

    @property
    def state_size(self):
        return 2 * self.n_params + 1

    @property
    def columns(self) -> list[int]:
        """Columns of Pinocchio's joint-torque regressor kept as the base parameters."""
        return list(self._cols)

    def begin_experiment(self, n_steps, iterations):
        super().begin_experiment(n_steps, iterations)
        self.state[:self.n_params] = self.initial  # p_1(0)
        #: p at the end of every finished trial (p_i(T)), one array per trial
        self.history = []
        #: per finished trial, the commits whose step was normalised (:data:`STEP_RHO_MAX`)
        self.normalised_steps = []

    @property
    def theta_prev(self):
        """theta_{s,i-1}(t) on the grid."""
        return self.mem_prev[:, 0]

    @property
    def theta(self):
        """theta_{s,i}(t) on the grid (written during the trial)."""
        return self.mem[:, 0]

    @property
    def p(self):
        """The current estimate p of the base parameters."""
        return self.state[:self.n_params]

    @property
    def estimates(self):
        """p_i(t_k) of the current (or last) trial at every step, shape (n_steps, n_params)."""
        return self.mem[:, 1:]

    def end_trial(self):
        self.history.append(self.p.copy())
        self.normalised_steps.append(int(self.state[2 * self.n_params]))
        self.state[2 * self.n_params] = 0.0

    @classmethod
    def record_fields(cls, fields, n, w, c):
        """The PD gains, the friction columns, gamma_5 (``gam[4]``), Gamma_p ``gmat`` (c x c),
        the update period ``hc`` and the largest normalised step ``rho_max``."""
        super().record_fields(fields, n, w, c)
        friction_record_fields(fields)
        fields.add("gam", "f8", (5,))     # gamma_5 (gam[4])
        fields.add("gmat", "f8", (c, c))  # the gain Gamma_p (p x p used)
        fields.add("hc", "f8")            # the control period h_c [s] of the update
        fields.add("rho_max", "f8")       # the largest normalised step (STEP_RHO_MAX)

    def _fill(self, fields, plant):
        super()._fill(fields, plant)
        fields.update(gam=[0.0, 0.0, 0.0, 0.0, self.gamma_sign], gmat=self.gain, hc=self.h,
                      rho_max=STEP_RHO_MAX, fric=self.fric, fwidth=self.friction_width)
