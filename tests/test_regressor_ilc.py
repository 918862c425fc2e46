"""The regressor ILC on any motion: the truncated gain and badly excited motions."""

from __future__ import annotations

import numpy as np
import pytest

from pinilc.control import make_controller
from pinilc.control.regressor_ilc import (
    DEFAULT_RATES,
    FBAR_RCOND,
    Conditioning,
    default_rate,
)
from pinilc.model.robots import available_robots
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import build_plant, run_experiment

HAVE_UR5 = available_robots().get("ur5") is not None
needs_ur5 = pytest.mark.skipif(not HAVE_UR5, reason="example-robot-data is not installed")
#: every robot `pinilc robots` lists
ROBOT_NAMES = ["paper"] + sorted(name for name, path in available_robots().items() if path)


def test_truncated_inverse_is_the_pseudo_inverse_of_the_kept_directions():
    rng = np.random.default_rng(21)
    Q, _ = np.linalg.qr(rng.standard_normal((5, 5)))
    ev = np.array([1e-12, 1e-9, 1e-3, 0.5, 2.0])
    F = (Q * ev) @ Q.T
    c = Conditioning.of(F, 1e-7)
    assert c.n_kept == 3 and not c.full_rank
    np.testing.assert_allclose(c.cond_kept, 2.0 / 1e-3, rtol=1e-6, err_msg="cond of the kept part")
    V = Q[:, 2:]
    expect = (V / ev[2:]) @ V.T
    np.testing.assert_allclose(c.truncated_inverse(), expect, rtol=0, atol=1e-9 * 1e3,
                               err_msg="truncated inverse vs sum v v^T / sigma over the kept")
    # the dropped directions get no gain: Gamma_p v = 0 for v in the dropped eigenspace
    np.testing.assert_allclose(c.truncated_inverse() @ Q[:, :2], 0.0, atol=1e-9,
                               err_msg="gain along a dropped direction")
    assert "2 not adapted" in c.text() and "keeps 3 of 5" in c.text()


def test_the_paper_arm_keeps_every_direction_and_its_gain_is_the_inverse():
    sc = Scenario.paper().replace(controller="regressor_ilc")
    ctrl = make_controller(sc, build_plant(sc))
    assert ctrl.conditioning.full_rank, ctrl.conditioning.text()
    assert ctrl.conditioning.cond < 1.0 / FBAR_RCOND
    assert ctrl.setup_note == ""
    assert default_rate(sc) == DEFAULT_RATES["paper"] == ctrl.rate
    F = ctrl.excitation()
    Finv = np.linalg.inv(F)
    # bit for bit the gain used before the truncation existed
    assert np.array_equal(ctrl.gain, ctrl.rate * 0.5 * (Finv + Finv.T))


BADLY_EXCITED = {
    # every joint held still at mid-range: only gravity is excited
    "constant": dict(trajectory="sine", trajectory_amplitude=[0.0]),
    # one slow sine on the base joint, the others held
    "one slow sine": dict(trajectory="sine", trajectory_amplitude=[0.3, 0, 0, 0, 0, 0],
                          trajectory_frequency=[0.1]),
}


@needs_ur5
@pytest.mark.parametrize("motion", list(BADLY_EXCITED), ids=list(BADLY_EXCITED))
def test_it_learns_and_stays_bounded_on_a_badly_excited_motion(motion):
    s = Scenario.paper().replace(robot="ur5", controller="regressor_ilc", iterations=4,
                                 duration=2.0, dt=1e-3, output_rate=100.0,
                                 disturbance_amplitude=0.0, **BADLY_EXCITED[motion])
    plant = build_plant(s)
    ctrl = make_controller(s, plant)
    c = ctrl.conditioning
    assert not c.full_rank and c.cond_kept <= 1.0 / FBAR_RCOND, c.text()
    exp = run_experiment(s, plant=plant, controller=ctrl)
    assert exp.status == "ok", exp.message
    assert "not adapted" in exp.message, exp.message
    e = np.array([tr.max_abs_e for tr in exp.trials])
    # learns: the largest error falls at least 3x over 4 trials
    assert e[-1].max() * 3.0 <= e[0].max(), f"max|e| per trial and joint:\n{e}"
    # bounded: no joint of a later trial above the first trial's largest error (the held
    # joints' small errors move: measured on the slow sine, wrist 2 2.7e-3 -> 1.3e-3 .. 1.3e-2
    # rad against 4.2e-2 first), and no estimate beyond 1e3 x the nominal parameters
    assert np.all(e[1:] <= e[0].max()), f"max|e| per trial and joint:\n{e}"
    scale = np.max(np.abs(ctrl.nominal_parameters))
    assert np.max(np.abs(ctrl.p)) < 1e3 * scale, "an estimate ran away"
    # the unadapted directions keep p_1(0) = 0
    dropped = c.directions[:, ~c.kept]
    np.testing.assert_allclose(dropped.T @ ctrl.p, 0.0, atol=1e-9 * scale,
                               err_msg="the estimate moved along a dropped direction")


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_it_runs_on_every_robots_default_motion(robot):
    """Two short trials at a coarse step: it runs and stays bounded (within 2x of its first
    trial; the double pendulums start at the integration floor, 3.0e-3 -> 3.1e-3 rad)."""
    kw = dict(controller="regressor_ilc", iterations=2, duration=2.0, dt=2e-3,
              output_rate=50.0, disturbance_amplitude=0.0)
    if robot != "paper":
        kw["robot"] = robot
    s = Scenario.paper().replace(**kw)
    exp = run_experiment(s)
    assert exp.status == "ok", f"{robot}: {exp.message}"
    first, last = exp.trials[0].max_abs_e, exp.trials[-1].max_abs_e
    assert np.all(np.isfinite(last)) and last.max() <= 2.0 * first.max(), \
        f"{robot}: max|e| first {first}, last {last}"
