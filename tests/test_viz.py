"""The meshcat viewer and its static HTML export (pinilc.output.viz)."""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import math
import os
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
import urllib.parse
import urllib.request

import numpy as np
import pytest

from pinilc.errors import (
    InvalidParameterError,
    OptionalDependencyError,
    PinilcError,
    ResultFormatError,
)
from pinilc.model.arm import Arm
from pinilc.output import viz
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import run_experiment

try:
    HAVE_MESHCAT = importlib.util.find_spec("meshcat") is not None
except ImportError:
    HAVE_MESHCAT = False
#: tests that draw need meshcat; the laziness tests and the pure helpers run without it
needs_meshcat = pytest.mark.skipif(not HAVE_MESHCAT,
                                   reason="meshcat (the viz extra) is not installed")

ANGLE_TOL = 1e-9      # joint angles recovered from quaternions [rad]
TRAVEL_TOL = 1e-12    # nut travel [m]
POSITION_TOL = 1e-12  # tool-tip positions [m]
MOVING_LINKS = ("nut", "rear_arm", "forearm")


@pytest.fixture(scope="module")
def experiment():
    """Two short trials of the paper's scenario (screw_angle coordinate): t = 0, 0.01 .. 0.19 s."""
    return run_experiment(Scenario.paper().replace(iterations=2, duration=0.2, dt=1e-3,
                                                   output_rate=100))


@pytest.fixture(scope="module")
def arm():
    return Arm.paper()


def _clips_by_path(anim) -> dict:
    return {p.lower(): c for p, c in anim.clips.items()}


def _long_experiment(experiment, duration=4.0, dt=1e-5):
    """A synthetic 4 s trial stored at a 10 us step (400 000 samples) from a real one."""
    t = np.arange(int(round(duration / dt))) * dt
    w = np.array([math.pi / 4, 2 * math.pi, 2 * math.pi])
    q = np.column_stack([np.sin(w[0] * t), np.sin(w[1] * t), np.cos(w[2] * t)])
    tr = dataclasses.replace(experiment.trials[0], t=t, q=q, qd=q)
    return dataclasses.replace(experiment, trials=[tr])


# ----------------------------------------------------------------------------- laziness
def test_package_imports_without_meshcat():
    code = ("import sys; sys.modules['meshcat'] = None\n"
            "import pinilc, pinilc.output.viz, pinilc.sim.simulate, pinilc.sim.results.experiment\n"
            "import pinilc.output.plots\n"
            "from pinilc.errors import OptionalDependencyError\n"
            "try:\n    pinilc.output.viz.Viewer()\nexcept OptionalDependencyError as e:\n"
            "    print('ERR', e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, f"pinilc failed to import without meshcat:\n{out.stderr}"
    assert "ERR The meshcat viewer needs the optional package `meshcat`" in out.stdout, \
        f"Viewer() without meshcat gave: {out.stdout!r}"
    assert "pip install 'pinilc[viz]'" in out.stdout, "the message does not say what to install"


def test_importing_viz_does_not_import_meshcat():
    code = "import sys, pinilc.output.viz; print('meshcat' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.stdout.strip() == "False", "importing pinilc.output.viz imported meshcat eagerly"


def test_missing_meshcat_raises_optional_dependency_error(experiment, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "meshcat", None)
    with pytest.raises(OptionalDependencyError, match=r"pip install 'pinilc\[viz\]'"):
        viz.export_html(experiment, tmp_path / "x.html")
    with pytest.raises(OptionalDependencyError, match="meshcat"):
        viz.build_animation(experiment)
    assert not list(tmp_path.iterdir()), "a file was written although meshcat is missing"


# ----------------------------------------------------------------------------- animation
def test_scene_paths_nest_like_the_kinematic_tree(arm):
    assert viz.scene_paths(arm) == {"nut": "pinilc/nut", "rear_arm": "pinilc/nut/rear_arm",
                                    "forearm": "pinilc/nut/rear_arm/forearm"}
    assert viz.link_tracks(arm) == {"nut": ("position", "vector3"),
                                    "rear_arm": ("quaternion", "quaternion"),
                                    "forearm": ("quaternion", "quaternion")}


@needs_meshcat
def test_one_track_per_moving_link(experiment, arm):
    anim, segments = viz.build_animation(experiment, arm, iteration=2, fps=50)
    clips = _clips_by_path(anim)
    expected = {"/meshcat/" + p for p in viz.scene_paths(arm).values()}
    assert set(clips) == expected, f"clips {sorted(clips)} are not one per moving link"
    n = segments[0].n_frames
    for body, (prop, _) in viz.link_tracks(arm).items():
        clip = clips["/meshcat/" + viz.scene_paths(arm)[body]]
        assert list(clip.tracks) == [prop], f"{body}: tracks {list(clip.tracks)}, want [{prop}]"
        track = clip.tracks[prop]
        assert track.frames == list(range(n)), f"{body}: frames are not 0..{n - 1}"
        assert len(track.values) == n, f"{body}: {len(track.values)} values for {n} frames"


@needs_meshcat
def test_frames_subsampled_to_fps(experiment):
    # stored samples t = 0, 0.01, ..., 0.19 s -> frames at 0, 0.02, ..., 0.18 s
    for fps, expected in ((50, 10), (20, 4), (200, 39)):
        _, segments = viz.build_animation(experiment, iteration=1, fps=fps)
        assert segments[0].n_frames == expected, \
            f"fps={fps}: {segments[0].n_frames} frames, expected {expected}"


@needs_meshcat
def test_long_fine_trial_gives_200_frames_not_400000(experiment):
    long = _long_experiment(experiment)
    assert long.trials[0].t.size == 400_000
    anim, segments = viz.build_animation(long, fps=50)
    assert segments[0].n_frames == 200, f"{segments[0].n_frames} frames for 4 s at 50 fps"
    for path, clip in _clips_by_path(anim).items():
        for track in clip.tracks.values():
            assert len(track.frames) == 200, f"{path}: {len(track.frames)} keys"


@needs_meshcat
def test_track_values_follow_the_trial(experiment, arm):
    """Nut track = lift_scale r tan(delta) q1 (screw_angle); rotations = q2, q3 at the frames."""
    lift_scale = 200.0
    anim, segments = viz.build_animation(experiment, arm, iteration=1, fps=50,
                                         lift_scale=lift_scale)
    tr = experiment.trials[0]
    times = np.arange(segments[0].n_frames) / 50.0
    q = np.column_stack([np.interp(times, tr.t, tr.q[:, j]) for j in range(3)])
    screw = experiment.scenario.screw()
    clips = _clips_by_path(anim)
    nut = np.array(clips["/meshcat/pinilc/nut"].tracks["position"].values)
    np.testing.assert_allclose(nut[:, 2], lift_scale * q[:, 0] * screw.radius * screw.tan_lead,
                               rtol=0, atol=TRAVEL_TOL,
                               err_msg="drawn nut travel != lift_scale * phi r tan(delta)")
    np.testing.assert_allclose(nut[:, :2], 0.0, atol=TRAVEL_TOL,
                               err_msg="the nut left the screw axis")
    for body, j in (("rear_arm", 1), ("forearm", 2)):
        path = "/meshcat/" + viz.scene_paths(arm)[body]
        quat = np.array(clips[path].tracks["quaternion"].values)  # (x, y, z, w)
        np.testing.assert_allclose(quat[:, :2], 0.0, atol=ANGLE_TOL,
                                   err_msg=f"{body} turns about a non-vertical axis")
        angle = 2.0 * np.arctan2(quat[:, 2], quat[:, 3])
        np.testing.assert_allclose(np.angle(np.exp(1j * (angle - q[:, j]))), 0.0,
                                   atol=ANGLE_TOL, err_msg=f"{body} angle != q{j + 1}(t)")


def test_nut_position_coordinate_uses_q1_as_travel(experiment):
    scenario = experiment.scenario.replace(coordinate="nut_position")
    q = np.array([[0.25, 0.1, 0.2]])
    np.testing.assert_allclose(viz.nut_coordinates(scenario, q, 2.0), [[0.5, 0.1, 0.2]],
                               rtol=0, atol=TRAVEL_TOL,
                               err_msg="nut_position: drawn travel != lift_scale * q1")


@needs_meshcat
def test_all_iterations_back_to_back_and_speed(experiment, arm):
    anim, segments = viz.build_animation(experiment, arm, iteration=None, fps=50, speed=0.5)
    assert [s.iteration for s in segments] == [1, 2]
    assert [s.first_frame for s in segments] == [0, segments[0].n_frames], \
        "iteration 2 does not start right after iteration 1"
    total = sum(s.n_frames for s in segments)
    for path, clip in _clips_by_path(anim).items():
        assert clip.fps == 25.0, f"{path}: clip rate {clip.fps}, expected fps*speed = 25"
        assert len(next(iter(clip.tracks.values())).frames) == total


@needs_meshcat
def test_diverged_trial_plays_up_to_its_last_finite_sample(experiment):
    tr = experiment.trials[0]
    q = tr.q.copy()
    q[12:] = np.nan
    bad = dataclasses.replace(experiment, trials=[dataclasses.replace(tr, q=q,
                                                                      status="diverged")])
    _, segments = viz.build_animation(bad, fps=50)
    # finite samples t = 0 .. 0.11 s -> frames 0, 0.02, .., 0.10
    assert segments[0].n_frames == 6 and segments[0].status == "diverged", segments


def _planar_tip(arm, scenario, q, lift_scale=1.0) -> np.ndarray:
    """Tool tip of a planar two-link arm on a nut: forward kinematics written out by hand."""
    q = np.atleast_2d(q)
    p = arm.parameters
    screw = scenario.screw()
    shoulder = arm.model.jointPlacements[2].translation[2]
    return np.column_stack([
        p.l1 * np.cos(q[:, 1]) + p.l2 * np.cos(q[:, 1] + q[:, 2]),
        p.l1 * np.sin(q[:, 1]) + p.l2 * np.sin(q[:, 1] + q[:, 2]),
        shoulder + lift_scale * q[:, 0] * screw.radius * screw.tan_lead])


def _at(times, t, x) -> np.ndarray:
    return np.column_stack([np.interp(times, t, x[:, j]) for j in range(x.shape[1])])


def test_desired_tool_path_shape_and_values(experiment, arm):
    path = viz.desired_tool_path(experiment, arm)
    tr = experiment.trials[0]
    n = int(math.floor(tr.t[-1] * viz.PATH_RATE + 1e-9)) + 1
    assert path.shape == (n, 3), f"tool path shape {path.shape}, expected ({n}, 3)"
    times = np.arange(n) / viz.PATH_RATE
    np.testing.assert_allclose(path, _planar_tip(arm, experiment.scenario,
                                                 _at(times, tr.t, tr.qd)),
                               rtol=0, atol=POSITION_TOL,
                               err_msg="desired tool path != planar FK of q_d(t)")


def test_actual_tool_path_and_tool_error_follow_the_trial(experiment, arm):
    tr = experiment.trials[1]
    n = int(math.floor(tr.t[-1] * viz.PATH_RATE + 1e-9)) + 1
    times = np.arange(n) / viz.PATH_RATE
    path = viz.actual_tool_path(experiment, 2, arm, lift_scale=200.0)
    np.testing.assert_allclose(path, _planar_tip(arm, experiment.scenario, _at(times, tr.t, tr.q),
                                                 200.0),
                               rtol=0, atol=POSITION_TOL,
                               err_msg="actual tool path != planar FK of q_2(t) (lift x200)")
    t_err, err = viz.tool_error(experiment, 2, arm)
    np.testing.assert_allclose(t_err, times, rtol=0, atol=1e-12, err_msg="tool_error instants")
    expected = np.linalg.norm(_planar_tip(arm, experiment.scenario, _at(times, tr.t, tr.q))
                              - _planar_tip(arm, experiment.scenario, _at(times, tr.t, tr.qd)),
                              axis=1)
    np.testing.assert_allclose(err, expected, rtol=0, atol=POSITION_TOL,
                               err_msg="tool_error != |p(q_2) - p(q_d)| at true scale")
    assert err.max() > 1e-4, f"test needs a visible error; max {err.max():.3g} m"


def test_actual_tool_path_of_a_diverged_trial_ends_at_its_last_finite_sample(experiment):
    tr = experiment.trials[0]
    q = tr.q.copy()
    q[12:] = np.nan
    bad = dataclasses.replace(experiment, trials=[dataclasses.replace(tr, q=q,
                                                                      status="diverged")])
    # finite samples t = 0 .. 0.11 s -> path samples at 0, 0.01, .., 0.11
    assert viz.actual_tool_path(bad, 1).shape == (12, 3)
    assert np.all(np.isfinite(viz.tool_error(bad, 1)[1]))


def _with_nut_travel(experiment, travel, coordinate="nut_position"):
    """The experiment with q1 = q1d = travel(t) [m] in the ``nut_position`` coordinate."""
    trials = []
    for tr in experiment.trials:
        q, qd = tr.q.copy(), tr.qd.copy()
        q[:, 0] = qd[:, 0] = travel(tr.t)
        trials.append(dataclasses.replace(tr, q=q, qd=qd))
    return dataclasses.replace(experiment, scenario=experiment.scenario.replace(
        coordinate=coordinate), trials=trials)


@pytest.mark.parametrize("travel, expected", [
    (lambda t: 0.0008 * np.sin(np.pi * t / 0.4), 200.0),  # 0 .. 0.8 mm, the paper's range
    (lambda t: 1.0 * t, 1.0),                             # 0.19 m: already visible
    (lambda t: 0.0 * t, 1.0),                             # the nut does not move
    (lambda t: 3e-6 * t, 2e5),                            # 0.16 m / 0.57 um = 2.8e5 -> 2e5
], ids=["0.8mm", "0.19m", "still", "0.57um"])
def test_auto_lift_scale_makes_the_travel_a_quarter_of_the_reach(experiment, arm, travel,
                                                                  expected):
    scaled = _with_nut_travel(experiment, travel)
    assert viz.auto_lift_scale(scaled, arm) == expected


def test_auto_lift_scale_of_the_paper_scenario_is_200():
    """The docstrings' 200: one 4 s trial of the paper's screw_angle scenario (coarse step)."""
    exp = run_experiment(Scenario.paper().replace(iterations=1, dt=1e-3, output_rate=100))
    assert exp.scenario.coordinate == "screw_angle"
    assert viz.auto_lift_scale(exp) == 200.0


@needs_meshcat
def test_bad_iteration_names_the_valid_range(experiment, tmp_path):
    for bad in (0, 3, -3, 1.5):
        with pytest.raises(InvalidParameterError, match=r"1\.\.2"):
            viz.build_animation(experiment, iteration=bad)
        with pytest.raises(InvalidParameterError, match=r"1\.\.2"):
            viz.actual_tool_path(experiment, bad)
    out = tmp_path / "x.html"
    with pytest.raises(InvalidParameterError, match=r"`iteration` = 7 .*1\.\.2"):
        viz.export_html(experiment, out, iteration=7)
    assert not list(tmp_path.iterdir()), "export_html left a file behind after bad input"


@needs_meshcat
@pytest.mark.parametrize("name, value", [("fps", 0.0), ("speed", -1.0), ("lift_scale", 0.0)],
                         ids=["fps", "speed", "lift_scale"])
def test_bad_rates_are_rejected(experiment, name, value):
    with pytest.raises(InvalidParameterError, match=f"`{name}`"):
        viz.build_animation(experiment, **{name: value})


@needs_meshcat
def test_export_rejects_a_directory_that_is_not_a_result(tmp_path):
    with pytest.raises(ResultFormatError, match="summary.json is missing"):
        viz.export_html(tmp_path, tmp_path / "x.html")
    with pytest.raises(ResultFormatError, match="not a directory"):
        viz.export_html(tmp_path / "nothing", tmp_path / "x.html")
    with pytest.raises(InvalidParameterError, match="`result`"):
        viz.export_html(42, tmp_path / "x.html")
    assert not (tmp_path / "x.html").exists()


@needs_meshcat
def test_export_rejects_a_missing_output_directory(experiment, tmp_path):
    with pytest.raises(InvalidParameterError, match="existing directory"):
        viz.export_html(experiment, tmp_path / "no" / "x.html")


# ----------------------------------------------------------------------------- export
def _texts(commands) -> list[str]:
    return sorted(c["object"]["textures"][0]["text"] for c in commands
                  if c["type"] == "set_object" and c["object"].get("textures"))


def _objects(commands) -> dict:
    """Scene path -> (three.js object type, material colour, points [(N, 3)] or None)."""
    out = {}
    for c in commands:
        if c["type"] != "set_object":
            continue
        obj = c["object"]
        points = None
        for geom in obj.get("geometries", []):
            position = geom.get("data", {}).get("attributes", {}).get("position")
            if position is not None:
                points = np.frombuffer(position["array"].data, dtype=np.float32).reshape(-1, 3)
        color = obj["materials"][0].get("color") if obj.get("materials") else None
        out[c["path"].removesuffix("/<object>")] = (obj["object"]["type"], color, points)
    return out


def _error_label(experiment, iteration, arm) -> str:
    error = viz.tool_error(experiment, iteration, arm)[1].max()
    return f"max tool-tip error {1e3 * error:.3g} mm"


@needs_meshcat
def test_export_html_from_a_result_directory(experiment, tmp_path, arm):
    result_dir = experiment.save(tmp_path / "result")
    out_dir = tmp_path / "html"
    out_dir.mkdir()
    out = viz.export_html(result_dir, out_dir / "arm.html", iteration=2, lift_scale=200)
    assert out == out_dir / "arm.html"
    assert os.listdir(out_dir) == ["arm.html"], f"temporary files left: {os.listdir(out_dir)}"
    html = out.read_text(encoding="utf-8")
    assert len(html) > 500_000, f"HTML of {len(html)} characters cannot hold meshcat's viewer"
    assert "new MeshCat.Viewer" in html and "<script src" not in html, \
        "the HTML is not self-contained"
    commands = viz.html_commands(html)
    anims = [c for c in commands if c["type"] == "set_animation"]
    assert len(anims) == 1, f"{len(anims)} animations in the HTML"
    tracks = {a["path"]: [t["name"] for t in a["clip"]["tracks"]] for a in anims[0]["animations"]}
    assert tracks == {"/meshcat/pinilc/nut": [".position"],
                      "/meshcat/pinilc/nut/rear_arm": [".quaternion"],
                      "/meshcat/pinilc/nut/rear_arm/forearm": [".quaternion"],
                      "/meshcat/pinilc/desired_tip": [".position"]}, tracks
    assert _texts(commands) == sorted(["iteration 2 of 2", _error_label(experiment, 2, arm),
                                       "nut travel shown x200",
                                       "green desired, purple actual"]), _texts(commands)
    drawn = {c["path"] for c in commands if c["type"] == "set_object"}
    paths = viz.scene_paths(Arm.paper())
    for body in MOVING_LINKS:
        assert any(p.startswith(f"/meshcat/{paths[body]}/") for p in drawn), \
            f"no geometry drawn for {body}"
    objects = _objects(commands)
    group = "/meshcat/pinilc/iterations/iteration_2"
    lines = {"desired": objects.get("/meshcat/" + viz.DESIRED_PATH),
             "actual": objects.get(f"{group}/actual_tool_path"),
             "error": objects.get(f"{group}/tracking_error")}
    assert {k: v and v[:2] for k, v in lines.items()} == {
        "desired": ("Line", viz.DESIRED_COLOR), "actual": ("Line", viz.ACTUAL_COLOR),
        "error": ("LineSegments", viz.ERROR_COLOR)}, "the three lines or their colours"
    assert len({viz.DESIRED_COLOR, viz.ACTUAL_COLOR, viz.ERROR_COLOR}) == 3
    assert not any("iteration_1" in p for p in drawn), "iteration 1 drawn for iteration=2"
    np.testing.assert_allclose(lines["actual"][2],
                               viz.actual_tool_path(experiment, 2, arm, 200.0), rtol=0,
                               atol=1e-6, err_msg="drawn actual path (float32) != "
                                                  "actual_tool_path")
    # error segments: actual tip -> desired tip at ERROR_MARKS instants, lift x200
    tr = experiment.trials[1]
    times = np.linspace(tr.t[0], tr.t[-1], viz.ERROR_MARKS)
    ends = lines["error"][2]
    assert ends.shape == (2 * viz.ERROR_MARKS, 3), ends.shape
    np.testing.assert_allclose(ends[0::2], _planar_tip(arm, experiment.scenario,
                                                       _at(times, tr.t, tr.q), 200.0),
                               rtol=0, atol=1e-6, err_msg="error segments start != actual tip")
    np.testing.assert_allclose(ends[1::2], _planar_tip(arm, experiment.scenario,
                                                       _at(times, tr.t, tr.qd), 200.0),
                               rtol=0, atol=1e-6, err_msg="error segments end != desired tip")
    # the ball on the desired tool tip, one key per frame (30 fps)
    ball = [a for a in anims[0]["animations"] if a["path"] == "/meshcat/pinilc/desired_tip"][0]
    keys = np.array([k["value"] for k in ball["clip"]["tracks"][0]["keys"]])
    frames = viz.frame_times(tr.t, 30.0)
    np.testing.assert_allclose(keys, _planar_tip(arm, experiment.scenario,
                                                 _at(frames, tr.t, tr.qd), 200.0),
                               rtol=0, atol=POSITION_TOL,
                               err_msg="the desired-tip ball is not at p(q_d(t)) (lift x200)")


@needs_meshcat
def test_export_html_chooses_the_lift_scale_and_shows_it(experiment, tmp_path, arm):
    out = viz.export_html(experiment, tmp_path / "arm.html", fps=10)
    expected = viz.auto_lift_scale(experiment, arm)
    assert expected > 1.0, "the fixture's nut travel should need a scale"
    texts = _texts(viz.html_commands(out.read_text(encoding="utf-8")))
    assert f"nut travel shown x{expected:g}" in texts, texts
    nut = [a for c in viz.html_commands(out.read_text(encoding="utf-8"))
           if c["type"] == "set_animation" for a in c["animations"]
           if a["path"] == "/meshcat/pinilc/nut"][0]
    drawn = np.array([k["value"] for k in nut["clip"]["tracks"][0]["keys"]])
    anim, _ = viz.build_animation(experiment, arm, fps=10, lift_scale=expected)
    scaled = np.array(_clips_by_path(anim)["/meshcat/pinilc/nut"].tracks["position"].values)
    np.testing.assert_allclose(drawn, scaled, rtol=0, atol=TRAVEL_TOL,
                               err_msg="the nut is not drawn at the automatic scale")


@needs_meshcat
def test_every_trial_is_drawn_and_labelled_in_the_export(experiment, tmp_path, arm):
    commands = viz.html_commands(viz.export_html(experiment, tmp_path / "a.html", fps=10)
                                 .read_text(encoding="utf-8"))
    objects = _objects(commands)
    for k in (1, 2):
        group = f"/meshcat/pinilc/iterations/iteration_{k}"
        assert objects[f"{group}/actual_tool_path"][:2] == ("Line", viz.ACTUAL_COLOR), k
        assert objects[f"{group}/tracking_error"][:2] == ("LineSegments", viz.ERROR_COLOR), k
    texts = _texts(commands)
    for k in (1, 2):
        assert f"iteration {k} of 2" in texts and _error_label(experiment, k, arm) in texts, \
            f"iteration {k}'s labels missing from {texts}"
    anims = [a for c in commands if c["type"] == "set_animation" for a in c["animations"]]
    visible = {a["path"]: a["clip"]["tracks"][0] for a in anims
               if a["clip"]["tracks"][0]["name"] == ".visible"}
    assert sorted(visible) == [f"/meshcat/pinilc/iterations/iteration_{k}" for k in (1, 2)]
    # three.js applies an animated property only when it changes between two updates, counted
    # from its value when the clip starts; a static "visible" sent after the animation (as the
    # exported file and a late browser order them) would stick. Hence: none on these groups.
    static = [c["path"] for c in commands
              if c["type"] == "set_property" and c["property"] == "visible"]
    assert not set(static) & set(visible), f"static visibility on animated groups: {static}"
    first = {p: [k["value"] for k in track["keys"]][0] for p, track in visible.items()}
    assert first == {"/meshcat/pinilc/iterations/iteration_1": True,
                     "/meshcat/pinilc/iterations/iteration_2": False}, first


@needs_meshcat
def test_export_overwrites_atomically(experiment, tmp_path):
    out = tmp_path / "arm.html"
    out.write_text("old")
    viz.export_html(experiment, out, fps=10)
    assert out.read_text(encoding="utf-8").lstrip().startswith("<!DOCTYPE html>")
    assert os.listdir(tmp_path) == ["arm.html"], f"temporary files left: {os.listdir(tmp_path)}"


# ----------------------------------------------------------------------------- server
#: Seconds within which the meshcat server must be gone after its parent died.
SERVER_EXIT_TIMEOUT = 5.0
needs_proc = pytest.mark.skipif(not (sys.platform.startswith("linux")
                                     and os.path.isdir("/proc/self/fd")),
                                reason="reads sockets and processes from /proc (Linux)")


def _listening(pid) -> set[tuple[str, int]]:
    """(address, port) of every TCP socket process ``pid`` listens on (/proc/net/tcp, tcp6)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        with contextlib.suppress(OSError):
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
            if link.startswith("socket:["):
                inodes.add(link[len("socket:["):-1])
    found = set()
    for table, family in (("tcp", socket.AF_INET), ("tcp6", socket.AF_INET6)):
        with contextlib.suppress(FileNotFoundError), open(f"/proc/{pid}/net/{table}") as f:
            next(f)
            for line in f:
                cols = line.split()
                local, state, inode = cols[1], cols[3], cols[9]
                if state != "0A" or inode not in inodes:  # 0A: LISTEN
                    continue
                address, port = local.split(":")
                raw = b"".join(bytes.fromhex(address[i:i + 8])[::-1]  # host-order 32-bit words
                               for i in range(0, len(address), 8))
                found.add((socket.inet_ntop(family, raw), int(port, 16)))
    return found


def _exited(pid) -> bool:
    """True once ``pid`` is gone or a zombie (dead, holding no socket, not yet reaped)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return True
    return state in ("Z", "X")


def _seconds_until_exit(pid, timeout=SERVER_EXIT_TIMEOUT):
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        if _exited(pid):
            return time.monotonic() - start
        time.sleep(0.02)
    return None


def _children(pid) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            with contextlib.suppress(OSError):
                with open(f"/proc/{entry}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(entry))
    return out


def _non_loopback_ipv4():
    """This machine's address on its default route, or None (no packet is sent)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # TEST-NET-1: only picks the route
        except OSError:
            return None
        ip = s.getsockname()[0]
    return None if ip.startswith("127.") or ip == "0.0.0.0" else ip


def _assert_loopback_only(server_pid, web_url):
    web_port = urllib.parse.urlsplit(web_url).port
    listening = _listening(server_pid)
    assert ("127.0.0.1", web_port) in listening, f"the page's port is not listened on: {listening}"
    assert {address for address, _ in listening} == {"127.0.0.1"}, \
        f"the meshcat server listens beyond 127.0.0.1: {sorted(listening)}"
    ip = _non_loopback_ipv4()
    for _, port in listening if ip is not None else ():
        with pytest.raises(OSError):
            socket.create_connection((ip, port), timeout=5).close()
    return listening


@needs_meshcat
@needs_proc
def test_viewer_server_listens_on_127_0_0_1_only(arm):
    with viz.Viewer(arm) as viewer:
        assert viewer.url.startswith("http://127.0.0.1:"), viewer.url
        listening = _assert_loopback_only(viewer.server.pid, viewer.url)
        # HTTP and WebSocket share the page's port; ZMQ is a Unix socket
        assert listening == {("127.0.0.1", urllib.parse.urlsplit(viewer.url).port)}, listening
        assert viewer.server.zmq_url.startswith("ipc://"), viewer.server.zmq_url
        with urllib.request.urlopen(viewer.url, timeout=10) as page:
            assert page.status == 200 and b"MeshCat" in page.read(), "the page is not served"


@needs_meshcat
@needs_proc
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, None],
                         ids=["SIGKILL", "SIGTERM", "normal-exit"])
def test_server_exits_when_the_viewer_process_dies(sig):
    # waits on stdin: a signal ends it, or closing stdin lets the script end normally
    code = ("import sys; from pinilc.output.viz import Viewer; v = Viewer(); "
            "print(v.server.pid, flush=True); sys.stdin.readline()")
    parent = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    server = None
    try:
        server = int(parent.stdout.readline())
        assert not _exited(server), "the server did not start"
        if sig is None:  # ends the script without closing the viewer: atexit stops the server
            parent.stdin.close()
            parent.wait(timeout=30)
            assert _exited(server), "a normal exit left the server running (atexit)"
            return
        parent.send_signal(sig)
        parent.wait(timeout=30)
        waited = _seconds_until_exit(server)
        assert waited is not None, \
            f"meshcat server {server} still runs {SERVER_EXIT_TIMEOUT} s after {sig.name}"
    finally:
        parent.kill()
        parent.wait()
        if server is not None and not _exited(server):
            os.kill(server, signal.SIGKILL)


def _viz_servers() -> list[int]:
    """Children of this process that run ``python -m pinilc.output.viz``."""
    out = []
    for pid in _children(os.getpid()):
        with contextlib.suppress(OSError), open(f"/proc/{pid}/cmdline", "rb") as f:
            if b"pinilc.output.viz" in f.read() and not _exited(pid):
                out.append(pid)
    return out


@needs_meshcat
@needs_proc
def test_server_that_does_not_report_in_time_is_stopped():
    before = _viz_servers()
    with pytest.raises(PinilcError, match=r"did not report its addresses within 0\.001 s"):
        viz.MeshcatServer(timeout=1e-3)
    assert _viz_servers() == before, "the silent server was left running"


@needs_meshcat
def test_serve_returns_false_once_the_server_exits(arm):
    with viz.Viewer(arm) as viewer:
        viewer.server.process.kill()
        assert viewer.serve(timeout=30) is False


@needs_meshcat
def test_viewer_display_animate_and_close(experiment, arm):
    viewer = viz.Viewer(arm)
    proc = viewer.server.process
    try:
        assert viewer.lift_scale == 1.0, "lift scale before any experiment"
        viewer.display([0.1, 0.2, 0.3])
        with pytest.raises(InvalidParameterError, match="`q`"):
            viewer.display([0.1, 0.2])
        anim = viewer.animate(experiment, fps=50)
        assert viewer.lift_scale == viz.auto_lift_scale(experiment, arm)
        assert len(viewer.segments) == 2
        clips = [p for p in _clips_by_path(anim) if "/iterations/" in p]
        assert len(clips) == 2, f"trial visibility clips: {clips}"
        texts = _texts(viz.html_commands(viewer.static_html()))
        assert [t for t in texts if t.startswith("iteration")] == ["iteration 1 of 2",
                                                                   "iteration 2 of 2"], texts
        assert viewer.serve(timeout=0.2) is True, "serve() returned before its timeout"
    finally:
        viewer.close()
    assert proc.poll() is not None, "close() left the meshcat server running"
    viewer.close()  # idempotent
    with pytest.raises(PinilcError, match="closed"):
        viewer.display([0.0, 0.0, 0.0])


@needs_meshcat
def test_fixed_lift_scale_and_paused_animation_show_the_first_trial(experiment, arm):
    with viz.Viewer(arm, lift_scale=3.0) as viewer:
        viewer.animate(experiment, fps=50, play=False)
        assert viewer.lift_scale == 3.0
        commands = viz.html_commands(viewer.static_html())
    static = {c["path"]: c["value"] for c in commands
              if c["type"] == "set_property" and c["property"] == "visible"
              and "/iterations/" in c["path"]}
    assert static == {"/meshcat/pinilc/iterations/iteration_1": True,
                      "/meshcat/pinilc/iterations/iteration_2": False}, static
    assert "nut travel shown x3" in _texts(commands)


def _read_until(stream, marker: str, timeout: float) -> str:
    """Lines of ``stream`` up to and including the first holding ``marker`` ("" on timeout)."""
    lines = []

    def read():
        for line in stream:
            lines.append(line)
            if marker in line:
                return

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(timeout)
    text = "".join(lines)
    return text if marker in text else ""


@needs_meshcat
@needs_proc
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_cli_view_serves_until_signalled_and_leaves_no_server(experiment, tmp_path, sig):
    result = experiment.save(tmp_path / "result")
    cli = subprocess.Popen([sys.executable, "-m", "pinilc.cli", "view", str(result), "--fps", "10"],
                           stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    servers = []
    try:
        out = _read_until(cli.stdout, "serving until interrupted", timeout=120)
        assert out, f"`pinilc view` printed no URL; stderr:\n{cli.stderr.read()[-2000:]}"
        scale = viz.auto_lift_scale(experiment)
        assert f"nut travel drawn x{scale:g} (automatic" in out, out
        url = out.split("meshcat viewer at ", 1)[1].split()[0]
        time.sleep(1.0)
        assert cli.poll() is None, "`pinilc view` returned although stdin is not a terminal " \
                                   "and nobody interrupted it"
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
        assert "?token=" in url, f"the printed URL has no token: {url}"
        assert _http_status(_without_token(url))[0] == 403, "the page without the token"
        servers = _children(cli.pid)
        assert len(servers) == 1, f"children of `pinilc view`: {servers}"
        _assert_loopback_only(servers[0], url)
        cli.send_signal(sig)
        rc = cli.wait(timeout=30)
        assert rc == (143 if sig == signal.SIGTERM else -signal.SIGKILL), f"exit code {rc}"
        if sig == signal.SIGTERM:
            err = cli.stderr.read()
            assert "pinilc view: terminated" in err and "Traceback" not in err, err[-2000:]
        waited = _seconds_until_exit(servers[0])
        assert waited is not None, \
            f"meshcat server still runs {SERVER_EXIT_TIMEOUT} s after {sig.name} of pinilc view"
    finally:
        cli.kill()
        cli.wait()
        for pid in servers:
            if not _exited(pid):
                os.kill(pid, signal.SIGKILL)


def test_view_html_refuses_to_overwrite_an_existing_file(experiment, tmp_path, capsys):
    from pinilc.cli import main

    run = tmp_path / "run"
    experiment.save(run)
    target = tmp_path / "arm.html"
    target.write_text("someone's page")
    assert main(["view", str(run), "--html", str(target)]) == 2
    assert target.read_text() == "someone's page"
    assert "--overwrite" in capsys.readouterr().err
    assert main(["view", str(run), "--html", str(target), "--overwrite"]) == 0
    assert target.read_text() != "someone's page"


# --------------------------------------------------------------------------- who can connect
NOBODY = 65534


def _as_nobody(action) -> int:
    """Run ``action()`` in a forked child with uid/gid ``nobody``; its exit code (0: the
    action returned True)."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        code = 2
        try:
            os.setgid(NOBODY)
            os.setuid(NOBODY)
            code = 0 if action() else 1
        finally:
            os._exit(code)
    return os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])


@needs_meshcat
@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to become another user")
def test_another_user_cannot_reach_the_zmq_channel(arm):
    import socket as sk

    with viz.Viewer(arm) as viewer:
        path = viewer.server.zmq_url[len("ipc://"):]
        assert stat.S_IMODE(os.stat(os.path.dirname(path)).st_mode) == 0o700

        def connect() -> bool:
            s = sk.socket(sk.AF_UNIX, sk.SOCK_STREAM)
            try:
                s.connect(path)
            except PermissionError:
                return True  # refused: the directory is not theirs
            return False

        assert _as_nobody(connect) == 0, "uid nobody reached the ZMQ socket"
        # the owner still draws through it
        viewer.vis["check"].set_object(viz.server._meshcat().geometry.Box([0.1, 0.1, 0.1]))
    assert not os.path.exists(os.path.dirname(path)), "the socket directory is left"


@needs_meshcat
@pytest.mark.parametrize("host, status", [("127.0.0.1", 200), ("localhost", 200),
                                          ("evil.example", 403), ("127.0.0.1.evil.example", 403)])
def test_only_loopback_host_headers_are_answered(arm, host, status):
    import http.client

    with viz.Viewer(arm) as viewer:
        port = urllib.parse.urlsplit(viewer.url).port
        query = "?" + urllib.parse.urlsplit(viewer.url).query  # the token
        for path, headers, ok in (
                ("/static/" + query, {}, 200),
                ("/" + query, {"Upgrade": "websocket", "Connection": "Upgrade",
                       "Sec-WebSocket-Version": "13", "Sec-WebSocket-Key": "dGhlIHNhbXBsZQ==",
                       "Origin": f"http://{host}:{port}"}, 101)):
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            conn.request("GET", path, headers={"Host": f"{host}:{port}", **headers})
            got = conn.getresponse().status
            conn.close()
            assert got == (ok if status == 200 else 403), (path, host, got)


def _without_token(url: str) -> str:
    parts = urllib.parse.urlsplit(url)
    return urllib.parse.urlunsplit(parts._replace(query=""))


def _http_status(url: str, headers=None) -> tuple[int, dict]:
    """(status, headers) of a GET of ``url`` (no redirect followed)."""
    import http.client

    parts = urllib.parse.urlsplit(url)
    conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=10)
    try:
        path = parts.path + (f"?{parts.query}" if parts.query else "")
        conn.request("GET", path, headers=headers or {})
        response = conn.getresponse()
        response.read()
        return response.status, dict(response.getheaders())
    finally:
        conn.close()


def _websocket(url: str, headers=None, timeout: float = 10.0):
    """(handshake status, the first message the server sends or None) of a WebSocket client
    of ``url`` (ws://...)."""
    import asyncio

    from tornado.httpclient import HTTPClientError, HTTPRequest
    from tornado.websocket import websocket_connect

    async def talk():
        try:
            conn = await asyncio.wait_for(
                websocket_connect(HTTPRequest(url, headers=headers or {})), timeout)
        except HTTPClientError as e:
            return e.code, None
        try:
            return 101, await asyncio.wait_for(conn.read_message(), timeout)
        finally:
            conn.close()

    return asyncio.run(talk())


@needs_meshcat
def test_viewer_page_and_websocket_answer_only_with_the_token(arm):
    """The viewer's URL carries a per-run token: without it (or with another) the page, its
    script and the WebSocket answer 403; with it the page is served and sets a cookie that
    the page's own requests then carry; the WebSocket with it receives the scene."""
    with viz.Viewer(arm) as viewer:
        url = viewer.url
        query = urllib.parse.parse_qs(urllib.parse.urlsplit(url).query)
        (token,) = query["token"]
        assert len(token) >= 40, f"a short token: {token!r}"
        port = urllib.parse.urlsplit(url).port
        bare = _without_token(url)
        assert _http_status(bare)[0] == 403, "the page without the token"
        assert _http_status(bare + "?token=" + token[:-1] + "x")[0] == 403, "a wrong token"
        assert _http_status(bare + "main.min.js")[0] == 403, "the script without the token"
        status, headers = _http_status(url)
        assert status == 200, f"the page with its token: {status}"
        cookie = headers.get("Set-Cookie", "").split(";", 1)[0]
        assert cookie.endswith("=" + token) and "HttpOnly" in headers["Set-Cookie"], headers
        assert _http_status(bare, {"Cookie": cookie})[0] == 200, "the page with the cookie"
        assert _http_status(bare + "main.min.js", {"Cookie": cookie})[0] == 200
        with urllib.request.urlopen(url, timeout=10) as page:
            text = page.read().decode("utf-8")
        assert f"main.min.js?token={token}" in text and f'"/?token={token}"' in text, \
            "the page does not pass the token on to its script and its WebSocket"
        ws = f"ws://127.0.0.1:{port}/"
        assert _websocket(ws) == (403, None), "a WebSocket without the token was accepted"
        assert _websocket(ws + "?token=" + token[::-1])[0] == 403
        status, message = _websocket(ws + "?token=" + token)
        assert status == 101 and isinstance(message, bytes) and message, (status, message)
        status, message = _websocket(ws, {"Cookie": cookie})
        assert status == 101 and message, "the WebSocket with the page's cookie"
        server = viewer.server.pid
        for what in ("cmdline", "environ"):
            with open(f"/proc/{server}/{what}", "rb") as f:
                assert token.encode() not in f.read(), f"the token is in the server's {what}"


@needs_meshcat
@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to become another user")
def test_another_user_cannot_read_the_viewer(arm):
    """As ``nobody``, knowing the port but not the token: the page is refused and a WebSocket
    client gets no scene."""
    import http.client

    with viz.Viewer(arm) as viewer:
        port = urllib.parse.urlsplit(viewer.url).port

        def read_page() -> bool:  # True: refused
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            conn.request("GET", "/static/")
            return conn.getresponse().status == 403

        def read_scene() -> bool:
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            conn.request("GET", "/", headers={
                "Upgrade": "websocket", "Connection": "Upgrade", "Sec-WebSocket-Version": "13",
                "Sec-WebSocket-Key": "dGhlIHNhbXBsZQ=="})
            return conn.getresponse().status == 403

        assert _as_nobody(read_page) == 0, "uid nobody read the viewer page"
        assert _as_nobody(read_scene) == 0, "uid nobody opened the viewer's WebSocket"
        assert _http_status(viewer.url)[0] == 200, "the owner's URL is still answered"
