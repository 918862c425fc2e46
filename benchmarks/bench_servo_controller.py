"""Cost of one ``ServoController.step`` from Python, and of a MuJoCo loop's control period
against the built-in engine's, measured in one run.

    python benchmarks/bench_servo_controller.py

Targets: one step <= 20 us for the paper's arm, <= 50 us for the Panda with eq. (7)
generalised. Each figure is the median over repeated blocks of calls after a warm-up (the
engines' builds are not timed).
"""

from __future__ import annotations

import time

import numpy as np

from pinilc.model.robots import available_robots
from pinilc.sim.loop import BuiltinPlant, run_loop
from pinilc.sim.runtime import ServoController
from pinilc.sim.scenario import Scenario


def per_step(sc, calls: int = 2000, blocks: int = 7) -> float:
    """Median us per ctrl.step over the first `calls` samples of a trial (the measured state
    is the desired one)."""
    ctrl = ServoController.from_scenario(sc)
    calls = min(calls, ctrl.samples)
    qs = [ctrl.desired(j * ctrl.period)[:2] for j in range(calls)]
    times = []
    for _ in range(blocks):
        ctrl.start_trial()
        t0 = time.perf_counter()
        for j in range(calls):
            ctrl.step(j * ctrl.period, *qs[j])
        times.append((time.perf_counter() - t0) / calls * 1e6)
        ctrl.abort_trial()
    return float(np.median(times))


def per_period(sc, plant_cls) -> float:
    """us per control period of a whole loop (controller + plant) over one trial."""
    ctrl = ServoController.from_scenario(sc)
    plant = plant_cls.from_scenario(sc)
    run_loop(ctrl, plant, iterations=1)  # warm-up
    t0 = time.perf_counter()
    run_loop(ctrl, plant, iterations=1)
    return (time.perf_counter() - t0) / ctrl.samples * 1e6


def main() -> None:
    base = Scenario.paper().replace(duration=1.0, control_rate=2000.0)
    rows = [("paper arm, eq. (7), zoh, 2 kHz", per_step(base), 20.0),
            ("paper arm, eq. (7), implicit servo law", per_step(
                base.replace(servo_law="implicit")), 20.0)]
    if available_robots().get("panda") is not None:
        panda = Scenario.paper().replace(robot="panda", duration=2.0, dt=1e-3,
                                         control_rate=1000.0)
        rows.append(("Panda, eq. (7) generalised, zoh", per_step(panda), 50.0))
        rows.append(("Panda, eq. (7) generalised, implicit", per_step(
            panda.replace(servo_law="implicit")), 50.0))
    print("one ServoController.step from Python:")
    for name, us, target in rows:
        print(f"  {name:42s} {us:7.1f} us  (target <= {target:g} us: "
              f"{'met' if us <= target else 'NOT met'})")
    try:
        from pinilc.sim.mujoco_plant import MujocoPlant
    except ImportError:
        print("mujoco not installed: loop comparison skipped")
        return
    sc = Scenario.paper().replace(duration=1.0, dt=1e-4, control_rate=1000.0,
                                  servo_law="implicit")
    mj = per_period(sc, MujocoPlant)
    bi = per_period(sc, BuiltinPlant)
    print("one control period of the loop (paper arm, 1 kHz, 10 plant steps of 1e-4 s):")
    print(f"  MuJoCo plant  {mj:8.1f} us\n  built-in plant {bi:7.1f} us\n"
          f"  ratio {mj / bi:.2f}")


if __name__ == "__main__":
    main()
