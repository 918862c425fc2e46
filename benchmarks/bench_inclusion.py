"""The sign inclusion's two methods in one run: the enumeration of the 3^n sign patterns and
the active-set method, for n = 1..9.

0 in A w - beta + s o Sgn(w) + gamma Sgn(w) |w|_1 is solved on a sequence of slowly varying
systems like an integration produces: A(t) = M(t) / h + K with an SPD M(t) that drifts by
~1e-4 per step, beta(t) sinusoidal so that components stick (w_j = 0) and slip in turn, s and
gamma fixed. Two ways of calling:

* cold: no hint (what the step does on its first step, and the tanh solver's fallback);
* warm: hinted by the previous step's pattern (the step's usual call).

Each method's CPU time per solve is the best of ``--repeat`` runs of a numba loop over the
sequence (``time.thread_time``: the machine is shared); the enumeration's cold solves at large
n run on every k-th system only (they cost up to 3^n face solves each). The last columns: the
active set's mean face solves per call (the cold start's solve of A^-1 beta not counted), the
share of steps whose pattern changed, the share of zero components, and the largest difference
between the two methods' w (relative to max|w|). ``solve_sign_inclusion`` itself uses the
enumeration for n <= ENUMERATION_MAX_N. Run::

    python benchmarks/bench_inclusion.py [--steps 4000] [--repeat 5] [--nmax 9]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from pinilc.sim.kernel.inclusion import (
    ENUMERATION_MAX_N,
    SIGN_TOL,
    SOLVED,
    active_set_sign_inclusion,
    enumerate_sign_patterns,
)
from pinilc.sim.kernel.solvers import system_record

#: the step size of the synthetic integration [s]
H = 1e-3


def sequence(n: int, steps: int, seed: int = 0):
    """(A, beta, s, gamma) of ``steps`` consecutive integration steps of an n-joint system."""
    rng = np.random.default_rng(seed + n)
    B = rng.normal(size=(n, n))
    M0 = B @ B.T / n + 0.2 * np.eye(n)
    D = rng.normal(size=(n, n))
    D = 0.5 * (D + D.T)
    K = np.diag(rng.uniform(5.0, 20.0, n))
    t = np.arange(steps) * H
    As = np.empty((steps, n, n))
    for k in range(steps):
        M = M0 + 0.05 * np.sin(2.0 * np.pi * 0.5 * t[k]) * D / np.abs(np.linalg.eigvalsh(D)).max()
        As[k] = M / H + K
    s = rng.uniform(0.5, 2.0, n)
    gamma = 0.2
    freq = rng.uniform(0.5, 2.0, n)
    phase = rng.uniform(0.0, 2.0 * np.pi, n)
    amp = 3.0 * s
    betas = amp * np.sin(2.0 * np.pi * freq * t[:, None] + phase)
    return As, betas, s, gamma


@njit(cache=False)
def _load(Y, A, beta, s):
    n = beta.shape[0]
    for i in range(n):
        for j in range(n):
            Y.A[i, j] = A[i, j]
        Y.beta[i] = beta[i]
        Y.s[i] = s[i]


@njit(cache=False)
def _run_enum(As, betas, s, gamma, warm, stride, Y, W):
    n = betas.shape[1]
    has = False
    for k in range(0, As.shape[0], stride):
        _load(Y, As[k], betas[k], s)
        code = enumerate_sign_patterns(Y, n, gamma, has, SIGN_TOL)
        if code != SOLVED:
            return -1
        for j in range(n):
            W[k, j] = Y.w[j]
            Y.hint[j] = Y.pattern[j]
        has = warm
    return 0


@njit(cache=False)
def _run_active(As, betas, s, gamma, warm, stride, Y, W, P):
    n = betas.shape[1]
    has = False
    solves = 0
    for k in range(0, As.shape[0], stride):
        _load(Y, As[k], betas[k], s)
        code, used = active_set_sign_inclusion(Y, n, gamma, has, SIGN_TOL)
        if code != SOLVED:
            return -1
        solves += used
        for j in range(n):
            W[k, j] = Y.w[j]
            P[k, j] = Y.pattern[j]
            Y.hint[j] = Y.pattern[j]
        has = warm
    return solves


def timed(fn, repeat):
    best = np.inf
    out = None
    for _ in range(repeat):
        t0 = time.thread_time()
        out = fn()
        best = min(best, time.thread_time() - t0)
    return best, out


def measure(n, steps, repeat):
    As, betas, s, gamma = sequence(n, steps)
    Y = system_record(np.zeros((n, n)))[0]
    W_e, W_a = np.zeros((steps, n)), np.zeros((steps, n))
    P = np.zeros((steps, n), np.int64)
    row = {"n": n}
    cold_stride = max(1, 3 ** n // 200)  # the enumeration's cold solves: <= ~steps * 200 / 3^n
    for mode, warm in (("cold", False), ("warm", True)):
        stride = cold_stride if not warm else 1
        calls = len(range(0, steps, stride))
        te, code = timed(lambda warm=warm, stride=stride: _run_enum(
            As, betas, s, gamma, warm, stride, Y, W_e), repeat)
        assert code == 0, f"n={n}: the enumeration failed"
        ta, solves = timed(lambda warm=warm: _run_active(
            As, betas, s, gamma, warm, 1, Y, W_a, P), repeat)
        assert solves > 0, f"n={n}: the active set failed"
        rows = slice(0, steps, stride)
        diff = np.abs(W_a[rows] - W_e[rows]).max() / max(1.0, np.abs(W_e[rows]).max())
        row[mode] = (te / calls * 1e6, ta / steps * 1e6, solves / steps, diff)
    row["changes"] = float(np.mean(np.any(P[1:] != P[:-1], axis=1)))
    row["zeros"] = float(np.mean(P == 0))
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--nmax", type=int, default=9)
    args = ap.parse_args(argv)
    for n in (1, 4):  # compile both drivers (any n: one specialisation)
        measure(n, 10, 1)
    print(f"sign inclusion, {args.steps} slowly varying systems per n (dt = {H} s), "
          f"CPU us per solve, best of {args.repeat}; solve_sign_inclusion enumerates for "
          f"n <= {ENUMERATION_MAX_N}")
    head = ("   n | cold: enum   active  ratio solves | warm: enum   active  ratio solves | "
            "changed zeros | max|dw|")
    print(head)
    print("-" * len(head))
    for n in range(1, args.nmax + 1):
        r = measure(n, args.steps, args.repeat)
        ce, ca, cs, cd = r["cold"]
        we, wa, wsv, wd = r["warm"]
        print(f"{n:4d} | {ce:10.3f} {ca:8.3f} {ce / ca:6.1f} {cs:6.2f} | {we:10.3f} {wa:8.3f} "
              f"{we / wa:6.2f} {wsv:6.2f} | {r['changes']:7.3f} {r['zeros']:5.2f} | "
              f"{max(cd, wd):.1e}", flush=True)


if __name__ == "__main__":
    main()
