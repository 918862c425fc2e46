"""Both engines of the one simulator, in one run: cost per step, ratios, build and warm start.

Measured on ``Scenario.paper()`` (the paper's experiment: 5 trials of 4 s at dt = 5e-5):

1. CPU time per integration step of the Pinocchio engine against one bare ``pin.aba`` call
   (target: at most 5x), and of the compiled engine (target: no slower than the hand-specialised
   3-joint kernel's 0.073 us/step, printed for comparison);
2. the compiled engine against its own dynamics alone: a numba loop that evaluates the generated
   M(q) and bias and does a symplectic Euler step, nothing else (the yardstick);
3. the first build in a fresh cache directory (SymPy code generation, numba compilation of both
   drivers) and a warm start in a second process (numba's cache hits and misses);
4. optionally (``--reproduce``) the wall time of the whole ``pinilc reproduce`` (target < 45 s).

CPU times are the calling thread's (``time.thread_time``, best of ``--repeat``): the machine is
shared. Run::

    python benchmarks/bench_engine.py [--repeat 5] [--reproduce] [--skip-cold]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time

import numpy as np
import pinocchio as pin
from numba import njit

from pinilc.model.arm import Arm
from pinilc.sim.engines import cache, codegen
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import run_experiment

#: the hand-specialised 3-joint kernel's cost per step, an earlier design of the compiled engine
PREVIOUS_COMPILED_US = 0.073


def best(fn, repeat):
    out = []
    for _ in range(repeat):
        t0 = time.thread_time()
        fn()
        out.append(time.thread_time() - t0)
    return min(out)


def bare_aba_us(repeat) -> float:
    arm = Arm.paper()
    model, data = arm.model, arm.model.createData()
    q, v, tau = np.array([0.01, 0.2, 0.3]), np.array([0.1, 1.0, -1.0]), np.array([20., 1., 1.])
    n = 200_000

    def loop():
        for _ in range(n):
            pin.aba(model, data, q, v, tau)

    return best(loop, repeat) / n * 1e6


def yardstick_us(repeat) -> float:
    eng = codegen.load_engine("compiled")
    mm, bb = eng.mass_matrix, eng.bias
    p = Arm.paper().parameters
    par = np.array([p.m1, p.m2, p.m3, p.l1, p.l2, p.g])

    @njit(nogil=True, error_model="numpy")
    def integrate(n, h, par):
        q1, q2, q3, v1, v2, v3 = 0.0, 0.0, 1.0, 0.1, 6.0, 0.0
        for _ in range(n):
            M = mm(q1, q2, q3, par[0], par[1], par[2], par[3], par[4], par[5])
            b = bb(q1, q2, q3, v1, v2, v3, par[0], par[1], par[2], par[3], par[4], par[5])
            a1 = (25.0 - b[0]) / M[0][0]
            det = M[1][1] * M[2][2] - M[1][2] * M[2][1]
            a2 = ((1.0 - b[1]) * M[2][2] - M[1][2] * (1.0 - b[2])) / det
            a3 = (M[1][1] * (1.0 - b[2]) - M[2][1] * (1.0 - b[1])) / det
            v1 += h * a1
            v2 += h * a2
            v3 += h * a3
            q1 += h * v1
            q2 += h * v2
            q3 += h * v3
        return q1 + q2 + q3

    n = 2_000_000
    integrate(10, 5e-5, par)
    return best(lambda: integrate(n, 5e-5, par), repeat) / n * 1e6


def engine_us(engine, repeat) -> tuple[float, object]:
    sc = Scenario.paper().replace(engine=engine)
    run_experiment(sc.replace(iterations=1, duration=0.01))  # load / compile
    holder = {}

    def run():
        holder["exp"] = run_experiment(sc)

    t = best(run, repeat)
    steps = sc.iterations * int(round(sc.duration / sc.dt))
    return t / steps * 1e6, holder["exp"]


COLD = """
import json, time
t0 = time.perf_counter()
from pinilc.sim.engines import codegen
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import run_experiment
s = Scenario.paper().replace(iterations=1, duration=0.01)
run_experiment(s.replace(engine="compiled"))
t1 = time.perf_counter()
run_experiment(s.replace(engine="pinocchio"))
t2 = time.perf_counter()
from pinilc.sim.setup import prepare
st = [prepare(s.replace(engine=e)).module.run_trial.stats for e in ("compiled", "pinocchio")]
print(json.dumps({"compiled_s": t1 - t0, "pinocchio_s": t2 - t1,
                  "hits": sum(sum(x.cache_hits.values()) for x in st),
                  "misses": sum(sum(x.cache_misses.values()) for x in st)}))
"""


def cold_and_warm() -> tuple[dict, dict]:
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, **{cache.CACHE_ENV: tmp})
        runs = []
        for _ in range(2):
            out = subprocess.run([sys.executable, "-c", textwrap.dedent(COLD)], env=env,
                                 capture_output=True, text=True, check=True, timeout=3600)
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    return runs[0], runs[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--reproduce", action="store_true", help="also time `pinilc reproduce`")
    ap.add_argument("--skip-cold", action="store_true", help="skip the fresh-cache build")
    args = ap.parse_args(argv)
    aba = bare_aba_us(args.repeat)
    pin_us, pin_exp = engine_us("pinocchio", max(1, args.repeat // 2))
    comp_us, comp_exp = engine_us("compiled", args.repeat)
    yard = yardstick_us(args.repeat)
    dev = max(float(np.max(np.abs(a.max_abs_e - b.max_abs_e) / np.abs(a.max_abs_e)))
              for a, b in zip(pin_exp.trials, comp_exp.trials))
    print(f"bare pin.aba                      {aba:8.3f} us")
    print(f"Pinocchio engine per step         {pin_us:8.3f} us = {pin_us / aba:5.2f} x pin.aba "
          "(target <= 5x)")
    ratio = comp_us / PREVIOUS_COMPILED_US
    print(f"compiled engine per step          {comp_us:8.3f} us = {ratio:5.2f}"
          f" x the previous {PREVIOUS_COMPILED_US} us (target <= 1x)")
    print(f"generated dynamics + Euler alone  {yard:8.3f} us; compiled engine = "
          f"{comp_us / yard:5.1f} x that")
    print(f"Pinocchio / compiled              {pin_us / comp_us:8.1f} x")
    print(f"engines' max|e| per iteration agree to {dev:.1e} relative")
    if not args.skip_cold:
        cold, warm = cold_and_warm()
        print(f"fresh cache: compiled engine first run {cold['compiled_s']:.1f} s, Pinocchio "
              f"engine {cold['pinocchio_s']:.1f} s; warm start {warm['compiled_s']:.2f} s + "
              f"{warm['pinocchio_s']:.2f} s ({warm['hits']} cache hits, {warm['misses']} misses)")
    if args.reproduce:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run(["pinilc", "reproduce", "--out", tmp, "--quiet"], check=True)
            print(f"pinilc reproduce                  {time.perf_counter() - t0:8.1f} s "
                  "(target < 45 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
