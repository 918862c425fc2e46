"""Where the compiled step's time goes: the paper's experiment with the step's pieces added one
at a time, in one compiled loop and one run.

Levels (each adds to the one before; the plant is advanced by q'_d at levels 0-4 so that the
state stays on the desired motion):

0. ``step.begin`` (errors, metrics, nut coordinates), the generated dynamics, ``step.update``
1. the law (eq. (7): psi, K, tau0)
2. the free acceleration M^-1 (tau - bias) (``implicit.acceleration``)
3. M in command units and the implicit system A, beta (``mass_in_coordinate``,
   ``implicit_system``)
4. the sign inclusion, warm-started (``inclusion.solve_step``)
5. the whole step (``step.advance``: law, direction search, solve, commit; then the update)

CPU time of the calling thread, best of ``--repeat``, per step of one 4 s trial at dt = 5e-5.
The differences between levels are the pieces' costs. Run::

    python benchmarks/bench_step_parts.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import sys
import time

from numba import njit

from pinilc.control import laws, make_controller
from pinilc.sim.engines import codegen
from pinilc.sim.kernel import implicit, step
from pinilc.sim.plants.build import build_plant
from pinilc.sim.scenario import Scenario
from pinilc.sim.trial import TrialSetup

LEVELS = ("begin + dynamics + update", "+ law (eq. (7))", "+ free acceleration",
          "+ command units, A, beta", "+ sign inclusion", "whole step (advance)")


def make_loop(dynamics):
    @njit(nogil=True, error_model="numpy")
    def loop(level, S, P, W, nom, mp, m, st, table, par, nsteps):
        step.start(S, W, table)
        c = 0
        gamma = 0.0
        L = W.law  # the law's record (pinilc.sim.kernel.work.law_dtype)
        for k in range(nsteps):
            step.begin(S, W, table, k)
            dynamics(W, nom, par, par, S.needs)
            up = L.v[S.tj] >= 0.0 if S.tj >= 0 else True
            if level >= 1 and level < 5:
                gamma, code, value = laws.law(P, k, L, up, implicit.law_lam(S, up), mp, m, st,
                                              nom)
            if level >= 2 and level < 5:
                c += implicit.acceleration(S, L, W.Mx, W.bx, S.scale, implicit.gain(S, up),
                                           L.tau0, 0.0)
            if level >= 3 and level < 5:
                implicit.mass_in_coordinate(S, L, W.Mx, S.scale, implicit.gain(S, up))
                implicit.implicit_system(S, L, L.v, S.h)
            if level == 4:
                c += implicit.solve_step(S, L.sys, S.n, gamma, L.flags[0] != 0)
                for j in range(S.n):
                    L.sys.hint[j] = L.sys.pattern[j]
                L.flags[0] = 1
            if level == 5:
                if step.advance(S, P, W, k, 0.0, mp, m, st, nom) != step.OK:
                    return -1
            else:
                for j in range(S.n):
                    L.vnew[j] = L.dn[S.n + j]
            code, bad = step.update(S, W)
            if code != step.OK:
                return -1
        return c

    return loop


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    sc = Scenario.paper().replace(engine="compiled", iterations=1)
    plant = build_plant(sc)
    ctrl = make_controller(sc, plant)
    setup = TrialSetup(sc, plant, plant, ctrl)
    ctrl.begin_experiment(setup.n_steps, 1)
    ctrl.begin_trial(1)
    loop = make_loop(codegen.load_engine("compiled").dynamics)
    rec = (setup.settings.record, setup.law.record, setup.work.record,
           setup.nominal_arrays.record, ctrl.mem_prev, ctrl.mem, ctrl.state, setup.table,
           setup.par)
    t0 = time.perf_counter()
    loop(0, *rec, 10)
    print(f"compiled the loop in {time.perf_counter() - t0:.0f} s")
    n = setup.n_steps
    prev = 0.0
    for level, name in enumerate(LEVELS):
        best = float("inf")
        for _ in range(args.repeat):
            t0 = time.thread_time()
            if loop(level, *rec, n) < 0:
                print(f"level {level}: the trial failed", file=sys.stderr)
                return 1
            best = min(best, time.thread_time() - t0)
        us = best / n * 1e6
        extra = "" if level in (0, 5) else f"  (+{us - prev:.3f})"
        print(f"{level}  {name:28s} {us:7.3f} us/step{extra}")
        prev = us
    return 0


if __name__ == "__main__":
    sys.exit(main())
