"""The law is told its nominal model's Lambda, never the simulated plant's.

With ``plant_friction_scale`` the plant's screw has other Lambdas than the controller's nominal
screw. The settings record carries both: the plant's step uses ``lam_up``/``lam_down``, the law
``nominal.lam_up``/``nominal.lam_down``; eq. (7)'s psi13 is computed for the nominal Lambdas.
"""

from __future__ import annotations

import numpy as np

from pinilc.control import make_controller
from pinilc.sim.plants.build import build_plant
from pinilc.sim.scenario import Scenario
from pinilc.sim.trial import TrialSetup


def _setup(scale):
    sc = Scenario.paper().replace(plant_friction_scale=scale, iterations=1, duration=0.01)
    plant = build_plant(sc)
    nominal = build_plant(sc, nominal=True)
    ctrl = make_controller(sc, nominal)
    return plant, nominal, ctrl, TrialSetup(sc, plant, nominal, ctrl)


def test_the_law_sees_the_nominal_lambdas_only():
    plant, nominal, ctrl, setup = _setup(1.2)
    assert plant.lambda_up != nominal.lambda_up  # the mismatch is real
    S = setup.settings
    assert S.lam_up == plant.lambda_up and S.lam_down == plant.lambda_down
    assert S.nominal.lam_up == nominal.lambda_up and S.nominal.lam_down == nominal.lambda_down
    P = setup.law
    np.testing.assert_array_equal(P.psi13, [ctrl.psi13(nominal.lambda_up),
                                            ctrl.psi13(nominal.lambda_down)])
    assert ctrl.psi13(plant.lambda_up) != ctrl.psi13(nominal.lambda_up)
    # the sampled controller's own settings hold the nominal model's Lambdas in both places
    C = setup.controller_settings
    assert C.lam_up == C.nominal.lam_up == nominal.lambda_up


def test_without_mismatch_both_are_the_plants():
    plant, nominal, _, setup = _setup(1.0)
    S = setup.settings
    assert S.lam_up == S.nominal.lam_up == plant.lambda_up
    assert S.lam_down == S.nominal.lam_down == plant.lambda_down
