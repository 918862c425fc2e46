"""A scenario's true plant simulated by Drake: a second independent plant for run-time
controllers.

:class:`DrakePlant` has the interface of :class:`pinilc.sim.plants.mujoco_plant.MujocoPlant`: it
holds a Drake ``MultibodyPlant`` of the scenario's plant and advances it under a held command, in
the scenario's joint coordinates and command units (those of :class:`pinilc.model.plant.Plant`):
``reset(q, v, d_m)``, then ``advance(u, steps)`` once per control period, reading ``t``, ``q``,
``v`` (and ``nut_force``, ``lam``) in between, so :func:`pinilc.sim.runtime.loop.run_loop` drives it
unchanged (``plant = "drake"``, extra ``pinilc[drake]``). It owns its plant and context: two
plants run side by side.

The model
---------
The robot's URDF text (the paper's arm: :func:`pinilc.model.urdf.generate_urdf` of the plant's
masses and lengths; another robot: its file) is read by Drake's own URDF parser
(``pydrake.multibody.parsing.Parser``) after :func:`drake_urdf` has removed every ``<visual>``
and ``<collision>`` (no mesh is read, no contact can occur), ``<transmission>`` (no actuators
from the file), the joints' ``<dynamics>`` and ``<safety_controller>``, and turned each locked
joint into a fixed one at its reference value (:func:`pinilc.sim.plants.mujoco_plant.mujoco_urdf`,
the value ``pinocchio.buildReducedModel`` used). The URDF's root link is welded to the world
(Drake would make it a free body). The joint limits Drake's parser reads are removed (pinilc's
plant enforces none). Gravity is (0, 0, -g). The plant is discrete, its time step the
scenario's ``dt`` (or a ``drake_timestep`` a scenario may carry), stepped by Drake's discrete
solver: semi-implicit Euler, v+ = v + h M(q)^-1 (tau - C(q, v) v + G(q)), q+ = q + h v+ with
Drake's composite-rigid-body mass matrix and recursive Newton-Euler bias (free motion agrees
with ``pin.aba`` so integrated to round-off, tested). The commands enter through the applied
generalised-force input port (``get_applied_generalized_force_input_port``), recomputed from
Python before every step, so the URDF needs no actuators.

* ``plant_mass_scale`` (a robot from a URDF) multiplies the mass and inertia of every body
  moved by joint j (the bodies welded to joint j's child, up to the next moving joint) by the
  j-th scale, centres of mass kept (``RigidBody.SetMass`` on the context:
  :meth:`pinilc.model.robot.Robot.with_inertia_scale`); the paper's arm takes the scaled masses
  and lengths into its URDF instead, as :func:`pinilc.sim.plants.build.build_plant` does.
* Gears (``gear_*``): the rotor's reflected inertia N^2 J_m as the rotor inertia of a
  ``JointActuator`` added to the joint (gear ratio 1; Drake adds it to M's diagonal),
  ``gear_viscous`` as joint damping (``set_default_damping``), ``gear_coulomb`` as an applied
  generalised force -Fc sgn(q') from the velocity at the start of each step (Drake has no
  joint dry friction: it is explicit, as in pinilc's step, and chatters around q' = 0 where
  MuJoCo's frictionloss sticks), the efficiency (``gear_efficiency_*``) as the gain
  :func:`~pinilc.model.transmission.efficiency_gain` on the command at that velocity.
* What only the plant has: ``plant_damping`` as joint damping (with the gears' viscous),
  ``plant_coulomb`` as an applied -Fc sgn(q') from the velocity at the start of each step
  (explicit, as for the gears), ``plant_payload_mass`` at ``plant_payload_com`` as a new rigid
  body welded to the child link of the last moving joint, with the inertia of
  :func:`pinilc.model.robot.payload_inertia` about its centre of mass ``com`` in that link's
  frame.
* ``torque_limit`` clips the command before the disturbance d_m sin(t) is added to every
  joint's command (eq. (6)), as the step does.
* Joint damping is integrated implicitly by Drake's SAP solver (the default, as MuJoCo's
  ``implicitfast``) or explicitly by TAMSI (``approximation="tamsi"``, as pinilc's step).

The screw
---------
On the screw joint tj (a Drake prismatic joint, x the nut travel) the coordinate is y = scale x
and a command T (motor torque) gives the nut force of eq. (3), F = (T + d) / (r Lambda), with
Lambda = Lambda_u while the nut moves up and Lambda_d while it moves down. Drake has no joint
dry friction (nor a direction-dependent gain), so the force is applied as a generalised force,
Lambda by the nut's direction: first that of the measured velocity at the start of the step
(x' = 0 counting as up), and the step is redone with the other Lambda when the new velocity has
the other sign; when it disagrees with both the nut sticks for that step (the joint is locked,
``Joint.Lock``: x' = 0, the other joints move with the reduced dynamics), as pinilc's step
decides (:mod:`pinilc.sim.kernel.step`: current direction, other, else the stuck nut). For a nut
carrying the weight M g alone that holds it for M g r Lambda_d <= T <= M g r Lambda_u, the
self-locking band. The rotor inertia J (``rotor_inertia``) is the reflected inertia
J / (r^2 Lambda tan(delta)) of an actuator on the nut's joint, Lambda that of the attempt
(F = (T - J phi'') / (r Lambda)). In ``direct`` the command is the nut force itself.

What is independent of pinilc's own plant
-----------------------------------------
Independent: the rigid-body dynamics (Drake's URDF parser, its mass matrix and bias, not
Pinocchio's, MuJoCo's or the SymPy model), the joint order (Drake's, mapped to pinilc's by
joint name), the discrete solver (SAP's implicit damping, the locked-joint reduction while the
nut sticks). Shared with pinilc: the URDF text and the locked joints' reference values, which
bodies a mass scale applies to, the Lambdas, the screw law F = T / (r Lambda) and its rule for
the direction (the step's, see above), the explicit Coulomb friction, the coordinate's scale
and the disturbance d_m sin(t), all taken from the scenario's
:func:`~pinilc.sim.plants.build.build_plant`.
"""

from __future__ import annotations

import math

import numpy as np

from pinilc.errors import (
    InvalidParameterError,
    ModelError,
    OptionalDependencyError,
    SimulationError,
)
from pinilc.model.transmission import efficiency_gain
from pinilc.sim.plants.external import ExternalPlant
from pinilc.sim.plants.simulator_urdf import drake_urdf, root_link
from pinilc.validation import (
    as_vector,
    check_choice,
    check_real,
    nonnegative_vector,
)

#: Drake's discrete solvers (``DiscreteContactApproximation``): SAP integrates joint damping
#: implicitly, TAMSI explicitly
APPROXIMATIONS = ("sap", "tamsi")
#: the default solver
DEFAULT_APPROXIMATION = "sap"
#: a state beyond this (|q| + |v|) is a diverged plant (MuJoCo's bound)
STATE_BOUND = 1e10


def _drake():
    try:
        import pydrake.multibody.plant  # noqa: F401
    except ImportError as e:
        raise OptionalDependencyError("drake", "drake", "The Drake plant") from e
    import pydrake

    return pydrake


class DrakePlant(ExternalPlant):
    """A discrete Drake ``MultibodyPlant`` of a pinilc plant (see the module docstring).

    Its constructor takes :class:`~pinilc.sim.plants.external.ExternalPlant`'s arguments (the
    robot, its coordinates, the mass scale and torque limits), filled by :meth:`from_scenario`
    (the scenario's true plant) and :meth:`from_plant` (a Plant's twin), and Drake's:

    Parameters
    ----------
    timestep : float
        Drake's discrete time step h [s].
    approximation : str
        Drake's discrete solver, one of :data:`APPROXIMATIONS`.
    gears : mapping, optional
        ``{joint index: Gear}`` (rotor inertia, Coulomb and viscous friction, efficiency).
    damping, coulomb : sequence of float, optional
        Joint friction beyond the gears' (``plant_damping``, ``plant_coulomb``), per joint in
        pinilc's order, on Drake's joint (the nut's prismatic joint on the screw joint: N s/m,
        N): damping as joint damping, Coulomb as an explicit applied force.
    payload : (float, sequence of float), optional
        ``(mass, com)`` (``plant_payload_mass``, ``plant_payload_com``): a body welded to the
        child link of the last of ``joint_names``, ``com`` in that link's frame.
    rotor_inertia : float
        J [kg m^2] on the screw's motor shaft (``rotor_inertia``; needs ``transmission``).
    tan_lead : float, optional
        tan(delta) of the screw (needed with ``rotor_inertia`` > 0).

    Attributes
    ----------
    n, timestep
        As :class:`~pinilc.sim.plants.external.ExternalPlant`.
    plant, context : pydrake MultibodyPlant and its Context
        Drake's plant and this plant's own context.
    """

    #: the name a result records as its engine
    name = "drake"

    ENGINE = "Drake"

    def __init__(self, urdf_xml: str, joint_names, *, g: float = 9.81,
                 timestep: float = 5e-5, approximation: str = DEFAULT_APPROXIMATION,
                 locked=None, screw_joint: int = -1, transmission: bool = False,
                 scale: float = 1.0, radius: float = 0.0, lambdas=(1.0, 1.0), gears=None,
                 mass_scale=None, torque_limit=None, damping=None, coulomb=None, payload=None,
                 rotor_inertia: float = 0.0, tan_lead: float | None = None):
        _drake()
        from pydrake.math import RigidTransform
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import DiscreteContactApproximation, MultibodyPlant

        ctx = "DrakePlant"
        self.approximation = check_choice("approximation", approximation, APPROXIMATIONS,
                                          context=ctx)
        names = self._set_coordinates(joint_names, timestep, screw_joint=screw_joint,
                                      transmission=transmission, scale=scale, radius=radius,
                                      lambdas=lambdas, torque_limit=torque_limit)
        n, h = self.n, self.timestep
        gears = dict(gears or {})
        damping = (np.zeros(n) if damping is None
                   else nonnegative_vector("plant_damping", damping, n, context=ctx))
        coulomb = (np.zeros(n) if coulomb is None
                   else nonnegative_vector("plant_coulomb", coulomb, n, context=ctx))
        for j, gear in gears.items():
            if not 0 <= int(j) < n:
                raise InvalidParameterError("gear_ratio", {j: gear.ratio},
                                            f"gears on joints 0..{n - 1}", ctx)
        self.rotor_inertia = check_real("rotor_inertia", rotor_inertia, context=ctx)
        if self.rotor_inertia < 0.0:
            raise InvalidParameterError("rotor_inertia", rotor_inertia, "a number >= 0", ctx)
        if self.rotor_inertia > 0.0:
            if not self.transmission:
                raise InvalidParameterError(
                    "rotor_inertia", rotor_inertia, "0 without a screw driven through its "
                    "motor (coordinate 'direct' has no motor)", ctx)
            if tan_lead is None or not tan_lead > 0.0 or min(self.lambda_up,
                                                             self.lambda_down) <= 0.0:
                raise InvalidParameterError(
                    "rotor_inertia", rotor_inertia, "0 unless the screw's tan(delta) and both "
                    "Lambdas are positive (the rotor's inertia seen at the nut is J / (r^2 "
                    "Lambda tan(delta)), which must be a positive reflected inertia)", ctx)
        self.tan_lead = None if tan_lead is None else float(tan_lead)

        # the multibody plant
        xml = drake_urdf(urdf_xml, locked)
        plant = MultibodyPlant(time_step=h)
        plant.set_discrete_contact_approximation(
            DiscreteContactApproximation.kSap if approximation == "sap"
            else DiscreteContactApproximation.kTamsi)
        try:
            (instance,) = Parser(plant).AddModelsFromString(xml, "urdf")
        except (RuntimeError, ValueError) as e:
            raise ModelError("URDF", f"Drake cannot load it: {e}") from e
        root = root_link(xml)
        if root != "world":
            plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(root, instance))
        joints = []
        for name in names:
            if not plant.HasJointNamed(name, instance):
                found = [plant.get_joint(i).name() for i in plant.GetJointIndices(instance)]
                raise ModelError("URDF", f"Drake's joints {found} have no joint {name!r} of the "
                                         f"plant's {list(names)}")
            joint = plant.GetJointByName(name, instance)
            if joint.num_velocities() != 1 or joint.num_positions() != 1:
                raise ModelError("URDF", f"joint {name!r} is not a one-coordinate joint in Drake")
            joints.append(joint)
        for index in plant.GetJointIndices(instance):
            joint = plant.get_joint(index)
            if joint.num_velocities() > 0:
                inf = np.full(joint.num_velocities(), np.inf)
                joint.set_position_limits(-inf, inf)
                joint.set_velocity_limits(-inf, inf)
                joint.set_acceleration_limits(-inf, inf)
                joint.set_default_damping_vector(np.zeros(joint.num_velocities()))
        # damping: the gears' viscous plus the plant's own
        viscous = damping.copy()
        for j, gear in gears.items():
            viscous[j] += gear.viscous
        for j, joint in enumerate(joints):
            joint.set_default_damping(float(viscous[j]))
        # reflected inertias: the gears' N^2 J_m, the screw's rotor (set per attempt)
        self._rotor_actuator = None
        for j, gear in gears.items():
            if gear.reflected_inertia > 0.0:
                act = plant.AddJointActuator(f"pinilc_gear_{j}", joints[j])
                act.set_default_gear_ratio(1.0)
                act.set_default_rotor_inertia(float(gear.reflected_inertia))
        if self.rotor_inertia > 0.0:
            act = plant.AddJointActuator("pinilc_rotor", joints[self.tj])
            act.set_default_gear_ratio(1.0)
            act.set_default_rotor_inertia(self._rotor_at_nut(True))
            self._rotor_actuator = act
        # the payload: a body welded to the last moving joint's child link
        self._payload_body = None
        if payload is not None and float(payload[0]) != 0.0:
            self._payload_body = self._add_payload(plant, joints[-1].child_body(), *payload,
                                                   RigidTransform)
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -float(g)])
        plant.Finalize()
        self.plant = plant
        self._joints = joints
        self._nq = plant.num_positions()
        if plant.num_velocities() != n or self._nq != n:
            raise ModelError("URDF", f"Drake's plant has {plant.num_velocities()} velocities, "
                                     f"the plant {n} joints {list(names)}")
        self._qadr = np.array([jt.position_start() for jt in joints], dtype=np.int64)
        self._dadr = np.array([jt.velocity_start() for jt in joints], dtype=np.int64)
        self._identity = bool(np.array_equal(self._dadr, np.arange(n))
                              and np.array_equal(self._qadr, np.arange(n)))
        self.context = plant.CreateDefaultContext()
        if mass_scale is not None:
            self._scale_bodies(plant, as_vector("plant_mass_scale", mass_scale, n), instance)
        # the applied generalised forces (Drake's order): one fixed input value, rewritten in
        # place before a step (a new FixValue per step costs three times as much)
        self._input = plant.get_applied_generalized_force_input_port().FixValue(
            self.context, np.zeros(n))
        self._scratch = self.context.Clone().get_mutable_state()

        # the commands' maps
        fc = coulomb.copy()
        for j, gear in gears.items():
            fc[j] += gear.coulomb
        self._coulomb = fc
        self._any_coulomb = bool(np.any(fc > 0.0))
        lossy = sorted(j for j, gear in gears.items() if not gear.lossless)
        self._eff_joints = np.array(lossy, dtype=np.int64)
        self._eff_alpha = np.array([gears[j].efficiency_coulomb for j in lossy])
        self._eff_beta = np.array([gears[j].efficiency_linear for j in lossy])
        self._rotor_up = True
        self.reset(np.zeros(n), np.zeros(n))

    # ---------------------------------------------------------------- building
    def _rotor_at_nut(self, up: bool) -> float:
        """The rotor's inertia J seen at the nut, J / (r^2 Lambda tan(delta)) [kg]."""
        lam = self.lambda_up if up else self.lambda_down
        return self.rotor_inertia / (self.radius ** 2 * lam * self.tan_lead)

    @staticmethod
    def _add_payload(plant, link, mass, com, rigid_transform):
        from pydrake.multibody.tree import RotationalInertia, SpatialInertia

        from pinilc.model.robot import payload_inertia

        pay = payload_inertia(mass, com)
        inertia = np.array(pay.inertia)
        rot = RotationalInertia(inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1],
                                inertia[0, 2], inertia[1, 2])
        spatial = SpatialInertia.MakeFromCentralInertia(float(pay.mass), np.zeros(3), rot)
        body = plant.AddRigidBody("pinilc_payload", link.model_instance(), spatial)
        plant.WeldFrames(link.body_frame(), body.body_frame(),
                         rigid_transform(np.array(pay.lever, dtype=float)))
        return body

    def _scale_bodies(self, plant, scale, instance) -> None:
        """Body masses and inertias times the scale of the joint that moves them (the nearest
        moving joint up the tree), on the context."""
        inboard = {}
        for index in plant.GetJointIndices():
            joint = plant.get_joint(index)
            inboard[int(joint.child_body().index())] = joint
        of_joint = {jt.name(): j for j, jt in enumerate(self._joints)}
        world = int(plant.world_body().index())
        payload = None if self._payload_body is None else int(self._payload_body.index())
        for index in plant.GetBodyIndices(instance):
            b = int(index)
            if b in (world, payload):
                continue
            body = plant.get_body(index)
            joint = inboard.get(b)
            while joint is not None and joint.num_velocities() == 0:
                parent = int(joint.parent_body().index())
                joint = None if parent == world else inboard.get(parent)
            if joint is None:
                continue  # fixed to the world: not scaled
            s = scale[of_joint[joint.name()]]
            body.SetMass(self.context, body.default_mass() * float(s))

    # ---------------------------------------------------------------- constructors
    @classmethod
    def from_plant(cls, plant, *, timestep: float, approximation: str = DEFAULT_APPROXIMATION,
                   mass_scale=None, torque_limit=None, rotor_inertia: float = 0.0) -> DrakePlant:
        """The Drake twin of a :class:`pinilc.model.plant.Plant` (its URDF text, locked joints,
        screw, coordinate, Lambdas, gears, and what only it has: ``extra_viscous``,
        ``extra_coulomb``, ``payload``); ``mass_scale`` as ``plant_mass_scale``."""
        screw = plant.screw
        return cls(timestep=timestep, approximation=approximation, rotor_inertia=rotor_inertia,
                   tan_lead=None if screw is None else screw.tan_lead,
                   **cls._twin_arguments(plant, mass_scale=mass_scale,
                                         torque_limit=torque_limit))

    @classmethod
    def from_scenario(cls, scenario, *, timestep=None,
                      approximation: str = DEFAULT_APPROXIMATION) -> DrakePlant:
        """The scenario's true plant (under model mismatch the perturbed one) in Drake.

        Parameters
        ----------
        scenario : pinilc.sim.scenario.Scenario
            The experiment; its robot, screw, coordinate, Lambdas, rotor, gears, locked joints,
            ``plant_*_scale``, ``plant_damping``, ``plant_coulomb``, ``plant_payload_*`` and
            ``torque_limit`` define the plant.
        timestep : float, optional
            h [s]; default the scenario's ``drake_timestep`` if it has one, else ``dt``.
        approximation : str
            Drake's discrete solver, one of :data:`APPROXIMATIONS`.

        Raises
        ------
        OptionalDependencyError
            Without Drake (``pip install "pinilc[drake]"``).
        InvalidParameterError
            For ``plant_length_scale`` != 1 on a robot from a URDF (Drake reads the URDF,
            whose geometry pinilc does not rewrite), ``rotor_inertia`` > 0 with a Lambda <= 0
            (``lambda_convention = "signed"``: a negative reflected inertia), a bad timestep
            or solver.
        """
        _drake()
        if timestep is None:
            timestep = getattr(scenario, "drake_timestep", None) or scenario.dt
        plant, args = cls._scenario_plant(scenario)
        return cls.from_plant(plant, timestep=timestep, approximation=approximation,
                              rotor_inertia=float(scenario.rotor_inertia)
                              if plant.transmission else 0.0, **args)

    # ---------------------------------------------------------------- state
    def _state(self) -> np.ndarray:
        return self.plant.GetPositionsAndVelocities(self.context)

    def reset(self, q, v, disturbance: float = 0.0) -> None:
        """Set the state (q, v) in joint coordinates, t = 0, and the disturbance amplitude d_m
        [command units] of d(t) = d_m sin(t) on every joint's command (eq. (6))."""
        q, v = self._nut_state(q, v, disturbance)
        x = np.zeros(2 * self.n)
        x[self._qadr] = q
        x[self.n + self._dadr] = v
        self.plant.SetPositionsAndVelocities(self.context, x)
        for joint in self._joints:
            if joint.is_locked(self.context):
                joint.Unlock(self.context)
        self.context.SetTime(0.0)
        self._k = 0
        self._stepped = False
        self._up = True
        self._force = math.nan

    @property
    def t(self) -> float:
        """Simulated time since :meth:`reset` [s] (steps times h)."""
        return self._k * self.timestep

    def _positions(self) -> np.ndarray:
        return self.plant.GetPositions(self.context)

    def _velocities(self) -> np.ndarray:
        return self.plant.GetVelocities(self.context)

    def _at(self, q, v=None):
        """A scratch context at coordinates ``q`` (nut coordinates, pinilc's order)."""
        c = self.context.Clone()
        x = np.zeros(2 * self.n)
        x[self._qadr] = as_vector("q", q, self.n)
        if v is not None:
            x[self.n + self._dadr] = as_vector("v", v, self.n)
        self.plant.SetPositionsAndVelocities(c, x)
        return c

    def mass_matrix(self, q) -> np.ndarray:
        """M(q) (n, n) in nut coordinates (x on the screw joint) and pinilc's joint order, from
        Drake's ``CalcMassMatrix`` (with the reflected inertias; the state is left unchanged)."""
        full = self.plant.CalcMassMatrix(self._at(q))
        return full[np.ix_(self._dadr, self._dadr)]

    def bias(self, q, v) -> np.ndarray:
        """C(q, v) v + G(q) (n,) in nut coordinates and pinilc's order (Pinocchio's
        ``rnea(q, v, 0)``), from Drake's ``CalcBiasTerm`` minus
        ``CalcGravityGeneralizedForces`` (no friction)."""
        c = self._at(q, v)
        b = self.plant.CalcBiasTerm(c) - self.plant.CalcGravityGeneralizedForces(c)
        return b[self._dadr]

    # ---------------------------------------------------------------- stepping
    def _advance(self, u: np.ndarray, steps: int) -> None:
        """:meth:`ExternalPlant.advance` on Drake: ``steps`` discrete steps (``u`` checked and
        clipped); the state beyond :data:`STATE_BOUND` is a diverged plant."""
        plant, context, scratch = self.plant, self.context, self._scratch
        n, h, dm, tj = self.n, self.timestep, self._dm, self.tj
        dadr, identity = self._dadr, self._identity
        eff, coulomb = self._eff_joints, self._coulomb
        any_coulomb, lossy, screw = self._any_coulomb, eff.size > 0, self.transmission
        tdof = int(dadr[tj]) if tj >= 0 else -1
        # forces that change within the period (by the velocity or the time): set every step
        per_step = screw or any_coulomb or lossy or dm != 0.0
        cmd = u.copy()
        fric = np.zeros(n)
        applied = np.zeros(n)
        for i in range(int(steps)):
            if per_step or i == 0:  # the forces of the step's start state
                x = plant.GetPositionsAndVelocities(context)
                vel = x[n:][dadr]
                cmd[:] = u
                if lossy:
                    cmd[eff] = u[eff] * efficiency_gain(u[eff], vel[eff], self._eff_alpha,
                                                        self._eff_beta)
                if dm != 0.0:
                    cmd += dm * math.sin(self._k * h)
                if any_coulomb:
                    np.multiply(-coulomb, np.sign(vel), out=fric)
                if identity:
                    np.add(cmd, fric, out=applied)
                else:
                    applied[dadr] = cmd + fric
                if screw:
                    self._screw_step(x, applied, float(cmd[tj]), float(fric[tj]), tdof)
                    self._k += 1
                    continue
                self._apply(applied)
                self._force = float(cmd[tj]) if tj >= 0 else math.nan
            plant.CalcForcedUnrestrictedUpdate(context, scratch)
            context.SetDiscreteState(scratch.get_discrete_state())
            self._k += 1
        context.SetTime(self._k * h)
        self._stepped = True
        self._check()

    def _apply(self, applied) -> None:
        """The applied generalised forces (n,) in Drake's order, for the next update."""
        self._input.GetMutableData().get_mutable_value().SetFromVector(applied)

    def _screw_step(self, x, applied, torque, friction, tdof) -> None:
        """One step with F = T / (r Lambda) on the nut (``torque`` = T + d, ``friction`` the
        nut joint's own Coulomb term, ``applied`` the generalised forces in Drake's order),
        Lambda by the nut's direction over the step: the current one (x' = 0: up), else the
        other, else the nut sticks (its joint locked for the step)."""
        plant, context, scratch = self.plant, self.context, self._scratch
        up = bool(x[self.n + tdof] >= 0.0)
        for is_up in (up, not up):
            force = torque / (self.radius * (self.lambda_up if is_up else self.lambda_down))
            applied[tdof] = force + friction
            if self._rotor_actuator is not None and is_up != self._rotor_up:
                self._rotor_actuator.SetRotorInertia(context, self._rotor_at_nut(is_up))
                self._rotor_up = is_up
            self._apply(applied)
            plant.CalcForcedUnrestrictedUpdate(context, scratch)
            vnew = scratch.get_discrete_state().get_vector().GetAtIndex(self._nq + tdof)
            if (vnew >= 0.0) == is_up:
                context.SetDiscreteState(scratch.get_discrete_state())
                self._up, self._force = is_up, force
                return
        # stuck: the nut held for this step (the Lambda reported: that of its direction before)
        joint = self._joints[self.tj]
        joint.Lock(context)
        plant.CalcForcedUnrestrictedUpdate(context, scratch)
        joint.Unlock(context)
        new = scratch.get_discrete_state().get_vector().value().copy()
        self._force = self._holding_force(x, new, friction, tdof)
        context.SetDiscreteState(scratch.get_discrete_state())
        self._up = up

    def _holding_force(self, x, new, friction, tdof) -> float:
        """The force the screw holds the stuck nut with: row tj of M (v+ - v) / h + C v - G at
        the step's start, less the nut joint's own friction (its Coulomb term, and its damping
        where the solver applies it explicitly)."""
        n, plant, c = self.n, self.plant, self.context
        a = (new[n:] - x[n:]) / self.timestep
        total = (plant.CalcMassMatrix(c) @ a + plant.CalcBiasTerm(c)
                 - plant.CalcGravityGeneralizedForces(c))[tdof]
        damping = 0.0
        if self.approximation == "tamsi":
            damping = -self._joints[self.tj].GetDamping(c) * x[n + tdof]
        return float(total - friction - damping)

    def _check(self) -> None:
        x = self._state()
        size = float(np.abs(x).sum())
        if not size < STATE_BOUND:
            raise SimulationError(
                "DrakePlant", f"Drake's state left the finite numbers (|q| + |v| = {size:.3g}) "
                f"at t = {self.t:.6g} s; the plant diverged under the commands")

    @property
    def nut_force(self) -> float:
        """The force on the nut [N] in the last step: the screw's applied one (the command in
        ``direct``), or the holding force while the nut sticks; NaN without a screw joint or
        before a step."""
        if self.tj < 0 or not self._stepped:
            return math.nan
        return float(self._force)

    @property
    def lam(self) -> float:
        """Lambda of the last step: Lambda_u while the nut moved up, Lambda_d down; while it
        sticks, that of its direction before the step (at rest counts as up), as in
        :mod:`pinilc.sim.kernel.step`. NaN in ``direct``, without a screw, or before a step."""
        if not (self.transmission and self._stepped):
            return math.nan
        return self.lambda_up if self._up else self.lambda_down


__all__ = ["APPROXIMATIONS", "DEFAULT_APPROXIMATION", "STATE_BOUND", "DrakePlant",
           "drake_urdf"]
