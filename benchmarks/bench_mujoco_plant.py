"""The MuJoCo plant's cost per step: ``advance(u, 1)`` and ``advance(u, N) / N`` against one bare
``mujoco.mj_step`` of the same model.

For each robot (default: the paper's arm, the UR5, the Panda) the plant is built from its
scenario (timestep ``dt`` = 50 us, ``implicitfast``); the paper's arm holds a torque inside the
self-locking band (the friction branch, the nut held) under a disturbance, the others zero
torque from rest. CPU times are the calling thread's (``time.thread_time``, best of
``--repeat``)::

    python benchmarks/bench_mujoco_plant.py [--repeat 5] [--steps 4000] [--robots ur5 panda]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from pinilc.sim.plants.mujoco_plant import MujocoPlant
from pinilc.sim.scenario import Scenario


def best(fn, repeat):
    out = []
    for _ in range(repeat):
        t0 = time.thread_time()
        fn()
        out.append(time.thread_time() - t0)
    return min(out)


def measure(robot: str, repeat: int, steps: int) -> dict:
    keys = {} if robot == "paper" else {"robot": robot}
    plant = MujocoPlant.from_scenario(Scenario(**keys))
    u = np.zeros(plant.n)
    dm = 0.0
    if robot == "paper":
        u[0], dm = 0.34, 0.01  # inside the band: the nut held by MuJoCo's frictionloss
    zero = np.zeros(plant.n)
    model, data = plant.model, plant.data

    def bare():
        plant.reset(zero, zero, dm)
        for _ in range(steps):
            mujoco.mj_step(model, data)

    def one():
        plant.reset(zero, zero, dm)
        for _ in range(steps):
            plant.advance(u, 1)

    def held():
        plant.reset(zero, zero, dm)
        plant.advance(u, steps)

    us = {name: 1e6 * best(fn, repeat) / steps
          for name, fn in (("mj_step", bare), ("advance1", one), ("advanceN", held))}
    us["n"] = plant.n
    return us


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--robots", nargs="+", default=["paper", "ur5", "panda"])
    args = parser.parse_args(argv)
    print(f"{'robot':8} {'n':>2} {'mj_step':>9} {'advance(u,1)':>13} {'advance(u,N)/N':>15}"
          "   [us per step]")
    for robot in args.robots:
        r = measure(robot, args.repeat, args.steps)
        print(f"{robot:8} {r['n']:2d} {r['mj_step']:9.2f} {r['advance1']:13.2f} "
              f"{r['advanceN']:15.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
