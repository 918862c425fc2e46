"""The meshcat animation of a result: one track per moving link, one segment per trial.

Frames are the trial resampled (linear interpolation of the joint positions) at ``fps``
frames per second of trial time, so the frame count depends on the duration only: a 4 s trial
gives 200 frames at 50 fps whatever the step or output rate. The clip plays at ``fps * speed``
frames per second (``speed=1``: real time). With ``iteration=None`` all trials play back to
back; the group of the trial playing is the one visible (its visibility is animated).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pinilc.errors import InvalidParameterError
from pinilc.model.robot import Robot
from pinilc.output.viz.geometry import link_tracks, scene_paths
from pinilc.output.viz.paths import (
    _check_experiment,
    _check_joint_count,
    _default_arm,
    _finite_prefix,
    _resample,
    _selected_trials,
    frame_times,
    nut_coordinates,
)
from pinilc.output.viz.server import _meshcat
from pinilc.validation import check_positive

__all__ = ["Segment", "build_animation"]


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


#: the highest frame rate drawn [1/s], and the most frames of one animation
MAX_FPS = 240.0
MAX_FRAMES = 200_000


def check_fps(fps) -> float:
    """``fps`` in (0, :data:`MAX_FPS`] frames/s, else an InvalidParameterError naming it."""

    fps = check_positive("fps", fps, unit="[1/s]")
    if fps > MAX_FPS:
        raise InvalidParameterError("fps", fps, f"a frame rate in (0, {MAX_FPS:g}] frames/s "
                                    "(a screen shows at most that many)")
    return fps


def build_animation(experiment, arm: Robot | None = None, iteration=None, fps: float = 50.0,
                    speed: float = 1.0, lift_scale: float = 1.0):
    """Meshcat animation of the arm following q_i(t): one track per moving link.

    Each link's node holds its joint placement relative to its parent link (``data.liMi``), so
    a prismatic joint animates the node's position only, a revolute or continuous joint its
    rotation only (:func:`link_tracks`).

    Parameters
    ----------
    experiment : pinilc.sim.results.experiment.Experiment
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
    fps = check_fps(fps)
    speed = check_positive("speed", speed)
    lift_scale = check_positive("lift_scale", lift_scale)
    trials = _selected_trials(experiment, iteration)
    arm = _default_arm(experiment, arm)
    _check_joint_count(experiment, arm)
    model, data = arm.model, arm.model.createData()
    tracks = link_tracks(arm)
    keys = {body: [] for body in tracks}
    segments = []
    frames = 0
    for tr in trials:
        n_ok = _finite_prefix(tr)
        if n_ok == 0:
            warnings.warn(f"iteration {tr.iteration} holds no finite sample; not animated",
                          stacklevel=2)
            continue
        t = np.asarray(tr.t[:n_ok], dtype=float)
        times = frame_times(t, fps)
        frames += len(times)
        if frames > MAX_FRAMES:
            from pinilc.errors import InvalidParameterError

            raise InvalidParameterError("fps", fps, f"a rate giving at most {MAX_FRAMES} frames "
                                        "for the trials drawn (choose a lower fps or one "
                                        "--iteration)")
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
