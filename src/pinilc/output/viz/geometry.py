"""The robot in meshcat's scene: its visual geometry, one node per link, the robot's size.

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
"""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pinocchio as pin

from pinilc.errors import ModelError
from pinilc.model.arm import Arm
from pinilc.model.robot import Robot

__all__ = ["DESIRED_PATH", "DESIRED_TIP", "ITERATIONS", "LABELS", "MESH_FORMATS", "ROOT",
           "TRACK_OF_JOINT_TYPE", "link_tracks", "reach", "scene_paths", "visual_geometry",
           "visual_object"]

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
