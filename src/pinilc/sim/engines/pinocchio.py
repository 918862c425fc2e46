"""The Pinocchio engine's dynamics: the compiled driver calls back into Pinocchio each step.

The driver (:mod:`pinilc.sim.engines.kernel`) runs the step of :mod:`pinilc.sim.kernel.step` in
numba; where the compiled engine evaluates its generated M(q) and bias, this engine's
:func:`dynamics` (a numba function the engine module imports; :func:`nominal_dynamics` on the
sampled controller's record) leaves numba for one Python call per step (``numba.objmode``),
:func:`call`, which runs the callback
of the current trial (:class:`Dynamics`): ``pin.crba`` (upper triangle, mirrored) and
``pin.nonLinearEffects`` of the plant at the state the step wrote into its work arrays (plus
the gears' friction and efficiency losses, :meth:`pinilc.model.plant.Plant.gear_gain`), and the
nominal model's ``crba`` / ``nonLinearEffects`` / ``computeCoriolisMatrix`` +
``computeGeneralizedGravity`` / ``computeJointTorqueRegressor`` as the law needs. The callback
reads and writes the same NumPy arrays the driver works in, so nothing is passed across the
boundary. ``NEED_PSI`` (eq. (7) for any robot) is Pinocchio's regressor polarised by
:func:`pinilc.model.polarisation.polarised`, the definition the compiled engine's generated
block and :func:`pinilc.model.robot.coriolis_regressor` call too.
"""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pinocchio as pin
from numba import objmode
from numba.core.errors import NumbaWarning

from pinilc.control.base import NEED_BIAS, NEED_CORIOLIS_VD, NEED_MASS, NEED_PSI, NEED_REGRESSOR
from pinilc.jit import jit
from pinilc.model.polarisation import polarised_arrays
from pinilc.model.transmission import efficiency_gain

# the driver is nogil for the compiled engine; the Pinocchio block holds the GIL by design
warnings.filterwarnings("ignore", message=".*Code running in object mode won't allow parallel",
                        category=NumbaWarning)

#: the callbacks of the records being run, by id (a work record's ``cb`` field names its own:
#: trials in threads run side by side, each finding its callback through its record)
CALLBACKS: dict[int, object] = {}
_IDS = itertools.count(1)

#: the engine this module's :func:`dynamics` makes (the engine module imports it, ``dynamics``
#: and ``nominal_dynamics``)
ENGINE = "pinocchio"


@jit
def dynamics(W, nom, par, npar, needs):
    """M(q) and the bias of the plant, then the nominal model's terms ``needs``, from Pinocchio
    (one call back into Python per step, to the callback the record's ``cb`` names): the
    Pinocchio engine's dynamics, which its module imports (:mod:`pinilc.sim.engines.kernel`)."""
    cb = W.cb
    with objmode():
        call(cb, needs)
    n = W.qx.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            W.Mx[j, i] = W.Mx[i, j]  # CRBA fills the upper triangle


@jit
def nominal_dynamics(X, nom, npar, needs):
    """The nominal model's terms ``needs`` from Pinocchio (one call back into Python, to the
    callback X.cb names: the sampled controller's, ``Dynamics(None, nominal, ...)``, which
    reads and writes no plant field); nothing for ``needs`` 0."""
    if needs == 0:
        return
    cb = X.cb
    with objmode():
        call(cb, needs)


def call(cb, needs) -> None:
    """Run the callback ``cb`` (from the compiled loop) for the nominal-model terms ``needs``."""
    CALLBACKS[cb](needs)


class Dynamics:
    """The callback of one work record: the plant's and the nominal model's Pinocchio calls on
    the record's arrays ``W`` and the nominal arrays ``nom``. As a context manager it is
    registered under a fresh id, written into ``W.cb``, and removed on exit.

    With ``plant`` None (the sampled controller's record, which holds no plant fields) it
    makes the nominal model's calls alone; otherwise the plant's, then the same nominal ones."""

    def __init__(self, plant, nominal, needs: int, W, nom, columns=None):
        nmodel, ndata = nominal.model, nominal.model.createData()
        qn, vn, vdn, adn = W.qxn, W.vxn, W.vdxn, W.adxn
        crba, nle = pin.crba, pin.nonLinearEffects
        cols = None if columns is None else np.asarray(columns, dtype=np.int64)
        nM, nb, nc, nY = nom.M, nom.b, nom.c, nom.Y  # views of the records, taken once
        # joint coordinates -> Pinocchio's configuration (cos, sin of a continuous joint)
        nconf = _configuration_map(nominal.arm)
        reg = pin.computeJointTorqueRegressor
        nv = nmodel.nv
        zero, vp, vm = np.zeros(nv), np.empty(nv), np.empty(nv)
        width = 10 * (nmodel.njoints - 1)
        ya, yb = np.empty((nv, width)), np.empty((nv, width))

        def nominal_only(needs):
            if needs == 0:
                return
            x = qn if nconf is None else nconf(qn)
            if needs & NEED_MASS:
                M = crba(nmodel, ndata, x)
                nM[:, :] = np.triu(M) + np.triu(M, 1).T
            if needs & NEED_BIAS:
                nb[:] = nle(nmodel, ndata, x, vn)
            if needs & NEED_CORIOLIS_VD:
                C = pin.computeCoriolisMatrix(nmodel, ndata, x, vn)
                nc[:] = C @ vdn + pin.computeGeneralizedGravity(nmodel, ndata, x)
            if needs & NEED_REGRESSOR:
                Y = pin.computeJointTorqueRegressor(nmodel, ndata, x, vn, adn)
                nY[:, :len(cols)] = Y[:, cols]
            if needs & NEED_PSI:
                # C(q, q') q'_d + G by polarisation (the one definition)
                np.add(vn, vdn, out=vp)
                np.subtract(vn, vdn, out=vm)
                ya[...] = reg(nmodel, ndata, x, vp, zero)
                yb[...] = reg(nmodel, ndata, x, vm, zero)
                yc = polarised_arrays(ya, yb, reg(nmodel, ndata, x, zero, zero))
                nY[:, :len(cols)] = yc[:, cols]

        self.work = W
        self.id = 0
        if plant is None:
            self.callback = nominal_only
            return
        model, data = plant.model, plant.model.createData()
        qx, vx, Mx, bx = W.qx, W.vx, W.Mx, W.bx
        pconf = _configuration_map(plant.arm)
        coulomb, viscous = plant.coulomb, plant.viscous
        friction = plant.has_friction
        # the gears' efficiency at the step's start: the measured velocity and W.law.u, the
        # command of the step before (the held one under sampled control), as the friction above
        efficiency, uw = plant.has_efficiency, W.law.u
        alpha, beta = plant.efficiency_coulomb, plant.efficiency_linear

        def plant_only():
            x = qx if pconf is None else pconf(qx)
            Mx[:, :] = crba(model, data, x)
            bx[:] = nle(model, data, x, vx)
            if friction:
                bx[:] += coulomb * np.sign(vx) + viscous * vx
            if efficiency:
                bx[:] += (1.0 - efficiency_gain(uw, vx, alpha, beta)) * uw

        def with_nominal(needs):
            plant_only()
            nominal_only(needs)

        self.callback = with_nominal

    def __enter__(self):
        self.id = next(_IDS)
        CALLBACKS[self.id] = self.callback
        self.work.buffer["cb"][0] = self.id
        return self

    def __exit__(self, *exc):
        CALLBACKS.pop(self.id, None)
        self.work.buffer["cb"][0] = 0
        return False


def _configuration_map(robot):
    """None when joint coordinates are Pinocchio's configuration, else the map (a continuous
    joint's angle -> cos, sin)."""
    if robot.model.nq == robot.model.nv:
        return None
    return robot.configuration


__all__ = ["CALLBACKS", "ENGINE", "Dynamics", "call", "dynamics", "nominal_dynamics"]
