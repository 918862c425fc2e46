"""Tool-tip paths of a result: joint coordinates as drawn, tool-tip kinematics, the lift scale.

Pure numpy and Pinocchio (no meshcat): what :mod:`pinilc.output.viz` draws of an experiment.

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
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from pinilc.errors import InvalidParameterError, ModelError, ShapeError
from pinilc.model.arm import TOOL_FRAME, Arm
from pinilc.model.robot import Robot
from pinilc.output.viz.geometry import reach
from pinilc.sim.results.experiment import Experiment
from pinilc.validation import check_positive

__all__ = ["LIFT_VISIBLE_FRACTION", "PATH_RATE", "actual_tool_path", "auto_lift_scale",
           "desired_tool_path", "experiment_robot", "frame_times", "nut_coordinates", "tool_error",
           "tool_frame_name", "tool_positions"]

#: Samples per second of trial time of the drawn tool paths and of :func:`tool_error` [Hz].
PATH_RATE = 100.0
#: :func:`auto_lift_scale` draws the nut's travel over this fraction of the :func:`reach`.
LIFT_VISIBLE_FRACTION = 0.25


def experiment_robot(experiment) -> Robot:
    """The robot an experiment ran on (its nominal model), to draw it.

    The paper's arm is built from the scenario's [arm] keys (:class:`~pinilc.model.arm.Arm`);
    another robot is loaded from its URDF (``scenario.robot``: a name of
    :data:`pinilc.model.robots.ROBOTS` or a path) with the scenario's locked joints.

    Parameters
    ----------
    experiment : pinilc.sim.results.experiment.Experiment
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
                                    "a pinilc.sim.results.experiment.Experiment (load a "
                                    "result directory with Experiment.load)")
    if not experiment.trials:
        raise InvalidParameterError("experiment", "an Experiment without trials",
                                    "an Experiment holding at least one trial")
    return experiment


def _selected_trials(experiment, iteration):
    if iteration is None:
        return list(experiment.trials)
    return [experiment.trial(iteration)]  # InvalidParameterError naming the valid range


def _check_joint_count(experiment, arm: Robot) -> None:
    """Refuse to draw a result of another number of joints than ``arm``'s."""
    n = np.shape(experiment.trials[0].q)[1]
    if n != arm.n:
        raise InvalidParameterError(
            "experiment", f"a result of {n} joints (robot = {experiment.scenario.robot!r})",
            f"a result of the drawn robot {arm.name!r} ({arm.n} joints); draw it with its own "
            "robot: Viewer(experiment_robot(experiment))")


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
    experiment : pinilc.sim.results.experiment.Experiment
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
    """Tool-tip path of the joint positions q_k(t) of iteration k (1-based, negative counts
    from the end), as :func:`desired_tool_path` draws q_d (the other arguments and the result
    as there).

    Sampled at :data:`PATH_RATE` per second of trial time over the trial's finite samples
    (a diverged trial ends at its last finite sample).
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
    experiment : pinilc.sim.results.experiment.Experiment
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
