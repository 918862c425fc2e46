"""The paper's adaptive iterative learning controller, eq. (7): one law, psi from a provider.

    tau_i(t)   = Kp e_i(t) + Kd e'_i(t) + phi(q_i, q'_i, e'_i) theta_i(t)
    theta_i(t) = theta_{i-1}(t) + Gamma phi^T(q_i, q'_i, e'_i) e'_i(t),      theta_1 = 0 ... (*)
    phi        = [psi(q, q'), sgn(e')]   (n x (m + 1))

with psi from the linear parameterisation G + C(q, q') q'_d = psi(q, q') zeta(t)^T of eq. (2),
theta stored on the integration grid and carried from trial to trial. psi comes from one of
two providers, selected by the law record's field ``P.psi`` (:data:`PSI_FORMS`, the scenario
key ``psi``):

``paper`` (:data:`PSI_PAPER`)
    the closed form derived for the paper's arm (3 x 4; :func:`pinilc.model.paper.psi`: the
    entries of :func:`~pinilc.model.paper.psi_entries` and
    :func:`~pinilc.model.paper.psi13`);
``regressor`` (:data:`PSI_REGRESSOR`)
    any robot: C(q, q') q'_d + G(q) = Y_c(q, q', q'_d) pi = Y_cb p, the joint-torque regressor
    polarised (:func:`pinilc.model.polarisation.polarised`) and reduced to the base parameters
    p of the full regressor (:func:`pinilc.model.regressor.arm_base_parameters` on the paper's
    arm, :func:`~pinilc.model.regressor.robot_base_parameters` otherwise), which the engine
    supplies each step (:data:`~pinilc.control.base.NEED_PSI`, ``nom.Y``). The screw joint's
    row is a nut force, divided by F / u (command units). The linear relations that make a
    column of Y dependent hold at every (q, q', q''), hence for Y_c, so C q'_d + G = Y_cb p
    exactly; on the paper's arm the five base parameters (M, ZZ2R, MX3, MY3, ZZ3) play the
    role of zeta's constant factors. With ``friction_columns`` (the scenario key) psi gains
    the joints' viscous and Coulomb columns after Y_cb
    (:mod:`pinilc.control.joint_friction`), which the rigid-body regressor does not span.

(*) Read literally, theta_i(t) in the control law already contains the current error e'_i(t)
(Tayebi's 2004 current-iteration law). Substituting it, the command is
``Kp e + Kd e' + phi theta_{i-1} + phi Gamma phi^T e'`` -- affine in e' plus the switching terms
sgn(e') theta_{i-1,m+1} and gamma_{m+1} sgn(e') |e'|_1 --

    tau0 = Kp e + psi theta_{i-1,1:m},   K = Kd + psi Gamma_{1:m} psi^T,
    s_j  = theta_{i-1,m+1},               gamma = Gamma_{m+1},

the form the simulator's implicit step solves exactly (K symmetric). theta_1 = 0 is read as
theta_0(t) = 0, so the first trial already adapts.

:func:`law` and :func:`commit` are the one definition of eq. (7) (numba; both engines run
them, for both providers). ``P.variant`` selects the robust updates (:data:`ADAPTATIONS`;
their settings and why they take this form: :mod:`pinilc.control.robust_adaptive_ilc`), written
here once: the leakage / projection of theta_{i-1} entering the law (:func:`modify_previous`),
the dead zone (:func:`in_dead_zone`) and the projection of the stored theta_i. The sums run in
the order each provider's form was first written (``paper``: Kp e, Kd and Kp e + Kd w first, as
eq. (7) is printed; ``regressor``: the psi terms first) so that every number stays bit for bit;
the zero entries of the paper's psi add exact zeros.
"""

from __future__ import annotations

import numpy as np

from pinilc.control.base import (
    LAW_FAILED,
    LAW_OK,
    NEED_PSI,
    Controller,
    allocated_floats,
    base_parameter_count,
    base_parameters_of,
    regressor_rows,
)
from pinilc.control.joint_friction import (
    friction_count,
    friction_flags,
    friction_record_fields,
)
from pinilc.errors import InvalidParameterError
from pinilc.jit import jit, jit_inline
from pinilc.model import paper
from pinilc.model.paper import psi_entries
from pinilc.settings import NONNEG, POS, key
from pinilc.validation import as_vector, check_positive

#: the updates of theta (the scenario's ``adaptation``; ``P.variant`` is the index)
ADAPTATIONS = ("plain", "projection", "leakage", "deadzone")
PLAIN, PROJECTION, LEAKAGE, DEADZONE = range(len(ADAPTATIONS))
#: the psi providers (the scenario's ``psi`` once "auto" is resolved; ``P.psi`` is the index)
PSI_FORMS = ("paper", "regressor")
PSI_PAPER, PSI_REGRESSOR = range(len(PSI_FORMS))
#: columns of the paper's psi (3 x 4; column 4 multiplies zeta4 = 0)
PAPER_COLUMNS = 4


@jit_inline
def modify_previous(P, th, m):
    """theta_{i-1}(t_k) (its first m entries) as the robust update enters it into the law, in
    place: leakage (1 - gamma_l) theta or the projection onto the box (``P.variant``)."""
    if P.variant == LEAKAGE:
        for j in range(m):
            th[j] *= 1.0 - P.leak
    elif P.variant == PROJECTION:
        project(P, th, m)


@jit_inline
def project(P, th, m):
    """The first m entries of theta projected onto the box |theta_j| <= P.bound[j], in place."""
    for j in range(m):
        b = P.bound[j]
        th[j] = min(max(th[j], -b), b)


@jit_inline
def in_dead_zone(P, ed, n):
    """True if the dead-zone update is selected and every |e'_j(t_k)| < delta_j."""
    if P.variant != DEADZONE:
        return False
    for i in range(n):
        if not abs(ed[i]) < P.dz[i]:
            return False
    return True


@jit_inline
def paper_psi(P, W, up, n, m, y):
    """The closed-form psi of eq. (2) (3 x 4, row-major) into ``y``; psi13 of the measured
    direction from the record (:func:`pinilc.model.paper.psi13`)."""
    q, v = W.q, W.v
    for j in range(n * m):
        y[j] = 0.0
    p21, p22, p31 = psi_entries(q[2], v[1], v[2])
    y[2] = P.psi13[0] if up else P.psi13[1]
    y[m] = p21
    y[m + 1] = p22
    y[2 * m] = p31


#: Y_cb of the nominal model in command units, then the friction columns: the regressor
#: laws' one definition (:func:`pinilc.control.base.regressor_rows`)
regressor_psi = regressor_rows


@jit
def law(P, k, W, up, lam, mem_prev, mem, state, nom):
    """Eq. (7) in affine-plus-sign form (module docstring); ``ls`` holds psi (n x m,
    row-major), then the dead-zone flag."""
    e, ed, tau0, K, s, ls = W.e, W.ed, W.tau0, W.K, W.s, W.ls
    n = P.n
    m = P.p
    th = mem_prev[k]
    # theta_{i-1}(t_k) entering the law, modified in place for leakage / projection: the row
    # is read only here in this trial and is overwritten by commit() in the next one
    modify_previous(P, th, m + 1)
    printed = P.psi == PSI_PAPER
    if printed:
        paper_psi(P, W, up, n, m, ls)
    else:
        regressor_psi(P, W, lam, nom, n, m, ls)
    inside = in_dead_zone(P, ed, n)
    ls[n * m] = 1.0 if inside else 0.0
    for i in range(n):
        acc = P.kp[i] * e[i] if printed else 0.0
        for j in range(m):
            acc += ls[i * m + j] * th[j]
        tau0[i] = acc if printed else P.kp[i] * e[i] + acc
    # K = Kd + psi Gamma_{1:m} psi^T; inside the dead zone K = Kd (no learning)
    for i in range(n):
        for j in range(i, n):
            acc = P.kd[i] if printed and i == j else 0.0
            if not inside:
                for a in range(m):
                    acc += ls[i * m + a] * P.gp[a] * ls[j * m + a]
            if i == j and not printed:
                acc += P.kd[i]
            K[i, j] = acc
            K[j, i] = acc
    ths = th[m]
    for i in range(n):
        s[i] = ths
    if inside:
        state[0] += 1.0
        gamma = 0.0
    else:
        gamma = P.gp[m]
    if ths < 0.0:
        return gamma, LAW_FAILED, ths
    return gamma, LAW_OK, 0.0


@jit
def commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom):
    """theta_i(t_k) = theta_{i-1}(t_k) + Gamma phi^T w into ``mem[k]`` (theta_{i-1} inside the
    dead zone; then projected for ``projection``) and the command of eq. (7) into ``u``, which
    is the affine-plus-sign form :func:`law` gave the step."""
    e, w, sigma, ls, u = W.e, W.w, W.sigma, W.ls, W.u
    n = P.n
    m = P.p
    th = mem_prev[k]
    new = mem[k]
    inside = ls[n * m] != 0.0
    for a in range(m):
        if inside:
            new[a] = th[a]
        else:
            ytw = 0.0
            for i in range(n):
                ytw += ls[i * m + a] * w[i]
            new[a] = th[a] + P.gp[a] * ytw
    if inside:
        new[m] = th[m]
    else:
        acc = 0.0
        for i in range(n):
            acc += sigma[i] * w[i]
        new[m] = th[m] + P.gp[m] * acc
    printed = P.psi == PSI_PAPER
    for i in range(n):
        acc = P.kp[i] * e[i] + P.kd[i] * w[i]
        if not printed:
            acc += sigma[i] * new[m]
        for a in range(m):
            acc += ls[i * m + a] * new[a]
        if printed:
            acc += sigma[i] * new[m]
        u[i] = acc
    if P.variant == PROJECTION:
        project(P, new, m + 1)


def _uniform(value, count):
    """``value`` as ``count`` numbers: one number, or equal numbers, repeated; else as given
    (the caller checks the length)."""
    a = np.atleast_1d(np.asarray(value, dtype=float))
    if a.ndim == 1 and a.size >= 1 and np.all(a == a[0]):
        return np.full(count, a[0])
    return a


#: the settings of eq. (7)'s theta update, shared by the laws that adapt theta (and Gamma's
#: sign gain by the regressor ILC): the scenario's [controller] table
ADAPTATION_SETTINGS = {
    "gamma": key(
        (15.0, 15.0, 15.0, 15.0, 15.0), "list", "diagonal of Gamma, the learning gain of theta "
        "in eq. (7) (§III.B: 15 x 5; with psi = 'regressor' one per base parameter plus the sign "
        "gain last)", **NONNEG),
    "adaptation": key(
        "plain", "str", "update of theta in eq. (7): 'plain' as printed, or a robust variant: "
        "'projection' onto the box theta_bound, 'leakage' (forgetting factor), 'deadzone' (no "
        "update while every |e'_j| < deadzone_j); see pinilc.control.robust_adaptive_ilc",
        choices=ADAPTATIONS),
    "theta_bound": key(
        (100.0, 100.0, 100.0, 100.0, 100.0), "list", "box |theta_j| <= theta_bound_j of "
        "adaptation = 'projection' (units of theta_j)", **POS),
    "leakage": key(
        0.0, "float", "forgetting factor of adaptation = 'leakage': theta_i = (1 - leakage) "
        "theta_{i-1} + Gamma phi^T e'", low=0.0, high=1.0, high_open=True),
    "deadzone": key(
        (0.0, 0.0, 0.0), "joints", "dead-zone widths of adaptation = 'deadzone' on |e'_j| (joint "
        "1 in the coordinate's units/s, joints 2-3 in rad/s)", unit="coordinate units/s",
        **NONNEG),
}


class AdaptiveILC(Controller):
    """Eq. (7) with diagonal Kp, Kd and Gamma, psi from either provider (module docstring).

    Parameters
    ----------
    kp, kd : sequence of n floats
        Kp, Kd diagonals (the paper: 10).
    gamma : float or sequence of m + 1 floats
        Gamma diagonal, each >= 0: one per column of psi, the sign gain last (the paper: 15;
        m = 4 for the closed form, the number of base parameters for the regressor).
    model : pinilc.model.plant.Plant
        The nominal model: its psi13 (closed form) or its robot's base parameters (regressor).
    adaptation : {"plain", "projection", "leakage", "deadzone"}
        The update of theta (:mod:`pinilc.control.robust_adaptive_ilc`).
    theta_bound : float or sequence of m + 1 floats, optional
        Box half-widths b_j > 0 of ``projection`` [units of theta_j].
    leakage : float, optional
        Forgetting factor gamma_l in [0, 1) of ``leakage`` [-].
    deadzone : float or sequence of n floats, optional
        Widths delta_j >= 0 of ``deadzone`` [coordinate units/s].
    psi : {"paper", "regressor"}
        The psi provider (the closed form needs the paper's arm).
    base : pinilc.model.regressor.BaseParameters, optional
        Precomputed base parameters of Y_c (regressor form).
    friction_columns : {"none", "viscous", "coulomb", "both"}
        Joint friction columns appended to psi (regressor form only;
        :mod:`pinilc.control.joint_friction`): theta gains one entry per column, and gamma
        and theta_bound one entry each.
    friction_width : float
        The Coulomb column's smooth-sign width w > 0 [coordinate units/s].
    """

    name = "adaptive_ilc"
    switching = True
    records_theta = True
    state_size = 1
    #: the provider this class always uses (None: the ``psi`` argument, default "paper")
    psi_fixed = None
    adapts_theta = True

    @classmethod
    def extends_regressor(cls, scenario) -> bool:
        """The regressor form has one (psi = Y_cb); the paper's closed form does not."""
        return (cls.psi_fixed or scenario.psi_form) == "regressor"

    def __init__(self, kp, kd, gamma, model, adaptation: str = "plain", theta_bound=100.0,
                 leakage: float = 0.0, deadzone=0.0, psi: str | None = None, base=None,
                 friction_columns: str = "none", friction_width: float = 0.01):
        psi = (self.psi_fixed or "paper") if psi is None else psi
        if psi not in PSI_FORMS:
            raise InvalidParameterError("psi", psi, "one of " + ", ".join(PSI_FORMS), self.name)
        if psi == "paper" and not hasattr(model.arm, "parameters"):
            raise InvalidParameterError("psi", psi, "'regressor' on a robot other than the "
                                        "paper's (the closed form is its arm's)", self.name)
        self.psi_form = psi
        self.psi = PSI_FORMS.index(psi)
        self._set_pd_gains(kp, kd, model.n)
        self.model = model
        self.fric = friction_flags(friction_columns)
        if self.fric and psi == "paper":
            raise InvalidParameterError("friction_columns", friction_columns, "'none' with the "
                                        "paper's closed-form psi (the columns extend the "
                                        "regressor: psi = 'regressor')", self.name)
        self.friction_columns = friction_columns
        self.friction_width = check_positive("friction_width", friction_width,
                                             context=self.name)
        if psi == "paper":
            self.base = None
            self.n_params = PAPER_COLUMNS
        else:
            self.base = base_parameters_of(model) if base is None else base
            #: the base parameters, then the friction columns (joint_friction)
            self.n_params = self.base.rank + friction_count(friction_columns, model.n)
            #: true base parameters of the nominal model (the constant factors theta learns)
            self.nominal_parameters = self.base.project(model.arm.inertial_parameters())
        p1 = self.n_params + 1
        g = as_vector("gamma", _uniform(gamma, p1), p1)
        if np.any(g < 0):
            raise InvalidParameterError("gamma", g.tolist(),
                                        f"{p1} numbers >= 0 (the diagonal of Gamma)")
        self.gamma = [float(x) for x in g]
        if adaptation not in ADAPTATIONS:
            raise InvalidParameterError("adaptation", adaptation,
                                        "one of " + ", ".join(ADAPTATIONS), self.name)
        self.adaptation = adaptation
        self.variant = ADAPTATIONS.index(adaptation)
        b = as_vector("theta_bound", _uniform(theta_bound, p1), p1)
        if np.any(~(b > 0)):
            raise InvalidParameterError("theta_bound", b.tolist(), f"{p1} numbers > 0")
        self.theta_bound = b
        lk = float(leakage)
        if not 0.0 <= lk < 1.0:
            raise InvalidParameterError("leakage", leakage, "a number in [0, 1)")
        self.leakage = lk
        dz = as_vector("deadzone", _uniform(deadzone, self.n), self.n)
        if np.any(~(dz >= 0)):
            raise InvalidParameterError("deadzone", dz.tolist(), f"{self.n} numbers >= 0")
        self.deadzone = [float(x) for x in dz]

    @classmethod
    def from_scenario(cls, scenario, model):
        """Eq. (7) with the scenario's gains, its ``adaptation`` update and ``psi`` form."""
        n = model.n
        return cls(scenario.per_joint("kp", n), scenario.per_joint("kd", n), scenario.gamma,
                   model, scenario.adaptation, theta_bound=scenario.theta_bound,
                   leakage=scenario.leakage, deadzone=scenario.per_joint("deadzone", n),
                   psi=cls.psi_fixed or scenario.psi_form,
                   friction_columns=scenario.friction_columns,
                   friction_width=scenario.friction_width)

    @classmethod
    def memory_floats(cls, n_steps: int, scenario) -> int:
        """theta_{i-1}(t) and theta_i(t) on the grid (m + 1 entries each) and the state."""
        form = cls.psi_fixed or scenario.psi_form
        m = PAPER_COLUMNS if form == "paper" else (
            base_parameter_count(scenario)
            + friction_count(scenario.friction_columns, scenario.n_joints))
        return allocated_floats(n_steps, m + 1, cls.state_size)

    @classmethod
    def failure_text(cls, value):
        return f"theta_5 = {value} < 0: the switching gain must be >= 0"

    @property
    def needs(self):
        """The regressor form needs Y_cb each step (NEED_PSI); the closed form nothing."""
        return NEED_PSI if self.psi == PSI_REGRESSOR else 0

    @property
    def memory_width(self):
        """theta: one entry per column of psi and the sign gain."""
        return self.n_params + 1

    @property
    def columns(self) -> list[int]:
        """Columns of Pinocchio's regressor kept as the base parameters (regressor form; None
        for the closed form)."""
        return None if self.base is None else list(self.base.independent)

    @property
    def theta_prev(self):
        """theta_{i-1}(t) on the grid (the previous trial's memory)."""
        return self.mem_prev

    @property
    def theta(self):
        """theta_i(t) on the grid (written during the trial)."""
        return self.mem

    @property
    def steps_inside(self) -> int:
        """Steps of the current (or last) trial spent inside the dead zone."""
        return int(self.state[0])

    def begin_trial(self, iteration):
        super().begin_trial(iteration)
        self.state[0] = 0.0

    def psi13(self, lam: float) -> float:
        """psi13 of the nominal model for this Lambda (:func:`pinilc.model.paper.psi13`)."""
        m = self.model
        return paper.psi13(m.arm.parameters, m.screw, m.coordinate, lam=lam)

    @classmethod
    def record_fields(cls, fields, n, w, c):
        """The PD gains, the update's ``variant`` and ``psi`` provider, the friction columns
        (:func:`~pinilc.control.joint_friction.friction_record_fields`), Gamma ``gp`` (c + 1),
        ``psi13`` of both directions and the robust updates' ``bound``, ``leak``, ``dz``."""
        super().record_fields(fields, n, w, c)
        fields.add("variant", "i8")  # eq. (7)'s update (index in ADAPTATIONS)
        fields.add("psi", "i8")      # eq. (7)'s psi provider (index in PSI_FORMS)
        friction_record_fields(fields)
        fields.add("gp", "f8", (c + 1,))  # Gamma diagonal: one per column of psi, sign at p
        fields.add("psi13", "f8", (2,))   # psi13 of eq. (2) for the measured direction up / down
        fields.add("bound", "f8", (c + 1,))  # projection box half-widths
        fields.add("leak", "f8")          # leakage factor
        fields.add("dz", "f8", (n,), (w,))   # dead-zone widths

    def _fill(self, fields, plant):
        super()._fill(fields, plant)
        p1 = self.n_params + 1
        bound = np.zeros(max(5, p1))
        bound[:p1] = self.theta_bound
        fields.update(gp=self.gamma, variant=self.variant, psi=self.psi, bound=bound,
                      leak=self.leakage, dz=self.deadzone, fric=self.fric,
                      fwidth=self.friction_width)
        if self.psi == PSI_PAPER:
            # psi13 for the nominal model's Lambda of each direction (the law is told the
            # direction; it never sees the simulated plant's Lambdas)
            m = self.model
            fields.update(psi13=[self.psi13(m.lambda_up), self.psi13(m.lambda_down)])


__all__ = ["ADAPTATIONS", "ADAPTATION_SETTINGS", "AdaptiveILC", "DEADZONE", "LEAKAGE",
           "PAPER_COLUMNS", "PLAIN",
           "PROJECTION", "PSI_FORMS", "PSI_PAPER", "PSI_REGRESSOR", "commit", "in_dead_zone",
           "law", "modify_previous", "paper_psi", "project", "regressor_psi"]
