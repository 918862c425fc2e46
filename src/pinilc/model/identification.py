"""Least-squares identification of a robot's base parameters and joint friction from a trial.

The rigid-body dynamics with joint friction are linear in the parameters,

    tau = Y_b(q, q', q'') p + Y_f(q') p_f,

Y_b the joint-torque regressor on the base parameters
(:func:`pinilc.model.regressor.robot_base_parameters`), Y_f the joint friction columns
(:func:`pinilc.control.joint_friction.friction_regressor`: q'_j and tanh(q'_j / w)). Stacking
the samples of a measured motion gives an ordinary least-squares problem; its columns are
scaled to unit norm before the solve (the base parameters' units span kg to kg m^2, which
otherwise dominates the condition number) and :attr:`Identification.condition` is the
condition number of the scaled stack: a motion that excites every parameter (the trajectory
``"exciting"``, :mod:`pinilc.sim.trajectories.excitation`) keeps it moderate. The standard errors
are the classical ones, sigma^2 (Y^T Y)^-1 with sigma^2 the residual variance, which hold when the
residual is white; an integration or differentiation error that is not white makes them
optimistic.

:func:`identify` takes sampled q, q', q'', tau (Pinocchio's coordinates: joint torques);
:func:`identify_trial` takes a :class:`pinilc.sim.results.experiment.Trial` of a robot whose command
is the joint torque (a URDF robot), differentiating q' for q'' by central differences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pinilc.control.joint_friction import friction_count, friction_names, friction_regressor
from pinilc.errors import InvalidParameterError, ShapeError
from pinilc.validation import check_positive


@dataclass(frozen=True)
class Identification:
    """The least-squares estimate of the base parameters and the friction coefficients."""

    #: the parameters' names: the base parameters, then ``'<joint>.viscous'`` / ``.coulomb``
    names: tuple[str, ...]
    #: the estimate, one per name
    estimate: np.ndarray
    #: its standard errors (module docstring)
    std_error: np.ndarray
    #: condition number of the column-scaled regressor stack
    condition: float
    #: RMS of tau - Y p per joint [N m or N]
    residual_rms: np.ndarray
    #: RMS of tau per joint [N m or N]
    torque_rms: np.ndarray
    #: samples stacked
    samples: int

    def as_dict(self) -> dict[str, float]:
        """``{name: estimate}``."""
        return {k: float(v) for k, v in zip(self.names, self.estimate, strict=True)}

    def report(self, reference: dict[str, float] | None = None) -> str:
        """A Markdown table of the estimates (with the ``reference`` values where given)."""
        from pinilc.markdown import fmt, table

        ref = reference or {}
        rows = [[f"`{k}`", fmt(p), fmt(s)] + ([fmt(ref[k]) if k in ref else ""]
                                               if reference is not None else [])
                for k, p, s in zip(self.names, self.estimate, self.std_error, strict=True)]
        head = ["parameter", "estimate", "std. error"] + (["reference"] if reference is not
                                                           None else [])
        fit = ", ".join(f"{fmt(r)} / {fmt(t)}" for r, t in
                        zip(self.residual_rms, self.torque_rms, strict=True))
        return (f"{self.samples} samples; condition number {self.condition:.3g} (columns "
                f"scaled); residual / torque RMS per joint: {fit}\n\n" + table(head, rows))


def _matrix(name, x, n):
    a = np.asarray(x, dtype=float)
    if a.ndim != 2 or a.shape[1] != n:
        raise ShapeError(name, f"array of shape {a.shape}", f"shape (samples, {n})")
    if not np.all(np.isfinite(a)):
        raise InvalidParameterError(name, "non-finite values", "finite numbers")
    return a


def identify(robot, q, v, a, tau, *, friction: str = "both", width: float = 0.01,
             base=None) -> Identification:
    """The least-squares base parameters and joint friction of ``robot`` (a
    :class:`pinilc.model.robot.Robot`) from samples of q, q', q'' and tau (each (samples, n),
    Pinocchio's coordinates); ``friction`` the friction columns (``"none"``, ``"viscous"``,
    ``"coulomb"``, ``"both"``) with the smooth sign's ``width``; ``base`` precomputed base
    parameters (default: :func:`pinilc.model.regressor.robot_base_parameters` of ``robot``).
    """
    from pinilc.model.regressor import robot_base_parameters

    n = robot.model.nv
    q, v, a, tau = (_matrix(k, x, n) for k, x in (("q", q), ("v", v), ("a", a),
                                                   ("tau", tau)))
    k = q.shape[0]
    if not (v.shape[0] == a.shape[0] == tau.shape[0] == k):
        raise ShapeError("q, v, a, tau", f"{q.shape[0]}, {v.shape[0]}, {a.shape[0]}, "
                         f"{tau.shape[0]} samples", "as many samples of each")
    width = check_positive("width", width)
    base = robot_base_parameters(robot) if base is None else base
    cols = list(base.independent)
    npar = len(cols) + friction_count(friction, n)
    if k * n < npar:
        raise InvalidParameterError("samples", k, f"at least {-(-npar // n)} samples for "
                                    f"{npar} parameters")
    Y = np.empty((k * n, npar))
    for i in range(k):
        Yi = robot.regressor(q[i], v[i], a[i])[:, cols]
        Y[i * n:(i + 1) * n] = np.hstack([Yi, friction_regressor(v[i], friction, width)])
    y = tau.reshape(-1)
    scale = np.linalg.norm(Y, axis=0)
    scale[scale == 0.0] = 1.0
    Ys = Y / scale
    sol, _, rank, sv = np.linalg.lstsq(Ys, y, rcond=None)
    p = sol / scale
    r = y - Y @ p
    dof = max(1, y.size - npar)
    sigma2 = float(r @ r) / dof
    cov = sigma2 * np.linalg.pinv(Ys.T @ Ys)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0)) / scale
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0.0 else float("inf")
    names = tuple(base.names) + tuple(friction_names(friction, robot.joint_names))
    return Identification(names=names, estimate=p, std_error=se, condition=cond,
                          residual_rms=np.sqrt(np.mean(r.reshape(k, n) ** 2, axis=0)),
                          torque_rms=np.sqrt(np.mean(tau ** 2, axis=0)), samples=k)


def identify_trial(trial, robot, *, friction: str = "both", width: float = 0.01,
                   base=None, skip: int = 1) -> Identification:
    """:func:`identify` on a trial's measured q, q' and command tau (the joint torque of a URDF
    robot), q'' by central differences of q' on the output grid; the first and last ``skip``
    samples (>= 1, where the central difference is not defined) are left out."""
    t, q, v, tau = (np.asarray(x, dtype=float) for x in (trial.t, trial.q, trial.v, trial.tau))
    skip = int(skip)
    if skip < 1 or t.size < 2 * skip + 3:
        raise InvalidParameterError("skip", skip, f"an integer >= 1 leaving samples of the "
                                    f"trial's {t.size}")
    a = np.gradient(v, t, axis=0)
    sl = slice(skip, t.size - skip)
    return identify(robot, q[sl], v[sl], a[sl], tau[sl], friction=friction, width=width,
                    base=base)


__all__ = ["Identification", "identify", "identify_trial"]
