"""The meshcat viewer on URDF robots with their own meshes (pinilc.output.viz).

Needs meshcat (the ``viz`` extra) and example-robot-data (the ``robots`` extra).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import pathlib

import numpy as np
import pinocchio as pin
import pytest

from pinilc.errors import (
    InvalidParameterError,
    ModelError,
    OptionalDependencyError,
    PinilcError,
)
from pinilc.model import robots
from pinilc.model.arm import Arm
from pinilc.model.robots import load_robot
from pinilc.sim.scenario import Scenario
from pinilc.sim.simulate import build_plant, run_experiment

try:
    _HAVE_MESHCAT = importlib.util.find_spec("meshcat") is not None
except ImportError:
    _HAVE_MESHCAT = False
pytestmark = [
    pytest.mark.skipif(not _HAVE_MESHCAT, reason="meshcat (the viz extra) is not installed"),
    pytest.mark.skipif(robots.available_robots()["ur5"] is None,
                       reason="example-robot-data (the robots extra) is not installed"),
]

from pinilc.output import viz  # noqa: E402

POSITION_TOL = 1e-9   # tool tips and geometry placements vs Pinocchio's kinematics [m]
ROTATION_TOL = 1e-9   # rotation matrices recovered from quaternion tracks [-]
FLOAT32_TOL = 1e-6    # points drawn as float32 lines [m]
FPS = 10


@pytest.fixture(scope="module")
def ur5_experiment():
    """Two 1 s trials of the UR5 (the paper's scenario transplanted; dt 1 ms)."""
    return run_experiment(Scenario.paper().replace(robot="ur5", iterations=2, duration=1.0,
                                                   dt=1e-3))


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


@pytest.fixture(scope="module")
def ur5_html(ur5_experiment, tmp_path_factory):
    """The UR5 experiment exported to static HTML, and its decoded commands."""
    path = viz.export_html(ur5_experiment, tmp_path_factory.mktemp("ur5") / "ur5.html", fps=FPS)
    return path, viz.html_commands(path.read_text(encoding="utf-8"))


def _at(times, t, x) -> np.ndarray:
    return np.column_stack([np.interp(times, t, x[:, j]) for j in range(x.shape[1])])


def _tips(scenario, Q, frame: str) -> np.ndarray:
    """Tool tips by Pinocchio: the plant's configuration of Q, framesForwardKinematics."""
    plant = build_plant(scenario, nominal=True)
    model = plant.arm.model
    data = model.createData()
    fid = model.getFrameId(frame)
    out = []
    for q in Q:
        pin.framesForwardKinematics(model, data, plant.configuration(q))
        out.append(data.oMf[fid].translation.copy())
    return np.array(out)


def _static_transforms(commands) -> dict:
    """Scene path -> its last set_transform as a 4x4 matrix."""
    return {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in commands
            if c["type"] == "set_transform"}


def _animation(commands) -> dict:
    anims = [c for c in commands if c["type"] == "set_animation"]
    assert len(anims) == 1, f"{len(anims)} set_animation commands"
    return {a["path"]: a["clip"]["tracks"] for a in anims[0]["animations"]}


# ----------------------------------------------------------------------------- robot and frames
def test_experiment_robot_is_the_one_the_experiment_ran_on(ur5_experiment, ur5):
    robot = viz.experiment_robot(ur5_experiment)
    assert (robot.name, robot.n, robot.joint_names) == ("ur5", 6, ur5.joint_names)
    assert isinstance(viz.experiment_robot(run_experiment(Scenario.paper().replace(
        iterations=1, duration=0.02, dt=1e-3))), Arm), "the paper's result drew another arm"


def test_scene_tree_follows_the_ur5_chain(ur5):
    paths = viz.scene_paths(ur5)
    assert paths["shoulder_link"] == "pinilc/shoulder_link"
    assert paths["wrist_3_link"] == ("pinilc/shoulder_link/upper_arm_link/forearm_link/"
                                     "wrist_1_link/wrist_2_link/wrist_3_link"), paths
    assert set(viz.link_tracks(ur5).values()) == {("quaternion", "quaternion")}, \
        "a revolute joint's link is animated by something else than its rotation"


def test_tool_frame_default_and_choice(ur5):
    assert viz.tool_frame_name(ur5) == "wrist_3_link"
    assert viz.tool_frame_name(load_robot("panda")) == "panda_link7"
    assert viz.tool_frame_name(Arm.paper()) == "tool"
    assert viz.tool_frame_name(ur5, "tool0") == "tool0"
    with pytest.raises(InvalidParameterError, match=r"`tool_frame` = 'tip'.*tool0"):
        viz.tool_frame_name(ur5, "tip")


def test_tool_paths_equal_pinocchio_forward_kinematics(ur5_experiment, ur5):
    exp = ur5_experiment
    tr = exp.trials[1]
    times = viz.frame_times(tr.t, viz.PATH_RATE)
    assert len(times) == 100, f"{len(times)} path samples over t = 0 .. 0.999 s at 100 Hz"
    for frame in ("wrist_3_link", "tool0"):
        kw = {} if frame == "wrist_3_link" else {"tool_frame": frame}
        desired = _tips(exp.scenario, _at(times, tr.t, tr.qd), frame)
        actual = _tips(exp.scenario, _at(times, tr.t, tr.q), frame)
        np.testing.assert_allclose(viz.desired_tool_path(exp, ur5, **kw), desired, rtol=0,
                                   atol=POSITION_TOL,
                                   err_msg=f"desired tool path != FK of q_d(t) ({frame})")
        np.testing.assert_allclose(viz.actual_tool_path(exp, 2, ur5, **kw), actual, rtol=0,
                                   atol=POSITION_TOL,
                                   err_msg=f"actual tool path != FK of q_2(t) ({frame})")
        t_err, err = viz.tool_error(exp, 2, ur5, **kw)
        np.testing.assert_allclose(err, np.linalg.norm(actual - desired, axis=1), rtol=0,
                                   atol=POSITION_TOL, err_msg=f"tool_error ({frame})")
    assert err.max() > 1e-5, f"the test needs a visible error; max {err.max():.3g} m"
    assert not np.allclose(viz.desired_tool_path(exp, ur5),
                           viz.desired_tool_path(exp, ur5, tool_frame="tool0")), \
        "tool0 and wrist_3_link gave the same path: the tool frame is ignored"
    assert viz.auto_lift_scale(exp, ur5) == 1.0, "a robot without a screw got a lift scale"


def test_animation_places_links_and_meshes_as_pinocchio_does(ur5_experiment, ur5):
    """Scene tree (link nodes x geometry nodes) at each frame == updateGeometryPlacements."""
    anim, segments = viz.build_animation(ur5_experiment, ur5, iteration=2, fps=FPS)
    assert [s.n_frames for s in segments] == [FPS]  # t = 0 .. 0.999 s
    clips = {str(p.lower()): c for p, c in anim.clips.items()}
    paths = viz.scene_paths(ur5)
    assert set(clips) == {"/meshcat/" + p for p in paths.values()}, sorted(clips)
    geom = ur5.visual_model()
    gdata = geom.createData()
    data = ur5.model.createData()
    tr = ur5_experiment.trials[1]
    Q = _at(viz.frame_times(tr.t, FPS), tr.t, tr.q)
    for k, q in enumerate(Q):
        pin.forwardKinematics(ur5.model, data, ur5.configuration(q))
        pin.updateGeometryPlacements(ur5.model, data, geom, gdata)
        world = {0: np.eye(4)}
        for j, body in enumerate(ur5.body_names, start=1):
            x, y, z, w = clips["/meshcat/" + paths[body]].tracks["quaternion"].values[k]
            local = ur5.model.jointPlacements[j].homogeneous.copy()
            local[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix()
            world[j] = world[ur5.model.parents[j]] @ local
        for i, obj in enumerate(geom.geometryObjects):
            drawn = world[obj.parentJoint] @ obj.placement.homogeneous
            np.testing.assert_allclose(drawn, gdata.oMg[i].homogeneous, rtol=0,
                                       atol=POSITION_TOL,
                                       err_msg=f"frame {k}: {obj.name} not where Pinocchio "
                                               "places it")


# ----------------------------------------------------------------------------- the export
def test_export_holds_every_mesh_and_the_trials(ur5_experiment, ur5, ur5_html):
    path, commands = ur5_html
    size = path.stat().st_size
    assert size > 6e6, f"UR5 export of {size / 1e6:.1f} MB cannot hold its 6.6 MB of meshes"
    meshes = {c["path"].removesuffix("/<object>"): c["object"]["object"] for c in commands
              if c["type"] == "set_object" and c["object"]["object"]["type"] == "_meshfile_object"}
    geom = ur5.visual_model()
    paths = {0: viz.ROOT, **{j: viz.scene_paths(ur5)[b]
                             for j, b in enumerate(ur5.body_names, start=1)}}
    assert len(meshes) == len(geom.geometryObjects) == 7, sorted(meshes)
    transforms = _static_transforms(commands)
    for obj in geom.geometryObjects:
        node = f"/meshcat/{paths[obj.parentJoint]}/{obj.name}"
        mesh = meshes.get(node)
        assert mesh is not None, f"no mesh drawn for {obj.name} at {node}"
        assert mesh["format"] == "dae" and mesh["data"] == pathlib.Path(
            obj.meshPath).read_text(encoding="utf-8"), f"{obj.name}: not {obj.meshPath}"
        np.testing.assert_allclose(transforms[node], obj.placement.homogeneous, rtol=0,
                                   atol=POSITION_TOL, err_msg=f"{obj.name}: static placement")
    tracks = {p: [t["name"] for t in ts] for p, ts in _animation(commands).items()}
    expected = {"/meshcat/" + p: [".quaternion"] for p in viz.scene_paths(ur5).values()}
    expected["/meshcat/pinilc/desired_tip"] = [".position"]
    expected.update({f"/meshcat/pinilc/iterations/iteration_{k}": [".visible"] for k in (1, 2)})
    assert tracks == expected, tracks
    texts = sorted(c["object"]["textures"][0]["text"] for c in commands
                   if c["type"] == "set_object" and c["object"].get("textures"))
    errors = [f"max tool-tip error {1e3 * viz.tool_error(ur5_experiment, k)[1].max():.3g} mm"
              for k in (1, 2)]
    assert texts == sorted(["iteration 1 of 2", "iteration 2 of 2", *errors,
                            "green desired, purple actual"]), texts
    lines = {c["path"].removesuffix("/<object>"): c["object"] for c in commands
             if c["type"] == "set_object"
             and c["object"]["object"]["type"] in ("Line", "LineSegments")}
    for k in (1, 2):
        group = f"/meshcat/pinilc/iterations/iteration_{k}"
        points = np.frombuffer(lines[f"{group}/actual_tool_path"]["geometries"][0]
                               ["data"]["attributes"]["position"]["array"].data,
                               dtype=np.float32).reshape(-1, 3)
        np.testing.assert_allclose(points, viz.actual_tool_path(ur5_experiment, k), rtol=0,
                                   atol=FLOAT32_TOL, err_msg=f"iteration {k}'s drawn path")
        assert f"{group}/tracking_error" in lines, f"iteration {k}: no error segments"
    assert f"/meshcat/{viz.DESIRED_PATH}" in lines, "no desired path"


def test_export_centres_the_robot_on_the_orbit_target(ur5_experiment, ur5, ur5_html):
    """The scene root is shifted by -robot_view's centre; the camera sees the robot's box."""
    _, commands = ur5_html
    shift = _static_transforms(commands)["/meshcat/pinilc"]
    tr = ur5_experiment.trials
    Q = np.concatenate([tr[0].qd, tr[0].q, tr[1].q])
    centre, eye = viz.robot_view(ur5, Q)
    np.testing.assert_allclose(shift[:3, 3], -centre, rtol=0, atol=POSITION_TOL,
                               err_msg="the scene root is not shifted by -centre")
    assert np.linalg.norm(centre) < viz.reach(ur5), f"the UR5's middle at {centre} m"
    camera = [c["value"] for c in commands if c["type"] == "set_property"
              and c["path"] == "/Cameras/default/rotated/<object>"][-1]
    np.testing.assert_allclose(camera, [eye[0], eye[2], -eye[1]], rtol=0, atol=1e-12,
                               err_msg="the camera is not robot_view's")


def test_cli_view_exports_a_saved_robot_result(ur5_experiment, tmp_path, capsys):
    from pinilc.cli import main

    run = ur5_experiment.save(tmp_path / "run")
    out = tmp_path / "ur5.html"
    assert main(["view", str(run), "--html", str(out), "--fps", "5",
                 "--tool-frame", "tool0", "--iteration", "2"]) == 0
    printed = capsys.readouterr().out
    assert "wrote" in printed and "nut travel" not in printed, printed
    commands = viz.html_commands(out.read_text(encoding="utf-8"))
    ball = _animation(commands)["/meshcat/pinilc/desired_tip"][0]
    keys = np.array([k["value"] for k in ball["keys"]])
    tr = ur5_experiment.trials[1]
    np.testing.assert_allclose(keys, _tips(ur5_experiment.scenario,
                                           _at(viz.frame_times(tr.t, 5), tr.t, tr.qd), "tool0"),
                               rtol=0, atol=POSITION_TOL,
                               err_msg="the desired-tip ball does not follow tool0")


# ----------------------------------------------------------------------------- other robots
def _display_commands(robot, q):
    with viz.Viewer(robot) as viewer:
        viewer.display(q)
        return viewer, viz.html_commands(viewer.static_html())


def test_continuous_joints_display_and_animate_as_angles():
    robot = load_robot("double_pendulum_continuous")
    assert (robot.nq, robot.n) == (4, 2)
    q = np.array([4.0, -5.0])  # beyond +-pi
    viewer, commands = _display_commands(robot, q)
    transforms = _static_transforms(commands)
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.configuration(q))
    for j, body in enumerate(robot.body_names, start=1):
        np.testing.assert_allclose(transforms["/meshcat/" + viz.scene_paths(robot)[body]],
                                   data.liMi[j].homogeneous, rtol=0, atol=POSITION_TOL,
                                   err_msg=f"{body} at q = {q.tolist()}")
    meshes = [c for c in commands if c["type"] == "set_object"
              and c["path"].startswith("/meshcat/pinilc/")
              and c["object"]["geometries"] and c["object"]["geometries"][0]["type"] in
              ("_meshfile", "_meshfile_geometry")]
    assert len(meshes) == 3, f"{len(meshes)} STL meshes drawn, the pendulum has 3"
    with pytest.raises(InvalidParameterError, match="`q`"):
        viewer.display(robot.configuration(q))  # Pinocchio's 4 numbers are not coordinates


def test_continuous_joint_tracks_turn_by_the_angle(ur5_experiment):
    """A synthetic pendulum result whose angles wind past pi: each link turns about x by q."""
    robot = load_robot("double_pendulum_continuous")
    assert [robot.model.joints[j].shortname() for j in (1, 2)] == ["JointModelRUBX"] * 2
    tr = ur5_experiment.trials[0]
    q = np.column_stack([2.0 * np.pi * tr.t, -3.0 * np.pi * tr.t])  # 0 .. 2 pi, 0 .. -3 pi
    exp = dataclasses.replace(
        ur5_experiment,
        scenario=ur5_experiment.scenario.replace(robot="double_pendulum_continuous"),
        trials=[dataclasses.replace(tr, q=q, qd=q)])
    anim, _ = viz.build_animation(exp, robot, fps=FPS)
    clips = {str(p.lower()): c for p, c in anim.clips.items()}
    times = viz.frame_times(tr.t, FPS)
    for j, body in enumerate(robot.body_names):
        values = clips["/meshcat/" + viz.scene_paths(robot)[body]].tracks["quaternion"].values
        for k, (x, y, z, w) in enumerate(values):
            angle = float(np.interp(times[k], tr.t, q[:, j]))
            c, s_ = math.cos(angle), math.sin(angle)
            expected = np.array([[1.0, 0.0, 0.0], [0.0, c, -s_], [0.0, s_, c]])
            np.testing.assert_allclose(pin.Quaternion(w, x, y, z).toRotationMatrix(), expected,
                                       rtol=0, atol=ROTATION_TOL,
                                       err_msg=f"{body} at frame {k}: not R_x(q{j + 1})")


def test_locked_finger_panda_displays_its_fingers_on_the_hand():
    panda = load_robot("panda")
    assert set(panda.locked) == {"panda_finger_joint1", "panda_finger_joint2"}
    q = panda.reference_coordinates() + 0.3
    _, commands = _display_commands(panda, q)
    drawn = {c["path"].removesuffix("/<object>") for c in commands if c["type"] == "set_object"}
    link7 = "/meshcat/" + viz.scene_paths(panda)["panda_link7"]
    for finger in ("panda_leftfinger_0", "panda_rightfinger_0", "panda_hand_0"):
        assert f"{link7}/{finger}" in drawn, f"{finger} not drawn on panda_link7: {drawn}"
    # the fingers where the full model (fingers at their locked travel) puts them
    full = pin.buildModelFromUrdf(str(panda.urdf_path))
    geom = pin.buildGeomFromUrdf(full, str(panda.urdf_path), pin.GeometryType.VISUAL, None,
                                 list(panda.package_dirs))
    x = pin.neutral(full)
    for name in panda.joint_names:
        x[full.joints[full.getJointId(name)].idx_q] = q[panda.joint_names.index(name)]
    for name, value in panda.locked.items():
        x[full.joints[full.getJointId(name)].idx_q] = value
    data, gdata = full.createData(), geom.createData()
    pin.forwardKinematics(full, data, x)
    pin.updateGeometryPlacements(full, data, geom, gdata)
    transforms = _static_transforms(commands)
    chain = np.eye(4)
    for body in viz.scene_paths(panda)["panda_link7"].split("/")[1:]:
        chain = chain @ transforms["/meshcat/" + viz.scene_paths(panda)[body]]
    for finger in ("panda_leftfinger_0", "panda_rightfinger_0"):
        drawn_pose = chain @ transforms[f"{link7}/{finger}"]
        np.testing.assert_allclose(drawn_pose, gdata.oMg[geom.getGeometryId(finger)].homogeneous,
                                   rtol=0, atol=POSITION_TOL,
                                   err_msg=f"{finger} not where the unreduced model puts it")


# ----------------------------------------------------------------------------- errors
def test_a_paper_viewer_refuses_a_robot_result(ur5_experiment):
    with pytest.raises(InvalidParameterError, match=r"6 joints.*experiment_robot"):
        viz.build_animation(ur5_experiment, Arm.paper())


def _ur5_with_mesh(tmp_path, forearm: str | None = None) -> pathlib.Path:
    """The UR5's URDF with absolute mesh paths (and the forearm's visual mesh at ``forearm``)."""
    root = robots.robots_dir()
    text = robots.available_robots()["ur5"].read_text(encoding="utf-8")
    text = text.replace("package://example-robot-data/robots/", f"{root}/")
    if forearm is not None:
        text = text.replace(f"{root}/ur_description/meshes/ur5/visual/forearm.dae", forearm)
    path = tmp_path / "ur5_copy.urdf"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_result_whose_urdf_is_gone_names_the_file(ur5_experiment, tmp_path):
    urdf = _ur5_with_mesh(tmp_path)
    exp = dataclasses.replace(ur5_experiment,
                              scenario=ur5_experiment.scenario.replace(robot=str(urdf)))
    saved = exp.save(tmp_path / "run")
    urdf.unlink()
    robots._load.cache_clear()  # the robot must be looked up again, not taken from the cache
    try:
        with pytest.raises(ModelError, match=r"ur5_copy\.urdf: file does not exist \(the "
                                              r"experiment ran on robot"):
            viz.export_html(exp, tmp_path / "x.html")
        assert not (tmp_path / "x.html").exists()
        # a saved result holds its copy of the URDF: it still draws
        assert viz.export_html(saved, tmp_path / "x.html").stat().st_size > 0
    finally:
        robots._load.cache_clear()


def test_a_result_whose_robot_package_is_not_installed(ur5_experiment, tmp_path, monkeypatch):
    import importlib.metadata

    def missing(name):
        raise importlib.metadata.PackageNotFoundError(name)

    exp = dataclasses.replace(ur5_experiment,
                              scenario=ur5_experiment.scenario.replace(robot="ur3"))
    saved = exp.save(tmp_path / "run")
    robots._load.cache_clear()
    monkeypatch.setattr(robots.importlib.metadata, "distribution", missing)
    try:
        with pytest.raises(OptionalDependencyError, match=r"pip install 'pinilc\[robots\]'"):
            viz.export_html(exp, tmp_path / "x.html")
        with pytest.raises(PinilcError, match=r"'ur3'.*pip install 'pinilc\[robots\]'"):
            viz.export_html(saved, tmp_path / "x.html")
    finally:
        robots._load.cache_clear()
    assert not (tmp_path / "x.html").exists()


def test_a_missing_mesh_file_is_named(ur5_experiment, tmp_path):
    urdf = _ur5_with_mesh(tmp_path, str(tmp_path / "missing_forearm.dae"))
    exp = dataclasses.replace(ur5_experiment,
                              scenario=ur5_experiment.scenario.replace(robot=str(urdf)))
    with pytest.raises(ModelError, match=r"(?s)ur5_copy\.urdf.*missing_forearm\.dae"):
        viz.export_html(exp, tmp_path / "x.html")
    assert not (tmp_path / "x.html").exists()


def test_a_mesh_file_removed_after_loading_is_named(ur5):
    mc = viz._meshcat()
    obj = ur5.visual_model().geometryObjects[3].copy()
    obj.meshPath = "/nonexistent/forearm_gone.dae"
    with pytest.raises(ModelError, match=r"forearm_gone\.dae.*visual 'forearm_link_0'"):
        viz.visual_object(mc, obj)


def test_primitives_honour_scale_and_colour():
    coal = pytest.importorskip("coal")
    mc = viz._meshcat()
    sphere = pin.GeometryObject("ball", 0, pin.SE3(np.eye(3), np.array([0.1, 0.0, 0.0])),
                                coal.Sphere(0.05))
    sphere.meshColor = np.array([1.0, 0.0, 0.0, 0.5])
    sphere.meshScale = np.array([2.0, 2.0, 2.0])
    drawn, material, placement = viz.visual_object(mc, sphere)
    assert (type(drawn).__name__, drawn.radius) == ("Sphere", 0.05)
    assert (material.color, material.opacity) == (0xff0000, 0.5)
    np.testing.assert_allclose(placement[:3, :3], 2.0 * np.eye(3), rtol=0, atol=1e-15,
                               err_msg="meshScale not in the placement")
    assert math.isclose(placement[0, 3], 0.1), "the placement lost its offset"
