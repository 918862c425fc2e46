"""The learning controller on a plant nobody here wrote: pinilc.ServoController in an outer
loop over MuJoCo's mj_step (pinilc.sim.plants.mujoco_plant), with its own nominal model only."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from pinilc.model.robots import available_robots  # noqa: E402
from pinilc.sim.plants.mujoco_plant import MujocoPlant  # noqa: E402
from pinilc.sim.runtime.controller import ServoController  # noqa: E402
from pinilc.sim.runtime.loop import run_loop  # noqa: E402
from pinilc.sim.scenario import Scenario  # noqa: E402


def _learns(sc, joints, factor):
    ctrl = ServoController.from_scenario(sc)
    ex = run_loop(ctrl, MujocoPlant.from_scenario(sc))
    assert ex.status == "ok", ex.message
    assert ex.plant == "mujoco" and ex.engine in ("compiled", "pinocchio")
    e = np.array([tr.max_abs_e for tr in ex.trials])
    assert np.all(np.isfinite(e))
    # the error falls: the last iteration's max|e_j| is at least `factor` below the first's
    assert np.all(e[-1, joints] * factor < e[0, joints]), e
    assert ctrl.iteration == sc.iterations
    return e


def test_the_paper_arm_learns_on_mujoco_direct():
    sc = Scenario.paper().replace(coordinate="direct", duration=2.0, dt=1e-4, iterations=4,
                                  control_rate=1000.0, servo_law="implicit",
                                  disturbance_amplitude=0.0)
    _learns(sc, [1, 2], 2.0)


def test_the_paper_arm_learns_on_mujoco_through_the_screw():
    sc = Scenario.paper().replace(duration=2.0, dt=1e-4, iterations=4, control_rate=1000.0,
                                  servo_law="implicit", disturbance_amplitude=0.0)
    _learns(sc, [1, 2], 2.0)


@pytest.mark.skipif(available_robots().get("ur5") is None, reason="example-robot-data missing")
def test_the_ur5_learns_on_mujoco_with_heavier_links():
    # eq. (7) alone (the learned feedforward, on by default here, ends every joint on the
    # nominal plant's floor at this coarse step, 1.6e-3 rad on joints 1, 3, 5: below 2x the
    # first trial's 2.2e-3 on joint 5 is not reachable; tests/test_unknown_plant_loop.py
    # covers it at dt = 0.1 ms)
    sc = Scenario.paper().replace(robot="ur5", duration=2.0, dt=1e-3, iterations=4,
                                  control_rate=1000.0, servo_law="implicit",
                                  disturbance_amplitude=0.0, plant_mass_scale=1.2,
                                  learned_feedforward="off")
    _learns(sc, list(range(6)), 2.0)


def test_plant_mujoco_gives_the_same_result_directory(tmp_path):
    """`plant = "mujoco"` through run_experiment (what `pinilc simulate --set plant=mujoco`
    calls): a result that saves, loads back and names MuJoCo as its engine."""
    from pinilc.sim.results.experiment import Experiment
    from pinilc.sim.simulate import run_experiment

    sc = Scenario.paper().replace(plant="mujoco", duration=0.3, dt=1e-4, iterations=2,
                                  control_rate=1000.0, servo_law="implicit")
    ex = run_experiment(sc)
    assert ex.status == "ok" and ex.plant == "mujoco" and len(ex.trials) == 2
    ex.save(tmp_path / "run")
    back = Experiment.load(tmp_path / "run")
    assert back.plant == "mujoco" and back.engine == ex.engine
    np.testing.assert_array_equal(back.trials[-1].q, ex.trials[-1].q)
