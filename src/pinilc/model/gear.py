"""The gear (reducer) of a revolute joint: ratio, rotor inertia, joint-side friction and an
efficiency by the direction of power (:class:`Gear`, :func:`efficiency_gain`); a worm gear takes
its efficiencies from the screw's eq. (4) (:class:`~pinilc.model.screw.ScrewNut`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pinilc.errors import InvalidParameterError
from pinilc.model.screw import ScrewNut
from pinilc.validation import check_nonnegative, check_open_interval, check_positive


def efficiency_gain(x, velocity, coulomb, linear):
    """The gear's command-to-joint gain 1 - beta - alpha s [-], s = -1 where the power x q' < 0
    and +1 elsewhere (vectorised; ``coulomb`` = alpha, ``linear`` = beta of :class:`Gear`):
    eta_f driven, 1 / eta_b back-driven, and eta_f at rest (q' = 0 counts as driven: the motor
    starts the motion, as the screw's x' = 0 counts as up). ``x`` is the command u (the joint
    receives gain u) or the joint torque tau (the command is tau / gain): both have the same
    sign. The one definition of the efficiency that the plant's model and the Pinocchio
    engine's step use; the MuJoCo plant applies its split (1 - beta) u - alpha |u| sgn(q'),
    the same law off rest, with MuJoCo's friction constraint deciding at rest."""
    power = np.asarray(x, dtype=float) * velocity
    return 1.0 - linear - coulomb * np.where(power < 0.0, -1.0, 1.0)


@dataclass(frozen=True)
class Gear:
    """A gear (reducer) on a revolute joint: ratio, rotor inertia, joint-side friction and an
    efficiency by the direction of power.

    The command of a geared joint is the motor torque referred to the joint, u = N T [N m]. The
    rotor's inertia J_m, seen through the ratio N, adds N^2 J_m to the joint's diagonal of M
    (Pinocchio's ``model.armature``); the friction torque opposing the motion on the joint side
    is Fc sgn(q') + b q' (Coulomb plus viscous).

    The efficiency is the gear's counterpart of the screw's Lambda. It follows the direction
    of *power*, u q'. (The screw's Lambda follows the nut's direction of motion, eq. (3); for
    the lift under its own weight that is the same thing: raising is the motor driving the
    load.)

    * forward (u q' > 0, the motor drives the load): the joint receives eta_f u;
    * backward (u q' < 0, the load drives the motor): the joint feels u / eta_b.

    Both forms are one expression, the split the MuJoCo plant uses for the screw
    (:mod:`pinilc.sim.plants.mujoco_plant`): with c_f = 1 - eta_f and c_b = 1 / eta_b - 1,

        tau_joint = (1 - beta) u - alpha |u| sgn(q'),  alpha = (c_f + c_b) / 2,
        beta = (c_f - c_b) / 2,

    a gain and a Coulomb friction of magnitude alpha |u| (alpha >= 0, so it always opposes the
    motion). At q' = 0 :meth:`transmitted` counts the gear as driven (eta_f u:
    :func:`efficiency_gain`).
    A worm gear's efficiencies are the screw's (:meth:`worm`: tan(l) / tan(l + phi) forward,
    tan(l - phi) / tan(l) backward for a square thread). A self-locking gear (eta_b <= 0, which
    no load can back-drive) is refused: it needs a stick regime per joint, which the step has
    for the screw's joint only.

    Parameters
    ----------
    ratio : float
        N > 0 (motor turns per joint turn).
    rotor_inertia : float
        J_m >= 0 [kg m^2] on the motor side.
    coulomb : float
        Fc >= 0 [N m] on the joint side.
    viscous : float
        b >= 0 [N m s/rad] on the joint side.
    efficiency_forward : float
        eta_f in (0, 1] [-] (1: lossless, the default).
    efficiency_backward : float
        eta_b in (0, 1] [-] (1: lossless, the default).
    """

    ratio: float = 1.0
    rotor_inertia: float = 0.0
    coulomb: float = 0.0
    viscous: float = 0.0
    efficiency_forward: float = 1.0
    efficiency_backward: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "ratio", check_positive("gear_ratio", self.ratio,
                                                         context="Gear"))
        for key, field in (("gear_rotor_inertia", "rotor_inertia"), ("gear_coulomb", "coulomb"),
                           ("gear_viscous", "viscous")):
            object.__setattr__(self, field, check_nonnegative(key, getattr(self, field),
                                                              context="Gear"))
        for key, field in (("gear_efficiency_forward", "efficiency_forward"),
                           ("gear_efficiency_backward", "efficiency_backward")):
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
                    or not 0.0 < value <= 1.0:
                raise InvalidParameterError(
                    key, value, "a number in (0, 1] (1 = lossless; a self-locking gear, "
                    "efficiency <= 0, is not modelled: it needs a stick regime per joint, which "
                    "the step has for the screw's joint only)", "Gear")
            object.__setattr__(self, field, float(value))

    @classmethod
    def worm(cls, ratio: float, lead_angle_deg: float, friction: float,
             pressure_angle_deg: float = 0.0, **kw) -> Gear:
        """A worm gear: its efficiencies are those of a screw with the worm's lead angle l,
        friction f and normal pressure angle phi_n (:class:`ScrewNut`'s ``efficiency_up`` and
        ``efficiency_down``: eq. (4) with the flank angle tan(psi) = tan(phi_n) / cos(l)).
        Shigley's worm-gear efficiencies, (cos phi_n - f tan l) / (cos phi_n + f cot l) with
        the worm driving and (cos phi_n - f cot l) / (cos phi_n + f tan l) back-driven, are the
        same numbers (tested). ``kw``: the other fields (rotor_inertia, coulomb, viscous)."""
        lead = check_open_interval("lead_angle_deg", lead_angle_deg, 0.0, 90.0, unit="deg",
                                   context="Gear.worm")
        if not 0.0 <= pressure_angle_deg < 90.0:
            raise InvalidParameterError("pressure_angle_deg", pressure_angle_deg,
                                        "an angle in [0, 90) deg", "Gear.worm")
        l_rad = math.radians(lead)
        psi = math.degrees(math.atan(math.tan(math.radians(pressure_angle_deg))
                                     / math.cos(l_rad)))
        screw = ScrewNut(pitch=2.0 * math.pi * math.tan(l_rad), radius=1.0,
                         thread_angle=max(psi, 1e-9), friction=friction, lead_angle_mode="exact")
        if screw.efficiency_down <= 0.0:
            raise InvalidParameterError(
                "friction", friction, f"below the self-locking friction "
                f"{screw.self_locking_friction:.6g} of a {lead:g} deg worm (a self-locking gear "
                "is not modelled: it needs a stick regime per joint)", "Gear.worm")
        return cls(ratio, efficiency_forward=screw.efficiency_up,
                   efficiency_backward=screw.efficiency_down, **kw)

    @property
    def efficiency_coulomb(self) -> float:
        """alpha = (c_f + c_b) / 2 >= 0: the efficiency's Coulomb part, alpha |u| sgn(q')."""
        return 0.5 * ((1.0 - self.efficiency_forward) + (1.0 / self.efficiency_backward - 1.0))

    @property
    def efficiency_linear(self) -> float:
        """beta = (c_f - c_b) / 2: the efficiency's linear part, the joint receives (1 - beta) u
        less the Coulomb part."""
        return 0.5 * ((1.0 - self.efficiency_forward) - (1.0 / self.efficiency_backward - 1.0))

    @property
    def lossless(self) -> bool:
        """True when both efficiencies are 1 (the default)."""
        return self.efficiency_forward == 1.0 and self.efficiency_backward == 1.0

    def transmitted(self, command, velocity):
        """The torque the joint receives for the command u (= N T) at the joint velocity q'
        [N m]: eta_f u when u q' >= 0, u / eta_b when u q' < 0 (vectorised), which off rest is
        (1 - beta) u - alpha |u| sgn(q')."""
        u = np.asarray(command, dtype=float)
        return efficiency_gain(u, velocity, self.efficiency_coulomb, self.efficiency_linear) * u

    def command_for(self, torque, velocity):
        """The command u that makes the joint receive ``torque`` at the joint velocity q' (the
        inverse of :meth:`transmitted`)."""
        tau = np.asarray(torque, dtype=float)
        return tau / efficiency_gain(tau, velocity, self.efficiency_coulomb,
                                     self.efficiency_linear)

    @property
    def reflected_inertia(self) -> float:
        """N^2 J_m [kg m^2], the rotor's inertia seen at the joint."""
        return self.ratio * self.ratio * self.rotor_inertia

    def motor_torque(self, command: float) -> float:
        """The motor torque T = command / N [N m]."""
        return command / self.ratio
