"""Small checks shared by the parameter objects and the numerical interfaces."""

from __future__ import annotations

import math

import numpy as np

from pinilc.errors import InvalidParameterError, ShapeError


def check_real(name: str, value, *, context: str = "") -> float:
    """Return ``value`` as a finite float or raise naming ``name``.

    Strings and booleans are refused even where ``float()`` would accept them (``"5"``,
    ``True``): a number given as text is a mistake the caller should see.
    """
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise InvalidParameterError(name, value, "a finite real number (not text or a bool)",
                                    context)
    try:
        x = float(value)
    except (TypeError, ValueError) as e:
        raise InvalidParameterError(name, value, "a finite real number", context) from e
    if isinstance(value, bool) or not math.isfinite(x):
        raise InvalidParameterError(name, value, "a finite real number", context)
    return x


def check_positive(name: str, value, *, unit: str = "", context: str = "") -> float:
    """Finite and strictly positive."""
    x = check_real(name, value, context=context)
    if x <= 0.0:
        raise InvalidParameterError(name, value, f"a finite number > 0{' ' + unit if unit else ''}",
                                    context)
    return x


def check_nonnegative(name: str, value, *, unit: str = "", context: str = "") -> float:
    """Finite and >= 0."""
    x = check_real(name, value, context=context)
    if x < 0.0:
        suffix = f" {unit}" if unit else ""
        raise InvalidParameterError(name, value, f"a finite number >= 0{suffix}", context)
    return x


def check_open_interval(name: str, value, low: float, high: float, *, unit: str = "",
                        context: str = "") -> float:
    """Finite and strictly inside (low, high)."""
    x = check_real(name, value, context=context)
    if not (low < x < high):
        suffix = f" {unit}" if unit else ""
        raise InvalidParameterError(name, value,
                                    f"a number in the open interval ({low}, {high}){suffix}",
                                    context)
    return x


def check_choice(name: str, value, choices, *, context: str = ""):
    """``value`` must be one of ``choices``."""
    if value not in choices:
        raise InvalidParameterError(name, value, "one of " + ", ".join(repr(c) for c in choices),
                                    context)
    return value


def nonnegative_vector(name: str, value, n: int, *, context: str = "") -> np.ndarray:
    """:func:`as_vector` whose entries are all >= 0, or an error naming ``name``."""
    a = as_vector(name, value, n)
    if np.any(a < 0.0):
        raise InvalidParameterError(name, a.tolist(), "numbers >= 0", context)
    return a


def as_vector(name: str, value, n: int) -> np.ndarray:
    """A finite float vector of length ``n`` (copied), or a :class:`ShapeError` naming ``name``."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ShapeError(name, value, f"a real vector of shape ({n},)") from e
    if a.shape != (n,):
        raise ShapeError(name, f"array of shape {a.shape}", f"a real vector of shape ({n},)")
    if not np.all(np.isfinite(a)):
        raise ShapeError(name, a.tolist(), "finite numbers only (no NaN or inf)")
    return a
