"""What the plants of other simulators share: a pinilc plant's coordinates around an engine's.

:class:`ExternalPlant` is the base of :class:`pinilc.sim.plants.mujoco_plant.MujocoPlant` and
:class:`pinilc.sim.plants.drake_plant.DrakePlant`: the joint coordinates and command units of
:class:`pinilc.model.plant.Plant` (the screw joint's y = scale x, the screw's Lambdas, the
torque limits), the state read back in those coordinates, the reset's checks, and the
arguments a twin of a pinilc plant or of a scenario's true plant is built from. Each engine
supplies its model, its step (``advance``) and :meth:`_positions` / :meth:`_velocities`.
"""

from __future__ import annotations

import math

import numpy as np

from pinilc.errors import InvalidParameterError
from pinilc.validation import as_vector, check_positive, check_real


class ExternalPlant:
    """A plant another simulator steps, in a pinilc plant's coordinates.

    The constructor arguments every subclass takes (besides its engine's own):

    Parameters
    ----------
    urdf_xml : str
        The robot's URDF text (geometry is ignored).
    joint_names : sequence of str
        The movable joints in pinilc's order (the n coordinates).
    g : float
        Gravitational acceleration [m/s^2] along -z.
    locked : mapping, optional
        ``{joint name: value}`` of joints fixed at a reference value [rad or m].
    screw_joint : int
        The joint the screw drives (0-based), -1 for none.
    transmission : bool
        The screw joint's command is the motor torque T (``screw_angle``, ``nut_position``);
        False: the nut force F (``direct``).
    scale : float
        y = scale x on the screw joint (1 / (r tan(delta)) in ``screw_angle``, else 1).
    radius : float
        Mean thread radius r [m].
    lambdas : (float, float)
        (Lambda_u, Lambda_d) of eq. (3) (Lambda_d negative under the ``signed`` convention).
    mass_scale : sequence of float, optional
        Mass and inertia factor of the bodies each joint moves (``plant_mass_scale``).
    torque_limit : sequence of float, optional
        |u_j| <= limit_j on the commands (0 = none), applied before the disturbance.

    Attributes
    ----------
    n : int
        Number of joints (coordinates).
    timestep : float
        The engine's step h [s].
    """

    #: the engine's name in messages (the subclass's)
    ENGINE = "external plant"

    def _set_coordinates(self, joint_names, timestep, *, screw_joint: int, transmission: bool,
                         scale: float, radius: float, lambdas, torque_limit) -> tuple[str, ...]:
        """The engine's step h (checked), n, the screw joint tj (-1: none), whether it has a
        screw, y / x = scale, the screw's radius and (Lambda_u, Lambda_d), the torque limits
        (0 = none); returns the joint names."""
        self.timestep = check_positive("timestep", timestep, unit="s",
                                       context=type(self).__name__)
        names = tuple(joint_names)
        self.n = n = len(names)
        self.tj = int(screw_joint)
        self.transmission = bool(transmission) and self.tj >= 0
        self.scale = float(scale) if self.tj >= 0 else 1.0
        self.radius = float(radius)
        self.lambda_up, self.lambda_down = (float(x) for x in lambdas)
        self.limits = (np.zeros(n) if torque_limit is None
                       else as_vector("torque_limit", torque_limit, n))
        self._limited = self.limits > 0.0
        self._any_limit = bool(self._limited.any())
        return names

    # ---------------------------------------------------------------- constructors
    @classmethod
    def _twin_arguments(cls, plant, *, mass_scale=None, torque_limit=None) -> dict:
        """The constructor's arguments for the twin of a :class:`pinilc.model.plant.Plant`:
        its URDF text, locked joints, screw, coordinate, Lambdas, gears, and what only it has
        (``extra_viscous``, ``extra_coulomb``, ``payload``)."""
        from pinilc.errors import ModelError

        arm = plant.arm
        if not arm.urdf_xml:
            raise ModelError(arm.name, f"has no URDF text for {cls.ENGINE}")
        return dict(urdf_xml=arm.urdf_xml, joint_names=arm.joint_names, g=plant.g,
                    locked=arm.locked, screw_joint=plant.tj, transmission=plant.transmission,
                    scale=plant.scale, radius=plant.radius,
                    lambdas=(plant.lambda_up, plant.lambda_down), gears=plant.gears,
                    mass_scale=mass_scale, torque_limit=torque_limit,
                    damping=plant.extra_viscous, coulomb=plant.extra_coulomb,
                    payload=plant.payload)

    @classmethod
    def _scenario_plant(cls, scenario):
        """(the scenario's true plant, ``{mass_scale, torque_limit}`` for :meth:`from_plant`):
        a robot from a URDF takes ``plant_mass_scale`` in the engine (the paper's arm has it in
        its generated URDF); ``plant_length_scale`` refused on a robot from a URDF."""
        from pinilc.sim.plants.build import build_plant

        if not scenario.paper_robot and tuple(scenario.plant_length_scale) != (1.0, 1.0):
            raise InvalidParameterError(
                "plant_length_scale", list(scenario.plant_length_scale),
                f"1 for the {cls.ENGINE} plant of a robot from a URDF (it reads the URDF text, "
                "whose geometry pinilc does not rewrite); the built-in plant scales it",
                cls.__name__)
        plant = build_plant(scenario)
        mass_scale = None
        if scenario.mismatched and not scenario.paper_robot:
            mass_scale = scenario.per_joint("plant_mass_scale", plant.n)
        return plant, dict(mass_scale=mass_scale,
                           torque_limit=scenario.per_joint("torque_limit", plant.n))

    # ---------------------------------------------------------------- stepping
    def advance(self, u, steps: int) -> None:
        """Hold the command u (n,) for ``steps`` steps of the engine.

        Parameters
        ----------
        u : array_like
            Commands in the coordinate's units: the motor torque T [N m] on the screw joint
            (``screw_angle``, ``nut_position``), the nut force [N] in ``direct``, joint torques
            [N m] (forces [N]) elsewhere; clipped to ``torque_limit``. Each step adds
            d_m sin(t) to every joint's command.
        steps : int
            Number of the engine's steps (>= 1).

        Raises
        ------
        ShapeError
            If ``u`` is not a finite (n,) vector.
        InvalidParameterError
            If ``steps`` is not an integer >= 1.
        SimulationError
            If the engine finds the state non-finite or diverged.
        """
        u = np.array(u, dtype=float)  # a copy; validated below only when it looks wrong
        if u.shape != (self.n,) or not math.isfinite(sum(u.tolist())):
            u = as_vector("u", u, self.n)
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
            raise InvalidParameterError("steps", steps, "an integer >= 1",
                                        f"{type(self).__name__}.advance")
        if self._any_limit:
            lim = self.limits[self._limited]
            u[self._limited] = np.clip(u[self._limited], -lim, lim)
        self._advance(u, int(steps))

    def _advance(self, u: np.ndarray, steps: int) -> None:
        """The engine's steps under the checked, clipped command ``u``."""
        raise NotImplementedError

    # ---------------------------------------------------------------- state
    def _positions(self) -> np.ndarray:
        """The engine's generalised positions (its order, nut coordinates)."""
        raise NotImplementedError

    def _velocities(self) -> np.ndarray:
        """The engine's generalised velocities (its order, nut coordinates)."""
        raise NotImplementedError

    def _nut_state(self, q, v, disturbance) -> tuple[np.ndarray, np.ndarray]:
        """The reset's (q, v) checked and in nut coordinates (x on the screw joint), and the
        disturbance amplitude d_m [command units] of d(t) = d_m sin(t) kept."""
        q = as_vector("q", q, self.n).copy()  # as_vector may return the caller's array
        v = as_vector("v", v, self.n).copy()
        self._dm = check_real("disturbance", disturbance,
                              context=f"{type(self).__name__}.reset")
        if self.tj >= 0:
            q[self.tj] /= self.scale
            v[self.tj] /= self.scale
        return q, v

    @property
    def q(self) -> np.ndarray:
        """Joint coordinates (n,) (the screw joint's y = scale x), a copy."""
        q = self._positions()[self._qadr]
        if self.tj >= 0:
            q[self.tj] *= self.scale
        return q

    @property
    def v(self) -> np.ndarray:
        """Joint velocities (n,) in the coordinates, a copy."""
        v = self._velocities()[self._dadr]
        if self.tj >= 0:
            v[self.tj] *= self.scale
        return v


__all__ = ["ExternalPlant"]
