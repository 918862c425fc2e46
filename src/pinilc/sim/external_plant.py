"""What the plants of other simulators share: a pinilc plant's coordinates around an engine's.

:class:`ExternalPlant` is the base of :class:`pinilc.sim.mujoco_plant.MujocoPlant` and
:class:`pinilc.sim.drake_plant.DrakePlant`: the joint coordinates and command units of
:class:`pinilc.model.plant.Plant` (the screw joint's y = scale x, the screw's Lambdas, the
torque limits), the state read back in those coordinates, the reset's checks, and the
arguments a twin of a pinilc plant or of a scenario's true plant is built from. Each engine
supplies its model, its step (``advance``) and :meth:`_positions` / :meth:`_velocities`.
"""

from __future__ import annotations

import numpy as np

from pinilc.validation import as_vector, check_real


class ExternalPlant:
    """A plant another simulator steps, in a pinilc plant's coordinates."""

    #: the engine's name in messages (the subclass's)
    ENGINE = "external plant"

    def _set_coordinates(self, joint_names, *, screw_joint: int, transmission: bool,
                         scale: float, radius: float, lambdas, torque_limit) -> None:
        """n, the screw joint tj (-1: none), whether it has a screw, y / x = scale, the
        screw's radius and (Lambda_u, Lambda_d), the torque limits (0 = none)."""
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

    @staticmethod
    def _scenario_plant(scenario):
        """(the scenario's true plant, ``{mass_scale, torque_limit}`` for :meth:`from_plant`):
        a robot from a URDF takes ``plant_mass_scale`` in the engine (the paper's arm has it in
        its generated URDF)."""
        from pinilc.sim.plants import build_plant

        plant = build_plant(scenario)
        mass_scale = None
        if scenario.mismatched and not scenario.paper_robot:
            mass_scale = scenario.per_joint("plant_mass_scale", plant.n)
        return plant, dict(mass_scale=mass_scale,
                           torque_limit=scenario.per_joint("torque_limit", plant.n))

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
