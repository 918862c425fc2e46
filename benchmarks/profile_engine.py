"""Where the compiled engine's time goes, function by function: a perf profile of the paper's
experiment with numba's functions named.

perf cannot name JIT code by itself. This script compiles the engine in this process (in a fresh
cache directory, so that numba's libraries keep their LLVM modules), runs the paper's experiment
for ``--seconds``, then writes ``/tmp/perf-<pid>.map``: the address and size of every function
of the engine's libraries, which ``perf report`` reads to name them. Run it under perf::

    perf record -F 4000 -g -o perf.data -- python benchmarks/profile_engine.py --seconds 10
    perf report -i perf.data --no-children --sort sym --percentage relative \
        --dsos "[JIT] tid <pid>"

with the pid the script prints: the filter keeps the compiled code and drops the build (about a
minute of numba and LLVM) and Python's share of the loop. Measured 2026-12-20 (pinilc 0.1.0,
x86_64, 2 cores, Python 3.11.7, numba 0.68.1), the profile was: the driver's inlined step 13 %,
``plant_directional`` 13 %, eq. (7)'s law 12.5 % and commit 8 %, ``_try_pattern`` 8 %,
``solve_decoupled`` 7.6 %, NRT reference counts 7.3 %, libm sin / sincos 6.5 %, memmove 3 %.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time


def perf_map_lines(module) -> list[tuple[int, str]]:
    """(address, symbol) of every defined function in the libraries of ``module``'s compiled
    dispatchers, sorted by address."""
    found, seen = [], set()
    for name in dir(module):
        dispatcher = getattr(module, name)
        for cres in getattr(dispatcher, "overloads", {}).values():
            library = cres.library
            engine = library._codegen._engine
            final = getattr(library, "_final_module", None)
            if final is None:  # loaded from numba's cache: no LLVM module to read
                continue
            for fn in final.functions:
                if fn.is_declaration or fn.name in seen:
                    continue
                address = engine.get_function_address(fn.name)
                if address:
                    seen.add(fn.name)
                    found.append((address, fn.name))
    return sorted(found)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="time in the loop [s]")
    args = ap.parse_args(argv)
    os.environ["PINILC_CACHE_DIR"] = tempfile.mkdtemp(prefix="pinilc-profile-")
    from pinilc.sim.scenario import Scenario
    from pinilc.sim.simulate import run_experiment

    scenario = Scenario.paper().replace(engine="compiled")
    t0 = time.perf_counter()
    run_experiment(scenario.replace(iterations=1))
    print(f"built in {time.perf_counter() - t0:.0f} s; looping for {args.seconds:.0f} s",
          file=sys.stderr)
    t0 = time.perf_counter()
    runs = 0
    while time.perf_counter() - t0 < args.seconds:
        run_experiment(scenario)
        runs += 1
    from pinilc.sim.setup import prepare

    lines = perf_map_lines(prepare(scenario).module)  # the variant the experiment ran
    path = f"/tmp/perf-{os.getpid()}.map"
    with open(path, "w", encoding="utf-8") as f:
        for i, (address, name) in enumerate(lines):
            size = lines[i + 1][0] - address if i + 1 < len(lines) else 4096
            f.write(f"{address:x} {size:x} {name}\n")
    print(f"pid {os.getpid()}: {runs} experiments; {len(lines)} functions named in {path}",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
