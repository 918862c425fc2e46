"""The one set-up of a run: from a scenario (and, optionally, a plant, a nominal model and a
controller) the plant, the model the controller believes in, the controller, the step's records
(:class:`~pinilc.sim.trial.TrialSetup`), the engine and its module for the run's law, and the
Pinocchio engine's callbacks.

Three callers share it, each with its role (:data:`ROLES`):

``"experiment"``
    :func:`pinilc.sim.simulate.run_experiment`: the scenario's plant and, under model
    mismatch, its nominal model; the callbacks fill the plant's record and, in the sampled
    regime, the sampled controller's.
``"controller"``
    :class:`pinilc.sim.runtime.controller.ServoController`: the nominal model only (it is the plant
    the records are made for too), at the scenario's control rate (1 / dt when it has none); the
    callback fills the sampled controller's record.
``"plant"``
    :class:`pinilc.sim.runtime.loop.BuiltinPlant`: the scenario's plant at the scenario's control
    rate; the callback fills the plant's record (no nominal terms).

The engine module is, by default, the engine's module for every law
(:func:`pinilc.sim.engines.codegen.load_engine` of the engine alone): one build serves every
law and setting. ``variant=True`` loads instead the variant for the controller's law alone
(:func:`law_of`) with the settings the run's records fix folded into constants
(:func:`settings_folds`), so that its build does not compile the solvers the run cannot reach.
That is not the default because, measured (docs/benchmarks.md, ``benchmarks/bench_build.py``),
a command that runs several laws builds one variant each: ``pinilc reproduce`` took 2.2x as
long on an empty cache (6 builds against 1) and 1.5x warm, and the variant's step was 10 %
slower (its solvers are called from numba's cache, where LLVM cannot inline them). The
environment variable ``PINILC_ENGINE_VARIANTS=1`` makes variants the default of every set-up
(what ``benchmarks/bench_build.py`` measures ``pinilc reproduce`` with).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from types import ModuleType

from pinilc.control import CONTROLLERS, make_controller
from pinilc.errors import InvalidParameterError
from pinilc.sim.engines import codegen, select_engine, variants
from pinilc.sim.kernel import servo
from pinilc.sim.plants.build import build_plant
from pinilc.sim.trial import TrialSetup

#: the environment variable that makes engine variants the default (module docstring)
VARIANTS_ENV = "PINILC_ENGINE_VARIANTS"
#: who a set-up is for (module docstring)
ROLES = ("experiment", "controller", "plant")


def law_of(ctrl) -> str | None:
    """The registry name of the law a controller's records dispatch to (``P.kind``), None if
    its kind is not one of the registry's (the engine for every law then reports it as an
    unknown law)."""
    kind = int(getattr(ctrl, "kind", -1))
    names = tuple(CONTROLLERS)
    return names[kind] if 0 <= kind < len(names) else None


@dataclasses.dataclass
class RunSetup:
    """What :func:`prepare` makes (module docstring)."""

    role: str
    scenario: object
    plant: object
    nominal: object
    controller: object
    engine: str
    law: str | None
    trial: TrialSetup
    module: ModuleType

    @property
    def variant(self) -> str:
        """The engine module's variant (:func:`pinilc.sim.engines.variants.variant_name`)."""
        return self.module.VARIANT

    def dynamics(self) -> list:
        """The Pinocchio engine's callbacks of this role (not yet entered; none on the
        compiled engine): the sampled controller's makes the nominal model's calls alone."""
        if self.engine != "pinocchio":
            return []
        from pinilc.sim.engines.pinocchio import Dynamics

        s, ctrl = self.trial, self.controller
        needs, cols = s.settings.needs, ctrl.columns
        if self.role == "plant":
            return [Dynamics(self.plant, self.nominal, 0, s.work, s.nominal_arrays, None)]
        if self.role == "controller":
            return [Dynamics(None, self.nominal, needs, s.controller_work, s.nominal_arrays,
                             cols)]
        out = [Dynamics(self.plant, self.nominal, needs, s.work, s.nominal_arrays, cols)]
        if s.hold:
            # the sampled controller's record: the nominal model alone at its measured state
            out.append(Dynamics(None, self.nominal, needs, s.controller_work, s.nominal_arrays,
                                cols))
        return out

    def open_dynamics(self) -> contextlib.ExitStack:
        """:meth:`dynamics`, entered, in one stack (``close()`` leaves them)."""
        stack = contextlib.ExitStack()
        for cb in self.dynamics():
            stack.enter_context(cb)
        return stack

    def trial_args(self, dm: float, rec, theta) -> tuple:
        """The arguments of the driver's ``run_trial`` / ``run_sampled`` for one trial."""
        s, ctrl = self.trial, self.controller
        return (s.settings.record, s.controller_settings.record, s.law.record, s.work.record,
                s.controller_work.record, s.nominal_arrays.record, ctrl.mem_prev, ctrl.mem,
                ctrl.state, s.table, rec, theta, s.par, s.npar, dm, s.records_theta)


def prepare(scenario, *, role: str = "experiment", plant=None, nominal=None,
            controller=None, variant: bool | None = None) -> RunSetup:
    """The set-up of ``scenario`` for ``role`` (:data:`ROLES`); ``variant``: the engine module
    for the run's law and settings alone instead of the one for every law (module docstring).

    ``plant``, ``nominal`` and ``controller`` override what the scenario names (role
    ``"experiment"`` only): a given controller is used as it is (its gains untouched), one
    made here gets the scenario's servo-bandwidth gains (:func:`pinilc.sim.kernel.servo.
    apply_gains`).

    Raises
    ------
    InvalidParameterError
        An unknown role, or a plant, nominal model or controller given for another role.
    """
    if role not in ROLES:
        raise InvalidParameterError("role", role, ", ".join(repr(r) for r in ROLES))
    if role != "experiment":
        for name, value in (("plant", plant), ("nominal", nominal),
                            ("controller", controller)):
            if value is not None:
                raise InvalidParameterError(name, type(value).__name__,
                                            f"None for the role {role!r}")
        if scenario.control_rate is None:
            # the controller runs at a rate; without one, at every integration step
            scenario = scenario.replace(control_rate=1.0 / scenario.dt)
    if role == "controller":
        plant = nominal = build_plant(scenario, nominal=True)
    else:
        plant = build_plant(scenario) if plant is None else plant
        if nominal is None and scenario.mismatched:
            nominal = build_plant(scenario, nominal=True)  # the controller's model
        nominal = plant if nominal is None else nominal
    engine = select_engine(scenario, plant=plant, nominal=nominal)
    ctrl = controller
    if ctrl is None:
        ctrl = make_controller(scenario, nominal)
        servo.apply_gains(ctrl, scenario, nominal)  # servo_bandwidth (off by default)
    trial = TrialSetup(scenario, plant, nominal, ctrl)
    law = law_of(ctrl)
    if variant is None:
        variant = os.environ.get(VARIANTS_ENV) == "1"
    if variant and law is not None:
        module = codegen.load_engine(engine, law, settings_folds(trial))
    else:
        module = codegen.load_engine(engine)
    return RunSetup(role=role, scenario=scenario, plant=plant, nominal=nominal,
                    controller=ctrl, engine=engine, law=law, trial=trial, module=module)


def settings_folds(trial: TrialSetup) -> dict[str, bool]:
    """The settings a run's variant folds (:data:`pinilc.sim.engines.variants.FOLDABLE`): each
    with its value in the records of ``trial``, where the plant's and the sampled
    controller's settings agree."""
    S, Sc = trial.settings.record, trial.controller_settings.record
    return {f: bool(S[f]) for f in variants.FOLDABLE if bool(S[f]) == bool(Sc[f])}


__all__ = ["ROLES", "VARIANTS_ENV", "RunSetup", "law_of", "prepare", "settings_folds"]
