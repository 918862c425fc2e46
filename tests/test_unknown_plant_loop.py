"""The learning controller in a raw ``mujoco.mj_step`` loop, on plants its model does not have.

No pinilc code steps the plant: the MjModel is the scenario's true plant (the UR5's URDF with
the plant-only keys applied by :class:`pinilc.sim.plants.mujoco_plant.MujocoPlant`'s constructor:
masses, joint damping as ``dof_damping``, dry friction as ``dof_frictionloss``, a payload
merged into the last body), and the loop below sets ``qfrc_applied`` and calls ``mj_step``
itself. The controller is :class:`pinilc.ServoController` with the learned feedforward at
1 kHz and a one-sample delay; it knows only the nominal UR5.
"""

from __future__ import annotations

import numpy as np
import pytest

from pinilc.model.robots import available_robots

mujoco = pytest.importorskip("mujoco")

pytestmark = [pytest.mark.slow, pytest.mark.skipif(available_robots().get("ur5") is None,
                                                reason="example-robot-data missing")]

PLANTS = {
    "masses x1.3": dict(plant_mass_scale=[1.3]),
    "damping 1, Coulomb 0.5": dict(plant_damping=[1.0], plant_coulomb=[0.5]),
    "x1.25, 0.8 N m s/rad, 0.4 N m, 2 kg": dict(plant_mass_scale=[1.25], plant_damping=[0.8],
                                               plant_coulomb=[0.4], plant_payload_mass=2.0),
}
TRIALS = 20


def _raw_loop(scenario, trials):
    from pinilc import ServoController
    from pinilc.sim.plants.mujoco_plant import MujocoPlant

    ctrl = ServoController.from_scenario(scenario)
    model = MujocoPlant.from_scenario(scenario).model  # the true plant, as an MjModel
    data = mujoco.MjData(model)
    steps = round(ctrl.period / model.opt.timestep)
    errors = []
    for _ in range(trials):
        q0, v0, _ = ctrl.desired(0.0)
        mujoco.mj_resetData(model, data)
        data.qpos[:] = q0
        data.qvel[:] = v0
        mujoco.mj_forward(model, data)
        ctrl.start_trial()
        for j in range(ctrl.samples):
            data.qfrc_applied[:] = ctrl.step(j * ctrl.period, data.qpos, data.qvel)
            for _ in range(steps):
                mujoco.mj_step(model, data)
        errors.append(ctrl.end_trial().max_abs_e_samples)
    return np.array(errors)


def _base():
    from pinilc.sim.scenario import Scenario

    return Scenario.paper().replace(
        robot="ur5", duration=1.0, dt=1e-4, control_rate=1000.0, servo_law="implicit",
        control_delay=1, disturbance_amplitude=0.0, learned_feedforward="model",
        plant="mujoco")


@pytest.fixture(scope="module")
def nominal():
    """The same law's errors on the nominal plant (plant = the controller's model)."""
    return _raw_loop(_base(), TRIALS)


@pytest.mark.parametrize("name", list(PLANTS))
def test_the_ur5_learns_what_its_model_lacks_on_raw_mj_step(name, nominal):
    e = _raw_loop(_base().replace(**PLANTS[name]), TRIALS)
    first, last = e[0], e[-1]
    ok = (last <= 0.05 * first) | (last <= 3.0 * nominal[-1])
    assert np.all(ok), (name, first, last, nominal[-1])
    assert np.all(np.isfinite(e))
