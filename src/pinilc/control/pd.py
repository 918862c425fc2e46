"""Independent joint PD control: u = Kp e + Kd e' (paper §I's first baseline)."""

from __future__ import annotations

from pinilc.control.base import LAW_OK, GainController, commit_memoryless, pd_feedback
from pinilc.jit import jit


@jit
def law(P, k, W, up, lam, mem_prev, mem, state, nom):
    """tau0 = Kp e, K = Kd, no switching: :func:`~pinilc.control.base.pd_feedback` on no
    feed-forward."""
    for i in range(P.n):
        W.tau0[i] = 0.0
    pd_feedback(P, W, P.n)
    return 0.0, LAW_OK, 0.0


#: the command is the affine-plus-sign form itself (no learning memory)
commit = commit_memoryless


class PD(GainController):
    """u = Kp e + Kd e' with diagonal gains.

    Parameters
    ----------
    kp, kd : sequence of 3 floats
        Diagonal gains, in command units per coordinate unit (and per unit/s).
    """

    name = "pd"


