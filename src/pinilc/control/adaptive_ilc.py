"""The paper's adaptive iterative learning controller, eq. (7), and its robust updates.

    tau_i(t)   = Kp e_i(t) + Kd e'_i(t) + phi(q_i, q'_i, e'_i) theta_i(t)
    theta_i(t) = theta_{i-1}(t) + Gamma phi^T(q_i, q'_i, e'_i) e'_i(t),      theta_1 = 0 ... (*)
    phi        = [psi(q, q'), sgn(e')]   (3 x 5)

with psi from the linear parameterisation G + C(q, q') q'_d = psi(q, q') zeta(t)^T of eq. (2)
(:func:`pinilc.model.paper.psi_entries`), theta stored on the integration grid and carried
from trial to trial.

(*) Read literally, theta_i(t) in the control law already contains the current error e'_i(t)
(Tayebi's 2004 current-iteration law). Substituting it, the command is
``Kp e + Kd e' + phi theta_{i-1} + phi Gamma phi^T e'`` -- affine in e' plus the switching terms
sgn(e') theta_{i-1,5} and gamma_5 sgn(e') |e'|_1 -- which is the form the simulator's implicit
step solves exactly. theta_1 = 0 is read as theta_0(t) = 0, so the first trial already adapts.

:func:`law` and :func:`commit` are the one definition of eq. (7) (numba; both engines run
them). ``P.variant`` selects the robust updates of
:mod:`pinilc.control.robust_adaptive_ilc` (0 = eq. (7) as printed).
"""

from __future__ import annotations

import numpy as np

from pinilc.control.base import LAW_FAILED, LAW_OK, Controller
from pinilc.errors import InvalidParameterError
from pinilc.jit import jit, jit_inline
from pinilc.model.paper import psi_entries
from pinilc.validation import as_vector

#: the variants of the update (P.variant)
PLAIN, PROJECTION, LEAKAGE, DEADZONE = 0, 1, 2, 3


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


@jit
def law(P, k, W, up, lam, mem_prev, mem, state, nom):
    """Eq. (7) in affine-plus-sign form (module docstring); ls[0:4] = psi, ls[4] = in zone."""
    e, ed, q, v, tau0, K, s, ls = W.e, W.ed, W.q, W.v, W.tau0, W.K, W.s, W.ls
    th = mem_prev[k]
    # theta_{i-1}(t_k) entering the law, modified in place for leakage / projection: the row
    # is read only here in this trial and is overwritten by commit() in the next one
    modify_previous(P, th, 5)
    p13 = P.psi13[0] if up else P.psi13[1]
    p21, p22, p31 = psi_entries(q[2], v[1], v[2])
    ls[0], ls[1], ls[2], ls[3] = p13, p21, p22, p31
    kp, kd, G = P.kp, P.kd, P.gam
    th0, th1, th2, th4 = th[0], th[1], th[2], th[4]
    tau0[0] = kp[0] * e[0] + p13 * th2
    tau0[1] = kp[1] * e[1] + p21 * th0 + p22 * th1
    tau0[2] = kp[2] * e[2] + p31 * th0
    inside = (P.variant == DEADZONE and abs(ed[0]) < P.dz[0] and abs(ed[1]) < P.dz[1]
              and abs(ed[2]) < P.dz[2])
    ls[4] = 1.0 if inside else 0.0
    for i in range(3):
        for j in range(3):
            K[i, j] = 0.0
    gamma = G[4]
    if inside:
        # no learning inside the dead zone: the command is Kp e + Kd e' + phi theta_{i-1}
        state[0] += 1.0
        K[0, 0], K[1, 1], K[2, 2] = kd[0], kd[1], kd[2]
        gamma = 0.0
    else:
        # K = Kd + psi Gamma_{1:4} psi^T (block diagonal: joint 1 | joints 2-3)
        k23 = G[0] * p21 * p31
        K[0, 0] = kd[0] + G[2] * p13 * p13
        K[1, 1] = kd[1] + G[0] * p21 * p21 + G[1] * p22 * p22
        K[1, 2] = k23
        K[2, 1] = k23
        K[2, 2] = kd[2] + G[0] * p31 * p31
    s[0] = th4
    s[1] = th4
    s[2] = th4
    if th4 < 0.0:
        return gamma, LAW_FAILED, th4
    return gamma, LAW_OK, 0.0


@jit
def commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom):
    """theta_i(t_k) into ``mem[k]`` and the command of eq. (7) into ``u``."""
    e, w, sigma, ls, u = W.e, W.w, W.sigma, W.ls, W.u
    p13, p21, p22, p31 = ls[0], ls[1], ls[2], ls[3]
    th = mem_prev[k]
    kp, kd, G = P.kp, P.kd, P.gam
    new = mem[k]
    if ls[4] != 0.0:
        for j in range(5):
            new[j] = th[j]
        u[0] = kp[0] * e[0] + kd[0] * w[0] + p13 * th[2] + sigma[0] * th[4]
        u[1] = kp[1] * e[1] + kd[1] * w[1] + p21 * th[0] + p22 * th[1] + sigma[1] * th[4]
        u[2] = kp[2] * e[2] + kd[2] * w[2] + p31 * th[0] + sigma[2] * th[4]
        return
    # phi^T w with phi = [psi, sigma]
    r1 = p21 * w[1] + p31 * w[2]
    r2 = p22 * w[1]
    r3 = p13 * w[0]
    r5 = sigma[0] * w[0] + sigma[1] * w[1] + sigma[2] * w[2]
    n0 = th[0] + G[0] * r1
    n1 = th[1] + G[1] * r2
    n2 = th[2] + G[2] * r3
    n4 = th[4] + G[4] * r5
    u[0] = kp[0] * e[0] + kd[0] * w[0] + p13 * n2 + sigma[0] * n4
    u[1] = kp[1] * e[1] + kd[1] * w[1] + p21 * n0 + p22 * n1 + sigma[1] * n4
    u[2] = kp[2] * e[2] + kd[2] * w[2] + p31 * n0 + sigma[2] * n4
    new[0], new[1], new[2], new[3], new[4] = n0, n1, n2, th[3], n4
    if P.variant == PROJECTION:
        project(P, new, 5)


class AdaptiveILC(Controller):
    """Eq. (7) with diagonal Kp, Kd and Gamma.

    Parameters
    ----------
    kp, kd : sequence of 3 floats
        Kp, Kd diagonals (the paper: 10).
    gamma : sequence of 5 floats
        Gamma diagonal (the paper: 15), each >= 0.
    model : pinilc.model.plant.Plant
        Nominal model: only its psi13 = G1 / M (g r Lambda) is used.
    """

    name = "adaptive_ilc"
    switching = True
    memory_width = 5
    state_size = 1
    records_theta = True
    variant = PLAIN

    def __init__(self, kp, kd, gamma, model):
        self._set_pd_gains(kp, kd)
        g = as_vector("gamma", gamma, 5)
        if np.any(g < 0):
            raise InvalidParameterError("gamma", g.tolist(),
                                        "five numbers >= 0 (the diagonal of Gamma)")
        self.gamma = [float(x) for x in g]
        self.model = model

    @classmethod
    def from_scenario(cls, scenario, model):
        """Eq. (7) with the scenario's gains (``make_controller`` picks
        :class:`~pinilc.control.robust_adaptive_ilc.RobustAdaptiveILC` for a robust update)."""
        return cls(scenario.per_joint("kp", 3), scenario.per_joint("kd", 3),
                   scenario.per_entry("gamma", 5, "the diagonal of Gamma"), model)

    @property
    def theta_prev(self):
        """theta_{i-1}(t) on the grid (the previous trial's memory)."""
        return self.mem_prev

    @property
    def theta(self):
        """theta_i(t) on the grid (written during the trial)."""
        return self.mem

    def psi13(self, lam: float) -> float:
        """G1 / M of the nominal model for this Lambda."""
        m = self.model
        return m.joint1_gravity(lam) / m.total_mass

    def _fill(self, fields, plant):
        super()._fill(fields, plant)
        # psi13 for the plant's Lambda of each direction (the law is told the direction)
        fields.update(gam=self.gamma, variant=self.variant,
                      psi13=[self.psi13(plant.lambda_up), self.psi13(plant.lambda_down)])
