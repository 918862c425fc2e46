"""The registry drives everything: the law dispatch, the unknown kind, the memory estimate,
and a law added as one module plus one registry line (the P-type ILC)."""

from __future__ import annotations

import numpy as np
import pytest

from pinilc import status
from pinilc.control import CONTROLLERS, laws, make_controller
from pinilc.control.base import Controller, nominal_dtype
from pinilc.model.robots import available_robots
from pinilc.records import Record
from pinilc.sim import budget
from pinilc.sim.engines import sources
from pinilc.sim.kernel import work
from pinilc.sim.scenario import CONTROLLERS as SCENARIO_CONTROLLERS
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import build_plant, run_experiment

#: robots of the memory check: the paper's arm and every installed example-robot-data arm
ROBOT_NAMES = ["paper"] + sorted(name for name, path in available_robots().items() if path)
#: [s] long enough for the regressor ILC's gain normalisation on every robot (the Panda refuses
#: 1 s), few steps
MEMORY_SCENARIO = dict(duration=2.0, dt=1e-2, iterations=1, output_rate=100.0)


def test_dispatch_has_one_branch_per_registry_entry():
    names = [cls.name for cls in CONTROLLERS.values()]
    assert laws.LAWS == tuple(names) and SCENARIO_CONTROLLERS == tuple(names)
    for kind, cls in enumerate(CONTROLLERS.values()):
        assert cls.kind == kind
        assert f"if kind == {kind}:  # {cls.name}" in laws.SOURCE
        module = laws.law_module(cls)
        assert callable(module.law) and callable(module.commit), cls.name
    assert laws.SOURCE.count("if kind ==") == 2 * len(CONTROLLERS)


def _law_of_kind(kind: int):
    sc = Scenario.paper()
    plant = build_plant(sc)
    ctrl = make_controller(sc.replace(controller="pd"), plant)
    ctrl.begin_experiment(4, 1)
    P = ctrl.law_params(plant)
    P.record["kind"] = kind
    W = work.make_law_work(3)  # the law's record
    W.e[:] = [0.1, 0.2, 0.3]
    W.u[:] = 42.0
    nom = Record(nominal_dtype(3))
    args = (P.record, 0, W.record, True, plant.lambda_up, ctrl.mem_prev, ctrl.mem, ctrl.state,
            nom.record)
    return laws.law(*args), args, W


@pytest.mark.parametrize("kind", [99, -1, len(CONTROLLERS)])
def test_an_unknown_kind_is_reported_not_run(kind):
    (gamma, code, value), args, W = _law_of_kind(kind)
    assert (gamma, code, value) == (0.0, status.UNKNOWN_LAW, float(kind))
    P, k, Wr, up, lam, mem_prev, mem, state, nom = args
    laws.commit(P, k, Wr, 0.0, up, lam, mem_prev, mem, state, nom)
    np.testing.assert_array_equal(W.u, 42.0, err_msg="commit ran a law for an unknown kind")
    assert f"no law has kind {kind}" in laws.failure_message(kind, value)


def test_a_known_kind_runs_its_own_law():
    (gamma, code, value), _, W = _law_of_kind(CONTROLLERS["pd"].kind)
    assert code == 0 and gamma == 0.0
    np.testing.assert_allclose(W.tau0, 10.0 * np.array([0.1, 0.2, 0.3]), rtol=1e-15,
                               err_msg="pd's tau0 = Kp e")
    assert "theta_5 = -1.0 < 0" in laws.failure_message(CONTROLLERS["adaptive_ilc"].kind, -1.0)


def test_the_step_reports_an_unknown_kind():
    sc = Scenario.paper().replace(controller="pd", duration=0.01, dt=1e-3, iterations=1,
                                  output_rate=1000.0)
    plant = build_plant(sc)
    ctrl = make_controller(sc, plant)
    ctrl.kind = 99  # this instance only: a law record no registry entry has
    exp = run_experiment(sc, plant=plant, controller=ctrl)
    assert exp.status == "diverged" and exp.trials[0].steps == 0, exp.message
    assert "99" in exp.message, exp.message


def test_controller_needs_from_scenario():
    class Incomplete(Controller):
        name = "incomplete"

    with pytest.raises(TypeError, match="from_scenario"):
        Incomplete()


@pytest.mark.parametrize("robot", ROBOT_NAMES)
@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_memory_floats_are_what_begin_experiment_allocates(controller, robot):
    sc = Scenario.paper().replace(controller=controller, robot=robot, **MEMORY_SCENARIO)
    ctrl = make_controller(sc, build_plant(sc))
    ctrl.begin_experiment(sc.n_steps, sc.iterations)
    held = ctrl.mem.size + ctrl.mem_prev.size + ctrl.state.size
    assert CONTROLLERS[controller].memory_floats(sc.n_steps, sc) == held, \
        f"{controller} on {robot}: memory_floats vs the allocated arrays"
    assert budget.estimate(sc).learning_bytes == 8 * held


def test_regressor_forms_have_learning_memory_in_the_estimate():
    sc = Scenario.paper().replace(controller="adaptive_ilc_regressor", **MEMORY_SCENARIO)
    # theta of the five base parameters and the sign gain, two trials of it, on the grid
    assert budget.estimate(sc).learning_bytes >= 8 * 2 * 6 * sc.n_steps


def test_kernel_sources_are_the_import_closure():
    names = sources.kernel_sources()
    assert names == sources.KERNEL_SOURCES
    for name in ("pinilc.jit", "pinilc.sim.kernel.step", "pinilc.control.laws",
                 "pinilc.control.adaptive_ilc", "pinilc.control.p_ilc",
                 "pinilc.model.polarisation"):
        assert name in names, name
    assert "pinilc.sim.engines.kernel" not in names  # the template is the module's text
    assert "pinilc.control.robust_adaptive_ilc" not in names  # no numba function in it


P_ILC = dict(controller="p_ilc", coordinate="direct", disturbance_amplitude=0.0,
             duration=1.0, dt=1e-3, output_rate=1000.0, ilc_position_gain=[200.0, 5.0, 5.0])


def test_p_ilc_update_and_learning():
    """v_{i+1}(t_k) = v_i(t_k) + L_p e_i(t_k) at the stored samples, and the error falls."""
    sc = Scenario.paper().replace(iterations=4, **P_ILC)
    plant = build_plant(sc)
    ctrl = make_controller(sc, plant)
    exp = run_experiment(sc, plant=plant, controller=ctrl)
    assert exp.ok, exp.message
    last = exp.trials[-1]
    stride = sc.output_stride
    rows = np.arange(len(last.t)) * stride
    expected = ctrl.mem_prev[rows] + np.array(sc.ilc_position_gain) * last.e
    np.testing.assert_allclose(ctrl.mem[rows], expected, rtol=1e-12, atol=1e-14,
                               err_msg="P-type update v + L_p e")
    e = exp.metric_array("max_abs_e")
    assert np.all(e[-1] < e[0]), f"the P-type ILC did not reduce the errors: {e}"


def test_p_ilc_q_filter_is_applied_to_what_it_learnt():
    """Between trials the simulator passes the learnt feed-forward through Q, the zero-phase
    first-order low pass of q_filter_cutoff: trial 1's memory with Q equals trial 1's memory
    without Q filtered forward and backward by scipy.signal.lfilter (pole a = exp(-2 pi f_Q T),
    started at the end values)."""
    from scipy.signal import lfilter

    raw = Scenario.paper().replace(iterations=2, **P_ILC)
    filtered = raw.replace(q_filter_cutoff=5.0)
    mems = []
    for sc in (raw, filtered):
        plant = build_plant(sc)
        ctrl = make_controller(sc, plant)
        exp = run_experiment(sc, plant=plant, controller=ctrl)
        assert exp.ok, exp.message
        mems.append(ctrl.mem_prev.copy())  # v_1, learnt in trial 1 (then Q-filtered)
    pole = np.exp(-2.0 * np.pi * 5.0 * raw.dt)
    expect = np.empty_like(mems[0])
    for c in range(mems[0].shape[1]):
        x = mems[0][:, c]
        y, _ = lfilter([1.0 - pole], [1.0, -pole], x, zi=[pole * x[0]])
        z, _ = lfilter([1.0 - pole], [1.0, -pole], y[::-1], zi=[pole * y[-1]])
        expect[:, c] = z[::-1]
    np.testing.assert_allclose(mems[1], expect, rtol=1e-10, atol=1e-10 * np.abs(expect).max())
    assert not np.allclose(mems[1], mems[0], rtol=1e-3)  # Q did something
