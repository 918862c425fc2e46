"""The plant of a scenario, and the nominal model its controller believes in."""

from __future__ import annotations

from pinilc.model.arm import Arm
from pinilc.model.parameters import ArmParameters
from pinilc.model.plant import Plant


def build_plant(scenario, params: ArmParameters | None = None, screw=None, *,
                nominal: bool = False) -> Plant:
    """The plant of a scenario (its robot, screw, coordinate, Lambdas, convention and gears).

    With the model-mismatch keys (``plant_mass_scale``, ``plant_length_scale``,
    ``plant_friction_scale``, all 1 by default) the simulated plant is perturbed;
    ``nominal=True`` builds the unperturbed model the controller believes in. The paper's arm
    is built from the [arm] keys (or ``params``); another robot from its URDF
    (``robot``), its body masses and inertias scaled by ``plant_mass_scale`` and its lengths by
    ``plant_length_scale`` (:meth:`~pinilc.model.robot.Robot.with_length_scale`).

    What only the plant has (zero by default) goes to the true plant alone, never to the
    nominal model: ``plant_damping`` and ``plant_coulomb`` to its joint friction
    (:attr:`Plant.viscous <pinilc.model.plant.Plant.viscous>`, ``coulomb``; not to the modelled
    gears), ``plant_payload_mass`` at ``plant_payload_com`` to the inertia of its last moving
    joint (on a copy of the robot: :meth:`~pinilc.model.robot.Robot.with_payload`).
    """
    mismatched = scenario.mismatched and not nominal
    if scenario.paper_robot:
        if params is None:
            params = scenario.plant_arm_parameters() if mismatched else scenario.arm_parameters()
        arm = Arm.from_parameters(params)
    else:
        arm = scenario.load_robot()
        if mismatched:
            arm = arm.with_inertia_scale(scenario.per_joint("plant_mass_scale", arm.n))
            if scenario.plant_length_scale[0] != 1.0:  # one number on a robot (robot.py)
                arm = arm.with_length_scale(scenario.plant_length_scale[0])
    tj = scenario.screw_index
    if tj >= 0 and screw is None:
        screw = scenario.plant_screw() if mismatched else scenario.screw()
    if tj < 0:
        screw = None
    lam = None
    if scenario.lambda_up is not None or scenario.lambda_down is not None:
        lam = scenario.lambdas()
    extra = {}
    if mismatched:
        n = arm.n
        extra = dict(extra_viscous=scenario.per_joint("plant_damping", n),
                     extra_coulomb=scenario.per_joint("plant_coulomb", n),
                     payload=(scenario.plant_payload_mass, scenario.plant_payload_com))
    return Plant(arm, screw, scenario.coordinate, lambdas=lam,
                 convention=scenario.lambda_convention, screw_joint=max(tj, 0),
                 gears=scenario.gears(), **extra)


__all__ = ["build_plant"]
