"""The plant: a Pinocchio arm (any :class:`~pinilc.model.robot.Robot`) with its transmissions.

The paper's plant is the arm with joint 1 driven through the screw-nut, in a chosen coordinate.
Any robot may carry the screw-nut on one prismatic joint (``screw_joint``, 0-based; the paper's
lift is joint 0) and gears on its revolute joints (:class:`~pinilc.model.gear.Gear`).

Joint-1 coordinates (the ``coordinate`` setting), with x the nut travel [m] of the Pinocchio
model and F the axial force on the nut [N]:

``screw_angle``
    q1 = phi, the screw's rotation [rad]; x = phi r tan(delta); input the motor torque T
    [N m]. Eq. (8) literally: m11 = M r^2 Lambda tan(delta), G1 = M g r Lambda.
``nut_position``
    q1 = x [m]; input the motor torque T; motor-referred inertia M r Lambda, G1 = M g r Lambda.
``direct``
    q1 = x [m]; input the nut force F (transmission bypassed); m11 = M, G1 = M g.

Through the screw, F = T / (r Lambda) (eq. (3)), Lambda = Lambda_u while the nut moves up
(x' >= 0) and Lambda_d while it moves down. The disturbance acts on the actuator side
(added to T, or to F in ``direct``). Everything the controller sees (q, q', commands) is in the
coordinate's units; the rigid-body dynamics are Pinocchio's ABA / RNEA / CRBA on (x, q2, q3).
For another robot "joint 1" reads "the screw joint" ``tj``; without a screw (``screw=None``)
every command is the joint's generalised force and ``tj = -1``.

A geared joint's command is the motor torque referred to the joint, N T [N m]; the gear adds
the rotor's inertia N^2 J_m to M's diagonal (Pinocchio's ``model.armature``) and, on the joint
side, the friction torque Fc sgn(q') + b q' (:meth:`Plant.friction`; the simulator evaluates it
at the step's measured velocity), and its efficiency by the direction of power: the joint
receives :meth:`Plant.gear_gain` x u (eta_f u driven, u / eta_b back-driven; the simulator
evaluates it at the step's measured velocity and the command of the step before).

A plant may differ from the model its controller believes in by what only it has
(``extra_viscous``, ``extra_coulomb``: joint-side friction in Pinocchio's coordinates, added
like a gear's; ``payload``: a mass on the last moving link); the nominal model is built without
them (:func:`pinilc.sim.plants.build.build_plant`).
"""

from __future__ import annotations

import math
import threading

import numpy as np
import pinocchio as pin

from pinilc.errors import InvalidParameterError
from pinilc.model.robot import ThreadData, payload_inertia
from pinilc.validation import as_vector, check_choice, check_positive, nonnegative_vector

COORDINATES = ("screw_angle", "nut_position", "direct")
LAMBDA_CONVENTIONS = ("paper", "signed")


def _nonnegative(label: str, x, n: int) -> np.ndarray:
    """``x`` as n finite numbers >= 0 (one number for all), or an error naming ``label``."""
    return nonnegative_vector(label, np.ravel(x).tolist() * n if np.size(x) == 1 else x, n,
                              context="Plant")


def joint1_units(coordinate: str) -> tuple[str, str]:
    """Units of joint 1's position and velocity in a joint-1 coordinate."""
    return ("rad", "rad/s") if coordinate == "screw_angle" else ("m", "m/s")


def coordinate_units(kinds, tj: int = -1, coordinate: str = "direct") -> dict:
    """Units per joint of "pos", "vel", "cmd" for joints of ``kinds`` ('revolute',
    'continuous', 'prismatic'), the screw joint ``tj`` in ``coordinate``."""
    pos, vel, cmd = [], [], []
    for j, kind in enumerate(kinds):
        if j == tj:
            p, v = joint1_units(coordinate)
            c = "N" if coordinate == "direct" else "N m"
        elif kind == "prismatic":
            p, v, c = "m", "m/s", "N"
        else:
            p, v, c = "rad", "rad/s", "N m"
        pos.append(p)
        vel.append(v)
        cmd.append(c)
    return {"pos": tuple(pos), "vel": tuple(vel), "cmd": tuple(cmd)}


class Plant(ThreadData):
    """An arm with its transmissions, in a screw-joint coordinate (see the module docstring).

    Parameters
    ----------
    arm : pinilc.model.robot.Robot
        The rigid-body model (the paper's :class:`~pinilc.model.arm.Arm`: q1 = nut travel [m]).
    screw : pinilc.model.screw.ScrewNut or None
        The screw-nut of joint ``screw_joint``; None: no screw.
    coordinate : str
        One of ``COORDINATES`` (the screw joint's coordinate; ignored without a screw).
    lambdas : (float, float) or None
        (Lambda_u, Lambda_d) to use; None takes eq. (4) from ``screw`` (Lambda_d with the
        paper's positive sign, or eq. (4)'s literal negative one under ``convention='signed'``).
    convention : str
        ``'paper'``: Lambda_d > 0 as the paper quotes it; ``'signed'``: eq. (4) as printed
        (Lambda_d < 0 for a self-locking screw), which flips the sign of the plant's gain while
        the nut moves down.
    screw_joint : int
        The prismatic joint the screw drives (0-based; the paper's lift: 0).
    gears : mapping, optional
        ``{joint index: Gear}`` on revolute or continuous joints.
    extra_viscous, extra_coulomb : sequence of float, optional
        Joint-side friction b_j q'_j and Fc_j sgn(q'_j) (n,) the plant has beyond its gears'
        (the scenario's ``plant_damping`` / ``plant_coulomb``), in Pinocchio's coordinates
        (on the screw joint the nut: N s/m and N), added to :attr:`viscous` / :attr:`coulomb`.
    payload : (float, sequence of float), optional
        ``(mass, com)``: a payload fixed to the last moving link
        (:meth:`~pinilc.model.robot.Robot.with_payload`; ``plant_payload_mass`` /
        ``plant_payload_com``); :attr:`arm` is then a copy carrying it.

    Attributes
    ----------
    data : pinocchio.Data
        The calling thread's Data of :attr:`model` (:attr:`data`): each thread has its own, so
        threads sharing one plant do not overwrite each other's results. Every dynamics method
        takes ``data=`` (one of :meth:`create_data`, owned by the caller) and uses this one by
        default.
    """

    def __init__(self, arm, screw=None, coordinate: str = "screw_angle", lambdas=None,
                 convention: str = "paper", *, screw_joint: int = 0, gears=None,
                 extra_viscous=None, extra_coulomb=None, payload=None):
        check_choice("coordinate", coordinate, COORDINATES, context="Plant")
        check_choice("lambda_convention", convention, LAMBDA_CONVENTIONS, context="Plant")
        self.payload = None
        if payload is not None:
            mass, com = payload
            payload_inertia(mass, com)  # checks both
            if float(mass) > 0.0:
                arm = arm.with_payload(mass, com)  # a copy: a cached Robot is never changed
                self.payload = (float(mass), tuple(float(c) for c in np.ravel(com)))
        self.arm = arm
        self.screw = screw
        self.n = int(arm.model.nv)
        self.convention = convention
        self.gears = dict(gears or {})
        if screw is None:
            self.coordinate = "direct"
            self.tj = -1
            self.lambda_up = self.lambda_down = 1.0
            self.radius = 0.0
            self.transmission = False
            self.scale = 1.0
        else:
            tj = int(screw_joint)
            kinds = getattr(arm, "joint_kinds", None)
            if not 0 <= tj < self.n or (kinds is not None and kinds[tj] != "prismatic"):
                allowed = [i for i, k in enumerate(kinds or ()) if k == "prismatic"]
                raise InvalidParameterError("screw_joint", screw_joint,
                                            f"the index of a prismatic joint (here: {allowed})",
                                            "Plant")
            self.tj = tj
            self.coordinate = coordinate
            lam_u, lam_d = self._lambdas(screw, lambdas, convention)
            self.lambda_up = float(lam_u)
            self.lambda_down = float(lam_d)
            self.radius = screw.radius
            self.transmission = coordinate != "direct"
            # y_tj = scale * x  (y_tj the controller's coordinate of the screw joint)
            self.scale = (1.0 / (screw.radius * screw.tan_lead) if coordinate == "screw_angle"
                          else 1.0)
        model = arm.model
        if self.gears:
            model = model.copy()
            for j, gear in self.gears.items():
                if not 0 <= j < self.n or arm.joint_kinds[j] == "prismatic":
                    raise InvalidParameterError("gear_ratio", {j: gear.ratio},
                                                "gears on revolute or continuous joints only",
                                                "Plant")
                model.armature[arm.model.joints[j + 1].idx_v] += gear.reflected_inertia
        self.model = model
        self._local = threading.local()
        # per joint: the friction only the plant has (plant_damping, plant_coulomb) plus the
        # gears', and the gears' efficiency's alpha and beta (Gear; 0 on joints without a gear)
        self.extra_viscous, self.extra_coulomb = (
            np.zeros(self.n) if x is None else np.array(_nonnegative(label, x, self.n))
            for label, x in (("plant_damping", extra_viscous), ("plant_coulomb", extra_coulomb)))
        coulomb, viscous = self.extra_coulomb.copy(), self.extra_viscous.copy()
        alpha, beta = np.zeros(self.n), np.zeros(self.n)
        for j, gear in self.gears.items():
            coulomb[j] += gear.coulomb
            viscous[j] += gear.viscous
            alpha[j], beta[j] = gear.efficiency_coulomb, gear.efficiency_linear
        self.coulomb, self.viscous = coulomb, viscous
        self.efficiency_coulomb, self.efficiency_linear = alpha, beta
        self.has_friction = bool(np.any(coulomb > 0) or np.any(viscous > 0))
        self.has_efficiency = not all(gear.lossless for gear in self.gears.values())
        self.total_mass = float(sum(model.inertias[j].mass for j in range(1, model.njoints)))
        self.g = float(-model.gravity.linear[2])

    @staticmethod
    def _lambdas(screw, lambdas, convention):
        if lambdas is None:
            lam_u = screw.lambda_up
            lam_d = screw.lambda_down_printed if convention == "signed" else screw.lambda_down
        else:
            lam_u, lam_d = lambdas
            lam_u = check_positive("lambda_up", lam_u, context="Plant")
            lam_d = float(lam_d)
            if not math.isfinite(lam_d) or lam_d == 0.0:
                raise InvalidParameterError("lambda_down", lam_d, "a finite non-zero number",
                                            "Plant")
            if convention == "signed" and lam_d > 0:
                lam_d = -lam_d
        if lam_d == 0.0:
            raise InvalidParameterError("lambda_down", lam_d, "non-zero (eq. (4) gives 0 at the "
                                        "self-locking limit: F = T / (r Lambda) is undefined)",
                                        "Plant")
        return lam_u, lam_d

    # ----------------------------------------------------------- screw-joint maps
    def lam(self, v1: float) -> float:
        """Lambda for a screw-joint velocity (>= 0: nut moving up)."""
        return self.lambda_up if v1 >= 0.0 else self.lambda_down

    def force_gain(self, lam: float) -> float:
        """F / (u_tj + d): 1 / (r Lambda) through the screw (eq. (3)), 1 in ``direct``."""
        return 1.0 / (self.radius * lam) if self.transmission else 1.0

    def joint1_mass(self, lam: float) -> float:
        """The paper's m11 in the coordinate: M r^2 Lambda tan(delta) | M r Lambda | M (eq. (8)),
        M the arm's whole mass (the lift carries it all)."""
        return self.total_mass / (self.scale * self.force_gain(lam))

    def joint1_gravity(self, lam: float) -> float:
        """The paper's G1 in the coordinate: M g r Lambda (screw_angle, nut_position) or M g."""
        return self.total_mass * self.g / self.force_gain(lam)

    def to_nut(self, q, v):
        """(q, v) in the coordinate -> (q, v) of the Pinocchio model (q_tj = nut travel)."""
        qn = np.array(q, dtype=float)
        vn = np.array(v, dtype=float)
        if self.tj >= 0:
            qn[..., self.tj] /= self.scale
            vn[..., self.tj] /= self.scale
        return qn, vn

    def from_nut(self, qn, vn):
        """Inverse of :meth:`to_nut`."""
        q = np.array(qn, dtype=float)
        v = np.array(vn, dtype=float)
        if self.tj >= 0:
            q[..., self.tj] *= self.scale
            v[..., self.tj] *= self.scale
        return q, v

    def motor_torque(self, nut_force: float, lam: float) -> float:
        """T = F r Lambda (eq. (3)); NaN in ``direct`` (no motor modelled)."""
        return nut_force * self.radius * lam if self.transmission else math.nan

    def nut_force_split(self, command: float, velocity: float = 0.0) -> tuple[float, float]:
        """The screw joint's command as a simulator whose nut is a slide joint with Coulomb
        friction takes it: ``(force, friction)`` [N, N], the force to apply on the nut and the
        Coulomb friction to add to the slide's (MuJoCo's ``qfrc_applied`` and
        ``dof_frictionloss``).

        Through the screw (``screw_angle``, ``nut_position``: the command is the motor torque
        T) it is :func:`~pinilc.model.screw.screw_nut_force` with this plant's radius
        and Lambdas: eq. (3), F = T / (r Lambda) by the nut's direction, with the self-locking
        band held by the friction. In ``direct`` (the command is the nut force) and without a
        screw: ``(command, 0.0)``. ``velocity``: the nut's (its sign only). With
        :meth:`to_nut` / :meth:`from_nut` (the coordinate map) it is what
        :class:`~pinilc.sim.plants.mujoco_plant.MujocoPlant` applies to the screw joint."""
        if not self.transmission:
            return float(command), 0.0
        from pinilc.model.screw import screw_nut_force

        return screw_nut_force(float(command), self.radius, self.lambda_up, self.lambda_down,
                               float(velocity))

    def configuration(self, q) -> np.ndarray:
        """Pinocchio's configuration for coordinates ``q`` (nut travel from the coordinate;
        cos/sin of a continuous joint)."""
        qn, _ = self.to_nut(q, np.zeros(np.shape(q)))
        return self.arm.configuration(qn)

    # ----------------------------------------------------------- dynamics
    def _lam_arg(self, v, lam):
        if self.tj < 0:
            return 1.0
        return self.lam(float(v[self.tj])) if lam is None else float(lam)

    def _vec(self, label, x):
        return as_vector(label, x, self.n)

    def _to_command(self, f, lam):
        """A generalised force (nut force on tj) in command units."""
        if self.tj >= 0:
            f[self.tj] = f[self.tj] / self.force_gain(lam)
        return f

    def friction(self, v) -> np.ndarray:
        """The joint-side friction Fc sgn(q') + b q' (n,) of the gears and of ``extra_*`` at
        Pinocchio's velocities ``v`` [N m; N on a prismatic joint]."""
        v = np.asarray(v, dtype=float)
        return self.coulomb * np.sign(v) + self.viscous * v

    def gear_gain(self, x, v) -> np.ndarray:
        """The gears' command-to-joint gain (n,) for the command (or joint torque) ``x`` at the
        joint velocities ``v`` (:func:`~pinilc.model.gear.efficiency_gain`; 1 on joints
        without a lossy gear)."""
        from pinilc.model.gear import efficiency_gain

        return efficiency_gain(x, np.asarray(v, dtype=float), self.efficiency_coulomb,
                               self.efficiency_linear)

    def _pin(self, q, v=None):
        qn, vn = self.to_nut(self._vec("q", q),
                             np.zeros(self.n) if v is None else self._vec("v", v))
        return self.arm.configuration(qn), vn

    def mass_matrix(self, q, lam=None, v=None, *, data=None) -> np.ndarray:
        """M in the coordinate's command units (eq. (8)), from CRBA: row tj divided by F / u,
        column tj by y / x; Lambda from ``lam`` or ``v``."""
        if lam is None:
            lam = self._lam_arg(np.zeros(self.n) if v is None else self._vec("v", v), None)
        x, _ = self._pin(q)
        M = pin.crba(self.model, self._data(data), x)
        M = np.triu(M) + np.triu(M, 1).T
        tj = self.tj
        if tj >= 0:
            M[tj, :] /= self.force_gain(lam)
            M[:, tj] /= self.scale
        return M

    def bias(self, q, v, lam=None, *, data=None) -> np.ndarray:
        """C(q, q') q' + G(q) (+ the gears' friction) in the coordinate's command units."""
        lam = self._lam_arg(self._vec("v", v), lam)
        x, vn = self._pin(q, v)
        b = pin.rnea(self.model, self._data(data), x, vn, np.zeros(self.n)).copy()
        b += self.friction(vn)
        return self._to_command(b, lam)

    def coriolis_matrix(self, q, v, *, data=None) -> np.ndarray:
        """C(q, q') in nut coordinates (the paper's: row and column 1 vanish, joint 1 is
        decoupled)."""
        x, vn = self._pin(q, v)
        return pin.computeCoriolisMatrix(self.model, self._data(data), x, vn).copy()

    def gravity(self, q, lam, *, data=None) -> np.ndarray:
        """G(q) in the coordinate's command units (the paper's: G2 = G3 = 0)."""
        x, _ = self._pin(q)
        g = pin.computeGeneralizedGravity(self.model, self._data(data), x).copy()
        return self._to_command(g, lam)

    def inverse_dynamics(self, q, v, a, lam=None, *, data=None) -> np.ndarray:
        """Commands u (T or F for the screw joint, torques for the others) giving accelerations
        ``a`` (RNEA, plus the gears' friction)."""
        lam = self._lam_arg(self._vec("v", v), lam)
        x, vn = self._pin(q, v)
        an = self._vec("a", a).copy()
        if self.tj >= 0:
            an[self.tj] /= self.scale
        tau = pin.rnea(self.model, self._data(data), x, vn, an).copy() + self.friction(vn)
        if self.has_efficiency:
            tau /= self.gear_gain(tau, vn)
        return self._to_command(tau, lam)

    def forward_dynamics(self, q, v, u, lam=None, *, data=None) -> np.ndarray:
        """Accelerations in the coordinate for commands ``u`` (ABA, eq. (6) without d)."""
        lam = self._lam_arg(self._vec("v", v), lam)
        x, vn = self._pin(q, v)
        tau = self._vec("u", u).copy()
        if self.has_efficiency:
            tau *= self.gear_gain(tau, vn)
        if self.tj >= 0:
            tau[self.tj] = tau[self.tj] * self.force_gain(lam)
        tau -= self.friction(vn)
        a = pin.aba(self.model, self._data(data), x, vn, tau).copy()
        if self.tj >= 0:
            a[self.tj] *= self.scale
        return a

    def kinetic_energy(self, q, v, *, data=None) -> float:
        """Kinetic energy of the arm [J] (does not depend on the coordinate)."""
        x, vn = self._pin(q, v)
        return float(pin.computeKineticEnergy(self.model, self._data(data), x, vn))
