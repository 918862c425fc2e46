"""pinilc.ServoController: the learning controller in a loop pinilc does not own.

The outer Python loop over ``ctrl.step`` on pinilc's own plant must reproduce
``run_experiment`` bit for bit; units, timing, faults, abandoned trials and the learned-state
file are checked against what the module docstring promises.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pinilc.errors import InvalidParameterError, ResultFormatError
from pinilc.model.robots import available_robots
from pinilc.sim.runtime.controller import (
    ControllerFault,
    ServoController,
    TrialReport,
    TrialStateError,
)
from pinilc.sim.runtime.loop import BuiltinPlant, run_loop
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import run_experiment

FIELDS = ("t", "q", "v", "qd", "vd", "e", "edot", "tau", "edot_law", "sigma", "motor_torque",
          "nut_force", "lam", "theta", "max_abs_e", "max_abs_edot", "rms_e", "rms_edot")

SHORT = dict(duration=0.3, dt=5e-5, iterations=3, control_rate=2000.0)
#: a setting whose trials run to their end (the zero-order hold of eq. (7) at 2 kHz diverges in
#: screw_angle: m11 Kd / T is far beyond the sampled loop's stability bound)
SAFE = dict(SHORT, servo_law="implicit")

CASES = {
    "zoh_screw_angle": dict(SHORT),
    "implicit_screw_angle": dict(SHORT, servo_law="implicit"),
    "implicit_nut_delay_observer": dict(SHORT, servo_law="implicit", coordinate="nut_position",
                                        control_delay=2, disturbance_observer=0.3,
                                        observer_order=1),
    "implicit_direct_encoder": dict(SHORT, servo_law="implicit", coordinate="direct",
                                    encoder_counts=4096),
    "zoh_pd_plus_pinocchio": dict(SHORT, controller="pd_plus", engine="pinocchio"),
    "implicit_regressor_ilc": dict(SHORT, servo_law="implicit", controller="regressor_ilc"),
    "implicit_limits_qfilter": dict(SHORT, servo_law="implicit", torque_limit=[0.05, 2.0, 2.0],
                                    q_filter_cutoff=50.0),
    "implicit_feedforward_mismatch_delay": dict(
        SHORT, servo_law="implicit", coordinate="direct", learned_feedforward="model",
        plant_mass_scale=[1.2, 0.8, 1.3], control_delay=1, q_filter_cutoff=50.0),
    "zoh_pd_feedforward_observer_free": dict(SHORT, controller="pd", coordinate="direct",
                                             learned_feedforward="model",
                                             plant_mass_scale=[1.2, 1.2, 1.2]),
}


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def _assert_identical(ex_loop, ex_sim):
    assert ex_loop.status == ex_sim.status, (ex_loop.message, ex_sim.message)
    assert len(ex_loop.trials) == len(ex_sim.trials)
    for ta, tb in zip(ex_loop.trials, ex_sim.trials):
        for f in FIELDS:
            assert _same(getattr(ta, f), getattr(tb, f)), f"iteration {ta.iteration}: {f}"


@pytest.mark.parametrize("name", list(CASES))
def test_outer_loop_over_step_is_bit_identical_to_run_experiment(name):
    sc = Scenario.paper().replace(**CASES[name])
    ex_sim = run_experiment(sc)
    ctrl = ServoController.from_scenario(sc)
    ex_loop = run_loop(ctrl, BuiltinPlant.from_scenario(sc))
    _assert_identical(ex_loop, ex_sim)
    assert ctrl.iteration == sum(tr.ok for tr in ex_sim.trials)
    # the learning itself: the controller's committed memory is what the simulator learnt in
    # the trials that ran to their end (a diverged trial commits nothing)
    n_ok = ctrl.iteration
    if ctrl.law.memory_width and n_ok:
        sim_ctrl = ServoController.from_scenario(sc).law
        run_experiment(sc.replace(iterations=n_ok), controller=sim_ctrl)
        np.testing.assert_array_equal(ctrl.committed()[0], sim_ctrl.mem)
    elif ctrl.law.memory_width:
        assert not np.any(ctrl.committed()[0])


@pytest.mark.skipif(available_robots().get("ur5") is None, reason="example-robot-data missing")
def test_outer_loop_is_bit_identical_on_a_robot():
    sc = Scenario.paper().replace(robot="ur5", duration=0.2, dt=1e-4, iterations=2,
                                  control_rate=1000.0, servo_law="implicit")
    ex_sim = run_experiment(sc)
    ex_loop = run_loop(ServoController.from_scenario(sc), BuiltinPlant.from_scenario(sc))
    _assert_identical(ex_loop, ex_sim)


@pytest.mark.parametrize("coordinate,unit", [("screw_angle", "N m"), ("nut_position", "N m"),
                                             ("direct", "N")])
def test_command_is_in_the_coordinates_units(coordinate, unit):
    """PD+ at zero error commands M q''_d + C q'_d + G: the nominal plant's inverse dynamics
    in the coordinate, whose joint-1 command is the motor torque (or the nut force in
    direct)."""
    sc = Scenario.paper().replace(controller="pd_plus", coordinate=coordinate, **SHORT)
    ctrl = ServoController.from_scenario(sc)
    assert ctrl.units["cmd"][0] == unit and ctrl.units["cmd"][1] == "N m"
    ctrl.start_trial()
    t = 0.1
    q, v, a = ctrl.desired(t)
    u = ctrl.step(t, q, v)
    plant = ctrl.nominal
    lam = plant.lam(float(v[0]))
    expect = plant.inverse_dynamics(q, v, a, lam=lam)
    np.testing.assert_allclose(u, expect, rtol=1e-9, atol=1e-12)
    # the screw's motor torque is the nut force times r Lambda (eq. (3)), not the force
    if coordinate != "direct":
        force = plant.arm.inverse_dynamics(*plant.to_nut(q, v), a_nut(plant, a))[0]
        assert u[0] == pytest.approx(force * plant.radius * lam, rel=1e-9)


def a_nut(plant, a):
    x = np.array(a, dtype=float)
    x[plant.tj] /= plant.scale
    return x


def test_timing_rules():
    sc = Scenario.paper().replace(**SAFE)
    ctrl = ServoController.from_scenario(sc)
    with pytest.raises(TrialStateError):
        ctrl.step(0.0, *ctrl.desired(0.0)[:2])
    ctrl.start_trial()
    T = ctrl.period
    q, v, _ = ctrl.desired(0.0)
    u0 = ctrl.step(0.0, q, v)
    # repeated: the same command, nothing learned
    mem = ctrl.law.mem.copy()
    np.testing.assert_array_equal(ctrl.step(0.2 * T, q + 1e-3, v), u0)
    np.testing.assert_array_equal(ctrl.law.mem, mem)
    # jitter within half a period maps to the nearest sample
    ctrl.step(1.4 * T, *ctrl.desired(T)[:2])
    # late: samples 2..4 are skipped, their rows keep the previous memory
    ctrl.step(5 * T, *ctrl.desired(5 * T)[:2])
    # backwards / out of order
    with pytest.raises(ControllerFault) as e:
        ctrl.step(3 * T, *ctrl.desired(3 * T)[:2])
    assert e.value.kind == "time"
    with pytest.raises(ControllerFault) as e:
        ctrl.step(float("nan"), q, v)
    assert e.value.kind == "time"
    with pytest.raises(ControllerFault) as e:
        ctrl.step(ctrl.duration + T, q, v)
    assert e.value.kind == "ended"
    report = ctrl.end_trial()
    assert report.repeated == 1
    assert report.missed == ctrl.samples - 3  # 2..4, then everything after sample 5
    assert report.samples == 3
    assert [k for k, _ in report.faults] == ["time", "time", "ended"]
    with pytest.raises(TrialStateError):
        ctrl.end_trial()


def test_skipped_samples_keep_the_previous_trials_memory():
    sc = Scenario.paper().replace(**SAFE)
    ctrl = ServoController.from_scenario(sc)
    run_loop(ctrl, BuiltinPlant.from_scenario(sc), iterations=1)
    before = ctrl.committed()[0]
    ctrl.start_trial()
    T = ctrl.period
    ctrl.step(0.0, *ctrl.desired(0.0)[:2])
    q, v, _ = ctrl.desired(10 * T)
    ctrl.step(10 * T, q, v + 0.01)  # a velocity error: eq. (7) learns at this row
    ctrl.end_trial()
    after = ctrl.committed()[0]
    rows = np.arange(1, 10) * ctrl.hold
    np.testing.assert_array_equal(after[rows], before[rows])
    assert not np.array_equal(after[10 * ctrl.hold], before[10 * ctrl.hold])


@pytest.mark.parametrize("policy", ["raise", "hold"])
def test_bad_measurements_never_give_a_bad_command(policy):
    sc = Scenario.paper().replace(torque_limit=[0.02, 0.0, 0.0], **SAFE)
    ctrl = ServoController.from_scenario(sc, on_fault=policy)
    ctrl.start_trial()
    q, v, _ = ctrl.desired(0.0)
    u = ctrl.step(0.0, q, v)
    far = q.copy()
    far[1] = ctrl.upper[1] + 1.0
    bad = {"finite": (np.array([np.nan, 0.0, 0.0]), v), "shape": (q[:2], v),
           "limits": (far, v)}
    for kind, (qb, vb) in bad.items():
        if policy == "raise":
            with pytest.raises(ControllerFault) as e:
                ctrl.step(ctrl.period, qb, vb)
            assert e.value.kind == kind
        else:
            s = ctrl.step(ctrl.period, qb, vb)
            assert np.all(np.isfinite(s))
            assert np.all(np.abs(s) <= ctrl.safe_limit)
            np.testing.assert_array_equal(s, np.clip(u, -ctrl.safe_limit, ctrl.safe_limit))
    assert ctrl.safe_limit[0] == 0.02  # the scenario's torque limit where it is set
    assert np.isfinite(ctrl.safe_limit).all()  # else the URDF's effort limits
    with pytest.raises(InvalidParameterError):
        ServoController.from_scenario(sc, on_fault="ignore")


def test_an_abandoned_trial_commits_nothing():
    sc = Scenario.paper().replace(**SAFE)
    a = ServoController.from_scenario(sc)
    b = ServoController.from_scenario(sc)
    pa, pb = BuiltinPlant.from_scenario(sc), BuiltinPlant.from_scenario(sc)
    run_loop(a, pa, iterations=1)
    run_loop(b, pb, iterations=1)
    # b starts trial 2, learns half of it, and abandons it
    b.start_trial()
    for j in range(b.samples // 2):
        t = j * b.period
        b.step(t, *b.desired(t)[:2])
    b.abort_trial()
    assert b.iteration == 1
    np.testing.assert_array_equal(b.committed()[0], a.committed()[0])
    ex_a = run_loop(a, pa, iterations=1)
    ex_b = run_loop(b, pb, iterations=1)
    _assert_identical(ex_a, ex_b)


def test_a_servo_controller_says_when_its_first_trial_builds_the_engine(monkeypatch):
    """``on_build(engine)`` is called when the engine's sample must be compiled on this machine
    (the first start_trial; as on a fresh machine: the cache reports no signature), and not
    when it is already compiled."""
    from pinilc.sim.engines import build

    sc = Scenario.paper().replace(**SAFE)
    calls = []
    ServoController.from_scenario(sc).start_trial()  # compiled here, or loaded from the cache
    ctrl = ServoController.from_scenario(sc, on_build=calls.append)
    ctrl.start_trial()
    assert calls == [], "nothing to build: nothing said"
    monkeypatch.setattr(build, "is_cached", lambda *a, **k: False)
    monkeypatch.setattr(build, "cached_signatures", lambda *a, **k: [])
    monkeypatch.setattr(build, "record_build", lambda *a, **k: None)  # keep the real estimate
    ctrl = ServoController.from_scenario(sc, on_build=calls.append)
    ctrl.start_trial()
    ctrl.start_trial()
    assert calls == [ctrl.engine], "said once, before the first trial's build"
    t = 0.0
    assert np.all(np.isfinite(ctrl.step(t, *ctrl.desired(t)[:2])))


def test_save_load_resumes_and_refuses_other_controllers(tmp_path):
    sc = Scenario.paper().replace(**SAFE)
    a = ServoController.from_scenario(sc)
    plant = BuiltinPlant.from_scenario(sc)
    run_loop(a, plant, iterations=2)
    path = a.save(tmp_path / "learned.npz")
    b = ServoController.load(path, sc)
    assert b.iteration == 2
    np.testing.assert_array_equal(b.committed()[0], a.committed()[0])
    _assert_identical(run_loop(a, plant, iterations=1),
                      run_loop(b, BuiltinPlant.from_scenario(sc), iterations=1))
    # without a scenario: the file's own
    assert ServoController.load(path).scenario.to_toml() == a.scenario.to_toml()
    for change, word in ((dict(control_rate=1000.0), "control_rate"),
                         (dict(coordinate="direct"), "coordinate"),
                         (dict(controller="arimoto_ilc"), "law"),
                         (dict(m2=7.0), "urdf_sha256"),
                         (dict(duration=0.4), "trajectory")):
        with pytest.raises(InvalidParameterError, match=word):
            ServoController.load(path, sc.replace(**change))
    # damaged files
    data = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    (tmp_path / "junk.npz").write_bytes(b"not a state file")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    for name in ("cut.npz", "junk.npz", "other.npz", "missing.npz"):
        with pytest.raises(ResultFormatError):
            ServoController.load(tmp_path / name)


def test_save_during_a_trial_writes_the_last_committed_state(tmp_path):
    sc = Scenario.paper().replace(**SAFE)
    a = ServoController.from_scenario(sc)
    run_loop(a, BuiltinPlant.from_scenario(sc), iterations=1)
    committed = a.committed()[0]
    a.start_trial()
    for j in range(5):
        a.step(j * a.period, *a.desired(j * a.period)[:2])
    a.save(tmp_path / "s.npz")
    b = ServoController.load(tmp_path / "s.npz", sc)
    assert b.iteration == 1
    np.testing.assert_array_equal(b.committed()[0], committed)


_CHILD = r'''
import sys, time
from pathlib import Path
from pinilc.sim.runtime.loop import BuiltinPlant
from pinilc.sim.runtime.controller import ServoController
from pinilc.sim.scenario import Scenario

path = Path(sys.argv[1])
sc = Scenario.paper().replace(duration=0.3, dt=5e-5, iterations=3, control_rate=2000.0,
                              servo_law="implicit",
                              disturbance_amplitude=0.0)
ctrl = ServoController.load(path, sc) if path.exists() else ServoController.from_scenario(sc)
plant = BuiltinPlant.from_scenario(sc)
while True:
    q0, v0, _ = ctrl.desired(0.0)
    plant.reset(q0, v0)
    ctrl.start_trial()
    print("started", ctrl.iteration + 1, flush=True)
    for j in range(ctrl.samples):
        t = j * ctrl.period
        u = ctrl.step(t, plant.q, plant.v)
        plant.advance(u, ctrl.hold)
        if ctrl.iteration >= 2 and j == ctrl.samples // 2:
            print("halfway", flush=True)
            time.sleep(60)          # killed here, in the middle of trial 3
    ctrl.end_trial()
    ctrl.save(path)
'''


def test_a_killed_process_resumes_from_its_last_committed_trial(tmp_path):
    """A real SIGKILL in the middle of trial 3: the state file holds trials 1-2, exactly as a
    process that was never killed learnt them, and nothing of trial 3."""
    import signal
    import subprocess
    import sys

    path = tmp_path / "learned.npz"
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(path)], stdout=subprocess.PIPE,
                             text=True)
    try:
        for line in child.stdout:
            if line.strip() == "halfway":
                break
        else:  # pragma: no cover - the child died early
            raise AssertionError(f"child ended with {child.wait()}")
        child.send_signal(signal.SIGKILL)
        assert child.wait(timeout=30) == -signal.SIGKILL
    finally:
        if child.poll() is None:
            child.kill()
    sc = Scenario.paper().replace(duration=0.3, dt=5e-5, iterations=3, control_rate=2000.0,
                              servo_law="implicit",
                              disturbance_amplitude=0.0)
    resumed = ServoController.load(path, sc)
    assert resumed.iteration == 2
    ref = ServoController.from_scenario(sc)
    plant = BuiltinPlant.from_scenario(sc)
    run_loop(ref, plant, iterations=2)
    np.testing.assert_array_equal(resumed.committed()[0], ref.committed()[0])
    np.testing.assert_array_equal(resumed.committed()[1], ref.committed()[1])
    # and it goes on exactly as the process that was never killed
    _assert_identical(run_loop(resumed, BuiltinPlant.from_scenario(sc), iterations=1),
                      run_loop(ref, plant, iterations=1))


def _logged_trial(ctrl, plant):
    """Run one trial of ``ctrl`` on ``plant`` and return its log (what a real loop records)."""
    from pinilc.sim.runtime.log_learning import TrialLog

    q0, v0, _ = ctrl.desired(0.0)
    plant.reset(q0, v0)
    ctrl.start_trial()
    t, q, qd, u = [], [], [], []
    for j in range(ctrl.samples):
        tj = j * ctrl.period
        qj, vj = plant.q, plant.v
        uj = ctrl.step(tj, qj, vj)
        plant.advance(uj, ctrl.hold)
        t.append(tj)
        q.append(qj)
        qd.append(vj)
        u.append(uj)
    ctrl.end_trial()
    return TrialLog(t=np.array(t), q=np.array(q), v=np.array(qd), u=np.array(u),
                    units={k: list(v) for k, v in ctrl.units.items()})


@pytest.mark.parametrize("fmt", ["csv", "npz"])
def test_learning_from_a_log_equals_the_simulators_next_memory(tmp_path, fmt):
    """Trial 2 run on the built-in plant, logged, and learnt from the log by a controller
    that only had trial 1: the same memory as the controller that ran trial 2 itself, and
    the same through the command line."""
    from pinilc import cli
    from pinilc.sim.runtime.log_learning import learn_from_log, read_log

    sc = Scenario.paper().replace(duration=0.3, dt=5e-5, control_rate=2000.0,
                                  disturbance_amplitude=0.0, servo_law="implicit")
    ran = ServoController.from_scenario(sc)
    plant = BuiltinPlant.from_scenario(sc)
    _logged_trial(ran, plant)
    ran.save(tmp_path / "after1.npz")
    log = _logged_trial(ran, plant)
    path = tmp_path / f"trial2.{fmt}"
    if fmt == "csv":
        log.write_csv(path)
    else:
        np.savez(path, t=log.t, q=log.q, v=log.v, u=log.u)
    other = ServoController.load(tmp_path / "after1.npz", sc)
    res = learn_from_log(other, read_log(path))
    assert other.iteration == 2
    np.testing.assert_array_equal(other.committed()[0], ran.committed()[0])
    np.testing.assert_array_equal(res["max_command_difference"], np.zeros(3))
    # the command line: state in, state and table out
    code = cli.main(["learn", str(path), "--state", str(tmp_path / "after1.npz"),
                     "--out", str(tmp_path / "after2.npz"), "--table",
                     str(tmp_path / "next.csv")])
    assert code == 0
    again = ServoController.load(tmp_path / "after2.npz", sc)
    np.testing.assert_array_equal(again.committed()[0], ran.committed()[0])
    table = np.loadtxt(tmp_path / "next.csv", delimiter=",", skiprows=1)
    assert table.shape == (ran.samples, 1 + ran.committed()[0].shape[1])


def test_a_log_that_does_not_match_is_refused(tmp_path):
    from pinilc.sim.runtime.log_learning import TrialLog, learn_from_log

    sc = Scenario.paper().replace(**SAFE)
    ctrl = ServoController.from_scenario(sc)
    n, T = 3, ctrl.period
    t = np.arange(10) * T
    q = np.tile(ctrl.desired(0.0)[0], (10, 1))
    good = dict(t=t, q=q, v=np.zeros((10, n)), u=np.zeros((10, n)))
    bad = {
        "joints": dict(good, q=q[:, :2], v=np.zeros((10, 2)), u=np.zeros((10, 2))),
        "grid": dict(good, t=t + 0.3 * T),
        "order": dict(good, t=t[::-1]),
        "units": dict(good, units={"pos": ["m", "rad", "rad"]}),
        "length": dict(good, t=np.arange(10) * T + ctrl.duration),
    }
    for name, kw in bad.items():
        with pytest.raises(InvalidParameterError):
            learn_from_log(ctrl, TrialLog(**kw))
        assert ctrl.iteration == 0, name
    csv = tmp_path / "bad.csv"
    csv.write_text("t,q1,q2,q3,v1,v2,v3,x1,x2,x3\n0,0,0,0,0,0,0,0,0,0\n")
    from pinilc.sim.runtime.log_learning import read_log

    with pytest.raises(ResultFormatError, match="x1"):
        read_log(csv)


def test_pinocchio_trials_run_side_by_side_in_threads():
    """Each work record names its own Pinocchio callback (no process-global slot, no lock):
    two experiments in two threads at once give exactly what they give one after the
    other."""
    import threading

    scs = [Scenario.paper().replace(engine="pinocchio", duration=0.3, iterations=2),
           Scenario.paper().replace(engine="pinocchio", duration=0.3, iterations=2,
                                    coordinate="direct", controller="pd_plus",
                                    control_rate=2000.0)]
    serial = [run_experiment(sc) for sc in scs]
    out = [None, None]
    started = threading.Barrier(2)

    def work(i):
        started.wait()
        out[i] = run_experiment(scs[i])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(out, serial):
        _assert_identical(a, b)


def test_every_status_has_one_message():
    """pinilc.status: each code maps to its own message (status_message), the law's refusal
    in the law's words, an unknown kind naming the registry."""
    from pinilc import status
    from pinilc.control import CONTROLLERS
    from pinilc.sim.kernel import work
    from pinilc.sim.trial import status_message

    W = work.make_work(3)
    W.diag.q_bad, W.diag.v_bad = 2e4, 1.0
    W.law.fail.size = 2
    W.law.fail.A[:2, :2] = [[1.0, 0.0], [0.0, 1.0]]
    expected = {
        status.OK: "",
        status.LEFT_BOUNDS: "joint 2 left the bounds",
        status.NO_PATTERN: "no sign pattern satisfies",
        status.NEWTON_FAILED: "Newton's method did not converge",
        status.SINGULAR: "singular matrix",
        status.NEEDS_SYMMETRIC_GAIN: "needs a symmetric gain",
    }
    texts = {}
    for code, words in expected.items():
        text = status_message(code, W, 1e-3, bad=1)
        assert words in text, (status.NAMES[code], text)
        texts[code] = text
    W.law.fail.value = -0.5
    texts[status.LAW_FAILED] = status_message(status.LAW_FAILED, W, 1e-3,
                                              kind=CONTROLLERS["adaptive_ilc"].kind)
    assert "theta_5 = -0.5 < 0" in texts[status.LAW_FAILED]
    W.law.fail.value = 99
    texts[status.UNKNOWN_LAW] = status_message(status.UNKNOWN_LAW, W, 1e-3)
    assert "no law has kind 99" in texts[status.UNKNOWN_LAW]
    assert set(texts) == set(status.NAMES)
    assert len(set(texts.values())) == len(texts)  # one message each, none shared


def test_a_new_process_loads_the_array_entries_from_the_cache():
    """The run-time controller's and the built-in plant's array wrappers are cached with the
    engine: a second process loads every one it calls (cache hits, no misses), so a
    ServoController's first step does not wait for numba."""
    import os
    import subprocess
    import sys

    script = (
        "import numpy as np\n"
        "from pinilc.sim.engines import codegen\n"
        "from pinilc.sim.runtime.loop import BuiltinPlant, run_loop\n"
        "from pinilc.sim.runtime.controller import ServoController\n"
        "from pinilc.sim.scenario import Scenario\n"
        "sc = Scenario.paper().replace(duration=0.01, iterations=1, control_rate=1000.0,\n"
        "                              engine='compiled')\n"
        "run_loop(ServoController.from_scenario(sc), BuiltinPlant.from_scenario(sc))\n"
        "from pinilc.sim.setup import prepare\n"
        "m = prepare(sc, role='controller').module  # the module the loop ran\n"
        "for name in ('control_sample', 'servo_start', 'plant_start', 'plant_advance',\n"
        "             'plant_finish'):\n"
        "    st = getattr(m, name + '_array').stats\n"
        "    print(name, sum(st.cache_hits.values()), sum(st.cache_misses.values()))\n")
    runs = [subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                           env=dict(os.environ), timeout=900, check=True) for _ in range(2)]
    lines = runs[1].stdout.strip().splitlines()[-5:]
    for line in lines:
        name, hits, misses = line.split()
        assert int(hits) >= 1 and int(misses) == 0, f"second process: {line}"


def test_the_status_table_has_a_name_and_a_message_for_every_code():
    """pinilc.status.TABLE: every code of the namespace has one name and one message template,
    each renders with its fields, and status_message writes exactly the table's text (the
    unknown law's equal to the law registry's own words)."""
    from pinilc import status
    from pinilc.control import laws
    from pinilc.sim.kernel import work
    from pinilc.sim.trial import status_message

    codes = {v for k, v in vars(status).items() if k.isupper() and isinstance(v, int)}
    assert codes == set(status.TABLE) == set(status.NAMES) == set(status.MESSAGES)
    assert len(set(status.NAMES.values())) == len(codes)
    sample = dict(joint=2, q_limit=1e4, v_limit=1e6, q=2e4, v=1.0, value=-0.5, A=[[1.0]],
                  beta=[0.5], s=[0.25], gamma=0.0, iterations=50, eps=1e-3, kind=99, last=4,
                  laws="a, b")
    texts = {}
    for code in codes:
        fields = {f: sample[f] for f in status.FIELDS[code]}
        texts[code] = status.message(code, **fields)
        for f in fields:  # every field shows in the message
            other = dict(fields, **{f: "zz" if isinstance(sample[f], str) else
                                    [[9.0]] if isinstance(sample[f], list) else 7.0})
            assert status.message(code, **other) != texts[code], (code, f)
    assert texts[status.OK] == "" and all(texts[c] for c in codes - {status.OK})
    assert len(set(texts.values())) == len(texts)
    assert status.message(1234) == "unknown status code 1234"
    W = work.make_work(3)
    W.diag.q_bad, W.diag.v_bad = 2e4, 1.0
    F = W.law.fail
    F.value = -0.5
    F.size = 1
    F.A[0, 0], F.beta[0], F.s[0] = 1.0, 0.5, 0.25
    for code in codes - {status.UNKNOWN_LAW}:
        fields = {f: sample[f] for f in status.FIELDS[code] if f != "iterations"}
        if code == status.NEWTON_FAILED:
            from pinilc.sim.kernel.inclusion import TANH_MAX_ITER
            fields["iterations"] = TANH_MAX_ITER
        want = status.message(code, **fields)
        assert status_message(code, W, 1e-3, "at: ", "after: ", bad=1) == \
            ("" if code == status.OK else
             ("after: " if code == status.LEFT_BOUNDS else "at: ") + want), code
    F.value = 99
    assert status_message(status.UNKNOWN_LAW, W, 1e-3) == laws.failure_message(99, 0.0) == \
        status.message(status.UNKNOWN_LAW, kind=99, last=len(laws.LAWS) - 1,
                       laws=", ".join(laws.LAWS))
    assert status_message(77, W, 1e-3, "at: ") == "at: unknown status code 77"


class _Unrecorded:
    """pinilc's plant seen as a plant run_loop does not know (it records nothing itself)."""

    name = "unrecorded"

    def __init__(self, plant):
        self.p = plant
        self.timestep = plant.timestep

    def reset(self, q, v, disturbance=0.0):
        self.p.reset(q, v, disturbance)

    def advance(self, u, steps):
        self.p.advance(u, steps)

    q = property(lambda self: self.p.q)
    v = property(lambda self: self.p.v)
    t = property(lambda self: self.p.t)


def test_the_trial_metrics_agree_to_the_bit_in_every_form():
    """One run, its metrics in every form equal to the bit to
    pinilc.sim.results.experiment.trial_metrics
    of its errors: the compiled step's (a BuiltinPlant trial: every plant step and the final
    state, the controller sampling each step), the controller's TrialReport (over its samples)
    and run_loop on a plant that records nothing (over the samples, numpy), whose Experiment
    names that plant and the controller's engine."""
    import warnings

    from pinilc.sim.results.experiment import METRIC_NAMES, trial_metrics

    sc = Scenario.paper().replace(duration=0.2, dt=5e-5, iterations=1, control_rate=20000.0,
                                  output_rate=20000.0, servo_law="implicit",
                                  disturbance_amplitude=0.0)
    plant = BuiltinPlant.from_scenario(sc)
    ctrl = ServoController.from_scenario(sc)
    assert ctrl.hold == 1 and ctrl.samples == plant._setup.n_steps
    X = ctrl._X
    q0, v0, _ = ctrl.desired(0.0)
    plant.reset(q0, v0)
    ctrl.start_trial()
    E, ED = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)  # pinilc's code uses the new names
        for j in range(ctrl.samples):
            t = j * ctrl.period
            q, v = plant.q, plant.v
            qd, vd, _ = ctrl.desired(t)
            E.append(qd - q)
            ED.append(vd - v)
            u = ctrl.step(t, q, v)
            plant.advance(u, ctrl.hold, w=X.w_hold, sigma=X.sig_hold, k_ctrl=j, memory=ctrl.law.mem)
        report = ctrl.end_trial()
        trial = plant.trial(1)
        table, n, N = plant._setup.table, ctrl.n, ctrl.samples
        E_all = E + [table[N, :n] - plant.q]
        ED_all = ED + [table[N, n:2 * n] - plant.v]
        other = ServoController.from_scenario(sc)
        looped = run_loop(other, _Unrecorded(BuiltinPlant.from_scenario(sc)))
    assert trial.ok and looped.ok and looped.trials[0].steps == N
    assert (looped.plant, looped.engine) == ("unrecorded", other.engine)
    at_steps = trial_metrics(np.array(E_all), np.array(ED_all))
    at_samples = trial_metrics(np.array(E), np.array(ED))
    for name in METRIC_NAMES:
        np.testing.assert_array_equal(getattr(trial, name), at_steps[name], err_msg=name)
        np.testing.assert_array_equal(getattr(report, name + "_samples"), at_samples[name],
                                      err_msg=name)
        np.testing.assert_array_equal(getattr(looped.trials[0], name), at_samples[name],
                                      err_msg=name)


def test_the_old_names_of_the_velocity_and_the_reports_metrics_warn():
    """step(qdot=...) is step(v=...) with a DeprecationWarning naming v; TrialReport.max_abs_e
    (and max_abs_edot, rms_e, rms_edot) are the *_samples fields, with a warning."""
    sc = Scenario.paper().replace(**SAFE)
    a, b = ServoController.from_scenario(sc), ServoController.from_scenario(sc)
    a.start_trial()
    b.start_trial()
    q, v, _ = a.desired(0.0)
    q = q + 1e-3
    with pytest.warns(DeprecationWarning, match="use v="):
        u_old = a.step(0.0, q, qdot=v)
    np.testing.assert_array_equal(u_old, b.step(0.0, q, v))
    with pytest.raises(TypeError, match="both v and"):
        a.step(a.period, q, v, qdot=v)
    with pytest.raises(TypeError, match="'v'"):
        a.step(a.period, q)
    rep = a.end_trial()
    for name in ("max_abs_e", "max_abs_edot", "rms_e", "rms_edot"):
        with pytest.warns(DeprecationWarning, match=f"{name}_samples"):
            old = getattr(rep, name)
        assert old is getattr(rep, name + "_samples")
    assert rep.max_abs_e_samples[0] >= 1e-3


def test_trial_report_takes_the_old_metric_names_with_a_deprecation_warning():
    arrays = {n: np.array([float(i + 1)]) for i, n in
              enumerate(("max_abs_e", "max_abs_edot", "rms_e", "rms_edot"))}
    new = TrialReport(1, 10, 0, 0, (), **{f"{n}_samples": a for n, a in arrays.items()})
    for name in arrays:
        with pytest.warns(DeprecationWarning, match=rf"TrialReport\({name}=\.\.\.\) is "
                          rf"deprecated; use {name}_samples"):
            old = TrialReport(1, 10, 0, 0, (), **{(f"{n}_samples" if n != name else n): a
                                                  for n, a in arrays.items()})
        assert getattr(old, f"{name}_samples") is arrays[name]
        assert all(np.array_equal(getattr(old, f.name), getattr(new, f.name), equal_nan=True)
                   for f in dataclasses.fields(new))
    with pytest.raises(TypeError, match="both"):
        TrialReport(1, 10, 0, 0, (), max_abs_e=arrays["max_abs_e"],
                    **{f"{n}_samples": a for n, a in arrays.items()})
    with pytest.raises(TypeError, match="unexpected keyword argument 'max_e'"):
        TrialReport(1, 10, 0, 0, (), max_e=1, **{f"{n}_samples": a for n, a in arrays.items()})
    assert dataclasses.replace(new, missed=2).missed == 2
