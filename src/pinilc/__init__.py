"""pinilc: adaptive iterative learning control of a screw-driven three-joint arm, and of any
URDF arm.

The layers the data flows through (``docs/architecture.md``): :mod:`pinilc.model` (the arm, the
screw, the paper's equations), :mod:`pinilc.control` (the laws), :mod:`pinilc.sim` (scenario,
the one step, the engines, results), :mod:`pinilc.experiments` (reproduce, studies, sweeps) and
:mod:`pinilc.output` (report, plots, viewer, export).

The main objects are importable from the top level (``from pinilc import Arm, Scenario,
run_experiment``); each is imported from its module on first use, so ``import pinilc`` itself
loads neither Pinocchio nor NumPy.
"""

from __future__ import annotations

import importlib

__version__ = "0.2.0"

#: top-level name -> module that defines it (imported on first access)
_EXPORTS = {
    "Arm": "pinilc.model.arm",
    "Robot": "pinilc.model.robot",
    "load_robot": "pinilc.model.robots",
    "Gear": "pinilc.model.transmission",
    "ArmParameters": "pinilc.model.parameters",
    "ScrewNut": "pinilc.model.transmission",
    "Plant": "pinilc.model.plant",
    "Scenario": "pinilc.sim.scenario",
    "load_scenario": "pinilc.sim.scenario",
    "run_experiment": "pinilc.sim.simulate",
    "Experiment": "pinilc.sim.results.experiment",
    "Trial": "pinilc.sim.results.experiment",
    "PaperTrajectory": "pinilc.sim.trajectories.motion",
    "ServoController": "pinilc.sim.runtime.controller",
    "TrialReport": "pinilc.sim.runtime.controller",
    "ControllerFault": "pinilc.sim.runtime.controller",
    "BuiltinPlant": "pinilc.sim.runtime.loop",
    "run_loop": "pinilc.sim.runtime.loop",
    "generate_urdf": "pinilc.model.urdf",
    "PinilcError": "pinilc.errors",
    "InvalidParameterError": "pinilc.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'pinilc' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))

