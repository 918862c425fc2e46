"""The paper's hand-derived model: eqs. (2), (5) and (8), as printed and with errata fixed.

The paper writes the dynamics of the screw-driven arm twice: eq. (5) as three scalar torque
equations, and eq. (8) in the form ``M(q) q'' + C(q, q') q' + G = [T, tau2, tau3]`` with the
entries m_ij, c_ij, G_i listed after it. Eq. (2) states the linear-in-parameters property
``G(q) + C(q, q') q'_d = psi(q, q') zeta(q'_d)^T`` and prints ``zeta`` but not ``psi``.

This module evaluates those equations literally and, behind the switches of :class:`Errata`,
with the printing errors fixed. The numerical errata have a switch each; every finding, and
those that concern only the text (wrong equation numbers, dimensions, words), is listed with
its evidence in :data:`pinilc.model.findings.FINDINGS`.

Joint-1 coordinates (the setting ``coordinate``, see the project conventions):

``"screw_angle"``
    q1 = screw rotation phi [rad], input = motor torque T [N m]; eq. (8) literally:
    m11 = M r^2 Lambda tan(delta), G1 = M g r Lambda.
``"nut_position"``
    q1 = nut travel x [m], input = motor torque T [N m]: m11 = M r Lambda, G1 = M g r Lambda.
``"direct"``
    q1 = nut travel x [m], input = axial force on the nut [N] (transmission bypassed):
    m11 = M, G1 = M g.

Here M = m1 + m2 + m3 [kg]. Lambda is Lambda_u when the nut moves up (q'1 >= 0) and
Lambda_d when it moves down (eq. (3)-(4)); pass it explicitly with ``lam=`` or let it be
chosen from the sign of q'1 by :meth:`ScrewNut.lambda_for`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from pinilc.errors import InvalidParameterError
from pinilc.jit import jit
from pinilc.model.parameters import ArmParameters
from pinilc.model.plant import COORDINATES
from pinilc.model.screw import ScrewNut
from pinilc.validation import as_vector, check_choice, check_positive, check_real

"""The joint-1 coordinates understood by every function of this module."""


# --------------------------------------------------------------------------------------------
# Errata switches
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Errata:
    """Switches for the numerical printing errors of eqs. (5) and (8); True = fixed.

    ``Errata()`` equals :meth:`corrected` (every fix on); :meth:`printed` turns every fix
    off and reproduces the paper as printed. See
    :data:`pinilc.model.findings.FINDINGS` for the evidence.

    Attributes
    ----------
    m33_uses_l2 : bool
        E1, eq. (5) row tau3 and eq. (8) m33: printed ``m33 = (1/3) m3 l3^2``, but the arm has
        no length l3. Fix: ``m33 = (1/3) m3 l2^2`` (forearm, a thin rod of length l2, about
        the elbow). When off, the printed form is evaluated with the explicit argument
        ``l3`` (default ``l3 = l2``, which makes it equal to the fix).
    tau3_coriolis_q2dot : bool
        E2, eq. (5) row tau3: printed ``+ (1/2) l1 l2 s3 m3 q'3^2``. Eq. (8)'s c31 = c33 = 0,
        c32 = (1/2) l1 l2 s3 m3 q'2 give ``(C q')_3 = (1/2) m3 l1 l2 s3 q'2^2`` (the
        centrifugal force of the shoulder rotation on the forearm). Fix: q'3^2 -> q'2^2.
    t_row_has_q1ddot : bool
        E3, eq. (5) row T: printed ``T = M g r Lambda + M r^2 Lambda tan(delta)``; the second
        term lacks the acceleration (it is not even a torque). Fix:
        ``T = M g r Lambda + M r^2 Lambda tan(delta) q''1``, i.e. m11 q''1 + G1 of eq. (8).
    """

    m33_uses_l2: bool = True
    tau3_coriolis_q2dot: bool = True
    t_row_has_q1ddot: bool = True

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (bool, np.bool_)):
                raise InvalidParameterError(f.name, value, "True or False", "Errata")
            object.__setattr__(self, f.name, bool(value))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Names of the switches, in declaration order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def printed(cls) -> Errata:
        """Every fix off: the equations exactly as printed in the paper."""
        return cls(**{name: False for name in cls.names()})

    @classmethod
    def corrected(cls) -> Errata:
        """Every fix on: the equations consistent with each other and with the physics."""
        return cls(**{name: True for name in cls.names()})

    @classmethod
    def only(cls, *names: str) -> Errata:
        """The printed equations with just the named fixes on."""
        for name in names:
            check_choice("erratum", name, cls.names(), context="Errata.only")
        return cls(**{name: name in names for name in cls.names()})

    def without(self, *names: str) -> Errata:
        """A copy with the named fixes turned off (the rest unchanged)."""
        for name in names:
            check_choice("erratum", name, self.names(), context="Errata.without")
        return replace(self, **{name: False for name in names})

    def to_dict(self) -> dict:
        """Plain dictionary of the switches."""
        return {name: getattr(self, name) for name in self.names()}


# --------------------------------------------------------------------------------------------
# Input handling
# --------------------------------------------------------------------------------------------


def _check_params(params) -> ArmParameters:
    if not isinstance(params, ArmParameters):
        raise InvalidParameterError("params", params, "an ArmParameters instance",
                                    "pinilc.model.paper")
    return params


def _check_errata(errata) -> Errata:
    if errata is None:
        return Errata.corrected()
    if not isinstance(errata, Errata):
        raise InvalidParameterError("errata", errata, "an Errata instance or None",
                                    "pinilc.model.paper")
    return errata


def _check_coordinate(coordinate) -> str:
    return check_choice("coordinate", coordinate, COORDINATES, context="pinilc.model.paper")


def _row1_gains(screw, coordinate: str, lam, v1) -> tuple[float, float]:
    """Factors (k_a, k_g) with m11 = M k_a and G1 = M g k_g for the joint-1 coordinate."""
    if coordinate == "direct":
        return 1.0, 1.0
    if not isinstance(screw, ScrewNut):
        raise InvalidParameterError("screw", screw, "a ScrewNut instance (needed unless "
                                    "coordinate='direct')", "pinilc.model.paper")
    if lam is None:
        if v1 is None:
            raise InvalidParameterError("lam", lam, "a real number, or give the joint-1 "
                                        "velocity so that Lambda follows its sign",
                                        "pinilc.model.paper")
        lam = float(screw.lambda_for(check_real("v1", v1, context="pinilc.model.paper")))
    else:
        lam = check_real("lam", lam, context="pinilc.model.paper")
        if lam == 0.0:
            raise InvalidParameterError("lam", lam, "a nonzero real number", "pinilc.model.paper")
    r = float(screw.radius)
    k_g = r * lam
    k_a = k_g * r * float(screw.tan_lead) if coordinate == "screw_angle" else k_g
    return k_a, k_g


def _l3(params: ArmParameters, l3) -> float:
    if l3 is None:
        return params.l2
    return check_positive("l3", l3, unit="m", context="pinilc.model.paper")


# --------------------------------------------------------------------------------------------
# Eq. (8): M, C, G
# --------------------------------------------------------------------------------------------


def mass_matrix(q, params: ArmParameters, screw: ScrewNut | None = None, *,
                coordinate: str = "screw_angle", errata: Errata | None = None,
                lam: float | None = None, v1: float | None = None,
                l3: float | None = None) -> np.ndarray:
    """Inertia matrix M(q) of eq. (8) (units by row: see the module docstring).

    Parameters
    ----------
    q : array_like, shape (3,)
        Joint positions (q1 in the unit of ``coordinate``, q2, q3 [rad]).
    params : ArmParameters
        Masses [kg] and lengths [m].
    screw : ScrewNut, optional
        The transmission; required unless ``coordinate == "direct"``.
    coordinate : {"screw_angle", "nut_position", "direct"}
        Joint-1 coordinate; "screw_angle" is eq. (8) literally.
    errata : Errata, optional
        Which printing errors to fix; default :meth:`Errata.corrected`. Only ``m33_uses_l2``
        acts here.
    lam : float, optional
        Lambda [-] to use in m11. If omitted, chosen from the sign of ``v1``.
    v1 : float, optional
        Joint-1 velocity, used only to choose Lambda when ``lam`` is omitted.
    l3 : float, optional
        The undefined length l3 [m] of the printed m33 (used only when
        ``errata.m33_uses_l2`` is False); default l2, with which printed and corrected agree.

    Returns
    -------
    numpy.ndarray, shape (3, 3)
    """
    params = _check_params(params)
    errata = _check_errata(errata)
    coordinate = _check_coordinate(coordinate)
    q = as_vector("q", q, 3)
    k_a, _ = _row1_gains(screw, coordinate, lam, v1)
    m2, m3, l1, l2 = params.m2, params.m3, params.l1, params.l2
    c3 = math.cos(q[2])
    m22 = m2 * l1**2 / 3 + m3 * l2**2 / 3 + m3 * l1**2 + l1 * l2 * m3 * c3
    m23 = m3 * l2**2 / 3 + 0.5 * l1 * l2 * c3 * m3
    l_33 = l2 if errata.m33_uses_l2 else _l3(params, l3)
    m33 = m3 * l_33**2 / 3
    return np.array([[params.total_mass * k_a, 0.0, 0.0],
                     [0.0, m22, m23],
                     [0.0, m23, m33]])


def coriolis_matrix(q, v, params: ArmParameters, screw: ScrewNut | None = None, *,
                    coordinate: str = "screw_angle", errata: Errata | None = None,
                    lam: float | None = None) -> np.ndarray:
    """Centrifugal and Coriolis matrix C(q, q') of eq. (8) (the printed c_ij).

    c22 = -(1/2) l1 l2 s3 m3 q'3, c23 = -(1/2) m3 l1 l2 s3 (q'3 + q'2),
    c32 = (1/2) l1 l2 s3 m3 q'2, all others zero. C does not depend on the transmission, on
    Lambda or on the errata (eq. (8)'s c_ij are correct as printed); ``screw``,
    ``coordinate``, ``errata`` and ``lam`` are accepted (and checked) so that all functions of
    this module share one signature.

    Parameters
    ----------
    q, v : array_like, shape (3,)
        Joint positions and velocities.
    params : ArmParameters
        Masses [kg] and lengths [m].

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        [N m s] in rows/columns 2-3; row and column 1 are zero.
    """
    params = _check_params(params)
    _check_errata(errata)
    coordinate = _check_coordinate(coordinate)
    q = as_vector("q", q, 3)
    v = as_vector("v", v, 3)
    if lam is not None:
        check_real("lam", lam, context="pinilc.model.paper")
    h = 0.5 * params.m3 * params.l1 * params.l2 * math.sin(q[2])
    return np.array([[0.0, 0.0, 0.0],
                     [0.0, -h * v[2], -h * (v[2] + v[1])],
                     [0.0, h * v[1], 0.0]])


def gravity(q, params: ArmParameters, screw: ScrewNut | None = None, *,
            coordinate: str = "screw_angle", errata: Errata | None = None,
            lam: float | None = None, v1: float | None = None) -> np.ndarray:
    """Gravity vector G of eq. (8): G1 = M g r Lambda (M g in "direct"), G2 = G3 = 0.

    Parameters are as in :func:`mass_matrix`; G does not depend on q (the lift is vertical,
    the two revolute axes are vertical too).

    Returns
    -------
    numpy.ndarray, shape (3,)
        [N m] for a motor-torque coordinate, [N] in "direct", in row 1.
    """
    params = _check_params(params)
    _check_errata(errata)
    coordinate = _check_coordinate(coordinate)
    as_vector("q", q, 3)
    _, k_g = _row1_gains(screw, coordinate, lam, v1)
    return np.array([params.total_mass * params.g * k_g, 0.0, 0.0])


def eq8_torques(q, v, a, params: ArmParameters, screw: ScrewNut | None = None, *,
                coordinate: str = "screw_angle", errata: Errata | None = None,
                lam: float | None = None, l3: float | None = None) -> np.ndarray:
    """Inverse dynamics of eq. (8): [T, tau2, tau3] = M(q) q'' + C(q, q') q' + G.

    Lambda follows the sign of ``v[0]`` unless ``lam`` is given. Other parameters as in
    :func:`mass_matrix`.

    Returns
    -------
    numpy.ndarray, shape (3,)
        Row 1 [N m] (motor torque) or [N] ("direct"); rows 2-3 [N m].
    """
    v_ = as_vector("v", v, 3)
    a = as_vector("a", a, 3)
    kw = dict(coordinate=coordinate, errata=errata, lam=lam)
    mm = mass_matrix(q, params, screw, v1=v_[0], l3=l3, **kw)
    cc = coriolis_matrix(q, v_, params, screw, **kw)
    gg = gravity(q, params, screw, v1=v_[0], **kw)
    return mm @ a + cc @ v_ + gg


# --------------------------------------------------------------------------------------------
# Eq. (5)
# --------------------------------------------------------------------------------------------


def eq5_torques(q, v, a, params: ArmParameters, screw: ScrewNut | None = None, *,
                coordinate: str = "screw_angle", errata: Errata | None = None,
                lam: float | None = None, l3: float | None = None) -> np.ndarray:
    """The three torque equations of eq. (5), as printed or corrected.

    As printed (``Errata.printed()``, l3 given)::

        T    = M g r Lambda + M r^2 Lambda tan(delta)                       (E3: no q''1)
        tau2 = m22 q''2 + m23 q''3 - m3 l1 l2 s3 q'3 q'2 - (1/2) m3 l1 l2 s3 q'3^2
        tau3 = m23 q''2 + (1/3) m3 l3^2 q''3 + (1/2) l1 l2 s3 m3 q'3^2     (E1: l3, E2: q'3)

    For "nut_position" and "direct" row 1 is the analogous G1 + m11 [q''1] with the m11,
    G1 of that coordinate. With ``Errata.corrected()`` this equals :func:`eq8_torques`.

    Parameters
    ----------
    q, v, a : array_like, shape (3,)
        Joint positions, velocities, accelerations (joint 1 in the unit of ``coordinate``).
    params, screw, coordinate, errata, lam, l3
        As in :func:`mass_matrix`; Lambda follows the sign of ``v[0]`` unless ``lam`` is given.

    Returns
    -------
    numpy.ndarray, shape (3,)
    """
    params = _check_params(params)
    errata = _check_errata(errata)
    coordinate = _check_coordinate(coordinate)
    q = as_vector("q", q, 3)
    v = as_vector("v", v, 3)
    a = as_vector("a", a, 3)
    k_a, k_g = _row1_gains(screw, coordinate, lam, v[0])
    mt = params.total_mass
    m2, m3, l1, l2 = params.m2, params.m3, params.l1, params.l2
    s3, c3 = math.sin(q[2]), math.cos(q[2])

    row1 = mt * params.g * k_g + mt * k_a * (a[0] if errata.t_row_has_q1ddot else 1.0)
    tau2 = ((m2 * l1**2 / 3 + m3 * l2**2 / 3 + m3 * l1**2 + m3 * l1 * l2 * c3) * a[1]
            + (m3 * l2**2 / 3 + 0.5 * l1 * l2 * c3 * m3) * a[2]
            - m3 * l1 * l2 * s3 * v[2] * v[1] - 0.5 * m3 * l1 * l2 * s3 * v[2] ** 2)
    l_33 = l2 if errata.m33_uses_l2 else _l3(params, l3)
    w = v[1] if errata.tau3_coriolis_q2dot else v[2]
    tau3 = ((m3 * l2**2 / 3 + 0.5 * m3 * l1 * l2 * c3) * a[1] + m3 * l_33**2 / 3 * a[2]
            + 0.5 * l1 * l2 * s3 * m3 * w**2)
    return np.array([row1, tau2, tau3])


# --------------------------------------------------------------------------------------------
# Eq. (2): zeta and psi
# --------------------------------------------------------------------------------------------


def zeta(params: ArmParameters, qd_dot) -> np.ndarray:
    """The parameter vector zeta of eq. (2), exactly as printed.

    zeta = [-(1/2) l1 l2 m3 q'2d, -(1/2) l1 l2 m3 q'3d, m1 + m2 + m3, 0].

    Parameters
    ----------
    params : ArmParameters
        Masses [kg] and lengths [m].
    qd_dot : array_like, shape (3,)
        Desired joint velocities q'_d (q'1d is not used).

    Returns
    -------
    numpy.ndarray, shape (4,)
        [kg m^2/s, kg m^2/s, kg, -].
    """
    params = _check_params(params)
    qd_dot = as_vector("qd_dot", qd_dot, 3)
    k = -0.5 * params.l1 * params.l2 * params.m3
    return np.array([k * qd_dot[1], k * qd_dot[2], params.total_mass, 0.0])


def psi13(params: ArmParameters, screw: ScrewNut | None = None,
          coordinate: str = "screw_angle", lam: float | None = None,
          v1: float | None = None) -> float:
    """The only parameter-dependent entry of psi: g r Lambda, or g in "direct" [m^2/s^2].

    The one definition (the adaptive law's psi13 comes from here). It is evaluated as G1 / M,
    G1 = M g / (F / T) the joint-1 gravity of the nominal model (F / T = 1 / (r Lambda), 1 in
    "direct"; :meth:`pinilc.model.plant.Plant.joint1_gravity`), the rounding the law has always
    used: g r Lambda itself can differ from it in the last bit.
    """
    params = _check_params(params)
    coordinate = _check_coordinate(coordinate)
    _, k_g = _row1_gains(screw, coordinate, lam, v1)
    mass = params.total_mass
    return mass * params.g / (1.0 / k_g) / mass


def psi(q, v, params: ArmParameters, screw: ScrewNut | None = None,
        coordinate: str = "screw_angle", lam: float | None = None) -> np.ndarray:
    """The regressor psi(q, q') of eq. (2), derived here (the paper prints only zeta).

    Chosen so that ``G(q) + C(q, q') q'_d = psi(q, q') zeta(q'_d)^T`` holds exactly for
    every q'_d, with G and C of eq. (8)::

        psi = [[0,        0,               g r Lambda, 0],
               [s3 q'3,   s3 (q'2 + q'3),  0,          0],
               [-s3 q'2,  0,               0,          0]]

    (g instead of g r Lambda in "direct"). Column 4 multiplies zeta4 = 0, so any values
    would do; it is chosen zero.

    Parameters
    ----------
    q, v : array_like, shape (3,)
        Joint positions and velocities; Lambda follows the sign of ``v[0]`` unless ``lam``.
    params : ArmParameters
        Only ``g`` is used.
    screw : ScrewNut, optional
        Required unless ``coordinate == "direct"``.
    coordinate : {"screw_angle", "nut_position", "direct"}
    lam : float, optional
        Lambda [-] to use instead of the one chosen from the sign of q'1.

    Returns
    -------
    numpy.ndarray, shape (3, 4)
    """
    q = as_vector("q", q, 3)
    v = as_vector("v", v, 3)
    out = np.zeros((3, 4))
    psi_into(out, q[2], v[1], v[2], psi13(params, screw, coordinate, lam, v[0]))
    return out


@jit
def psi_entries(q3: float, v2: float, v3: float) -> tuple[float, float, float]:
    """The motion-dependent entries (psi21, psi22, psi31) of :func:`psi`: the one definition
    (a numba function; the adaptive ILC's law calls it in both engines, and it is callable from
    Python with floats).
    """
    s3 = math.sin(q3)
    return s3 * v3, s3 * (v2 + v3), -s3 * v2


def psi_into(out, q3: float, v2: float, v3: float, psi13: float) -> None:
    """Write the nonzero entries of psi (eq. (2)) into a preallocated (3, 4) array.

    Writes only ``out[0, 2] = psi13``, ``out[1, 0]``, ``out[1, 1]`` and ``out[2, 0]``; the
    other eight entries are zero in psi and are never touched, so allocate ``out`` once with
    ``numpy.zeros((3, 4))`` and reuse it. ``psi13`` is g r Lambda (g in "direct"), see
    :func:`psi13`; recompute it when the sign of q'1 changes. No argument checks; the entries
    come from :func:`psi_entries`.

    Parameters
    ----------
    out : numpy.ndarray, shape (3, 4), float
        Destination.
    q3 : float
        Elbow angle [rad].
    v2, v3 : float
        Shoulder and elbow velocities [rad/s].
    psi13 : float
        Entry (1, 3) [m^2/s^2].
    """
    p21, p22, p31 = psi_entries(q3, v2, v3)
    out[0, 2] = psi13
    out[1, 0] = p21
    out[1, 1] = p22
    out[2, 0] = p31
