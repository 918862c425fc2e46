"""Classical PD-type (Arimoto) iterative learning control with current-trial PD feedback.

    u_i(t) = Kp e_i(t) + Kd e'_i(t) + v_i(t),      v_{i+1}(t) = v_i(t) + L e'_i(t) + P e_i(t),

v_1 = 0 (Arimoto, Kawamura & Miyazaki, 1984, D-type update, plus the optional P term). The
learned feed-forward v is stored on the integration grid; set kp = kd = 0 for the pure
open-loop Arimoto law (which cannot hold joint 1 against gravity in the first trial).
"""

from __future__ import annotations

from pinilc.control.base import LAW_OK, FeedforwardILC, diagonal_gain
from pinilc.jit import jit
from pinilc.validation import as_vector


@jit
def law(P, k, W, up, lam, mem_prev, mem, state, nom):
    """tau0 = Kp e + v_i(t_k), K = Kd."""
    e, tau0, K, s = W.e, W.tau0, W.K, W.s
    n = P.n
    ff = mem_prev[k]
    for i in range(n):
        tau0[i] = P.kp[i] * e[i] + ff[i]
        s[i] = 0.0
    diagonal_gain(P.kd, n, K)
    return 0.0, LAW_OK, 0.0


@jit
def commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom):
    """v_{i+1}(t_k) = v_i(t_k) + L w + P e; u = tau0 + Kd w."""
    e, w, tau0, u = W.e, W.w, W.tau0, W.u
    ff = mem_prev[k]
    nxt = mem[k]
    for j in range(P.n):
        nxt[j] = ff[j] + P.L[j] * w[j] + P.Pg[j] * e[j]
        u[j] = tau0[j] + P.kd[j] * w[j]


class ArimotoILC(FeedforwardILC):
    """PD feedback + D-type (optionally PD-type) learned feed-forward."""

    name = "arimoto_ilc"

    def __init__(self, kp, kd, learning_gain, position_gain=None):
        self._set_pd_gains(kp, kd)
        if position_gain is None:
            position_gain = [0.0] * self.n
        self.L = [float(x) for x in as_vector("ilc_learning_gain", learning_gain, self.n)]
        self.P = [float(x) for x in as_vector("ilc_position_gain", position_gain, self.n)]

    @classmethod
    def from_scenario(cls, scenario, model):
        n = model.n
        return cls(scenario.per_joint("kp", n), scenario.per_joint("kd", n),
                   scenario.per_joint("ilc_learning_gain", n),
                   scenario.per_joint("ilc_position_gain", n))

    @property
    def ff(self):
        """v_i(t) used in the current trial."""
        return self.mem_prev

    def _fill(self, fields, plant):
        super()._fill(fields, plant)
        fields.update(L=self.L, Pg=self.P)
