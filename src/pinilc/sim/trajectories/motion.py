"""Desired motions and initial states (paper §III.B)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pinilc.jit import jit
from pinilc.sim.trajectories.grid import sampled_table


@jit
def desired(t, w1, w2, w3):
    """(qd1, qd2, qd3, vd1, vd2, vd3, ad1, ad2, ad3) of the paper's motion at ``t`` [s]: the
    one definition (both engines' tables and :meth:`PaperTrajectory.at` call it)."""
    s1, c1 = math.sin(w1 * t), math.cos(w1 * t)
    s2, c2 = math.sin(w2 * t), math.cos(w2 * t)
    if w3 == w2:
        s3, c3 = s2, c2  # the same calls on the same value: identical numbers
    else:
        s3, c3 = math.sin(w3 * t), math.cos(w3 * t)
    return (s1, s2, c3, w1 * c1, w2 * c2, -w3 * s3, -w1 * w1 * s1, -w2 * w2 * s2,
            -w3 * w3 * c3)


@jit
def fill_table(table, h, w1, w2, w3):
    """The desired states of a trial and sin(t_k) into ``table`` (n_steps + 1, 10).

    Row k holds q_d, q'_d, q''_d where step k evaluates them -- at t = 0 for k = 0 and at
    t = (k - 1) h + h (the "next" of step k - 1) after -- and sin(k h), the disturbance's time
    function at step k (column 9; unused in the last row).
    """
    for k in range(table.shape[0]):
        t = 0.0 if k == 0 else (k - 1) * h + h
        row = desired(t, w1, w2, w3)
        for j in range(9):
            table[k, j] = row[j]
        table[k, 9] = math.sin(k * h)


@dataclass(frozen=True)
class PaperTrajectory:
    """q1d = sin(pi t / 4), q2d = sin(2 pi t), q3d = cos(2 pi t)  (paper §III.B).

    q1d is taken in the unit of the joint-1 coordinate (rad of screw rotation for
    ``screw_angle``, m of nut travel otherwise); joints 2 and 3 in rad.
    The paper's initial state [q1, q1', q2, q2', q3, q3'] = [0, pi/4, 0, 2 pi, 1, 0] equals the
    desired state at t = 0.
    """

    w1: float = math.pi / 4.0
    w2: float = 2.0 * math.pi
    w3: float = 2.0 * math.pi

    def at(self, t: float) -> tuple:
        """(qd1, qd2, qd3, vd1, vd2, vd3, ad1, ad2, ad3) at time ``t`` [s] as Python floats."""
        return desired(float(t), self.w1, self.w2, self.w3)

    def table(self, n_steps: int, h: float) -> np.ndarray:
        """The engines' table of a trial of ``n_steps`` steps of ``h`` [s] (:func:`fill_table`)."""
        table = np.empty((n_steps + 1, 10))
        fill_table(table, float(h), self.w1, self.w2, self.w3)
        return table

    def position(self, t) -> np.ndarray:
        """q_d(t), shape (..., 3)."""
        t = np.asarray(t, dtype=float)
        return np.stack([np.sin(self.w1 * t), np.sin(self.w2 * t), np.cos(self.w3 * t)], -1)

    def velocity(self, t) -> np.ndarray:
        """q'_d(t), shape (..., 3)."""
        t = np.asarray(t, dtype=float)
        return np.stack([self.w1 * np.cos(self.w1 * t), self.w2 * np.cos(self.w2 * t),
                         -self.w3 * np.sin(self.w3 * t)], -1)

    def acceleration(self, t) -> np.ndarray:
        """q''_d(t), shape (..., 3)."""
        t = np.asarray(t, dtype=float)
        return np.stack([-self.w1**2 * np.sin(self.w1 * t), -self.w2**2 * np.sin(self.w2 * t),
                         -self.w3**2 * np.cos(self.w3 * t)], -1)

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The paper's initial state (q0, v0) = ([0, 0, 1], [pi/4, 2 pi, 0])."""
        return self.position(0.0), self.velocity(0.0)


# --------------------------------------------------------------------------- any robot
#: defaults of the sinusoids mapped onto a robot: the largest amplitude [rad or m], its share
#: of the half-range, the frequency cap [Hz], the share of the velocity limit used and the
#: acceleration cap [rad/s^2 or m/s^2] (URDFs carry no acceleration limits)
SINE_MAX_AMPLITUDE = {"revolute": 0.5, "continuous": 0.5, "prismatic": 0.05}
SINE_RANGE_SHARE = 0.4
SINE_MAX_FREQUENCY = 0.5
SINE_VELOCITY_SHARE = 0.5
SINE_MAX_ACCELERATION = 10.0


@jit
def fill_sine_table(table, h, c, a, w, phi):
    """:func:`fill_table` for q_i = c_i + a_i sin(w_i t + phi_i), any n (table (N + 1, 3n + 1))."""
    n = c.shape[0]
    for k in range(table.shape[0]):
        t = 0.0 if k == 0 else (k - 1) * h + h
        for j in range(n):
            x = w[j] * t + phi[j]
            s, co = math.sin(x), math.cos(x)
            table[k, j] = c[j] + a[j] * s
            table[k, n + j] = a[j] * w[j] * co
            table[k, 2 * n + j] = -a[j] * w[j] * w[j] * s
        table[k, 3 * n] = math.sin(k * h)


@dataclass(frozen=True)
class SineTrajectory:
    """q_i(t) = c_i + a_i sin(2 pi f_i t + phi_i), one sinusoid per joint (any n)."""

    center: tuple
    amplitude: tuple
    frequency: tuple
    phase: tuple

    @property
    def n(self) -> int:
        return len(self.center)

    def _arrays(self):
        return (np.asarray(self.center, float), np.asarray(self.amplitude, float),
                2.0 * math.pi * np.asarray(self.frequency, float), np.asarray(self.phase, float))

    def table(self, n_steps: int, h: float) -> np.ndarray:
        table = np.empty((n_steps + 1, 3 * self.n + 1))
        fill_sine_table(table, float(h), *self._arrays())
        return table

    def position(self, t) -> np.ndarray:
        c, a, w, p = self._arrays()
        t = np.asarray(t, dtype=float)[..., None]
        return c + a * np.sin(w * t + p)

    def velocity(self, t) -> np.ndarray:
        c, a, w, p = self._arrays()
        t = np.asarray(t, dtype=float)[..., None]
        return a * w * np.cos(w * t + p)

    def acceleration(self, t) -> np.ndarray:
        c, a, w, p = self._arrays()
        t = np.asarray(t, dtype=float)[..., None]
        return -a * w * w * np.sin(w * t + p)

    def initial_state(self):
        return self.position(0.0), self.velocity(0.0)

    @classmethod
    def for_robot(cls, robot, center=(), amplitude=(), frequency=(), phase=()):
        """The paper's sinusoids mapped onto ``robot`` (module constants ``SINE_*``): c at
        mid-range (the reference configuration for an unbounded joint), a = min(the kind's
        cap, 0.4 x half-range), f = min(0.5 Hz, the frequency at which the peak velocity is half
        the URDF's limit, the one at which the peak acceleration is 10), phases 0, pi/2, ...
        Given values (one, or one per joint) replace the defaults. Checked with
        :func:`check_limits`."""
        n = robot.n
        lo, hi = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
        ref = robot.reference_coordinates()
        bounded = np.isfinite(lo) & np.isfinite(hi)
        c = np.where(bounded, 0.5 * (np.where(bounded, lo, 0) + np.where(bounded, hi, 0)), ref)
        cap = np.array([SINE_MAX_AMPLITUDE[k] for k in robot.joint_kinds])
        half = np.where(bounded, 0.5 * (np.where(bounded, hi, 0) - np.where(bounded, lo, 0)),
                        np.inf)
        a = np.minimum(cap, SINE_RANGE_SHARE * half)
        c = _given(center, c, n)
        a = _given(amplitude, a, n)
        vmax = np.asarray(robot.velocity_limit, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            f_v = np.where(a > 0, SINE_VELOCITY_SHARE * vmax / (2 * math.pi * a), np.inf)
            f_a = np.where(a > 0, np.sqrt(SINE_MAX_ACCELERATION / a) / (2 * math.pi), np.inf)
        f = np.minimum(SINE_MAX_FREQUENCY, np.minimum(f_v, f_a))
        f = _given(frequency, f, n)
        p = _given(phase, np.array([0.0 if j % 2 == 0 else math.pi / 2 for j in range(n)]), n)
        traj = cls(tuple(map(float, c)), tuple(map(float, a)), tuple(map(float, f)),
                   tuple(map(float, p)))
        check_limits(traj, robot, duration=max(1.0, 1.0 / max(1e-9, float(np.min(f)))))
        return traj


def _given(value, default, n):
    if value is None or len(value) == 0:
        return np.asarray(default, dtype=float)
    v = np.asarray(value, dtype=float)
    return np.full(n, v[0]) if v.size == 1 else v


class FileTrajectory:
    """q_d(t) from a file of samples, with velocities and accelerations from a smooth spline.

    The file is CSV (a header line is allowed; columns t, q_1 .. q_n) or NPZ (arrays ``t`` and
    ``q`` of shape (N,) and (N, n)). A quintic interpolating B-spline (scipy's
    ``make_interp_spline``, k = 5, not-a-knot) gives q_d, q'_d and q''_d continuous; the
    trajectory holds t in [t_0, t_end] (t_0 = the first sample, taken as t = 0).
    """

    def __init__(self, path, n: int | None = None):
        from scipy.interpolate import make_interp_spline

        from pinilc.errors import InvalidParameterError

        path = str(path)
        t, q = _read_samples(path)
        if n is not None and q.shape[1] != n:
            raise InvalidParameterError("trajectory", path, f"a file with {n} joint columns "
                                        f"(it has {q.shape[1]})")
        if t.size < 6 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(q)):
            raise InvalidParameterError("trajectory", path, "at least 6 samples, strictly "
                                        "increasing finite times and finite positions")
        self.path = path
        self.t0, self.t_end = float(t[0]), float(t[-1])
        self._spline = make_interp_spline(t - t[0], q, k=5)
        self.n = q.shape[1]

    @property
    def duration(self) -> float:
        return self.t_end - self.t0

    def position(self, t):
        return self._spline(np.asarray(t, dtype=float))

    def velocity(self, t):
        return self._spline(np.asarray(t, dtype=float), 1)

    def acceleration(self, t):
        return self._spline(np.asarray(t, dtype=float), 2)

    def initial_state(self):
        return self.position(0.0), self.velocity(0.0)

    def table(self, n_steps: int, h: float) -> np.ndarray:
        return sampled_table(self, n_steps, h)


def _read_samples(path):
    from pinilc.errors import InvalidParameterError

    try:
        if path.lower().endswith(".npz"):
            with np.load(path) as z:
                t, q = np.asarray(z["t"], float), np.asarray(z["q"], float)
        else:
            with open(path, encoding="utf-8") as f:
                first = f.readline()
            skip = 0 if _numeric(first) else 1
            data = np.loadtxt(path, delimiter=",", skiprows=skip, ndmin=2)
            t, q = data[:, 0], data[:, 1:]
    except (OSError, ValueError, KeyError) as e:
        raise InvalidParameterError("trajectory", path, "a readable CSV (t, q_1, ..., q_n) or "
                                    f"NPZ (arrays t, q) file ({type(e).__name__}: {e})") from e
    if q.ndim == 1:
        q = q[:, None]
    if t.ndim != 1 or q.shape[0] != t.size or q.shape[1] < 1:
        raise InvalidParameterError("trajectory", path, "t of shape (N,) and q of shape (N, n)")
    return t, q


def _numeric(line: str) -> bool:
    try:
        [float(x) for x in line.strip().split(",")]
        return True
    except ValueError:
        return False


def check_limits(traj, robot, duration: float, samples: int = 2001) -> None:
    """Raise :class:`~pinilc.errors.InvalidParameterError` naming the joint when q_d leaves
    the position limits or |q'_d| exceeds the velocity limit on [0, duration]."""
    from pinilc.errors import InvalidParameterError

    t = np.linspace(0.0, duration, samples)
    q, v = traj.position(t), traj.velocity(t)
    for j in range(robot.n):
        name = robot.joint_names[j]
        lo, hi, vmax = robot.lower[j], robot.upper[j], robot.velocity_limit[j]
        if q[:, j].min() < lo or q[:, j].max() > hi:
            raise InvalidParameterError("trajectory", f"joint '{name}'",
                                        f"positions inside the limits [{lo:.6g}, {hi:.6g}] "
                                        f"(q_d spans [{q[:, j].min():.6g}, {q[:, j].max():.6g}])")
        if np.abs(v[:, j]).max() > vmax:
            raise InvalidParameterError("trajectory", f"joint '{name}'",
                                        f"|q'_d| <= the velocity limit {vmax:.6g} (it reaches "
                                        f"{np.abs(v[:, j]).max():.6g})")


class CoordinateTrajectory:
    """A desired motion in a plant's coordinates: the screw joint's column times the plant's
    y / x scale (the paper's q_d is given in the coordinate directly and is not wrapped)."""

    def __init__(self, base, tj: int, scale: float):
        self.base, self.tj, self.scale = base, int(tj), float(scale)
        self.n = base.n

    def _scaled(self, x):
        x = np.array(x, dtype=float)
        x[..., self.tj] *= self.scale
        return x

    def position(self, t):
        return self._scaled(self.base.position(t))

    def velocity(self, t):
        return self._scaled(self.base.velocity(t))

    def acceleration(self, t):
        return self._scaled(self.base.acceleration(t))

    def initial_state(self):
        return self.position(0.0), self.velocity(0.0)

    def table(self, n_steps: int, h: float) -> np.ndarray:
        table = self.base.table(n_steps, h)
        n = self.n
        for block in range(3):
            table[:, block * n + self.tj] *= self.scale
        return table


def trajectory_of(scenario, plant):
    """The desired motion of a scenario in ``plant``'s coordinates (key ``trajectory``)."""
    form = scenario.trajectory_form
    if form == "paper":
        return PaperTrajectory()
    robot = plant.arm
    if form == "sine":
        traj = SineTrajectory.for_robot(robot, scenario.trajectory_center,
                                        scenario.trajectory_amplitude,
                                        scenario.trajectory_frequency, scenario.trajectory_phase)
    elif form == "exciting":
        from pinilc.sim.trajectories.excitation import exciting_trajectory

        traj = exciting_trajectory(robot, scenario.duration)
        check_limits(traj, robot, scenario.duration)
    else:
        traj = FileTrajectory(form, robot.n)
        if traj.duration < scenario.duration:
            from pinilc.errors import InvalidParameterError

            raise InvalidParameterError("trajectory", form, f"samples covering duration = "
                                        f"{scenario.duration} s (the file covers "
                                        f"{traj.duration} s)")
        check_limits(traj, robot, scenario.duration)
    if plant.tj >= 0 and plant.scale != 1.0:
        return CoordinateTrajectory(traj, plant.tj, plant.scale)
    return traj
