"""The numba compilation options of every function of the step (one place).

``nogil``: the engines may run in threads; ``error_model="numpy"``: IEEE division (x / 0 ->
inf) where Python would raise -- the solvers test their determinants themselves and report a
status instead. ``cache`` is off here: the engines compile these functions into their own
cached entry points (:mod:`pinilc.sim.engines.build`), whose cache key covers this source.
"""

from __future__ import annotations

from numba import njit

jit = njit(nogil=True, error_model="numpy", cache=False)

#: the same, inlined into the caller at numba's IR level: for the step's functions that take
#: the work arrays (a call boundary costs a reference-count operation per array passed). Every
#: inlined copy is typed and optimised again, so a function that takes records only (the
#: solvers' internals) is a plain call instead: that halved the solvers' share of the compiled
#: engine's build (112 s -> 72 s in all, measured with numba's compile events), at no measured
#: cost per step
jit_inline = njit(nogil=True, error_model="numpy", cache=False, inline="always")

__all__ = ["jit", "jit_inline"]
