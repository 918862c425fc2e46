"""The regressor ILC at its default settings on the UR5, the Panda and the paper's arm,
10 iterations, no disturbance, nominal and +-20 % masses.

Per joint the verdict is "falls 5x" (max|e_j| of iteration 1 over iteration 10 >= 5), else
"floor" when halving dt halves the final error (its ratio dt / (dt / 2) within [1.6, 2.5]: the
O(dt) floor of the semi-implicit Euler position update), else "neither".

    python benchmarks/regressor_any_robot.py [--robots ur5,panda,paper] [--jobs 2]

dt = 1 ms on the robots (docs/studies.md, study ``robots``), the paper's 50 us on its arm;
each case also runs at dt / 2 for the floor check. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

TARGET = 5.0
FLOOR_RATIO = (1.6, 2.5)
MASSES = {"nominal": 1.0, "+20 %": 1.2, "-20 %": 0.8}


def scenario(robot: str, mass: float, dt: float):
    from pinilc.sim.scenario import Scenario

    kw = dict(controller="regressor_ilc", iterations=10, disturbance_amplitude=0.0,
              dt=dt, output_rate=100.0, plant_mass_scale=mass)
    if robot != "paper":
        kw["robot"] = robot
    return Scenario.paper().replace(**kw)


def run(args):
    from pinilc.sim.simulate import run_experiment

    robot, mass, dt = args
    t0 = time.perf_counter()
    ex = run_experiment(scenario(robot, mass, dt))
    e = np.array([tr.max_abs_e for tr in ex.trials])
    return args, ex.status, ex.message, e, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default="ur5,panda,paper")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    jobs = []
    for robot in a.robots.split(","):
        dt = 5e-5 if robot == "paper" else 1e-3
        for mass in MASSES.values():
            jobs += [(robot, mass, dt), (robot, mass, dt / 2)]
    with ProcessPoolExecutor(a.jobs) as pool:
        res = {r[0]: r for r in pool.map(run, jobs)}
    print("| robot | masses | status | max abs e_j, it. 1 -> 10 | fall (it. 1 / 10) | "
          "final e(dt) / e(dt/2) | verdict per joint |")
    print("|---|---|---|---|---|---|---|")
    for robot in a.robots.split(","):
        dt = 5e-5 if robot == "paper" else 1e-3
        for label, mass in MASSES.items():
            _, status, msg, e, wall = res[(robot, mass, dt)]
            _, status2, _, e2, _ = res[(robot, mass, dt / 2)]
            fall = e[0] / e[-1]
            half = e[-1] / e2[-1] if status2 == "ok" else np.full(e.shape[1], np.nan)
            verdict = ["5x" if f >= TARGET else
                       "floor" if FLOOR_RATIO[0] <= h <= FLOOR_RATIO[1] else "neither"
                       for f, h in zip(fall, half, strict=True)]
            ok = status == "ok" and len(e) == 10
            print(f"| {robot} | {label} | {status if ok else status + ': ' + msg[:60]} | "
                  + ", ".join(f"{x:.2g}->{y:.2g}" for x, y in zip(e[0], e[-1], strict=True))
                  + " | " + ", ".join(f"{x:.3g}" for x in fall) + " | "
                  + ", ".join(f"{x:.2f}" for x in half) + " | " + ", ".join(verdict) + " |")
            print(f"<!-- {robot} {label} wall {wall:.0f} s; {msg} -->", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
