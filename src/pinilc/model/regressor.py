"""Base (identifiable) inertial parameters from a joint-torque regressor.

The dynamics of eq. (1) are linear in the inertial parameters pi (10 per body):
tau = Y(q, v, a) pi. Many columns of Y vanish or are linear combinations of others, so only
``rank`` combinations of pi -- the base parameters -- act on the motion. The paper's eq. (2)
(``G + C qd' = psi zeta``) is such a linear-in-parameters form, and its zeta must therefore
be made of base parameters (see :func:`arm_base_parameters_closed_form`).

Pinocchio has no base-parameter function; :func:`base_parameters` computes them numerically
for any regressor callable: stack Y over random states, the rank from the singular values,
the independent columns from a QR decomposition with column pivoting
(``scipy.linalg.qr(..., pivoting=True)``), and the matrix K with
``base = pi[independent] + K @ pi[dependent]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.linalg

from pinilc.errors import InvalidParameterError, ShapeError
from pinilc.model.parameters import ArmParameters
from pinilc.validation import check_choice, check_positive

#: Largest denominator of the simple fractions K's entries are snapped to.
MAX_DENOMINATOR = 12


@dataclass(frozen=True)
class BaseParameters:
    """Base parameters of a regressor: ``base = pi[independent] + K @ pi[dependent]``.

    Attributes
    ----------
    rank : int
        Number of base parameters (numerical rank of the stacked regressor).
    independent : tuple of int
        Indices into pi of the parameters kept, one per base parameter, ascending.
    dependent : tuple of int
        The other indices, ascending; each is either regrouped into base parameters or has
        no effect on the dynamics (a zero column of K).
    K : numpy.ndarray, shape (rank, len(dependent))
        Regrouping coefficients (kinematic constants such as l1 or l1^2); entries within the
        tolerance of 0 or of a simple fraction are set to exactly that.
    names : tuple of str
        Human-readable base parameters, e.g. ``'rear_arm.Izz + 0.1225*forearm.m'``.
    parameter_names : tuple of str
        Names of all the entries of pi.
    singular_values : numpy.ndarray
        Singular values of the (column-scaled) stacked regressor, descending.
    """

    rank: int
    independent: tuple[int, ...]
    dependent: tuple[int, ...]
    K: np.ndarray
    names: tuple[str, ...]
    parameter_names: tuple[str, ...]
    singular_values: np.ndarray

    @property
    def n_parameters(self) -> int:
        """Length of the full parameter vector pi."""
        return len(self.independent) + len(self.dependent)

    @property
    def unidentifiable(self) -> tuple[int, ...]:
        """Indices of the parameters that do not affect the dynamics at all."""
        zero = ~np.any(self.K != 0.0, axis=0)
        return tuple(d for d, z in zip(self.dependent, zero, strict=True) if z)

    @property
    def base_matrix(self) -> np.ndarray:
        """Matrix B, shape (rank, n_parameters), with ``project(pi) == B @ pi``."""
        b = np.zeros((self.rank, self.n_parameters))
        b[np.arange(self.rank), list(self.independent)] = 1.0
        if self.dependent:
            b[:, list(self.dependent)] = self.K
        return b

    def project(self, pi) -> np.ndarray:
        """Base-parameter values of a full parameter vector.

        Parameters
        ----------
        pi : array_like, shape (n_parameters,)
            Inertial parameters (units per entry: kg, kg m, kg m^2).

        Returns
        -------
        numpy.ndarray, shape (rank,)
            ``pi[independent] + K @ pi[dependent]``.
        """
        n = self.n_parameters
        try:
            p = np.asarray(pi, dtype=float)
        except (TypeError, ValueError) as e:
            raise ShapeError("pi", pi, f"a real vector of shape ({n},)") from e
        if p.shape != (n,):
            raise ShapeError("pi", f"array of shape {p.shape}", f"a real vector of shape ({n},)")
        return p[list(self.independent)] + self.K @ p[list(self.dependent)]

    def reduced_regressor(self, Y) -> np.ndarray:
        """The columns of a regressor that multiply the base parameters.

        ``Y @ pi == reduced_regressor(Y) @ project(pi)`` for every pi (to rounding).

        Parameters
        ----------
        Y : array_like, shape (..., n_parameters)
            A regressor or a stack of them.
        """
        Y = np.asarray(Y, dtype=float)
        if Y.ndim < 1 or Y.shape[-1] != self.n_parameters:
            raise ShapeError("Y", f"array of shape {Y.shape}",
                             f"an array whose last axis has length {self.n_parameters}")
        return Y[..., list(self.independent)]

    def as_dict(self, pi) -> dict[str, float]:
        """``{name: value}`` of the base parameters of ``pi``."""
        return dict(zip(self.names, self.project(pi).tolist(), strict=True))


def _snap(x: float, tol: float) -> float:
    """A simple fraction (denominator <= MAX_DENOMINATOR) if within ``tol`` (relative) of it."""
    fr = Fraction(x).limit_denominator(MAX_DENOMINATOR)
    if abs(x - float(fr)) <= tol * max(1.0, abs(x)):
        return float(fr)
    return float(x)


def _coef_text(c: float) -> str:
    fr = Fraction(c).limit_denominator(MAX_DENOMINATOR)
    if float(fr) == c and fr.denominator != 1:
        return f"({fr.numerator}/{fr.denominator})"
    return f"{c:.6g}"


def _combination_name(lead: str, terms: list[tuple[float, str]]) -> str:
    text = lead
    for c, name in terms:
        sign = "-" if c < 0 else "+"
        a = abs(c)
        text += f" {sign} {name}" if a == 1.0 else f" {sign} {_coef_text(a)}*{name}"
    return text


def _ordered_columns(Ws: np.ndarray, candidates, threshold: float) -> list[int]:
    """Greedy selection in column order: keep a column if its residual after projection on
    the columns kept so far exceeds ``threshold`` (columns have unit norm)."""
    kept: list[int] = []
    basis = np.zeros((Ws.shape[0], 0))
    for j in candidates:
        col = Ws[:, j]
        res = col - basis @ (basis.T @ col)
        res -= basis @ (basis.T @ res)  # re-orthogonalise (classical Gram-Schmidt, twice)
        nrm = np.linalg.norm(res)
        if nrm > threshold:
            kept.append(int(j))
            basis = np.column_stack([basis, res / nrm])
    return kept


def _default_sampler(n: int) -> Callable:
    def sample(rng):
        return rng.uniform(-math.pi, math.pi, n)
    return sample


def stack_regressor(regressor: Callable, n_samples: int = 200, rng=None,
                    q_sampler: Callable | None = None, n_dof: int | None = None) -> np.ndarray:
    """Stack ``regressor(q, v, a)`` over random states into one (n_samples * n, p) matrix.

    q comes from ``q_sampler(rng)`` (default uniform in [-pi, pi]^n_dof); v and a are standard
    normal of the same length.
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, int | np.integer) or n_samples < 1:
        raise InvalidParameterError("n_samples", n_samples, "an integer >= 1")
    rng = np.random.default_rng(rng)
    if q_sampler is None:
        if n_dof is None:
            raise InvalidParameterError("n_dof", n_dof,
                                        "the number of joints (needed when q_sampler is None)")
        q_sampler = _default_sampler(int(n_dof))
    rows = []
    for _ in range(n_samples):
        q = np.asarray(q_sampler(rng), dtype=float)
        n = q.shape[0]
        v = rng.standard_normal(n)
        a = rng.standard_normal(n)
        rows.append(np.asarray(regressor(q, v, a), dtype=float))
    shapes = {r.shape for r in rows}
    if len(shapes) != 1 or rows[0].ndim != 2:
        raise ShapeError("regressor", f"returned arrays of shapes {sorted(shapes)}",
                         "a 2-D array of one fixed shape (n_dof, n_parameters)")
    return np.vstack(rows)


def base_parameters(regressor: Callable, n_samples: int = 200, rng=None,
                    q_sampler: Callable | None = None, tol: float = 1e-9, *,
                    n_dof: int | None = None, names: Sequence[str] | None = None,
                    selection: str = "ordered") -> BaseParameters:
    """Base parameters of a joint-torque regressor, computed numerically.

    The regressor is stacked over ``n_samples`` random states (:func:`stack_regressor`) and
    its columns scaled to unit norm. The rank is the number of singular values above
    ``tol`` times the largest. The independent columns are chosen by a QR decomposition with
    column pivoting, and ``K`` solves ``W[:, dependent] = W[:, independent] @ K`` (from the
    triangular factor), so that ``W @ pi = W[:, independent] @ (pi[independent] +
    K @ pi[dependent])``.

    Parameters
    ----------
    regressor : callable
        ``regressor(q, v, a) -> (n_dof, n_parameters)`` array, e.g.
        :meth:`pinilc.model.arm.Arm.regressor`.
    n_samples : int, optional
        Number of random states.
    rng : numpy.random.Generator or int or None, optional
        Random generator or seed.
    q_sampler : callable, optional
        ``q_sampler(rng) -> q`` draws one configuration; default uniform in [-pi, pi]^n_dof
        (then ``n_dof`` is required).
    tol : float, optional
        Relative tolerance for the rank and for zeroing / rationalising entries of ``K``.
    n_dof : int, optional
        Number of joints, needed only with the default ``q_sampler``.
    names : sequence of str, optional
        Names of the parameters (default ``'p0'``, ``'p1'``, ...).
    selection : {'ordered', 'pivoting'}, optional
        ``'pivoting'``: the columns QR with column pivoting picks (best conditioned, but the
        grouping depends on the columns' scales). ``'ordered'`` (default): the pivoted QR is
        run on the columns in their given order with each new column admitted only if it
        adds to the rank, i.e. every parameter that is a combination of EARLIER ones is
        regrouped into them -- the textbook grouping (e.g. ``ZZ1 + l1^2 m2``) for a vector
        ordered from base to tip.

    Returns
    -------
    BaseParameters
    """
    tol = check_positive("tol", tol)
    check_choice("selection", selection, ("ordered", "pivoting"))
    W = stack_regressor(regressor, n_samples, rng, q_sampler, n_dof)
    p = W.shape[1]
    if names is None:
        names = tuple(f"p{i}" for i in range(p))
    names = tuple(names)
    if len(names) != p:
        raise InvalidParameterError("names", f"{len(names)} names",
                                    f"one name per regressor column ({p})")
    norms = np.linalg.norm(W, axis=0)
    scale = norms.max() if norms.size and norms.max() > 0 else 1.0
    nonzero = norms > tol * scale
    Ws = np.zeros_like(W)
    Ws[:, nonzero] = W[:, nonzero] / norms[nonzero]
    sv = scipy.linalg.svdvals(Ws)
    rank = int(np.sum(sv > tol * (sv[0] if sv.size and sv[0] > 0 else 1.0)))

    if selection == "pivoting":
        _, _, piv = scipy.linalg.qr(Ws, mode="economic", pivoting=True)
        independent = sorted(int(i) for i in piv[:rank])
    else:
        independent = _ordered_columns(Ws, np.flatnonzero(nonzero), tol * sv[0])
        if len(independent) != rank:
            raise InvalidParameterError(
                "tol", tol, f"a tolerance that separates the rank: {rank} singular values "
                f"exceed it but the ordered selection found {len(independent)} columns")
    dependent = [j for j in range(p) if j not in independent]

    # K from the QR of [W_I, W_D]: W_I has full column rank, so with R = [[R1, R2], [0, R3]]
    # the least-squares solution of W_I K = W_D is K = R1^-1 R2 (R3 ~ 0: W_D is in range W_I).
    K = np.zeros((rank, len(dependent)))
    if dependent and rank:
        _, r = scipy.linalg.qr(W[:, independent + dependent], mode="economic")
        K = scipy.linalg.solve_triangular(r[:rank, :rank], r[:rank, rank:])
    K_clean = np.zeros_like(K)
    for i in range(K.shape[0]):
        for k, d in enumerate(dependent):
            if not nonzero[d]:
                continue  # a parameter without any effect: zero column of K
            x = K[i, k]
            # negligible if its contribution to column d is below the tolerance
            if abs(x) * norms[independent[i]] <= tol * norms[d]:
                continue
            K_clean[i, k] = _snap(x, tol)
    combos = []
    for i, col in enumerate(independent):
        terms = [(K_clean[i, k], names[d]) for k, d in enumerate(dependent)
                 if K_clean[i, k] != 0.0]
        combos.append(_combination_name(names[col], terms))
    return BaseParameters(rank=rank, independent=tuple(independent),
                          dependent=tuple(dependent), K=K_clean, names=tuple(combos),
                          parameter_names=names, singular_values=sv)


def arm_base_parameters(arm, n_samples: int = 200, rng=0, tol: float = 1e-9,
                        selection: str = "ordered") -> BaseParameters:
    """:func:`base_parameters` of :meth:`pinilc.model.arm.Arm.regressor` with the arm's names.

    Configurations are sampled with q1 in [-1, 1] m and q2, q3 in [-pi, pi] rad.
    """

    def sample(g):
        return np.concatenate([g.uniform(-1.0, 1.0, 1), g.uniform(-math.pi, math.pi, 2)])

    return base_parameters(arm.regressor, n_samples=n_samples, rng=rng, q_sampler=sample,
                           tol=tol, names=arm.parameter_names(), selection=selection)


def robot_base_parameters(robot, kind: str = "full", n_samples: int = 200, rng=0,
                          tol: float = 1e-9) -> BaseParameters:
    """Base parameters of any :class:`~pinilc.model.robot.Robot`'s regressor.

    ``kind = "full"``: of Y(q, v, a) (M a + C v + G); ``"coriolis"``: of Y_c(q, v, w)
    (C(q, v) w + G, :meth:`~pinilc.model.robot.Robot.coriolis_regressor`), the psi of eq. (7)
    generalised. Configurations are sampled uniformly inside the joint limits ([-pi, pi] for an
    unbounded joint).
    """
    check_choice("kind", kind, ("full", "coriolis"))
    lo = np.where(np.isfinite(robot.lower), robot.lower, -math.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, math.pi)

    def sample(g):
        return g.uniform(lo, hi)

    reg = robot.regressor if kind == "full" else robot.coriolis_regressor
    return base_parameters(reg, n_samples=n_samples, rng=rng, q_sampler=sample, tol=tol,
                           names=robot.parameter_names())


#: Which entry of Pinocchio's parameter vector (see :meth:`pinilc.model.arm.Arm.parameter_names`)
#: leads each closed-form base parameter in the 'ordered' selection.
ARM_BASE_PARAMETER_LEADS = {
    "M": "nut.m",
    "ZZ2R": "rear_arm.Izz",
    "MX3": "forearm.mx",
    "MY3": "forearm.my",
    "ZZ3": "forearm.Izz",
}


def arm_base_parameters_closed_form(params: ArmParameters) -> dict[str, float]:
    """The five base parameters of the thin-rod arm, in closed form.

    With Pinocchio's convention (first moments and inertias about each joint frame's
    origin, the rear arm's frame on the shoulder axis and the forearm's on the elbow axis):

    * ``M = m1 + m2 + m3`` [kg] -- all the lift sees (zeta_3 of eq. (2)); grouping nut.m,
      rear_arm.m, forearm.m;
    * ``ZZ2R = ZZ2 + l1^2 m3 = m2 l1^2 / 3 + m3 l1^2`` [kg m^2] -- the rear arm's inertia
      about the shoulder axis plus the forearm mass carried at the elbow;
    * ``MX3 = m3 l2 / 2`` [kg m] and ``MY3 = 0`` -- the forearm's first moments;
    * ``ZZ3 = m3 l2^2 / 3`` [kg m^2] -- the forearm's inertia about the elbow axis.

    The rear arm's first moments and all x/y inertias do not act (gravity is along the
    joint axes) and the nut's inertia does not either (it only translates).

    Returns
    -------
    dict
        ``{'M', 'ZZ2R', 'MX3', 'MY3', 'ZZ3'}`` -> value.
    """
    p = params
    return {
        "M": p.m1 + p.m2 + p.m3,
        "ZZ2R": p.m2 * p.l1**2 / 3.0 + p.m3 * p.l1**2,
        "MX3": p.m3 * p.l2 / 2.0,
        "MY3": 0.0,
        "ZZ3": p.m3 * p.l2**2 / 3.0,
    }
