"""Build seconds of the module for every law with settings folded, and its trials against the
module for every law with nothing folded (bit for bit).

``codegen.load_engine(engine, folds=...)`` without a law (:mod:`pinilc.sim.engines.variants`,
opt-in): each module is built in a new process with an empty engine cache (``PINILC_CACHE_DIR``)
and an empty ``NUMBA_CACHE_DIR`` (wall and CPU seconds of ``build.ensure_built``), then the same
process runs two trials of 0.5 s of each case (3 coordinates x 6 laws, and the explicit scheme
where the scheme is not folded) and saves every record; the records are compared with those of
the module for every law.

Run::

    python benchmarks/bench_folds.py
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

#: the folds measured (the first: nothing folded, the reference)
FOLDS = ({}, {"use_tanh": False}, {"use_tanh": False, "implicit": True})

SCRIPT = """
import json, sys, time
import numpy as np
from pinilc.sim.engines import build, codegen
from pinilc.sim.scenario import Scenario
from pinilc.sim import setup
folds, out = json.loads(sys.argv[1]), sys.argv[2]
run = setup.prepare(Scenario.paper().replace(iterations=1))
module = codegen.load_engine(run.engine, None, folds)
run.controller.begin_experiment(run.trial.n_steps, 1)
rec, theta = run.trial.new_records()
args = run.trial_args(0.0, rec, theta)
w0, c0 = time.perf_counter(), time.process_time()
build.ensure_built(module, args, None, "run_trial")
wall, cpu = time.perf_counter() - w0, time.process_time() - c0
cases = {}
for coord in ("screw_angle", "nut_position", "direct"):
    for ctrl in ("adaptive_ilc", "pd", "pd_plus", "computed_torque", "arimoto_ilc",
                 "regressor_ilc"):
        cases[f"{coord}-{ctrl}"] = dict(coordinate=coord, controller=ctrl)
    if "implicit" not in folds:
        cases[f"{coord}-explicit"] = dict(coordinate=coord, scheme="explicit")
arrays = {}
for name, changes in cases.items():
    run = setup.prepare(Scenario.paper().replace(iterations=2, duration=0.5, **changes))
    run.controller.begin_experiment(run.trial.n_steps, 2)
    for it in range(2):
        rec, theta = run.trial.new_records()
        rec[:] = 0.0
        theta[:] = 0.0
        module.run_trial(*run.trial_args(0.3 * (-1) ** it, rec, theta))
        arrays[f"{name}-{it}-rec"], arrays[f"{name}-{it}-theta"] = rec, theta
np.savez(out, **arrays)
print(json.dumps({"variant": module.VARIANT, "wall": wall, "cpu": cpu}))
"""


def main() -> None:
    import numpy as np

    rows, arrays = [], []
    with tempfile.TemporaryDirectory() as root:
        for i, folds in enumerate(FOLDS):
            cache = Path(root) / str(i)
            env = dict(os.environ, PINILC_CACHE_DIR=str(cache),
                       NUMBA_CACHE_DIR=str(cache / "numba"))
            out = subprocess.run([sys.executable, "-c", textwrap.dedent(SCRIPT),
                                  json.dumps(folds), str(cache / "records.npz")], env=env,
                                 capture_output=True, text=True, timeout=3600)
            if out.returncode != 0:
                raise RuntimeError(out.stderr[-3000:])
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
            arrays.append(dict(np.load(cache / "records.npz")))
        ref = arrays[0]
        for row, got in zip(rows, arrays):
            same = [k for k in got if np.array_equal(got[k], ref[k], equal_nan=True)]
            print(f"{row['variant']:24s} build {row['cpu']:6.1f} s CPU ({row['wall']:6.1f} s wall);"
                  f" {len(same)} of {len(got)} record arrays bit for bit those of the module for"
                  " every law")


if __name__ == "__main__":
    main()
