"""Meshcat viewer of a robot: live display, animated trials and a self-contained HTML export.

Any robot an experiment ran on: the paper's arm, or a URDF arm (:class:`~pinilc.model.robot.Robot`,
e.g. ``ur5`` or ``panda`` from example-robot-data) drawn with its own meshes. Meshcat (the
``viz`` extra) is imported only inside the functions that draw; without it they raise
:class:`~pinilc.errors.OptionalDependencyError` and the rest of the package is unaffected.

Scene
-----
The visual geometry comes from the URDF through Pinocchio's visual
:class:`pinocchio.GeometryModel` (:func:`visual_geometry`; a robot's meshes resolved in its
package directories, reduced like the model when joints are locked, so a Panda's locked
fingers hang on ``panda_link7``). Each geometry object becomes one node (:func:`visual_object`):
boxes, cylinders and spheres, and meshes read from their ``.stl``, ``.obj`` or ``.dae`` files
(embedded in the scene, so an export holds them) in the URDF's colour; a Collada file whose URDF
visual names no material keeps its own materials (as Pinocchio's meshcat viewer draws it).
``meshScale`` scales the node. The scene tree mirrors the kinematic tree; for the paper's arm::

    /meshcat/pinilc/<base visuals>                      screw rod and base plate (fixed)
    /meshcat/pinilc/nut                                 moved by the lift (position track)
    /meshcat/pinilc/nut/rear_arm                        turned by the shoulder (quaternion track)
    /meshcat/pinilc/nut/rear_arm/forearm                turned by the elbow (quaternion track)
    /meshcat/pinilc/desired_tool_path                   tool-tip path of q_d(t) (green line)
    /meshcat/pinilc/desired_tip                         tool tip of q_d(t) (green ball; position)
    /meshcat/pinilc/iterations/iteration_<k>            one group per trial (visibility track):
        .../actual_tool_path                            tool-tip path of q_k(t) (purple line)
        .../tracking_error                              red segments, actual -> desired tool tip
        .../title, .../error                            "iteration k of n", "max tool-tip error"
    /meshcat/pinilc/labels/legend, .../colours          text labels

and for the UR5 ``/meshcat/pinilc/shoulder_link/upper_arm_link/.../wrist_3_link`` (one node per
link, named after it, holding that link's visuals; :func:`scene_paths`).

Each link node holds its joint placement relative to its parent (Pinocchio's ``data.liMi``):
a prismatic joint only changes the node's position and a revolute or continuous joint only its
rotation, so an animation needs exactly one track per moving link (:func:`link_tracks`), and
every geometry sits where ``pin.updateGeometryPlacements`` puts it. (One position and one
rotation track per geometry object in the world would do too, at twice the tracks or more, with
a robot's static visuals animated as well; the tree keeps the paper's layout for every robot.)

Tool tip
--------
The origin of a frame (:func:`tool_frame_name`): the paper's ``tool``; for another robot the
body frame of its last joint's child link (``wrist_3_link`` on the UR5, ``panda_link7`` on the
Panda), or any frame named by ``tool_frame`` (``"tool0"``).

Coordinates
-----------
:meth:`Viewer.display` takes joint coordinates: for the paper's arm the Pinocchio model's
(q1 = nut travel [m]); a continuous joint's angle [rad] (mapped to Pinocchio's (cos, sin) by
:meth:`~pinilc.model.robot.Robot.configuration`). Results hold the screw joint (the paper's
joint 1, ``scenario.screw_index``) in the scenario's coordinate and are converted as in
:mod:`pinilc.model.plant`: ``screw_angle``: x = phi r tan(delta) (``scenario.screw().nut_travel``);
``nut_position`` and ``direct``: x = q1. In ``screw_angle`` the paper's q1d = sin(pi t / 4) rad
moves the nut by only 0 .. 0.8 mm; ``lift_scale`` multiplies the drawn nut travel (and the drawn
paths) so the lift can be seen. :class:`Viewer` and :func:`export_html` choose it with
:func:`auto_lift_scale` unless told (1 without a screw joint); when it is not 1 the scene
carries a legend "nut travel shown x<lift_scale>". The tracking error printed in the scene is
the tool tip's, at true scale.

Playback and export
-------------------
Frames are the trial resampled (linear interpolation of the joint positions) at ``fps``
frames per second of trial time, so the frame count depends on the duration only: a 4 s trial
gives 200 frames at 50 fps whatever the step or output rate. The clip plays at ``fps * speed``
frames per second (``speed=1``: real time). With ``iteration=None`` all trials play back to
back; the group of the trial playing is the one visible (its visibility is animated).

:func:`export_html` writes one static HTML file holding meshcat's viewer script, the scene
(meshes included: about 10 MB for the UR5, 15 MB for the Panda) and the animation; it opens
offline in any WebGL browser. The robot's static state is the clip's last frame, so a browser
that renders late (the clip may be over before the first frame is drawn) still shows a
consistent picture; press "play" under "Animations" in the viewer's controls to replay. The
camera looks at the world origin (meshcat's orbit target) from :func:`camera_view`; for a robot
other than the paper's arm the scene root is shifted so that the middle of the box the robot
moves in sits on that target (:func:`robot_view`).

Server
------
A :class:`Viewer` without ``zmq_url`` starts a :class:`MeshcatServer`: meshcat's server in a
subprocess (``python -m pinilc.output.viz``) whose sockets (HTTP and WebSocket on one port, ZMQ
on another) listen on 127.0.0.1 only, and which exits when the process that started it dies,
also by SIGKILL (it checks every :data:`WATCHDOG_PERIOD` seconds).

In a notebook: ``v = Viewer(); v.animate(experiment); v.jupyter_cell()``; for a robot's result
``v = Viewer(experiment_robot(experiment))``.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import io
import math
import os
import pathlib
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pinilc.errors import (
    InvalidParameterError,
    ModelError,
    OptionalDependencyError,
    PinilcError,
    ShapeError,
)
from pinilc.files import atomic_write
from pinilc.model.arm import TOOL_FRAME, Arm
from pinilc.model.robot import Robot
from pinilc.sim.results import Experiment
from pinilc.validation import as_vector, check_positive

__all__ = ["MeshcatServer", "Segment", "Viewer", "actual_tool_path", "auto_lift_scale",
           "build_animation", "camera_view", "desired_tool_path", "experiment_robot",
           "export_html", "frame_times", "html_commands", "link_tracks", "nut_coordinates",
           "reach", "robot_view", "scene_paths", "tool_error", "tool_frame_name", "tool_positions",
           "visual_geometry", "visual_object"]

#: Root of pinilc's objects in the meshcat scene tree (under ``/meshcat``).
ROOT = "pinilc"
DESIRED_PATH = f"{ROOT}/desired_tool_path"
DESIRED_TIP = f"{ROOT}/desired_tip"
ITERATIONS = f"{ROOT}/iterations"
LABELS = f"{ROOT}/labels"
#: Animated property (meshcat track name, three.js type) of a link, by its joint's kind
#: (:attr:`pinilc.model.robot.Robot.joint_kinds`).
TRACK_OF_JOINT_TYPE = {"prismatic": ("position", "vector3"),
                       "revolute": ("quaternion", "quaternion"),
                       "continuous": ("quaternion", "quaternion")}
#: Mesh files the viewer draws (meshcat's loaders).
MESH_FORMATS = (".stl", ".dae", ".obj")
#: Samples per second of trial time of the drawn tool paths and of :func:`tool_error` [Hz].
PATH_RATE = 100.0
#: Segments from the actual to the desired tool tip drawn per trial (evenly spread in time).
ERROR_MARKS = 24
DESIRED_COLOR = 0x1a9e3a  # green
ACTUAL_COLOR = 0x7b1fa2   # purple
ERROR_COLOR = 0xd62728    # red
#: Radius of the ball marking the desired tool tip [m] (scaled like :data:`LABEL_SIZE`).
TIP_RADIUS = 0.02
BACKGROUND = ((1.0, 1.0, 1.0), (0.82, 0.84, 0.88))  # (top, bottom) RGB in [0, 1]
#: Side of the square plane a text label is drawn on [m] (the text spans its width); for a
#: robot other than the paper's arm, times the camera distance over :data:`LABEL_DISTANCE`.
LABEL_SIZE = 0.4
#: Camera distance at which a label is :data:`LABEL_SIZE` wide (about the paper's arm's) [m].
LABEL_DISTANCE = 1.2
#: Direction from the orbit target to the camera (world frame, z up).
CAMERA_DIRECTION = (0.45, -1.0, 0.8)
#: Camera distance of a robot other than the paper's arm, in half-diagonals of the box it
#: moves in (:func:`robot_view`; 1 / sin(75 deg / 2) = 1.64 fits a ball in the view).
ROBOT_CAMERA_FACTOR = 1.6
#: Configurations :func:`robot_view` samples at most.
ROBOT_VIEW_SAMPLES = 100
#: Height of a robot's labels above the orbit target, in camera distances (the paper's: 0.25).
ROBOT_LABEL_HEIGHT = 0.3
#: :func:`auto_lift_scale` draws the nut's travel over this fraction of the :func:`reach`.
LIFT_VISIBLE_FRACTION = 0.25
#: The address every socket of a :class:`MeshcatServer` listens on.
LOOPBACK = "127.0.0.1"
#: How often a :class:`MeshcatServer` checks that the process that started it is alive [s].
WATCHDOG_PERIOD = 0.2
#: How long :class:`MeshcatServer` waits for the server to report its addresses [s].
SERVER_START_TIMEOUT = 60.0


def _meshcat():
    """Import meshcat lazily (the ``viz`` extra)."""
    try:
        with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat
            import meshcat.animation
            import meshcat.geometry
            import meshcat.path
            import meshcat.transformations
    except ImportError as e:
        raise OptionalDependencyError("meshcat", "viz", "The meshcat viewer") from e
    return meshcat


@dataclass(frozen=True)
class Segment:
    """One trial's part of an animation.

    Attributes
    ----------
    iteration : int
        1-based iteration number.
    first_frame : int
        Index of its first frame in the clip.
    n_frames : int
        Number of frames.
    status : str
        The trial's status ("ok" or "diverged"; a diverged trial plays up to its last finite
        sample).
    """

    iteration: int
    first_frame: int
    n_frames: int
    status: str


# ----------------------------------------------------------------------------- pure helpers
def experiment_robot(experiment) -> Robot:
    """The robot an experiment ran on (its nominal model), to draw it.

    The paper's arm is built from the scenario's [arm] keys (:class:`~pinilc.model.arm.Arm`);
    another robot is loaded from its URDF (``scenario.robot``: a name of
    :data:`pinilc.model.robots.ROBOTS` or a path) with the scenario's locked joints.

    Parameters
    ----------
    experiment : pinilc.sim.results.Experiment
        The result.

    Returns
    -------
    Robot
        The nominal model (no ``plant_*_scale`` mismatch; a robot by name is the cached one
        of :func:`~pinilc.model.robots.load_robot`: read-only).

    Raises
    ------
    ModelError
        If the robot's URDF cannot be found or read (the message names the file and says that
        it is the experiment's robot).
    OptionalDependencyError
        If the robot is named from ``example-robot-data`` and that package is not installed.
    """
    scenario = _check_experiment(experiment).scenario
    if scenario.paper_robot:
        return Arm.from_parameters(scenario.arm_parameters())
    try:
        return scenario.load_robot()
    except ModelError as e:
        raise ModelError(e.source, f"{e.problem} (the experiment ran on robot = "
                                   f"{scenario.robot!r}; the viewer needs its URDF)") from e


def scene_paths(arm: Robot) -> dict[str, str]:
    """Scene path (below ``/meshcat``) of every moving link, nested like the kinematic tree.

    Returns
    -------
    dict
        ``{body: path}``; ``{"nut": "pinilc/nut", "rear_arm": "pinilc/nut/rear_arm",
        "forearm": "pinilc/nut/rear_arm/forearm"}`` for the paper's arm,
        ``{"shoulder_link": "pinilc/shoulder_link", "upper_arm_link":
        "pinilc/shoulder_link/upper_arm_link", ...}`` for the UR5.
    """
    model = arm.model
    paths = {0: ROOT}
    out = {}
    for j in range(1, model.njoints):
        body = arm.body_names[j - 1]
        paths[j] = f"{paths[model.parents[j]]}/{body.replace('/', '_')}"
        out[body] = paths[j]
    return out


def link_tracks(arm: Robot) -> dict[str, tuple[str, str]]:
    """The one animated property of each moving link: ``{body: (track, three.js type)}``
    (:data:`TRACK_OF_JOINT_TYPE` of its joint's kind)."""
    return {body: TRACK_OF_JOINT_TYPE[kind]
            for kind, body in zip(arm.joint_kinds, arm.body_names, strict=True)}


def nut_coordinates(scenario, q, lift_scale: float = 1.0) -> np.ndarray:
    """Joint positions of a result -> the robot's joint coordinates, lift scaled.

    The screw joint tj (``scenario.screw_index``; the paper's lift, joint 1) becomes the nut
    travel and is multiplied by ``lift_scale``; every other column is unchanged (a continuous
    joint stays an angle: :meth:`pinilc.model.robot.Robot.configuration` maps it to
    Pinocchio's (cos, sin)).

    Parameters
    ----------
    scenario : pinilc.sim.scenario.Scenario
        Gives the screw joint, its coordinate and the screw.
    q : array_like, shape (K, n) or (n,)
        Joint positions in the scenario's coordinate [rad or m] (the paper's:
        [rad or m, rad, rad]).
    lift_scale : float, optional
        Factor applied to the nut travel for drawing [-].

    Returns
    -------
    numpy.ndarray, shape (K, n)
        Column tj = lift_scale x [m], with x = phi r tan(delta) in ``screw_angle`` (eq. (4)'s
        text) and x = q_tj otherwise; the other columns as given. Without a screw joint, q.
    """
    out = np.atleast_2d(np.array(q, dtype=float, copy=True))
    tj = scenario.screw_index
    if tj < 0:
        return out
    if scenario.coordinate == "screw_angle":
        out[:, tj] = scenario.screw().nut_travel(out[:, tj])
    out[:, tj] *= lift_scale
    return out


def frame_times(t, fps: float) -> np.ndarray:
    """Frame instants t0, t0 + 1/fps, ... up to the last sample of ``t`` [s]."""
    t = np.asarray(t, dtype=float)
    n = int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    return t[0] + np.arange(n) / fps


def _finite_prefix(trial) -> int:
    """Number of leading samples of a trial whose q is finite."""
    bad = ~np.all(np.isfinite(trial.q), axis=1)
    return int(np.argmax(bad)) if bad.any() else len(trial.t)


def _resample(t, q, times) -> np.ndarray:
    return np.column_stack([np.interp(times, t, q[:, j]) for j in range(q.shape[1])])


def _check_experiment(experiment) -> Experiment:
    if not isinstance(experiment, Experiment):
        raise InvalidParameterError("experiment", type(experiment).__name__,
                                    "a pinilc.sim.results.Experiment (load a result directory "
                                    "with Experiment.load)")
    if not experiment.trials:
        raise InvalidParameterError("experiment", "an Experiment without trials",
                                    "an Experiment holding at least one trial")
    return experiment


def _selected_trials(experiment, iteration):
    if iteration is None:
        return list(experiment.trials)
    return [experiment.trial(iteration)]  # InvalidParameterError naming the valid range


def tool_frame_name(arm: Robot, tool_frame: str | None = None) -> str:
    """The frame whose origin is drawn as the tool tip.

    Parameters
    ----------
    arm : Robot
        The robot.
    tool_frame : str, optional
        A frame of ``arm.model`` (e.g. ``"tool0"`` on the UR5). None: the paper's arm's
        ``tool`` frame; for another robot the body frame of its last joint's child link (the
        end of the chain, e.g. ``wrist_3_link`` on the UR5, ``panda_link7`` on the Panda).

    Raises
    ------
    InvalidParameterError
        If ``tool_frame`` is not a frame of the model (the message lists the body frames).
    """
    if tool_frame is None:
        return TOOL_FRAME if isinstance(arm, Arm) else arm.body_names[-1]
    name = str(tool_frame)
    if not arm.model.existFrame(name):
        bodies = [f.name for f in arm.model.frames if f.type == pin.FrameType.BODY]
        raise InvalidParameterError("tool_frame", tool_frame,
                                    f"a frame of {arm.name!r}'s model, e.g. one of its links: "
                                    f"{', '.join(bodies)}")
    return name


def tool_positions(arm: Robot, Q, tool_frame: str | None = None) -> np.ndarray:
    """Tool-tip positions (origin of :func:`tool_frame_name`) for rows of joint coordinates.

    Parameters
    ----------
    arm : Robot
        The robot.
    Q : array_like, shape (N, n)
        Joint coordinates [rad or m] (nut travel for a screw joint; a continuous joint's angle).
    tool_frame : str, optional
        See :func:`tool_frame_name`.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Positions in the base frame [m]: ``pin.forwardKinematics`` of
        ``arm.configuration(q)`` and ``pin.updateFramePlacement``.
    """
    frame = tool_frame_name(arm, tool_frame)
    if isinstance(arm, Arm) and frame == TOOL_FRAME:
        return arm.tool_path(Q)
    try:
        Q = np.asarray(Q, dtype=float)
    except (TypeError, ValueError) as e:
        raise ShapeError("Q", Q, f"a real array of shape (N, {arm.n})") from e
    if Q.ndim != 2 or Q.shape[1] != arm.n:
        raise ShapeError("Q", f"array of shape {Q.shape}", f"a real array of shape (N, {arm.n})")
    if not np.all(np.isfinite(Q)):
        raise ShapeError("Q", "array with NaN or inf", "finite numbers only")
    model = arm.model
    data = model.createData()
    fid = model.getFrameId(frame)
    out = np.empty((Q.shape[0], 3))
    for i, x in enumerate(arm.configuration(Q)):
        pin.forwardKinematics(model, data, x)
        out[i] = pin.updateFramePlacement(model, data, fid).translation
    return out


def desired_tool_path(experiment, arm: Robot | None = None, lift_scale: float = 1.0, *,
                      tool_frame: str | None = None) -> np.ndarray:
    """Tool-tip path of the desired trajectory q_d(t) of an experiment (its first trial).

    Sampled at :data:`PATH_RATE` per second of trial time with :func:`tool_positions`.

    Parameters
    ----------
    experiment : pinilc.sim.results.Experiment
        The result.
    arm : Robot, optional
        The robot (default: :func:`experiment_robot`).
    lift_scale : float, optional
        Factor on the screw joint's drawn travel [-].
    tool_frame : str, optional
        See :func:`tool_frame_name`.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Tool-tip positions [m] (nut travel multiplied by ``lift_scale``).
    """
    experiment = _check_experiment(experiment)
    arm = _default_arm(experiment, arm)
    lift_scale = check_positive("lift_scale", lift_scale)
    tr = experiment.trials[0]
    times = frame_times(tr.t, PATH_RATE)
    qd = nut_coordinates(experiment.scenario, _resample(tr.t, np.asarray(tr.qd), times),
                         lift_scale)
    return tool_positions(arm, qd, tool_frame)


def _default_arm(experiment, arm):
    return experiment_robot(experiment) if arm is None else arm


def _tool_tips(experiment, trial, arm: Robot, times, lift_scale: float, tool_frame=None):
    """Actual and desired tool-tip positions [m] of a trial at ``times`` (finite part only)."""
    n_ok = _finite_prefix(trial)
    t = np.asarray(trial.t, dtype=float)
    q = nut_coordinates(experiment.scenario,
                        _resample(t[:n_ok], np.asarray(trial.q[:n_ok], dtype=float), times),
                        lift_scale)
    qd = nut_coordinates(experiment.scenario, _resample(t, np.asarray(trial.qd), times),
                         lift_scale)
    return tool_positions(arm, q, tool_frame), tool_positions(arm, qd, tool_frame)


def _trial_times(trial, rate: float):
    """Instants at ``rate`` [Hz] over the finite part of a trial (None if it has none)."""
    n_ok = _finite_prefix(trial)
    return None if n_ok == 0 else frame_times(np.asarray(trial.t[:n_ok], dtype=float), rate)


def actual_tool_path(experiment, iteration: int, arm: Robot | None = None,
                     lift_scale: float = 1.0, *, tool_frame: str | None = None) -> np.ndarray:
    """Tool-tip path of the joint positions q_k(t) of iteration k.

    Sampled at :data:`PATH_RATE` per second of trial time over the trial's finite samples
    (a diverged trial ends at its last finite sample).

    Parameters
    ----------
    experiment : pinilc.sim.results.Experiment
        The result.
    iteration : int
        1-based iteration (negative counts from the end).
    arm : Robot, optional
        The robot (default: :func:`experiment_robot`).
    lift_scale : float, optional
        Factor on the screw joint's drawn travel [-].
    tool_frame : str, optional
        See :func:`tool_frame_name`.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Tool-tip positions [m] (nut travel multiplied by ``lift_scale``).
    """
    experiment = _check_experiment(experiment)
    lift_scale = check_positive("lift_scale", lift_scale)
    trial = experiment.trial(iteration)  # InvalidParameterError naming the valid range
    times = _trial_times(trial, PATH_RATE)
    if times is None:
        return np.empty((0, 3))
    return _tool_tips(experiment, trial, _default_arm(experiment, arm), times, lift_scale,
                      tool_frame)[0]


def tool_error(experiment, iteration: int, arm: Robot | None = None, *,
               tool_frame: str | None = None):
    """Distance between the actual and the desired tool tip, |p(q_k(t)) - p(q_d(t))|.

    At true scale (no ``lift_scale``), sampled at :data:`PATH_RATE` per second of trial time
    over the trial's finite samples.

    Parameters
    ----------
    experiment : pinilc.sim.results.Experiment
        The result.
    iteration : int
        1-based iteration (negative counts from the end).
    arm : Robot, optional
        The robot (default: :func:`experiment_robot`).
    tool_frame : str, optional
        See :func:`tool_frame_name`.

    Returns
    -------
    times : numpy.ndarray, shape (N,)
        Instants [s].
    error : numpy.ndarray, shape (N,)
        Tool-tip distance [m].
    """
    experiment = _check_experiment(experiment)
    trial = experiment.trial(iteration)
    times = _trial_times(trial, PATH_RATE)
    if times is None:
        return np.empty(0), np.empty(0)
    actual, desired = _tool_tips(experiment, trial, _default_arm(experiment, arm), times, 1.0,
                                 tool_frame)
    return times, np.linalg.norm(actual - desired, axis=1)


def _nice(x: float) -> float:
    """The number of the form {1, 2, 5} x 10^k nearest to x > 0 on a log scale."""
    k = math.floor(math.log10(x))
    candidates = [m * 10.0 ** e for e in (k, k + 1) for m in (1.0, 2.0, 5.0)]
    return min(candidates, key=lambda c: abs(math.log(c / x)))


def _geometry_corners(arm: Robot) -> list[tuple[int, np.ndarray]]:
    """(parent joint, the 8 corners (8, 3) of its bounding box in the joint's frame [m]) of
    each visual geometry object of a robot ([] without a visual model or when a mesh is
    missing)."""
    try:
        geometry = visual_geometry(arm)
    except ModelError:  # a missing mesh: the viewer reports it; sizes come from the frames
        geometry = None
    out = []
    for obj in geometry.geometryObjects if geometry is not None else ():
        try:
            obj.geometry.computeLocalAABB()
            box = obj.geometry.aabb_local
        except (AttributeError, RuntimeError):  # pragma: no cover - a shape without a box
            continue
        lo, hi = np.asarray(box.min_), np.asarray(box.max_)
        corners = np.array([[(lo, hi)[k >> i & 1][i] for i in range(3)] for k in range(8)])
        corners = corners * np.asarray(obj.meshScale)
        out.append((obj.parentJoint, corners @ obj.placement.rotation.T
                    + obj.placement.translation))
    return out


def reach(arm: Robot) -> float:
    """The arm's size [m]: l1 + l2 for the paper's arm.

    For another robot: the farthest any frame origin or visual geometry (the corners of its
    bounding box) can be from the base, with every joint offset and geometry stretched in one
    line (an upper bound over all configurations).
    """
    if isinstance(arm, Arm):
        return arm.parameters.l1 + arm.parameters.l2
    model = arm.model
    length = [0.0] * model.njoints
    for j in range(1, model.njoints):
        length[j] = length[model.parents[j]] + float(
            np.linalg.norm(model.jointPlacements[j].translation))
    out = max(length[f.parentJoint] + float(np.linalg.norm(f.placement.translation))
              for f in model.frames)
    for joint, corners in _geometry_corners(arm):
        out = max(out, length[joint] + float(np.linalg.norm(corners, axis=1).max()))
    return out


def auto_lift_scale(experiment, arm: Robot | None = None) -> float:
    """The factor on the drawn nut travel that makes the lift's motion visible.

    The drawn travel range of the screw joint (over q_d and every trial's finite q) then
    spans about :data:`LIFT_VISIBLE_FRACTION` of the :func:`reach`; the factor is rounded to
    1, 2 or 5 x 10^k and is never below 1 (a travel already that large is drawn as is; so is a
    nut that does not move, and a robot without a screw joint).

    Returns
    -------
    float
        200 for the paper's ``screw_angle`` scenario (nut travel 0 .. 0.8 mm, reach 0.63 m).
    """
    experiment = _check_experiment(experiment)
    tj = experiment.scenario.screw_index
    if tj < 0:
        return 1.0
    arm = _default_arm(experiment, arm)
    x = [nut_coordinates(experiment.scenario, experiment.trials[0].qd)[:, tj]]
    x += [nut_coordinates(experiment.scenario, tr.q[:_finite_prefix(tr)])[:, tj]
          for tr in experiment.trials]
    x = np.concatenate(x)
    travel = float(x.max() - x.min()) if x.size else 0.0
    target = LIFT_VISIBLE_FRACTION * reach(arm)
    if not travel > 0.0 or travel >= target:
        return 1.0
    return max(1.0, _nice(target / travel))


def build_animation(experiment, arm: Robot | None = None, iteration=None, fps: float = 50.0,
                    speed: float = 1.0, lift_scale: float = 1.0):
    """Meshcat animation of the arm following q_i(t): one track per moving link.

    Each link's node holds its joint placement relative to its parent link (``data.liMi``), so
    a prismatic joint animates the node's position only, a revolute or continuous joint its
    rotation only (:func:`link_tracks`).

    Parameters
    ----------
    experiment : pinilc.sim.results.Experiment
        The result to play.
    arm : Robot, optional
        Model whose kinematics place the links (default: :func:`experiment_robot`).
    iteration : int, optional
        1-based iteration (negative counts from the end); None plays all back to back.
    fps : float, optional
        Frames per second of trial time [1/s].
    speed : float, optional
        Playback speed (1 = real time) [-]; the clip runs at ``fps * speed`` frames/s.
    lift_scale : float, optional
        Factor on the drawn nut travel (the screw joint's) [-].

    Returns
    -------
    animation : meshcat.animation.Animation
        Clips keyed by the link paths of :func:`scene_paths`, each with the single track of
        :func:`link_tracks` holding one key per frame.
    segments : list of Segment
        Where each trial sits in the clip.
    """
    mc = _meshcat()
    experiment = _check_experiment(experiment)
    fps = check_positive("fps", fps, unit="[1/s]")
    speed = check_positive("speed", speed)
    lift_scale = check_positive("lift_scale", lift_scale)
    trials = _selected_trials(experiment, iteration)
    arm = _default_arm(experiment, arm)
    _check_joint_count(experiment, arm)
    model, data = arm.model, arm.model.createData()
    tracks = link_tracks(arm)
    keys = {body: [] for body in tracks}
    segments = []
    for tr in trials:
        n_ok = _finite_prefix(tr)
        if n_ok == 0:
            warnings.warn(f"iteration {tr.iteration} holds no finite sample; not animated",
                          stacklevel=2)
            continue
        t = np.asarray(tr.t[:n_ok], dtype=float)
        times = frame_times(t, fps)
        q = nut_coordinates(experiment.scenario, _resample(t, np.asarray(tr.q[:n_ok]), times),
                            lift_scale)
        first = len(next(iter(keys.values())))
        for qk in arm.configuration(q):
            pin.forwardKinematics(model, data, qk)
            for j, body in enumerate(arm.body_names, start=1):
                m = data.liMi[j]
                keys[body].append(m.translation.tolist() if tracks[body][0] == "position"
                                  else pin.Quaternion(m.rotation).coeffs().tolist())
        segments.append(Segment(tr.iteration, first, len(q), tr.status))
    if not segments:
        raise InvalidParameterError("experiment", "trials without finite samples",
                                    "at least one trial with finite joint positions")
    clip_fps = fps * speed
    anim = mc.animation.Animation(default_framerate=clip_fps)
    paths = scene_paths(arm)
    for body, (prop, jstype) in tracks.items():
        values = keys[body]
        track = mc.animation.AnimationTrack(prop, jstype, list(range(len(values))), values)
        anim.clips[mc.path.Path(("meshcat", *paths[body].split("/")))] = \
            mc.animation.AnimationClip(tracks={prop: track}, fps=clip_fps, name=body)
    return anim, segments


def _check_joint_count(experiment, arm: Robot) -> None:
    """Refuse to draw a result of another number of joints than ``arm``'s."""
    n = np.shape(experiment.trials[0].q)[1]
    if n != arm.n:
        raise InvalidParameterError(
            "experiment", f"a result of {n} joints (robot = {experiment.scenario.robot!r})",
            f"a result of the drawn robot {arm.name!r} ({arm.n} joints); draw it with its own "
            "robot: Viewer(experiment_robot(experiment))")


def camera_view(arm: Robot, z_low: float = 0.0, z_high: float = 0.0):
    """Where the viewer's camera sits: it sees the arm's reach over the lift range.

    Meshcat's orbit controls (meshcat 0.3.2) always aim at the world origin, so the target is
    the origin and only the camera's distance follows the arm's size and the drawn lift range.

    Parameters
    ----------
    arm : Robot
        The paper's arm gives the reach l1 + l2 [m] and the shoulder height above the nut [m];
        another robot: :func:`robot_view` at its reference configuration.
    z_low, z_high : float
        Lowest and highest drawn nut travel [m] (the paper's arm).

    Returns
    -------
    target, eye : numpy.ndarray, shape (3,)
        The orbit target (the origin) and the camera position in the world frame [m]
        (perspective camera, 75 deg vertical field of view, z up).
    """
    if not isinstance(arm, Arm):
        return np.zeros(3), robot_view(arm)[1]
    reach_ = arm.parameters.l1 + arm.parameters.l2
    shoulder = float(arm.model.jointPlacements[2].translation[2])
    height = shoulder + max(abs(z_low), abs(z_high))
    direction = np.asarray(CAMERA_DIRECTION, dtype=float)
    eye = 1.7 * math.hypot(reach_, height) * direction / np.linalg.norm(direction)
    return np.zeros(3), eye


def robot_view(arm: Robot, Q=None, tool_frame: str | None = None):
    """For a robot other than the paper's arm: the scene point put on the orbit target, and
    the camera position that sees the robot over the configurations ``Q``.

    Meshcat's orbit target is the world origin; a robot standing on it would fill only the
    upper half of the view, so the viewer shifts pinilc's scene root by ``-centre``.

    Parameters
    ----------
    arm : Robot
        The robot.
    Q : array_like, shape (K, n), optional
        Joint coordinates to frame (drawn nut travel); default its reference configuration.
    tool_frame : str, optional
        See :func:`tool_frame_name`.

    Returns
    -------
    centre : numpy.ndarray, shape (3,)
        The middle of the box around the base, the joint origins, the tool tips and the
        visual geometry's bounding boxes over ``Q`` (robot base frame) [m].
    eye : numpy.ndarray, shape (3,)
        The camera position relative to the orbit target [m]: along
        :data:`CAMERA_DIRECTION`, :data:`ROBOT_CAMERA_FACTOR` times the box's half-diagonal
        away.
    """
    Q = (arm.reference_coordinates()[None, :] if Q is None
         else np.atleast_2d(np.asarray(Q, dtype=float)))
    Q = Q[np.all(np.isfinite(Q), axis=1)]
    if len(Q) > ROBOT_VIEW_SAMPLES:
        Q = Q[np.linspace(0, len(Q) - 1, ROBOT_VIEW_SAMPLES).round().astype(int)]
    model = arm.model
    data = model.createData()
    fid = model.getFrameId(tool_frame_name(arm, tool_frame))
    corners = _geometry_corners(arm)
    points = [np.zeros((1, 3))]
    for x in arm.configuration(Q):
        pin.forwardKinematics(model, data, x)
        points.append(np.array([data.oMi[j].translation for j in range(1, model.njoints)]))
        points.append(pin.updateFramePlacement(model, data, fid).translation[None, :])
        for joint, c in corners:
            m = data.oMi[joint]
            points.append(c @ m.rotation.T + m.translation)
    points = np.concatenate(points)
    lo, hi = points.min(axis=0), points.max(axis=0)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-3)
    direction = np.asarray(CAMERA_DIRECTION, dtype=float)
    return 0.5 * (lo + hi), ROBOT_CAMERA_FACTOR * radius * direction / np.linalg.norm(direction)


def _color(rgba) -> tuple[int, float]:
    r, g, b, a = (float(x) for x in rgba)
    return (round(r * 255) << 16) | (round(g * 255) << 8) | round(b * 255), a


def visual_geometry(arm: Robot):
    """The visual :class:`pinocchio.GeometryModel` the viewer draws, or None when the robot
    has no URDF: the paper's arm's from its URDF text; another robot's from
    :meth:`~pinilc.model.robot.Robot.visual_model` (meshes resolved in its package
    directories, reduced like the model when joints are locked).

    Parameters
    ----------
    arm : Robot
        The robot.

    Raises
    ------
    ModelError
        If a mesh file cannot be found (the message names the URDF and the mesh).
    """
    if isinstance(arm, Arm):
        return pin.buildGeomFromUrdfString(arm.model, arm.urdf_xml, pin.GeometryType.VISUAL)
    if arm.urdf_path is not None:
        return arm.visual_model()
    if not arm.urdf_xml:
        return None
    try:
        return pin.buildGeomFromUrdfString(arm.model, arm.urdf_xml, pin.GeometryType.VISUAL,
                                           None, list(arm.package_dirs))
    except (ValueError, RuntimeError) as e:
        raise ModelError(f"URDF of {arm.name!r}", f"cannot build its visual geometry: {e}") from e


def _mesh_file_object(mc, path: str, fmt: str, contents):
    """A meshcat object drawn from a mesh file with the file's own materials (three.js
    ``_meshfile_object``: a Collada file keeps its colours)."""

    class MeshFileObject(mc.geometry.Object):
        def __init__(self):
            super().__init__(None, None)

        def lower(self):
            return {"metadata": {"version": 4.5, "type": "Object"}, "geometries": [],
                    "materials": [],
                    "object": {"uuid": self.uuid, "type": "_meshfile_object", "format": fmt,
                               "data": contents, "resources": {},
                               "matrix": np.eye(4).flatten().tolist()}}

    return MeshFileObject()


def visual_object(mc, obj, source: str = "URDF"):
    """What meshcat draws for one visual geometry object, and where in its joint's frame.

    Box, Cylinder (three.js's axis is y: turned onto the URDF's z) and Sphere primitives, and
    meshes read from their files (``.stl``, ``.obj``, ``.dae``) in the URDF's colour
    (``meshColor``); a Collada file whose URDF visual names no material keeps the file's own
    materials, as Pinocchio's meshcat viewer draws it. ``meshScale`` scales the placement.

    Parameters
    ----------
    mc : module
        meshcat (from :func:`_meshcat`).
    obj : pinocchio.GeometryObject
        The visual geometry object (``meshPath`` resolved).
    source : str, optional
        Where it comes from, for messages about a shape without a mesh file.

    Returns
    -------
    drawn : meshcat geometry or object
        To ``set_object``.
    material : meshcat material or None
        None when ``drawn`` is a complete object.
    placement : numpy.ndarray, shape (4, 4)
        In the frame of the geometry's parent joint (``obj.placement``, times the scale).

    Raises
    ------
    ModelError
        For a mesh file that cannot be read (naming the file) or a shape meshcat cannot draw.
    """
    g, tf = mc.geometry, mc.transformations
    shape = obj.geometry
    placement = obj.placement.homogeneous
    kind = type(shape).__name__  # hpp-fcl / coal shapes
    color, alpha = _color(obj.meshColor)
    material = g.MeshPhongMaterial(color=color, opacity=alpha)
    scale = np.asarray(obj.meshScale, dtype=float)
    if not np.all(scale == 1.0):
        placement = placement @ np.diag([*scale, 1.0])
    if kind == "Box":
        return g.Box((2.0 * np.asarray(shape.halfSide)).tolist()), material, placement
    if kind == "Cylinder":
        placement = placement @ tf.rotation_matrix(math.pi / 2, [1, 0, 0])  # y -> z
        return g.Cylinder(2.0 * shape.halfLength, shape.radius), material, placement
    if kind == "Sphere":
        return g.Sphere(shape.radius), material, placement
    path = str(obj.meshPath)
    suffix = pathlib.Path(path).suffix.lower()
    if suffix not in MESH_FORMATS:
        raise ModelError(path or source, f"visual '{obj.name}' is a {kind}"
                         + (f" from a '{suffix}' file" if suffix else "")
                         + "; the viewer draws boxes, cylinders, spheres and meshes in "
                         + ", ".join(MESH_FORMATS) + " files")
    try:
        if suffix == ".stl":
            return g.StlMeshGeometry.from_file(path), material, placement
        if suffix == ".obj":
            return g.ObjMeshGeometry.from_file(path), material, placement
        if obj.overrideMaterial:  # the URDF gives the colour
            return g.DaeMeshGeometry.from_file(path), material, placement
        contents = pathlib.Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ModelError(path, f"cannot read the mesh of visual '{obj.name}': {e}") from e
    return _mesh_file_object(mc, path, "dae", contents), None, placement


# ----------------------------------------------------------------------------- the server
class MeshcatServer:
    """Meshcat's server in a subprocess, listening on 127.0.0.1 only, that dies with its parent.

    meshcat 0.3.2's ``ZMQWebSocketBridge`` calls tornado's ``app.listen(port)`` without an
    address, which binds every interface. This runs ``python -m pinilc.output.viz --parent
    <pid>``: the same bridge with ``listen(port, address="127.0.0.1")`` and its ZMQ socket on
    127.0.0.1, plus a watchdog that stops the server once its parent process is gone (checked
    every :data:`WATCHDOG_PERIOD` seconds; unlike a handler in the parent this also works when
    the parent is killed by SIGKILL). :meth:`stop` also runs at interpreter exit, so a parent
    that exits normally leaves no server behind.

    Parameters
    ----------
    timeout : float, optional
        How long to wait for the server to report its addresses [s].

    Attributes
    ----------
    process : subprocess.Popen
    zmq_url : str
        Where :class:`meshcat.Visualizer` connects, e.g. ``"tcp://127.0.0.1:6000"``.
    web_url : str
        The viewer page, e.g. ``"http://127.0.0.1:7000/static/"``.

    Raises
    ------
    PinilcError
        If the server exits or stays silent during ``timeout`` (the message holds its stderr).
    """

    def __init__(self, timeout: float = SERVER_START_TIMEOUT):
        timeout = check_positive("timeout", timeout, unit="[s]")
        env = dict(os.environ)
        src = str(pathlib.Path(__file__).resolve().parents[2])  # the child imports this pinilc
        env["PYTHONPATH"] = os.pathsep.join(p for p in (src, env.get("PYTHONPATH")) if p)
        self._stderr = tempfile.TemporaryFile()
        self.zmq_url = self.web_url = ""
        # a session of its own: Ctrl-C in a terminal or notebook reaches the parent only, which
        # stops the server in close()/atexit; the watchdog covers a parent that cannot
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-m", "pinilc.output.viz", "--parent", str(os.getpid())],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self._stderr, env=env,
            start_new_session=True)
        atexit.register(self.stop)
        found = self._read_addresses(timeout)
        if set(found) != {"zmq_url", "web_url"}:
            self.stop(keep_log=True)
            self._stderr.seek(0)
            log = self._stderr.read().decode("utf-8", "replace")[-3000:]
            self._stderr.close()
            raise PinilcError(f"the meshcat server (pid {self.process.pid}) did not report its "
                              f"addresses within {timeout:g} s (exit code "
                              f"{self.process.returncode}); its stderr:\n{log}")
        self.zmq_url, self.web_url = found["zmq_url"], found["web_url"]

    def _read_addresses(self, timeout: float) -> dict:
        found = {}

        def read():
            for raw in self.process.stdout:
                key, _, value = raw.decode("utf-8", "replace").strip().partition("=")
                if key in ("zmq_url", "web_url"):
                    found[key] = value
                if len(found) == 2:
                    return

        reader = threading.Thread(target=read, name="meshcat-server-addresses", daemon=True)
        reader.start()
        reader.join(timeout)
        if reader.is_alive():  # silent server: stop it, which ends the read with EOF
            self.process.kill()
            reader.join(10.0)
        self.process.stdout.close()  # the server writes nothing more to it
        return dict(found)

    @property
    def pid(self) -> int:
        return self.process.pid

    def running(self) -> bool:
        return self.process.poll() is None

    def stop(self, keep_log: bool = False) -> None:
        """Kill the server and wait for it (idempotent)."""
        atexit.unregister(self.stop)
        if self.process.poll() is None:
            self.process.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(timeout=10)
        if not keep_log:
            self._stderr.close()


def _server_main(argv=None) -> int:
    """``python -m pinilc.output.viz --parent PID``: the process :class:`MeshcatServer` starts.

    Prints ``zmq_url=...`` and ``web_url=...`` on stdout, then serves until the process
    ``PID`` is no longer its parent (it died and this process was re-parented).
    """
    parser = argparse.ArgumentParser(
        prog="python -m pinilc.output.viz",
        description="meshcat server on 127.0.0.1 that exits with its parent process")
    parser.add_argument("--parent", type=int, required=True,
                        help="pid of the process that started the server")
    args = parser.parse_args(argv)
    if os.getppid() != args.parent:
        print(f"parent process {args.parent} is already gone", file=sys.stderr)
        return 3
    _meshcat()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import tornado.ioloop
        from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LoopbackBridge(ZMQWebSocketBridge):
        """meshcat's bridge, its HTTP/WebSocket port bound to 127.0.0.1 only.

        meshcat 0.3.2 calls ``self.app.listen(port)`` without an address, which tornado
        binds on every interface; this app's ``listen`` adds the address.
        """

        def make_app(self):
            app = super().make_app()
            listen = app.listen

            def listen_on_loopback(port, **kwargs):
                return listen(port, address=LOOPBACK, **kwargs)

            app.listen = listen_on_loopback
            return app

    bridge = LoopbackBridge(host=LOOPBACK)  # host: the ZMQ socket and the reported web_url

    def watchdog():
        if os.getppid() != args.parent:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(watchdog, 1000.0 * WATCHDOG_PERIOD).start()
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}", flush=True)
    # nobody reads stdout any more: a full pipe must not block the server
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    bridge.run()
    bridge.zmq_socket.close(linger=0)
    return 0


# ----------------------------------------------------------------------------- the viewer
class Viewer:
    """A robot in a meshcat viewer: the paper's arm, or any :class:`~pinilc.model.robot.Robot`.

    Parameters
    ----------
    arm : Robot, optional
        The model to draw (default :meth:`Arm.paper`); for a result use
        ``Viewer(experiment_robot(experiment))``.
    zmq_url : str, optional
        Connect to a running meshcat server (e.g. ``"tcp://127.0.0.1:6000"``); None starts a
        :class:`MeshcatServer` (listening on 127.0.0.1 only; stopped by :meth:`close`).
    open : bool, optional
        Open the viewer's page in the web browser.
    lift_scale : float, optional
        Factor applied to every drawn nut travel (the screw joint's: the paper's lift)
        (:meth:`display`, :meth:`animate`, :meth:`show_desired`) [-]; when not 1 a legend says
        so. None (default): each :meth:`animate` or :meth:`show_desired` takes
        :func:`auto_lift_scale` of its experiment (200 for the paper's ``screw_angle`` results,
        whose nut moves 0.8 mm; 1 for a robot without a screw joint).
    tool_frame : str, optional
        The frame drawn as the tool tip (:func:`tool_frame_name`; default ``tool`` for the
        paper's arm, the last joint's child link for another robot).

    Attributes
    ----------
    vis : meshcat.Visualizer
    arm : Robot
    tool_frame : str
        The tool-tip frame in use.
    server : MeshcatServer or None
        The server this viewer started (None with ``zmq_url``).
    lift_scale : float
        The factor in use (1 until an automatic scale is chosen).
    lift_joint : int
        The joint (0-based) whose travel ``lift_scale`` multiplies: 0 for the paper's arm,
        else the screw joint of the last experiment drawn (-1: none).
    segments : list of Segment
        The trials of the last :meth:`animate`.
    url : str
        Address of the viewer page.

    Examples
    --------
    >>> v = Viewer()                             # doctest: +SKIP
    >>> v.animate(experiment, iteration=5)       # doctest: +SKIP
    >>> v.jupyter_cell()                         # doctest: +SKIP
    >>> Viewer(experiment_robot(ur5_result)).animate(ur5_result)   # doctest: +SKIP
    """

    def __init__(self, arm: Robot | None = None, zmq_url: str | None = None, open: bool = False,
                 *, lift_scale: float | None = None, tool_frame: str | None = None):
        mc = _meshcat()
        self.arm = Arm.paper() if arm is None else arm
        if not isinstance(self.arm, Robot):
            raise InvalidParameterError("arm", type(arm).__name__,
                                        "a pinilc.model.robot.Robot (the paper's Arm or any "
                                        "URDF robot) or None")
        self.tool_frame = tool_frame_name(self.arm, tool_frame)
        self._fixed_scale = None if lift_scale is None else check_positive("lift_scale",
                                                                            lift_scale)
        self.lift_scale = 1.0 if lift_scale is None else self._fixed_scale
        self.lift_joint = 0 if isinstance(self.arm, Arm) else -1
        geometry = visual_geometry(self.arm)  # before any server: a missing mesh fails fast
        self.vis = None
        self.server = MeshcatServer() if zmq_url is None else None
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the page's URL
                self.vis = mc.Visualizer(zmq_url=self.server.zmq_url if zmq_url is None
                                         else zmq_url)
        except Exception as e:
            self.close()
            raise PinilcError(f"cannot reach the meshcat server (zmq_url={zmq_url!r}): "
                              f"{type(e).__name__}: {e}") from e
        self.segments: list[Segment] = []
        self._data = self.arm.model.createData()
        self._paths = scene_paths(self.arm)
        self._scene_scale = 1.0  # labels and the tip ball, for a robot's size on screen
        self._centre = np.zeros(3)  # the scene point on the orbit target (robot_view)
        try:
            self.vis[ROOT].delete()
            self._draw_arm(mc, geometry)
            self._style_scene(mc)
            self.display(self.arm.reference_coordinates() if not isinstance(self.arm, Arm)
                         else pin.neutral(self.arm.model))
        except BaseException:
            self.close()
            raise
        if open:
            self.vis.open()

    # ------------------------------------------------------------ plumbing
    @property
    def url(self) -> str:
        return self._vis().url()

    def _vis(self):
        if self.vis is None:
            raise PinilcError("this Viewer is closed; create a new one")
        return self.vis

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect, and stop the meshcat server if this viewer started it (idempotent)."""
        if self.vis is not None:
            window = self.vis.window
            self.vis = None
            with contextlib.suppress(Exception):
                window.zmq_socket.close(linger=0)
        if self.server is not None:
            self.server.stop()

    def serve(self, timeout: float | None = None) -> bool:
        """Block while the page is served: until the server exits or ``timeout`` [s] passes.

        Ctrl-C (KeyboardInterrupt) and exceptions raised by signal handlers end the wait too.

        Returns
        -------
        bool
            True if the server still runs (the timeout passed), False if it exited.
        """
        self._vis()
        if timeout is not None:
            timeout = check_positive("timeout", timeout, unit="[s]")
        if self.server is None:  # a server we did not start: just wait
            if timeout is None:
                threading.Event().wait()
            time.sleep(timeout)
            return True
        try:
            self.server.process.wait(timeout)
        except subprocess.TimeoutExpired:
            return True
        return False

    def jupyter_cell(self, height: int = 400):
        """The live viewer in a notebook cell (must be the cell's last expression)."""
        return self._vis().jupyter_cell(height=height)

    def static_html(self) -> str:
        """The current scene and animation as one self-contained HTML document."""
        return self._vis().static_html()

    def _scale_for(self, experiment) -> float:
        """Set and return the lift scale (and the lift joint) for drawing ``experiment``."""
        self.lift_joint = experiment.scenario.screw_index
        self.lift_scale = (auto_lift_scale(experiment, self.arm) if self._fixed_scale is None
                           else self._fixed_scale)
        return self.lift_scale

    # ------------------------------------------------------------ scene
    def _draw_arm(self, mc, geometry) -> None:
        """One node per visual geometry object under its joint's link node."""
        if geometry is None:
            warnings.warn(f"{self.arm.name!r} has no URDF: no visual geometry to draw",
                          stacklevel=3)
            return
        parents = {0: ROOT, **{j: self._paths[b]
                               for j, b in enumerate(self.arm.body_names, start=1)}}
        taken = set(self._paths.values())
        source = str(self.arm.urdf_path or self.arm.name)
        for obj in geometry.geometryObjects:
            drawn, material, placement = visual_object(mc, obj, source)
            path = f"{parents[obj.parentJoint]}/{obj.name.replace('/', '_')}"
            if path in taken:  # a visual named like a child link
                path += "_visual"
            taken.add(path)
            node = self.vis[path]
            if material is None:
                node.set_object(drawn)
            else:
                node.set_object(drawn, material)
            node.set_transform(placement)

    def _style_scene(self, mc) -> None:
        top, bottom = BACKGROUND
        self.vis["/Background"].set_property("top_color", list(top))
        self.vis["/Background"].set_property("bottom_color", list(bottom))
        self.vis["/Axes"].set_property("visible", False)
        self._frame_camera(0.0, 0.0)

    def _frame_camera(self, z_low: float, z_high: float, joints=None) -> None:
        """Place the default camera to see the arm's workspace (:func:`camera_view`; for a
        robot other than the paper's arm :func:`robot_view` of ``joints``, the scene root
        shifted to put the robot's middle on the orbit target)."""
        if isinstance(self.arm, Arm):
            self._view = camera_view(self.arm, z_low, z_high)
        else:
            self._centre, eye = robot_view(self.arm, joints, self.tool_frame)
            self._view = (np.zeros(3), eye)
            shift = pin.SE3(np.eye(3), -self._centre).homogeneous
            self.vis[ROOT].set_transform(shift)
            self.vis["/Grid"].set_transform(shift)  # the floor stays under the base
            # labels and the tip ball keep their size on screen
            self._scene_scale = float(np.linalg.norm(eye)) / LABEL_DISTANCE
        target, eye = self._view
        self.vis["/Cameras/default"].set_transform(np.eye(4))
        # the camera lives in a y-up frame: (x, y, z)_world -> (x, z, -y)
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(eye[0]), float(eye[2]), float(-eye[1])])

    @property
    def _label_size(self) -> float:
        return LABEL_SIZE * self._scene_scale

    def _text(self, path: str, text: str, position) -> None:
        """A text label in a vertical plane facing the camera."""
        mc = _meshcat()
        g = mc.geometry
        size = self._label_size

        class Plane(g.Geometry):
            def lower(self, object_data):
                return {"uuid": self.uuid, "type": "PlaneGeometry", "width": size,
                        "height": size, "widthSegments": 1, "heightSegments": 1}

        texture = g.GenericTexture({"type": "_text", "text": text, "font_size": 36,
                                    "font_face": "sans-serif"})
        material = g.MeshBasicMaterial(map=texture, transparent=True, alphaTest=0.1)
        target, eye = self._view
        normal = np.array([eye[0] - target[0], eye[1] - target[1], 0.0])
        normal /= np.linalg.norm(normal)
        up = np.array([0.0, 0.0, 1.0])
        pose = np.eye(4)
        pose[:3, 0], pose[:3, 1], pose[:3, 2] = np.cross(up, normal), up, normal
        pose[:3, 3] = position if isinstance(self.arm, Arm) else position + self._centre
        node = self.vis[path]
        node.set_object(g.Mesh(Plane(), material))
        node.set_transform(pose)

    def _line(self, path: str, points, color: int, segments: bool = False) -> None:
        g = _meshcat().geometry
        geometry = g.PointsGeometry(np.asarray(points, dtype=np.float32).T)
        material = g.LineBasicMaterial(color=color)
        line = g.LineSegments(geometry, material) if segments else g.Line(geometry, material)
        self._vis()[path].set_object(line)

    def display(self, q) -> None:
        """Show the robot at joint coordinates q (the nut travel of the screw joint
        :attr:`lift_joint` is multiplied by ``lift_scale``).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint coordinates [rad or m]: (nut travel [m], q2 [rad], q3 [rad]) for the paper's
            arm (Pinocchio's coordinates); a continuous joint's angle [rad] (not Pinocchio's
            cos, sin).
        """
        q = as_vector("q", q, self.arm.n)
        if self.lift_joint >= 0:
            q[self.lift_joint] *= self.lift_scale
        pin.forwardKinematics(self.arm.model, self._data, self.arm.configuration(q))
        vis = self._vis()
        for j, body in enumerate(self.arm.body_names, start=1):
            vis[self._paths[body]].set_transform(self._data.liMi[j].homogeneous)

    def show_desired(self, experiment) -> np.ndarray:
        """Draw the tool-tip path of the desired trajectory q_d(t) as a green line.

        Returns
        -------
        numpy.ndarray, shape (N, 3)
            The drawn path [m] (:func:`desired_tool_path`, nut travel times ``lift_scale``).
        """
        self._check_arm(experiment)
        path = desired_tool_path(experiment, self.arm, self._scale_for(experiment),
                                 tool_frame=self.tool_frame)
        self._line(DESIRED_PATH, path, DESIRED_COLOR)
        return path

    def _check_arm(self, experiment) -> None:
        experiment = _check_experiment(experiment)
        _check_joint_count(experiment, self.arm)
        scenario = experiment.scenario
        if scenario.paper_robot != isinstance(self.arm, Arm):
            warnings.warn(f"the experiment ran on robot = {scenario.robot!r}; the drawing uses "
                          f"the viewer's robot {self.arm.name!r}", stacklevel=3)
        elif scenario.paper_robot and scenario.arm_parameters() != self.arm.parameters:
            warnings.warn("the experiment's arm parameters differ from the viewer's arm; the "
                          "drawing uses the viewer's arm", stacklevel=3)

    def _draw_iteration(self, experiment, seg: Segment, label_at) -> None:
        """The group of one trial: its actual tool path, error marks and labels."""
        trial = experiment.trial(seg.iteration)
        group = f"{ITERATIONS}/iteration_{seg.iteration}"
        path = actual_tool_path(experiment, seg.iteration, self.arm, self.lift_scale,
                                tool_frame=self.tool_frame)
        self._line(f"{group}/actual_tool_path", path, ACTUAL_COLOR)
        n_ok = _finite_prefix(trial)
        times = np.linspace(float(trial.t[0]), float(trial.t[n_ok - 1]), ERROR_MARKS)
        actual, desired = _tool_tips(experiment, trial, self.arm, times, self.lift_scale,
                                     self.tool_frame)
        pairs = np.empty((2 * ERROR_MARKS, 3))
        pairs[0::2], pairs[1::2] = actual, desired
        self._line(f"{group}/tracking_error", pairs, ERROR_COLOR, segments=True)
        title = f"iteration {seg.iteration} of {experiment.iterations}"
        if seg.status != "ok":
            title += f" ({seg.status})"
        self._text(f"{group}/title", title, label_at)
        error = tool_error(experiment, seg.iteration, self.arm,
                           tool_frame=self.tool_frame)[1].max()
        self._text(f"{group}/error", f"max tool-tip error {1e3 * error:.3g} mm",
                   label_at - np.array([0.0, 0.0, 0.16 * self._label_size]))

    def animate(self, experiment, iteration=None, fps: float = 50.0, speed: float = 1.0,
                *, play: bool = True, repetitions: int = 1):
        """Play a trial (or all trials back to back) beside the desired tool path.

        Draws the desired tool path (green) and, per trial, the actual tool path (purple), red
        segments from the actual to the desired tool tip at :data:`ERROR_MARKS` instants, and
        the labels "iteration k of n" and "max tool-tip error ... mm" (:func:`tool_error`);
        only the playing trial's group is visible. A green ball follows the desired tool tip.

        Parameters
        ----------
        experiment : pinilc.sim.results.Experiment
            The result to play (the screw joint in its scenario's coordinate).
        iteration : int, optional
            1-based iteration (negative counts from the end); None plays every trial in turn.
        fps : float, optional
            Frames per second of trial time [1/s] (4 s -> 200 frames at 50 fps).
        speed : float, optional
            Playback speed, 1 = real time [-].
        play : bool, optional
            Start playing at once (else use the viewer's Animations controls).
        repetitions : int, optional
            How many times the clip plays.

        Returns
        -------
        meshcat.animation.Animation
            As sent: :func:`build_animation`'s link clips, the desired tip's position clip and,
            when several trials play, one visibility clip per trial group.

        Raises
        ------
        InvalidParameterError
            If ``iteration`` does not exist (the message gives the valid range).
        """
        self._check_arm(experiment)
        scale = self._scale_for(experiment)
        anim, segments = build_animation(experiment, self.arm, iteration, fps, speed, scale)
        mc = _meshcat()
        g = mc.geometry
        vis = self._vis()
        self.show_desired(experiment)
        tj = experiment.scenario.screw_index
        x = (nut_coordinates(experiment.scenario, experiment.trials[0].qd, scale)[:, tj]
             if tj >= 0 else np.zeros(1))
        joints = None
        if not isinstance(self.arm, Arm):  # frame q_d and the trials played
            joints = np.concatenate(
                [nut_coordinates(experiment.scenario, experiment.trials[0].qd, scale)]
                + [nut_coordinates(experiment.scenario, experiment.trial(seg.iteration).q, scale)
                   for seg in segments])
        self._frame_camera(min(float(x.min()), 0.0), max(float(x.max()), 0.0), joints)
        target, eye = self._view
        vis[ITERATIONS].delete()
        vis[LABELS].delete()
        # above the shoulder, a third of the way towards the camera (in front of the screw rod);
        # higher for a robot standing on the origin, which fills the middle of the view
        dist = float(np.linalg.norm(eye - target))
        height = 0.25 if isinstance(self.arm, Arm) else ROBOT_LABEL_HEIGHT
        label_at = target + (eye - target) / 3.0 + np.array([0.0, 0.0, height * dist])
        total = segments[-1].first_frame + segments[-1].n_frames
        tips = []
        for i, seg in enumerate(segments):
            self._draw_iteration(experiment, seg, label_at)
            trial = experiment.trial(seg.iteration)
            times = frame_times(np.asarray(trial.t[:_finite_prefix(trial)], dtype=float), fps)
            tips.append(_tool_tips(experiment, trial, self.arm, times, scale,
                                   self.tool_frame)[1])
            if len(segments) == 1:
                continue
            name = f"{ITERATIONS}/iteration_{seg.iteration}"
            # three.js applies an animated property only when its value changes between two
            # updates, measured from the value it had when the clip started. While playing, the
            # groups are left visible (the default) so that the first trial's "visible" at
            # frame 0, equal to that start value, is right whatever order the browser gets the
            # commands in (a late browser receives the animation before the objects).
            if not play:
                vis[name].set_property("visible", i == 0)
            end = seg.first_frame + seg.n_frames
            frames = sorted({0, seg.first_frame, total - 1} | ({end} if end < total else set()))
            values = [seg.first_frame <= f < end for f in frames]
            track = mc.animation.AnimationTrack("visible", "boolean", frames, values)
            anim.clips[vis[name].path] = mc.animation.AnimationClip(
                tracks={"visible": track}, fps=anim.default_framerate, name=name)
        tips = np.concatenate(tips)
        # see-through: the tool may hide it
        vis[DESIRED_TIP].set_object(g.Sphere(TIP_RADIUS * self._scene_scale),
                                    g.MeshPhongMaterial(color=DESIRED_COLOR, opacity=0.5,
                                                        transparent=True))
        track = mc.animation.AnimationTrack("position", "vector3", list(range(len(tips))),
                                            tips.tolist())
        anim.clips[vis[DESIRED_TIP].path] = mc.animation.AnimationClip(
            tracks={"position": track}, fps=anim.default_framerate, name="desired_tip")
        legend = [("legend", f"nut travel shown x{scale:g}")] if scale != 1.0 else []
        legend.append(("colours", "green desired, purple actual"))
        for k, (name, text) in enumerate(legend, start=2):  # below the trial's two labels
            self._text(f"{LABELS}/{name}", text,
                       label_at - np.array([0.0, 0.0, k * 0.16 * self._label_size]))
        # The scene's static state is the clip's end (start when not playing): a browser that
        # plays the clip before it has read the whole scene (slow first render) then still
        # ends in a consistent state.
        tr = experiment.trial((segments[-1] if play else segments[0]).iteration)
        n_ok = _finite_prefix(tr)
        t, q = np.asarray(tr.t[:n_ok], dtype=float), np.asarray(tr.q[:n_ok], dtype=float)
        at = frame_times(t, fps)[-1 if play else 0]
        self.display(nut_coordinates(experiment.scenario, _resample(t, q, [at]))[0])
        vis[DESIRED_TIP].set_transform(pin.SE3(np.eye(3), tips[-1 if play else 0]).homogeneous)
        vis.set_animation(anim, play=play, repetitions=repetitions)
        self.segments = segments
        return anim


# ----------------------------------------------------------------------------- export
def _as_experiment(result) -> Experiment:
    if isinstance(result, Experiment):
        return result
    if isinstance(result, (str, os.PathLike)):
        return Experiment.load(result)  # ResultFormatError naming the directory
    raise InvalidParameterError("result", type(result).__name__,
                                "an Experiment or the path of a result directory")


def export_html(result, path, iteration=None, fps: float = 30.0, *, speed: float = 1.0,
                lift_scale: float | None = None, tool_frame: str | None = None) -> pathlib.Path:
    """Write the animated robot as one self-contained, offline HTML file (meshcat static export).

    The file holds meshcat's viewer script, the robot (:func:`experiment_robot`: the paper's
    arm, or the URDF robot the experiment ran on with its meshes embedded), the desired and
    actual tool paths, the tracking error marks and labels, and the animation
    (:meth:`Viewer.animate`); it loads no other file. A temporary :class:`MeshcatServer` runs
    while the file is made.

    Parameters
    ----------
    result : Experiment or str or os.PathLike
        A result, or a result directory written by :meth:`Experiment.save`.
    path : str or os.PathLike
        The HTML file to write (atomically: temporary file + rename); its directory must exist.
    iteration : int, optional
        The 1-based iteration to show; None plays all of them back to back.
    fps : float, optional
        Frames per second of trial time [1/s].
    speed : float, optional
        Playback speed (1 = real time) [-].
    lift_scale : float, optional
        Factor on the drawn nut travel [-] (a legend says so when not 1); None (default):
        :func:`auto_lift_scale`.
    tool_frame : str, optional
        The frame drawn as the tool tip (:func:`tool_frame_name`).

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    OptionalDependencyError
        If meshcat is not installed (``pip install 'pinilc[viz]'``).
    ResultFormatError
        If ``result`` is a directory that does not hold a complete result.
    ModelError
        If the experiment's robot cannot be loaded or a mesh file is missing (naming the file).
    InvalidParameterError
        If ``iteration`` does not exist (the message gives the valid range), ``path``'s
        directory does not exist, or ``tool_frame`` is not a frame of the robot.
    """
    _meshcat()
    experiment = _check_experiment(_as_experiment(result))
    _selected_trials(experiment, iteration)
    check_positive("fps", fps, unit="[1/s]")
    check_positive("speed", speed)
    if lift_scale is not None:
        check_positive("lift_scale", lift_scale)
    path = pathlib.Path(path)
    if not path.parent.is_dir():
        raise InvalidParameterError("path", str(path), "a file in an existing directory")
    viewer = Viewer(experiment_robot(experiment), lift_scale=lift_scale, tool_frame=tool_frame)
    try:
        viewer.animate(experiment, iteration, fps=fps, speed=speed)
        html = viewer.static_html()
    finally:
        viewer.close()
    atomic_write(path, html)
    return path


def html_commands(html: str) -> list[dict]:
    """The meshcat commands embedded in a static HTML export, decoded (for checks and tests).

    Returns
    -------
    list of dict
        One per command, in file order, e.g. ``{"type": "set_animation", "animations": [...]}``.
    """
    mc = _meshcat()  # noqa: F841 - umsgpack is a dependency of meshcat
    import base64
    import re

    import umsgpack

    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"\)', html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


if __name__ == "__main__":
    sys.exit(_server_main())
