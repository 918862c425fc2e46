"""The learning controller outside the simulator: :class:`ServoController`, a servo-loop object
any plant can call (a MuJoCo loop, a vendor's torque callback, a test rig).

::

    ctrl = ServoController.from_scenario(load_scenario("paper"))
    for trial in range(10):
        ctrl.start_trial()
        t, q, v = 0.0, *read_sensors()
        while t < ctrl.duration:
            u = ctrl.step(t, q, v)             # once per control period ctrl.period
            t, q, v = apply_and_wait(u)
        report = ctrl.end_trial()              # commits what the trial learned
        ctrl.save("learned.npz")               # atomic; ServoController.load resumes

**One definition.** :meth:`ServoController.step` calls the engine's compiled
``control_sample`` (:mod:`pinilc.sim.engines.kernel`): the same function, law, servo
(:mod:`pinilc.sim.kernel.servo`: zero-order hold or the implicit law, delay, encoder, observer) and
learning update the simulator's sampled regime runs. Driving pinilc's own plant from a Python
loop over ``step`` reproduces :func:`pinilc.sim.simulate.run_experiment` bit for bit (tested,
:mod:`pinilc.sim.runtime.loop`). The controller sees only its nominal model (built from the scenario
with ``nominal=True``: the scenario's robot, screw, Lambdas and masses as the controller
believes them), never a plant's.

**Units and coordinates.** ``q``, ``v`` (the velocity q') are in the scenario's joint coordinates
(:data:`pinilc.model.plant.COORDINATES`): the screw joint as the motor angle phi [rad] in
``screw_angle``, as the nut travel [m] in ``nut_position`` and ``direct``; the other joints in
rad (revolute) or m (prismatic). The command ``u`` is in the coordinate's command units
(:func:`pinilc.model.plant.coordinate_units`): the motor torque T [N m] on the screw joint in
``screw_angle`` and ``nut_position``, the nut force [N] in ``direct``, joint torques [N m] (or
forces [N]) elsewhere. With ``encoder_counts`` > 0 the controller quantises ``q`` itself and
differentiates it (``v`` is then unused after t = 0), as the simulated encoder does: give it
0 on a plant whose measurement is already the encoder's.

**Timing.** The controller owns the trial's time grid t_j = j T (T = :attr:`period`,
j = 0 .. :attr:`samples` - 1); ``t`` is the time since the trial started and is taken at the
nearest grid point j = round(t / T):

* the next sample (j = last + 1): computed;
* late (j > last + 1): computed at its own row j; the samples skipped keep the previous
  trial's memory (no learning there) and are counted as ``missed``;
* repeated (j = last): the last command is returned again, nothing is computed or learned
  (counted as ``repeated``);
* out of order or time going backwards (j < last, or t < -T/2): a fault ``"time"``;
* after the trial's end (j >= samples): a fault ``"ended"``;
* a non-finite or non-number ``t``: a fault ``"time"``.

**Safety.** A NaN or infinite measurement, a wrong shape or a measurement that is not real
numbers (complex, strings), a joint outside its URDF position limits or above its velocity
limit (in the coordinate; the simulator's divergence bound |q'| < 1e6 on the paper's arm, whose
URDF limits are nominal values, and where the URDF gives none), and a law whose command is not
finite are faults too. What a fault does is the user's choice (``on_fault``): ``"raise"``
(default) raises :class:`ControllerFault` (nothing is computed or learned); ``"hold"`` returns
the *safe command* -- the last command applied, saturated at the scenario's ``torque_limit``
where it is set and else at the URDF's effort limit (converted to command units; zero before
the first command) -- records the fault in the trial's report, and saturates every computed
command at the same limits. Calling :meth:`step` outside a trial always raises.

**What is learned is kept safe.** :meth:`end_trial` commits the trial's memory (and the law's
state); a trial abandoned (:meth:`abort_trial`, or a new :meth:`start_trial`) commits nothing.
:meth:`save` writes the last committed state atomically (never a half trial), with the
scenario and the controller's identity (:mod:`pinilc.sim.runtime.learned_state`: the robot, the
desired motion at the control instants, the law and every scenario key that changes what the
controller computes; not ``dt`` nor the plant's keys), the logs learnt into it and a digest over all
of it;
:meth:`load` refuses a file made for another controller, naming each difference with both
values, and a damaged, edited or older-schema file in one line
(:class:`~pinilc.errors.ResultFormatError`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import warnings
import weakref
from pathlib import Path
from time import perf_counter

import numpy as np

from pinilc import status
from pinilc.errors import InvalidParameterError, PinilcError, ResultFormatError
from pinilc.sim.kernel import servo
from pinilc.sim.results.experiment import metrics_from_sums
from pinilc.sim.runtime import learned_state
from pinilc.sim.runtime.entries import array_entries, measurement
from pinilc.sim.runtime.learned_state import STATE_FORMAT, STATE_SCHEMA
from pinilc.sim.setup import prepare
from pinilc.sim.trial import status_message
from pinilc.validation import check_positive

#: what a fault does (``on_fault``)
FAULT_POLICIES = ("raise", "hold")
#: an argument not given
_MISSING = object()


class ControllerFault(PinilcError, ValueError):
    """A measurement, a time or a command the controller cannot accept (see the module
    docstring); ``kind`` is one of "shape", "finite", "limits", "time", "ended", "law"."""

    def __init__(self, kind: str, message: str):
        self.kind = kind
        super().__init__(message)


class TrialStateError(PinilcError, RuntimeError):
    """``step`` or ``end_trial`` outside a trial."""


#: the names of TrialReport's metrics before they were named for their samples (deprecated)
_OLD_METRIC_NAMES = ("max_abs_e", "max_abs_edot", "rms_e", "rms_edot")


@dataclasses.dataclass(frozen=True, init=False)
class TrialReport:
    """What :meth:`ServoController.end_trial` returns: the trial's metrics over the samples
    the controller computed (``max_abs_e_samples``, ``max_abs_edot_samples``,
    ``rms_e_samples``, ``rms_edot_samples``: max|e|, max|e'|, RMS, per joint, of the errors it
    measured; :class:`~pinilc.sim.results.experiment.Trial`'s ``max_abs_e`` ... of a simulated trial
    are over every plant step instead), and the samples computed, missed and repeated, and every
    fault; and the time :meth:`ServoController.step` took in this trial (wall clock,
    ``time.perf_counter``, over every call): its median, 99th percentile and maximum [s], and
    the calls longer than the controller's ``deadline`` (0 without one). The names without
    ``_samples`` are deprecated aliases."""

    iteration: int
    samples: int
    missed: int
    repeated: int
    faults: tuple
    max_abs_e_samples: np.ndarray
    max_abs_edot_samples: np.ndarray
    rms_e_samples: np.ndarray
    rms_edot_samples: np.ndarray
    step_median: float = math.nan
    step_p99: float = math.nan
    step_max: float = math.nan
    over_deadline: int = 0

    def __init__(self, iteration, samples, missed, repeated, faults, max_abs_e_samples=_MISSING,
                 max_abs_edot_samples=_MISSING, rms_e_samples=_MISSING,
                 rms_edot_samples=_MISSING, step_median=math.nan, step_p99=math.nan,
                 step_max=math.nan, over_deadline=0, **old):
        metrics = dict(max_abs_e_samples=max_abs_e_samples,
                       max_abs_edot_samples=max_abs_edot_samples, rms_e_samples=rms_e_samples,
                       rms_edot_samples=rms_edot_samples)
        for name, value in old.items():
            if name not in _OLD_METRIC_NAMES:
                raise TypeError(f"TrialReport() got an unexpected keyword argument {name!r}")
            if metrics[name + "_samples"] is not _MISSING:
                raise TypeError(f"TrialReport() got both {name!r} and {name}_samples (the "
                                "deprecated name and the new one)")
            warnings.warn(f"TrialReport({name}=...) is deprecated; use {name}_samples=... (the "
                          "metrics are over the controller's samples)", DeprecationWarning,
                          stacklevel=2)
            metrics[name + "_samples"] = value
        missing = [n for n, v in metrics.items() if v is _MISSING]
        if missing:
            raise TypeError(f"TrialReport() needs {', '.join(missing)}")
        for name, value in (("iteration", iteration), ("samples", samples), ("missed", missed),
                            ("repeated", repeated), ("faults", faults), *metrics.items(),
                            ("step_median", step_median), ("step_p99", step_p99),
                            ("step_max", step_max), ("over_deadline", over_deadline)):
            object.__setattr__(self, name, value)

    def _old(self, name):
        warnings.warn(f"TrialReport.{name} is deprecated; use TrialReport.{name}_samples (the "
                      "metrics are over the controller's samples)", DeprecationWarning,
                      stacklevel=3)
        return getattr(self, name + "_samples")

    @property
    def max_abs_e(self) -> np.ndarray:
        """Deprecated name of :attr:`max_abs_e_samples`."""
        return self._old("max_abs_e")

    @property
    def max_abs_edot(self) -> np.ndarray:
        """Deprecated name of :attr:`max_abs_edot_samples`."""
        return self._old("max_abs_edot")

    @property
    def rms_e(self) -> np.ndarray:
        """Deprecated name of :attr:`rms_e_samples`."""
        return self._old("rms_e")

    @property
    def rms_edot(self) -> np.ndarray:
        """Deprecated name of :attr:`rms_edot_samples`."""
        return self._old("rms_edot")


def robot_identity(plant) -> dict:
    """The identity of a plant's robot: the SHA-256 of its URDF text, its locked joints, the
    screw joint and the coordinate."""
    arm = plant.arm
    text = arm.urdf_xml
    if not text and arm.urdf_path is not None:
        text = Path(arm.urdf_path).read_text(encoding="utf-8")
    return dict(urdf_sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
                locked=sorted(str(k) for k in arm.locked), joints=list(arm.joint_names),
                screw_joint=int(plant.tj), coordinate=plant.coordinate)


class ServoController:
    """A run-time learning controller: see the module docstring.

    Build it with :meth:`from_scenario` or :meth:`load`. Attributes: :attr:`period` (the
    control period T [s]), :attr:`duration` (of a trial [s]), :attr:`samples` (per trial),
    :attr:`n` (joints), :attr:`iteration` (trials committed), :attr:`scenario` (the scenario
    it runs, with its control rate), :attr:`units` (the command units per joint).
    """

    def __init__(self, scenario, *, on_fault: str = "raise", on_build=None,
                 warm_up: bool = True, deadline: float | None = None):
        from pinilc.model.plant import coordinate_units
        if on_fault not in FAULT_POLICIES:
            raise InvalidParameterError("on_fault", on_fault, "one of 'raise', 'hold'")
        run = prepare(scenario, role="controller")
        scenario = run.scenario  # at its control rate (1 / dt when it has none)
        self.scenario = scenario
        self.on_fault = on_fault
        if deadline is not None:
            deadline = check_positive("deadline", deadline, context="ServoController")
        #: the time a step may take [s] (``TrialReport.over_deadline`` counts those that took
        #: longer), or None
        self.deadline = deadline
        self._on_build = on_build
        self._built = False
        nominal = run.nominal
        self.nominal = nominal
        ctrl = run.controller
        self.law = ctrl
        self.engine = run.engine
        self._module = run.module
        setup = run.trial
        self._setup = setup
        self.n = setup.n
        self.hold = setup.hold
        self.period = float(setup.hold * scenario.dt)
        self.duration = float(scenario.duration)
        self.samples = -(-setup.n_steps // setup.hold)
        ctrl.begin_experiment(setup.n_steps, 1)
        self.iteration = 0
        self.units = coordinate_units(nominal.arm.joint_kinds, nominal.tj, nominal.coordinate)
        lo, hi = nominal.arm.lower.copy(), nominal.arm.upper.copy()
        if nominal.tj >= 0:
            lo[nominal.tj] *= nominal.scale
            hi[nominal.tj] *= nominal.scale
        self.lower, self.upper = lo, hi
        from pinilc.sim.trial import V_LIMIT
        vel = np.asarray(nominal.arm.velocity_limit, dtype=float).copy()
        if scenario.paper_robot:
            # the paper's arm: its URDF's velocity limits are nominal values, documentation
            # only (pinilc.model.urdf), not a rating to enforce
            vel[:] = np.inf
        if nominal.tj >= 0:
            vel[nominal.tj] *= abs(nominal.scale)
        # a joint without a velocity limit: the simulator's divergence bound |q'| < V_LIMIT
        self.velocity_limit = np.where(np.isfinite(vel), vel, V_LIMIT)
        self.safe_limit = self._safe_limits()
        # under "hold" every command returned is saturated at the safe command's limits
        self._bounded = on_fault == "hold" and bool(np.isfinite(self.safe_limit).any())
        self._callback = None
        if run.engine == "pinocchio":
            self._callback = weakref.finalize(self, run.open_dynamics().close)
        S = setup.controller_settings
        # the records as one-element arrays to the array entries (pinilc.sim.runtime.entries)
        self._entries = array_entries(self._module)
        self._args = (S.buffer, setup.law.buffer, setup.controller_work.buffer,
                      setup.nominal_arrays.buffer)
        self._X = setup.controller_work
        self._u_hold = setup.controller_work.u_hold  # a view, taken once
        self._table = setup.table
        self._in_trial = False
        self._committed = None
        self._last_u = np.zeros(self.n)
        self._q = np.zeros(self.n)
        self._v = np.zeros(self.n)
        if warm_up:
            self.warm_up()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_scenario(cls, scenario, *, on_fault: str = "raise",
                      on_build=None, warm_up: bool = True,
                      deadline: float | None = None) -> ServoController:
        """The controller of ``scenario`` (a :class:`~pinilc.sim.scenario.Scenario`, a path
        or a shipped name), at its ``control_rate`` (1 / dt when it has none).

        ``on_build(engine)`` is called before the engine's sample is compiled on this machine
        (once; about a minute): e.g. :func:`pinilc.sim.engines.build.print_note`, which says so
        on stderr. Default: silent, like :func:`~pinilc.sim.simulate.run_experiment`. With
        ``warm_up`` (the default) :meth:`warm_up` runs here, so the first step of a trial does
        no work the others do not; without it the build happens at the first
        :meth:`start_trial`. ``deadline`` [s]: the time a step may take, counted in each
        :class:`TrialReport` (``over_deadline``)."""
        from pinilc.sim.scenario import Scenario, load_scenario

        if not isinstance(scenario, Scenario):
            scenario = load_scenario(scenario)
        return cls(scenario, on_fault=on_fault, on_build=on_build, warm_up=warm_up,
                   deadline=deadline)

    def _safe_limits(self) -> np.ndarray:
        """Per joint, the saturation of the safe command, and under ``on_fault = "hold"`` of
        every command [command units]: the scenario's torque_limit where set, else the URDF's
        effort limit (the screw joint's nut force through the screw: T = F r max(Lambda_u,
        Lambda_d) in ``screw_angle`` and ``nut_position``); inf where neither is given."""
        nom = self.nominal
        lim = np.array(self.scenario.per_joint("torque_limit", self.n), dtype=float)
        eff = np.asarray(nom.arm.effort_limit, dtype=float).copy()
        if nom.tj >= 0 and nom.transmission:
            eff[nom.tj] = eff[nom.tj] * nom.radius * max(nom.lambda_up, nom.lambda_down)
        return np.where(lim > 0.0, lim, eff)

    # ------------------------------------------------------------------ the loop
    def desired(self, t):
        """(q_d(t), q'_d(t), q''_d(t)) of the scenario's trajectory, in joint coordinates
        (new arrays). At a sample instant of the trial (t = j T to within 1e-9 T) they are the
        rows the controller itself tracks (its table at t_k = k dt, equal to the trajectory at
        t to round-off), a look-up; elsewhere the trajectory evaluated at t."""
        t = float(t)
        j = round(t / self.period) if math.isfinite(t) else -1
        if 0 <= j < self.samples and abs(t - j * self.period) <= 1e-9 * self.period:
            row = self._table[j * self.hold]
            n = self.n
            return row[:n].copy(), row[n:2 * n].copy(), row[2 * n:3 * n].copy()
        tr = self._setup.trajectory
        ta = np.array([t])
        return tr.position(ta)[0], tr.velocity(ta)[0], tr.acceleration(ta)[0]

    def start_trial(self) -> None:
        """Begin a trial (iteration :attr:`iteration` + 1). A trial still open is abandoned
        first (nothing of it committed)."""
        if self._in_trial:
            self.abort_trial()
        ctrl = self.law
        if not self._built:
            self._build()
        self._committed = (ctrl.mem.copy(), ctrl.state.copy())
        ctrl.begin_trial(self.iteration + 1)
        self._entries["servo_start"](self._args[0], self._X.buffer)
        self._last_j = -1
        self._missed = 0
        self._repeated = 0
        self._computed = 0
        self._faults: list[tuple] = []
        self._times: list[float] = []
        self._last_u[:] = 0.0
        self._in_trial = True

    def _build(self) -> None:
        """The engine's sample compiled (or loaded from numba's cache) before the first trial,
        under the build lock, ``on_build`` told first if it compiles here."""
        from pinilc.sim.engines import build

        S, P, X, nom = self._args
        ctrl = self.law
        args = (S, P, X, nom, ctrl.mem_prev, ctrl.mem, ctrl.state, self._setup.table,
                self._setup.npar, 0, self._q, self._v)
        build.ensure_built(self._module, args, self._on_build, entry="control_sample_array")
        self._built = True

    def warm_up(self) -> None:
        """All the work of a first step, done now: the engine's sample built or loaded (under
        the build lock), and one throw-away sample at q_d(0), q'_d(0) through :meth:`step`,
        its every effect undone (the records, the memory, the law's state and the iteration
        restored byte for byte), so that the first step of a trial costs what the others do.
        Called by the constructor unless ``warm_up=False``; idempotent."""
        if self._in_trial:
            raise TrialStateError("warm_up() inside a trial: call it before start_trial()")
        if not self._built:
            self._build()
        ctrl = self.law
        S, P, X, nom = self._args
        kept = [(a, a.copy()) for a in (S, P, X, nom, self._q, self._v, self._last_u)]
        mem_prev, mem, state = ctrl.mem_prev.copy(), ctrl.mem.copy(), ctrl.state.copy()
        iteration, law_iteration = self.iteration, getattr(ctrl, "iteration", None)
        committed = self._committed
        try:
            self.start_trial()
            q0, v0 = self.desired(0.0)[:2]
            self.step(0.0, q0, v0)
        except PinilcError:
            pass  # a fault of the throw-away sample is the first real step's to report
        finally:
            self._in_trial = False
            for a, copy in kept:
                a[...] = copy
            ctrl.mem_prev[...] = mem_prev
            ctrl.mem[...] = mem
            ctrl.state[...] = state
            self.iteration = iteration
            if law_iteration is None:
                ctrl.__dict__.pop("iteration", None)
            else:
                ctrl.iteration = law_iteration
            self._committed = committed

    def abort_trial(self) -> None:
        """Abandon the open trial: the memory and the law's state return to the last committed
        ones."""
        if not self._in_trial:
            return
        mem, state = self._committed
        self.law.mem = mem
        self.law.mem_prev = mem.copy()
        self.law.state[:] = state
        self._in_trial = False

    def step(self, t, q, v=_MISSING, *, qdot=_MISSING) -> np.ndarray:
        """The command for the measurement (q, v = q') at time ``t`` since the trial started
        (see the module docstring for units, timing and faults). Returns a new array of n
        commands. ``qdot=`` is a deprecated name of ``v``.

        Checked before the compiled sample (a command inside the limits is the simulator's,
        bit for bit): ``q`` and ``v`` n real numbers (a complex, string or other array is a
        fault "shape", never cast); finite (fault "finite"); q inside the URDF's position
        limits and |v| <= :attr:`velocity_limit` (fault "limits"): the URDF's velocity
        limits in the controller's coordinate (the screw joint's nut speed times 1 /
        (r tan(delta)) in ``screw_angle``), or the simulator's divergence bound
        :data:`~pinilc.sim.trial.V_LIMIT` on a joint without one and on the paper's arm (its
        URDF's limits are nominal values). Under ``on_fault = "hold"`` every command returned
        is saturated at :attr:`safe_limit`, the bound of the safe command."""
        if qdot is not _MISSING:
            if v is not _MISSING:
                raise TypeError("step() got both v and its deprecated name qdot")
            warnings.warn("ServoController.step(qdot=...) is deprecated; use v=...",
                          DeprecationWarning, stacklevel=2)
            v = qdot
        elif v is _MISSING:
            raise TypeError("step() missing 1 required argument: 'v' (the measured velocity)")
        if not self._in_trial:
            raise TrialStateError("step() outside a trial: call start_trial() first")
        start = perf_counter()
        try:
            return self._step(t, q, v)
        finally:
            self._times.append(perf_counter() - start)

    def _step(self, t, q, v) -> np.ndarray:
        """:meth:`step`'s work (timed by it)."""
        try:
            t = float(t)
        except (TypeError, ValueError):
            return self._fault("time", f"t = {t!r} is not a number")
        if not math.isfinite(t):
            return self._fault("time", f"t = {t} is not finite")
        j = int(round(t / self.period))
        if j < self._last_j or t < -0.5 * self.period:
            return self._fault("time", f"t = {t:.9g} s is before the last sample "
                               f"(t = {self._last_j * self.period:.9g} s): time went backwards "
                               "or samples came out of order")
        if j == self._last_j:
            self._repeated += 1
            return self._last_u.copy()
        if j >= self.samples:
            return self._fault("ended", f"t = {t:.9g} s is after the trial's end (the last "
                               f"sample is t = {(self.samples - 1) * self.period:.9g} s)")
        qa, va = self._array(q, "q"), self._array(v, "v")
        if isinstance(qa, tuple) or isinstance(va, tuple):
            return self._fault(*(qa if isinstance(qa, tuple) else va))
        over = np.abs(va) > self.velocity_limit
        if over.any() and np.isfinite(va).all() and np.isfinite(qa).all():
            return self._fault(*self._measurement_fault(3 + self.n + int(np.argmax(over)),
                                                        qa, va))
        bad = measurement(qa, va, self.lower, self.upper, self._q, self._v)
        if bad:
            return self._fault(*self._measurement_fault(bad, qa, va))
        if j > self._last_j + 1:
            self._skip(self._last_j + 1, j)
        k = j * self.hold
        S, P, X, nom = self._args
        ctrl = self.law
        code, finite = self._entries["control_sample"](
            S, P, X, nom, ctrl.mem_prev, ctrl.mem, ctrl.state, self._setup.table,
            self._setup.npar, k, self._q, self._v)
        if code != status.OK:
            return self._fault("law", status_message(code, self._X, float(self._setup.settings.eps),
                                                     f"t = {t:.9g} s: ",
                                                     kind=int(self._setup.law.kind)))
        u = self._u_hold.copy()
        if not finite:
            return self._fault("law", f"t = {t:.9g} s: the law's command {u} is not finite")
        if self._bounded:
            np.clip(u, -self.safe_limit, self.safe_limit, out=u)
        self._last_j = j
        self._computed += 1
        self._last_u[:] = u
        return u

    def _array(self, x, name):
        """x as a float array of n, or the fault (kind, message): real numbers only (a complex,
        string or other array is refused, never cast)."""
        try:
            a = np.asarray(x)
        except (TypeError, ValueError):
            return "shape", f"{name} = {x!r} is not an array of {self.n} numbers"
        if a.shape != (self.n,):
            return "shape", f"{name} has shape {a.shape}; expected ({self.n},)"
        kind = a.dtype.kind
        if kind == "c":
            shown = np.array2string(a, max_line_width=1 << 30, threshold=16)[:200]  # one line
            return "shape", f"{name} = {shown} is complex: expected {self.n} real numbers"
        if kind == "O":
            import numbers
            real = all(isinstance(e, numbers.Real) for e in a.flat)
        else:
            real = kind in "biuf"
        try:
            if not real:
                raise TypeError
            a = a.astype(float, copy=False)
        except (TypeError, ValueError, OverflowError):
            shown = np.array2string(a, max_line_width=1 << 30, threshold=16)[:200]
            return "shape", f"{name} = {shown} is not an array of {self.n} real numbers"
        return a

    def _measurement_fault(self, bad, qa, va):
        if bad == 1:
            return "finite", f"q = {qa} is not finite"
        if bad == 2:
            return "finite", f"v = {va} is not finite"
        i = bad - 3
        if i >= self.n:  # 3 + n + j: joint j's velocity above its limit (step)
            i -= self.n
            unit = self.units["vel"][i]
            return "limits", (f"joint {i + 1} at v = {va[i]:.6g} {unit} is outside its "
                              f"velocity limit |v| <= {self.velocity_limit[i]:.6g} {unit}")
        return "limits", (f"joint {i + 1} at q = {qa[i]:.6g} is outside its limits "
                          f"[{self.lower[i]:.6g}, {self.upper[i]:.6g}]")

    def _skip(self, j0: int, j1: int) -> None:
        """Samples j0 .. j1 - 1 were not computed: their rows keep the previous memory."""
        ctrl = self.law
        if ctrl.memory_width or ctrl.extra_columns:
            rows = np.arange(j0, j1) * self.hold
            ctrl.mem[rows] = ctrl.mem_prev[rows]
            self._setup.feedforward.skip(ctrl.mem_prev, ctrl.mem, rows)
        self._missed += j1 - j0

    def _fault(self, kind: str, message: str) -> np.ndarray:
        self._faults.append((kind, message))
        if self.on_fault == "raise":
            raise ControllerFault(kind, message)
        return np.clip(self._last_u, -self.safe_limit, self.safe_limit)

    def end_trial(self) -> TrialReport:
        """Commit the trial's learning (the samples never reached keep the previous memory; the
        Q-filter, if set) and return its :class:`TrialReport`."""
        if not self._in_trial:
            raise TrialStateError("end_trial() outside a trial")
        if self._last_j + 1 < self.samples:
            self._skip(self._last_j + 1, self.samples)
        ctrl = self.law
        ctrl.end_trial()
        servo.end_trial(self._setup, ctrl)
        self.iteration += 1
        self._in_trial = False
        self._committed = None
        metrics = metrics_from_sums(self._X.metrics, self._computed)
        times = np.asarray(self._times)
        timing = {}
        if times.size:
            timing = dict(step_median=float(np.median(times)),
                          step_p99=float(np.percentile(times, 99.0)),
                          step_max=float(times.max()),
                          over_deadline=0 if self.deadline is None else
                          int(np.count_nonzero(times > self.deadline)))
        return TrialReport(iteration=self.iteration, samples=self._computed,
                           missed=self._missed, repeated=self._repeated,
                           faults=tuple(self._faults),
                           **{f"{k}_samples": a for k, a in metrics.items()}, **timing)

    # ------------------------------------------------------------------ learned state
    def identity(self) -> dict:
        """What a state file must match (:func:`pinilc.sim.runtime.learned_state.identity`): the
        robot,
        the desired motion at the control instants, the samples, the law, the shapes of the
        memory (on the control grid) and the state, and every scenario key of role
        ``"controller"``; never ``dt`` or a key of the plant's."""
        return learned_state.identity(
            self.scenario, robot_identity(self.nominal), self._setup.trajectory, self.n,
            self.samples, type(self.law).__name__,
            (self._grid_rows().size, self.law.mem.shape[1]), int(self.law.state.size))

    def _grid_rows(self) -> np.ndarray:
        """The memory's rows at the control instants (what a state file holds)."""
        return learned_state.grid_rows(self.law.mem.shape[0], self.samples, self.hold)

    def committed(self):
        """(memory, state) of the last committed trial (copies)."""
        if self._in_trial:
            mem, state = self._committed
            return mem.copy(), state.copy()
        return self.law.mem.copy(), self.law.state.copy()

    @property
    def learnt_logs(self) -> tuple:
        """The logs learnt into this state (``pinilc learn``, :meth:`record_log`), in order:
        dicts of ``trial`` (the trial each was learnt as), ``sha256``
        (:func:`~pinilc.sim.runtime.learned_state.log_sha256`) and ``name``; saved and loaded with
        the
        state."""
        return tuple(dict(e) for e in self.__dict__.get("_logs", ()))

    def learnt_as(self, sha256: str) -> int | None:
        """The trial the log of this SHA-256 was learnt as, or None."""
        for entry in self.__dict__.get("_logs", ()):
            if entry["sha256"] == sha256:
                return entry["trial"]
        return None

    def record_log(self, sha256: str, name: str = "") -> None:
        """Record that the trial last committed (:attr:`iteration`) was learnt from the log
        of this SHA-256 (:func:`~pinilc.sim.runtime.learned_state.log_sha256`); ``name`` is the
        log's
        file name. A log already recorded, or a trial that already has a log, is refused."""
        logs = self.__dict__.setdefault("_logs", [])
        if self._in_trial or self.iteration < 1:
            raise TrialStateError("record_log() needs a committed trial and no trial open")
        if not learned_state.is_sha256(sha256):
            raise InvalidParameterError("sha256", sha256, "64 lowercase hex digits")
        before = self.learnt_as(sha256)
        if before is not None:
            raise InvalidParameterError("log", name or sha256, "a log not yet learnt into "
                                        f"this state (it was learnt as trial {before})")
        if logs and logs[-1]["trial"] >= self.iteration:
            raise InvalidParameterError("log", name or sha256, "one log per trial (trial "
                                        f"{self.iteration} already has one)")
        name = "".join(c for c in str(name) if c.isprintable())[:255]
        logs.append(dict(trial=int(self.iteration), sha256=sha256, name=name))

    def state_bytes(self) -> bytes:
        """The bytes of the state file :meth:`save` writes: the last committed memory on the
        control grid and the law's state, checked as :meth:`load` checks them.

        Raises
        ------
        InvalidParameterError
            For a memory or state that is not finite (nothing is written)."""
        mem, state = self.committed()
        return learned_state.encode(iteration=self.iteration, identity=self.identity(),
                                    scenario=self.scenario.to_toml(), logs=self.learnt_logs,
                                    mem=mem[self._grid_rows()], state=state)

    def save(self, path) -> Path:
        """Write the last committed learning state to ``path`` (``.npz``) atomically, after
        removing the temporaries a killed save left there (:func:`pinilc.sim.runtime.learned_state.
        write`)."""
        return learned_state.write(path, self.state_bytes())

    @classmethod
    def load(cls, path, scenario=None, *, on_fault: str = "raise") -> ServoController:
        """A controller from a state file written by :meth:`save`, resuming after its last
        committed trial. With ``scenario`` the file must have been made for it (the identity of
        :meth:`identity`: same robot, trajectory, control rate, law and controller settings;
        the plant's keys and ``dt`` may differ), else it is refused, naming each difference."""
        from pinilc.sim.scenario import Scenario

        meta, mem, state = read_state(path)
        try:
            saved = Scenario.from_toml_string(meta["scenario"], source=f"{path} (scenario)")
        except (PinilcError, ValueError, TypeError, OSError, RecursionError) as e:
            raise ResultFormatError(f"{path}: its scenario cannot be read ({e})") from e
        ctrl = cls(saved if scenario is None else scenario, on_fault=on_fault)
        diff = learned_state.differences(ctrl.identity(), meta["identity"])
        if diff:
            shown = "; ".join(diff[:8]) + (f"; and {len(diff) - 8} more" if len(diff) > 8 else "")
            raise InvalidParameterError(
                "state file", str(path), "a state made for this controller's robot, "
                "trajectory, control rate, law and settings", shown)
        rows = ctrl._grid_rows()
        if mem.shape != (rows.size, ctrl.law.mem.shape[1]) or state.shape != ctrl.law.state.shape:
            raise ResultFormatError(f"{path}: its arrays have shapes {mem.shape}, {state.shape}; "
                                    f"this controller's are {(rows.size, ctrl.law.mem.shape[1])}, "
                                    f"{ctrl.law.state.shape}")
        ctrl.law.mem[rows] = mem
        ctrl.law.mem_prev[rows] = mem
        ctrl.law.state[:] = state
        ctrl.iteration = int(meta["iteration"])
        ctrl._logs = [dict(e) for e in meta["logs"]]
        return ctrl


#: the digest and the identity comparison of a state file (:mod:`pinilc.sim.runtime.learned_state`)
_digest = learned_state.digest
_differences = learned_state.differences


def read_state(path):
    """(meta, memory on the control grid, state) of a state file, every field checked
    (:func:`pinilc.sim.runtime.learned_state.read_state`); raises
    :class:`~pinilc.errors.ResultFormatError` for anything else."""
    return learned_state.read_state(path)


__all__ = ["ControllerFault", "FAULT_POLICIES", "STATE_FORMAT", "STATE_SCHEMA",
           "ServoController", "TrialReport", "TrialStateError", "read_state",
           "robot_identity"]
