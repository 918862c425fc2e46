"""The robot's rules of a scenario: which keys fit which robot, and the files it names.

:func:`check_robot` loads the robot (the paper's arm from [arm], or a URDF) and checks that the
per-joint keys fit it, the screw sits on a prismatic joint, and that the keys which only mean
something for a screw joint, for the paper's arm, for a URDF robot or for the sine motion are
left at their defaults otherwise (refused with the reason, never ignored).

:func:`resolve_paths` and :func:`absolute_paths` make the file keys (``trajectory``, a URDF
``robot``) absolute: a scenario file's relative paths against the file's folder, any other
(``--set``, Python) against the working directory.
"""

from __future__ import annotations

from pathlib import Path

from pinilc.errors import ModelError, OptionalDependencyError, ScenarioError
from pinilc.model.robots import ROBOTS
from pinilc.sim.scenario.tables import EXTERNAL_PLANTS, SCENARIO_KEYS

#: The values of ``trajectory`` that are not files.
TRAJECTORY_WORDS = ("auto", "paper", "sine", "exciting")
#: The parameters of ``trajectory = "sine"``.
SINE_KEYS = ("trajectory_center", "trajectory_amplitude", "trajectory_frequency",
             "trajectory_phase")
#: The [arm] keys that build the paper's arm (``g`` applies to every robot).
PAPER_ARM_KEYS = tuple(k for k in SCENARIO_KEYS if SCENARIO_KEYS[k].table == "arm" and k != "g")
#: The [screw] keys: the screw-nut of ``screw_joint``.
SCREW_KEYS = tuple(k for k in SCENARIO_KEYS if SCENARIO_KEYS[k].table == "screw")


def _is_urdf_path(value: str, folder: Path | None = None) -> bool:
    """``robot = value`` names a file: not 'paper', not a robot name, and a .urdf or existing."""
    if value == "paper" or value in ROBOTS:
        return False
    p = Path(value) if folder is None else folder / value
    return Path(value).suffix.lower() == ".urdf" or p.exists() or "/" in value


def resolve_paths(flat: dict, folder) -> dict:
    """``flat`` with the relative ``trajectory`` file and URDF ``robot`` of a scenario file in
    ``folder`` made absolute against that folder (a copy; other values untouched)."""
    folder = Path(folder).resolve()
    out = dict(flat)
    traj = out.get("trajectory")
    if isinstance(traj, str) and traj and traj not in TRAJECTORY_WORDS \
            and not Path(traj).is_absolute():
        out["trajectory"] = str((folder / traj).resolve())
    robot = out.get("robot")
    if isinstance(robot, str) and robot and not Path(robot).is_absolute() \
            and _is_urdf_path(robot, folder):
        out["robot"] = str((folder / robot).resolve())
    return out


def absolute_paths(s) -> dict:
    """``{key: absolute path}`` for the relative ``trajectory`` / URDF ``robot`` files of ``s``
    that exist from the working directory (a missing file keeps its value, for the error)."""
    out = {}
    traj = s.trajectory
    if traj not in TRAJECTORY_WORDS and not Path(traj).is_absolute() and Path(traj).is_file():
        out["trajectory"] = str(Path(traj).resolve())
    robot = s.robot
    if _is_urdf_path(robot) and not Path(robot).is_absolute() and Path(robot).exists():
        out["robot"] = str(Path(robot).resolve())
    return out


def joints_of(s) -> tuple[int, tuple]:
    """(n, joint kinds) of the scenario's robot (loading a URDF robot), or a ScenarioError."""
    if s.paper_robot:
        return 3, ("prismatic", "revolute", "revolute")
    try:
        robot = s.load_robot()
    except (ModelError, OptionalDependencyError) as e:
        raise ScenarioError("robot", s.robot, f"a loadable robot ({e})") from e
    return robot.n, robot.joint_kinds


def check_robot(s) -> None:
    """The [robot] keys: the robot loads, per-joint keys fit it, the screw is on a
    prismatic joint, psi and the trajectory apply to it."""
    if s.paper_robot:
        if s.screw_joint not in (None, 0):
            raise ScenarioError("screw_joint", s.screw_joint,
                                "0 or none on the paper's arm (its lift is joint 0)")
    n, kinds = joints_of(s)
    if not s.paper_robot:
        if s.psi == "paper":
            raise ScenarioError("psi", s.psi, "'regressor' or 'auto' for robot "
                                f"{s.robot!r} (the paper's psi is its arm's)")
        if s.trajectory == "paper":
            raise ScenarioError("trajectory", s.trajectory, "'sine', 'exciting', 'auto' or a "
                                f"file for robot {s.robot!r} (the paper's q_d is its arm's)")
        ls = s.plant_length_scale
        if ls[0] != ls[1]:
            raise ScenarioError("plant_length_scale", list(ls), "one number for a robot from a "
                                "URDF (every length of the robot is scaled by it; the two "
                                "entries are the paper arm's l1, l2)")
        if ls[0] != 1.0 and s.plant in EXTERNAL_PLANTS:
            raise ScenarioError("plant_length_scale", list(ls), f"1 with plant = {s.plant!r} "
                                "on a robot from a URDF (the simulator reads the URDF file "
                                "itself, whose geometry pinilc does not rewrite); the built-in "
                                "plant scales it")
    for spec in SCENARIO_KEYS.values():
        if spec.kind == "joints":
            s.per_joint(spec.name, n)
    if s.psi_form == "paper":
        for key in ("gamma", "theta_bound"):
            s.per_entry(key, 5, "the paper's theta has 5 entries")
    tj = s.screw_index
    if tj >= 0 and (tj >= n or kinds[tj] != "prismatic"):
        allowed = [i for i, k in enumerate(kinds) if k == "prismatic"]
        raise ScenarioError("screw_joint", tj, "the 0-based index of a prismatic joint of "
                            f"robot {s.robot!r} ({allowed or 'it has none'}), or none")
    if tj < 0 and s.rotor_inertia > 0.0:
        raise ScenarioError("rotor_inertia", s.rotor_inertia, "0 without a screw joint "
                            "(rotor_inertia is the screw motor's; use gear_rotor_inertia)")
    ratio = s.per_joint("gear_ratio", n)
    for j, r in enumerate(ratio):
        if r > 0 and kinds[j] == "prismatic":
            raise ScenarioError("gear_ratio", list(s.gear_ratio),
                                f"0 on joint {j} (prismatic): gears drive revolute joints")
    for name in ("gear_efficiency_forward", "gear_efficiency_backward"):
        for j, eta in enumerate(s.per_joint(name, n)):
            if eta != 1.0 and not ratio[j] > 0:
                raise ScenarioError(name, list(getattr(s, name)),
                                    f"1 on joint {j}, which has no gear (gear_ratio = 0): an "
                                    "efficiency is a gear's")
    form = s.trajectory_form
    if form not in ("paper", "sine", "exciting") and not Path(form).is_file():
        raise ScenarioError("trajectory", s.trajectory, "'auto', 'paper', 'sine', 'exciting' "
                            "or an existing CSV / NPZ file of (t, q_d)")
    for key in SINE_KEYS:
        value = getattr(s, key)
        if value and len(value) not in (1, n):
            raise ScenarioError(key, list(value), f"empty, one number, or {n} (one per joint)")
    check_robot_applies(s)


def _default(key: str):
    return SCENARIO_KEYS[key].default


def check_robot_applies(s) -> None:
    """The keys of a screw joint, of the paper's arm, of a URDF robot and of the sine motion
    are left at their defaults where the robot or trajectory has no use for them."""
    robot = f"robot {s.robot!r}"
    if s.screw_index < 0:
        why = f"{robot} has no screw joint (screw_joint = none)"
        if s.coordinate != _default("coordinate"):
            raise ScenarioError("coordinate", s.coordinate, f"'screw_angle' (the default): "
                                f"the coordinate is the screw joint's, and {why}; set "
                                "screw_joint to a prismatic joint to drive it through the screw")
        for key in ("lambda_up", "lambda_down"):
            if getattr(s, key) is not None:
                raise ScenarioError(key, getattr(s, key), f"none: Lambda is the screw-nut's "
                                    f"(eq. (3)), and {why}")
        for key in ("lambda_convention", "plant_friction_scale") + SCREW_KEYS:
            if getattr(s, key) != _default(key):
                shown = _default(key)
                shown = list(shown) if isinstance(shown, tuple) else shown
                raise ScenarioError(key, getattr(s, key), f"{shown!r} (the default): the key "
                                    f"describes the screw-nut of screw_joint, and {why}")
    if s.paper_robot:
        if s.lock:
            raise ScenarioError("lock", list(s.lock), "none on the paper's arm (locking joints "
                                "applies to a robot from a URDF)")
    else:
        for key in PAPER_ARM_KEYS:
            if getattr(s, key) != _default(key):
                raise ScenarioError(key, getattr(s, key), f"{_default(key)!r} (the default) for "
                                    f"{robot}: the [arm] masses and lengths build the paper's "
                                    "arm, a URDF has its own (use plant_mass_scale for a "
                                    "mismatch)")
    if s.trajectory_form != "sine":
        for key in SINE_KEYS:
            if getattr(s, key):
                raise ScenarioError(key, list(getattr(s, key)), "empty unless the trajectory "
                                    "is 'sine' (or 'auto' on a robot from a URDF): it is a "
                                    f"parameter of the sine motion, and trajectory = "
                                    f"{s.trajectory!r} here")


__all__ = ["PAPER_ARM_KEYS", "SCREW_KEYS", "SINE_KEYS", "TRAJECTORY_WORDS", "absolute_paths",
           "check_robot", "check_robot_applies", "joints_of", "resolve_paths"]
