"""Where the viewer's camera sits: the paper's arm over its lift range, another robot over the
configurations it moves through.

The camera looks at the world origin (meshcat's orbit target) from :func:`camera_view`; for a robot
other than the paper's arm the scene root is shifted so that the middle of the box the robot
moves in sits on that target (:func:`robot_view`).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from pinilc.model.arm import Arm
from pinilc.model.robot import Robot
from pinilc.output.viz.geometry import _geometry_corners
from pinilc.output.viz.paths import tool_frame_name

__all__ = ["CAMERA_DIRECTION", "ROBOT_CAMERA_FACTOR", "ROBOT_VIEW_SAMPLES", "camera_view",
           "robot_view"]

#: Direction from the orbit target to the camera (world frame, z up).
CAMERA_DIRECTION = (0.45, -1.0, 0.8)
#: Camera distance of a robot other than the paper's arm, in half-diagonals of the box it
#: moves in (:func:`robot_view`; 1 / sin(75 deg / 2) = 1.64 fits a ball in the view).
ROBOT_CAMERA_FACTOR = 1.6
#: Configurations :func:`robot_view` samples at most.
ROBOT_VIEW_SAMPLES = 100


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
