"""The scenario's keys, declared once each, in one frozen dataclass per TOML table.

Each field is a key: its annotation, its default and its :class:`~pinilc.sim.scenario.keys.
KeySpec` (type, allowed values, unit, meaning) in one :func:`~pinilc.sim.scenario.keys.key`
call. :class:`~pinilc.sim.scenario.model.Scenario` inherits every table, so its fields are these,
in the order of :data:`TABLE_CLASSES`; the table a key may be grouped in is the class declaring it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pinilc.control import CONTROLLERS as _CONTROLLER_CLASSES
from pinilc.control.adaptive_ilc import ADAPTATION_SETTINGS
from pinilc.control.base import LEARNING_SETTINGS, PD_SETTINGS
from pinilc.control.feedforward import FEEDFORWARD_SETTINGS
from pinilc.control.joint_friction import FRICTION_SETTINGS
from pinilc.errors import InvalidParameterError
from pinilc.model.parameters import PAPER_ARM
from pinilc.model.plant import COORDINATES, LAMBDA_CONVENTIONS
from pinilc.model.screw import LEAD_ANGLE_MODES, PAPER_SCREW
from pinilc.sim.engines import ENGINES
from pinilc.sim.kernel.servo import MAX_DELAY, SERVO_LAWS
from pinilc.sim.kernel.step import SCHEMES, SIGNS
from pinilc.sim.scenario.keys import MAX_JOINTS, NONNEG, POS, KeySpec, key, specs_of

#: Choices of the string keys: each registry is defined once, where its concept lives.
CONTROLLERS = tuple(_CONTROLLER_CLASSES)
#: Which simulator runs the plant (key ``plant``): pinilc's step, MuJoCo, or Drake.
PLANTS = ("builtin", "mujoco", "drake")
#: The plants another simulator steps (pinilc.ServoController in an outer loop).
EXTERNAL_PLANTS = ("mujoco", "drake")
#: MuJoCo's integrators (``mjtIntegrator``), key ``mujoco_integrator``.
MUJOCO_INTEGRATORS = ("Euler", "implicitfast", "implicit", "RK4")
#: Largest seed: what a TOML integer (64-bit signed) holds.
SEED_MAX = 2**63 - 1
#: Largest encoder resolution: the quantised angle round(q / dq) stays far inside an int64 (and
#: the resolution inside an int32) for any angle the step allows.
ENCODER_COUNTS_MAX = 2**31


@dataclass(frozen=True)
class ExperimentKeys:
    """[experiment]: the law, the number and length of the trials, the time step, the engine."""

    name: str = key("paper", "str", "label of the experiment (used in titles and files)")
    controller: str = key(
        "adaptive_ilc", "str", "control law: the paper's adaptive ILC (eq. (7)) or a baseline of "
        "§I", choices=CONTROLLERS)
    iterations: int = key(5, "int", "number of trials i (§III.B: 5)", low=1, high=100000)
    duration: float = key(4.0, "float", "length T of one trial (§III.B: 4 s)", unit="s", **POS)
    dt: float = key(
        5e-5, "float", "fixed integration step (not given in the paper, which used Simulink)",
        unit="s", note="at most duration/10, and duration/dt an integer (within 1e-9)", **POS)
    output_rate: float = key(
        1000.0, "float", "sampling rate of the stored trajectories (metrics use every step)",
        unit="Hz", note="1/output_rate a multiple of dt and < duration (>= 2 output samples)",
        **POS)
    scheme: str = key(
        "implicit", "str", "time discretisation of a trial (see pinilc.sim.simulate)",
        choices=SCHEMES)
    engine: str = key("auto", "str", "simulation engine", choices=ENGINES)


@dataclass(frozen=True)
class ControllerKeys:
    """[controller]: the settings the laws share -- the PD gains, eq. (7)'s gains and robust
    updates, the feed-forward ILC's P-type gain, the friction columns, the learned feedforward
    (each declared by its piece in :mod:`pinilc.control`) -- and the sampled-data controller
    (servo rate, delay, encoder, observer). A setting of one law only is in that law's table,
    ``[controller.<law>]`` (:func:`law_tables`)."""

    kp: tuple[float, ...] = PD_SETTINGS["kp"]
    kd: tuple[float, ...] = PD_SETTINGS["kd"]
    gamma: tuple[float, ...] = ADAPTATION_SETTINGS["gamma"]
    sign: str = key(
        "exact", "str", "sgn(e') of phi in eq. (7): exact, or the smooth tanh(e'/sign_epsilon)",
        choices=SIGNS)
    sign_epsilon: float = key(
        1e-3, "float", "boundary-layer width of sign = 'tanh'", unit="coordinate units/s", **POS)
    ilc_position_gain: tuple[float, ...] = LEARNING_SETTINGS["ilc_position_gain"]
    adaptation: str = ADAPTATION_SETTINGS["adaptation"]
    theta_bound: tuple[float, ...] = ADAPTATION_SETTINGS["theta_bound"]
    leakage: float = ADAPTATION_SETTINGS["leakage"]
    deadzone: tuple[float, ...] = ADAPTATION_SETTINGS["deadzone"]
    friction_columns: str = FRICTION_SETTINGS["friction_columns"]
    friction_width: float = FRICTION_SETTINGS["friction_width"]
    control_rate: float | None = key(
        None, "optional_float", "sampled-data controller: the law evaluated from the measured e, "
        "e' at this rate and held (zero-order hold) in between; none = continuous-time law at "
        "every step", unit="Hz", note="1/(control_rate dt) an integer in 1..duration/dt",
        none_means="law at every step", **POS)
    # servo-rate control (pinilc.sim.kernel.servo): the sampled controller's law and realism
    servo_law: str = key(
        "zoh", "str", "law of the sampled controller (control_rate): 'zoh' = eq. (7) at the "
        "measured e, e', held; 'implicit' = eq. (7) with the next-sample velocity error "
        "predicted by the nominal model and the sign term solved exactly (implicit discrete-time "
        "sliding mode)", choices=SERVO_LAWS, note="'implicit' needs a control_rate")
    control_delay: int = key(
        0, "int", "computation delay of the sampled controller: the command computed at t_k is "
        "applied from t_k + delay / control_rate (the implicit law predicts over it)",
        unit="samples", low=0, high=MAX_DELAY,
        note="> 0 needs a control_rate; fewer than a trial's samples (duration * control_rate)")
    encoder_counts: int = key(
        0, "int", "encoder counts per motor revolution of the sampled controller's position "
        "measurement (joint 1 on the screw's motor shaft, joints 2-3 direct drive); the velocity "
        "is the backward difference; 0 = ideal measurement", unit="counts/rev", low=0,
        high=ENCODER_COUNTS_MAX, note="> 0 needs a control_rate")
    q_filter_cutoff: float = key(
        0.0, "float", "cutoff of the zero-phase first-order Q-filter applied to the learning "
        "memory between trials (forward-backward, unit DC gain); 0 = no filter", unit="Hz",
        **NONNEG)
    learned_feedforward: str = FEEDFORWARD_SETTINGS["learned_feedforward"]
    feedforward_gain: float = FEEDFORWARD_SETTINGS["feedforward_gain"]
    feedforward_cutoff: float = FEEDFORWARD_SETTINGS["feedforward_cutoff"]
    disturbance_observer: float = key(
        0.0, "float", "gain g of the implicit servo law's disturbance estimate: the last "
        "sample's prediction error of the nominal model, low-pass filtered d^ <- (1 - g) d^ + g "
        "estimate, added to the prediction; 0 = none (eq. (7) alone)", low=0.0, high=1.0,
        note="> 0 needs servo_law = 'implicit'")
    observer_order: int = key(
        0, "int", "extrapolation of the disturbance estimate over the samples ahead: 0 = the "
        "last sample's value held, 1 = plus its filtered slope per sample (only while the screw "
        "keeps its direction)", low=0, high=1)
    servo_bandwidth: tuple[float, ...] = key(
        (0.0, 0.0, 0.0), "joints", "closed-loop bandwidth per joint setting Kp = m_jj (2 pi "
        "f)^2, Kd = 2 zeta (2 pi f) m_jj with the nominal m_jj at q_d(0) in the coordinate's "
        "units; 0 = use kp, kd", unit="Hz", **NONNEG)
    servo_damping: tuple[float, ...] = key(
        (1.0, 1.0, 1.0), "joints", "damping ratio zeta per joint of servo_bandwidth", **POS)


@dataclass(frozen=True)
class PlantKeys:
    """[plant]: the joint-1 coordinate, Lambda of eq. (3), actuator limits, model mismatch, and
    which simulator runs the plant."""

    coordinate: str = key(
        "screw_angle", "str", "joint-1 coordinate: screw rotation phi with motor torque (eq. (8) "
        "literally), nut travel with motor torque, or nut travel with the force on the nut (no "
        "screw)", choices=COORDINATES)
    lambda_up: float | None = key(
        None, "optional_float", "Lambda_u of eq. (3) overriding eq. (4) (e.g. the 0.3064 quoted "
        "in §III.C)", **POS)
    lambda_down: float | None = key(
        None, "optional_float", "Lambda_d of eq. (3) overriding eq. (4), given as the positive "
        "number the paper quotes (e.g. 0.1428 in §III.C); negated when lambda_convention = "
        "'signed'", **POS)
    lambda_convention: str = key(
        "paper", "str", "sign of Lambda_d: 'paper' = positive as quoted (0.1046), 'signed' = eq. "
        "(4) literally (negative for a self-locking screw)", choices=LAMBDA_CONVENTIONS)
    rotor_inertia: float = key(
        0.0, "float", "motor rotor (plus screw) inertia J on joint 1's shaft, not in the paper: "
        "adds J to m11 in screw_angle and J / (r tan(delta)) in nut_position (unknown to the "
        "controllers)", unit="kg m^2", note="0 in coordinate 'direct' (no motor modelled)",
        **NONNEG)
    torque_limit: tuple[float, ...] = key(
        (0.0, 0.0, 0.0), "joints", "saturation |u_j| <= limit_j of the applied commands (joint "
        "1: motor torque T; the nut force [N] in 'direct'); 0 = no limit", unit="N m", **NONNEG)
    plant_mass_scale: tuple[float, ...] = key(
        (1.0, 1.0, 1.0), "joints", "model mismatch: the simulated plant's m1, m2, m3 are these "
        "times the arm's (the controller keeps the nominal values); for another robot the mass "
        "and inertia of the body each joint moves", **POS)
    plant_length_scale: tuple[float, ...] = key(
        (1.0, 1.0), "vector", "model mismatch: the simulated plant's l1, l2 are these times the "
        "arm's; for another robot one number: every link length (inertias follow, masses "
        "kept)", length=2, broadcast=True, **POS)
    plant_friction_scale: float = key(
        1.0, "float", "model mismatch: the simulated screw's friction f is this times the "
        "scenario's (Lambda of eq. (4) follows; the controller keeps the nominal one)",
        note="1 when lambda_up or lambda_down is set; the scaled screw must not jam", **NONNEG)
    plant_damping: tuple[float, ...] = key(
        (0.0,), "joints", "model mismatch: viscous friction b_j q'_j per joint that the "
        "simulated plant has and the controller's model does not, joint side, in Pinocchio's "
        "joint coordinates: on a screw joint (the paper's joint 1) b_1 x' acts on the nut in "
        "N s/m in every coordinate (screw_angle and nut_position feel it through the screw, T "
        "= F r Lambda; direct as the nut force); added to the plant's joint friction like "
        "gear_viscous, in MuJoCo to dof_damping", unit="N m s/rad (N s/m on a prismatic joint)",
        **NONNEG)
    plant_coulomb: tuple[float, ...] = key(
        (0.0,), "joints", "model mismatch: Coulomb (dry) friction Fc_j sgn(q'_j) per joint that "
        "the simulated plant has and the controller's model does not, joint side, in "
        "Pinocchio's joint coordinates (on a screw joint a force in N on the nut, in every "
        "coordinate, as plant_damping); the built-in step applies it explicitly with the sign "
        "of the step's start velocity (it chatters about q' = 0 at a coarse dt), MuJoCo as "
        "dof_frictionloss (it sticks)", unit="N m (N on a prismatic joint)", **NONNEG)
    plant_payload_mass: float = key(
        0.0, "float", "model mismatch: mass of a point-like payload rigidly fixed to the last "
        "moving link (the tool), unknown to the controller; 0 = none", unit="kg", **NONNEG)
    plant_payload_com: tuple[float, ...] = key(
        (0.0, 0.0, 0.0), "vector", "centre of mass of plant_payload_mass in the frame of the "
        "last moving joint (Pinocchio's joint frame, MuJoCo's body frame: for a URDF robot the "
        "child link frame of the last non-locked joint; on the paper's arm the forearm's frame "
        "at the elbow, x along the forearm, so (l2, 0, 0) is the tool point); the payload is a "
        "solid sphere of radius 1 cm about it", unit="m", length=3,
        note="(0, 0, 0) while plant_payload_mass = 0")
    plant: str = key(
        "builtin", "str", "which simulator runs the plant: pinilc's own step, or MuJoCo or "
        "Drake (pinilc.sim.plants.drake_plant) through pinilc.ServoController", choices=PLANTS)
    mujoco_timestep: float | None = key(
        None, "optional_float", "MuJoCo's integration step", unit="s",
        note="needs plant = 'mujoco'", none_means="dt", **POS)
    mujoco_integrator: str = key(
        "implicitfast", "str", "MuJoCo's integrator", choices=MUJOCO_INTEGRATORS,
        note="other than 'implicitfast' needs plant = 'mujoco'")


@dataclass(frozen=True)
class ScrewKeys:
    """[screw]: the screw-nut transmission of eqs. (3)-(4) (§III.B)."""

    pitch: float = key(
        PAPER_SCREW["pitch"], "float", "screw pitch p (§III.B: 5 mm)", unit="m", **POS)
    radius: float = key(
        PAPER_SCREW["radius"], "float", "mean thread radius r (§III.B: 16 mm; the paper says "
        "'diameter')", unit="m", **POS)
    thread_angle: float = key(
        PAPER_SCREW["thread_angle"], "float", "tooth type (flank) angle psi of eq. (4) (§III.B: "
        "15 deg)", unit="deg", low=0.0, high=90.0, low_open=True, high_open=True)
    friction: float = key(
        PAPER_SCREW["friction"], "float", "sliding friction coefficient f of eq. (4) (§III.B: "
        "0.15; §III.C: 0.19)", note="below the jamming value cos(alpha_n)/tan(delta) of the screw",
        **NONNEG)
    lead_angle_mode: str = key(
        "paper", "str", "lead angle delta = p/(2 pi r) as printed ('paper') or atan(p/(2 pi r)) "
        "('exact')", choices=LEAD_ANGLE_MODES)


@dataclass(frozen=True)
class ArmKeys:
    """[arm]: the masses and lengths of the paper's arm (§III.B), and gravity."""

    m1: float = key(
        PAPER_ARM["m1"], "float", "mass of the nut and connecting element (§III.B)", unit="kg",
        **POS)
    m2: float = key(PAPER_ARM["m2"], "float", "mass of the rear arm (§III.B)", unit="kg", **POS)
    m3: float = key(PAPER_ARM["m3"], "float", "mass of the forearm (§III.B)", unit="kg", **POS)
    l1: float = key(
        PAPER_ARM["l1"], "float", "length of the rear arm (§III.B: 350 mm)", unit="m", **POS)
    l2: float = key(
        PAPER_ARM["l2"], "float", "length of the forearm (§III.B: 280 mm)", unit="m", **POS)
    g: float = key(
        PAPER_ARM["g"], "float", "gravitational acceleration, along -z (0 allowed)", unit="m/s^2",
        **NONNEG)


@dataclass(frozen=True)
class DisturbanceKeys:
    """[disturbance]: the disturbance of eq. (6) and its seed."""

    disturbance_amplitude: float = key(
        1.0, "float", "a in d_i(t) = d_m sin(t), d_m uniform in [-a, a] per iteration (eq. (6), "
        "§III.B: a = 1); 0 = no disturbance; units of tau", **NONNEG)
    seed: int = key(0, "int", "seed of numpy.random.default_rng for the d_m draws", low=0,
                    high=SEED_MAX)


@dataclass(frozen=True)
class RobotKeys:
    """[robot]: the arm (the paper's or a URDF), its locked joints, screw joint, gears, psi and
    the desired motion."""

    robot: str = key(
        "paper", "str", "the arm: 'paper' (the paper's, built from [arm]), a URDF path, or a "
        "name of example-robot-data (`pinilc robots` lists them: ur5, panda, ...)")
    lock: tuple[str, ...] | None = key(
        None, "names", "joints fixed at their reference configuration "
        "(pinocchio.buildReducedModel)",
        none_means="the robot's default: the Panda's fingers, else none")
    screw_joint: int | None = key(
        None, "optional_int", "0-based index of the prismatic joint driven through the screw-nut "
        "of [screw] (eqs. (3)-(4)), in the joint-1 coordinate", low=0, high=MAX_JOINTS - 1,
        none_means="joint 0 on the paper's arm, no screw on another robot")
    psi: str = key(
        "auto", "str", "psi of eq. (7): the paper's hand-derived 3 x 4 form (eq. (2)), or "
        "'regressor': psi zeta = C(q, q') q'_d + G(q) through Pinocchio's joint-torque regressor "
        "(base parameters; any robot); 'auto' = paper on the paper's arm, regressor elsewhere",
        choices=("auto", "paper", "regressor"))
    gear_ratio: tuple[float, ...] = key(
        (0.0,), "joints", "gear ratio N per joint (0 = no gear); the command is the motor torque "
        "referred to the joint, N T", **NONNEG)
    gear_rotor_inertia: tuple[float, ...] = key(
        (0.0,), "joints", "motor rotor inertia J_m per geared joint, reflected as N^2 J_m "
        "(model.armature)", unit="kg m^2", **NONNEG)
    gear_coulomb: tuple[float, ...] = key(
        (0.0,), "joints", "Coulomb friction Fc sgn(q') per geared joint (joint side)", unit="N m",
        **NONNEG)
    gear_viscous: tuple[float, ...] = key(
        (0.0,), "joints", "viscous friction b q' per geared joint (joint side)", unit="N m s/rad",
        **NONNEG)
    gear_efficiency_forward: tuple[float, ...] = key(
        (1.0,), "joints", "efficiency eta_f per geared joint while the motor drives the load "
        "(u q' > 0: the joint receives eta_f u); 1 = lossless", low=0.0, high=1.0,
        low_open=True)
    gear_efficiency_backward: tuple[float, ...] = key(
        (1.0,), "joints", "efficiency eta_b per geared joint while the load drives the motor "
        "(u q' < 0: the joint feels u / eta_b); 1 = lossless; a self-locking gear (<= 0) is "
        "not modelled", low=0.0, high=1.0, low_open=True)
    trajectory: str = key(
        "auto", "str", "q_d(t): 'paper' (§III.B's sinusoids, 3 joints), 'sine' (q_i = c_i + a_i "
        "sin(2 pi f_i t + phi_i) inside the URDF's limits), 'exciting' (a Fourier series of "
        "period duration chosen for cond(Fbar) inside the limits, "
        "pinilc.sim.trajectories.excitation), a CSV/NPZ file of (t, q_d), or 'auto' (paper on "
        "the paper's arm, sine elsewhere)")
    trajectory_center: tuple[float, ...] = key(
        (), "list", "c_i of trajectory = 'sine' (empty: mid-range, or the reference "
        "configuration)", unit="rad or m")
    trajectory_amplitude: tuple[float, ...] = key(
        (), "list", "a_i of trajectory = 'sine' (empty: from the limits)", unit="rad or m",
        **NONNEG)
    trajectory_frequency: tuple[float, ...] = key(
        (), "list", "f_i of trajectory = 'sine' (empty: from the velocity limits)", unit="Hz",
        **NONNEG)
    trajectory_phase: tuple[float, ...] = key(
        (), "list", "phi_i of trajectory = 'sine' (empty: 0, pi/2 alternating, like §III.B's "
        "sin/cos)", unit="rad")


_ANNOTATIONS = {"str": str, "int": int, "float": float, "optional_float": float | None,
                "optional_int": int | None, "names": tuple[str, ...] | None}


def law_tables(controllers) -> dict[str, type]:
    """``{"controller.<law>": table class}``: one frozen dataclass of the keys each law of the
    registry ``controllers`` declares as its own (:attr:`~pinilc.control.base.Controller.
    settings`, of the class itself), in the registry's order; laws without settings have no
    table."""
    out = {}
    for name, cls in controllers.items():
        own = vars(cls).get("settings") or {}
        if not own:
            continue
        fields = []
        for key_name, f in own.items():
            if not isinstance(f, dataclasses.Field) or "spec" not in f.metadata:
                raise InvalidParameterError(f"{cls.__name__}.settings[{key_name!r}]", f,
                                            "a pinilc.settings.key(...) declaration")
            annotation = _ANNOTATIONS.get(f.metadata["spec"].kind, tuple[float, ...])
            fields.append((key_name, annotation,
                           dataclasses.field(default=f.default, metadata=f.metadata)))
        table = dataclasses.make_dataclass(f"{cls.__name__}Keys", fields, frozen=True)
        table.__module__ = __name__
        table.__doc__ = f"[controller.{name}]: the settings of the law {name!r} alone."
        out[f"controller.{name}"] = table
    return out


#: The law tables, ``{"controller.<law>": class}`` (:func:`law_tables` of the registry).
LAW_TABLE_CLASSES = law_tables(_CONTROLLER_CLASSES)
#: The law each law table belongs to: ``{"controller.<law>": "<law>"}``.
LAW_TABLES = {table: table.split(".", 1)[1] for table in LAW_TABLE_CLASSES}

#: The tables, in the order of the keys (and of :meth:`Scenario.to_toml`): ``{table: class}``.
TABLE_CLASSES = {"experiment": ExperimentKeys, "controller": ControllerKeys,
                 **LAW_TABLE_CLASSES, "plant": PlantKeys, "screw": ScrewKeys, "arm": ArmKeys,
                 "disturbance": DisturbanceKeys, "robot": RobotKeys}


def _collect(tables) -> dict[str, KeySpec]:
    out: dict[str, KeySpec] = {}
    for table, cls in tables.items():
        for name, spec in specs_of(cls, table).items():
            if name in out:
                raise InvalidParameterError(f"[{table}] key", name, "a key name no other table "
                                            f"declares (it is a key of [{out[name].table}]); "
                                            "keys are flat")
            out[name] = spec
    return out


#: Metadata of every key, in field order: ``{name: KeySpec}`` (name, table and default are the
#: field's).
SCENARIO_KEYS: dict[str, KeySpec] = _collect(TABLE_CLASSES)

__all__ = ["CONTROLLERS", "ENCODER_COUNTS_MAX", "EXTERNAL_PLANTS", "LAW_TABLES",
           "LAW_TABLE_CLASSES", "MUJOCO_INTEGRATORS", "PLANTS", "SCENARIO_KEYS", "SEED_MAX",
           "TABLE_CLASSES", "law_tables", "ArmKeys", "ControllerKeys",
           "DisturbanceKeys", "ExperimentKeys", "PlantKeys", "RobotKeys", "ScrewKeys"]
