"""PD+ (Paden & Panja, 1988): u = M(q) q''_d + C(q, q') q'_d + G(q) + Kp e + Kd e'."""

from __future__ import annotations

from pinilc.control.base import (
    LAW_OK,
    NEED_CORIOLIS_VD,
    NEED_MASS,
    GainController,
    command_gain,
    commit_memoryless,
    pd_feedback,
)
from pinilc.jit import jit


@jit
def law(P, k, W, up, lam, mem_prev, mem, state, nom):
    """tau0 = M(q) q''_d + C(q, q') q'_d + G(q) + Kp e (nominal model), K = Kd.

    In nut coordinates M_y q''_d = D_g^-1 M_x q''_{d,x} (q''_{d,x} = q''_d / scale for the
    screw-driven joint), and the same row scaling for C q'_d + G (``nom.c``).
    """
    n = P.n
    ad = W.d[2 * n:3 * n]
    g = command_gain(P, lam)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            a = ad[j] / P.nscale if j == P.tj else ad[j]
            acc += nom.M[i, j] * a
        ff = acc + nom.c[i]
        if i == P.tj:
            ff = ff / g
        W.tau0[i] = ff
    pd_feedback(P, W, n)  # + Kp e, K = Kd
    return 0.0, LAW_OK, 0.0


#: the command is the affine-plus-sign form itself (no learning memory)
commit = commit_memoryless


class PDPlus(GainController):
    """PD feedback plus model feed-forward, with the controller's own (nominal) model.

    Parameters
    ----------
    kp, kd : sequence of 3 floats
        Diagonal PD gains.
    model : pinilc.model.plant.Plant
        The nominal model the controller believes in (may differ from the simulated plant).
    """

    name = "pd_plus"
    needs = NEED_MASS | NEED_CORIOLIS_VD


