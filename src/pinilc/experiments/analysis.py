"""Small analyses behind the notebooks: screw grids, eq. (5) along the paper's motion, sensitivity.

Three questions the notebooks ask, answered with the package's objects and returned as arrays
(the notebooks only plot them):

* :func:`transmission_grid` -- eq. (4) over a grid of friction f and thread angle psi: Lambda_u,
  Lambda_d, the efficiencies and the self-locking region (notebook 02);
* :func:`eq5_along_trajectory`, :func:`rnea_along_trajectory` -- the torques of eq. (5) (printed
  or corrected, :class:`pinilc.model.paper.Errata`) and Pinocchio's RNEA along the paper's desired
  motion q_d(t) of §III.B, to show what each erratum changes (notebook 01);
* :func:`sensitivity_grid` -- the final tracking error of an experiment over a grid of f and
  psi, the claim of §III.C and §IV that a smaller Lambda (lower friction, smaller thread angle)
  gives a smaller error (notebook 04).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from pinilc.errors import InvalidParameterError, ShapeError
from pinilc.model.parameters import ArmParameters
from pinilc.model.transmission import ScrewNut
from pinilc.validation import check_choice

#: The grid axes :meth:`SensitivityGrid.monotone` understands.
GRID_AXES = ("friction", "thread_angle")


def _axis(name: str, values, low: float, high: float | None, unit: str,
          low_open: bool = False) -> np.ndarray:
    """A non-empty, strictly increasing 1-D float array inside [low, high), or (low, high) with
    ``low_open`` (ShapeError for a bad shape, InvalidParameterError for a value out of range)."""
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as e:
        raise ShapeError(name, values, "a non-empty 1-D sequence of numbers") from e
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise ShapeError(name, values, "a non-empty 1-D sequence of finite numbers")
    if np.any(np.diff(a) <= 0):
        raise ShapeError(name, a.tolist(), "strictly increasing values")
    below = a[0] <= low if low_open else a[0] < low
    if below or (high is not None and a[-1] >= high):
        bound = f"> {low}" if low_open else f">= {low}"
        hi = f" and < {high}" if high is not None else ""
        raise InvalidParameterError(name, a.tolist(), f"values {bound}{hi} [{unit}]")
    return a


def _time_axis(t) -> np.ndarray:
    try:
        a = np.asarray(t, dtype=float)
    except (TypeError, ValueError) as e:
        raise ShapeError("t", t, "a 1-D array of times [s]") from e
    if a.ndim != 1 or not np.all(np.isfinite(a)):
        raise ShapeError("t", t, "a 1-D array of finite times [s]")
    return a


# --------------------------------------------------------------------------- eq. (4) grid
@dataclass(frozen=True)
class TransmissionGrid:
    """Eq. (4) evaluated on a friction x thread-angle grid (one screw geometry).

    Arrays of shape (n_f, n_psi) are indexed ``[i_friction, i_thread_angle]``; a point where the
    screw jams (f above cos(alpha_n) / tan(delta), :class:`ScrewNut` rejects it) holds NaN
    (False in ``self_locking``).

    Attributes
    ----------
    frictions : numpy.ndarray, shape (n_f,)
        Friction coefficients f [-].
    thread_angles : numpy.ndarray, shape (n_psi,)
        Thread (flank half-) angles psi [deg].
    lambda_up : numpy.ndarray
        Lambda_u of eq. (4) [-] (raising).
    lambda_down : numpy.ndarray
        Lambda_d in the paper's positive convention [-] (lowering against friction).
    lambda_down_printed : numpy.ndarray
        Eq. (4)'s Lambda_d literally [-] (negative where self-locking).
    efficiency_up : numpy.ndarray
        tan(delta) / Lambda_u [-].
    efficiency_down : numpy.ndarray
        Back-driving efficiency lambda_down_printed / tan(delta) [-] (< 0 where self-locking).
    self_locking : numpy.ndarray of bool
        True where the load cannot back-drive the screw.
    self_locking_friction : numpy.ndarray, shape (n_psi,)
        f* = tan(delta) cos(alpha_n) per thread angle [-]: self-locking for f > f*.
    screw : ScrewNut
        The geometry (pitch, radius, lead-angle mode); its own f and psi are not used.
    """

    frictions: np.ndarray
    thread_angles: np.ndarray
    lambda_up: np.ndarray
    lambda_down: np.ndarray
    lambda_down_printed: np.ndarray
    efficiency_up: np.ndarray
    efficiency_down: np.ndarray
    self_locking: np.ndarray
    self_locking_friction: np.ndarray
    screw: ScrewNut


def transmission_grid(frictions, thread_angles, screw: ScrewNut | None = None) -> TransmissionGrid:
    """Lambda_u, Lambda_d, efficiencies and self-locking of eq. (4) over f x psi.

    Parameters
    ----------
    frictions : array_like, shape (n_f,)
        Friction coefficients f [-], >= 0, strictly increasing.
    thread_angles : array_like, shape (n_psi,)
        Thread angles psi [deg] in (0, 90), strictly increasing.
    screw : ScrewNut, optional
        Pitch, radius and lead-angle mode of the screw (default :meth:`ScrewNut.paper`).

    Returns
    -------
    TransmissionGrid
    """
    screw = ScrewNut.paper() if screw is None else screw
    if not isinstance(screw, ScrewNut):
        raise InvalidParameterError("screw", screw, "a ScrewNut or None", "transmission_grid")
    fs = _axis("frictions", frictions, 0.0, None, "-")
    psis = _axis("thread_angles", thread_angles, 0.0, 90.0, "deg", low_open=True)
    shape = (fs.size, psis.size)
    out = {k: np.full(shape, np.nan) for k in ("lambda_up", "lambda_down", "lambda_down_printed",
                                               "efficiency_up", "efficiency_down")}
    locking = np.zeros(shape, dtype=bool)
    f_star = np.empty(psis.size)
    for j, psi in enumerate(psis):
        geometry = dataclasses.replace(screw, thread_angle=float(psi), friction=0.0)
        f_star[j] = geometry.self_locking_friction
        for i, f in enumerate(fs):
            try:
                s = dataclasses.replace(geometry, friction=float(f))
            except InvalidParameterError:
                continue  # the screw jams at this friction: left NaN
            for k in out:
                out[k][i, j] = getattr(s, k)
            locking[i, j] = s.self_locking
    return TransmissionGrid(frictions=fs, thread_angles=psis, self_locking=locking,
                            self_locking_friction=f_star, screw=screw, **out)


# --------------------------------------------------------------------------- eq. (5) along q_d
def _desired(t, trajectory):
    from pinilc.sim.trajectories.motion import PaperTrajectory

    traj = PaperTrajectory() if trajectory is None else trajectory
    t = _time_axis(t)
    return traj.position(t), traj.velocity(t), traj.acceleration(t)


def eq5_along_trajectory(t, errata=None, *, params: ArmParameters | None = None,
                         screw: ScrewNut | None = None, coordinate: str = "screw_angle",
                         trajectory=None, l3: float | None = None) -> np.ndarray:
    """The torques of eq. (5) along the desired motion q_d(t) of §III.B.

    Evaluates :func:`pinilc.model.paper.eq5_torques` at (q_d(t), q'_d(t), q''_d(t)) for every t;
    Lambda follows the sign of q'_1d (eq. (3)). With ``errata=Errata.printed()`` these are the
    printed equations, with the default (:meth:`Errata.corrected`) the corrected ones.

    Parameters
    ----------
    t : array_like, shape (N,)
        Times [s].
    errata : pinilc.model.paper.Errata, optional
        Which printing errors to fix (default: all).
    params : ArmParameters, optional
        Default :meth:`ArmParameters.paper`.
    screw : ScrewNut, optional
        Default :meth:`ScrewNut.paper` (unused in ``"direct"``).
    coordinate : {"screw_angle", "nut_position", "direct"}
        Joint-1 coordinate; q1d = sin(pi t / 4) is taken in its unit.
    trajectory : optional
        An object with ``position``, ``velocity``, ``acceleration`` of t (default
        :class:`pinilc.sim.trajectories.motion.PaperTrajectory`).
    l3 : float, optional
        The undefined l3 [m] of the printed m33 (see :func:`pinilc.model.paper.mass_matrix`).

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        [T or F, tau2, tau3]: row 1 [N m] (motor torque) or [N] (``"direct"``), rows 2-3 [N m].
    """
    from pinilc.model import paper

    params = ArmParameters.paper() if params is None else params
    screw = ScrewNut.paper() if screw is None else screw
    q, v, a = _desired(t, trajectory)
    out = np.empty((q.shape[0], 3))
    for k in range(q.shape[0]):
        out[k] = paper.eq5_torques(q[k], v[k], a[k], params, screw, coordinate=coordinate,
                                   errata=errata, l3=l3)
    return out


def rnea_along_trajectory(t, arm=None, *, trajectory=None) -> np.ndarray:
    """Pinocchio's inverse dynamics (RNEA, eq. (1)) along q_d(t), q1 read as nut travel [m].

    The rigid-body reference for rows 2-3 of :func:`eq5_along_trajectory` (which do not
    depend on the joint-1 coordinate), and for row 1 in ``"direct"``.

    Parameters
    ----------
    t : array_like, shape (N,)
        Times [s].
    arm : pinilc.model.arm.Arm, optional
        Default :meth:`Arm.paper`.
    trajectory : optional
        As in :func:`eq5_along_trajectory`.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        [F [N], tau2 [N m], tau3 [N m]].
    """
    from pinilc.model.arm import Arm

    arm = Arm.paper() if arm is None else arm
    q, v, a = _desired(t, trajectory)
    return np.array([arm.inverse_dynamics(q[k], v[k], a[k]) for k in range(q.shape[0])]
                    ).reshape(-1, 3)


# --------------------------------------------------------------------------- sensitivity
@dataclass(frozen=True)
class SensitivityGrid:
    """Final tracking errors of one experiment repeated over a friction x thread-angle grid.

    Arrays of shape (n_f, n_psi[, 3]) are indexed ``[i_friction, i_thread_angle(, joint)]``;
    metrics are those of the last trial held (joint 1 in the coordinate's unit: rad in
    ``screw_angle``, m otherwise); NaN where the experiment did not run to its end.

    Attributes
    ----------
    frictions : numpy.ndarray, shape (n_f,)
        f [-].
    thread_angles : numpy.ndarray, shape (n_psi,)
        psi [deg].
    coordinate : str
        The joint-1 coordinate of the experiments.
    lambda_up, lambda_down : numpy.ndarray, shape (n_f, n_psi)
        Eq. (4)'s Lambda_u and Lambda_d (as the plant uses them) [-].
    final_max_abs_e, final_max_abs_edot : numpy.ndarray, shape (n_f, n_psi, 3)
        max_t |e_j| and max_t |e'_j| of the final iteration.
    status : numpy.ndarray of str, shape (n_f, n_psi)
        The experiments' status ("ok", "diverged").
    iterations : int
        Iterations per experiment.
    wall_time : float
        Total wall time [s].
    """

    frictions: np.ndarray
    thread_angles: np.ndarray
    coordinate: str
    lambda_up: np.ndarray
    lambda_down: np.ndarray
    final_max_abs_e: np.ndarray
    final_max_abs_edot: np.ndarray
    status: np.ndarray
    iterations: int
    wall_time: float

    def _metric(self, metric: str, joint: int) -> np.ndarray:
        check_choice("metric", metric, ("max_abs_e", "max_abs_edot"),
                     context="SensitivityGrid")
        check_choice("joint", joint, (1, 2, 3), context="SensitivityGrid")
        return getattr(self, f"final_{metric}")[:, :, joint - 1]

    def monotone(self, axis: str, joint: int = 1, metric: str = "max_abs_e") -> np.ndarray:
        """Whether the final error never decreases as ``axis`` grows, per value of the other.

        The paper's claim (§III.C, §IV): a smaller friction or thread angle (a smaller Lambda)
        gives a smaller error, i.e. the error is non-decreasing in both.

        Parameters
        ----------
        axis : {"friction", "thread_angle"}
            The axis along which to test.
        joint : {1, 2, 3}
            Joint of the error.
        metric : {"max_abs_e", "max_abs_edot"}
            Position or velocity error.

        Returns
        -------
        numpy.ndarray of bool
            Shape (n_psi,) for ``axis="friction"`` (one verdict per thread angle), (n_f,) for
            ``"thread_angle"``; False where a NaN (failed run) interrupts the sequence.
        """
        check_choice("axis", axis, GRID_AXES, context="SensitivityGrid.monotone")
        values = self._metric(metric, joint)
        values = values if axis == "friction" else values.T
        with np.errstate(invalid="ignore"):
            steps = np.diff(values, axis=0)
        return np.all(steps >= 0.0, axis=0)

    def rank_correlation(self, joint: int = 1, metric: str = "max_abs_e") -> float:
        """Spearman rank correlation between Lambda_u and the final error over the grid [-].

        +1: the error grows with Lambda_u at every step; computed over the points that ran to
        their end. NaN if fewer than 3 of them, or if the error or Lambda_u is constant over
        them (e.g. in ``"direct"``, where the screw is bypassed and f, psi do not act).
        """
        import scipy.stats

        values = self._metric(metric, joint).ravel()
        lam = self.lambda_up.ravel()
        ok = np.isfinite(values) & np.isfinite(lam)
        if ok.sum() < 3 or np.ptp(values[ok]) == 0.0 or np.ptp(lam[ok]) == 0.0:
            return math.nan
        return float(scipy.stats.spearmanr(lam[ok], values[ok]).statistic)


def sensitivity_grid(base, frictions, thread_angles, *, engine: str | None = None
                     ) -> SensitivityGrid:
    """Run ``base`` at every (friction, thread angle) and keep the final errors.

    Each point is ``base.replace(friction=f, thread_angle=psi)`` run with
    :func:`pinilc.sim.simulate.run_experiment` in this process, one after the other (for large
    grids, seeds and several cores use :func:`pinilc.experiments.sweep.run_sweep`).

    Parameters
    ----------
    base : pinilc.sim.scenario.Scenario
        The experiment (controller, gains, duration, step, coordinate, seed). It must not set
        ``lambda_up`` / ``lambda_down`` (they would replace eq. (4) and hide f and psi).
    frictions : array_like, shape (n_f,)
        f [-], strictly increasing.
    thread_angles : array_like, shape (n_psi,)
        psi [deg], strictly increasing, in (0, 90).
    engine : {"pinocchio", "compiled"}, optional
        Override ``base.engine``.

    Returns
    -------
    SensitivityGrid
    """
    from pinilc.sim.scenario import ENGINES, Scenario
    from pinilc.sim.simulate import run_experiment

    if not isinstance(base, Scenario):
        raise InvalidParameterError("base", type(base).__name__, "a pinilc.sim.scenario.Scenario",
                                    "sensitivity_grid")
    if base.lambda_up is not None or base.lambda_down is not None:
        raise InvalidParameterError(
            "base", f"lambda_up={base.lambda_up}, lambda_down={base.lambda_down}",
            "a scenario with lambda_up = lambda_down = none (Lambda from eq. (4), so that "
            "friction and thread angle act)", "sensitivity_grid")
    if engine is not None:
        check_choice("engine", engine, ENGINES, context="sensitivity_grid")
        base = base.replace(engine=engine)
    fs = _axis("frictions", frictions, 0.0, None, "-")
    psis = _axis("thread_angles", thread_angles, 0.0, 90.0, "deg", low_open=True)
    scenarios = [[base.replace(friction=float(f), thread_angle=float(p),
                               name=f"{base.name}-f={f:g}-psi={p:g}") for p in psis] for f in fs]
    shape = (fs.size, psis.size)
    lam_u, lam_d = np.empty(shape), np.empty(shape)
    e, edot = np.full(shape + (3,), np.nan), np.full(shape + (3,), np.nan)
    status = np.empty(shape, dtype=object)
    t0 = time.perf_counter()
    for i, row in enumerate(scenarios):
        for j, sc in enumerate(row):
            lam_u[i, j], lam_d[i, j] = sc.lambdas()
            exp = run_experiment(sc)
            status[i, j] = exp.status
            if exp.ok:
                e[i, j] = exp.trials[-1].max_abs_e
                edot[i, j] = exp.trials[-1].max_abs_edot
    return SensitivityGrid(frictions=fs, thread_angles=psis, coordinate=base.coordinate,
                           lambda_up=lam_u, lambda_down=lam_d, final_max_abs_e=e,
                           final_max_abs_edot=edot, status=status.astype(str),
                           iterations=base.iterations, wall_time=time.perf_counter() - t0)
