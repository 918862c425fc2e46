"""The :class:`Viewer`: a robot in a live meshcat viewer, its trials animated beside the desired
tool path.

The scene is built by :mod:`~pinilc.output.viz.geometry`, the drawn paths come from
:mod:`~pinilc.output.viz.paths` (which says how a result's joint coordinates and the lift scale
are drawn), the link clips from :mod:`~pinilc.output.viz.animation`, and the server this viewer
starts from :mod:`~pinilc.output.viz.server`.
"""

from __future__ import annotations

import contextlib
import io
import subprocess
import threading
import time
import warnings

import numpy as np
import pinocchio as pin

from pinilc.errors import InvalidParameterError, PinilcError
from pinilc.model.arm import Arm
from pinilc.model.robot import Robot
from pinilc.output.viz.animation import Segment, build_animation
from pinilc.output.viz.camera import camera_view, robot_view
from pinilc.output.viz.geometry import (
    DESIRED_PATH,
    DESIRED_TIP,
    ITERATIONS,
    LABELS,
    ROOT,
    scene_paths,
    visual_geometry,
    visual_object,
)
from pinilc.output.viz.paths import (
    _check_experiment,
    _check_joint_count,
    _finite_prefix,
    _resample,
    _tool_tips,
    actual_tool_path,
    auto_lift_scale,
    desired_tool_path,
    frame_times,
    nut_coordinates,
    tool_error,
    tool_frame_name,
)
from pinilc.output.viz.server import MeshcatServer, _meshcat
from pinilc.validation import as_vector, check_positive

__all__ = ["ACTUAL_COLOR", "BACKGROUND", "DESIRED_COLOR", "ERROR_COLOR", "ERROR_MARKS",
           "LABEL_DISTANCE", "LABEL_SIZE", "ROBOT_LABEL_HEIGHT", "TIP_RADIUS", "Viewer"]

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
#: Height of a robot's labels above the orbit target, in camera distances (the paper's: 0.25).
ROBOT_LABEL_HEIGHT = 0.3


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
        experiment : pinilc.sim.results.experiment.Experiment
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
