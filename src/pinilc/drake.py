"""pinilc's run-time controller as a Drake system: :class:`ServoControllerSystem`, a
``LeafSystem`` around a :class:`~pinilc.sim.runtime.controller.ServoController`, and
:func:`build_diagram`, the scenario's true plant as a Drake ``MultibodyPlant`` wired to it in a
``Diagram``.

::

    import pinilc
    from pydrake.systems.analysis import Simulator
    from pinilc.drake import build_diagram

    scenario = pinilc.load_scenario("paper").replace(
        robot="ur5", control_rate=1000.0, servo_law="implicit", dt=1e-4,
        disturbance_amplitude=0.0)
    diagram, plant, system = build_diagram(scenario)
    simulator = Simulator(diagram)
    for trial in range(5):
        report = system.run_trial(simulator)   # start_trial, Initialize, AdvanceTo, end_trial
        print(report.iteration, report.max_abs_e_samples)

Needs Drake (``pip install "pinilc[drake]"``); ``import pinilc.drake`` works without it, and
asking for the system or the diagram raises :class:`~pinilc.errors.OptionalDependencyError`
naming the extra.

The system
----------
One input port ``plant_state``: the plant's state [q; v] in the ``MultibodyPlant``'s own order
(``plant.get_state_output_port()``, size ``num_multibody_states``). One output port
``command``: the controller's command scattered into the plant's order, either the applied
generalised forces (``port = "generalized_force"``, size ``num_velocities``, for
``get_applied_generalized_force_input_port``) or the actuation (``port = "actuation"``, size
``num_actuated_dofs``, for ``get_actuation_input_port``; each joint driven by exactly one
actuator). pinilc's joints are found in the plant by name (as
:class:`~pinilc.sim.plants.drake_plant.DrakePlant` finds them): joint j's position is
``joint.position_start()`` of the state, its velocity ``num_positions + joint.velocity_start()``,
its command the joint's velocity index, or its actuator's ``input_start()``; every other entry
of the output is 0. The units are the scenario's (rad, m; N m, N): the controllers of the
coordinate ``direct`` or of a robot without a screw (on the screw's coordinates
``screw_angle`` and ``nut_position`` the command is a motor torque, which a ``MultibodyPlant``
cannot take without the screw's law, :class:`~pinilc.sim.plants.drake_plant.DrakePlant`'s).

The command is a zero-order hold, as on a real servo: it is the system's discrete state (n
values, pinilc's order), and the output reads only that state. Sample j (t_j = j T, T =
:attr:`ServoControllerSystem.period`, the controller's period) is computed by one call of
``ServoController.step(t_j, q, v)``: at the simulator's initialisation for j = 0, and by a
periodic discrete update for j >= 1. A discrete plant of step h applies the command computed at
t_j from its step at t_j, with the state it had at t_j, as ``run_loop`` does: Drake evaluates
updates due at the same instant all on the state before any of them, so an update at t_j would
reach the plant one step h late; the periodic update is therefore due h / 2 before t_j (offset
T - h / 2), when the plant's state is already that of t_j and no plant step lies between (a
plant step h longer than T is refused). The controller's own delay, servo law and timing
rules are its own (:mod:`pinilc.sim.runtime.controller`): the system only calls it at the sample
instants. After the trial's last sample the command is held and the controller not called.

The trial is the user's, between simulations: :meth:`ServoControllerSystem.start_trial` (a
context) starts the controller's trial, sets the held command to 0, the context's time to 0
and the plant's joints to the desired start (q_d(0), q'_d(0)); :meth:`end_trial` commits what
the trial learned and returns the :class:`~pinilc.sim.runtime.controller.TrialReport`. Call the
simulator's ``Initialize()`` after ``start_trial`` (:meth:`run_trial` does all of it).

The diagram
-----------
:func:`build_diagram` builds :class:`~pinilc.sim.plants.drake_plant.DrakePlant`'s ``MultibodyPlant``
of the scenario's true plant (the same URDF text and model: locked joints, masses, damping,
gears' inertias, payload; discrete, step ``dt``) in a ``DiagramBuilder``, with a
``ServoControllerSystem`` of the scenario's controller connected both ways through the applied
generalised-force port. The body masses of ``plant_mass_scale`` live in a context in Drake;
:meth:`start_trial` sets them in the context it is given. What :class:`DrakePlant` applies from
Python before each step and a diagram cannot hold is refused by name: the screw's law (the
coordinates ``screw_angle`` and ``nut_position``), Coulomb friction (``plant_coulomb``,
``gear_coulomb``), a gear's efficiency, ``torque_limit`` and the disturbance
(``disturbance_amplitude`` != 0).
"""

from __future__ import annotations

import functools

import numpy as np

from pinilc.errors import InvalidParameterError, OptionalDependencyError

#: the output's kinds: the plant's applied generalised forces, or its actuation
PORTS = ("generalized_force", "actuation")


def _pydrake():
    try:
        import pydrake.multibody.plant  # noqa: F401
        import pydrake.systems.framework  # noqa: F401
    except ImportError as e:
        raise OptionalDependencyError("drake", "drake", "pinilc.drake") from e


def joint_indices(plant, joint_names, model_instance=None):
    """(positions, velocities): the indices in the plant's state [q; v] of each joint of
    ``joint_names`` (pinilc's order), found by name as
    :class:`~pinilc.sim.plants.drake_plant.DrakePlant` finds them; each a one-coordinate joint.

    Raises
    ------
    InvalidParameterError
        For a joint the plant does not have, or has with more than one coordinate."""
    nq = plant.num_positions()
    pos, vel = [], []
    for name in joint_names:
        has = (plant.HasJointNamed(name) if model_instance is None
               else plant.HasJointNamed(name, model_instance))
        if not has:
            found = [plant.get_joint(i).name() for i in plant.GetJointIndices()
                     if plant.get_joint(i).num_velocities() > 0]
            raise InvalidParameterError("plant", f"joints {found}", "a MultibodyPlant with "
                                        f"the controller's joints {list(joint_names)} (by "
                                        f"name); it has no joint {name!r}", "ServoControllerSystem")
        joint = _joint(plant, name, model_instance)
        if joint.num_positions() != 1 or joint.num_velocities() != 1:
            raise InvalidParameterError("plant", f"joint {name!r}", "one-coordinate joints "
                                        "(revolute, prismatic)", "ServoControllerSystem")
        pos.append(joint.position_start())
        vel.append(nq + joint.velocity_start())
    return np.array(pos, dtype=np.int64), np.array(vel, dtype=np.int64)


def _joint(plant, name, model_instance):
    if model_instance is not None:
        return plant.GetJointByName(name, model_instance)
    try:
        return plant.GetJointByName(name)
    except RuntimeError as e:  # several model instances have a joint of the name
        raise InvalidParameterError("model_instance", None, f"the model instance of joint "
                                    f"{name!r} (the plant has several of the name)",
                                    "ServoControllerSystem") from e


def command_indices(plant, joint_names, port: str, model_instance=None):
    """(indices, size): where each joint's command goes in the output (pinilc's order), and
    the output's size: the joint's velocity index for ``port = "generalized_force"``
    (``num_velocities``), its one actuator's ``input_start()`` for ``"actuation"``
    (``num_actuated_dofs``)."""
    if port not in PORTS:
        raise InvalidParameterError("port", port, "one of 'generalized_force', 'actuation'",
                                    "ServoControllerSystem")
    nq = plant.num_positions()
    _, vel = joint_indices(plant, joint_names, model_instance)
    if port == "generalized_force":
        return vel - nq, int(plant.num_velocities())
    by_joint: dict[int, list] = {}
    for index in plant.GetJointActuatorIndices():
        act = plant.get_joint_actuator(index)
        by_joint.setdefault(int(act.joint().index()), []).append(act)
    out = []
    for name in joint_names:
        joint = _joint(plant, name, model_instance)
        acts = by_joint.get(int(joint.index()), [])
        if len(acts) != 1:
            raise InvalidParameterError("port", port, "'actuation' on a plant with one actuator "
                                        f"per controlled joint (joint {name!r} has "
                                        f"{len(acts)}); else 'generalized_force'",
                                        "ServoControllerSystem")
        out.append(acts[0].input_start())
    return np.array(out, dtype=np.int64), int(plant.num_actuated_dofs())


def _check_controller(ctrl) -> None:
    from pinilc.sim.runtime.controller import ServoController

    if not isinstance(ctrl, ServoController):
        raise InvalidParameterError("controller", type(ctrl).__name__,
                                    "a pinilc.ServoController", "ServoControllerSystem")
    nominal = ctrl.nominal
    if nominal.transmission:
        raise InvalidParameterError(
            "coordinate", nominal.coordinate, "'direct' (the nut force) on a robot with a "
            "screw: a MultibodyPlant takes generalised forces, not the motor torque of the "
            "screw's coordinates (pinilc.sim.plants.drake_plant.DrakePlant applies the screw's "
            "law)",
            "ServoControllerSystem")


@functools.cache
def _system_class():
    _pydrake()
    from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

    class ServoControllerSystem(LeafSystem):
        """A :class:`~pinilc.sim.runtime.controller.ServoController` as a Drake ``LeafSystem``
        (see the module docstring :mod:`pinilc.drake`).

        Parameters
        ----------
        controller : pinilc.ServoController
            The controller (its period is the system's sample period).
        plant : pydrake MultibodyPlant
            The plant the system reads and drives (finalised); its joints are found by name.
        port : str
            The output's kind, one of :data:`PORTS`.
        model_instance : ModelInstanceIndex, optional
            Where to look the joints up, when several model instances have one of the name.

        Attributes
        ----------
        controller, plant
            As given.
        period : float
            The sample period T [s] (the controller's).
        trial_time : float
            The simulated time a trial needs, samples x T [s].
        positions, velocities : ndarray of int
            Joint j's position and velocity in the plant's state (the input), pinilc's order.
        outputs : ndarray of int
            Joint j's entry in the output.
        """

        def __init__(self, controller, plant, *, port: str = "generalized_force",
                     model_instance=None):
            _check_controller(controller)
            if not plant.is_finalized():
                raise InvalidParameterError("plant", "not finalised", "a finalised "
                                            "MultibodyPlant", "ServoControllerSystem")
            LeafSystem.__init__(self)
            ctrl = controller
            names = list(ctrl.nominal.arm.joint_names)
            self.controller = ctrl
            self.plant = plant
            self.n = n = ctrl.n
            self.period = T = float(ctrl.period)
            self.trial_time = ctrl.samples * T
            self.positions, self.velocities = joint_indices(plant, names, model_instance)
            self.outputs, size = command_indices(plant, names, port, model_instance)
            self.port = port
            h = float(plant.time_step())
            if h > T:
                raise InvalidParameterError(
                    "plant time step", h, f"at most the control period {T:g} s (one plant "
                    "step or more per sample)", "ServoControllerSystem")
            #: the periodic update's lead on the sample instant (a discrete plant: h / 2)
            self.lead = 0.5 * h
            self._size = size
            self._plant_start = None  # build_diagram: the plant's body masses on a context
            self._state = self.DeclareDiscreteState(n)
            self._input = self.DeclareVectorInputPort("plant_state",
                                                      plant.num_multibody_states())
            self.DeclareVectorOutputPort("command", BasicVector(size), self._output,
                                         prerequisites_of_calc={self.xd_ticket()})
            self.DeclareInitializationDiscreteUpdateEvent(self._sample)
            self.DeclarePeriodicDiscreteUpdateEvent(T, T - self.lead, self._sample)
            self._event_status = EventStatus

        # ---------------------------------------------------------------- Drake's calls
        def _output(self, context, output) -> None:
            u = np.zeros(self._size)
            u[self.outputs] = context.get_discrete_state(self._state).get_value()
            output.SetFromVector(u)

        def _sample(self, context, state):
            """Sample j = round((t + lead) / T): ``ServoController.step`` at t_j = j T with the
            plant's joints, into the held command; after the trial's last sample, held."""
            ctrl = self.controller
            j = int(round((context.get_time() + self.lead) / self.period))
            if j >= ctrl.samples:
                return self._event_status.DidNothing()
            x = self._input.Eval(context)
            u = ctrl.step(j * self.period, x[self.positions], x[self.velocities])
            state.get_mutable_vector(self._state).SetFromVector(u)
            return self._event_status.Succeeded()

        # ---------------------------------------------------------------- trials
        def start_trial(self, context, *, plant_start: bool = True) -> None:
            """Start the controller's trial and, in ``context`` (the diagram's root context),
            set the held command to 0 and the time to 0; with ``plant_start`` also the plant's
            joints to (q_d(0), q'_d(0)) (the plant's body masses too, from
            :func:`build_diagram`). Call the simulator's ``Initialize()`` next."""
            ctrl = self.controller
            ctrl.start_trial()
            mine = self.GetMyMutableContextFromRoot(context)
            mine.SetDiscreteState(self._state, np.zeros(self.n))
            context.SetTime(0.0)
            if plant_start:
                pc = self.plant.GetMyMutableContextFromRoot(context)
                if self._plant_start is not None:
                    self._plant_start(pc)
                x = self.plant.GetPositionsAndVelocities(pc).copy()
                q0, v0, _ = ctrl.desired(0.0)
                x[self.positions] = q0
                x[self.velocities] = v0
                self.plant.SetPositionsAndVelocities(pc, x)

        def end_trial(self):
            """Commit the trial's learning; the controller's
            :class:`~pinilc.sim.runtime.controller.TrialReport`."""
            return self.controller.end_trial()

        def run_trial(self, simulator):
            """One trial on ``simulator`` (of the diagram holding this system):
            :meth:`start_trial` on its context, ``Initialize()``, ``AdvanceTo``
            (:attr:`trial_time`), :meth:`end_trial`; a fault or a failure of the simulator
            abandons the trial (nothing of it committed) and is raised."""
            self.start_trial(simulator.get_mutable_context())
            try:
                simulator.Initialize()
                simulator.AdvanceTo(self.trial_time)
            except BaseException:
                self.controller.abort_trial()
                raise
            return self.end_trial()

    ServoControllerSystem.__module__ = __name__
    ServoControllerSystem.__qualname__ = "ServoControllerSystem"
    return ServoControllerSystem


def _refuse_for_diagram(scenario) -> None:
    """What DrakePlant applies from Python before every step, which a diagram of a
    MultibodyPlant alone does not hold."""
    from pinilc.sim.plants.build import build_plant

    ctx = "pinilc.drake.build_diagram"
    if scenario.control_rate is None:
        raise InvalidParameterError("control_rate", None, "a control rate [Hz]: the system "
                                    "samples the plant every 1 / control_rate", ctx)
    plant = build_plant(scenario)
    if plant.transmission:
        raise InvalidParameterError("coordinate", scenario.coordinate, "'direct' (the screw's "
                                    "law F = T / (r Lambda) is DrakePlant's, not the "
                                    "MultibodyPlant's; use plant = 'drake')", ctx)
    if np.any(plant.coulomb > 0.0):
        raise InvalidParameterError("plant_coulomb / gear_coulomb", plant.coulomb.tolist(),
                                    "0 (Drake has no joint dry friction; DrakePlant applies it "
                                    "from Python: use plant = 'drake')", ctx)
    if plant.has_efficiency:
        raise InvalidParameterError("gear_efficiency_forward / gear_efficiency_backward",
                                    "< 1", "1 (lossless gears; DrakePlant applies the "
                                    "efficiency from Python: use plant = 'drake')", ctx)
    limits = scenario.per_joint("torque_limit", plant.n)
    if any(x > 0.0 for x in limits):
        raise InvalidParameterError("torque_limit", list(limits), "0 (no clipping in the "
                                    "diagram; use plant = 'drake')", ctx)
    if scenario.disturbance_amplitude != 0.0:
        raise InvalidParameterError("disturbance_amplitude", scenario.disturbance_amplitude,
                                    "0 (the diagram adds no disturbance; use plant = 'drake')",
                                    ctx)


def build_diagram(scenario, *, on_fault: str = "raise", timestep=None,
                  approximation: str = "sap"):
    """(diagram, plant, system): the scenario's true plant as a discrete ``MultibodyPlant``
    (:class:`~pinilc.sim.plants.drake_plant.DrakePlant`'s, step ``timestep``, default ``dt``) and a
    :class:`ServoControllerSystem` of its controller (``ServoController.from_scenario``,
    ``on_fault``) in a ``Diagram``: the plant's state into the system, the system's command
    into the plant's applied generalised forces. The diagram exports the system's output
    (``"command"``) and the plant's state (``"plant_state"``). See the module docstring for
    what it refuses.

    Raises
    ------
    OptionalDependencyError
        Without Drake.
    InvalidParameterError
        For a scenario without a ``control_rate``, or with what the diagram cannot hold."""
    _pydrake()
    from pydrake.multibody.tree import BodyIndex
    from pydrake.systems.framework import DiagramBuilder

    from pinilc.sim.plants.drake_plant import DrakePlant
    from pinilc.sim.runtime.controller import ServoController
    from pinilc.sim.scenario import Scenario, load_scenario

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    _refuse_for_diagram(scenario)
    twin = DrakePlant.from_scenario(scenario, timestep=timestep, approximation=approximation)
    plant = twin.plant
    ctrl = ServoController.from_scenario(scenario, on_fault=on_fault)
    builder = DiagramBuilder()
    builder.AddSystem(plant)
    system = builder.AddSystem(_system_class()(ctrl, plant))
    builder.Connect(plant.get_state_output_port(), system.get_input_port(0))
    builder.Connect(system.get_output_port(0), plant.get_applied_generalized_force_input_port())
    # the bodies' masses as DrakePlant set them in its context (plant_mass_scale), for
    # every context the diagram's simulators use (start_trial sets them)
    bodies = [plant.get_body(BodyIndex(i)) for i in range(1, plant.num_bodies())]
    masses = [(body, body.get_mass(twin.context)) for body in bodies]

    def plant_start(context):
        for body, mass in masses:
            body.SetMass(context, mass)

    system._plant_start = plant_start
    builder.ExportOutput(system.get_output_port(0), "command")
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")
    diagram = builder.Build()
    diagram.set_name("pinilc")
    return diagram, plant, system


def __getattr__(name: str):
    if name == "ServoControllerSystem":
        return _system_class()
    raise AttributeError(f"module 'pinilc.drake' has no attribute {name!r}")


__all__ = ["PORTS", "ServoControllerSystem", "build_diagram", "command_indices",  # noqa: F822
           "joint_indices"]
