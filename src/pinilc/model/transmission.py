"""The transmissions of pinilc's joints, by their one import path of pinilc 0.1: the screw-nut
of the lift joint (eqs. (3)-(4), :mod:`pinilc.model.screw`) and the gear of a revolute joint
(:mod:`pinilc.model.gear`). Each name here is the same object as in its own module."""

from __future__ import annotations

from pinilc.model.gear import Gear, efficiency_gain
from pinilc.model.screw import (
    LEAD_ANGLE_MODES,
    PAPER_QUOTED_LAMBDAS,
    PAPER_SCREW,
    ScrewNut,
    friction_for_lambda,
    lead_angle,
    quoted_vs_eq4,
    screw_force_coefficients,
    screw_nut_force,
    self_locking_band,
    textbook_torque_ratios,
)

__all__ = [
    "LEAD_ANGLE_MODES",
    "PAPER_QUOTED_LAMBDAS",
    "PAPER_SCREW",
    "Gear",
    "ScrewNut",
    "efficiency_gain",
    "friction_for_lambda",
    "lead_angle",
    "quoted_vs_eq4",
    "screw_force_coefficients",
    "screw_nut_force",
    "self_locking_band",
    "textbook_torque_ratios",
]
