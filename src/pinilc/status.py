"""The one status namespace of the compiled kernels: every code a law, a step, a sample or a
trial returns, each with one meaning, one name and one message, in one table (:data:`TABLE`,
code -> (name, message template), as scipy's ``MESSAGES``); :func:`message` renders a template,
and :func:`pinilc.sim.trial.status_message` fills it from a work record.

Plain integer constants: numba folds them into the compiled code, and a law (``control/``)
and the step (``sim/``) return the same numbers, so a code crosses every layer unchanged.
The solvers of :mod:`pinilc.sim.kernel.inclusion` keep their own three-valued result (solved, no
solution, singular), mapped to these in one place (:func:`pinilc.sim.kernel.implicit.failure_code`).
"""

from __future__ import annotations

import string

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

#: code -> (name, message template): the one table of the statuses. A template's fields are
#: those of :data:`FIELDS`; a law's refusal (LAW_FAILED) is written in the law's own words
#: when the law is known (:meth:`pinilc.control.base.Controller.failure_text`), else by its
#: template here
TABLE = {
    OK: ("ok", ""),
    LEFT_BOUNDS: ("left_bounds", "joint {joint} left the bounds |q| < {q_limit:g}, "
                  "|q'| < {v_limit:g} (q = {q:.3g}, q' = {v:.3g})"),
    LAW_FAILED: ("law_failed", "the law refused the step (value {value})"),
    NO_PATTERN: ("no_pattern", "implicit step failed: no sign pattern satisfies the implicit "
                 "step's inclusion (A={A}, beta={beta}, s={s}, gamma={gamma})"),
    NEWTON_FAILED: ("newton_failed", "implicit step failed: Newton's method did not converge "
                    "in {iterations} iterations (boundary layer eps={eps})"),
    SINGULAR: ("singular", "implicit step failed: float division by zero (a singular matrix)"),
    NEEDS_SYMMETRIC_GAIN: ("needs_symmetric_gain", "implicit step failed: the exact sign "
                           "inclusion needs a symmetric gain K and this law's is not (use "
                           "sign = 'tanh')"),
    UNKNOWN_LAW: ("unknown_law", "no law has kind {kind} (P.kind; the registry has "
                  "0..{last}: {laws})"),
}
#: the message of a code outside :data:`TABLE`
UNKNOWN_CODE = "unknown status code {code}"

#: name of every code (for messages, logs and tests), from :data:`TABLE`
NAMES = {code: name for code, (name, _) in TABLE.items()}
#: message template of every code, from :data:`TABLE`
MESSAGES = {code: text for code, (_, text) in TABLE.items()}
#: the fields each template takes
FIELDS = {code: tuple(f for _, f, _, _ in string.Formatter().parse(text) if f)
          for code, text in MESSAGES.items()}


def message(code, **fields) -> str:
    """The message of status ``code`` (:data:`TABLE`) with its fields (:data:`FIELDS`) filled
    in; "" for OK, :data:`UNKNOWN_CODE` for a code outside the table."""
    code = int(code)
    if code not in MESSAGES:
        return UNKNOWN_CODE.format(code=code)
    return MESSAGES[code].format(**fields)


__all__ = ["FIELDS", "LAW_FAILED", "LEFT_BOUNDS", "MESSAGES", "NAMES", "NEEDS_SYMMETRIC_GAIN",
           "NEWTON_FAILED", "NO_PATTERN", "OK", "SINGULAR", "TABLE", "UNKNOWN_CODE",
           "UNKNOWN_LAW", "message"]
