"""The scenario of an experiment: one frozen, validated dataclass of flat keys (paper §III).

A :class:`Scenario` holds every setting of one experiment: the controller and its gains
(eq. (7)), the trial length and integration step, the joint-1 coordinate, the disturbance
(eq. (6)), the arm (§III.B) and the screw-nut transmission (eqs. (3)-(4)). Keys are FLAT, so an
override (``--set friction=0.19``) or a sweep grid names any key directly. A TOML file may group
keys in the tables ``[experiment]``, ``[controller]``, ``[plant]``, ``[screw]``, ``[arm]`` and
``[disturbance]`` purely for readability; the loader flattens them, and a key in the wrong table,
or given twice, is an error.

:data:`SCENARIO_KEYS` describes every key (type, default, allowed values, unit, meaning); it
drives the validation and :func:`describe_keys` renders it as a markdown table for the docs.

Every rejection is a :class:`~pinilc.errors.ScenarioError` (a ``ValueError``) naming the key,
the value received and what is allowed, prefixed by the file or override it came from.

Examples
--------
>>> s = Scenario.paper().with_overrides(["friction=0.19", "kp=[5, 5, 5]", "coordinate=direct"])
>>> s.friction, s.kp, s.coordinate
(0.19, (5.0, 5.0, 5.0), 'direct')
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from pinilc.control import ADAPTATIONS
from pinilc.control import CONTROLLERS as _CONTROLLER_CLASSES
from pinilc.errors import InvalidParameterError, PinilcError, ScenarioError
from pinilc.model.parameters import PAPER_ARM, ArmParameters
from pinilc.model.plant import COORDINATES, LAMBDA_CONVENTIONS
from pinilc.model.transmission import LEAD_ANGLE_MODES, PAPER_SCREW, ScrewNut
from pinilc.sim.engines import ENGINES
from pinilc.sim.servo import MAX_DELAY, SERVO_LAWS

try:  # Python >= 3.11
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    try:
        import tomli as _toml
    except ModuleNotFoundError:
        _toml = None

#: Choices of the string keys: each registry is defined once, where its concept lives.
CONTROLLERS = tuple(_CONTROLLER_CLASSES)
SCHEMES = ("implicit", "explicit")
SIGNS = ("exact", "tanh")

#: The optional tables of a scenario file, in the order :meth:`Scenario.to_toml` writes them.
TABLES = ("experiment", "controller", "plant", "screw", "arm", "disturbance", "robot")

#: The most joints a per-joint key may list.
MAX_JOINTS = 64

#: Names accepted by :func:`load_scenario` for the scenarios shipped in ``pinilc/data``.
SHIPPED_SCENARIOS = ("paper",)

#: Relative tolerance of the "integer number of steps" checks (duration/dt, output interval/dt).
STEP_TOLERANCE = 1e-9
#: Largest seed: what a TOML integer (64-bit signed) holds.
SEED_MAX = 2**63 - 1

_NONE_WORDS = ("none", "null")


def _toml_module():
    if _toml is None:  # pragma: no cover - Python 3.10 without tomli
        raise PinilcError("reading TOML on Python 3.10 needs the package `tomli` "
                          "(pip install tomli); Python >= 3.11 has it built in as tomllib")
    return _toml


# --------------------------------------------------------------------------- key metadata
@dataclass(frozen=True)
class KeySpec:
    """Metadata of one scenario key: used for validation and for the documentation.

    Attributes
    ----------
    name : str
        The flat key.
    table : str
        The TOML table it may be grouped in (one of :data:`TABLES`).
    kind : {"str", "int", "float", "vector", "joints", "optional_float", "optional_int", "names"}
        Value type. An int is accepted where a float is expected; bools are never numbers.
        ``"joints"``: one number per joint, or one number for all (the paper's defaults, the
        same number for each of its 3 joints, apply to any robot), resolved against the robot
        by :meth:`Scenario.per_joint`. ``"names"``: a list
        of strings, or none.
    default : object
        Default value (filled in from the :class:`Scenario` field).
    unit : str
        SI unit, "" if dimensionless or not a quantity.
    doc : str
        Meaning, with the paper's section or equation.
    choices : tuple of str
        Allowed values of a string key (empty: any non-empty string).
    length : int
        Length of a vector key.
    low, high : float or None
        Bounds of a number (None: unbounded).
    low_open, high_open : bool
        True for a strict bound (``> low``), False for an inclusive one (``>= low``).
    note : str
        Constraints involving other keys (shown in the docs and in errors).
    broadcast : bool
        For a vector key: a single number is accepted and repeated ``length`` times.
    none_means : str
        For an optional key: what the value none (unset) means (docs and errors).
    """

    name: str
    table: str
    kind: str
    unit: str
    doc: str
    choices: tuple = ()
    length: int = 0
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    note: str = ""
    default: object = None
    broadcast: bool = False
    none_means: str = "use eq. (4)"

    @property
    def type_text(self) -> str:
        """Short type name for the docs: str, int, float, "3 floats", "float or none"."""
        if self.kind == "vector":
            return f"{self.length} floats" + (" or 1" if self.broadcast else "")
        if self.kind == "joints":
            return "floats (per joint) or 1"
        if self.kind == "list":
            return "floats or 1"
        if self.kind == "optional_float":
            return "float or none"
        if self.kind == "optional_int":
            return "int or none"
        if self.kind == "names":
            return "list of str or none"
        return self.kind

    @property
    def range_text(self) -> str:
        """The allowed values, without the type: "> 0", "1..100000", "one of 'a', 'b'"."""
        if self.kind == "str":
            return ("one of " + ", ".join(repr(c) for c in self.choices) if self.choices
                    else "non-empty")
        if self.kind == "int" and self.low is not None and self.high is not None:
            return f"{_num(self.low)}..{_num(self.high)}"
        if self.low is not None and self.high is not None:
            lb = "(" if self.low_open else "["
            hb = ")" if self.high_open else "]"
            return f"{lb}{_num(self.low)}, {_num(self.high)}{hb}"
        if self.low is not None:
            return f"{'>' if self.low_open else '>='} {_num(self.low)}"
        return "any"

    @property
    def allowed(self) -> str:
        """A sentence saying what is allowed, used in error messages."""
        unit = f" [{self.unit}]" if self.unit else ""
        rng = self.range_text
        if self.kind == "str":
            text = (rng if self.choices else "a non-empty string")
        elif self.kind == "int":
            text = f"an integer in {rng}" if ".." in rng else f"an integer {rng}"
        elif self.kind == "vector":
            text = f"a list of {self.length} numbers, each {rng}{unit}"
            if self.broadcast:
                text += " (or one number for all)"
            unit = ""
        elif self.kind in ("joints", "list"):
            per = "per joint" if self.kind == "joints" else "per entry"
            text = f"one number {per} (or one for all), each {rng}{unit}"
            unit = ""
        elif self.kind == "optional_int":
            text = f"an integer {rng}, or none ({self.none_means})"
        elif self.kind == "names":
            text = f"a list of names, or none ({self.none_means})"
        elif self.kind == "optional_float":
            text = f"a number {rng}{unit}, or none ({self.none_means})"
            unit = ""
        else:
            text = f"a number in {rng}" if rng[0] in "([" else f"a finite number {rng}"
        text += unit
        if self.note:
            text += f"; {self.note}"
        return text

    def check(self, value):
        """Return ``value`` normalised (float, int, str, tuple of floats or None), or raise.

        Raises
        ------
        ScenarioError
            Naming the key, the value and :attr:`allowed`.
        """
        if self.kind == "str":
            if not isinstance(value, str) or not value:
                raise self.error(value)
            value = str(value)
            if self.choices and value not in self.choices:
                raise self.error(value, _suggest(value, self.choices))
            return value
        if self.kind == "int":
            if not _is_int(value):
                hint = (" (write an integer without a decimal point)"
                        if _is_number(value) else "")
                raise self.error(value, hint)
            value = int(value)
            self._check_bounds(value, value)
            return value
        if self.kind == "names":
            if value is None:
                return None
            if isinstance(value, str) or not isinstance(value, (list, tuple)) or not all(
                    isinstance(x, str) and x for x in value):
                raise self.error(_show(value))
            return tuple(value)
        if self.kind == "optional_int":
            if value is None:
                return None
            if not _is_int(value):
                raise self.error(value)
            value = int(value)
            self._check_bounds(value, value)
            return value
        if self.kind in ("joints", "list"):
            if _is_number(value):
                value = [value]
            if isinstance(value, np.ndarray):
                items = value.tolist() if value.ndim == 1 else None
            elif isinstance(value, (list, tuple)):
                items = list(value)
            else:
                items = None
            least = 1 if self.kind == "joints" else 0
            if items is None or not least <= len(items) <= MAX_JOINTS or not all(
                    _is_number(x) and math.isfinite(float(x)) for x in items):
                raise self.error(_show(value))
            out = tuple(float(x) for x in items)
            for x in out:
                self._check_bounds(x, _show(value))
            return out
        if self.kind == "vector":
            if self.broadcast and _is_number(value):
                value = [value] * self.length
            if isinstance(value, np.ndarray):
                items = value.tolist() if value.ndim == 1 else None
            elif isinstance(value, (list, tuple)):
                items = list(value)
            else:
                items = None
            if items is None or len(items) != self.length:
                raise self.error(_show(value))
            if not all(_is_number(x) and math.isfinite(float(x)) for x in items):
                raise self.error(_show(value))
            out = tuple(float(x) for x in items)
            for x in out:
                self._check_bounds(x, _show(value))
            return out
        if self.kind == "optional_float" and value is None:
            return None
        # float or optional_float
        if not _is_number(value) or not math.isfinite(float(value)):
            raise self.error(value)
        out = float(value)
        self._check_bounds(out, value)
        return out

    def _check_bounds(self, x, shown) -> None:
        if self.low is not None and (x < self.low or (self.low_open and x == self.low)):
            raise self.error(shown)
        if self.high is not None and (x > self.high or (self.high_open and x == self.high)):
            raise self.error(shown)

    def error(self, value, hint: str = "") -> ScenarioError:
        """A :class:`ScenarioError` for this key (``hint`` is appended to the allowed text)."""
        return ScenarioError(self.name, value, self.allowed + hint)


def _num(x) -> str:
    return str(int(x)) if float(x).is_integer() else repr(float(x))


def _is_number(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


def _is_int(x) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, (bool, np.bool_))


def _show(value):
    """A vector value as a plain list for messages."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    return value


def _suggest(word: str, candidates: Iterable[str]) -> str:
    """" (did you mean 'x'?)" for the closest candidate, or ""."""
    cands = list(candidates)
    lowered = {c.lower(): c for c in cands}
    match = difflib.get_close_matches(str(word).lower(), list(lowered), n=1, cutoff=0.6)
    return f" (did you mean {lowered[match[0]]!r}?)" if match else ""


_NONNEG = {"low": 0.0}
_POS = {"low": 0.0, "low_open": True}

_SPECS = (
    # [experiment]
    KeySpec("name", "experiment", "str", "", "label of the experiment (used in titles and files)"),
    KeySpec("controller", "experiment", "str", "",
            "control law: the paper's adaptive ILC (eq. (7)) or a baseline of §I",
            choices=CONTROLLERS),
    KeySpec("iterations", "experiment", "int", "", "number of trials i (§III.B: 5)",
            low=1, high=100000),
    KeySpec("duration", "experiment", "float", "s", "length T of one trial (§III.B: 4 s)", **_POS),
    KeySpec("dt", "experiment", "float", "s",
            "fixed integration step (not given in the paper, which used Simulink)",
            note="at most duration/10, and duration/dt an integer (within 1e-9)", **_POS),
    KeySpec("output_rate", "experiment", "float", "Hz",
            "sampling rate of the stored trajectories (metrics use every step)",
            note="1/output_rate a multiple of dt and < duration (>= 2 output samples)",
            **_POS),
    KeySpec("scheme", "experiment", "str", "",
            "time discretisation of a trial (see pinilc.sim.simulate)", choices=SCHEMES),
    KeySpec("engine", "experiment", "str", "", "simulation engine", choices=ENGINES),
    # [controller]
    KeySpec("kp", "controller", "joints", "", "diagonal of K_P, eq. (7) (§III.B: 10, 10, 10)",
            **_NONNEG),
    KeySpec("kd", "controller", "joints", "", "diagonal of K_D, eq. (7) (§III.B: 10, 10, 10)",
            **_NONNEG),
    KeySpec("gamma", "controller", "list", "",
            "diagonal of Gamma, the learning gain of theta in eq. (7) (§III.B: 15 x 5; with "
            "psi = 'regressor' one per base parameter plus the sign gain last)", **_NONNEG),
    KeySpec("sign", "controller", "str", "",
            "sgn(e') of phi in eq. (7): exact, or the smooth tanh(e'/sign_epsilon)",
            choices=SIGNS),
    KeySpec("sign_epsilon", "controller", "float", "coordinate units/s",
            "boundary-layer width of sign = 'tanh'", **_POS),
    KeySpec("ilc_learning_gain", "controller", "joints", "",
            "Arimoto ILC gain L on e' (baseline arimoto_ilc)", **_NONNEG),
    KeySpec("ilc_position_gain", "controller", "joints", "",
            "Arimoto ILC gain P on e (baseline arimoto_ilc)", **_NONNEG),
    KeySpec("adaptation", "controller", "str", "",
            "update of theta in eq. (7): 'plain' as printed, or a robust variant: 'projection' "
            "onto the box theta_bound, 'leakage' (forgetting factor), 'deadzone' (no update "
            "while every |e'_j| < deadzone_j); see pinilc.control.robust_adaptive_ilc",
            choices=ADAPTATIONS),
    KeySpec("theta_bound", "controller", "list", "",
            "box |theta_j| <= theta_bound_j of adaptation = 'projection' (units of theta_j)",
            **_POS),
    KeySpec("leakage", "controller", "float", "",
            "forgetting factor of adaptation = 'leakage': theta_i = (1 - leakage) theta_{i-1} "
            "+ Gamma phi^T e'", low=0.0, high=1.0, high_open=True),
    KeySpec("deadzone", "controller", "joints", "coordinate units/s",
            "dead-zone widths of adaptation = 'deadzone' on |e'_j| (joint 1 in the coordinate's "
            "units/s, joints 2-3 in rad/s)", **_NONNEG),
    KeySpec("regressor_rate", "controller", "float", "1/s",
            "mean decay rate of the base-parameter errors of controller = 'regressor_ilc' "
            "(sets its adaptation gain; see pinilc.control.regressor_ilc)", **_POS),
    KeySpec("control_rate", "controller", "optional_float", "Hz",
            "sampled-data controller: the law evaluated from the measured e, e' at this rate "
            "and held (zero-order hold) in between; none = continuous-time law at every step",
            note="1/(control_rate dt) an integer >= 1", none_means="law at every step",
            **_POS),
    # servo-rate control (pinilc.sim.servo; issue 13): the sampled controller's law and realism
    KeySpec("servo_law", "controller", "str", "",
            "law of the sampled controller (control_rate): 'zoh' = eq. (7) at the measured "
            "e, e', held; 'implicit' = eq. (7) with the next-sample velocity error predicted "
            "by the nominal model and the sign term solved exactly (implicit discrete-time "
            "sliding mode)", choices=SERVO_LAWS, note="'implicit' needs a control_rate"),
    KeySpec("control_delay", "controller", "int", "samples",
            "computation delay of the sampled controller: the command computed at t_k is "
            "applied from t_k + delay / control_rate (the implicit law predicts over it)",
            low=0, high=MAX_DELAY, note="> 0 needs a control_rate"),
    KeySpec("encoder_counts", "controller", "int", "counts/rev",
            "encoder counts per motor revolution of the sampled controller's position "
            "measurement (joint 1 on the screw's motor shaft, joints 2-3 direct drive); the "
            "velocity is the backward difference; 0 = ideal measurement",
            low=0, note="> 0 needs a control_rate"),
    KeySpec("q_filter_cutoff", "controller", "float", "Hz",
            "cutoff of the zero-phase first-order Q-filter applied to the learning memory "
            "between trials (forward-backward, unit DC gain); 0 = no filter", **_NONNEG),
    KeySpec("disturbance_observer", "controller", "float", "",
            "gain g of the implicit servo law's disturbance estimate: the last sample's "
            "prediction error of the nominal model, low-pass filtered d^ <- (1 - g) d^ + g "
            "estimate, added to the prediction; 0 = none (eq. (7) alone)", low=0.0, high=1.0,
            note="> 0 needs servo_law = 'implicit'"),
    KeySpec("observer_order", "controller", "int", "",
            "extrapolation of the disturbance estimate over the samples ahead: 0 = the last "
            "sample's value held, 1 = plus its filtered slope per sample (only while the "
            "screw keeps its direction)", low=0, high=1),
    KeySpec("servo_bandwidth", "controller", "joints", "Hz",
            "closed-loop bandwidth per joint setting Kp = m_jj (2 pi f)^2, Kd = 2 zeta "
            "(2 pi f) m_jj with the nominal m_jj at q_d(0) in the coordinate's units; 0 = use "
            "kp, kd", **_NONNEG),
    KeySpec("servo_damping", "controller", "joints", "",
            "damping ratio zeta per joint of servo_bandwidth", **_POS),
    # [plant]
    KeySpec("coordinate", "plant", "str", "",
            "joint-1 coordinate: screw rotation phi with motor torque (eq. (8) literally), nut "
            "travel with motor torque, or nut travel with the force on the nut (no screw)",
            choices=COORDINATES),
    KeySpec("lambda_up", "plant", "optional_float", "",
            "Lambda_u of eq. (3) overriding eq. (4) (e.g. the 0.3064 quoted in §III.C)", **_POS),
    KeySpec("lambda_down", "plant", "optional_float", "",
            "Lambda_d of eq. (3) overriding eq. (4), given as the positive number the paper "
            "quotes (e.g. 0.1428 in §III.C); negated when lambda_convention = 'signed'", **_POS),
    KeySpec("lambda_convention", "plant", "str", "",
            "sign of Lambda_d: 'paper' = positive as quoted (0.1046), 'signed' = eq. (4) "
            "literally (negative for a self-locking screw)", choices=LAMBDA_CONVENTIONS),
    KeySpec("rotor_inertia", "plant", "float", "kg m^2",
            "motor rotor (plus screw) inertia J on joint 1's shaft, not in the paper: adds J to "
            "m11 in screw_angle and J / (r tan(delta)) in nut_position (unknown to the "
            "controllers)", note="0 in coordinate 'direct' (no motor modelled)", **_NONNEG),
    KeySpec("torque_limit", "plant", "joints", "N m",
            "saturation |u_j| <= limit_j of the applied commands (joint 1: motor torque T; the "
            "nut force [N] in 'direct'); 0 = no limit", **_NONNEG),
    KeySpec("plant_mass_scale", "plant", "joints", "",
            "model mismatch: the simulated plant's m1, m2, m3 are these times the arm's (the "
            "controller keeps the nominal values); for another robot the mass and inertia of "
            "the body each joint moves", **_POS),
    KeySpec("plant_length_scale", "plant", "vector", "",
            "model mismatch: the simulated plant's l1, l2 are these times the arm's",
            length=2, broadcast=True, **_POS),
    KeySpec("plant_friction_scale", "plant", "float", "",
            "model mismatch: the simulated screw's friction f is this times the scenario's "
            "(Lambda of eq. (4) follows; the controller keeps the nominal one)",
            note="1 when lambda_up or lambda_down is set; the scaled screw must not jam",
            **_NONNEG),
    # [screw]
    KeySpec("pitch", "screw", "float", "m", "screw pitch p (§III.B: 5 mm)", **_POS),
    KeySpec("radius", "screw", "float", "m",
            "mean thread radius r (§III.B: 16 mm; the paper says 'diameter')", **_POS),
    KeySpec("thread_angle", "screw", "float", "deg",
            "tooth type (flank) angle psi of eq. (4) (§III.B: 15 deg)",
            low=0.0, high=90.0, low_open=True, high_open=True),
    KeySpec("friction", "screw", "float", "",
            "sliding friction coefficient f of eq. (4) (§III.B: 0.15; §III.C: 0.19)",
            note="below the jamming value cos(alpha_n)/tan(delta) of the screw", **_NONNEG),
    KeySpec("lead_angle_mode", "screw", "str", "",
            "lead angle delta = p/(2 pi r) as printed ('paper') or atan(p/(2 pi r)) ('exact')",
            choices=LEAD_ANGLE_MODES),
    # [arm]
    KeySpec("m1", "arm", "float", "kg", "mass of the nut and connecting element (§III.B)", **_POS),
    KeySpec("m2", "arm", "float", "kg", "mass of the rear arm (§III.B)", **_POS),
    KeySpec("m3", "arm", "float", "kg", "mass of the forearm (§III.B)", **_POS),
    KeySpec("l1", "arm", "float", "m", "length of the rear arm (§III.B: 350 mm)", **_POS),
    KeySpec("l2", "arm", "float", "m", "length of the forearm (§III.B: 280 mm)", **_POS),
    KeySpec("g", "arm", "float", "m/s^2", "gravitational acceleration, along -z (0 allowed)",
            **_NONNEG),
    # [disturbance]
    KeySpec("disturbance_amplitude", "disturbance", "float", "",
            "a in d_i(t) = d_m sin(t), d_m uniform in [-a, a] per iteration (eq. (6), §III.B: "
            "a = 1); 0 = no disturbance; units of tau", **_NONNEG),
    KeySpec("seed", "disturbance", "int", "", "seed of numpy.random.default_rng for the d_m draws",
            low=0),
    # [robot]
    KeySpec("robot", "robot", "str", "",
            "the arm: 'paper' (the paper's, built from [arm]), a URDF path, or a name of "
            "example-robot-data (`pinilc robots` lists them: ur5, panda, ...)"),
    KeySpec("lock", "robot", "names", "",
            "joints fixed at their reference configuration (pinocchio.buildReducedModel)",
            none_means="the robot's default: the Panda's fingers, else none"),
    KeySpec("screw_joint", "robot", "optional_int", "",
            "0-based index of the prismatic joint driven through the screw-nut of [screw] "
            "(eqs. (3)-(4)), in the joint-1 coordinate", low=0,
            none_means="joint 0 on the paper's arm, no screw on another robot"),
    KeySpec("psi", "robot", "str", "",
            "psi of eq. (7): the paper's hand-derived 3 x 4 form (eq. (2)), or 'regressor': "
            "psi zeta = C(q, q') q'_d + G(q) through Pinocchio's joint-torque regressor (base "
            "parameters; any robot); 'auto' = paper on the paper's arm, regressor elsewhere",
            choices=("auto", "paper", "regressor")),
    KeySpec("gear_ratio", "robot", "joints", "",
            "gear ratio N per joint (0 = no gear); the command is the motor torque referred to "
            "the joint, N T", **_NONNEG),
    KeySpec("gear_rotor_inertia", "robot", "joints", "kg m^2",
            "motor rotor inertia J_m per geared joint, reflected as N^2 J_m (model.armature)",
            **_NONNEG),
    KeySpec("gear_coulomb", "robot", "joints", "N m",
            "Coulomb friction Fc sgn(q') per geared joint (joint side)", **_NONNEG),
    KeySpec("gear_viscous", "robot", "joints", "N m s/rad",
            "viscous friction b q' per geared joint (joint side)", **_NONNEG),
    KeySpec("trajectory", "robot", "str", "",
            "q_d(t): 'paper' (§III.B's sinusoids, 3 joints), 'sine' (q_i = c_i + a_i sin(2 pi f_i "
            "t + phi_i) inside the URDF's limits), a CSV/NPZ file of (t, q_d), or 'auto' (paper "
            "on the paper's arm, sine elsewhere)"),
    KeySpec("trajectory_center", "robot", "list", "rad or m",
            "c_i of trajectory = 'sine' (empty: mid-range, or the reference configuration)"),
    KeySpec("trajectory_amplitude", "robot", "list", "rad or m",
            "a_i of trajectory = 'sine' (empty: from the limits)", **_NONNEG),
    KeySpec("trajectory_frequency", "robot", "list", "Hz",
            "f_i of trajectory = 'sine' (empty: from the velocity limits)", **_NONNEG),
    KeySpec("trajectory_phase", "robot", "list", "rad",
            "phi_i of trajectory = 'sine' (empty: 0, pi/2 alternating, like §III.B's sin/cos)"),
)


# --------------------------------------------------------------------------- the dataclass
@dataclass(frozen=True)
class Scenario:
    """Every setting of one experiment, validated on construction (paper §III).

    The defaults are the paper's experiment (§III.B); :data:`SCENARIO_KEYS` documents each
    field (type, unit, allowed values). Vectors are stored as tuples of floats, numbers as
    Python floats/ints, so a scenario is hashable and compares by value.

    Raises
    ------
    ScenarioError
        On construction, for a value of the wrong type, out of range, or inconsistent with
        another key (``dt`` not dividing ``duration``, ``1/output_rate`` not a multiple of ``dt``,
        fewer than 2 output samples, a screw that jams).
    """

    # [experiment]
    name: str = "paper"
    controller: str = "adaptive_ilc"
    iterations: int = 5
    duration: float = 4.0
    dt: float = 5e-5
    output_rate: float = 1000.0
    scheme: str = "implicit"
    engine: str = "auto"
    # [controller]
    kp: tuple[float, ...] = (10.0, 10.0, 10.0)
    kd: tuple[float, ...] = (10.0, 10.0, 10.0)
    gamma: tuple[float, ...] = (15.0, 15.0, 15.0, 15.0, 15.0)
    sign: str = "exact"
    sign_epsilon: float = 1e-3
    ilc_learning_gain: tuple[float, ...] = (10.0, 10.0, 10.0)
    ilc_position_gain: tuple[float, ...] = (0.0, 0.0, 0.0)
    adaptation: str = "plain"
    theta_bound: tuple[float, ...] = (100.0, 100.0, 100.0, 100.0, 100.0)
    leakage: float = 0.0
    deadzone: tuple[float, ...] = (0.0, 0.0, 0.0)
    regressor_rate: float = 20.0
    control_rate: float | None = None
    # servo-rate control (issue 13)
    servo_law: str = "zoh"
    control_delay: int = 0
    encoder_counts: int = 0
    q_filter_cutoff: float = 0.0
    disturbance_observer: float = 0.0
    observer_order: int = 0
    servo_bandwidth: tuple[float, ...] = (0.0, 0.0, 0.0)
    servo_damping: tuple[float, ...] = (1.0, 1.0, 1.0)
    # [plant]
    coordinate: str = "screw_angle"
    lambda_up: float | None = None
    lambda_down: float | None = None
    lambda_convention: str = "paper"
    rotor_inertia: float = 0.0
    torque_limit: tuple[float, ...] = (0.0, 0.0, 0.0)
    plant_mass_scale: tuple[float, ...] = (1.0, 1.0, 1.0)
    plant_length_scale: tuple[float, ...] = (1.0, 1.0)
    plant_friction_scale: float = 1.0
    # [screw]
    pitch: float = PAPER_SCREW["pitch"]
    radius: float = PAPER_SCREW["radius"]
    thread_angle: float = PAPER_SCREW["thread_angle"]
    friction: float = PAPER_SCREW["friction"]
    lead_angle_mode: str = "paper"
    # [arm]
    m1: float = PAPER_ARM["m1"]
    m2: float = PAPER_ARM["m2"]
    m3: float = PAPER_ARM["m3"]
    l1: float = PAPER_ARM["l1"]
    l2: float = PAPER_ARM["l2"]
    g: float = PAPER_ARM["g"]
    # [disturbance]
    disturbance_amplitude: float = 1.0
    seed: int = 0
    # [robot]
    robot: str = "paper"
    lock: tuple[str, ...] | None = None
    screw_joint: int | None = None
    psi: str = "auto"
    gear_ratio: tuple[float, ...] = (0.0,)
    gear_rotor_inertia: tuple[float, ...] = (0.0,)
    gear_coulomb: tuple[float, ...] = (0.0,)
    gear_viscous: tuple[float, ...] = (0.0,)
    trajectory: str = "auto"
    trajectory_center: tuple[float, ...] = ()
    trajectory_amplitude: tuple[float, ...] = ()
    trajectory_frequency: tuple[float, ...] = ()
    trajectory_phase: tuple[float, ...] = ()

    def __post_init__(self):
        for spec in SCENARIO_KEYS.values():
            object.__setattr__(self, spec.name, spec.check(getattr(self, spec.name)))
        self._check_steps()
        for build in (self.arm_parameters, self.screw):
            try:
                build()
            except ScenarioError:
                raise
            except InvalidParameterError as e:
                raise ScenarioError(e.name, e.value, e.allowed) from e
        self._check_extensions()

    def _check_steps(self) -> None:
        """dt divides duration, 1/output_rate is a multiple of dt, >= 2 output samples."""
        n = self.duration / self.dt
        n_int = round(n)
        if n < 10.0 * (1.0 - STEP_TOLERANCE):
            raise ScenarioError("dt", self.dt, f"a step <= duration/10 = {self.duration / 10!r} s "
                                f"(duration = {self.duration!r} s)")
        if abs(n - n_int) > STEP_TOLERANCE * n_int:
            raise ScenarioError("dt", self.dt,
                                f"a step dividing duration = {self.duration!r} s into an integer "
                                f"number of steps (duration/dt = {n!r})")
        stride = self._steps_per_period(
            "output_rate", self.output_rate,
            "a rate [Hz] whose interval 1/output_rate is an integer multiple of dt = {dt!r} s, "
            "i.e. 1/(dt k) for an integer k >= 1 (here 1/(output_rate dt) = {m!r})")
        if stride >= n_int:
            # Output interval shorter than the trial, so that a grid of samples at t = k/rate,
            # with or without t = duration, holds at least 2 samples.
            raise ScenarioError("output_rate", self.output_rate,
                                f"a rate giving at least 2 output samples in duration = "
                                f"{self.duration!r} s, i.e. > 1/duration = "
                                f"{1.0 / self.duration!r} Hz")

    def _steps_per_period(self, key: str, rate: float, allowed: str) -> int:
        """k = 1 / (rate dt) when it is an integer >= 1 (within STEP_TOLERANCE), else a
        ScenarioError naming ``key`` (``allowed`` is formatted with ``dt`` and ``m``)."""
        m = 1.0 / (rate * self.dt)
        k = round(m)
        if k < 1 or abs(m - k) > STEP_TOLERANCE * k:
            raise ScenarioError(key, rate, allowed.format(dt=self.dt, m=m))
        return k

    def _check_extensions(self) -> None:
        """Cross-key rules of the settings beyond the paper (all off by default), and the
        seed's upper bound (TOML and most JSON readers hold 64-bit signed integers)."""
        if self.seed > SEED_MAX:
            raise ScenarioError("seed", self.seed, f"an integer in 0..{SEED_MAX} (2^63 - 1: "
                                "TOML files and JSON readers hold 64-bit signed integers)")
        if self.control_rate is not None:
            self._steps_per_period(
                "control_rate", self.control_rate,
                "a rate [Hz] whose period 1/control_rate is an integer multiple of dt = {dt!r} s "
                "(here 1/(control_rate dt) = {m!r}), or none")
        if self.control_rate is None:
            for key, off in (("servo_law", "zoh"), ("control_delay", 0),
                             ("encoder_counts", 0)):
                if getattr(self, key) != off:
                    raise ScenarioError(key, getattr(self, key),
                                        f"{off!r} without a control_rate (the setting belongs "
                                        "to the sampled-data controller; set control_rate)")
        if self.disturbance_observer > 0.0 and (self.control_rate is None
                                                 or self.servo_law != "implicit"):
            raise ScenarioError("disturbance_observer", self.disturbance_observer,
                                "0 unless servo_law = 'implicit' with a control_rate (the "
                                "estimate is the implicit law's prediction error)")
        if self.rotor_inertia > 0.0 and self.coordinate == "direct":
            raise ScenarioError("rotor_inertia", self.rotor_inertia,
                                "0 in coordinate 'direct' (the nut force is the input there: no "
                                "motor is modelled); use screw_angle or nut_position")
        if self.plant_friction_scale != 1.0 and (self.lambda_up is not None
                                                 or self.lambda_down is not None):
            raise ScenarioError("plant_friction_scale", self.plant_friction_scale,
                                "1 when lambda_up or lambda_down is set (the overrides fix "
                                "Lambda, so a friction perturbation would have no effect)")
        self._check_robot()
        for key, build in (("plant_mass_scale", self.plant_arm_parameters),
                           ("plant_friction_scale", self.plant_screw)):
            if not self.mismatched:
                break
            try:
                build()
            except InvalidParameterError as e:
                raise ScenarioError(key, getattr(self, key),
                                    f"a scale giving a valid plant ({e.name}: {e.allowed})") from e

    def _check_robot(self) -> None:
        """The [robot] keys: the robot loads, per-joint keys fit it, the screw is on a
        prismatic joint, psi and the trajectory apply to it."""
        if self.paper_robot:
            if self.screw_joint not in (None, 0):
                raise ScenarioError("screw_joint", self.screw_joint,
                                    "0 or none on the paper's arm (its lift is joint 0)")
            n = 3
            kinds = ("prismatic", "revolute", "revolute")
        else:
            from pinilc.errors import ModelError, OptionalDependencyError

            try:
                robot = self.load_robot()
            except (ModelError, OptionalDependencyError) as e:
                raise ScenarioError("robot", self.robot, f"a loadable robot ({e})") from e
            n, kinds = robot.n, robot.joint_kinds
            if self.psi == "paper":
                raise ScenarioError("psi", self.psi, "'regressor' or 'auto' for robot "
                                    f"{self.robot!r} (the paper's psi is its arm's)")
            if self.trajectory == "paper":
                raise ScenarioError("trajectory", self.trajectory, "'sine', 'auto' or a file for "
                                    f"robot {self.robot!r} (the paper's q_d is its arm's)")
            if self.plant_length_scale != (1.0, 1.0):
                raise ScenarioError("plant_length_scale", list(self.plant_length_scale),
                                    "1 for a robot from a URDF (the lengths are the paper "
                                    "arm's); use plant_mass_scale")
        for spec in SCENARIO_KEYS.values():
            if spec.kind == "joints":
                self.per_joint(spec.name, n)
        if self.psi_form == "paper":
            for key in ("gamma", "theta_bound"):
                self.per_entry(key, 5, "the paper's theta has 5 entries")
        tj = self.screw_index
        if tj >= 0 and (tj >= n or kinds[tj] != "prismatic"):
            allowed = [i for i, k in enumerate(kinds) if k == "prismatic"]
            raise ScenarioError("screw_joint", tj, "the 0-based index of a prismatic joint of "
                                f"robot {self.robot!r} ({allowed or 'it has none'}), or none")
        if tj < 0 and self.rotor_inertia > 0.0:
            raise ScenarioError("rotor_inertia", self.rotor_inertia, "0 without a screw joint "
                                "(rotor_inertia is the screw motor's; use gear_rotor_inertia)")
        ratio = self.per_joint("gear_ratio", n)
        for j, r in enumerate(ratio):
            if r > 0 and kinds[j] == "prismatic":
                raise ScenarioError("gear_ratio", list(self.gear_ratio),
                                    f"0 on joint {j} (prismatic): gears drive revolute joints")
        form = self.trajectory_form
        if form not in ("paper", "sine") and not Path(form).is_file():
            raise ScenarioError("trajectory", self.trajectory, "'auto', 'paper', 'sine' or an "
                                "existing CSV / NPZ file of (t, q_d)")
        for key in ("trajectory_center", "trajectory_amplitude", "trajectory_frequency",
                    "trajectory_phase"):
            value = getattr(self, key)
            if value and len(value) not in (1, n):
                raise ScenarioError(key, list(value), f"empty, one number, or {n} (one per joint)")

    # ------------------------------------------------------------ constructors
    @classmethod
    def paper(cls) -> Scenario:
        """The paper's experiment (§III.B); equal to the shipped ``data/paper.toml``."""
        return cls()

    @classmethod
    def from_dict(cls, data: Mapping, *, context: str = "") -> Scenario:
        """Build from a flat or table-grouped mapping (as TOML gives).

        Parameters
        ----------
        data : Mapping
            ``{key: value}`` and/or ``{table: {key: value}}``; missing keys take defaults.
        context : str
            Prefix of error messages (e.g. the file name).

        Raises
        ------
        ScenarioError
            Unknown key or table (with a "did you mean" suggestion), a key in the wrong table or
            twice, or any validation error of the constructor.
        """
        with _context(context):
            flat = _flatten(data)
            return cls(**flat)

    @classmethod
    def from_toml(cls, path) -> Scenario:
        """Load a scenario file; errors name the file.

        Parameters
        ----------
        path : str or os.PathLike
            A TOML file of flat keys, optionally grouped in the tables of :data:`TABLES`.
        """
        p = Path(path)
        try:
            text = p.read_bytes().decode("utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise ScenarioError("path", str(p), f"a readable UTF-8 TOML file ({e})") from e
        return cls.from_toml_string(text, source=str(p))

    @classmethod
    def from_toml_string(cls, text: str, *, source: str = "<string>") -> Scenario:
        """Parse TOML text (as written by :meth:`to_toml`); ``source`` names it in errors."""
        toml = _toml_module()
        try:
            data = toml.loads(text)
        except toml.TOMLDecodeError as e:
            hint = ""
            if "[controller]" in text and "overwrite" in str(e):
                hint = ("; the key `controller` and the table [controller] share a name: put "
                        "`controller = ...` in [experiment] when the file has a [controller] table")
            raise ScenarioError("path", source, f"valid TOML ({e}){hint}") from e
        return cls.from_dict(data, context=source)

    # ---------------------------------------------------------------- variants
    def replace(self, **changes) -> Scenario:
        """A copy with some keys changed (validated); unknown keys raise ScenarioError."""
        for key in changes:
            if key not in SCENARIO_KEYS:
                raise _unknown_key(key, changes[key])
        return dataclasses.replace(self, **changes)

    def with_overrides(self, overrides) -> Scenario:
        """A copy with ``"key=value"`` overrides applied in order (the last one of a key wins).

        The value is parsed as a TOML value (``kp=[5, 5, 5]``, ``friction=0.19``, ``seed=3``,
        ``name="a b"``); a value that is not valid TOML is taken as a bare string
        (``coordinate=direct``). ``none`` (or ``null``) resets an optional key
        (``lambda_up=none``). A key may carry its table, ``screw.friction=0.19``.

        Parameters
        ----------
        overrides : str or iterable of str
            The overrides.

        Raises
        ------
        ScenarioError
            Naming the override, the key, the value and what is allowed.
        """
        if isinstance(overrides, str):
            overrides = [overrides]
        changes, source = {}, {}
        for text in overrides:
            with _context(f"override {text!r}"):
                key, value = parse_override(text)
            changes[key] = value
            source[key] = text
        try:
            return self.replace(**changes)
        except ScenarioError as e:
            # Name the override that set the rejected key (or all of them for a combination).
            where = (f"override {source[e.name]!r}" if e.name in source else
                     "overrides " + ", ".join(repr(t) for t in overrides))
            raise ScenarioError(e.name, e.value, e.allowed, where) from e

    # ---------------------------------------------------------------- exports
    def to_dict(self) -> dict:
        """Flat ``{key: value}`` of plain Python values (vectors as lists, unset as None)."""
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in ((k, getattr(self, k)) for k in SCENARIO_KEYS)}

    def to_toml(self) -> str:
        """TOML text grouped in tables, one commented line per key; :meth:`from_toml` reads it
        back to an equal scenario. Unset optional keys are written as comments."""
        lines = [f"# pinilc scenario {self.name!r}; "
                 "keys documented by pinilc.sim.scenario.describe_keys()"]
        for table in TABLES:
            lines += ["", f"[{table}]"]
            for spec in SCENARIO_KEYS.values():
                if spec.table != table:
                    continue
                value = getattr(self, spec.name)
                unit = f" [{spec.unit}]" if spec.unit else ""
                if value is None:
                    lines.append(f"# {spec.name} = (unset: {spec.none_means}){unit}")
                else:
                    lines.append(f"{spec.name} = {toml_value(value)}  #{unit} {spec.range_text}")
        return "\n".join(lines) + "\n"

    # --------------------------------------------------------- derived objects
    def arm_parameters(self) -> ArmParameters:
        """The arm's masses and lengths (§III.B) as
        :class:`~pinilc.model.parameters.ArmParameters`."""
        return ArmParameters(m1=self.m1, m2=self.m2, m3=self.m3, l1=self.l1, l2=self.l2,
                             g=self.g)

    def screw(self) -> ScrewNut:
        """The screw-nut transmission (eqs. (3)-(4)) as
        :class:`~pinilc.model.transmission.ScrewNut`."""
        return ScrewNut(pitch=self.pitch, radius=self.radius, thread_angle=self.thread_angle,
                        friction=self.friction, lead_angle_mode=self.lead_angle_mode)

    @property
    def mismatched(self) -> bool:
        """True when the simulated plant differs from the nominal model (plant_*_scale)."""
        return (any(x != 1.0 for x in self.plant_mass_scale)
                or self.plant_length_scale != (1.0, 1.0) or self.plant_friction_scale != 1.0)

    # ------------------------------------------------------------ the robot
    @property
    def paper_robot(self) -> bool:
        """True for the paper's arm (``robot = "paper"``, built from the [arm] keys)."""
        return self.robot == "paper"

    def load_robot(self):
        """The nominal :class:`~pinilc.model.robot.Robot` (the paper's :class:`Arm` from the
        [arm] keys; another robot from its URDF, cached)."""
        if self.paper_robot:
            from pinilc.model.arm import Arm

            return Arm.from_parameters(self.arm_parameters())
        from pinilc.model.robots import load_robot

        return load_robot(self.robot, lock=self.lock, g=self.g)

    @property
    def n_joints(self) -> int:
        """Degrees of freedom of the robot."""
        return 3 if self.paper_robot else self.load_robot().n

    @property
    def screw_index(self) -> int:
        """The screw-driven joint (0-based), -1 for none."""
        if self.screw_joint is not None:
            return self.screw_joint
        return 0 if self.paper_robot else -1

    @property
    def psi_form(self) -> str:
        """'paper' or 'regressor' (``psi = "auto"`` resolved)."""
        if self.psi != "auto":
            return self.psi
        return "paper" if self.paper_robot else "regressor"

    @property
    def trajectory_form(self) -> str:
        """'paper', 'sine' or a file path (``trajectory = "auto"`` resolved)."""
        if self.trajectory != "auto":
            return self.trajectory
        return "paper" if self.paper_robot else "sine"

    def per_joint(self, key: str, n: int | None = None) -> tuple[float, ...]:
        """The value of a per-joint (or per-entry) key for ``n`` joints (default: the robot's).

        ``n`` numbers are used as given; one number applies to every joint, and so does the
        key's default (the paper's, e.g. kp = [10, 10, 10]: the same number for every joint).

        Raises
        ------
        ScenarioError
            Naming the key, its value and how many numbers the robot needs.
        """
        n = self.n_joints if n is None else int(n)
        return self.per_entry(key, n, f"one per joint of robot {self.robot!r}")

    def per_entry(self, key: str, count: int, what: str = "") -> tuple[float, ...]:
        """A list key resolved to ``count`` numbers (as :meth:`per_joint`); ``what`` says what
        the entries are, for the error."""
        value = getattr(self, key)
        if len(value) == count:
            return tuple(value)
        default = SCENARIO_KEYS[key].default
        if len(value) == 1 or (tuple(value) == tuple(default) and len(value) >= 1
                               and all(x == value[0] for x in value)):
            return (value[0],) * count
        what = f" ({what})" if what else ""
        raise ScenarioError(key, list(value), f"{count} numbers{what} or one number for all")

    def gears(self) -> dict:
        """``{joint index: Gear}`` of the joints with gear_ratio > 0."""
        from pinilc.model.transmission import Gear

        n = self.n_joints
        ratio = self.per_joint("gear_ratio", n)
        if not any(r > 0 for r in ratio):
            return {}
        inertia, coulomb, viscous = (self.per_joint(k, n) for k in (
            "gear_rotor_inertia", "gear_coulomb", "gear_viscous"))
        return {j: Gear(ratio[j], inertia[j], coulomb[j], viscous[j])
                for j in range(n) if ratio[j] > 0}

    def plant_arm_parameters(self) -> ArmParameters:
        """The simulated plant's masses and lengths: the arm's times ``plant_mass_scale`` and
        ``plant_length_scale`` (equal to :meth:`arm_parameters` by default)."""
        if not self.mismatched:
            return self.arm_parameters()
        s, ls = self.per_joint("plant_mass_scale", 3), self.plant_length_scale
        return ArmParameters(m1=self.m1 * s[0], m2=self.m2 * s[1], m3=self.m3 * s[2],
                             l1=self.l1 * ls[0], l2=self.l2 * ls[1], g=self.g)

    def plant_screw(self) -> ScrewNut:
        """The simulated plant's screw: friction times ``plant_friction_scale``."""
        if self.plant_friction_scale == 1.0:
            return self.screw()
        return ScrewNut(pitch=self.pitch, radius=self.radius, thread_angle=self.thread_angle,
                        friction=self.friction * self.plant_friction_scale,
                        lead_angle_mode=self.lead_angle_mode)

    def lambdas(self) -> tuple[float, float]:
        """(Lambda_u, Lambda_d) [-] used in eq. (3), T = F r Lambda.

        Each is the override (``lambda_up`` / ``lambda_down``) if set, else eq. (4) evaluated on
        :meth:`screw`. ``lambda_convention = "paper"`` returns Lambda_d positive, as the paper
        quotes it (0.1046); ``"signed"`` returns eq. (4) literally (negative for a self-locking
        screw), and a ``lambda_down`` override (given positive) is then negated.
        """
        screw = None
        if self.lambda_up is None or self.lambda_down is None:
            screw = self.screw()
        up = self.lambda_up if self.lambda_up is not None else screw.lambda_up
        down = self.lambda_down if self.lambda_down is not None else screw.lambda_down
        if self.lambda_convention == "signed":
            down = -down
        return up, down

    # ------------------------------------------------------------ step counts
    @property
    def n_steps(self) -> int:
        """Integration steps per trial, duration / dt [-]."""
        return round(self.duration / self.dt)

    @property
    def output_stride(self) -> int:
        """Integration steps per stored sample, 1 / (output_rate dt) [-]."""
        return round(1.0 / (self.output_rate * self.dt))


#: Metadata of every key, in field order: ``{name: KeySpec}`` (defaults from :class:`Scenario`).
SCENARIO_KEYS: dict[str, KeySpec] = {}
_FIELD_DEFAULTS = {f.name: f.default for f in dataclasses.fields(Scenario)}
if [s.name for s in _SPECS] != list(_FIELD_DEFAULTS):  # pragma: no cover - developer error
    raise RuntimeError("pinilc.sim.scenario: _SPECS and the Scenario fields disagree")
for _s in _SPECS:
    SCENARIO_KEYS[_s.name] = dataclasses.replace(_s, default=_FIELD_DEFAULTS[_s.name])
del _s


# --------------------------------------------------------------------------- helpers
class _context:
    """Re-raise a ScenarioError with ``prefix`` in front of its message."""

    def __init__(self, prefix: str):
        self.prefix = prefix

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if self.prefix and exc_type is not None and issubclass(exc_type, ScenarioError) \
                and not getattr(exc, "_has_context", False):
            new = ScenarioError(exc.name, exc.value, exc.allowed, self.prefix)
            new._has_context = True
            raise new from exc
        return False


def _unknown_key(key, value, table: str | None = None) -> ScenarioError:
    where = f" in table [{table}]" if table else ""
    return ScenarioError(str(key), value,
                         f"a known key (`{key}`{where} is not a scenario key"
                         f"{_suggest(str(key), SCENARIO_KEYS).replace(' (', '; ').rstrip(')')}); "
                         "the keys are listed by pinilc.sim.scenario.describe_keys()")


def _flatten(data: Mapping) -> dict:
    """Flat ``{key: value}`` from a mapping of keys and tables; rejects misplaced keys."""
    if not isinstance(data, Mapping):
        raise ScenarioError("scenario", data, "a mapping of keys (and tables of keys)")
    flat: dict = {}
    where: dict = {}

    def put(key, value, table):
        if key not in SCENARIO_KEYS:
            raise _unknown_key(key, value, table)
        spec = SCENARIO_KEYS[key]
        if table is not None and spec.table != table:
            raise ScenarioError(key, value, f"`{key}` in table [{spec.table}] or at top level, "
                                f"not in [{table}]")
        if key in flat:
            first = f"table [{where[key]}]" if where[key] else "top level"
            second = f"table [{table}]" if table else "top level"
            raise ScenarioError(key, value, f"each key given once (it is also set at {first}; "
                                f"here at {second})")
        flat[key] = value
        where[key] = table

    for key, value in data.items():
        if isinstance(value, Mapping):
            # A mapping is a table ([controller] is a table, controller = "pd" a key).
            if key not in TABLES and key in SCENARIO_KEYS:
                raise ScenarioError(key, value, f"{SCENARIO_KEYS[key].allowed} (a value, not a "
                                    "table)")
            if key not in TABLES:
                raise ScenarioError(f"[{key}]", value,
                                    "one of the tables " + ", ".join(f"[{t}]" for t in TABLES)
                                    + _suggest(key, TABLES))
            for sub, v in value.items():
                if isinstance(v, Mapping):
                    raise ScenarioError(f"{key}.{sub}", v, "a key = value; tables do not nest")
                put(sub, v, key)
        else:
            put(key, value, None)
    return flat


def parse_override(text: str) -> tuple[str, object]:
    """Split ``"key=value"`` and parse the value as TOML (bare strings allowed).

    Returns
    -------
    tuple
        ``(key, value)``; ``value`` is not validated yet (the constructor does that), except that
        the key must exist.
    """
    if not isinstance(text, str) or "=" not in text:
        raise ScenarioError("override", text,
                            "a string 'key=value', e.g. 'friction=0.19' or 'kp=[5, 5, 5]'")
    key, raw = (part.strip() for part in text.split("=", 1))
    if "." in key:
        table, key = key.split(".", 1)
        if key in SCENARIO_KEYS and SCENARIO_KEYS[key].table != table:
            raise ScenarioError(f"{table}.{key}", raw,
                                f"key `{key}` in table [{SCENARIO_KEYS[key].table}] "
                                f"(write {SCENARIO_KEYS[key].table}.{key} or just {key})")
    if key not in SCENARIO_KEYS:
        raise _unknown_key(key, raw)
    if not raw:
        raise ScenarioError(key, raw, "a value after '=': " + SCENARIO_KEYS[key].allowed)
    if SCENARIO_KEYS[key].kind in ("optional_float", "optional_int", "names") and \
            raw.lower() in _NONE_WORDS:
        return key, None
    toml = _toml_module()
    try:
        parsed = toml.loads(f"v = {raw}")
    except toml.TOMLDecodeError:
        return key, raw
    if list(parsed) != ["v"]:
        return key, raw
    return key, parsed["v"]


def toml_value(value) -> str:
    """A Python value (str, int, float, bool, list/tuple of them) as TOML text."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        x = float(value)
        if not math.isfinite(x):
            return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
        return repr(x)
    if isinstance(value, str):
        out = []
        for ch in value:
            if ch in '"\\':
                out.append("\\" + ch)
            elif ord(ch) < 0x20 or ord(ch) == 0x7F:
                out.append(f"\\u{ord(ch):04x}")
            else:
                out.append(ch)
        return '"' + "".join(out) + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"toml_value: cannot write {value!r} ({type(value).__name__})")


def _default_text(spec: KeySpec) -> str:
    if spec.default is None:
        return "none"
    if spec.kind in ("vector", "joints", "list"):
        return "[" + ", ".join(_num(x) for x in spec.default) + "]"
    if spec.kind == "float":
        return _num(spec.default) if abs(spec.default) >= 1e-3 else repr(spec.default)
    return toml_value(spec.default)


def describe_keys() -> str:
    """Markdown table of every scenario key: table, type, default, allowed, unit, meaning."""
    rows = ["| key | table | type | default | allowed | unit | meaning |",
            "|---|---|---|---|---|---|---|"]
    for spec in SCENARIO_KEYS.values():
        allowed = spec.range_text + (f"; {spec.note}" if spec.note else "")
        if spec.kind == "optional_float":
            allowed += ", or none"
        cells = [f"`{spec.name}`", spec.table, spec.type_text, f"`{_default_text(spec)}`",
                 allowed, spec.unit, spec.doc]
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows) + "\n"


def shipped_scenario_path(name: str):
    """The :class:`importlib.resources` path of a scenario shipped in ``pinilc/data``."""
    if name not in SHIPPED_SCENARIOS:
        raise ScenarioError("name", name, "one of the shipped scenarios "
                            + ", ".join(map(repr, SHIPPED_SCENARIOS)) + _suggest(name,
                                                                                  SHIPPED_SCENARIOS))
    return resources.files("pinilc").joinpath("data", f"{name}.toml")


def load_scenario(path_or_name, overrides=()) -> Scenario:
    """Load a scenario file, or a shipped scenario by name, with ``key=value`` overrides.

    Parameters
    ----------
    path_or_name : str, os.PathLike or Scenario
        A name of :data:`SHIPPED_SCENARIOS` (``"paper"``) always means the shipped file (write
        ``./paper`` for a local file of that name); anything else is a path to a TOML file. A
        :class:`Scenario` is taken as it is.
    overrides : iterable of str
        Applied as :meth:`Scenario.with_overrides` does. A file that is invalid on its own but
        valid with the overrides (``--set`` repairing a bad key) loads; otherwise the file's own
        error is raised.
    """
    overrides = [overrides] if isinstance(overrides, str) else list(overrides)
    if isinstance(path_or_name, Scenario):
        return path_or_name.with_overrides(overrides) if overrides else path_or_name
    if isinstance(path_or_name, str) and path_or_name in SHIPPED_SCENARIOS:
        text = shipped_scenario_path(path_or_name).read_text(encoding="utf-8")
        source = f"pinilc/data/{path_or_name}.toml"
    else:
        p = Path(path_or_name)
        if not p.is_file():
            raise ScenarioError("scenario", str(path_or_name),
                                "a path to an existing TOML file or a shipped name: "
                                + ", ".join(map(repr, SHIPPED_SCENARIOS))
                                + _suggest(str(path_or_name), SHIPPED_SCENARIOS))
        try:
            text = p.read_bytes().decode("utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise ScenarioError("path", str(p), f"a readable UTF-8 TOML file ({e})") from e
        source = str(p)
    try:
        scenario = Scenario.from_toml_string(text, source=source)
    except ScenarioError as own:
        if not overrides:
            raise
        try:  # the overrides may repair the file: merge them before validating
            data = _toml_module().loads(text)
            with _context(source):
                flat = _flatten(data)
            for item in overrides:
                with _context(f"override {item!r}"):
                    key, value = parse_override(item)
                flat[key] = value
            with _context(f"{source} with the overrides"):
                return Scenario(**flat)
        except (ScenarioError, _toml_module().TOMLDecodeError):
            raise own from None
    return scenario.with_overrides(overrides) if overrides else scenario


__all__ = [
    "ADAPTATIONS", "CONTROLLERS", "COORDINATES", "ENGINES", "LAMBDA_CONVENTIONS", "SCENARIO_KEYS",
    "SCHEMES",
    "SHIPPED_SCENARIOS", "SIGNS", "TABLES", "KeySpec", "Scenario", "describe_keys",
    "load_scenario", "parse_override", "shipped_scenario_path", "toml_value",
]
