"""Build time per engine variant, the first and a warm ``pinilc reproduce``, and the compiled
step against an independent numba loop of the paper's arm, in one run.

1. **Build seconds per variant**: each variant an engine module compiles for one law with the
   settings its records fix folded (:mod:`pinilc.sim.setup`, :mod:`pinilc.sim.engines.codegen`),
   and the engine module for every law, each built in a new process with an empty engine cache
   (``PINILC_CACHE_DIR``) and an empty ``NUMBA_CACHE_DIR``: wall and CPU seconds of the build
   (``build.ensure_built``), and numba's compile events per function (``--top``).
2. **``pinilc reproduce``** with an empty cache (every variant it needs built; their number and
   names read from ``build_seconds.json``) and again with that cache (warm).
3. **The compiled step** of the paper's experiment (one 4 s trial at dt = 5e-5, CPU time of the
   thread, best of ``--repeat``) on the variant and on the module for every law, against the
   independent numba loop of ``benchmarks/bench_engine.py`` (the generated M(q) and bias and a
   semi-implicit Euler step, nothing else).

Run::

    python benchmarks/bench_build.py [--repeat 3] [--skip-reproduce] [--top 8]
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
from pathlib import Path

#: the variants measured: (label, scenario changes, entry point); the laws and schemes of
#: ``pinilc reproduce`` on the paper's arm, and the sampled regime of eq. (7)
VARIANTS = (
    ("eq. (7), implicit", {}, "run_trial"),
    ("eq. (7), explicit", {"scheme": "explicit"}, "run_trial"),
    ("PD", {"controller": "pd"}, "run_trial"),
    ("PD+", {"controller": "pd_plus"}, "run_trial"),
    ("computed torque", {"controller": "computed_torque"}, "run_trial"),
    ("Arimoto ILC", {"controller": "arimoto_ilc"}, "run_trial"),
    ("eq. (7), sampled 2 kHz", {"control_rate": 2000.0}, "run_sampled"),
)

BUILD = """
import json, sys, time, collections
from numba.core import event
from pinilc.sim.engines import build, codegen
from pinilc.sim.scenario import Scenario
from pinilc.sim import setup
changes, entry, every = json.loads(sys.argv[1])
sc = Scenario.paper().replace(duration=0.01, iterations=1, **changes)
run = setup.prepare(sc)
module = codegen.load_engine(run.engine) if every else run.module
run.controller.begin_experiment(run.trial.n_steps, 1)
rec, theta = run.trial.new_records()
args = run.trial_args(0.0, rec, theta)
stack, excl = [], collections.Counter()
class Listener(event.Listener):
    def on_start(self, ev):
        f = ev.data["dispatcher"].py_func
        module = f.__module__.rsplit("_", 1)[0] if f.__module__.startswith("pinilc_") \
            else f.__module__  # a generated module without its hash
        stack.append([module + "." + f.__name__, time.process_time(), 0.0])
    def on_end(self, ev):
        name, t0, child = stack.pop()
        dt = time.process_time() - t0
        excl[name] += dt - child
        if stack:
            stack[-1][2] += dt
w0, c0 = time.perf_counter(), time.process_time()
with event.install_listener("numba:compile", Listener()):
    build.ensure_built(module, args, None, entry)
wall, cpu = time.perf_counter() - w0, time.process_time() - c0
print(json.dumps({"variant": module.VARIANT, "wall": wall, "cpu": cpu,
                  "functions": len(excl), "top": excl.most_common(12)}))
"""

STEP = """
import json, sys, time
from pinilc.sim.engines import codegen
from pinilc.sim.scenario import Scenario
from pinilc.sim import setup
repeat = int(sys.argv[1])
sc = Scenario.paper().replace(iterations=1)
run = setup.prepare(sc)
out = {}
for label, module in (("variant", run.module), ("every law", codegen.load_engine(run.engine))):
    best = float("inf")
    for _ in range(repeat + 1):  # the first call loads or compiles
        run.controller.begin_experiment(run.trial.n_steps, 1)
        rec, theta = run.trial.new_records()
        args = run.trial_args(0.0, rec, theta)
        t0 = time.thread_time()
        res = module.run_trial(*args)
        best = min(best, time.thread_time() - t0)
        assert res[0] == 0, res
    out[label] = best / run.trial.n_steps * 1e6
    out[label + " name"] = module.VARIANT
sys.path.insert(0, sys.argv[2])
from bench_engine import yardstick_us
out["independent loop"] = yardstick_us(repeat)
print(json.dumps(out))
"""


def _fresh_env(tmp: str) -> dict:
    return dict(os.environ, PINILC_CACHE_DIR=tmp, NUMBA_CACHE_DIR=str(Path(tmp) / "numba"))


def _python(script: str, *args, env=None, timeout=3600) -> dict:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(script), *args], env=env,
                         capture_output=True, text=True, timeout=timeout)
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-3000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def build_seconds(top: int) -> list[dict]:
    rows = []
    cases = [(label, changes, entry, False) for label, changes, entry in VARIANTS]
    cases.append(("every law (the module for all laws), eq. (7) implicit", {}, "run_trial", True))
    for label, changes, entry, every in cases:
        with tempfile.TemporaryDirectory() as tmp:
            r = _python(BUILD, json.dumps([changes, entry, every]), env=_fresh_env(tmp))
        r["label"], r["entry"] = label, entry
        rows.append(r)
        parts = ", ".join(f"{name} {s:.1f}" for name, s in r["top"][:top])
        print(f"{label:55s} {r['variant']:32s} {entry:12s} {r['wall']:6.1f} s wall "
              f"{r['cpu']:6.1f} s CPU  ({r['functions']} functions; {parts})", flush=True)
    return rows


def reproduce() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        env = _fresh_env(str(Path(tmp) / "cache"))
        env["PINILC_ENGINE_VARIANTS"] = "1"  # a variant per law and settings (sim/setup.py)
        times = []
        for i in range(2):
            out = Path(tmp) / f"out{i}"
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "pinilc", "reproduce", "--out", str(out),
                            "--quiet"], env=env, check=True, capture_output=True, timeout=3600)
            times.append(time.perf_counter() - t0)
        built = json.loads((Path(env["PINILC_CACHE_DIR"]) / "build_seconds.json").read_text())
    return {"first": times[0], "warm": times[1], "built": built}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--top", type=int, default=6, help="functions named per build")
    ap.add_argument("--skip-reproduce", action="store_true")
    ap.add_argument("--skip-builds", action="store_true")
    args = ap.parse_args(argv)
    print(f"pinilc bench_build, {time.strftime('%Y-%m-%d %H:%M')}, "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}", flush=True)
    if not args.skip_builds:
        build_seconds(args.top)
    here = str(Path(__file__).resolve().parent)
    with tempfile.TemporaryDirectory() as tmp:
        step = _python(STEP, str(args.repeat), here, env=_fresh_env(tmp))
    ratio = step["independent loop"] / step["variant"]
    print(f"compiled step: variant {step['variant name']} {step['variant']:.3f} us/step, "
          f"module for every law {step['every law']:.3f} us/step; independent numba loop "
          f"{step['independent loop']:.3f} us/step: the variant is {ratio:.2f}x as fast "
          "(target 8x)", flush=True)
    if not args.skip_reproduce:
        r = reproduce()
        names = ", ".join(f"{k} {v:.0f} s" for k, v in sorted(r["built"].items()))
        print(f"pinilc reproduce: first (empty cache) {r['first']:.1f} s, building "
              f"{len(r['built'])} variants ({names}); warm {r['warm']:.1f} s "
              "(targets 60 s and 25 s)", flush=True)
    print(f"load at the end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
