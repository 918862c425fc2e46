"""The native engine's dynamics against Pinocchio's, per call, and a whole
``ServoController.step`` on each engine, for the UR5 and the Panda, in one run.

    python benchmarks/bench_native_dynamics.py

Per robot, each figure the median over blocks of calls after a warm-up, as microseconds and as
a ratio to one bare ``pin.aba`` of the robot timed in the same run:

* M + bias: :func:`pinilc.model.chain.crba` + :func:`~pinilc.model.chain.nonlinear_effects`
  called in a numba loop (what the native engine's step pays), against ``pin.crba`` +
  ``pin.nonLinearEffects`` called from Python (what the Pinocchio engine's callback pays,
  before the cost of leaving numba);
* the regressor: :func:`pinilc.model.chain.regressor` against
  ``pin.computeJointTorqueRegressor``;
* the engine's ``dynamics`` for the plant and the nominal M and bias: the native one in a
  numba loop, the Pinocchio callback from Python;
* ``ServoController.step`` from Python (eq. (7) generalised, 1 kHz, implicit servo law, the
  measured state the desired one) on ``engine = "native"`` and ``"pinocchio"``.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
from numba import njit

from pinilc.control.base import NEED_BIAS, NEED_MASS, nominal_dtype
from pinilc.model import chain
from pinilc.model.robots import available_robots
from pinilc.records import Record
from pinilc.sim.engines import native
from pinilc.sim.engines.pinocchio import Dynamics
from pinilc.sim.kernel import work
from pinilc.sim.plants.build import build_plant
from pinilc.sim.runtime.controller import ServoController
from pinilc.sim.scenario import Scenario

BLOCKS = 7


@njit
def _mass_bias_loop(t, q, v, M, b, calls):
    for _ in range(calls):
        chain.crba(t, q, M)
        chain.nonlinear_effects(t, q, v, b)


@njit
def _regressor_loop(t, q, v, a, Y, calls):
    for _ in range(calls):
        chain.regressor(t, q, v, a, Y)


@njit
def _dynamics_loop(W, nom, par, npar, needs, calls):
    for _ in range(calls):
        native.dynamics(W, nom, par, npar, needs)


def median_us(fn, calls: int) -> float:
    """Median over BLOCKS of the time per call [us] of ``fn(calls)`` (after one warm-up)."""
    fn(max(1, calls // 10))
    times = []
    for _ in range(BLOCKS):
        t0 = time.perf_counter()
        fn(calls)
        times.append((time.perf_counter() - t0) / calls * 1e6)
    return float(np.median(times))


def python_loop(body):
    def run(calls):
        for _ in range(calls):
            body()
    return run


def step_us(sc, calls: int = 1000) -> float:
    """Median us per ``ServoController.step`` over the first samples of a trial."""
    ctrl = ServoController.from_scenario(sc)
    calls = min(calls, ctrl.samples)
    qs = [ctrl.desired(j * ctrl.period)[:2] for j in range(calls)]
    times = []
    for _ in range(BLOCKS):
        ctrl.start_trial()
        t0 = time.perf_counter()
        for j in range(calls):
            ctrl.step(j * ctrl.period, *qs[j])
        times.append((time.perf_counter() - t0) / calls * 1e6)
        ctrl.abort_trial()
    return float(np.median(times))


def robot_rows(name: str) -> list[tuple[str, float]]:
    sc = Scenario.paper().replace(robot=name, duration=2.0, dt=1e-3, control_rate=1000.0,
                                  servo_law="implicit", disturbance_amplitude=0.0)
    plant = build_plant(sc, nominal=True)
    model, data = plant.model, plant.model.createData()
    n = model.nv
    rng = np.random.default_rng(0)
    theta, v, a = rng.uniform(-1.0, 1.0, n), rng.normal(size=n), rng.normal(size=n)
    x = plant.arm.configuration(theta)
    tau = np.full(n, 0.5)
    t = chain.pack(model)
    M, b, Y = np.empty((n, n)), np.empty(n), np.empty((n, 10 * n))
    W, nom = work.make_work(n), Record(nominal_dtype(n))
    for field, value in (("qx", theta), ("vx", v), ("qxn", theta), ("vxn", v)):
        getattr(W, field)[...] = value
    par = native.parameters(np.zeros(6), plant)
    needs = NEED_MASS | NEED_BIAS
    cb = Dynamics(plant, plant, needs, W, nom)
    rows = [
        ("pin.aba", median_us(python_loop(lambda: pin.aba(model, data, x, v, tau)), 20000)),
        ("M + bias, native", median_us(
            lambda c: _mass_bias_loop(t, theta, v, M, b, c), 20000)),
        ("M + bias, Pinocchio", median_us(python_loop(
            lambda: (pin.crba(model, data, x), pin.nonLinearEffects(model, data, x, v))),
            20000)),
        ("regressor, native", median_us(
            lambda c: _regressor_loop(t, theta, v, a, Y, c), 20000)),
        ("regressor, Pinocchio", median_us(python_loop(
            lambda: pin.computeJointTorqueRegressor(model, data, x, v, a)), 20000)),
        ("dynamics (plant + nominal M, b), native", median_us(
            lambda c: _dynamics_loop(W.record, nom.record, par, par, needs, c), 20000)),
        ("dynamics (plant + nominal M, b), Pinocchio callback", median_us(
            python_loop(lambda: cb.callback(needs)), 5000)),
        ("ServoController.step, native", step_us(sc.replace(engine="native"))),
        ("ServoController.step, Pinocchio", step_us(sc.replace(engine="pinocchio"))),
    ]
    return rows


def main() -> None:
    for name in ("ur5", "panda"):
        if available_robots().get(name) is None:
            print(f"{name}: not installed, skipped")
            continue
        rows = robot_rows(name)
        aba = rows[0][1]
        print(f"{name} (x = ratio to one bare pin.aba, {aba:.2f} us):")
        for label, us in rows:
            print(f"  {label:52s} {us:8.2f} us  {us / aba:6.1f}x")
        us = dict(rows)
        ratio = us["ServoController.step, native"] / us["ServoController.step, Pinocchio"]
        print(f"  step: native / Pinocchio engine = {ratio:.2f}")


if __name__ == "__main__":
    main()
