"""The learning controller outside the simulator: :class:`ServoController`, a servo-loop object
any plant can call (a MuJoCo loop, a vendor's torque callback, a test rig).

::

    ctrl = ServoController.from_scenario(load_scenario("paper"))
    for trial in range(10):
        ctrl.start_trial()
        t, q, qdot = 0.0, *read_sensors()
        while t < ctrl.duration:
            u = ctrl.step(t, q, qdot)          # once per control period ctrl.period
            t, q, qdot = apply_and_wait(u)
        report = ctrl.end_trial()              # commits what the trial learned
        ctrl.save("learned.npz")               # atomic; ServoController.load resumes

**One definition.** :meth:`ServoController.step` calls the engine's compiled
``control_sample`` (:mod:`pinilc.sim.engines.kernel`): the same function, law, servo
(:mod:`pinilc.sim.servo`: zero-order hold or the implicit law, delay, encoder, observer) and
learning update the simulator's sampled regime runs. Driving pinilc's own plant from a Python
loop over ``step`` reproduces :func:`pinilc.sim.simulate.run_experiment` bit for bit (tested,
:mod:`pinilc.sim.loop`). The controller sees only its nominal model (built from the scenario
with ``nominal=True``: the scenario's robot, screw, Lambdas and masses as the controller
believes them), never a plant's.

**Units and coordinates.** ``q``, ``qdot`` are in the scenario's joint coordinates
(:data:`pinilc.model.plant.COORDINATES`): the screw joint as the motor angle phi [rad] in
``screw_angle``, as the nut travel [m] in ``nut_position`` and ``direct``; the other joints in
rad (revolute) or m (prismatic). The command ``u`` is in the coordinate's command units
(:func:`pinilc.model.plant.coordinate_units`): the motor torque T [N m] on the screw joint in
``screw_angle`` and ``nut_position``, the nut force [N] in ``direct``, joint torques [N m] (or
forces [N]) elsewhere. With ``encoder_counts`` > 0 the controller quantises ``q`` itself and
differentiates it (``qdot`` is then unused after t = 0), as the simulated encoder does: give it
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

**Safety.** A NaN or infinite measurement, a wrong shape, a joint outside its URDF limits (in
the coordinate), and a law whose command is not finite are faults too. What a fault does is
the user's choice (``on_fault``): ``"raise"`` (default) raises :class:`ControllerFault`
(nothing is computed or learned); ``"hold"`` returns the *safe command* -- the last command
applied, saturated at the scenario's ``torque_limit`` where it is set and else at the URDF's
effort limit (converted to command units; zero before the first command) -- and records the
fault in the trial's report. Calling :meth:`step` outside a trial always raises.

**What is learned is kept safe.** :meth:`end_trial` commits the trial's memory (and the law's
state); a trial abandoned (:meth:`abort_trial`, or a new :meth:`start_trial`) commits nothing.
:meth:`save` writes the last committed state atomically (never a half trial), with the
scenario, the robot's identity (SHA-256 of its URDF and its locked joints), the trajectory's
hash, the control rate, the law and a schema version; :meth:`load` refuses a file made for
another robot, trajectory, rate or law, naming the difference, and a damaged file
(:class:`~pinilc.errors.ResultFormatError`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import weakref
import zipfile
from pathlib import Path

import numpy as np

from pinilc import status
from pinilc.control import make_controller
from pinilc.errors import InvalidParameterError, PinilcError, ResultFormatError
from pinilc.files import atomic_open
from pinilc.sim import servo
from pinilc.sim.engines import codegen, select_engine
from pinilc.sim.entries import array_entries, measurement
from pinilc.sim.plants import build_plant
from pinilc.sim.trial import TrialSetup, status_message

#: the state file's format name and schema version
STATE_FORMAT = "pinilc-learned-state"
STATE_SCHEMA = 1
#: what a fault does (``on_fault``)
FAULT_POLICIES = ("raise", "hold")


class ControllerFault(PinilcError, ValueError):
    """A measurement, a time or a command the controller cannot accept (see the module
    docstring); ``kind`` is one of "shape", "finite", "limits", "time", "ended", "law"."""

    def __init__(self, kind: str, message: str):
        self.kind = kind
        super().__init__(message)


class TrialStateError(PinilcError, RuntimeError):
    """``step`` or ``end_trial`` outside a trial."""


@dataclasses.dataclass(frozen=True)
class TrialReport:
    """What :meth:`ServoController.end_trial` returns: the trial's metrics over the samples
    the controller saw (max|e|, max|e'|, RMS, per joint, as :class:`~pinilc.sim.results.Trial`
    has them over every plant step), and the samples computed, missed and repeated, and every
    fault."""

    iteration: int
    samples: int
    missed: int
    repeated: int
    faults: tuple
    max_abs_e: np.ndarray
    max_abs_edot: np.ndarray
    rms_e: np.ndarray
    rms_edot: np.ndarray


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

    def __init__(self, scenario, *, on_fault: str = "raise", on_build=None):
        from pinilc.model.plant import coordinate_units
        if on_fault not in FAULT_POLICIES:
            raise InvalidParameterError("on_fault", on_fault, "one of 'raise', 'hold'")
        if scenario.control_rate is None:
            # the controller runs at a rate; without one, at every integration step
            scenario = scenario.replace(control_rate=1.0 / scenario.dt)
        self.scenario = scenario
        self.on_fault = on_fault
        self._on_build = on_build
        self._built = False
        nominal = build_plant(scenario, nominal=True)
        self.nominal = nominal
        ctrl = make_controller(scenario, nominal)
        servo.apply_gains(ctrl, scenario, nominal)
        self.law = ctrl
        self.engine = select_engine(scenario, plant=nominal, nominal=nominal)
        self._module = codegen.load_engine(self.engine)
        setup = TrialSetup(scenario, nominal, nominal, ctrl)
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
        self.safe_limit = self._safe_limits()
        self._callback = None
        if self.engine == "pinocchio":
            from pinilc.sim.engines.pinocchio import Dynamics

            cb = Dynamics(nominal, nominal, setup.settings.needs, setup.controller_work,
                          setup.nominal_arrays, getattr(ctrl, "columns", None))
            cb.__enter__()
            self._callback = weakref.finalize(self, cb.__exit__, None, None, None)
        S = setup.controller_settings
        # the records as one-element arrays to the array entries (pinilc.sim.entries)
        self._entries = array_entries(self._module)
        self._args = (S.buffer, setup.law.buffer, setup.controller_work.buffer,
                      setup.nominal_arrays.buffer)
        self._X = setup.controller_work
        self._u_hold = setup.controller_work.u_hold  # a view, taken once
        self._in_trial = False
        self._committed = None
        self._last_u = np.zeros(self.n)
        self._q = np.zeros(self.n)
        self._v = np.zeros(self.n)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_scenario(cls, scenario, *, on_fault: str = "raise",
                      on_build=None) -> ServoController:
        """The controller of ``scenario`` (a :class:`~pinilc.sim.scenario.Scenario`, a path
        or a shipped name), at its ``control_rate`` (1 / dt when it has none).

        ``on_build(engine)`` is called before the engine's sample is compiled on this machine
        (once; about a minute), at the first :meth:`start_trial`: e.g.
        :func:`pinilc.sim.engines.build.print_note`, which says so on stderr. Default: silent,
        like :func:`~pinilc.sim.simulate.run_experiment`."""
        from pinilc.sim.scenario import Scenario, load_scenario

        if not isinstance(scenario, Scenario):
            scenario = load_scenario(scenario)
        return cls(scenario, on_fault=on_fault, on_build=on_build)

    def _safe_limits(self) -> np.ndarray:
        """Per joint, the saturation of the safe command [command units]: the scenario's
        torque_limit where set, else the URDF's effort limit (the screw joint's nut force
        through the screw: T = F r max(Lambda_u, Lambda_d)); inf where neither is given."""
        nom = self.nominal
        lim = np.array(self.scenario.per_joint("torque_limit", self.n), dtype=float)
        eff = np.asarray(nom.arm.effort_limit, dtype=float).copy()
        if nom.tj >= 0 and nom.transmission:
            eff[nom.tj] = eff[nom.tj] * nom.radius * max(nom.lambda_up, nom.lambda_down)
        return np.where(lim > 0.0, lim, eff)

    # ------------------------------------------------------------------ the loop
    def desired(self, t):
        """(q_d(t), q'_d(t), q''_d(t)) of the scenario's trajectory, in joint coordinates."""
        tr = self._setup.trajectory
        ta = np.array([float(t)])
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

    def step(self, t, q, qdot) -> np.ndarray:
        """The command for the measurement (q, q') at time ``t`` since the trial started (see
        the module docstring for units, timing and faults). Returns a new array of n
        commands."""
        if not self._in_trial:
            raise TrialStateError("step() outside a trial: call start_trial() first")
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
        qa, va = self._array(q, "q"), self._array(qdot, "qdot")
        if isinstance(qa, tuple) or isinstance(va, tuple):
            return self._fault(*(qa if isinstance(qa, tuple) else va))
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
        self._last_j = j
        self._computed += 1
        self._last_u[:] = u
        return u

    def _array(self, x, name):
        """x as a float array of n, or the fault (kind, message)."""
        try:
            a = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            return "shape", f"{name} = {x!r} is not an array of {self.n} numbers"
        if a.shape != (self.n,):
            return "shape", f"{name} has shape {a.shape}; expected ({self.n},)"
        return a

    def _measurement_fault(self, bad, qa, va):
        if bad == 1:
            return "finite", f"q = {qa} is not finite"
        if bad == 2:
            return "finite", f"qdot = {va} is not finite"
        i = bad - 3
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
        m = self._X.metrics
        count = max(1, self._computed)
        return TrialReport(iteration=self.iteration, samples=self._computed,
                           missed=self._missed, repeated=self._repeated,
                           faults=tuple(self._faults), max_abs_e=m[0].copy(),
                           max_abs_edot=m[1].copy(), rms_e=np.sqrt(m[2] / count),
                           rms_edot=np.sqrt(m[3] / count))

    # ------------------------------------------------------------------ learned state
    def identity(self) -> dict:
        """What a state file must match: robot, trajectory, control rate, law."""
        sc = self.scenario
        return dict(robot=robot_identity(self.nominal),
                    trajectory_sha256=hashlib.sha256(
                        np.ascontiguousarray(self._setup.table).tobytes()).hexdigest(),
                    control_rate=float(sc.control_rate), dt=float(sc.dt),
                    duration=float(sc.duration), law=type(self.law).__name__,
                    controller=sc.controller, memory_shape=list(self.law.mem.shape),
                    state_size=int(self.law.state.size))

    def committed(self):
        """(memory, state) of the last committed trial (copies)."""
        if self._in_trial:
            mem, state = self._committed
            return mem.copy(), state.copy()
        return self.law.mem.copy(), self.law.state.copy()

    def save(self, path) -> Path:
        """Write the last committed learning state to ``path`` (``.npz``) atomically."""
        mem, state = self.committed()
        meta = dict(format=STATE_FORMAT, schema=STATE_SCHEMA, iteration=self.iteration,
                    identity=self.identity(), scenario=self.scenario.to_toml(),
                    digest=_digest(mem, state))
        buf = io.BytesIO()
        np.savez_compressed(buf, meta=np.frombuffer(json.dumps(meta).encode(), np.uint8),
                            mem=mem, state=state)
        path = Path(path)
        with atomic_open(path, "wb") as f:
            f.write(buf.getvalue())
        return path

    @classmethod
    def load(cls, path, scenario=None, *, on_fault: str = "raise") -> ServoController:
        """A controller from a state file written by :meth:`save`, resuming after its last
        committed trial. With ``scenario`` the file must have been made for it (same robot,
        trajectory, control rate and law), else it is refused, naming the difference."""
        from pinilc.sim.scenario import Scenario

        meta, mem, state = read_state(path)
        try:
            saved = Scenario.from_toml_string(meta["scenario"], source=f"{path} (scenario)")
        except PinilcError as e:
            raise ResultFormatError(f"{path}: its scenario cannot be read ({e})") from e
        ctrl = cls(saved if scenario is None else scenario, on_fault=on_fault)
        mine, theirs = ctrl.identity(), meta["identity"]
        diff = _differences(mine, theirs)
        if diff:
            raise InvalidParameterError(
                "state file", str(path), "a state made for this controller's robot, "
                "trajectory, control rate and law", "; ".join(diff))
        ctrl.law.mem[:] = mem
        ctrl.law.mem_prev[:] = mem
        ctrl.law.state[:] = state
        ctrl.iteration = int(meta["iteration"])
        return ctrl


def _digest(mem, state) -> str:
    h = hashlib.sha256(np.ascontiguousarray(mem).tobytes())
    h.update(np.ascontiguousarray(state).tobytes())
    return h.hexdigest()


def _differences(mine: dict, theirs: dict, prefix: str = "") -> list[str]:
    out = []
    for key in sorted(set(mine) | set(theirs)):
        a, b = mine.get(key), theirs.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _differences(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key}: the file has {b!r}, this controller {a!r}")
    return out


def read_state(path):
    """(meta, memory, state) of a state file, checked (format, schema, digest); raises
    :class:`~pinilc.errors.ResultFormatError` for anything else."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            names = set(f.files)
            if not {"meta", "mem", "state"} <= names:
                raise ResultFormatError(f"{path}: not a pinilc learned state (it holds "
                                        f"{sorted(names)})")
            meta = json.loads(f["meta"].tobytes().decode("utf-8"))
            mem, state = f["mem"], f["state"]
    except ResultFormatError:
        raise
    except FileNotFoundError as e:
        raise ResultFormatError(f"{path}: no such state file") from e
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile,
            UnicodeDecodeError) as e:
        raise ResultFormatError(f"{path}: a damaged or foreign state file ({e})") from e
    if not isinstance(meta, dict) or meta.get("format") != STATE_FORMAT:
        raise ResultFormatError(f"{path}: not a pinilc learned state")
    if meta.get("schema") != STATE_SCHEMA:
        raise ResultFormatError(f"{path}: schema {meta.get('schema')!r}; this pinilc reads "
                                f"schema {STATE_SCHEMA}")
    if meta.get("digest") != _digest(mem, state):
        raise ResultFormatError(f"{path}: its arrays do not match their digest (damaged)")
    return meta, mem, state


__all__ = ["ControllerFault", "FAULT_POLICIES", "STATE_FORMAT", "STATE_SCHEMA",
           "ServoController", "TrialReport", "TrialStateError", "read_state",
           "robot_identity"]
