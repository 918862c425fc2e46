"""The learned feedforward (pinilc.control.feedforward): what the nominal model lacks, learnt.

The module docstring promises: the update f <- Q[(1 - g) f + g r] with a zero-phase, unit-DC
Q-filter; r measures the torque the nominal model lacked over each sample (zero on the nominal
plant up to the model's variation within a sample); f joins the command and not the servo
law's prediction; with it the sampled implicit law on a wrong model learns past the floor that
eq. (7) alone keeps; off, nothing changes.
"""

from __future__ import annotations

import numpy as np
import pytest

from pinilc.control import make_controller
from pinilc.control.feedforward import LearnedFeedforward, q_pole, zero_phase
from pinilc.errors import ScenarioError
from pinilc.model.robots import available_robots
from pinilc.sim.plants.build import build_plant
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import run_experiment

SHORT = dict(duration=0.5, dt=1e-4, iterations=6, control_rate=1000.0, servo_law="implicit",
             coordinate="direct", disturbance_amplitude=0.0)


def test_zero_phase_filter_has_unit_dc_gain_and_no_phase():
    x = np.ones((50, 2)) * 3.0
    np.testing.assert_allclose(zero_phase(x, 0.9), x, rtol=0, atol=1e-12)
    # an impulse in the middle spreads symmetrically (zero phase)
    imp = np.zeros((101, 1))
    imp[50] = 1.0
    y = zero_phase(imp, 0.8)[:, 0]
    np.testing.assert_allclose(y[50 - 10:50], y[50 + 10:50:-1], rtol=1e-6)
    assert np.argmax(y) == 50
    assert zero_phase(imp, 0.0) is not imp and np.array_equal(zero_phase(imp, 0.0), imp)
    assert q_pole(0.0, 1e-3) == 0.0 and 0.0 < q_pole(20.0, 1e-3) < 1.0


def test_update_is_the_filtered_mix_of_f_and_r_on_the_sample_rows():
    n, hold, steps = 2, 5, 40
    ff = LearnedFeedforward("model", n, 3, hold, steps, hold * 1e-4, 0.25, 0.0)
    assert ff.columns == 2 * n and ff.settings_column == 3
    rng = np.random.default_rng(0)
    mem_prev, mem = rng.normal(size=(steps, 3 + 2 * n)), rng.normal(size=(steps, 3 + 2 * n))
    before = mem.copy()
    ff.update(mem_prev, mem)
    rows = np.arange(0, steps, hold)
    r = before[rows, 3 + n:3 + 2 * n].copy()
    r[-1] = r[-2]  # the last sample's r is never measured
    expect = 0.75 * mem_prev[rows, 3:3 + n] + 0.25 * r
    np.testing.assert_array_equal(mem[rows, 3:3 + n], expect)
    # the law's columns and the rows between samples are untouched
    np.testing.assert_array_equal(mem[:, :3], before[:, :3])
    off = np.setdiff1d(np.arange(steps), rows)
    np.testing.assert_array_equal(mem[off], before[off])
    assert LearnedFeedforward("off", n, 3, hold, steps, 1e-3, 0.5, 0.0).columns == 0


def test_it_needs_a_control_rate():
    with pytest.raises(ScenarioError, match="learned_feedforward"):
        Scenario.paper().replace(learned_feedforward="model")


def _memory_after(sc, iterations):
    nominal = build_plant(sc, nominal=True)
    ctrl = make_controller(sc, nominal)
    ex = run_experiment(sc.replace(iterations=iterations), controller=ctrl)
    return ex, ctrl


def test_residual_is_the_torque_the_model_lacks():
    """On the nominal plant r is small against the command (the model's variation over a
    sample); with the plant's masses 1.3 times the model's, r is about 0.3 M^ q''_d + the bias
    error, far above that."""
    sc = Scenario.paper().replace(**dict(SHORT, controller="pd_plus",
                                         learned_feedforward="model"))
    ex, ctrl = _memory_after(sc, 1)
    n, c = 3, ctrl.memory_width
    rows = np.arange(0, ctrl.mem.shape[0], 10)[1:-1]
    r_nominal = ctrl.mem[rows, c + n:c + 2 * n]
    u = ex.trials[0].tau
    ex2, ctrl2 = _memory_after(sc.replace(plant_mass_scale=[1.3, 1.3, 1.3]), 1)
    r_wrong = ctrl2.mem[rows, c + n:c + 2 * n]
    scale = np.abs(u).max(axis=0)
    assert np.all(np.abs(r_nominal).max(axis=0) < 0.02 * scale)
    assert np.all(np.abs(r_wrong).max(axis=0) > 0.05 * scale)


def test_off_changes_nothing():
    sc = Scenario.paper().replace(**dict(SHORT, iterations=2))
    a = run_experiment(sc)
    b = run_experiment(sc.replace(feedforward_gain=0.9, feedforward_cutoff=5.0))
    for ta, tb in zip(a.trials, b.trials):
        np.testing.assert_array_equal(ta.e, tb.e)
        np.testing.assert_array_equal(ta.tau, tb.tau)


@pytest.mark.parametrize("controller,servo_law,delay", [
    ("adaptive_ilc", "implicit", 0), ("adaptive_ilc", "implicit", 1), ("pd_plus", "zoh", 0)])
def test_it_learns_past_the_floor_of_a_wrong_model(controller, servo_law, delay):
    """The paper's arm (direct), masses 1.3x the model's: with the learned feedforward the
    last trial's max|e| is far below the law's own (eq. (7) under the implicit servo law; PD+,
    whose nominal terms are wrong, under the zero-order hold)."""
    sc = Scenario.paper().replace(**dict(SHORT, controller=controller, servo_law=servo_law,
                                         control_delay=delay,
                                         plant_mass_scale=[1.3, 1.3, 1.3]))
    plain = run_experiment(sc)
    learnt = run_experiment(sc.replace(learned_feedforward="model"))
    assert plain.ok and learnt.ok, (plain.message, learnt.message)
    first = learnt.trials[0].max_abs_e
    np.testing.assert_array_equal(first, plain.trials[0].max_abs_e)  # f_1 = 0
    last_plain, last = plain.trials[-1].max_abs_e, learnt.trials[-1].max_abs_e
    assert np.all(last <= 0.5 * last_plain + 1e-6), (last, last_plain)
    assert np.all(last <= 0.2 * first), (last, first)


@pytest.mark.skipif(available_robots().get("ur5") is None, reason="example-robot-data missing")
def test_ur5_with_wrong_masses_learns_to_its_nominal_floor():
    """The UR5 at 1 kHz with masses 1.2x (the floor eq. (7) alone keeps is about 1e-2 rad on
    joints 2-3): with the learned feedforward, 8 trials end within 3x of what eq. (7) reaches
    on the nominal plant, or below 0.05x the first trial."""
    base = dict(robot="ur5", duration=1.0, dt=1e-4, iterations=8, control_rate=1000.0,
                servo_law="implicit", disturbance_amplitude=0.0)
    nominal = run_experiment(Scenario.paper().replace(**base, learned_feedforward="model"))
    wrong = run_experiment(Scenario.paper().replace(**base, learned_feedforward="model",
                                                    plant_mass_scale=[1.2]))
    first, last = wrong.trials[0].max_abs_e, wrong.trials[-1].max_abs_e
    floor = nominal.trials[-1].max_abs_e
    assert np.all((last <= 0.05 * first) | (last <= 3.0 * floor)), (first, last, floor)


@pytest.mark.skipif(available_robots().get("ur5") is None, reason="example-robot-data missing")
@pytest.mark.parametrize("extra", [dict(encoder_counts=2 ** 20),
                                   dict(disturbance_observer=0.5)])
def test_it_learns_with_an_encoder_and_with_the_observer(extra):
    """The UR5 at 1 kHz, masses 1.2x, with a 2^20-count encoder (the backward-difference
    velocity) or the disturbance observer: 10 trials of 1 s end within 1.5x of the same
    controller's nominal-plant floor (measured 1.09x with the encoder); with it, eq. (7) alone
    ends 3x-9x above it on joints 2-3."""
    base = dict(robot="ur5", duration=1.0, iterations=10, control_rate=1000.0,
                servo_law="implicit", disturbance_amplitude=0.0, **extra)
    nominal = run_experiment(Scenario.paper().replace(**base))
    wrong = run_experiment(Scenario.paper().replace(**base, plant_mass_scale=[1.2]))
    assert nominal.status == wrong.status == "ok"
    floor, last = nominal.trials[-1].max_abs_e, wrong.trials[-1].max_abs_e
    assert np.all(last <= 1.5 * floor), (last, floor)
    if "encoder_counts" in extra:
        alone = run_experiment(Scenario.paper().replace(**base, plant_mass_scale=[1.2],
                                                        learned_feedforward="off"))
        assert np.all(alone.trials[-1].max_abs_e[1:3] >= 2.0 * floor[1:3])


def test_auto_is_on_for_a_sampled_controller_on_a_urdf_robot_only():
    from pinilc.control.feedforward import form_of

    paper = Scenario.paper()
    assert paper.learned_feedforward == "auto" and form_of(paper) == "off"
    assert form_of(paper.replace(control_rate=1000.0)) == "off"  # the paper's arm: its law
    assert form_of(paper.replace(learned_feedforward="model", control_rate=1000.0)) == "model"
    if available_robots().get("ur5") is not None:
        ur5 = paper.replace(robot="ur5")
        assert form_of(ur5) == "off"  # continuous control
        assert form_of(ur5.replace(control_rate=1000.0)) == "model"
        assert form_of(ur5.replace(control_rate=1000.0, learned_feedforward="off")) == "off"
