"""Cost of one ``ServoController.step`` from Python, its latency distribution per robot, and
a MuJoCo loop's control period against the built-in engine's, measured in one run.

    python benchmarks/bench_servo_controller.py [--engine ENGINE] [--latency-only]

``--engine`` runs every controller on that engine (default ``auto``: the scenario's own
choice); ``--latency-only`` runs the latency table alone.

Targets: one step <= 20 us for the paper's arm, <= 50 us for the Panda with eq. (7)
generalised. Each figure is the median over repeated blocks of calls after a warm-up (the
engines' builds are not timed).

Latency (per robot, eq. (7) at 1 kHz with the implicit servo law, 10 trials of 1 s, the
measured state the desired one): the time of ``from_scenario`` (which warms up), the first
step of every trial (the largest), the median, p99, p99.9 and maximum of every step, each as a
ratio to one bare ``pin.aba`` of the same robot timed in the same run, and ``desired(t)``.
Protocol: after ``from_scenario``, ``gc.collect()`` and ``gc.freeze()`` (what a user's loop
should do before its first trial: the collector then scans only what the loop allocates); the
run is repeated with the collector left as it is, for its share. Targets on a quiet machine:
median <= 25x ``pin.aba`` on the UR5 and the Panda, p99.9 <= 10x the median, the first step
<= 20x the median, ``desired`` <= 1x ``pin.aba``.
"""

from __future__ import annotations

import gc
import time

import numpy as np
import pinocchio as pin

from pinilc.model.robots import available_robots
from pinilc.sim.runtime.controller import ServoController
from pinilc.sim.runtime.loop import BuiltinPlant, run_loop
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


def aba_us(robot, calls: int = 20000) -> float:
    """One bare ``pin.aba`` of ``robot`` at a fixed state [us] (median of 5 blocks)."""
    model, data = robot.model, robot.model.createData()
    q, v, tau = pin.neutral(model), np.full(model.nv, 0.1), np.full(model.nv, 0.5)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(calls):
            pin.aba(model, data, q, v, tau)
        times.append((time.perf_counter() - t0) / calls * 1e6)
    return float(np.median(times))


def latency(sc, trials: int = 10, freeze: bool = True) -> dict:
    """The latency figures of module docstring for the scenario ``sc`` [us]."""
    t0 = time.perf_counter()
    ctrl = ServoController.from_scenario(sc)
    build = time.perf_counter() - t0
    des = [ctrl.desired(j * ctrl.period)[:2] for j in range(ctrl.samples)]
    if freeze:
        gc.collect()
        gc.freeze()
    firsts, steps = [], []
    try:
        for _ in range(trials):
            ctrl.start_trial()
            for j in range(ctrl.samples):
                a = time.perf_counter()
                ctrl.step(j * ctrl.period, *des[j])
                dt = time.perf_counter() - a
                (firsts if j == 0 else steps).append(dt)
            ctrl.end_trial()
    finally:
        if freeze:
            gc.unfreeze()
    x = np.asarray(steps) * 1e6
    t1 = time.perf_counter()
    for j in range(2000):
        ctrl.desired((j % ctrl.samples) * ctrl.period)
    desired = (time.perf_counter() - t1) / 2000 * 1e6
    return dict(from_scenario_s=build, first=max(firsts) * 1e6, median=float(np.median(x)),
                p99=float(np.percentile(x, 99)), p999=float(np.percentile(x, 99.9)),
                max=float(x.max()), desired=desired)


def latency_table(engine: str = "auto") -> None:
    robots = [("paper arm", Scenario.paper().replace(engine=engine))]
    for name in ("ur5", "panda"):
        if available_robots().get(name) is not None:
            robots.append((name, Scenario.paper().replace(robot=name, engine=engine)))
    print("latency of ServoController.step, eq. (7), 1 kHz, implicit servo law, 10 trials of "
          "1 s (x = ratio to one bare pin.aba of the robot):")
    for name, base in robots:
        sc = base.replace(duration=1.0, dt=1e-4, control_rate=1000.0, servo_law="implicit",
                          disturbance_amplitude=0.0)
        aba = aba_us(sc.load_robot())
        for freeze in (True, False):
            r = latency(sc, freeze=freeze)
            print(f"  {name:9s} gc {'frozen' if freeze else 'as is '}: from_scenario "
                  f"{r['from_scenario_s']:.2f} s; first {r['first']:.0f} us "
                  f"({r['first'] / r['median']:.1f}x median); median {r['median']:.1f} us "
                  f"({r['median'] / aba:.1f}x aba); p99 {r['p99']:.1f}; p99.9 {r['p999']:.1f} "
                  f"({r['p999'] / r['median']:.1f}x median); max {r['max']:.0f} us; desired "
                  f"{r['desired']:.2f} us ({r['desired'] / aba:.1f}x aba); aba {aba:.2f} us")


def main(engine: str = "auto", latency_only: bool = False) -> None:
    if latency_only:
        latency_table(engine)
        return
    base = Scenario.paper().replace(duration=1.0, control_rate=2000.0, engine=engine)
    rows = [("paper arm, eq. (7), zoh, 2 kHz", per_step(base), 20.0),
            ("paper arm, eq. (7), implicit servo law", per_step(
                base.replace(servo_law="implicit")), 20.0)]
    if available_robots().get("panda") is not None:
        panda = Scenario.paper().replace(robot="panda", duration=2.0, dt=1e-3,
                                         control_rate=1000.0, engine=engine)
        rows.append(("Panda, eq. (7) generalised, zoh", per_step(panda), 50.0))
        rows.append(("Panda, eq. (7) generalised, implicit", per_step(
            panda.replace(servo_law="implicit")), 50.0))
    print("one ServoController.step from Python:")
    for name, us, target in rows:
        print(f"  {name:42s} {us:7.1f} us  (target <= {target:g} us: "
              f"{'met' if us <= target else 'NOT met'})")
    latency_table(engine)
    try:
        from pinilc.sim.plants.mujoco_plant import MujocoPlant
    except ImportError:
        print("mujoco not installed: loop comparison skipped")
        return
    sc = Scenario.paper().replace(duration=1.0, dt=1e-4, control_rate=1000.0,
                                  servo_law="implicit", engine=engine)
    mj = per_period(sc, MujocoPlant)
    bi = per_period(sc, BuiltinPlant)
    print("one control period of the loop (paper arm, 1 kHz, 10 plant steps of 1e-4 s):")
    print(f"  MuJoCo plant  {mj:8.1f} us\n  built-in plant {bi:7.1f} us\n"
          f"  ratio {mj / bi:.2f}")


if __name__ == "__main__":
    import argparse

    from pinilc.sim.engines import ENGINES

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--engine", choices=ENGINES, default="auto")
    parser.add_argument("--latency-only", action="store_true")
    args = parser.parse_args()
    main(args.engine, args.latency_only)
