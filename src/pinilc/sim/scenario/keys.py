"""The metadata of a scenario key and the checks of a single value: :mod:`pinilc.settings`.

The definitions live in :mod:`pinilc.settings` (below :mod:`pinilc.control` and
:mod:`pinilc.sim`, so a law declares its settings without importing the simulator); this
module names them where the scenario's modules import them.
"""

from __future__ import annotations

from pinilc.settings import (  # noqa: F401 (the private helpers are imported by the scenario)
    MAX_JOINTS,
    NONNEG,
    PLANT_KEYS,
    POS,
    ROLES,
    RUN_KEYS,
    KeySpec,
    _is_int,
    _is_number,
    _num,
    _show,
    _suggest,
    key,
    role_of,
    specs_of,
)

__all__ = ["MAX_JOINTS", "NONNEG", "PLANT_KEYS", "POS", "ROLES", "RUN_KEYS", "KeySpec",
           "key", "role_of", "specs_of"]
