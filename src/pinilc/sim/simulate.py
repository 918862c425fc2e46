"""Running an experiment: the iteration loop around the one trial driver, on either engine.

:func:`run_experiment` builds the plant (and, under model mismatch, the nominal model the
controller believes in), the controller, the step's settings (:class:`~pinilc.sim.trial.
TrialSetup`) and the disturbance draws, then runs the trials on the engine that
:func:`pinilc.sim.engines.select_engine` names. Both engines are the same compiled driver
(:mod:`pinilc.sim.engines.kernel`) over the same step (:mod:`pinilc.sim.step`, whose docstring
describes the discretisation); they differ only in where M(q) and the bias come from.
"""

from __future__ import annotations

import threading
import time

from pinilc.control import make_controller
from pinilc.model.arm import Arm
from pinilc.model.parameters import ArmParameters
from pinilc.model.plant import Plant
from pinilc.sim import servo
from pinilc.sim.disturbance import draw_amplitudes
from pinilc.sim.engines import build, codegen, select_engine
from pinilc.sim.engines.pinocchio import Dynamics
from pinilc.sim.results import Experiment
from pinilc.sim.trial import Q_LIMIT, V_LIMIT, TrialSetup

#: one Pinocchio-engine trial at a time per process (its callback is process-global)
_PINOCCHIO_LOCK = threading.Lock()


def build_plant(scenario, params: ArmParameters | None = None, screw=None, *,
                nominal: bool = False) -> Plant:
    """The plant of a scenario (its robot, screw, coordinate, Lambdas, convention and gears).

    With the model-mismatch keys (``plant_mass_scale``, ``plant_length_scale``,
    ``plant_friction_scale``, all 1 by default) the simulated plant is perturbed;
    ``nominal=True`` builds the unperturbed model the controller believes in. The paper's arm
    is built from the [arm] keys (or ``params``); another robot from its URDF
    (``robot``), its body masses and inertias scaled by ``plant_mass_scale``.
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
    tj = scenario.screw_index
    if tj >= 0 and screw is None:
        screw = scenario.plant_screw() if mismatched else scenario.screw()
    if tj < 0:
        screw = None
    lam = None
    if scenario.lambda_up is not None or scenario.lambda_down is not None:
        lam = scenario.lambdas()
    return Plant(arm, screw, scenario.coordinate, lambdas=lam,
                 convention=scenario.lambda_convention, screw_joint=max(tj, 0),
                 gears=scenario.gears())


def run_experiment(scenario, *, plant: Plant | None = None, nominal: Plant | None = None,
                   controller=None, progress=None, on_build=None) -> Experiment:
    """Run all trials of ``scenario`` and return the :class:`~pinilc.sim.results.Experiment`.

    Parameters
    ----------
    scenario : pinilc.sim.scenario.Scenario
        Every setting of the experiment; ``scenario.engine`` picks the engine
        (:func:`~pinilc.sim.engines.select_engine`).
    plant : Plant, optional
        The simulated plant (default: built from the scenario).
    nominal : Plant, optional
        The model the controller believes in (default: the plant, or under model mismatch the
        scenario's nominal model).
    controller : Controller, optional
        Overrides the controller the scenario names; after the run it holds the learning
        memory (and e.g. the regressor ILC's estimates).
    progress : callable, optional
        ``progress(iteration, fraction)``, called with 0.0 and 1.0 around each trial.
    on_build : callable, optional
        ``on_build(engine)``, called before the engine's driver is compiled for this run's
        records (once per machine: :func:`pinilc.sim.engines.build.ensure_built`), e.g.
        :func:`~pinilc.sim.engines.build.print_note`.
    """
    t0 = time.perf_counter()
    plant = build_plant(scenario) if plant is None else plant
    if nominal is None and scenario.mismatched:
        nominal = build_plant(scenario, nominal=True)  # the controller keeps the nominal model
    nominal = plant if nominal is None else nominal
    engine = select_engine(scenario, plant=plant, nominal=nominal)
    ctrl = make_controller(scenario, nominal) if controller is None else controller
    if controller is None:
        servo.apply_gains(ctrl, scenario, nominal)  # servo_bandwidth (off by default)
    setup = TrialSetup(scenario, plant, nominal, ctrl)
    driver = codegen.load_engine(engine)
    ctrl.begin_experiment(setup.n_steps, scenario.iterations)
    amps = draw_amplitudes(scenario.iterations, scenario.disturbance_amplitude, scenario.seed)
    trials = []
    status, message = "ok", ""
    callback = None
    if engine == "pinocchio":
        callback = Dynamics(plant, nominal, setup.settings.needs, setup.work,
                            setup.nominal_arrays, getattr(ctrl, "columns", None))
    for i in range(1, scenario.iterations + 1):
        ctrl.begin_trial(i)
        if progress is not None:
            progress(i, 0.0)
        dm = float(amps[i - 1])
        rec, theta = setup.new_records()
        args = (setup.settings.record, setup.law.record, setup.work.record,
                setup.nominal_arrays.record, ctrl.mem_prev, ctrl.mem, ctrl.state, setup.table,
                rec, theta, setup.par, setup.npar, dm, setup.records_theta)
        if i == 1:
            build.ensure_built(driver, args, on_build)
        if callback is None:
            result = driver.run_trial(*args)
        else:
            with _PINOCCHIO_LOCK, callback:
                result = driver.run_trial(*args)
        tr = setup.trial(i, dm, result, rec, theta)
        trials.append(tr)
        if progress is not None:
            progress(i, 1.0)
        if not tr.ok:
            status, message = tr.status, tr.message
            break
        ctrl.end_trial()
        servo.end_trial(setup, ctrl)  # the Q-filter (off by default)
    return Experiment(scenario=scenario, trials=trials, status=status, message=message,
                      seed=scenario.seed, wall_time=time.perf_counter() - t0, engine=engine)


__all__ = ["Q_LIMIT", "V_LIMIT", "build_plant", "run_experiment"]
