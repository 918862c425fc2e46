"""Exceptions of pinilc.

Every error the package raises on purpose derives from :class:`PinilcError`.
Bad input raises :class:`InvalidParameterError` (also a :class:`ValueError`), whose
message names the parameter, the value received and what is allowed. An output location that
cannot be used raises :class:`OutputError` (also an :class:`OSError`), work that cannot fit the
machine :class:`ResourceLimitError`, a damaged or foreign result :class:`ResultFormatError`.
"""

from __future__ import annotations


class PinilcError(Exception):
    """Base class of all pinilc errors.

    Every pinilc error pickles (a worker process's error reaches the parent whole: the
    constructors take other arguments than the message, which plain exceptions would pass
    again on unpickling)."""

    def __reduce__(self):
        return _rebuild, (type(self), self.args, self.__dict__.copy())


def _rebuild(cls, args, state):
    """The unpickled error: its message arguments and attributes, no constructor call."""
    error = cls.__new__(cls, *args)
    error.args = args
    error.__dict__.update(state)
    return error


class InvalidParameterError(PinilcError, ValueError):
    """A parameter, argument or setting has a value outside what is allowed.

    Attributes
    ----------
    name : str
        Name of the offending parameter (as the user spelled it).
    value : object
        The value received.
    allowed : str
        Human-readable description of the valid values.
    """

    def __init__(self, name: str, value: object, allowed: str, context: str = ""):
        self.name = name
        self.value = value
        self.allowed = allowed
        where = f"{context}: " if context else ""
        super().__init__(f"{where}`{name}` = {value!r} is invalid; allowed: {allowed}")


class ShapeError(InvalidParameterError):
    """An array argument has the wrong shape or holds non-finite numbers."""


class ModelError(PinilcError, ValueError):
    """A robot description (URDF) cannot be read or lacks what pinilc needs."""

    def __init__(self, source: str, problem: str):
        self.source = source
        self.problem = problem
        super().__init__(f"{source}: {problem}")


class ScenarioError(InvalidParameterError):
    """A scenario file or override has an unknown key, a wrong type or a bad value."""


class SimulationError(PinilcError, RuntimeError):
    """A simulation cannot go on: the plant's state or accelerations left the finite numbers.

    Attributes
    ----------
    source : str
        The simulator.
    problem : str
        What happened, and when.
    """

    def __init__(self, source: str, problem: str):
        self.source = source
        self.problem = problem
        super().__init__(f"{source}: {problem}")


class ResultFormatError(PinilcError, ValueError):
    """A file or directory is not a pinilc result, or is incomplete or damaged."""


class OutputError(PinilcError, OSError):
    """An output location cannot be used: it is a file, lies under a file, is not writable,
    holds files pinilc did not write, or the disk filled up while writing.

    Attributes
    ----------
    path : str
        The location, as given.
    problem : str
        What is wrong, and how to proceed.
    """

    def __init__(self, path, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __str__(self) -> str:  # OSError's own __str__ would show the args tuple
        return f"{self.path}: {self.problem}"


class ResourceLimitError(PinilcError, ValueError):
    """Work refused before it starts because its estimated memory, run time or size exceeds
    a limit (see :mod:`pinilc.sim.budget`).

    Attributes
    ----------
    what : str
        The work refused (a scenario, a sweep, a grid argument).
    quantity : str
        "memory", "run time" or "size" (of a sweep).
    estimate, limit : str
        The estimate and the limit, as text with units.
    """

    def __init__(self, what: str, quantity: str, estimate: str, limit: str, advice: str):
        self.what = what
        self.quantity = quantity
        self.estimate = estimate
        self.limit = limit
        self.advice = advice
        super().__init__(f"{what}: estimated {quantity} {estimate} exceeds the limit {limit}; "
                         f"{advice}")


class OptionalDependencyError(PinilcError, ImportError):
    """An optional dependency (extra) is needed but not installed."""

    def __init__(self, package: str, extra: str, purpose: str):
        self.package = package
        self.extra = extra
        super().__init__(
            f"{purpose} needs the optional package `{package}`; "
            f"install it with: pip install 'pinilc[{extra}]'"
        )
