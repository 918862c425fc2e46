"""The native engine's dynamics: Pinocchio's numbers for any URDF arm, computed inside numba.

The Pinocchio engine (:mod:`pinilc.sim.engines.pinocchio`) leaves the compiled loop once per
step for a Python callback; this engine's :func:`dynamics` (and :func:`nominal_dynamics`) fills
the same arrays with the same terms, in the same coordinates and units, without leaving it:
the rigid-body algorithms of :mod:`pinilc.model.chain` on constant tables read once from the
plant's and the nominal model's Pinocchio models.

The tables reach the driver as its ``par`` (the plant) and ``npar`` (the nominal model)
arguments: :func:`parameters` appends, to the six rod parameters the compiled engine reads
(``par[:6]``, unchanged), a block of its own -- a mark, n, the regressor columns the law uses,
the joints' friction (Coulomb, viscous) and gear efficiency (alpha, beta), then the chain
table (:func:`pinilc.model.chain.pack`). :class:`pinilc.sim.trial.TrialSetup` builds them when
the scenario's engine is ``native``.

Per step (``needs`` the law's flags, :mod:`pinilc.control.base`):

* the plant: W.Mx = M(q) (CRBA, both triangles, the armature on the diagonal), W.bx = C(q, q')
  q' + G(q) + Fc sgn(q') + b q' + (1 - gain) u, gain the gears' efficiency
  (:func:`efficiency_gain`, the definition of :func:`pinilc.model.transmission.
  efficiency_gain` per joint) at the measured velocity and the command of the step before;
* the nominal model at its state (W.qxn, W.vxn, W.vdxn, W.adxn): M (``NEED_MASS``), the bias
  (``NEED_BIAS``), C(q, q') q'_d + G (``NEED_CORIOLIS_VD``), the regressor's used columns
  (``NEED_REGRESSOR``), and the polarised regressor (``NEED_PSI``,
  :func:`pinilc.model.polarisation.polarised`, the one definition).

A ``par`` without the mark (tables not built) gives NaN dynamics, which the step reports as a
non-finite state, never a read past the array.
"""

from __future__ import annotations

import math

import numpy as np

from pinilc.control.base import NEED_BIAS, NEED_CORIOLIS_VD, NEED_MASS, NEED_PSI, NEED_REGRESSOR
from pinilc.jit import jit
from pinilc.model import chain
from pinilc.model.polarisation import polarised

#: the engine this module's :func:`dynamics` makes (the engine module imports it, ``dynamics``
#: and ``nominal_dynamics``)
ENGINE = "native"
#: the rod parameters (m1, m2, m3, l1, l2, g) the compiled engine reads come first
RODS = 6
#: the first number of the native block (a table built by :func:`parameters`)
MARK = 7.0e5 + 0.25
# the block: MARK, n, ncols, friction, efficiency, then Fc, b, alpha, beta (n each), the
# columns (ncols), the chain table
_N, _NCOLS, _FRICTION, _EFFICIENCY, _ARRAYS = 1, 2, 3, 4, 5


def parameters(rods, plant, columns=None) -> np.ndarray:
    """The native engine's ``par`` (or ``npar``): ``rods`` followed by ``plant``'s tables
    (:class:`pinilc.model.plant.Plant`: its Pinocchio model with the gears' armature, its
    friction and gear efficiency) and the regressor ``columns`` the law uses."""
    rods = np.asarray(rods, dtype=float).ravel()
    table = chain.pack(plant.model)
    n = int(table[0])
    cols = np.zeros(0) if columns is None else np.asarray(columns, dtype=float).ravel()
    head = np.array([MARK, n, cols.size, float(plant.has_friction),
                     float(plant.has_efficiency)])
    fill = np.zeros(RODS)
    fill[:min(RODS, rods.size)] = rods[:RODS]
    return np.concatenate((fill, head, np.asarray(plant.coulomb, dtype=float),
                           np.asarray(plant.viscous, dtype=float),
                           np.asarray(plant.efficiency_coulomb, dtype=float),
                           np.asarray(plant.efficiency_linear, dtype=float), cols, table))


@jit
def efficiency_gain(x, velocity, coulomb, linear):
    """One joint's :func:`pinilc.model.transmission.efficiency_gain`: 1 - beta - alpha s,
    s = -1 where x q' < 0 and +1 elsewhere (the same expression, per number)."""
    power = x * velocity
    return 1.0 - linear - coulomb * (-1.0 if power < 0.0 else 1.0)


@jit
def _valid(par):
    if par.shape[0] < RODS + _ARRAYS or par[RODS] != MARK:
        return False
    n = int(par[RODS + _N])
    ncols = int(par[RODS + _NCOLS])
    start = RODS + _ARRAYS + 4 * n + ncols
    return n >= 1 and par.shape[0] >= start + chain.HEAD + chain.JOINT * n and int(par[start]) == n


@jit
def _chain_start(par):
    return RODS + _ARRAYS + 4 * int(par[RODS + _N]) + int(par[RODS + _NCOLS])


@jit
def plant_terms(W, par):
    """W.Mx and W.bx of the plant whose tables are ``par`` at (W.qx, W.vx), the friction and
    the gears' efficiency (at the command W.law.u) included."""
    if not _valid(par):
        for i in range(W.Mx.shape[0]):
            W.bx[i] = math.nan
            for j in range(W.Mx.shape[1]):
                W.Mx[i, j] = math.nan
        return
    n = int(par[RODS + _N])
    t = par[_chain_start(par):]
    chain.crba(t, W.qx, W.Mx)
    chain.nonlinear_effects(t, W.qx, W.vx, W.bx)
    a = RODS + _ARRAYS
    if par[RODS + _FRICTION] != 0.0:
        for j in range(n):
            vj = W.vx[j]
            W.bx[j] += par[a + j] * np.sign(vj) + par[a + n + j] * vj
    if par[RODS + _EFFICIENCY] != 0.0:
        for j in range(n):
            uj = W.law.u[j]
            gain = efficiency_gain(uj, W.vx[j], par[a + 2 * n + j], par[a + 3 * n + j])
            W.bx[j] += (1.0 - gain) * uj


@jit
def nominal_terms(X, nom, npar, needs):
    """The nominal model's terms ``needs`` asks, at its state in X (X.qxn, X.vxn, X.vdxn,
    X.adxn), into ``nom``."""
    if not _valid(npar):
        for i in range(nom.M.shape[0]):
            nom.b[i] = math.nan
            nom.c[i] = math.nan
            for j in range(nom.M.shape[1]):
                nom.M[i, j] = math.nan
            for j in range(nom.Y.shape[1]):
                nom.Y[i, j] = math.nan
        return
    n = int(npar[RODS + _N])
    ncols = int(npar[RODS + _NCOLS])
    cols = RODS + _ARRAYS + 4 * n
    t = npar[_chain_start(npar):]
    q, v = X.qxn, X.vxn
    if needs & NEED_MASS:
        chain.crba(t, q, nom.M)
    if needs & NEED_BIAS:
        chain.nonlinear_effects(t, q, v, nom.b)
    if needs & NEED_CORIOLIS_VD:
        chain.coriolis_gravity(t, q, v, X.vdxn, nom.c)
    if needs & NEED_REGRESSOR:
        Y = np.empty((n, 10 * n))
        chain.regressor(t, q, v, X.adxn, Y)
        for c in range(ncols):
            k = int(npar[cols + c])
            for i in range(n):
                nom.Y[i, c] = Y[i, k]
    if needs & NEED_PSI:
        # C(q, q') q'_d + G by polarisation of the regressor (the one definition)
        vp = np.empty(n)
        vm = np.empty(n)
        zero = np.zeros(n)
        for j in range(n):
            vp[j] = v[j] + X.vdxn[j]
            vm[j] = v[j] - X.vdxn[j]
        ya = np.empty((n, 10 * n))
        yb = np.empty((n, 10 * n))
        y0 = np.empty((n, 10 * n))
        chain.regressor(t, q, vp, zero, ya)
        chain.regressor(t, q, vm, zero, yb)
        chain.regressor(t, q, zero, zero, y0)
        for c in range(ncols):
            k = int(npar[cols + c])
            for i in range(n):
                nom.Y[i, c] = polarised(ya[i, k], yb[i, k], y0[i, k])


@jit
def nominal_dynamics(X, nom, npar, needs):
    """The nominal model's terms ``needs`` (tables ``npar``) at X.qxn, X.vxn, X.vdxn, X.adxn
    into ``nom`` (:func:`nominal_terms`; nothing for ``needs`` 0): what the sampled
    controller's record gets, which holds no plant fields."""
    if needs != 0:
        nominal_terms(X, nom, npar, needs)


@jit
def dynamics(W, nom, par, npar, needs):
    """M(q) and the bias of the plant (tables ``par``) into W.Mx, W.bx, and the nominal
    model's terms ``needs`` (tables ``npar``) into ``nom`` (:func:`nominal_dynamics`): the
    native engine's dynamics, which its module imports (:mod:`pinilc.sim.engines.kernel`)."""
    plant_terms(W, par)
    nominal_dynamics(W, nom, npar, needs)


__all__ = ["ENGINE", "MARK", "RODS", "dynamics", "efficiency_gain", "nominal_dynamics",
           "nominal_terms", "parameters", "plant_terms"]
