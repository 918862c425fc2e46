"""Joint friction columns of a regressor law: viscous q'_j and Coulomb tanh(q'_j / w).

Every real joint has viscous damping and dry friction, and the rigid-body regressor does not
span them: eq. (7) generalised learns theta(t) along the rows of psi = Y_cb (C q'_d + G), and
where a joint's row is near zero (the UR5's wrist 3) nothing can be learnt on it. The
scenario key ``friction_columns`` appends per-joint columns to the law's regressor

    Y_f(q') = [diag(q'_1 .. q'_n), diag(tanh(q'_1 / w) .. tanh(q'_n / w))]

(``"viscous"`` the first block, ``"coulomb"`` the second, ``"both"`` both; the smooth sign's
width w is the key ``friction_width``), so that the friction torque b_j q'_j + Fc_j sgn(q'_j)
is linear in the learnt parameters: theta(t)'s new entries for eq. (7) generalised
(:mod:`pinilc.control.adaptive_ilc`), constant estimates of b_j and Fc_j for the regressor ILC
(:mod:`pinilc.control.regressor_ilc`). q' is the measured velocity in the controller's
coordinate and the columns are in its command units (a friction coefficient per unit of the
coordinate's velocity, in command units: N m s/rad and N m on a revolute joint; on the
screw-driven joint of the paper's arm the coefficient is in motor torque per unit of the
coordinate's velocity).

Each joint's friction columns are independent of every other column (they alone depend on
that joint's velocity alone, odd in it, with no q-dependence), so they are base parameters
as they stand: the base parameters of the rigid body plus 2n (or n) columns.

:func:`fill_friction_columns` is the one definition of the columns in the compiled law;
:func:`friction_regressor` the same in NumPy (the regressor ILC's gain normalisation, the
identification, :mod:`pinilc.model.identification`), tested equal to the last bit (numba's
tanh and NumPy's may differ there).
"""

from __future__ import annotations

import math

import numpy as np

from pinilc.errors import InvalidParameterError
from pinilc.jit import jit_inline
from pinilc.settings import POS, key

#: the scenario's ``friction_columns`` (the law record's ``fric`` bit flags: their index)
FRICTION_COLUMNS = ("none", "viscous", "coulomb", "both")
#: bit flags of the law record's ``fric``
VISCOUS, COULOMB = 1, 2


#: the settings of the friction columns, shared by the regressor laws ([controller])
FRICTION_SETTINGS = {
    "friction_columns": key(
        "none", "str", "joint friction columns appended to the regressor of eq. (7) "
        "generalised (psi = 'regressor') and of the regressor ILC: 'viscous' q'_j, 'coulomb' "
        "tanh(q'_j / friction_width), or 'both', one per joint each, so the law learns the "
        "joints' damping and dry friction (pinilc.control.joint_friction)",
        choices=FRICTION_COLUMNS, note="needs psi = 'regressor' with adaptive_ilc"),
    "friction_width": key(
        0.01, "float", "width w of the Coulomb column's smooth sign tanh(q' / w)",
        unit="coordinate units/s", **POS),
}


def friction_record_fields(fields) -> None:
    """The law record's fields of the friction columns (a regressor law declares them in its
    :meth:`~pinilc.control.base.Controller.record_fields`): the flags ``fric``
    (:func:`friction_flags`) and the smooth sign's width ``fwidth`` (tanh(q' / w))."""
    fields.add("fric", "i8")
    fields.add("fwidth", "f8")


def friction_flags(kind: str) -> int:
    """The law record's ``fric`` flags of a ``friction_columns`` value."""
    if kind not in FRICTION_COLUMNS:
        raise InvalidParameterError("friction_columns", kind,
                                    "one of " + ", ".join(FRICTION_COLUMNS))
    return FRICTION_COLUMNS.index(kind)


def friction_count(kind: str, n: int) -> int:
    """How many friction columns ``kind`` appends for ``n`` joints."""
    flags = friction_flags(kind)
    return n * (bool(flags & VISCOUS) + bool(flags & COULOMB))


def friction_names(kind: str, joints) -> list[str]:
    """Names of the friction parameters of ``kind`` for the joint names ``joints``, in column
    order: ``'<joint>.viscous'`` then ``'<joint>.coulomb'``."""
    flags = friction_flags(kind)
    out = []
    if flags & VISCOUS:
        out += [f"{j}.viscous" for j in joints]
    if flags & COULOMB:
        out += [f"{j}.coulomb" for j in joints]
    return out


def friction_regressor(v, kind: str, width: float) -> np.ndarray:
    """Y_f(q') of ``kind`` for the velocity ``v`` (n), shape (n, :func:`friction_count`)."""
    v = np.asarray(v, dtype=float)
    n = v.size
    flags = friction_flags(kind)
    blocks = []
    if flags & VISCOUS:
        blocks.append(np.diag(v))
    if flags & COULOMB:
        blocks.append(np.diag(np.tanh(v / width)))
    return np.hstack(blocks) if blocks else np.zeros((n, 0))


@jit_inline
def friction_columns_of(fric, n):
    """The number of friction columns of the flags ``fric`` for ``n`` joints."""
    return n * ((fric & 1) + ((fric >> 1) & 1))


@jit_inline
def fill_friction_columns(P, v, n, m, y):
    """The friction columns of the row-major n x m regressor ``y``: its last
    :func:`friction_columns_of` columns, from the velocity ``v`` (module docstring)."""
    col = m - friction_columns_of(P.fric, n)
    if P.fric & 1:
        for i in range(n):
            for j in range(n):
                y[i * m + col + j] = v[i] if i == j else 0.0
        col += n
    if P.fric & 2:
        for i in range(n):
            for j in range(n):
                y[i * m + col + j] = math.tanh(v[i] / P.fwidth) if i == j else 0.0


__all__ = ["COULOMB", "FRICTION_COLUMNS", "FRICTION_SETTINGS", "VISCOUS",
           "fill_friction_columns", "friction_columns_of", "friction_count", "friction_flags",
           "friction_names", "friction_record_fields", "friction_regressor"]
