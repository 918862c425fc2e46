"""Any robot on the Pinocchio or the native engine: cost per step against one bare ``pin.aba``.

For each robot (default: the paper's arm, the UR5 and the 7-DOF Panda) on the engine
``--engine`` (default ``pinocchio``: the Pinocchio callback; ``native``: the same terms
computed inside the compiled loop, :mod:`pinilc.sim.engines.native`)
and each controller (PD, eq. (7) generalised, the regressor ILC, computed torque), the CPU time
per integration step of the whole simulator (the compiled driver, the step, the law and the
Pinocchio callback: CRBA, nonLinearEffects and what the law asks of the nominal model) is
divided by the CPU time of one bare ``pin.aba`` call at a fixed state of the same robot.
Target: at most 5x on the Panda (for the plain-feedback laws, whose step calls CRBA
and nonLinearEffects only; model-based laws add their nominal terms and are printed too).

CPU times are the calling thread's (``time.thread_time``, best of ``--repeat``)::

    python benchmarks/bench_robots.py [--repeat 3] [--robots ur5 panda] [--engine native]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import run_experiment

CONTROLLERS = ("pd", "adaptive_ilc", "regressor_ilc", "computed_torque")


def best(fn, repeat):
    out = []
    for _ in range(repeat):
        t0 = time.thread_time()
        fn()
        out.append(time.thread_time() - t0)
    return min(out)


def bare_aba_us(robot, repeat, n=100_000) -> float:
    model, data = robot.model, robot.model.createData()
    q = robot.configuration(robot.reference_coordinates())
    v = np.linspace(-0.5, 0.5, robot.n)
    tau = np.linspace(1.0, 2.0, robot.n)

    def loop():
        for _ in range(n):
            pin.aba(model, data, q, v, tau)

    return best(loop, repeat) / n * 1e6


def step_us(scenario, repeat) -> float:
    """Per step: (3 trials - 1 trial) / (2 trials' steps), so that the set-up (the controller's
    base parameters, the gain normalisation, the tables) cancels."""
    run_experiment(scenario.replace(iterations=1))  # load / compile
    t3 = best(lambda: run_experiment(scenario.replace(iterations=3)), repeat)
    t1 = best(lambda: run_experiment(scenario.replace(iterations=1)), repeat)
    return (t3 - t1) / (2 * scenario.n_steps) * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--robots", nargs="+", default=["paper", "ur5", "panda"])
    ap.add_argument("--engine", choices=("pinocchio", "native"), default="pinocchio",
                    help="the engine of every run (default pinocchio)")
    args = ap.parse_args(argv)
    print(f"engine {args.engine}")
    print(f"{'robot':8s} {'n':>2s} {'aba [us]':>9s} " +
          " ".join(f"{c + ' [us]':>22s} {'x aba':>6s}" for c in CONTROLLERS))
    for name in args.robots:
        # 2 s: the regressor ILC refuses the Panda's 1 s motion (cond(Fbar) > 1e9)
        base = Scenario.paper().replace(robot=name, iterations=1, duration=2.0, dt=1e-3,
                                        engine=args.engine)
        robot = base.load_robot()
        aba = bare_aba_us(robot, args.repeat)
        cells = []
        for c in CONTROLLERS:
            us = step_us(base.replace(controller=c), args.repeat)
            cells.append(f"{us:22.2f} {us / aba:6.2f}")
        print(f"{name:8s} {robot.n:2d} {aba:9.3f} " + " ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
