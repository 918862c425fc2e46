"""Robots by name: the paper's arm, a URDF path, or an arm shipped by ``example-robot-data``.

``example-robot-data`` 6.x (the extra ``pinilc[robots]``) ships only the robot files, under
``<site-packages>/cmeel.prefix/share/example-robot-data/robots``; its meshes are referenced as
``package://example-robot-data/robots/...``, so the package directory is ``.../share``. Nothing
is downloaded: the files are found through the installed distribution's metadata.

:data:`ROBOTS` lists the fixed-base arms pinilc knows by name (name -> URDF path inside that
directory, the joints locked by default and a description); :func:`available_robots` says which
are installed; :func:`load_robot` resolves ``"paper"``, a name, or a path.
"""

from __future__ import annotations

import functools
import importlib.metadata
import pathlib
from dataclasses import dataclass

from pinilc.errors import ModelError, OptionalDependencyError

#: the distribution and the folder of its robots
DISTRIBUTION = "example-robot-data"
ROBOTS_FOLDER = "cmeel.prefix/share/example-robot-data/robots"


@dataclass(frozen=True)
class RobotSpec:
    """A robot known by name: its URDF inside example-robot-data's ``robots`` folder."""

    urdf: str
    lock: tuple = ()
    description: str = ""


#: the fixed-base arms known by name
ROBOTS: dict[str, RobotSpec] = {
    "ur3": RobotSpec("ur_description/urdf/ur3_robot.urdf", (), "Universal Robots UR3, 6 DOF"),
    "ur5": RobotSpec("ur_description/urdf/ur5_robot.urdf", (), "Universal Robots UR5, 6 DOF"),
    "ur10": RobotSpec("ur_description/urdf/ur10_robot.urdf", (), "Universal Robots UR10, 6 DOF"),
    "panda": RobotSpec("panda_description/urdf/panda.urdf",
                       ("panda_finger_joint1", "panda_finger_joint2"),
                       "Franka Emika Panda, 7 DOF (fingers locked)"),
    "z1": RobotSpec("z1_description/urdf/z1.urdf", (),
                    "Unitree Z1 arm: 6 arm joints and the gripper joint, 7 DOF driven"),
    "so100": RobotSpec("so_arm_description/urdf/so100.urdf", (), "SO-100 arm, 6 DOF"),
    "double_pendulum": RobotSpec("double_pendulum_description/urdf/double_pendulum.urdf", (),
                                 "double pendulum, 2 revolute joints"),
    "double_pendulum_continuous": RobotSpec(
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf", (),
        "double pendulum, 2 continuous joints (nq = 4, nv = 2)"),
}


def robots_dir() -> pathlib.Path:
    """The installed ``robots`` folder of example-robot-data.

    Raises
    ------
    OptionalDependencyError
        When the package is not installed (``pip install "pinilc[robots]"``).
    """
    try:
        dist = importlib.metadata.distribution(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError as e:
        raise OptionalDependencyError(DISTRIBUTION, "robots", "robots by name") from e
    path = pathlib.Path(dist.locate_file(ROBOTS_FOLDER))
    if not path.is_dir():
        raise ModelError(DISTRIBUTION, f"its robots folder {path} is missing (a version "
                                       "without robot files? pinilc needs 6.x)")
    return path


def available_robots() -> dict[str, pathlib.Path | None]:
    """{name: URDF path, or None when not installed} for every name of :data:`ROBOTS`."""
    try:
        root = robots_dir()
    except (OptionalDependencyError, ModelError):
        return {name: None for name in ROBOTS}
    return {name: (root / spec.urdf if (root / spec.urdf).is_file() else None)
            for name, spec in ROBOTS.items()}


def is_paper(robot: str) -> bool:
    return robot == "paper"


def robot_source(robot: str) -> tuple[pathlib.Path, tuple, tuple]:
    """(URDF path, default lock, package dirs) of a robot name or URDF path."""
    if robot in ROBOTS:
        root = robots_dir()
        spec = ROBOTS[robot]
        path = root / spec.urdf
        if not path.is_file():
            raise ModelError(robot, f"its URDF {path} is not in the installed {DISTRIBUTION}")
        return path, spec.lock, (str(root.parents[1]),)
    path = pathlib.Path(robot)
    if path.suffix.lower() == ".urdf" or path.exists():
        return path, (), (str(path.resolve().parent),)
    raise ModelError(robot, "is neither 'paper', a URDF file, nor a known robot name (known: "
                            f"{', '.join(ROBOTS)}; `pinilc robots` lists the installed ones)")


@functools.lru_cache(maxsize=16)
def _load(robot: str, lock: tuple | None, g: float):
    from pinilc.model.robot import Robot

    path, default_lock, dirs = robot_source(robot)
    name = robot if robot in ROBOTS else None
    return Robot.from_urdf(path, lock=default_lock if lock is None else lock, package_dirs=dirs,
                           g=g, name=name)


def load_robot(robot: str, *, lock=None, g: float = 9.81):
    """The :class:`~pinilc.model.robot.Robot` named ``robot`` (a name of :data:`ROBOTS` or a URDF
    path); ``lock`` overrides the name's default locked joints. Cached per (robot, lock, g):
    treat the result as read-only (``copy.copy`` it to change it). Threads may share it: its
    Pinocchio Data is per thread (:attr:`Robot.data <pinilc.model.robot.Robot.data>`), or one
    a caller owns (:meth:`~pinilc.model.robot.Robot.create_data`, passed as ``data=``)."""
    if is_paper(robot):
        from pinilc.model.arm import Arm
        from pinilc.model.parameters import ArmParameters

        return Arm.from_parameters(ArmParameters.paper())
    return _load(str(robot), None if lock is None else tuple(lock), float(g))


__all__ = ["DISTRIBUTION", "ROBOTS", "RobotSpec", "available_robots", "load_robot",
           "robot_source", "robots_dir"]
