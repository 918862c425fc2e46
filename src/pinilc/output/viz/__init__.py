"""Meshcat viewer of a robot: live display, animated trials and a self-contained HTML export.

Any robot an experiment ran on: the paper's arm, or a URDF arm (:class:`~pinilc.model.robot.Robot`,
e.g. ``ur5`` or ``panda`` from example-robot-data) drawn with its own meshes. Meshcat (the
``viz`` extra) is imported only inside the functions that draw; without it they raise
:class:`~pinilc.errors.OptionalDependencyError` and the rest of the package is unaffected.

The modules, in the order the data flows through them:

==============  ==============================================================================
module          holds
==============  ==============================================================================
``paths``       tool-tip kinematics of a result: joint coordinates as drawn, the desired and
                actual tool paths, the tool-tip error, the lift scale (numpy and Pinocchio)
``geometry``    the scene tree (one node per link), the visual geometry from the URDF, what
                meshcat draws of each geometry object, the robot's reach
``camera``      where the camera sits
``animation``   the link clips of a result and where each trial sits in them
``server``      the lazy meshcat import and meshcat's server process on 127.0.0.1
``viewer``      :class:`Viewer`: the live viewer, the drawn paths, labels and animation
``html``        :func:`export_html`, the static HTML file, and :func:`html_commands`
==============  ==============================================================================

In a notebook: ``v = Viewer(); v.animate(experiment); v.jupyter_cell()``; for a robot's result
``v = Viewer(experiment_robot(experiment))``.
"""

from __future__ import annotations

from pinilc.output.viz.animation import Segment, build_animation
from pinilc.output.viz.camera import (
    CAMERA_DIRECTION,
    ROBOT_CAMERA_FACTOR,
    ROBOT_VIEW_SAMPLES,
    camera_view,
    robot_view,
)
from pinilc.output.viz.geometry import (
    DESIRED_PATH,
    DESIRED_TIP,
    ITERATIONS,
    LABELS,
    MESH_FORMATS,
    ROOT,
    TRACK_OF_JOINT_TYPE,
    link_tracks,
    reach,
    scene_paths,
    visual_geometry,
    visual_object,
)
from pinilc.output.viz.html import export_html, html_commands
from pinilc.output.viz.paths import (
    LIFT_VISIBLE_FRACTION,
    PATH_RATE,
    actual_tool_path,
    auto_lift_scale,
    desired_tool_path,
    experiment_robot,
    frame_times,
    nut_coordinates,
    tool_error,
    tool_frame_name,
    tool_positions,
)
from pinilc.output.viz.server import (
    LOOPBACK,
    SERVER_START_TIMEOUT,
    WATCHDOG_PERIOD,
    MeshcatServer,
    _meshcat,  # noqa: F401 - the lazy import, as before the split (tests draw with it)
)
from pinilc.output.viz.viewer import (
    ACTUAL_COLOR,
    BACKGROUND,
    DESIRED_COLOR,
    ERROR_COLOR,
    ERROR_MARKS,
    LABEL_DISTANCE,
    LABEL_SIZE,
    ROBOT_LABEL_HEIGHT,
    TIP_RADIUS,
    Viewer,
)

__all__ = ["ACTUAL_COLOR", "BACKGROUND", "CAMERA_DIRECTION", "DESIRED_COLOR", "DESIRED_PATH",
           "DESIRED_TIP", "ERROR_COLOR", "ERROR_MARKS", "ITERATIONS", "LABELS", "LABEL_DISTANCE",
           "LABEL_SIZE", "LIFT_VISIBLE_FRACTION", "LOOPBACK", "MESH_FORMATS", "PATH_RATE",
           "ROBOT_CAMERA_FACTOR", "ROBOT_LABEL_HEIGHT", "ROBOT_VIEW_SAMPLES", "ROOT",
           "SERVER_START_TIMEOUT", "TIP_RADIUS", "TRACK_OF_JOINT_TYPE", "WATCHDOG_PERIOD",
           "MeshcatServer", "Segment", "Viewer", "actual_tool_path", "auto_lift_scale",
           "build_animation", "camera_view", "desired_tool_path", "experiment_robot", "export_html",
           "frame_times", "html_commands", "link_tracks", "nut_coordinates", "reach", "robot_view",
           "scene_paths", "tool_error", "tool_frame_name", "tool_positions", "visual_geometry",
           "visual_object"]
