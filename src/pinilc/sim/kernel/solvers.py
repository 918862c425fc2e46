"""The implicit step's solvers (:mod:`pinilc.sim.kernel.inclusion`) called from Python: NumPy arrays
in, arrays out, an exception where the compiled solver returns a failure status. For tests,
notebooks and benchmarks; nothing the engines compile imports this module, so editing it does
not rebuild them.
"""

from __future__ import annotations

import numpy as np

from pinilc.records import WIDTH
from pinilc.sim.kernel.inclusion import (
    NO_SOLUTION,
    SIGN_TOL,
    SINGULAR,
    TANH_MAX_ITER,
    TANH_TOL,
    solve_decoupled,
    solve_linear,
    solve_sign_inclusion,
    solve_tanh_equation,
    system_dtype,
)


def record_width(n: int) -> int:
    """The width of the system record of an n x n problem: the engines' width
    (:data:`pinilc.records.WIDTH`, 8) up to 8, else the next power of two. The width is part of
    numba's type, so every problem up to 8 (and each band 9-16, 17-32, ...) runs on one
    compiled copy of the solvers instead of one per n (each is 10-20 s of compiling)."""
    n = max(1, int(n))
    return max(WIDTH, 1 << (n - 1).bit_length())


def system_record(A, beta=None, s=None, hint=None, w0=None):
    """A system record (:func:`system_dtype`, :func:`record_width` wide) filled from NumPy
    arrays, for calls from Python: returns the one-element buffer (pass ``buf[0]`` to a
    solver, with the problem's n)."""
    A = np.ascontiguousarray(A, dtype=float)
    n = A.shape[0]
    buf = np.zeros(1, dtype=system_dtype(record_width(n)))
    Y = buf[0]
    Y["A"][:n, :n] = A
    for name, value in (("beta", beta), ("s", s), ("w0", w0)):
        if value is not None:
            Y[name][:n] = np.asarray(value, dtype=float)
    if hint is not None:
        Y["hint"][:n] = np.asarray(hint, dtype=np.int64)
    return buf


class InclusionError(ArithmeticError):
    """The step's algebraic problem has no solution the solver can find."""


def sign_inclusion(A, beta, s, gamma, hint=None, tol=SIGN_TOL):
    """:func:`solve_sign_inclusion` from Python: returns ``(w, sigma, pattern)`` as arrays, or
    raises :class:`InclusionError` (no pattern fits) or ``ZeroDivisionError`` (singular)."""
    n = np.shape(A)[0]
    buf = system_record(A, beta, s, hint)
    code = solve_sign_inclusion(buf[0], n, float(gamma), hint is not None, tol)
    if code == NO_SOLUTION:
        raise InclusionError("no sign pattern satisfies the implicit step's inclusion")
    if code == SINGULAR:
        raise ZeroDivisionError("a singular system in the sign inclusion")
    Y = buf[0]
    return Y["w"][:n].copy(), Y["sigma"][:n].copy(), Y["pattern"][:n].copy()


def tanh_equation(A, beta, s, gamma, eps, w0=None):
    """:func:`solve_tanh_equation` from Python: returns ``(w, sigma)`` or raises."""
    n = np.shape(A)[0]
    buf = system_record(A, beta, s, w0=np.zeros(n) if w0 is None else w0)
    code = solve_tanh_equation(buf[0], n, float(gamma), float(eps), TANH_TOL, TANH_MAX_ITER,
                               SIGN_TOL)
    if code == NO_SOLUTION:
        raise InclusionError(f"Newton's method did not converge (eps={eps})")
    if code == SINGULAR:
        raise ZeroDivisionError("a singular Jacobian in the tanh equation")
    Y = buf[0]
    return Y["w"][:n].copy(), Y["sigma"][:n].copy()


def linear_solve(A, b):
    """:func:`solve_linear` from Python: x with A x = b, or ``ZeroDivisionError``."""
    A = np.ascontiguousarray(A, dtype=float)
    n = A.shape[0]
    x = np.zeros(n)
    if not solve_linear(A, np.ascontiguousarray(b, dtype=float), n, x, np.zeros((n, n + 1))):
        raise ZeroDivisionError("a singular matrix")
    return x


def decoupled_solve(M, r):
    """:func:`solve_decoupled` from Python: x with M x = r, or ``ZeroDivisionError``."""
    n = np.shape(M)[0]
    buf = system_record(M, r)
    if not solve_decoupled(buf[0], n):
        raise ZeroDivisionError("a singular block")
    return buf[0]["w"][:n].copy()


__all__ = ["InclusionError", "decoupled_solve", "linear_solve", "record_width", "sign_inclusion",
           "system_record", "tanh_equation"]
