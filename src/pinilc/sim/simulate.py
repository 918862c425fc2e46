"""Running an experiment: the iteration loop around the one trial driver, on either engine.

:func:`run_experiment` sets the run up (:func:`pinilc.sim.setup.prepare`: the plant and,
under model mismatch, the nominal model the controller believes in, the controller, the step's
settings and the engine :func:`pinilc.sim.engines.select_engine` names, for the controller's
law) and draws the disturbances, then runs the trials. Both engines are the same compiled driver
(:mod:`pinilc.sim.engines.kernel`) over the same step (:mod:`pinilc.sim.kernel.step`, whose
docstring describes the discretisation); they differ only in where M(q) and the bias come from.
"""

from __future__ import annotations

import time

from pinilc.model.plant import Plant
from pinilc.sim.disturbance import draw_amplitudes
from pinilc.sim.engines import build
from pinilc.sim.kernel import servo
from pinilc.sim.plants.build import build_plant
from pinilc.sim.results.experiment import Experiment
from pinilc.sim.scenario.tables import EXTERNAL_PLANTS
from pinilc.sim.setup import prepare
from pinilc.sim.trial import Q_LIMIT, V_LIMIT


def run_experiment(scenario, *, plant: Plant | None = None, nominal: Plant | None = None,
                   controller=None, progress=None, on_build=None) -> Experiment:
    """Run all trials of ``scenario`` and return the
    :class:`~pinilc.sim.results.experiment.Experiment`.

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
    if scenario.plant in EXTERNAL_PLANTS:
        return _run_on_external(scenario, plant, nominal, controller, progress, on_build)
    t0 = time.perf_counter()
    run = prepare(scenario, plant=plant, nominal=nominal, controller=controller)
    ctrl, setup, engine = run.controller, run.trial, run.engine
    ctrl.begin_experiment(setup.n_steps, scenario.iterations)
    amps = draw_amplitudes(scenario.iterations, scenario.disturbance_amplitude, scenario.seed)
    with run.open_dynamics():
        trials, status, message = _run_trials(scenario, run, amps, progress, on_build)
    # what the controller's setup reports (the regressor ILC's unadapted directions)
    message = "; ".join(m for m in (message, ctrl.setup_note) if m)
    return Experiment(scenario=scenario, trials=trials, status=status, message=message,
                      seed=scenario.seed, wall_time=time.perf_counter() - t0, engine=engine)


def _run_on_external(scenario, plant, nominal, controller, progress, on_build=None) -> Experiment:
    """``plant = "mujoco"`` or ``"drake"``: the scenario's controller (:class:`pinilc.sim.
    runtime.ServoController`, its nominal model only) in an outer loop over an external
    simulator of the scenario's true plant: MuJoCo's ``mj_step``
    (:class:`pinilc.sim.plants.mujoco_plant.MujocoPlant`) or Drake's discrete ``MultibodyPlant``
    (:class:`pinilc.sim.plants.drake_plant.DrakePlant`)."""
    from pinilc.errors import InvalidParameterError
    from pinilc.sim.runtime.controller import ServoController
    from pinilc.sim.runtime.loop import run_loop

    which = scenario.plant
    if which == "drake":
        from pinilc.sim.plants.drake_plant import DrakePlant as External
    else:
        from pinilc.sim.plants.mujoco_plant import MujocoPlant as External
    for name, value in (("plant", plant), ("nominal", nominal), ("controller", controller)):
        if value is not None:
            raise InvalidParameterError(name, type(value).__name__, "None with plant = "
                                        f"{which!r} (the plant and controller come from the "
                                        "scenario)")
    external = External.from_scenario(scenario)  # first: a missing extra fails at once
    ctrl = ServoController.from_scenario(scenario, on_build=on_build)
    return run_loop(ctrl, external, progress=progress)


def _run_trials(scenario, run_setup, amps, progress, on_build):
    setup, ctrl, driver = run_setup.trial, run_setup.controller, run_setup.module
    trials = []
    status, message = "ok", ""
    # the sampled regime is an entry of its own: a continuous run never compiles it
    entry = "run_sampled" if setup.hold > 0 else "run_trial"
    run = getattr(driver, entry)
    for i in range(1, scenario.iterations + 1):
        ctrl.begin_trial(i)
        if progress is not None:
            progress(i, 0.0)
        dm = float(amps[i - 1])
        rec, theta = setup.new_records()
        args = run_setup.trial_args(dm, rec, theta)
        if i == 1:
            build.ensure_built(driver, args, on_build, entry)
        result = run(*args)
        tr = setup.trial(i, dm, result, rec, theta)
        trials.append(tr)
        if progress is not None:
            progress(i, 1.0)
        if not tr.ok:
            status, message = tr.status, tr.message
            break
        ctrl.end_trial()
        servo.end_trial(setup, ctrl)  # the Q-filter (off by default)
    return trials, status, message


__all__ = ["Q_LIMIT", "V_LIMIT", "build_plant", "run_experiment"]
