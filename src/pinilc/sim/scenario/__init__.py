"""The scenario of an experiment: every setting, as flat keys, validated (paper §III).

:class:`Scenario` (:mod:`~pinilc.sim.scenario.model`) is one frozen dataclass whose fields are
the keys, each declared once with its :class:`KeySpec` in :mod:`~pinilc.sim.scenario.tables`
(one class per TOML table); :data:`SCENARIO_KEYS` collects the specs, which drive the
validation, the error messages and :func:`describe_keys` (the table of docs/scenario.md).
:mod:`~pinilc.sim.scenario.toml` flattens TOML tables and parses ``key=value`` overrides,
:mod:`~pinilc.sim.scenario.rules` and :mod:`~pinilc.sim.scenario.robot` hold the rules between
keys, and :func:`load_scenario` (:mod:`~pinilc.sim.scenario.load`) reads a file or a shipped
scenario.

Examples
--------
>>> s = Scenario.paper().with_overrides(["friction=0.19", "kp=[5, 5, 5]", "coordinate=direct"])
>>> s.friction, s.kp, s.coordinate
(0.19, (5.0, 5.0, 5.0), 'direct')
"""

from pinilc.control import ADAPTATIONS
from pinilc.model.plant import COORDINATES, LAMBDA_CONVENTIONS
from pinilc.sim.engines import ENGINES
from pinilc.sim.kernel.step import SCHEMES, SIGNS
from pinilc.sim.scenario.keys import MAX_JOINTS, KeySpec
from pinilc.sim.scenario.load import SHIPPED_SCENARIOS, load_scenario, shipped_scenario_path
from pinilc.sim.scenario.model import Scenario
from pinilc.sim.scenario.rules import STEP_TOLERANCE
from pinilc.sim.scenario.tables import (
    CONTROLLERS,
    ENCODER_COUNTS_MAX,
    MUJOCO_INTEGRATORS,
    PLANTS,
    SCENARIO_KEYS,
    SEED_MAX,
)
from pinilc.sim.scenario.toml import TABLES, describe_keys, parse_override, toml_value

__all__ = [
    "ADAPTATIONS", "CONTROLLERS", "COORDINATES", "ENCODER_COUNTS_MAX", "ENGINES",
    "LAMBDA_CONVENTIONS", "MAX_JOINTS", "MUJOCO_INTEGRATORS", "PLANTS", "SCENARIO_KEYS", "SCHEMES",
    "SEED_MAX", "SHIPPED_SCENARIOS", "SIGNS", "STEP_TOLERANCE", "TABLES", "KeySpec", "Scenario",
    "describe_keys", "load_scenario", "parse_override", "shipped_scenario_path", "toml_value",
]
