"""The numba dispatch over the laws: one ``law`` and one ``commit`` for the step to call.

:data:`LAWS` orders the registry names of :data:`pinilc.control.CONTROLLERS`; a law's
``P.kind`` (a field of its parameter record) is its index here. The step calls :func:`law` /
:func:`commit`, which branch on the kind to the law module's own functions (numba compiles
every branch once).
"""

from __future__ import annotations

from pinilc.control import (
    CONTROLLERS,
    adaptive_ilc,
    arimoto_ilc,
    computed_torque,
    pd,
    pd_plus,
    regressor_ilc,
    regressor_psi_ilc,
)
from pinilc.jit import jit

#: the laws, by ``P.kind``: the registry's order
LAWS = tuple(CONTROLLERS)
ADAPTIVE_ILC = LAWS.index("adaptive_ilc")
PD = LAWS.index("pd")
PD_PLUS = LAWS.index("pd_plus")
COMPUTED_TORQUE = LAWS.index("computed_torque")
ARIMOTO_ILC = LAWS.index("arimoto_ilc")
REGRESSOR_ILC = LAWS.index("regressor_ilc")
REGRESSOR_PSI_ILC = LAWS.index("adaptive_ilc_regressor")


@jit
def law(P, k, W, up, lam, mem_prev, mem, state, nom):
    """The law of ``P.kind`` (see :mod:`pinilc.control.base`)."""
    kind = P.kind
    if kind == ADAPTIVE_ILC:
        return adaptive_ilc.law(P, k, W, up, lam, mem_prev, mem, state, nom)
    if kind == PD:
        return pd.law(P, k, W, up, lam, mem_prev, mem, state, nom)
    if kind == PD_PLUS:
        return pd_plus.law(P, k, W, up, lam, mem_prev, mem, state, nom)
    if kind == COMPUTED_TORQUE:
        return computed_torque.law(P, k, W, up, lam, mem_prev, mem, state, nom)
    if kind == ARIMOTO_ILC:
        return arimoto_ilc.law(P, k, W, up, lam, mem_prev, mem, state, nom)
    if kind == REGRESSOR_PSI_ILC:
        return regressor_psi_ilc.law(P, k, W, up, lam, mem_prev, mem, state, nom)
    return regressor_ilc.law(P, k, W, up, lam, mem_prev, mem, state, nom)


@jit
def commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom):
    """The commit of ``P.kind``: the command into ``u``, the memory row ``k`` updated."""
    kind = P.kind
    if kind == ADAPTIVE_ILC:
        adaptive_ilc.commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom)
    elif kind == PD:
        pd.commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom)
    elif kind == PD_PLUS:
        pd_plus.commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom)
    elif kind == COMPUTED_TORQUE:
        computed_torque.commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom)
    elif kind == ARIMOTO_ILC:
        arimoto_ilc.commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom)
    elif kind == REGRESSOR_PSI_ILC:
        regressor_psi_ilc.commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom)
    else:
        regressor_ilc.commit(P, k, W, gamma, up, lam, mem_prev, mem, state, nom)


__all__ = ["ADAPTIVE_ILC", "ARIMOTO_ILC", "COMPUTED_TORQUE", "LAWS", "PD", "PD_PLUS",
           "REGRESSOR_ILC", "REGRESSOR_PSI_ILC", "commit", "law"]
