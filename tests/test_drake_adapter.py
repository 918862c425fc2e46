"""pinilc.drake: the run-time controller as a Drake LeafSystem in a Diagram with a
MultibodyPlant of the scenario's URDF, run by Drake's Simulator trial after trial.

Its reference is a plain Python loop over pinilc's Drake plant (``DrakePlant``: the same
MultibodyPlant, stepped by ``CalcForcedUnrestrictedUpdate``) calling ``ServoController.step``
at the same instants t_j = j T, as ``run_loop`` does.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

pytest.importorskip("pydrake")

from pinilc.errors import InvalidParameterError, OptionalDependencyError  # noqa: E402
from pinilc.model.robots import available_robots  # noqa: E402
from pinilc.sim.scenario import Scenario  # noqa: E402

needs_ur5 = pytest.mark.skipif(available_robots().get("ur5") is None,
                               reason="example-robot-data missing")

TRIALS = 4
#: max|e_j| of the first trial over that of the last (trial 4), every joint, the UR5 with
#: masses x1.2 at 1 kHz (measured 2026-12: 21.8 on joint 4, 30 to 193 on the others)
LEARNT = 10.0


def _scenario(**keys):
    base = dict(robot="ur5", controller="adaptive_ilc", control_rate=1000.0,
                servo_law="implicit", duration=0.5, dt=1e-4, disturbance_amplitude=0.0)
    return Scenario.paper().replace(**{**base, **keys})


def _logged(diagram, period):
    """A diagram around ``diagram`` logging its exported ``command`` at every sample instant,
    and the logger."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    builder = DiagramBuilder()
    builder.AddSystem(diagram)
    logger = LogVectorOutput(diagram.GetOutputPort("command"), builder, publish_period=period)
    return builder.Build(), logger


def _diagram_trials(diagram, plant, system, trials):
    """Trials on the diagram (Drake's Simulator): the reports, the commands output at the
    sample instants (rows: samples; with their times), the plant's final state [q; v] in
    pinilc's order."""
    from pydrake.systems.analysis import Simulator

    outer, logger = _logged(diagram, system.period)
    sim = Simulator(outer)
    reports, commands, times, states = [], [], [], []
    for _ in range(trials):
        logger.FindMutableLog(sim.get_mutable_context()).Clear()
        reports.append(system.run_trial(sim))
        log = logger.FindLog(sim.get_context())
        times.append(log.sample_times().copy())
        commands.append(log.data().T.copy())
        x = plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(sim.get_context()))
        states.append(np.concatenate([x[system.positions], x[system.velocities]]))
    return reports, commands, times, states


def _python_loop(scenario, trials):
    """The same trials as a Python loop over DrakePlant: ``step`` at t_j = j T, then the
    plant advanced T / h steps under the command."""
    from pinilc import ServoController
    from pinilc.sim.plants.drake_plant import DrakePlant

    ctrl = ServoController.from_scenario(scenario)
    plant = DrakePlant.from_scenario(scenario)
    per = round(ctrl.period / plant.timestep)
    reports, commands, states = [], [], []
    for _ in range(trials):
        q0, v0, _ = ctrl.desired(0.0)
        plant.reset(q0, v0)
        ctrl.start_trial()
        us = []
        for j in range(ctrl.samples):
            us.append(ctrl.step(j * ctrl.period, plant.q, plant.v))
            plant.advance(us[-1], per)
        reports.append(ctrl.end_trial())
        commands.append(np.array(us))
        states.append(np.concatenate([plant.q, plant.v]))
    return reports, commands, states


@pytest.fixture(scope="module")
def heavier():
    """The UR5 with masses x1.2 (a plant its controller's model does not know): the diagram's
    trials and the Python loop's."""
    from pinilc.drake import build_diagram

    scenario = _scenario(plant_mass_scale=[1.2])
    diagram, plant, system = build_diagram(scenario)
    return (scenario, system, _diagram_trials(diagram, plant, system, TRIALS),
            _python_loop(scenario, TRIALS))


@needs_ur5
def test_the_ur5_learns_in_a_drake_diagram(heavier):
    _, system, (reports, _, _, _), _ = heavier
    e = np.array([r.max_abs_e_samples for r in reports])
    assert [r.iteration for r in reports] == list(range(1, TRIALS + 1))
    for r in reports:
        assert (r.samples, r.missed, r.repeated, r.faults) == (500, 0, 0, ())
    assert np.all(np.isfinite(e))
    assert np.all(e[-1] * LEARNT < e[0]), e[0] / e[-1]
    assert system.period == 1e-3 and system.trial_time == pytest.approx(0.5, abs=1e-12)


@needs_ur5
def test_the_diagram_outputs_the_python_loops_commands_bit_for_bit(heavier):
    """The command computed at t_j from the plant's state at t_j is applied from the plant's
    step at t_j on (a zero-order hold): every command, the plant's state and the metrics
    equal the Python loop's exactly, trial after trial (the body masses x1.2 set in the
    diagram's context too)."""
    _, system, (reports, commands, times, states), loop = heavier
    ref_reports, ref_commands, ref_states = loop
    for i in range(TRIALS):
        samples = ref_commands[i].shape[0]
        # the logger also publishes at the trial's end (the last command, held)
        np.testing.assert_array_equal(times[i][:samples], np.arange(samples) * system.period)
        np.testing.assert_array_equal(commands[i][:samples], ref_commands[i])
        np.testing.assert_array_equal(commands[i][samples:], ref_commands[i][-1:])
        np.testing.assert_array_equal(states[i], ref_states[i])
        np.testing.assert_array_equal(reports[i].max_abs_e_samples,
                                      ref_reports[i].max_abs_e_samples)
        np.testing.assert_array_equal(reports[i].rms_e_samples, ref_reports[i].rms_e_samples)


def _own_plant(scenario):
    """A MultibodyPlant of the scenario's URDF built here, not by pinilc: another model first
    (a slider on its own joint, so the robot's state indices are shifted), the robot's
    actuators added in reverse joint order."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import PrismaticJoint, SpatialInertia

    from pinilc.sim.plants.build import build_plant
    from pinilc.sim.plants.simulator_urdf import drake_urdf, root_link

    nominal = build_plant(scenario, nominal=True)
    plant = MultibodyPlant(time_step=scenario.dt)
    cart = plant.AddRigidBody("cart", plant.AddModelInstance("slider"),
                              SpatialInertia.SolidBoxWithMass(1.0, 0.1, 0.1, 0.1))
    plant.AddJoint(PrismaticJoint("slide", plant.world_frame(), cart.body_frame(),
                                  [1.0, 0.0, 0.0]))
    xml = drake_urdf(nominal.arm.urdf_xml, nominal.arm.locked)
    (robot,) = Parser(plant).AddModelsFromString(xml, "urdf")
    if root_link(xml) != "world":
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(root_link(xml), robot))
    for index in plant.GetJointIndices(robot):
        joint = plant.get_joint(index)
        if joint.num_velocities():
            inf = np.full(1, np.inf)
            joint.set_position_limits(-inf, inf)
            joint.set_velocity_limits(-inf, inf)
    for name in reversed(nominal.arm.joint_names):
        plant.AddJointActuator(f"motor_{name}", plant.GetJointByName(name, robot))
    plant.Finalize()
    return plant, robot


@needs_ur5
def test_a_users_plant_through_its_actuation_port_in_its_own_order():
    """The joints by name in a plant whose state and actuation orders are not pinilc's: the
    same commands and state as build_diagram's plant (the robot's tree alone) bit for bit."""
    from pydrake.systems.framework import DiagramBuilder

    from pinilc import ServoController
    from pinilc.drake import ServoControllerSystem, build_diagram

    scenario = _scenario()
    plant, robot = _own_plant(scenario)
    builder = DiagramBuilder()
    builder.AddSystem(plant)
    system = builder.AddSystem(ServoControllerSystem(ServoController.from_scenario(scenario),
                                                     plant, port="actuation"))
    builder.Connect(plant.get_state_output_port(), system.get_input_port(0))
    builder.Connect(system.get_output_port(0), plant.get_actuation_input_port())
    builder.ExportOutput(system.get_output_port(0), "command")
    n = system.n
    assert plant.num_positions() == n + 1 and system.positions.tolist() != list(range(n))
    assert system.velocities.tolist() == (plant.num_positions() + system.positions).tolist()
    assert system.outputs.tolist() == list(range(n))[::-1]
    # the joints looked up in the robot's model instance: the same; in the slider's: none
    within = ServoControllerSystem(system.controller, plant, port="actuation",
                                   model_instance=robot)
    assert within.positions.tolist() == system.positions.tolist()
    assert within.outputs.tolist() == system.outputs.tolist()
    with pytest.raises(InvalidParameterError, match="no joint"):
        ServoControllerSystem(system.controller, plant,
                              model_instance=plant.GetModelInstanceByName("slider"))
    # on the generalised forces instead: the slider's entry is 0
    other = ServoControllerSystem(system.controller, plant)
    assert other.outputs.tolist() == (system.positions).tolist()
    ctx = other.CreateDefaultContext()
    ctx.SetDiscreteState(np.arange(1.0, n + 1.0))
    u = other.get_output_port(0).Eval(ctx)
    assert u.shape == (n + 1,) and u[other.outputs].tolist() == list(range(1, n + 1))
    assert np.delete(u, other.outputs).tolist() == [0.0]
    mine = _diagram_trials(builder.Build(), plant, system, 1)
    ref = _diagram_trials(*build_diagram(scenario), 1)
    np.testing.assert_array_equal(mine[1][0][:, ::-1], ref[1][0])
    np.testing.assert_array_equal(mine[3][0], ref[3][0])
    assert np.all(mine[0][0].max_abs_e_samples < 0.05)


@needs_ur5
def test_a_fault_inside_the_simulation_abandons_the_trial():
    """A measurement the controller refuses (a joint outside its limits) raises the
    ControllerFault out of run_trial, and the trial commits nothing; the next one runs."""
    from pydrake.systems.analysis import Simulator

    from pinilc import ControllerFault
    from pinilc.drake import build_diagram

    scenario = _scenario(duration=0.05)
    diagram, plant, system = build_diagram(scenario)
    ctrl = system.controller

    class Pushed:
        """The simulator, with joint 1 pushed outside its limits before it runs."""

        def __init__(self, sim):
            self.sim = sim
            self.get_mutable_context = sim.get_mutable_context

        def Initialize(self):
            pc = plant.GetMyMutableContextFromRoot(self.sim.get_mutable_context())
            q = plant.GetPositions(pc)
            q[system.positions[0]] = 100.0
            plant.SetPositions(pc, q)
            self.sim.Initialize()

        def AdvanceTo(self, t):
            self.sim.AdvanceTo(t)

    sim = Simulator(diagram)
    system.run_trial(sim)
    mem = ctrl.law.mem.copy()
    with pytest.raises(ControllerFault, match="outside its limits"):
        system.run_trial(Pushed(sim))
    assert ctrl.iteration == 1
    np.testing.assert_array_equal(ctrl.law.mem, mem)
    assert system.run_trial(sim).iteration == 2


BAD = {
    "no control_rate": (dict(control_rate=None), "control_rate"),
    "screw_angle": (dict(robot="paper", coordinate="screw_angle"), "coordinate"),
    "Coulomb friction": (dict(plant_coulomb=[0.5]), "plant_coulomb"),
    "torque limit": (dict(torque_limit=[50.0]), "torque_limit"),
    "disturbance": (dict(disturbance_amplitude=1.0), "disturbance_amplitude"),
}


@needs_ur5
@pytest.mark.parametrize("name", list(BAD))
def test_what_the_diagram_cannot_hold_is_refused_in_one_line(name):
    from pinilc.drake import build_diagram

    keys, key = BAD[name]
    with pytest.raises(InvalidParameterError, match=key) as info:
        build_diagram(_scenario(**keys))
    assert "\n" not in str(info.value)


def test_the_system_refuses_a_motor_torque_and_an_unknown_port():
    from pydrake.multibody.plant import MultibodyPlant

    from pinilc import ServoController
    from pinilc.drake import ServoControllerSystem
    from pinilc.sim.plants.drake_plant import DrakePlant

    plant = DrakePlant.from_scenario(Scenario(coordinate="direct")).plant
    ctrl = ServoController.from_scenario(Scenario(coordinate="direct", control_rate=1000.0))
    with pytest.raises(InvalidParameterError, match="port"):
        ServoControllerSystem(ctrl, plant, port="torque")
    with pytest.raises(InvalidParameterError, match="'actuation' on a plant with one actuator"):
        ServoControllerSystem(ctrl, plant, port="actuation")
    with pytest.raises(InvalidParameterError, match="coordinate"):
        ServoControllerSystem(ServoController.from_scenario(Scenario(control_rate=1000.0)),
                              plant)
    coarse = DrakePlant.from_scenario(Scenario(coordinate="direct"), timestep=2e-3).plant
    with pytest.raises(InvalidParameterError, match="plant time step"):
        ServoControllerSystem(ctrl, coarse)
    empty = MultibodyPlant(time_step=1e-4)
    with pytest.raises(InvalidParameterError, match="finalised"):
        ServoControllerSystem(ctrl, empty)
    empty.Finalize()
    with pytest.raises(InvalidParameterError, match="no joint"):
        ServoControllerSystem(ctrl, empty)


def test_missing_drake_names_the_extra(monkeypatch):
    """pinilc.drake imports without Drake; the system and the diagram name the extra."""
    import importlib

    monkeypatch.setitem(sys.modules, "pydrake.systems.framework", None)
    monkeypatch.delitem(sys.modules, "pinilc.drake")
    adapter = importlib.import_module("pinilc.drake")
    with pytest.raises(OptionalDependencyError, match=r"pinilc\[drake\]"):
        adapter.build_diagram(_scenario())
    with pytest.raises(OptionalDependencyError, match=r"pinilc\[drake\]"):
        adapter.ServoControllerSystem  # noqa: B018
