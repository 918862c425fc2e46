"""Classical PD-type (Arimoto) iterative learning control with current-trial PD feedback.

    u_i(t) = Kp e_i(t) + Kd e'_i(t) + v_i(t),      v_{i+1}(t) = v_i(t) + L e'_i(t) + P e_i(t),

v_1 = 0 (Arimoto, Kawamura & Miyazaki, 1984, D-type update, plus the optional P term). The
learned feed-forward v is stored on the integration grid; set kp = kd = 0 for the pure
open-loop Arimoto law (which cannot hold joint 1 against gravity in the first trial).
"""

from __future__ import annotations

from pinilc.control.base import FeedforwardILC, feedforward_law
from pinilc.jit import jit
from pinilc.settings import NONNEG, key
from pinilc.validation import as_vector

#: tau0 = Kp e + v_i(t_k), K = Kd (the feed-forward ILC's law, shared)
law = feedforward_law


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
    settings = {
        "ilc_learning_gain": key(
            (10.0, 10.0, 10.0), "joints", "Arimoto ILC gain L on e' (baseline arimoto_ilc)",
            **NONNEG),
    }

    def __init__(self, kp, kd, learning_gain, position_gain=None):
        self._set_pd_gains(kp, kd)
        if position_gain is None:
            position_gain = [0.0] * self.n
        self.L = [float(x) for x in as_vector("ilc_learning_gain", learning_gain, self.n)]
        self.P = [float(x) for x in as_vector("ilc_position_gain", position_gain, self.n)]
        self.learning_gain = self.P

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

    @classmethod
    def record_fields(cls, fields, n, w, c):
        """The PD gains, ``Pg`` and the D-type gain ``L`` (n per joint)."""
        super().record_fields(fields, n, w, c)
        fields.add("L", "f8", (n,), (w,))

    def _fill(self, fields, plant):
        super()._fill(fields, plant)
        fields.update(L=self.L)
