"""NumPy records for the compiled step: one-element structured arrays with named fields.

numba passes a record by pointer and reads its fields (scalars and fixed-size nested arrays)
by name with no reference counting; the Python side reads and writes the same memory through
views. The step's settings and work arrays (:mod:`pinilc.sim.kernel.step`) and the laws' parameters
(:mod:`pinilc.control.base`) are such records.

Every per-joint field is :func:`width` wide (at least :data:`WIDTH` entries): an arm of n <=
WIDTH joints has the same layout, so numba compiles each engine *once* for every such arm (the
kernels loop over the record's ``n``, a value). A dtype built by :class:`Fields`
carries each field's logical shape (n entries) in its metadata, and :class:`Record` views show
exactly that part.
"""

from __future__ import annotations

import numpy as np

#: the smallest width of a per-joint field (arms of up to WIDTH joints share one layout)
WIDTH = 8


def width(n: int) -> int:
    """The per-joint width of the records of an n-joint arm."""
    return max(int(n), WIDTH)


class Fields:
    """A dtype under construction: fields with a logical shape (what Python sees) and a
    physical one (what numba compiles against; default the logical)."""

    def __init__(self):
        self.items: list[tuple] = []
        self.logical: dict[str, tuple[int, ...]] = {}

    def add(self, name: str, kind, logical: tuple[int, ...] = (),
            physical: tuple[int, ...] | None = None) -> Fields:
        physical = tuple(logical) if physical is None else tuple(physical)
        self.items.append((name, kind, physical) if physical else (name, kind))
        if tuple(logical) != physical:
            self.logical[name] = tuple(logical)
        return self

    def dtype(self) -> np.dtype:
        return np.dtype(self.items, metadata={"logical": dict(self.logical)})


def logical_shape(dtype: np.dtype, name: str):
    """The logical shape of field ``name`` (None: the whole field)."""
    meta = dtype.metadata or {}
    return meta.get("logical", {}).get(name)


class Record:
    """A one-element NumPy structured array: ``.record`` goes to numba, attributes are views.

    ``Record(dtype, **values)`` fills the named fields (a nested record's from a dict);
    ``rec.q`` is a writable view of field ``q`` (its logical part: n entries of a per-joint
    field), so the Python side reads and writes the very memory the compiled loop uses. A
    nested record's field is a :class:`Record` on the same memory (``rec.law.q``); assigning
    a scalar field (``rec.diag.k_ctrl = 3``) writes the record.
    """

    def __init__(self, dtype, **values):
        object.__setattr__(self, "buffer", np.zeros(1, dtype=dtype))
        self._fill(values)

    @classmethod
    def view(cls, buffer) -> Record:
        """The record of the one-element structured array ``buffer`` (no copy)."""
        rec = cls.__new__(cls)
        object.__setattr__(rec, "buffer", buffer)
        return rec

    def _fill(self, values) -> None:
        for key, value in values.items():
            kind = self.buffer.dtype[key]
            if kind.names is not None:
                getattr(self, key)._fill(dict(value))
            elif kind.shape:
                getattr(self, key)[...] = value
            else:
                self.buffer[key][0] = value

    @property
    def record(self):
        return self.buffer[0]

    def __getattr__(self, name):
        try:
            view = self.buffer[name]
        except (KeyError, ValueError) as e:
            raise AttributeError(name) from e
        if view.dtype.names is not None:
            return Record.view(view)
        view = view[0]
        shape = logical_shape(self.buffer.dtype, name)
        if shape is not None:
            view = view[tuple(slice(0, k) for k in shape)]
        return view

    def __setattr__(self, name, value):
        names = self.buffer.dtype.names or ()
        if name not in names:
            raise AttributeError(f"no field {name!r} (fields: {', '.join(names)})")
        kind = self.buffer.dtype[name]
        if kind.names is not None:
            getattr(self, name)._fill(dict(value))
        elif kind.shape:
            getattr(self, name)[...] = value
        else:
            self.buffer[name][0] = value


__all__ = ["Fields", "Record", "WIDTH", "logical_shape", "width"]
