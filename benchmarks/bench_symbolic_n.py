"""How far the SymPy route of the compiled engine goes in n: derivation, code size, speed.

The compiled engine evaluates M(q) and the bias C(q, q') q' + G(q) printed from a SymPy
derivation (``pinilc.model.symbolic`` for the paper's arm). For a chain of n revolute joints
with the UR5's pattern of axes (z, y, y, y, z, y, z, ...; links of 0.3 m along x, unit masses
and inertias, numeric so that only q and q' are symbols), this measures in one run, per n:

* the time to derive M (Jacobians, no simplification) and the bias (M' q' - 1/2 d(q'M q')/dq
  + G, the Christoffel form without building the n^3 symbols);
* the size of the printed code after common-subexpression elimination (lines, characters);
* numba's compile time of the printed functions and the evaluation time of M + bias per call,
  against ``pin.crba`` + ``pin.nonLinearEffects`` on the same chain built as a Pinocchio model.

It stops at ``--max-n`` or when one derivation exceeds ``--budget`` seconds. Run::

    python benchmarks/bench_symbolic_n.py [--max-n 7] [--budget 300]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin
import sympy as sp
from numba import njit

AXES = "zyyyzyz"
LINK = 0.3


def _rot(axis, q):
    c, s = sp.cos(q), sp.sin(q)
    if axis == "z":
        return sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return sp.Matrix([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def derive(n):
    """M and the bias of the chain, symbolic in q, v."""
    q = sp.symbols(f"q0:{n}", real=True)
    v = sp.symbols(f"v0:{n}", real=True)
    R = sp.eye(3)
    p = sp.zeros(3, 1)
    axes_w, origins, coms, rots = [], [], [], []
    for i in range(n):
        ax = sp.Matrix([0, 0, 1]) if AXES[i % len(AXES)] == "z" else sp.Matrix([0, 1, 0])
        R = R * _rot(AXES[i % len(AXES)], q[i])
        axes_w.append(R * ax)  # a rotation leaves its own axis fixed
        origins.append(p)
        com = p + R * sp.Matrix([LINK / 2, 0, 0])
        coms.append(com)
        rots.append(R)
        p = p + R * sp.Matrix([LINK, 0, 0])
    M = sp.zeros(n, n)
    G = sp.zeros(n, 1)
    g = sp.Matrix([0, 0, -9.81])
    inertia = sp.diag(0.01, 0.02, 0.02)
    for i in range(n):
        Jv = sp.zeros(3, n)
        Jw = sp.zeros(3, n)
        for j in range(i + 1):
            Jw[:, j] = axes_w[j]
            Jv[:, j] = axes_w[j].cross(coms[i] - origins[j])
        M += Jv.T * Jv + Jw.T * rots[i] * inertia * rots[i].T * Jw
        G -= Jv.T * g
    vv = sp.Matrix(v)
    Mdot = sp.zeros(n, n)
    for k in range(n):
        Mdot += M.diff(q[k]) * v[k]
    ke = (vv.T * M * vv)[0]
    bias = Mdot * vv - sp.Matrix([ke.diff(q[k]) / 2 for k in range(n)]) + G
    return q, v, M, bias


def to_code(q, v, M, bias):
    from sympy.printing.pycode import PythonCodePrinter

    printer = PythonCodePrinter({"fully_qualified_modules": True, "standard": "python3"})
    n = len(q)
    entries = list(M) + list(bias)
    subs, reduced = sp.cse(entries, symbols=sp.numbered_symbols("x"))
    args = ", ".join(str(s) for s in q + v)
    lines = [f"def f({args}):"]
    lines += [f"    {s} = {printer.doprint(e)}" for s, e in subs]
    lines.append("    return (" + ", ".join(printer.doprint(e) if e != 0 else "0.0"
                                           for e in reduced) + ",)")
    return "\n".join(lines), n


def pin_chain(n):
    model = pin.Model()
    parent = 0
    place = pin.SE3.Identity()
    for i in range(n):
        ax = AXES[i % len(AXES)]
        jm = pin.JointModelRZ() if ax == "z" else pin.JointModelRY()
        jid = model.addJoint(parent, jm, place, f"j{i}")
        inertia = pin.Inertia(1.0, np.array([LINK / 2, 0, 0]), np.diag([0.01, 0.02, 0.02]))
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        parent = jid
        place = pin.SE3(np.eye(3), np.array([LINK, 0.0, 0.0]))
    model.gravity.linear = np.array([0.0, 0.0, -9.81])
    return model


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=7)
    ap.add_argument("--budget", type=float, default=300.0)
    args = ap.parse_args(argv)
    print(f"{'n':>2s} {'derive [s]':>10s} {'cse [s]':>8s} {'lines':>7s} {'chars':>9s} "
          f"{'compile [s]':>11s} {'eval [us]':>9s} {'pin crba+nle [us]':>17s} {'max |diff|':>10s}")
    rng = np.random.default_rng(0)
    for n in range(2, args.max_n + 1):
        t0 = time.perf_counter()
        q, v, M, bias = derive(n)
        t1 = time.perf_counter()
        code, _ = to_code(q, v, M, bias)
        t2 = time.perf_counter()
        ns: dict = {}
        exec(compile("import math\n" + code, f"<chain{n}>", "exec"), ns)
        f = njit(ns["f"])
        x = rng.normal(size=2 * n)
        t3 = time.perf_counter()
        out = np.array(f(*x))
        t4 = time.perf_counter()
        reps = 20000
        ta = time.perf_counter()
        for _ in range(reps):
            f(*x)
        eval_us = (time.perf_counter() - ta) / reps * 1e6
        model = pin_chain(n)
        data = model.createData()
        qq, vv = x[:n].copy(), x[n:].copy()
        tb = time.perf_counter()
        for _ in range(reps):
            pin.crba(model, data, qq)
            pin.nonLinearEffects(model, data, qq, vv)
        pin_us = (time.perf_counter() - tb) / reps * 1e6
        Mp = pin.crba(model, data, qq)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        bp = pin.nonLinearEffects(model, data, qq, vv)
        diff = max(np.max(np.abs(out[:n * n].reshape(n, n) - Mp)),
                   np.max(np.abs(out[n * n:] - bp)))
        print(f"{n:2d} {t1 - t0:10.2f} {t2 - t1:8.2f} {code.count(chr(10)) + 1:7d} "
              f"{len(code):9d} {t4 - t3:11.2f} {eval_us:9.2f} {pin_us:17.2f} {diff:10.1e}",
              flush=True)
        if t2 - t0 > args.budget:
            print(f"stopped: n = {n} took {t2 - t0:.0f} s > --budget {args.budget:g} s")
            break
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
