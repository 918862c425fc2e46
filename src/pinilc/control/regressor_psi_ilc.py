"""Eq. (7) for any robot: psi from the joint-torque regressor instead of the hand derivation.

The paper writes G(q) + C(q, q') q'_d = psi(q, q') zeta(t) (eq. (2)) by hand for its arm. For
any robot the same term is linear in the base inertial parameters p through Pinocchio's
regressor (:func:`pinilc.model.robot.coriolis_regressor`, by polarisation):

    C(q, q') q'_d + G(q) = Y_c(q, q', q'_d) pi = Y_cb(q, q', q'_d) p,

so eq. (7) becomes, with phi = [Y_cb, sgn(e')] (n x (p + 1)),

    tau_i(t)   = Kp e + Kd e' + phi theta_i(t),
    theta_i(t) = theta_{i-1}(t) + Gamma phi^T e'_i(t),          theta_0 = 0,

read as the paper's (current-iteration, Tayebi 2004), i.e. in the affine-plus-sign form

    tau0 = Kp e + Y_cb theta_{i-1,1:p},  K = Kd + Y_cb Gamma_p Y_cb^T,
    s_j = theta_{i-1,p+1},               gamma = Gamma_{p+1},

which the implicit step solves exactly (K symmetric positive definite). The base parameters are
those of the full regressor (:func:`pinilc.model.regressor.arm_base_parameters` for the paper's
arm, :func:`~pinilc.model.regressor.robot_base_parameters` otherwise): the linear relations
that make a column of Y dependent hold at every (q, q', q''), hence for Y_c, which is made of
Y at q'' = 0, so C q'_d + G = Y_c[:, base] p exactly (a parameter Y_c does not see -- none on
the paper's arm -- keeps theta_j = 0). Both engines supply Y_cb each step: Pinocchio's
regressor polarised, or the generated regressor polarised (the compiled engine). The screw
joint's row
of Y_cb is a nut force; it is divided by F / u (command units), as in the regressor ILC. The
robust updates (``adaptation``: projection, leakage, dead zone) act as in
:mod:`pinilc.control.adaptive_ilc`. The engine supplies Y_cb each step
(:data:`~pinilc.control.base.NEED_PSI`). On the paper's arm the five base parameters (M, ZZ2R,
MX3, MY3, ZZ3) play the role of zeta's constant factors; theta is time-varying, as in the
paper.
"""

from __future__ import annotations

import numpy as np

from pinilc.control.adaptive_ilc import (
    DEADZONE,
    LEAKAGE,
    PLAIN,
    PROJECTION,
    modify_previous,
    project,
)
from pinilc.control.base import LAW_FAILED, LAW_OK, NEED_PSI, Controller, command_gain
from pinilc.errors import InvalidParameterError
from pinilc.jit import jit
from pinilc.model.regressor import arm_base_parameters, robot_base_parameters
from pinilc.validation import as_vector

_VARIANTS = {"plain": PLAIN, "projection": PROJECTION, "leakage": LEAKAGE, "deadzone": DEADZONE}


@jit
def law(P, k, W, up, lam, mem_prev, mem, state, nom):
    """Affine-plus-sign form (module docstring); ls holds Y_cb in command units (row-major),
    then the dead-zone flag."""
    e, ed, tau0, K, s, ls = W.e, W.ed, W.tau0, W.K, W.s, W.ls
    n = P.n
    npar = P.gp.shape[0] - 1
    th = mem_prev[k]
    modify_previous(P, th, npar + 1)
    g = command_gain(P, lam)
    for i in range(n):
        for j in range(npar):
            y = nom.Y[i, j]
            ls[i * npar + j] = y / g if i == P.tj else y
    inside = P.variant == DEADZONE
    if inside:
        for i in range(n):
            if abs(ed[i]) >= P.dz[i]:
                inside = False
    ls[n * npar] = 1.0 if inside else 0.0
    for i in range(n):
        acc = 0.0
        for j in range(npar):
            acc += ls[i * npar + j] * th[j]
        tau0[i] = P.kp[i] * e[i] + acc
    for i in range(n):
        for j in range(i, n):
            acc = 0.0
            if not inside:
                for a in range(npar):
                    acc += ls[i * npar + a] * P.gp[a] * ls[j * npar + a]
            if i == j:
                acc += P.kd[i]
            K[i, j] = acc
            K[j, i] = acc
    ths = th[npar]
    for i in range(n):
        s[i] = ths
    if inside:
        state[0] += 1.0
        gamma = 0.0
    else:
        gamma = P.gp[npar]
    if ths < 0.0:
        return gamma, LAW_FAILED, ths
    return gamma, LAW_OK, 0.0


@jit
def commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom):
    """theta_i(t_k) into ``mem[k]`` and the command."""
    e, w, sigma, ls, u = W.e, W.w, W.sigma, W.ls, W.u
    n = P.n
    npar = P.gp.shape[0] - 1
    th = mem_prev[k]
    new = mem[k]
    inside = ls[n * npar] != 0.0
    for a in range(npar):
        if inside:
            new[a] = th[a]
        else:
            ytw = 0.0
            for i in range(n):
                ytw += ls[i * npar + a] * w[i]
            new[a] = th[a] + P.gp[a] * ytw
    if inside:
        new[npar] = th[npar]
    else:
        acc = 0.0
        for i in range(n):
            acc += sigma[i] * w[i]
        new[npar] = th[npar] + P.gp[npar] * acc
    if P.variant == PROJECTION:
        project(P, new, npar + 1)
    for i in range(n):
        acc = P.kp[i] * e[i] + P.kd[i] * w[i] + sigma[i] * new[npar]
        for a in range(npar):
            acc += ls[i * npar + a] * new[a]
        u[i] = acc


def _uniform(value, count):
    """``value`` as ``count`` numbers: one number, or equal numbers, repeated; else as given
    (the caller checks the length)."""
    a = np.atleast_1d(np.asarray(value, dtype=float))
    if a.ndim == 1 and a.size >= 1 and np.all(a == a[0]):
        return np.full(count, a[0])
    return a


class RegressorPsiILC(Controller):
    """Eq. (7) with psi from the regressor of C(q, q') q'_d + G(q) (module docstring).

    Parameters
    ----------
    kp, kd : sequence of n floats
        Kp, Kd diagonals.
    gamma : float or sequence of p + 1 floats
        Gamma diagonal: one per base parameter, the sign gain last (the paper: 15).
    model : pinilc.model.plant.Plant
        The nominal model (its robot gives the base parameters of Y_c).
    adaptation : str
        'plain' or a robust update ('projection', 'leakage', 'deadzone').
    theta_bound, leakage, deadzone
        As in :class:`~pinilc.control.robust_adaptive_ilc.RobustAdaptiveILC` (p + 1 bounds,
        n widths).
    base : pinilc.model.regressor.BaseParameters, optional
        Precomputed base parameters of Y_c.
    """

    name = "adaptive_ilc_regressor"
    switching = True
    needs = NEED_PSI
    records_theta = True
    state_size = 1

    def __init__(self, kp, kd, gamma, model, adaptation: str = "plain", theta_bound=100.0,
                 leakage: float = 0.0, deadzone=0.0, base=None):
        self._set_pd_gains(kp, kd, model.n)
        self.model = model
        if base is None:
            base = (arm_base_parameters(model.arm) if hasattr(model.arm, "parameters")
                    else robot_base_parameters(model.arm, "full"))
        self.base = base
        self.n_params = self.base.rank
        p1 = self.n_params + 1
        g = as_vector("gamma", _uniform(gamma, p1), p1)
        if np.any(g < 0):
            raise InvalidParameterError("gamma", g.tolist(), f"{p1} numbers >= 0")
        self.gamma = [float(x) for x in g]
        if adaptation not in _VARIANTS:
            raise InvalidParameterError("adaptation", adaptation, ", ".join(_VARIANTS))
        self.adaptation = adaptation
        self.variant = _VARIANTS[adaptation]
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
        #: true base parameters of the nominal model (the constant factors theta learns)
        self.nominal_parameters = self.base.project(model.arm.inertial_parameters())

    @classmethod
    def from_scenario(cls, scenario, model):
        n = model.n
        return cls(scenario.per_joint("kp", n), scenario.per_joint("kd", n), scenario.gamma,
                   model, scenario.adaptation, theta_bound=scenario.theta_bound,
                   leakage=scenario.leakage, deadzone=scenario.per_joint("deadzone", n))

    @property
    def memory_width(self):
        return self.n_params + 1

    @property
    def columns(self) -> list[int]:
        """Columns of Pinocchio's regressor kept as the base parameters."""
        return list(self.base.independent)

    @property
    def theta_prev(self):
        return self.mem_prev

    @property
    def theta(self):
        return self.mem

    def begin_trial(self, iteration):
        super().begin_trial(iteration)
        self.state[0] = 0.0

    def _fill(self, fields, plant):
        super()._fill(fields, plant)
        p1 = self.n_params + 1
        bound = np.zeros(max(5, p1))
        bound[:p1] = self.theta_bound
        fields.update(gp=self.gamma, variant=self.variant, bound=bound, leak=self.leakage,
                      dz=self.deadzone)
