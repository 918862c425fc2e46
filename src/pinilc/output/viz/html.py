"""The static HTML export: one self-contained file holding the viewer, the scene and the animation.

:func:`export_html` writes one static HTML file holding meshcat's viewer script, the scene
(meshes included: about 10 MB for the UR5, 15 MB for the Panda) and the animation; it opens
offline in any WebGL browser. The robot's static state is the clip's last frame, so a browser
that renders late (the clip may be over before the first frame is drawn) still shows a
consistent picture; press "play" under "Animations" in the viewer's controls to replay. The
camera is placed by :mod:`~pinilc.output.viz.camera`.
"""

from __future__ import annotations

import os
import pathlib

from pinilc.errors import InvalidParameterError
from pinilc.files import atomic_write
from pinilc.output.viz.paths import _check_experiment, _selected_trials, experiment_robot
from pinilc.output.viz.server import _meshcat
from pinilc.output.viz.viewer import Viewer
from pinilc.sim.results.experiment import Experiment
from pinilc.validation import check_positive

__all__ = ["export_html", "html_commands"]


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
    from pinilc.output.viz.animation import check_fps

    check_fps(fps)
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
