"""Servo-rate control (pinilc.sim.kernel.servo): the implicit sampled-data law, the delay,
the encoder, the Q-filter, the gains by bandwidth, and the keys' checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pinilc.errors import ScenarioError
from pinilc.sim.kernel import servo
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import build_plant, run_experiment

FIELDS = ("q", "v", "e", "edot", "tau", "edot_law", "sigma", "theta", "nut_force")


def short(**kw) -> Scenario:
    base = dict(iterations=2, duration=0.4, output_rate=20000.0)
    base.update(kw)
    return Scenario.paper().replace(**base)


def max_rel_diff(a, b) -> float:
    worst = 0.0
    for ta, tb in zip(a.trials, b.trials, strict=True):
        for f in FIELDS:
            x, y = getattr(ta, f), getattr(tb, f)
            if x is None or y is None:
                assert x is None and y is None, f
                continue
            x, y = np.asarray(x), np.asarray(y)
            ok = np.isfinite(x) & np.isfinite(y)
            assert np.array_equal(np.isfinite(x), np.isfinite(y)), f
            scale = max(1e-300, float(np.abs(x[ok]).max()) if ok.any() else 1.0)
            worst = max(worst, float(np.abs(x[ok] - y[ok]).max()) / scale if ok.any() else 0.0)
    return worst


# ------------------------------------------------------------------ the implicit law
def test_implicit_at_every_step_is_the_continuous_implicit_step():
    # f_c = 1/dt, no delay, the nominal model = the plant, no disturbance, no screw: the
    # controller's prediction is the plant's step, so the sampled implicit law is the step
    base = short(coordinate="direct", disturbance_amplitude=0.0)
    cont = run_experiment(base)
    samp = run_experiment(base.replace(control_rate=1.0 / base.dt, servo_law="implicit"))
    assert cont.status == samp.status == "ok", (cont.message, samp.message)
    assert max_rel_diff(cont, samp) < 1e-9
    # and the same sampled law at a slower rate is another law (the test can fail)
    slow = run_experiment(base.replace(control_rate=1000.0, servo_law="implicit"))
    assert max_rel_diff(cont, slow) > 1e-4


@pytest.mark.parametrize("coordinate", ["screw_angle", "nut_position"])
def test_the_servo_prediction_through_the_screw_is_the_step(coordinate):
    """Through the screw (Lambda by the direction over the step): at f_c = 1/dt with the
    nominal model = the plant and no disturbance, the sampled implicit law (the controller's
    prediction by pinilc.sim.kernel.implicit.solve_directional with the nominal matrices) reproduces
    the continuous implicit step over a trial in which the nut moves up and down. (This trial
    never sticks: without the disturbance the solved velocity passes through zero at the
    reversal; the stick branch is the same function, not compared here.)"""
    base = Scenario.paper().replace(coordinate=coordinate, disturbance_amplitude=0.0,
                                    iterations=2, duration=4.0, dt=1e-4, output_rate=10000.0)
    cont = run_experiment(base)
    samp = run_experiment(base.replace(control_rate=1.0 / base.dt, servo_law="implicit"))
    assert cont.status == samp.status == "ok", (cont.message, samp.message)
    tr = cont.trials[0]
    plant = build_plant(base)
    lam = tr.lam[np.isfinite(tr.lam)]
    assert np.any(lam == plant.lambda_up) and np.any(lam == plant.lambda_down)
    assert max_rel_diff(cont, samp) < 1e-9


def test_implicit_law_holds_its_command_between_samples():
    m = 20  # 1 kHz at dt = 5e-5
    exp = run_experiment(short(coordinate="nut_position", control_rate=1000.0,
                               servo_law="implicit", control_delay=1))
    assert exp.status == "ok", exp.message
    for tr in exp.trials:
        n = (len(tr.tau) // m) * m
        blocks = tr.tau[:n].reshape(-1, m, 3)
        np.testing.assert_array_equal(blocks, np.repeat(blocks[:, :1], m, axis=1))
        assert np.any(blocks[1:, 1] != blocks[:-1, 1])


def test_one_kilohertz_stays_bounded_for_30_iterations_where_zoh_diverges():
    sc = Scenario.paper().replace(coordinate="nut_position", iterations=30,
                                  control_rate=1000.0, output_rate=100.0)
    zoh = run_experiment(sc)
    assert zoh.status == "diverged"  # eq. (7) sampled with a hold: the contrast
    for extra in (dict(), dict(control_delay=1, disturbance_observer=1.0)):
        exp = run_experiment(sc.replace(servo_law="implicit", **extra))
        assert exp.status == "ok", (extra, exp.message)
        assert len(exp.trials) == 30
        theta = np.array([np.abs(tr.theta).max(axis=0) for tr in exp.trials])
        assert np.all(np.isfinite(theta)) and theta.max() < 1e3, (extra, theta.max())
        e = np.array([tr.max_abs_e for tr in exp.trials])
        assert np.all(e[-1] < 0.05), (extra, e[-1])


def test_the_delay_changes_the_result_and_is_compensated_by_the_predictor():
    base = short(coordinate="direct", control_rate=1000.0, servo_law="implicit",
                 disturbance_observer=1.0, iterations=3, duration=1.0)
    e0 = run_experiment(base).trials[-1].max_abs_e
    e1 = run_experiment(base.replace(control_delay=1)).trials[-1].max_abs_e
    e2 = run_experiment(base.replace(control_delay=2)).trials[-1].max_abs_e
    assert not np.array_equal(e0, e1)
    assert np.all(e1 < 10 * e0) and np.all(e2 < 10 * e0), (e0, e1, e2)


# ------------------------------------------------------------------ encoder, Q-filter, gains
def test_the_sampled_controller_measures_what_the_encoder_gives():
    """One sampled path (pinilc.sim.kernel.servo.measure): with 0 counts the measurement is the
    plant's state, unchanged (the run equals the zero-order hold evaluated at the true
    state, recomputed here independently of the kernel from the recorded trial); with counts
    the measurement is quantised and the run differs."""
    sc = short(coordinate="direct", control_rate=10000.0, iterations=2)
    plain = run_experiment(sc)
    assert plain.status == "ok"
    tr = plain.trials[0]
    # pd: u = Kp e + Kd e' at each sample, held -- check it from the recorded states
    pd = run_experiment(sc.replace(controller="pd", iterations=1)).trials[0]
    hold = int(round(1.0 / (sc.control_rate * sc.dt)))      # 2 steps per sample
    stride = int(round(1.0 / (sc.output_rate * sc.dt)))     # every step stored
    hold_rows = np.arange(0, len(pd.t), hold // stride)      # the sample steps
    kp, kd = np.array(sc.kp), np.array(sc.kd)
    u = kp * pd.e[hold_rows] + kd * pd.edot[hold_rows]
    np.testing.assert_allclose(pd.tau[hold_rows], u, rtol=1e-12, atol=1e-12)
    fine = run_experiment(sc.replace(encoder_counts=2 ** 20))
    assert fine.status == "ok", fine.message
    assert max_rel_diff(plain, fine) > 0.0
    assert tr.ok


def test_encoder_steps_in_the_coordinates():
    for c in ("screw_angle", "nut_position", "direct"):
        sc = Scenario.paper().replace(coordinate=c, control_rate=1000.0, encoder_counts=4096)
        plant = build_plant(sc)
        steps = servo.encoder_steps(sc, plant, 3)
        lead = plant.screw.radius * plant.screw.tan_lead  # nut travel per motor radian
        assert steps[1] == steps[2] == pytest.approx(2 * math.pi / 4096)
        expect = 2 * math.pi / 4096 * (1.0 if c == "screw_angle" else lead)
        assert steps[0] == pytest.approx(expect, rel=1e-12)
        assert not np.any(servo.encoder_steps(sc.replace(encoder_counts=0), plant, 3))


def test_q_filter_with_unit_gain_is_the_identity_and_is_zero_phase():
    rng = np.random.default_rng(1)
    mem = rng.normal(size=(400, 5))
    same = mem.copy()
    servo.q_filter(same, 4, 400, 0.0)
    np.testing.assert_array_equal(same, mem)
    assert servo.q_pole(0.0, 1e-3) == 0.0
    # a constant is kept (unit DC gain), a pulse spreads symmetrically (zero phase), the rows
    # between the samples are not touched
    const = np.full((400, 1), 3.0)
    servo.q_filter(const, 4, 400, servo.q_pole(50.0, 1e-3))
    np.testing.assert_allclose(const, 3.0, rtol=1e-13)
    pulse = np.zeros((401, 1))
    pulse[200] = 1.0
    servo.q_filter(pulse, 4, 401, servo.q_pole(50.0, 1e-3))
    rows = pulse[::4, 0]
    mid = 50
    np.testing.assert_allclose(rows[mid - 10:mid], rows[mid + 10:mid:-1], rtol=1e-9)
    assert rows[mid] < 1.0 and rows[mid - 1] > 0.0
    assert np.all(pulse[1::4] == 0.0)


def test_q_filter_runs_between_trials():
    base = short(coordinate="direct", control_rate=1000.0, servo_law="implicit", iterations=3)
    a = run_experiment(base)
    b = run_experiment(base.replace(q_filter_cutoff=20.0))
    assert a.status == b.status == "ok"
    np.testing.assert_array_equal(a.trials[0].tau, b.trials[0].tau)  # the first trial alike
    assert max_rel_diff(a, b) > 0.0


def test_gains_by_bandwidth_are_the_pd_pair_they_mean():
    sc = Scenario.paper().replace(coordinate="nut_position")
    plant = build_plant(sc)
    fb, zeta = servo.bandwidth_of(sc.kp, sc.kd, plant)
    kp, kd = servo.bandwidth_gains(sc.replace(servo_bandwidth=tuple(fb),
                                              servo_damping=tuple(zeta)), plant)
    np.testing.assert_allclose(kp, sc.kp, rtol=1e-12)
    np.testing.assert_allclose(kd, sc.kd, rtol=1e-12)
    assert servo.bandwidth_gains(sc, plant) is None
    kp, kd = servo.bandwidth_gains(sc.replace(servo_bandwidth=(5.0, 0.0, 0.0)), plant)
    assert kp[1:] == list(sc.kp[1:]) and kd[1:] == list(sc.kd[1:])
    assert kp[0] / kd[0] == pytest.approx(2 * math.pi * 5.0 / 2.0)


# ------------------------------------------------------------------ the keys
@pytest.mark.parametrize(("changes", "key"), [
    (dict(control_rate=3000.0), "control_rate"),            # 1/(3000 dt) = 6.67 samples
    (dict(control_rate=1000.0, control_delay=-1), "control_delay"),
    (dict(control_rate=1000.0, control_delay=servo.MAX_DELAY + 1), "control_delay"),
    (dict(control_rate=1000.0, control_delay=1.0), "control_delay"),
    (dict(control_rate=1000.0, encoder_counts=-5), "encoder_counts"),
    (dict(control_rate=1000.0, servo_law="implict"), "servo_law"),
    (dict(servo_law="implicit"), "servo_law"),               # no control_rate
    (dict(control_delay=1), "control_delay"),
    (dict(encoder_counts=100), "encoder_counts"),
    (dict(control_rate=1000.0, disturbance_observer=0.5), "disturbance_observer"),  # zoh
    (dict(control_rate=1000.0, servo_law="implicit", disturbance_observer=1.5),
     "disturbance_observer"),
    (dict(q_filter_cutoff=-1.0), "q_filter_cutoff"),
    (dict(servo_bandwidth=(-1.0, 0.0, 0.0)), "servo_bandwidth"),
    (dict(servo_damping=0.0), "servo_damping"),
])
def test_bad_servo_keys_are_rejected_by_name(changes, key):
    with pytest.raises(ScenarioError, match=f"`{key}`") as info:
        Scenario.paper().replace(**changes)
    assert "allowed" in str(info.value)


def test_servo_law_names_are_suggested():
    with pytest.raises(ScenarioError, match="did you mean 'implicit'"):
        Scenario.paper().replace(control_rate=1000.0, servo_law="implict")
