"""P-type iterative learning control with a Q-filter, on PD feedback.

    u_i(t)     = Kp e_i(t) + Kd e'_i(t) + v_i(t),
    v_{i+1}(t) = Q[v_i(t) + L_p e_i(t)],          v_1 = 0,

the learning on the position error e (P-type; Arimoto's D-type learns on e', see
:mod:`pinilc.control.arimoto_ilc`) with the learning gain L_p = ``ilc_position_gain`` per joint
and Q the zero-phase first-order low pass of ``q_filter_cutoff`` that the simulator applies to
every learning memory between trials (:func:`pinilc.sim.kernel.servo.q_filter`; 0 = Q = 1). The
Q-filter trades the final error for robustness: with Q < 1 the learnt v stays bounded where the
unfiltered update would amplify what it cannot invert (Bristow, Tharayil & Alleyne, IEEE CSM
26(3), 2006). v is stored on the integration grid.

This module is the worked example of "Adding a law" in ``docs/architecture.md``: one class
and a numba ``commit``, composed from the shared pieces (the law :func:`~pinilc.control.base.
feedforward_law`, the command :func:`~pinilc.control.base.feedforward_command`, the PD gains and
the P-type learning gain ``ilc_position_gain`` of :class:`~pinilc.control.base.FeedforwardILC`);
its registry line is in :mod:`pinilc.control`.
"""

from __future__ import annotations

from pinilc.control.base import FeedforwardILC, feedforward_command, feedforward_law
from pinilc.jit import jit
from pinilc.validation import as_vector

#: tau0 = Kp e + v_i(t_k), K = Kd, no switching (the feed-forward ILC's law, shared)
law = feedforward_law


@jit
def commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom):
    """v_{i+1}(t_k) = v_i(t_k) + L_p e(t_k) (Q follows between trials); u = tau0 + Kd w."""
    for j in range(P.n):
        mem[k, j] = mem_prev[k, j] + P.Pg[j] * W.e[j]
    feedforward_command(P, W, P.n)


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


__all__ = ["PILC", "commit", "law"]
