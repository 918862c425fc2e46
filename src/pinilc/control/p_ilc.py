"""P-type iterative learning control with a Q-filter, on PD feedback.

    u_i(t)     = Kp e_i(t) + Kd e'_i(t) + v_i(t),
    v_{i+1}(t) = Q[v_i(t) + L_p e_i(t)],          v_1 = 0,

the learning on the position error e (P-type; Arimoto's D-type learns on e', see
:mod:`pinilc.control.arimoto_ilc`) with the learning gain L_p = ``ilc_position_gain`` per joint
and Q the zero-phase first-order low pass of ``q_filter_cutoff`` that the simulator applies to
every learning memory between trials (:func:`pinilc.sim.servo.q_filter`; 0 = Q = 1). The
Q-filter trades the final error for robustness: with Q < 1 the learnt v stays bounded where the
unfiltered update would amplify what it cannot invert (Bristow, Tharayil & Alleyne, IEEE CSM
26(3), 2006). v is stored on the integration grid.

This module is the worked example of "Adding a law" in ``docs/architecture.md``: a numba
``law`` / ``commit`` pair and one class; its registry line is in :mod:`pinilc.control`.
"""

from __future__ import annotations

from pinilc.control.base import LAW_OK, FeedforwardILC, diagonal_gain
from pinilc.jit import jit
from pinilc.validation import as_vector


@jit
def law(P, k, W, up, lam, mem_prev, mem, state, nom):
    """tau0 = Kp e + v_i(t_k), K = Kd, no switching."""
    e, tau0, K, s = W.e, W.tau0, W.K, W.s
    v = mem_prev[k]
    for i in range(P.n):
        tau0[i] = P.kp[i] * e[i] + v[i]
        s[i] = 0.0
    diagonal_gain(P.kd, P.n, K)
    return 0.0, LAW_OK, 0.0


@jit
def commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom):
    """v_{i+1}(t_k) = v_i(t_k) + L_p e(t_k) (Q follows between trials); u = tau0 + Kd w."""
    for j in range(P.n):
        mem[k, j] = mem_prev[k, j] + P.Pg[j] * W.e[j]
        W.u[j] = W.tau0[j] + P.kd[j] * W.w[j]


class PILC(FeedforwardILC):
    """PD feedback plus a P-type learned feed-forward (module docstring).

    Parameters
    ----------
    kp, kd : sequence of n floats
        Kp, Kd diagonals [command units per coordinate unit (per unit/s)].
    learning_gain : sequence of n floats
        L_p >= 0 [command units per coordinate unit] (key ``ilc_position_gain``).
    """

    name = "p_ilc"

    def __init__(self, kp, kd, learning_gain):
        self._set_pd_gains(kp, kd)
        self.learning_gain = [float(x) for x in
                              as_vector("ilc_position_gain", learning_gain, self.n)]

    @classmethod
    def from_scenario(cls, scenario, model):
        n = model.n
        return cls(scenario.per_joint("kp", n), scenario.per_joint("kd", n),
                   scenario.per_joint("ilc_position_gain", n))

    def _fill(self, fields, plant):
        super()._fill(fields, plant)
        fields.update(Pg=self.learning_gain)


__all__ = ["PILC", "commit", "law"]
