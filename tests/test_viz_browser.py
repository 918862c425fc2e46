"""The exported HTML in a real browser: headless Chromium draws the arm (pinilc.output.viz).

Runs Debian's ``chromium`` (or ``$PINILC_CHROMIUM``). Without it the tests skip, except when
``CI=true``: then a missing browser is a failure. WebGL comes from SwiftShader (software
rendering, no GPU): ``--use-angle=swiftshader --enable-unsafe-swiftshader``. With Chromium 156
the page also renders without these two flags, while ``--use-gl=swiftshader`` gives a blank
page.
"""

from __future__ import annotations

import html as html_lib
import importlib.util
import json
import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

pytestmark = pytest.mark.browser

try:
    _HAVE_MESHCAT = importlib.util.find_spec("meshcat") is not None
except ImportError:
    _HAVE_MESHCAT = False
if not _HAVE_MESHCAT:
    if os.environ.get("CI") == "true":  # in CI the browser test must run
        raise ImportError("CI=true but meshcat (the viz extra) is not installed")
    pytest.skip("meshcat (the viz extra) is not installed", allow_module_level=True)

from pinilc.model.arm import Arm  # noqa: E402
from pinilc.output import viz  # noqa: E402
from pinilc.sim.scenario import Scenario  # noqa: E402
from pinilc.sim.simulate import run_experiment  # noqa: E402

WIDTH, HEIGHT = 800, 600
FOV_DEG = 75.0  # meshcat's default perspective camera
FPS = 30
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    f"--window-size={WIDTH},{HEIGHT}",
    "--enable-logging=stderr", "--v=0",  # page console messages (uncaught errors) on stderr
)
PIXEL_TOL = 12          # half-width [px] of the window around a projected link point
MIN_LINK_PIXELS = 20    # pixels of the link's own colour required in that window
COLOR_TOL = 0.12        # difference from the background colour that counts as drawn [0..1]
CAMERA_TOL = 1e-3       # exported camera position vs camera_view [m]

#: Appended to a copy of the export: reports what three.js loaded into the animation mixer.
PROBE = """<script>
const pinilcProbe = setInterval(() => {
  const acts = viewer.animator.actions;
  if (acts.length === 0) return;
  clearInterval(pinilcProbe);
  const out = acts.map(a => ({target: a.getRoot().name,
                              tracks: a.getClip().tracks.map(t => [t.name, t.times.length])}));
  const pre = document.createElement("pre");
  pre.id = "pinilc-probe";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
}, 50);
</script>
</body>"""

#: Appended to a copy of the export: records, at every animation update while the clip plays,
#: the clip time and which trial groups are visible; reports them and the groups' lines once
#: the clip is over.
RECORDER = """<script>
const pinilcSamples = [];
const pinilcUpdate = viewer.animator.update.bind(viewer.animator);
viewer.animator.update = function () {
  const playing = this.playing;  // the update that ends the clip stops playing
  pinilcUpdate();
  if (!playing || this.actions.length === 0) return;
  const groups = viewer.scene_tree.find(["meshcat", "pinilc", "iterations"]).children;
  const vis = {};
  for (const k of Object.keys(groups)) vis[k] = groups[k].object.visible;
  pinilcSamples.push([this.time, vis]);
};
const pinilcDone = setInterval(() => {
  const a = viewer.animator;
  if (a.actions.length === 0 || a.playing) return;
  clearInterval(pinilcDone);
  const groups = viewer.scene_tree.find(["meshcat", "pinilc", "iterations"]).children;
  const lines = {};
  for (const k of Object.keys(groups)) {
    for (const name of ["actual_tool_path", "tracking_error"]) {
      const obj = groups[k].children[name].children["<object>"].object;
      lines[k + "/" + name] = [obj.type, obj.material.color.getHex(),
                               obj.geometry.attributes.position.count];
    }
  }
  const pre = document.createElement("pre");
  pre.id = "pinilc-probe";
  pre.textContent = JSON.stringify({samples: pinilcSamples, lines: lines});
  document.body.appendChild(pre);
}, 50);
</script>
</body>"""


def _chromium() -> str:
    for candidate in (os.environ.get("PINILC_CHROMIUM"), "chromium", "chromium-browser"):
        if candidate and shutil.which(candidate):
            return shutil.which(candidate)
    if os.environ.get("CI") == "true":
        pytest.fail("CI=true but no Chromium found (install Debian's `chromium` package or set "
                    "PINILC_CHROMIUM)")
    pytest.skip("headless Chromium is not installed")


def _run_chromium(page, profile, *action, budget_ms=6000) -> subprocess.CompletedProcess:
    """Render ``page`` for ``budget_ms`` of Chromium's virtual time, then do ``action``."""
    cmd = [_chromium(), *CHROMIUM_FLAGS, f"--virtual-time-budget={budget_ms}",
           f"--user-data-dir={profile}", *action, page.as_uri()]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, f"chromium failed ({out.returncode}):\n{out.stderr[-3000:]}"
    errors = [line for line in out.stderr.splitlines() if "Uncaught" in line]
    assert not errors, "the page raised JavaScript errors:\n" + "\n".join(errors)
    return out


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """(experiment, HTML file): two short trials played back to back at 30 fps."""
    _chromium()
    experiment = run_experiment(Scenario.paper().replace(iterations=2, duration=0.2, dt=1e-3,
                                                         output_rate=100))
    path = viz.export_html(experiment, tmp_path_factory.mktemp("html") / "arm.html", fps=FPS)
    return experiment, path


def _project(points, target, eye) -> np.ndarray:
    """World points -> pixel (column, row) for meshcat's camera (z up, looking at target)."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = np.atleast_2d(points) - eye
    depth = rel @ forward
    f = 1.0 / math.tan(math.radians(FOV_DEG) / 2)
    x = f * (rel @ right) / depth / (WIDTH / HEIGHT)
    y = f * (rel @ up) / depth
    return np.column_stack([(x + 1) / 2 * WIDTH, (1 - y) / 2 * HEIGHT])


def _camera_from_commands(commands):
    """Orbit target and eye [m] as the exported commands set them."""
    target = eye_local = None
    for c in commands:
        if c["type"] == "set_transform" and c["path"] == "/Cameras/default":
            target = np.array(c["matrix"][12:15])  # column-major 4x4: translation
        if (c["type"] == "set_property" and c["path"] == "/Cameras/default/rotated/<object>"
                and c["property"] == "position"):
            eye_local = np.array(c["value"])
    assert target is not None and eye_local is not None, "the HTML does not set the camera"
    # the camera's parent frame is y-up: (x, y, z)_local -> (x, -z, y)_world
    return target, target + np.array([eye_local[0], -eye_local[2], eye_local[1]])


def _final_link_points(experiment, arm):
    """World positions of the middles of rear arm and forearm at the clip's last frame."""
    tr = experiment.trials[-1]
    t_last = viz.frame_times(tr.t, FPS)[-1]
    q = viz.nut_coordinates(experiment.scenario,  # drawn at the export's automatic lift scale
                            [[np.interp(t_last, tr.t, tr.q[:, j]) for j in range(3)]],
                            viz.auto_lift_scale(experiment, arm))[0]
    data = arm.model.createData()
    pin.forwardKinematics(arm.model, data, q)
    p = arm.parameters
    rear = data.oMi[2].act(np.array([p.l1 / 2, 0.0, 0.0]))
    fore = data.oMi[3].act(np.array([p.l2 / 2, 0.0, 0.0]))
    return rear, fore


#: renders of a probed page before giving up: headless Chromium's virtual-time scheduler now
#: and then ends a render before a long playback finished (seen 1 run in 3 in the full suite,
#: never alone); what the probe then reports is checked in full
PROBE_ATTEMPTS = 3


def _probe(page, profile, budget_ms=6000):
    """The JSON a probe script put into ``<pre id="pinilc-probe">`` of the rendered page."""
    for attempt in range(PROBE_ATTEMPTS):
        out = _run_chromium(page, Path(f"{profile}-{attempt}"), "--dump-dom",
                            budget_ms=budget_ms)
        found = re.search(r'<pre id="pinilc-probe">(.*?)</pre>', out.stdout, re.S)
        if found:
            return json.loads(html_lib.unescape(found.group(1)))
    raise AssertionError(f"the probe reported nothing in {PROBE_ATTEMPTS} renders: the page "
                         "never loaded (or finished) its animation")


def test_screenshot_shows_the_arm_where_the_camera_sees_it(exported, tmp_path):
    import matplotlib.image

    experiment, page = exported
    png = tmp_path / "shot.png"
    _run_chromium(page, tmp_path / "profile", f"--screenshot={png}")
    img = matplotlib.image.imread(png)[..., :3]
    assert img.shape == (HEIGHT, WIDTH, 3), f"screenshot of shape {img.shape}"

    corner = img[HEIGHT - 5, 5]
    np.testing.assert_allclose(corner, viz.BACKGROUND[1], atol=COLOR_TOL,
                               err_msg="the bottom corner is not the scene's background: the "
                                       "viewer did not render")
    drawn = np.abs(img - corner).max(axis=2) > COLOR_TOL
    assert drawn.mean() > 0.01, f"only {drawn.mean():.2%} of the pixels differ from the background"

    arm = Arm.paper()
    target, eye = _camera_from_commands(viz.html_commands(page.read_text(encoding="utf-8")))
    x = viz.nut_coordinates(experiment.scenario, experiment.trials[0].qd,
                            viz.auto_lift_scale(experiment, arm))[:, 0]  # drawn lift range
    view = viz.camera_view(arm, min(x.min(), 0.0), max(x.max(), 0.0))
    np.testing.assert_allclose(eye - target, view[1] - view[0], atol=CAMERA_TOL,
                               err_msg="the exported camera is not camera_view's")
    # the clip's last frame (the scene's static state is the same, so this holds even if the
    # browser rendered before or without playing)
    rear, fore = _final_link_points(experiment, arm)
    r, b = img[..., 0], img[..., 2]
    colours = {"rear arm (blue)": (b - r > 0.25) & (b > 0.4),
               "forearm (orange)": (r - b > 0.35) & (r > 0.6)}
    for (name, mask), point in zip(colours.items(), (rear, fore), strict=True):
        col, row = np.round(_project(point, target, eye)[0]).astype(int)
        assert 0 <= col < WIDTH and 0 <= row < HEIGHT, f"{name} projects off screen"
        window = mask[max(row - PIXEL_TOL, 0):row + PIXEL_TOL + 1,
                      max(col - PIXEL_TOL, 0):col + PIXEL_TOL + 1]
        assert window.sum() >= MIN_LINK_PIXELS, \
            f"{name}: {window.sum()} pixels of its colour within {PIXEL_TOL} px of ({col}, {row})"


def test_browser_loads_one_track_per_moving_link(exported, tmp_path):
    experiment, page = exported
    n_frames = sum(len(viz.frame_times(tr.t, FPS)) for tr in experiment.trials)
    # prismatic lift -> the nut node's position; revolute shoulder and elbow -> rotations;
    # the ball on the desired tool tip -> its position
    tracks = {"nut": ".position", "rear_arm": ".quaternion", "forearm": ".quaternion",
              "desired_tip": ".position"}

    # in the file
    commands = viz.html_commands(page.read_text(encoding="utf-8"))
    anims = [c for c in commands if c["type"] == "set_animation"]
    assert len(anims) == 1, f"{len(anims)} set_animation commands in the HTML"
    in_file = {a["path"].rsplit("/", 1)[1]: [(t["name"], len(t["keys"]))
                                              for t in a["clip"]["tracks"]]
               for a in anims[0]["animations"]}
    for body, track in tracks.items():
        assert in_file.get(body) == [(track, n_frames)], f"{body} in the file: {in_file.get(body)}"

    # in the browser's animation mixer
    probe_page = tmp_path / "probe.html"
    text = page.read_text(encoding="utf-8")
    assert text.count("</body>") == 1
    probe_page.write_text(text.replace("</body>", PROBE), encoding="utf-8")
    loaded = {a["target"]: a["tracks"] for a in _probe(probe_page, tmp_path / "profile")}
    for body, track in tracks.items():
        assert loaded.get(body) == [[track, n_frames]], \
            f"{body} in the browser: {loaded.get(body)} (expected one {track} track)"
    groups = sorted(k for k in loaded if k.startswith("iteration_"))
    assert groups == ["iteration_1", "iteration_2"], f"trial group visibility clips {groups}"
    assert len(loaded) == len(tracks) + len(groups), f"unexpected clips: {sorted(loaded)}"


def test_each_trial_is_visible_while_it_plays_with_its_lines(exported, tmp_path):
    """While iteration k plays, its group (label, actual path, error marks) is the visible one.

    Recorded during the browser's own playback: iteration 1's label used never to appear.
    """
    experiment, _ = exported
    # played 10x slower than real time (3.7 s): headless Chromium updates the animation at
    # irregular, often 0.1 s to 1 s apart, instants of its virtual time
    speed = 0.1
    page = viz.export_html(experiment, tmp_path / "slow.html", fps=FPS, speed=speed)
    segments = viz.build_animation(experiment, fps=FPS)[1]
    clip_fps = FPS * speed
    spans = {f"iteration_{s.iteration}": (s.first_frame / clip_fps,
                                          (s.first_frame + s.n_frames) / clip_fps)
             for s in segments}  # in clip time [s]
    text = page.read_text(encoding="utf-8")
    recorder = tmp_path / "recorder.html"
    recorder.write_text(text.replace("</body>", RECORDER), encoding="utf-8")
    report = _probe(recorder, tmp_path / "profile", budget_ms=120_000)
    samples = report["samples"]
    assert samples, "no animation update was recorded while the clip played"
    for name, (start, end) in spans.items():
        # a margin of half a frame: the discrete boolean track switches at the frame's instant
        inside = [vis for t, vis in samples if start + 0.5 / clip_fps < t < end - 0.5 / clip_fps]
        assert inside, f"no update recorded while {name} played ({start:.3f}..{end:.3f} s): " \
                       f"times {[round(t, 3) for t, _ in samples]}"
        expected = {other: other == name for other in spans}
        wrong = [vis for vis in inside if vis != expected]
        assert not wrong, f"while {name} played the visible groups were {wrong[0]}"
    lines = report["lines"]
    for k in (1, 2):
        n_points = len(viz.actual_tool_path(experiment, k))
        assert lines[f"iteration_{k}/actual_tool_path"] == ["Line", viz.ACTUAL_COLOR, n_points], \
            lines
        assert lines[f"iteration_{k}/tracking_error"] == ["LineSegments", viz.ERROR_COLOR,
                                                          2 * viz.ERROR_MARKS], lines


# ----------------------------------------------------------------------------- a URDF robot
#: Appended to a copy of a robot's export: once the animation is loaded (the last command)
#: and every expected mesh is parsed (``EXPECTED``, the names; three.js parses the Collada
#: files asynchronously, so under load the animation can arrive first), or after 15 s of the
#: page's time, reports every mesh under pinilc's root with its vertex count.
MESH_PROBE = """<script>
const pinilcExpected = EXPECTED;
const pinilcStart = Date.now();
const pinilcMeshes = setInterval(() => {
  if (viewer.animator.actions.length === 0) return;
  const out = [];
  viewer.scene_tree.find(["meshcat", "pinilc"]).object.traverse(o => {
    if (o.isMesh && o.geometry.attributes.position)
      out.push([o.parent.name, o.geometry.attributes.position.count]);
  });
  const names = new Set(out.map(m => m[0]));
  if (!pinilcExpected.every(n => names.has(n)) && Date.now() - pinilcStart < 15000) return;
  clearInterval(pinilcMeshes);
  const pre = document.createElement("pre");
  pre.id = "pinilc-probe";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
}, 50);
</script>
</body>"""
#: Vertices a UR5 visual mesh has at least (its Collada files hold 1e3 .. 1e5 vertices each).
MIN_MESH_VERTICES = 500


@pytest.fixture(scope="module")
def ur5_exported(tmp_path_factory):
    """(experiment, HTML file): one 0.2 s UR5 trial, exported with its meshes."""
    from pinilc.model.robots import available_robots

    _chromium()
    if available_robots()["ur5"] is None:
        pytest.skip("example-robot-data (the robots extra) is not installed")
    experiment = run_experiment(Scenario.paper().replace(robot="ur5", iterations=1,
                                                         duration=0.2, dt=1e-3))
    path = viz.export_html(experiment, tmp_path_factory.mktemp("ur5") / "ur5.html", fps=FPS)
    return experiment, path


def test_ur5_meshes_load_and_are_drawn_where_pinocchio_puts_the_joints(ur5_exported, tmp_path):
    import matplotlib.image

    experiment, page = ur5_exported
    robot = viz.experiment_robot(experiment)
    geometry = robot.visual_model()
    # three.js parsed every Collada file into a mesh
    probe_page = tmp_path / "probe.html"
    expected = json.dumps([obj.name for obj in geometry.geometryObjects])
    probe_page.write_text(page.read_text(encoding="utf-8").replace(
        "</body>", MESH_PROBE.replace("EXPECTED", expected)), encoding="utf-8")
    loaded = dict(_probe(probe_page, tmp_path / "profile-probe", budget_ms=20_000))
    for obj in geometry.geometryObjects:
        assert loaded.get(obj.name, 0) >= MIN_MESH_VERTICES, \
            f"{obj.name}: {loaded.get(obj.name)} vertices loaded in the browser ({loaded})"
    # and the screenshot shows the arm at the clip's last frame around its joint origins
    png = tmp_path / "shot.png"
    _run_chromium(page, tmp_path / "profile", f"--screenshot={png}", budget_ms=20_000)
    img = matplotlib.image.imread(png)[..., :3]
    corner = img[HEIGHT - 5, 5]
    np.testing.assert_allclose(corner, viz.BACKGROUND[1], atol=COLOR_TOL,
                               err_msg="the bottom corner is not the background: no render")
    commands = viz.html_commands(page.read_text(encoding="utf-8"))
    target, eye = _camera_from_commands(commands)
    shift = [np.array(c["matrix"][12:15]) for c in commands
             if c["type"] == "set_transform" and c["path"] == "/meshcat/pinilc"][-1]
    tr = experiment.trials[-1]
    t_last = viz.frame_times(tr.t, FPS)[-1]
    q = [np.interp(t_last, tr.t, tr.q[:, j]) for j in range(robot.n)]
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.configuration(np.array(q)))
    drawn = np.abs(img - corner).max(axis=2) > COLOR_TOL
    for j in range(2, robot.model.njoints):  # upper arm .. wrist 3 (the base hides behind)
        point = data.oMi[j].translation + shift
        col, row = np.round(_project(point, target, eye)[0]).astype(int)
        assert 0 <= col < WIDTH and 0 <= row < HEIGHT, f"joint {j} projects off screen"
        window = drawn[max(row - PIXEL_TOL, 0):row + PIXEL_TOL + 1,
                       max(col - PIXEL_TOL, 0):col + PIXEL_TOL + 1]
        assert window.sum() >= MIN_LINK_PIXELS, \
            f"{robot.model.names[j]}: {window.sum()} drawn pixels within {PIXEL_TOL} px " \
            f"of ({col}, {row})"


# ----------------------------------------------------------------------------- the live viewer
def _server_log(viewer) -> str:
    """What the viewer's meshcat server printed on stderr so far (it notes each WebSocket)."""
    log = viewer.server._stderr
    log.flush()
    log.seek(0)
    return log.read().decode("utf-8", "replace")


def test_live_viewer_renders_from_the_url_with_its_token(tmp_path):
    """The live viewer in Chromium: the URL with its token draws the arm (the page, its script
    and its WebSocket are let in); the same URL without the token draws nothing and opens no
    WebSocket."""
    import matplotlib.image

    _chromium()
    experiment = run_experiment(Scenario.paper().replace(iterations=1, duration=0.2, dt=1e-3,
                                                         output_rate=100))
    with viz.Viewer(Arm.paper()) as viewer:
        viewer.animate(experiment, fps=FPS, play=False)
        assert "?token=" in viewer.url, viewer.url
        shots = {}
        for name, url in (("without", viewer.url.split("?", 1)[0]), ("with", viewer.url)):
            png = tmp_path / f"{name}.png"
            cmd = [_chromium(), *CHROMIUM_FLAGS, "--virtual-time-budget=8000",
                   f"--user-data-dir={tmp_path / ('profile-' + name)}", f"--screenshot={png}",
                   url]
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
            assert out.returncode == 0, f"chromium failed:\n{out.stderr[-3000:]}"
            shots[name] = matplotlib.image.imread(png)[..., :3]
            if name == "without":
                assert "opened:" not in _server_log(viewer), "a WebSocket without the token"
        assert "opened:" in _server_log(viewer), "the page with the token opened no WebSocket"
    with_token, without = shots["with"], shots["without"]
    corner = with_token[HEIGHT - 5, 5]
    np.testing.assert_allclose(corner, viz.BACKGROUND[1], atol=COLOR_TOL,
                               err_msg="the live page with its token did not render the scene")
    drawn = np.abs(with_token - corner).max(axis=2) > COLOR_TOL
    assert drawn.mean() > 0.01, f"only {drawn.mean():.2%} of the pixels show the scene"
    assert not np.allclose(without[HEIGHT - 5, 5], viz.BACKGROUND[1], atol=COLOR_TOL), \
        "the page without the token rendered the scene"
