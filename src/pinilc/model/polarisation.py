"""C(q, v) w + G(q) from the joint-torque regressor by polarisation: the one definition.

With a = 0 the regressor gives Y(q, v, 0) pi = C(q, v) v + G(q) = Q(v) + G, Q quadratic in v.
The Christoffel form C(q, v) w = sum_jk Gamma_ijk v_k w_j, Gamma symmetric in (j, k), is a
symmetric bilinear map, so C(q, v) w = [Q(v + w) - Q(v - w)] / 4, i.e.

    Y_c(q, v, w) = [Y(q, v + w, 0) - Y(q, v - w, 0)] / 4 + Y(q, 0, 0),

exact in exact arithmetic. :func:`polarised` is this expression. Everything that forms Y_c
calls it: :func:`pinilc.model.robot.coriolis_regressor` (Pinocchio's regressor), the Pinocchio
engine's callback and the compiled engine's generated ``dynamics``
(:mod:`pinilc.sim.engines.codegen`, on its SymPy regressor), so the three cannot drift apart.
"""

from __future__ import annotations

from pinilc.jit import jit


@jit
def polarised(yp, ym, y0):
    """Y_c = (yp - ym) / 4 + y0 from yp = Y(q, v + w, 0), ym = Y(q, v - w, 0), y0 = Y(q, 0, 0):
    arrays of one shape, or floats (one entry; numba, callable from Python and from numba)."""
    return 0.25 * (yp - ym) + y0


#: the same expression evaluated by NumPy, for callers in Python with arrays (the Pinocchio
#: engine's callback, :func:`pinilc.model.robot.coriolis_regressor`): calling the numba
#: function with arrays from Python would compile an array signature in every process (2 s on
#: the first sample of a URDF robot); elementwise IEEE arithmetic without contraction gives
#: the same bits (tested)
polarised_arrays = polarised.py_func


__all__ = ["polarised", "polarised_arrays"]
