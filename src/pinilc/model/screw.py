"""The screw-nut transmission of the lift joint: eq. (3) and eq. (4) of the paper.

The lift (joint 1) is a power screw turned by a motor; the nut carries the arm. The motor
torque ``T`` and the axial force on the nut ``F`` (the paper's tau_1) are related by eq. (3),

    T = F r Lambda,

with ``Lambda = Lambda_u`` when the nut moves up and ``Lambda = Lambda_d`` when it moves down,
both given by eq. (4). A screw rotation ``phi`` moves the nut by ``x = phi r tan(delta)``.

Conventions (the same throughout pinilc):

* ``radius`` is the *mean thread radius* r. The paper calls r "the diameter of the screw", but its
  formulas (``delta = p / (2 pi r)``, ``x = phi r tan(delta)``, ``T = F r Lambda``) only make sense
  with a radius, and the paper's quoted Lambda_u = 0.2064, Lambda_d = 0.1046 are reproduced (to
  0.13 %) with r = 16 mm taken as a radius; taken as a diameter (r = 8 mm) they come out as
  0.259 / 0.055.
* ``thread_angle`` is the paper's psi ("tooth type angle"), read as the flank half-angle of the
  tooth profile in the axial plane (Shigley's alpha): psi = 15 deg is the half-angle of a 30 deg
  trapezoidal (metric Tr) thread. It is kept in degrees because the paper and the sweeps quote
  degrees.
* ``lambda_down`` is POSITIVE for a self-locking screw: it is minus eq. (4)'s printed Lambda_d,
  i.e. the torque-to-force ratio T / (F r) needed to drive the load *down* against friction. The
  paper quotes this positive number (0.1046). ``lambda_down_printed`` is eq. (4) literally.

Eq. (4) is the exact textbook power-screw law (Shigley, *Mechanical Engineering Design*, ch. 8)
written with the normal-plane flank angle alpha_n, tan(alpha_n) = tan(psi) cos(delta):
``sqrt(1 - sin(delta)^2 sin(psi)^2) / cos(psi) = sec(alpha_n)``, so

    Lambda_u = (tan(delta) + f sec(alpha_n)) / (1 - f tan(delta) sec(alpha_n)),
    Lambda_d (printed) = (tan(delta) - f sec(alpha_n)) / (1 + f tan(delta) sec(alpha_n)).

:func:`textbook_torque_ratios` implements Shigley's formulas independently; the tests check the
two agree to 1e-12.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from pinilc.errors import InvalidParameterError
from pinilc.validation import check_choice, check_nonnegative, check_open_interval, check_positive

#: The two ways to compute the lead angle delta from pitch p and radius r.
#: "paper": delta = p / (2 pi r) as printed under eq. (4) (a small-angle approximation);
#: "exact": delta = atan(p / (2 pi r)), so one screw turn moves the nut exactly one pitch.
LEAD_ANGLE_MODES = ("paper", "exact")

#: The paper's screw (§III.B): pitch [m], mean radius [m], flank angle psi [deg], friction [-].
PAPER_SCREW = {"pitch": 0.005, "radius": 0.016, "thread_angle": 15.0, "friction": 0.15}

#: The (Lambda_u, Lambda_d) values the paper quotes, keyed by friction coefficient f:
#: f = 0.15 in §III.B, f = 0.19 in §III.C (Lambda_d with the positive convention).
PAPER_QUOTED_LAMBDAS = {0.15: (0.2064, 0.1046), 0.19: (0.3064, 0.1428)}


def lead_angle(pitch: float, radius: float, mode: str = "paper") -> float:
    """Lead angle delta [rad] of a screw (the definition under eq. (4)).

    Parameters
    ----------
    pitch : float
        Lead per revolution p [m].
    radius : float
        Mean thread radius r [m].
    mode : {"paper", "exact"}
        ``"paper"``: delta = p / (2 pi r), as printed in the paper; ``"exact"``:
        delta = atan(p / (2 pi r)).

    Returns
    -------
    float
        delta [rad].
    """
    ratio = pitch / (2.0 * math.pi * radius)
    return ratio if mode == "paper" else math.atan(ratio)


def _eq4(delta: float, psi: float, friction: float) -> tuple[float, float, float, float]:
    """S_x, S_z, Lambda_u and the printed Lambda_d of eq. (4), literally as printed."""
    sd, cd = math.sin(delta), math.cos(delta)
    root = math.sqrt(1.0 - (sd * math.sin(psi)) ** 2)
    s_x = -sd * math.cos(psi) / root
    s_z = cd * math.cos(psi) / root
    lam_u = -(s_x - friction * cd) / (s_z - friction * sd)
    lam_d = -(s_x + friction * cd) / (s_z + friction * sd)
    return s_x, s_z, lam_u, lam_d


def _derived(attr: str, doc: str) -> property:
    """A read-only property returning what ``__post_init__`` cached in ``attr`` (a float)."""
    return property(lambda self: getattr(self, attr), doc=doc)


@dataclass(frozen=True)
class ScrewNut:
    """Power screw and nut of the lift joint (paper eqs. (3)-(4)).

    Validated on construction (also by :func:`dataclasses.replace`). The quantities of eq. (4)
    are computed once, at construction.

    Attributes
    ----------
    pitch : float
        Lead per revolution p [m] (> 0).
    radius : float
        Mean thread radius r [m] (> 0). The paper writes "diameter"; its formulas need the radius.
    thread_angle : float
        Flank half-angle psi of the tooth profile [deg], in the open interval (0, 90).
    friction : float
        Sliding friction coefficient f between screw and nut [-] (>= 0, and below the jamming
        value cos(alpha_n) / tan(delta) at which the screw can no longer raise any load).
    lead_angle_mode : {"paper", "exact"}
        How delta follows from p and r: ``"paper"`` delta = p / (2 pi r) (as printed),
        ``"exact"`` delta = atan(p / (2 pi r)).

    Notes
    -----
    In ``"paper"`` mode tan(delta) = tan(p / (2 pi r)) is slightly larger than p / (2 pi r)
    (by 0.082 % for the paper's screw), so one screw turn moves the nut 2 pi r tan(delta), a
    little more than one pitch. ``"exact"`` mode makes one turn move exactly one pitch.
    """

    pitch: float
    radius: float
    thread_angle: float
    friction: float
    lead_angle_mode: str = "paper"

    def __post_init__(self):
        ctx = "ScrewNut"
        pitch = check_positive("pitch", self.pitch, unit="m", context=ctx)
        radius = check_positive("radius", self.radius, unit="m", context=ctx)
        thread_angle = check_open_interval("thread_angle", self.thread_angle, 0.0, 90.0,
                                           unit="deg", context=ctx)
        friction = check_nonnegative("friction", self.friction, context=ctx)
        if not isinstance(self.lead_angle_mode, str):
            raise InvalidParameterError("lead_angle_mode", self.lead_angle_mode,
                                        "one of " + ", ".join(map(repr, LEAD_ANGLE_MODES)), ctx)
        check_choice("lead_angle_mode", self.lead_angle_mode, LEAD_ANGLE_MODES, context=ctx)
        delta = lead_angle(pitch, radius, self.lead_angle_mode)
        if not delta < math.pi / 2:  # only reachable in "paper" mode: p >= pi^2 r
            raise InvalidParameterError(
                "pitch", self.pitch,
                f"pitch < pi^2 * radius = {math.pi ** 2 * radius!r} m, so that the lead angle "
                "p / (2 pi r) stays below 90 deg in lead_angle_mode='paper'", ctx)
        psi = math.radians(thread_angle)
        tan_d = math.tan(delta)
        alpha_n = math.atan(math.tan(psi) * math.cos(delta))
        jam = math.cos(alpha_n) / tan_d
        if not friction < jam:
            raise InvalidParameterError(
                "friction", self.friction,
                f"0 <= friction < cos(alpha_n) / tan(delta) = {jam:.6g} for this geometry "
                "(at and above it the screw jams: Lambda_u is infinite or negative)", ctx)
        s_x, s_z, lam_u, lam_dp = _eq4(delta, psi, friction)
        for name, value in (("pitch", pitch), ("radius", radius),
                            ("thread_angle", thread_angle), ("friction", friction)):
            object.__setattr__(self, name, value)
        # Derived quantities, cached (not dataclass fields: excluded from eq/repr/replace).
        object.__setattr__(self, "_delta", delta)
        object.__setattr__(self, "_tan", tan_d)
        object.__setattr__(self, "_alpha_n", alpha_n)
        object.__setattr__(self, "_s_x", s_x)
        object.__setattr__(self, "_s_z", s_z)
        object.__setattr__(self, "_lam_u", lam_u)
        object.__setattr__(self, "_lam_dp", lam_dp)
        object.__setattr__(self, "_lam_d", -lam_dp)
        object.__setattr__(self, "_travel_per_rad", radius * tan_d)

    @classmethod
    def paper(cls, lead_angle_mode: str = "paper") -> ScrewNut:
        """The paper's screw (§III.B): p = 5 mm, r = 16 mm, psi = 15 deg, f = 0.15."""
        return cls(**PAPER_SCREW, lead_angle_mode=lead_angle_mode)

    def to_dict(self) -> dict:
        """Plain dictionary of the fields."""
        return asdict(self)

    # ----------------------------------------------------------------- geometry
    @property
    def thread_angle_rad(self) -> float:
        """Flank half-angle psi [rad]."""
        return math.radians(self.thread_angle)

    lead_angle = _derived(
        "_delta", "Lead angle delta [rad] (under eq. (4); depends on ``lead_angle_mode``).")
    tan_lead = _derived(
        "_tan", "tan(delta) [-]: nut travel per screw rotation is r tan(delta) [m/rad].")
    normal_flank_angle = _derived(
        "_alpha_n", "Flank angle in the plane normal to the thread, alpha_n [rad]: "
        "tan(alpha_n) = tan(psi) cos(delta).")
    s_x = _derived(
        "_s_x", "S_x = -sin(delta) cos(psi) / sqrt(1 - (sin(delta) sin(psi))^2) [-], eq. (4).")
    s_z = _derived(
        "_s_z", "S_z = cos(delta) cos(psi) / sqrt(1 - (sin(delta) sin(psi))^2) [-], eq. (4).")

    # ------------------------------------------------------------ eq. (4) ratios
    @property
    def lambda_up(self) -> float:
        """Lambda_u = -(S_x - f cos(delta)) / (S_z - f sin(delta)) [-], eq. (4).

        Torque-to-force ratio T / (F r) to raise the load F at constant speed.
        """
        return self._lam_u

    @property
    def lambda_down_printed(self) -> float:
        """Lambda_d = -(S_x + f cos(delta)) / (S_z + f sin(delta)) [-], eq. (4) literally.

        Negative for a self-locking screw (the paper's: -0.1047). It is the signed ratio
        T / (F r) at constant lowering speed with T positive in the *raising* sense: a negative
        value means the motor must drive the load down.
        """
        return self._lam_dp

    @property
    def lambda_down(self) -> float:
        """Lambda_d in the paper's positive convention [-]: ``-lambda_down_printed``.

        The torque-to-force ratio T / (F r) needed to lower the load F against friction (T in the
        lowering sense); positive exactly when the screw is self-locking. The paper quotes this
        number (0.1046 for f = 0.15).
        """
        return self._lam_d

    @property
    def efficiency_up(self) -> float:
        """Efficiency when raising, tan(delta) / Lambda_u [-]: work on the load per motor work."""
        return self._tan / self._lam_u

    @property
    def efficiency_down(self) -> float:
        """Back-driving efficiency, lambda_down_printed / tan(delta) [-].

        Motor work recovered per work released by the load when the load drives the screw
        down. Negative when the screw is self-locking (the load cannot back-drive it).
        """
        return self._lam_dp / self._tan

    @property
    def self_locking_friction(self) -> float:
        """Friction f* = tan(delta) cos(alpha_n) [-] at which eq. (4)'s Lambda_d vanishes.

        For f > f* the screw is self-locking.
        """
        return self._tan * math.cos(self._alpha_n)

    @property
    def self_locking(self) -> bool:
        """True if the load cannot back-drive the screw (Lambda_d printed < 0, f > f*)."""
        return self._lam_dp < 0.0

    # ------------------------------------------------------- eq. (3), vectorised
    def lambda_for(self, velocity, signed: bool = False):
        """Lambda of eq. (3) for a nut velocity [m/s] (or any quantity with its sign).

        Parameters
        ----------
        velocity : float or array_like
            Nut velocity (sign only is used). Up (>= 0) gives Lambda_u, down (< 0) gives
            Lambda_d; NaN gives NaN.
        signed : bool
            If False (default, the paper's convention), Lambda_d = ``lambda_down`` (positive when
            self-locking). If True, Lambda_d = ``lambda_down_printed``, so that T = F r Lambda is
            the quasi-static torque with T positive in the raising sense.

        Returns
        -------
        float or numpy.ndarray
            Lambda [-], a float for scalar input, else an array of the input's shape.
        """
        down = self._lam_dp if signed else self._lam_d
        if isinstance(velocity, (float, int)):
            if velocity >= 0:
                return self._lam_u
            return down if velocity < 0 else math.nan
        v = np.asarray(velocity, dtype=float)
        out = np.where(v >= 0, self._lam_u, np.where(v < 0, down, np.nan))
        return out if out.ndim else float(out)

    def motor_torque(self, force, velocity, signed: bool = False):
        """Motor torque T = F r Lambda [N m], eq. (3).

        Parameters
        ----------
        force : float or array_like
            Axial force on the nut F (the paper's tau_1) [N].
        velocity : float or array_like
            Nut velocity [m/s], selects Lambda_u / Lambda_d (see :meth:`lambda_for`).
        signed : bool
            Lambda_d convention, see :meth:`lambda_for`.

        Returns
        -------
        float or numpy.ndarray
            T [N m] (broadcast of ``force`` and ``velocity``).
        """
        lam = self.lambda_for(velocity, signed)
        if isinstance(force, (float, int)) and isinstance(lam, float):
            return force * self.radius * lam
        return np.asarray(force, dtype=float) * self.radius * lam

    def nut_force(self, torque, velocity, signed: bool = False):
        """Axial force on the nut F = T / (r Lambda) [N] from the motor torque T [N m]: the
        inverse of eq. (3), :meth:`motor_torque` (``velocity`` and ``signed`` as there).

        Returns
        -------
        float or numpy.ndarray
            F [N]. Exactly at the self-locking boundary (f = f*, Lambda_d = 0) the downward value
            is +-inf (or NaN for zero torque), as in numpy division.
        """
        lam = self.lambda_for(velocity, signed)
        if isinstance(torque, (float, int)) and isinstance(lam, float):
            den = self.radius * lam
            if den != 0.0:
                return torque / den
            return math.copysign(math.inf, torque * math.copysign(1.0, den)) if torque else math.nan
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.asarray(torque, dtype=float) / (self.radius * lam)

    def nut_travel(self, angle):
        """Nut travel x = phi r tan(delta) [m] for a screw rotation phi [rad] (text of eq. (4))."""
        if isinstance(angle, (float, int)):
            return angle * self._travel_per_rad
        return np.asarray(angle, dtype=float) * self._travel_per_rad

    def screw_angle(self, travel):
        """Screw rotation phi = x / (r tan(delta)) [rad] for a nut travel x [m]."""
        if isinstance(travel, (float, int)):
            return travel / self._travel_per_rad
        return np.asarray(travel, dtype=float) / self._travel_per_rad


def screw_force_coefficients(lambda_up: float, lambda_down: float) -> tuple[float, float]:
    """(a, b) [-] with 1 / Lambda_u = a - b and 1 / Lambda_d = a + b.

    They split eq. (3) for a motor torque T into a force and a Coulomb friction on the nut,
    F = T / (r Lambda) = a T / r - (b T / r) sgn(x') for x' != 0 (Lambda_u up, Lambda_d down):
    :func:`screw_nut_force`. The MuJoCo plant (:mod:`pinilc.sim.plants.mujoco_plant`) takes its two
    coefficients from here.

    Parameters
    ----------
    lambda_up, lambda_down : float
        Lambda_u and Lambda_d of eq. (3) (non-zero; Lambda_d positive for a self-locking screw
        in the paper's convention, negative under ``signed``).
    """
    return (0.5 * (1.0 / lambda_up + 1.0 / lambda_down),
            0.5 * (1.0 / lambda_down - 1.0 / lambda_up))


def screw_nut_force(torque: float, radius: float, lambda_up: float, lambda_down: float,
                    velocity: float = 0.0) -> tuple[float, float]:
    """The nut force of eq. (3) for a motor torque T, as a simulator with Coulomb joint friction
    (MuJoCo's ``dof_frictionloss``) takes it: ``(force, friction)`` [N, N].

    With (a, b) of :func:`screw_force_coefficients` and c = b T / r:

    * c >= 0 (T >= 0 for the paper's self-locking screw): ``force`` = a T / r is applied on the
      nut's slide and ``friction`` = c is a Coulomb friction on it (the simulator decides stick
      or slip). While the nut slides the two make F = T / (r Lambda) with Lambda by its
      direction; it is held where |a T / r - load| <= c, i.e. the self-locking band
      load r Lambda_d <= T <= load r Lambda_u of :func:`self_locking_band`.
    * c < 0 (the screw's friction would aid the motion, not a friction): ``force`` =
      T / (r Lambda) with Lambda by the sign of ``velocity`` (>= 0: up, Lambda_u), applied
      explicitly, and ``friction`` = 0.

    These are the numbers the MuJoCo plant applies at each step (``qfrc_applied`` and the
    screw's part of ``dof_frictionloss``; tested bit for bit); it also redoes an aided step
    with the other Lambda when the new velocity has the other sign.

    Parameters
    ----------
    torque : float
        Motor torque T [N m].
    radius : float
        Mean thread radius r [m] (> 0).
    lambda_up, lambda_down : float
        Lambda_u, Lambda_d of eq. (3).
    velocity : float
        The nut's velocity (its sign only), used when c < 0.

    Returns
    -------
    tuple of float
        (force [N] to apply on the nut, friction >= 0 [N] to add to the nut's Coulomb
        friction).
    """
    a, b = screw_force_coefficients(lambda_up, lambda_down)
    c = b * torque / radius
    if c >= 0.0:
        return a * torque / radius, c
    lam = lambda_up if velocity >= 0.0 else lambda_down
    return 1.0 / (radius * lam) * torque, 0.0


def self_locking_band(load: float, radius: float, lambda_up: float,
                      lambda_down: float) -> tuple[float, float]:
    """The motor torques (T_low, T_high) = (load r Lambda_d, load r Lambda_u) [N m] that hold a
    nut carrying ``load`` [N] (e.g. the weight M g) at rest: between them the friction of
    :func:`screw_nut_force` holds the nut, outside it the nut slides (down below T_low, up above
    T_high). For the paper's screw and arm (M g = 136 N, r = 16 mm) 0.228 .. 0.450 N m."""
    return load * radius * lambda_down, load * radius * lambda_up


def textbook_torque_ratios(pitch: float, radius: float, thread_angle_deg: float,
                           friction: float, exact: bool = True,
                           lead_angle_mode: str = "exact") -> tuple[float, float]:
    """Power-screw torque ratios (T_R / (F r), T_L / (F r)) from Shigley, ch. 8.

    An independent check of eq. (4), written in Shigley's variables (mean diameter
    d_m = 2 r, lead l):

    * simplified (``exact=False``), flank angle alpha = psi in the axial plane:
      T_R = F d_m / 2 (l + pi f d_m sec(alpha)) / (pi d_m - f l sec(alpha)),
      T_L = F d_m / 2 (pi f d_m sec(alpha) - l) / (pi d_m + f l sec(alpha));
    * exact (``exact=True``): sec(alpha) replaced by sec(alpha_n), with the normal-plane flank
      angle tan(alpha_n) = tan(alpha) cos(lambda), lambda the lead angle.

    Parameters
    ----------
    pitch : float
        Lead l per revolution [m] (single-start screw).
    radius : float
        Mean thread radius r = d_m / 2 [m].
    thread_angle_deg : float
        Flank half-angle alpha (the paper's psi) [deg].
    friction : float
        Friction coefficient f [-].
    exact : bool
        Use the normal-plane flank angle alpha_n (True) or the axial alpha (False).
    lead_angle_mode : {"exact", "paper"}
        ``"exact"`` (Shigley): tan(lambda) = l / (pi d_m). ``"paper"``: lambda = l / (pi d_m),
        i.e. Shigley's formulas evaluated with the effective lead pi d_m tan(l / (pi d_m)), to
        compare with a :class:`ScrewNut` in ``"paper"`` mode.

    Returns
    -------
    tuple of float
        (T_R / (F r), T_L / (F r)) [-]: raising ratio (= Lambda_u) and lowering ratio (positive
        when self-locking, = ``ScrewNut.lambda_down``).
    """
    check_choice("lead_angle_mode", lead_angle_mode, LEAD_ANGLE_MODES,
                 context="textbook_torque_ratios")
    d_m = 2.0 * radius
    lam = lead_angle(pitch, radius, lead_angle_mode)
    # Shigley's lead l satisfies tan(lambda) = l / (pi d_m): the pitch itself in "exact" mode.
    lead = pitch if lead_angle_mode == "exact" else math.pi * d_m * math.tan(lam)
    alpha = math.radians(thread_angle_deg)
    if exact:
        alpha = math.atan(math.tan(alpha) * math.cos(lam))
    sec = 1.0 / math.cos(alpha)
    f = friction
    t_r = d_m / 2.0 * (lead + math.pi * f * d_m * sec) / (math.pi * d_m - f * lead * sec)
    t_l = d_m / 2.0 * (math.pi * f * d_m * sec - lead) / (math.pi * d_m + f * lead * sec)
    return t_r / radius, t_l / radius


def friction_for_lambda(value: float, direction: str, screw: ScrewNut | None = None) -> float:
    """Friction f [-] for which eq. (4) gives a target Lambda on a screw's geometry.

    Inverts Lambda_u = (t + f s) / (1 - f t s) and Lambda_d = (f s - t) / (1 + f t s)
    (positive convention), with t = tan(delta), s = sec(alpha_n).

    Parameters
    ----------
    value : float
        Target Lambda [-] (``lambda_up`` or the positive-convention ``lambda_down``).
    direction : {"up", "down"}
        Which ratio ``value`` is.
    screw : ScrewNut, optional
        Geometry (pitch, radius, thread angle, lead-angle mode); default :meth:`ScrewNut.paper`.

    Returns
    -------
    float
        f [-] (may be negative if ``value`` is below the frictionless ratio).
    """
    check_choice("direction", direction, ("up", "down"), context="friction_for_lambda")
    screw = ScrewNut.paper() if screw is None else screw
    t, s = screw.tan_lead, 1.0 / math.cos(screw.normal_flank_angle)
    if direction == "up":
        return (value - t) / (s * (1.0 + value * t))
    return (value + t) / (s * (1.0 - value * t))


def quoted_vs_eq4(friction: float, lead_angle_mode: str = "paper") -> dict:
    """Compare eq. (4) on the paper's screw with the Lambdas the paper quotes for ``friction``.

    Parameters
    ----------
    friction : float
        A key of :data:`PAPER_QUOTED_LAMBDAS` (0.15 or 0.19).
    lead_angle_mode : {"paper", "exact"}
        Lead-angle mode of the screw.

    Returns
    -------
    dict
        ``friction``, ``lead_angle_mode``, ``lambda_up`` / ``lambda_down`` (eq. (4)),
        ``quoted_up`` / ``quoted_down``, ``rel_diff_up`` / ``rel_diff_down`` ((eq4 - quoted) /
        quoted), and ``friction_for_quoted_up`` / ``friction_for_quoted_down`` (the f at which
        eq. (4) would give the quoted value).
    """
    quoted = None
    for key, pair in PAPER_QUOTED_LAMBDAS.items():
        if math.isclose(key, float(friction)):
            quoted = pair
    if quoted is None:
        raise InvalidParameterError("friction", friction,
                                    "one of the quoted values " + ", ".join(
                                        map(repr, PAPER_QUOTED_LAMBDAS)), "quoted_vs_eq4")
    screw = ScrewNut(**{**PAPER_SCREW, "friction": friction}, lead_angle_mode=lead_angle_mode)
    up, down = screw.lambda_up, screw.lambda_down
    return {
        "friction": float(friction),
        "lead_angle_mode": lead_angle_mode,
        "lambda_up": up,
        "lambda_down": down,
        "quoted_up": quoted[0],
        "quoted_down": quoted[1],
        "rel_diff_up": (up - quoted[0]) / quoted[0],
        "rel_diff_down": (down - quoted[1]) / quoted[1],
        "friction_for_quoted_up": friction_for_lambda(quoted[0], "up", screw),
        "friction_for_quoted_down": friction_for_lambda(quoted[1], "down", screw),
    }
