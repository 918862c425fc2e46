"""An exciting motion for any robot: a finite Fourier series chosen for cond(Fbar).

``trajectory = "exciting"``: for users who want the regressor ILC
(:mod:`pinilc.control.regressor_ilc`) to identify its base parameters as well as track. The
series is periodic with the trial (Swevers et al. 1997, the standard of identification
experiments), stays inside the URDF's position and velocity limits and the acceleration cap of
the sine motion (:mod:`pinilc.sim.trajectories.motion`), and is found by a seeded random search, so
the same robot and duration give the same motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pinilc.sim.trajectories.grid import sampled_table

#: the exciting motion's harmonics of the base frequency 1 / T, the share of the half-range
#: and the amplitude caps [rad or m] of its excursion, its random candidates, the steps of the
#: local search after them, the samples of its objective and its seed
EXCITING_HARMONICS = 5
EXCITING_RANGE_SHARE = 0.8
EXCITING_MAX_AMPLITUDE = {"revolute": 1.5, "continuous": 1.5, "prismatic": 0.1}
EXCITING_CANDIDATES = 32
EXCITING_SEARCH_STEPS = 48
EXCITING_SAMPLES = 120
EXCITING_SEED = 21
#: the share of the URDF's velocity limit used and the acceleration cap [rad/s^2 or m/s^2], as
#: the sine motion's (``SINE_VELOCITY_SHARE``, ``SINE_MAX_ACCELERATION`` of
#: :mod:`pinilc.sim.trajectories.motion`, which imports this module)
EXCITING_VELOCITY_SHARE = 0.5
EXCITING_MAX_ACCELERATION = 10.0


@dataclass(frozen=True)
class FourierTrajectory:
    """q_j(t) = c_j + sum_l (a_jl sin(l w t) + b_jl cos(l w t)), w = 2 pi / T, l = 1..L.

    The finite Fourier series of identification experiments (J. Swevers, C. Ganseman,
    D. B. Tukel, J. De Schutter, H. Van Brussel, "Optimal robot excitation and identification",
    IEEE T-RA 13(5), 1997): periodic with the trial, so every trial starts where the last one
    ended. ``a`` and ``b`` are position amplitudes, shape (n, L).
    """

    center: tuple
    a: tuple
    b: tuple
    period: float

    @property
    def n(self) -> int:
        return len(self.center)

    def _parts(self, t):
        a, b = np.asarray(self.a, float), np.asarray(self.b, float)
        w = 2.0 * math.pi / self.period * np.arange(1, a.shape[1] + 1)
        x = np.asarray(t, dtype=float)[..., None] * w          # (..., L)
        return a, b, w, np.sin(x), np.cos(x)

    def position(self, t) -> np.ndarray:
        a, b, w, s, c = self._parts(t)
        return np.asarray(self.center, float) + s @ a.T + c @ b.T

    def velocity(self, t) -> np.ndarray:
        a, b, w, s, c = self._parts(t)
        return (c * w) @ a.T - (s * w) @ b.T

    def acceleration(self, t) -> np.ndarray:
        a, b, w, s, c = self._parts(t)
        return -(s * w * w) @ a.T - (c * w * w) @ b.T

    def initial_state(self):
        return self.position(0.0), self.velocity(0.0)

    def table(self, n_steps: int, h: float) -> np.ndarray:
        return sampled_table(self, n_steps, h)


def excitation_condition(robot, traj, duration: float, columns=None,
                         samples: int = EXCITING_SAMPLES) -> float:
    """cond(sum_k Y_b^T Y_b) of ``traj`` on [0, duration) (Y_b: ``robot``'s joint-torque
    regressor on the base parameters' ``columns``), the objective of :func:`optimise_exciting`."""
    if columns is None:
        from pinilc.model.regressor import robot_base_parameters

        columns = list(robot_base_parameters(robot).independent)
    t = np.linspace(0.0, duration, samples, endpoint=False)
    q, v, a = traj.position(t), traj.velocity(t), traj.acceleration(t)
    F = np.zeros((len(columns), len(columns)))
    for k in range(t.size):
        Y = robot.regressor(q[k], v[k], a[k])[:, columns]
        F += Y.T @ Y
    ev = np.linalg.eigvalsh(F)
    return float(ev[-1] / ev[0]) if ev[0] > 0.0 else float("inf")


def _fitted(robot, center, a, b, period):
    """The series with each joint's coefficients scaled to its limits (the excursion, the
    velocity at ``EXCITING_VELOCITY_SHARE`` of the URDF's, the acceleration at
    ``EXCITING_MAX_ACCELERATION``), measured on 400 samples of a period, with 2 % margin."""
    trial = FourierTrajectory(tuple(center), tuple(map(tuple, a)), tuple(map(tuple, b)), period)
    t = np.linspace(0.0, period, 400, endpoint=False)
    q, v, acc = trial.position(t) - center, trial.velocity(t), trial.acceleration(t)
    lo, hi = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    bounded = np.isfinite(lo) & np.isfinite(hi)
    half = np.where(bounded, 0.5 * (np.where(bounded, hi, 0) - np.where(bounded, lo, 0)), np.inf)
    cap = np.array([EXCITING_MAX_AMPLITUDE[k] for k in robot.joint_kinds])
    amp = np.minimum(cap, EXCITING_RANGE_SHARE * half)
    vmax = EXCITING_VELOCITY_SHARE * np.asarray(robot.velocity_limit, float)
    with np.errstate(divide="ignore"):
        scale = 0.98 * np.minimum.reduce([amp / np.abs(q).max(0), vmax / np.abs(v).max(0),
                                          EXCITING_MAX_ACCELERATION / np.abs(acc).max(0)])
    return FourierTrajectory(tuple(map(float, center)), tuple(map(tuple, a * scale[:, None])),
                             tuple(map(tuple, b * scale[:, None])), float(period))


def optimise_exciting(robot, duration: float, seed: int = EXCITING_SEED,
                        harmonics: int = EXCITING_HARMONICS) -> FourierTrajectory:
    """A Fourier-series motion of period ``duration`` chosen for a small cond(Y_b^T Y_b).

    Deterministic for a seed: ``EXCITING_CANDIDATES`` random coefficient sets (amplitudes
    decaying as 1 / l), each scaled into the limits (:func:`_fitted`), the best kept; then
    ``EXCITING_SEARCH_STEPS`` random perturbations of the best, kept when they lower the
    condition number (a plain random search: the objective is cheap, non-smooth and
    multi-modal, and no gradient is needed). Centred at mid-range (the reference for an
    unbounded joint; :func:`pinilc.sim.trajectories.motion.trajectory_of` checks the limits).
    """
    from pinilc.model.regressor import robot_base_parameters

    n = robot.n
    lo, hi = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    bounded = np.isfinite(lo) & np.isfinite(hi)
    center = np.where(bounded, 0.5 * (np.where(bounded, lo, 0) + np.where(bounded, hi, 0)),
                      robot.reference_coordinates())
    cols = list(robot_base_parameters(robot).independent)
    rng = np.random.default_rng(seed)
    decay = 1.0 / np.arange(1, harmonics + 1)

    def score(a, b):
        traj = _fitted(robot, center, a, b, duration)
        return excitation_condition(robot, traj, duration, cols), a, b

    best = min((score(rng.standard_normal((n, harmonics)) * decay,
                      rng.standard_normal((n, harmonics)) * decay)
                for _ in range(EXCITING_CANDIDATES)), key=lambda r: r[0])
    for step in range(EXCITING_SEARCH_STEPS):
        size = 0.3 * (1.0 - step / EXCITING_SEARCH_STEPS) + 0.05
        trial = score(best[1] + size * rng.standard_normal((n, harmonics)) * decay,
                      best[2] + size * rng.standard_normal((n, harmonics)) * decay)
        if trial[0] < best[0]:
            best = trial
    return _fitted(robot, center, best[1], best[2], duration)


_EXCITING_CACHE: dict = {}


def exciting_trajectory(robot, duration: float) -> FourierTrajectory:
    """:func:`optimise_exciting` with its defaults, once per robot model and duration in a
    process (a run asks for its desired motion several times)."""
    key = (robot.name, str(getattr(robot, "urdf_path", "")), tuple(robot.joint_names),
           tuple(np.asarray(robot.lower, float)), tuple(np.asarray(robot.upper, float)),
           tuple(robot.inertial_parameters().round(12)), float(duration))
    if key not in _EXCITING_CACHE:
        _EXCITING_CACHE[key] = optimise_exciting(robot, duration)
    return _EXCITING_CACHE[key]


__all__ = ["FourierTrajectory", "excitation_condition", "exciting_trajectory",
           "optimise_exciting"]
