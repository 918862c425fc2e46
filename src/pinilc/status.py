"""The one status namespace of the compiled kernels: every code a law, a step, a sample or a
trial returns, each with one meaning (and one message, written by :mod:`pinilc.sim.trial`).

Plain integer constants: numba folds them into the compiled code, and a law (``control/``)
and the step (``sim/``) return the same numbers, so a code crosses every layer unchanged.
The solvers of :mod:`pinilc.sim.inclusion` keep their own three-valued result (solved, no
solution, singular), mapped to these in one place (:func:`pinilc.sim.implicit.failure_code`).
"""

from __future__ import annotations

#: the step, sample or law succeeded
OK = 0
#: |q_j| >= q_limit or |q'_j| >= v_limit or a non-finite state
LEFT_BOUNDS = 1
#: the law refused its numbers (eq. (7): the switching gain theta_5 < 0)
LAW_FAILED = 2
#: no sign pattern solves the implicit inclusion
NO_PATTERN = 3
#: Newton's method did not converge (the tanh boundary layer)
NEWTON_FAILED = 4
#: a zero determinant (Python would divide by zero)
SINGULAR = 5
#: the exact sign inclusion needs a symmetric K, and the law's is not
NEEDS_SYMMETRIC_GAIN = 6
#: the law record's ``kind`` names no registered law
UNKNOWN_LAW = 7

#: name of every code (for messages, logs and tests)
NAMES = {OK: "ok", LEFT_BOUNDS: "left_bounds", LAW_FAILED: "law_failed",
         NO_PATTERN: "no_pattern", NEWTON_FAILED: "newton_failed", SINGULAR: "singular",
         NEEDS_SYMMETRIC_GAIN: "needs_symmetric_gain", UNKNOWN_LAW: "unknown_law"}

__all__ = ["LAW_FAILED", "LEFT_BOUNDS", "NAMES", "NEEDS_SYMMETRIC_GAIN", "NEWTON_FAILED",
           "NO_PATTERN", "OK", "SINGULAR", "UNKNOWN_LAW"]
