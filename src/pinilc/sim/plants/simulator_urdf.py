"""URDF text for other simulators' importers: the geometry removed, locked joints fixed.

MuJoCo (:mod:`pinilc.sim.plants.mujoco_plant`) and Drake (:mod:`pinilc.sim.plants.drake_plant`) read
the robot's own URDF text; pinilc hands them a copy without ``<visual>`` and ``<collision>`` (no
mesh is read, no contact can occur) in which each locked joint is a fixed joint at its
reference value (the value ``pinocchio.buildReducedModel`` used): :func:`mujoco_urdf`, and for
Drake also without transmissions, joint dynamics and safety controllers (:func:`drake_urdf`).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from pinilc.errors import ModelError

#: child elements a fixed joint does not take
_MOVING_JOINT_TAGS = ("axis", "limit", "dynamics", "mimic", "calibration", "safety_controller")
#: URDF elements removed besides the geometry: top-level, and children of a joint
_ROBOT_TAGS = ("transmission", "mujoco", "gazebo")
_JOINT_TAGS = ("dynamics", "safety_controller", "calibration")


def _floats(text, default, what, source):
    if text is None:
        return np.array(default, dtype=float)
    try:
        out = np.array([float(x) for x in text.split()], dtype=float)
    except ValueError as e:
        raise ModelError(source, f"{what} {text!r} is not three numbers") from e
    if out.shape != (3,):
        raise ModelError(source, f"{what} {text!r} is not three numbers")
    return out


def mujoco_urdf(xml: str, locked=None, *, source: str = "URDF") -> str:
    """URDF text for MuJoCo's importer: no geometry, the locked joints fixed.

    Parameters
    ----------
    xml : str
        The robot's URDF text.
    locked : mapping, optional
        ``{joint name: value}`` [rad or m] of joints to fix at that value (a revolute or
        continuous joint's origin turned about its axis, a prismatic one's moved along it).
    source : str
        Name of the robot in messages.

    Returns
    -------
    str
        The URDF without ``<visual>`` and ``<collision>`` elements.

    Raises
    ------
    ModelError
        If the text is not XML or a locked joint is missing or not movable.
    """
    import pinocchio as pin

    try:
        root = ET.fromstring(xml)
    except ET.ParseError as e:
        raise ModelError(source, f"is not well-formed XML: {e}") from e
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    joints = {j.get("name"): j for j in root.iter("joint")}
    for name, value in (locked or {}).items():
        joint = joints.get(name)
        kind = None if joint is None else joint.get("type")
        if kind not in ("revolute", "continuous", "prismatic"):
            raise ModelError(source, f"cannot lock joint {name!r}: not a revolute, continuous or "
                                     "prismatic joint of the URDF")
        origin = joint.find("origin")
        xyz = _floats(None if origin is None else origin.get("xyz"), (0.0, 0.0, 0.0),
                      f"joint {name!r}'s origin xyz", source)
        rpy = _floats(None if origin is None else origin.get("rpy"), (0.0, 0.0, 0.0),
                      f"joint {name!r}'s origin rpy", source)
        axis_element = joint.find("axis")
        axis = _floats(None if axis_element is None else axis_element.get("xyz"),
                       (1.0, 0.0, 0.0), f"joint {name!r}'s axis", source)
        axis = axis / np.linalg.norm(axis)
        rot = pin.rpy.rpyToMatrix(*rpy)
        if kind == "prismatic":
            xyz = xyz + rot @ axis * float(value)
        else:
            rot = rot @ pin.AngleAxis(float(value), axis).matrix()
            rpy = pin.rpy.matrixToRpy(rot)
        for tag in _MOVING_JOINT_TAGS:
            for element in joint.findall(tag):
                joint.remove(element)
        if origin is None:
            origin = ET.SubElement(joint, "origin")
        origin.set("xyz", " ".join(repr(float(x)) for x in xyz))
        origin.set("rpy", " ".join(repr(float(x)) for x in rpy))
        joint.set("type", "fixed")
    return ET.tostring(root, encoding="unicode")


def drake_urdf(xml: str, locked=None, *, source: str = "URDF") -> str:
    """URDF text for Drake's parser: no geometry, no transmissions, no joint dynamics or
    safety controllers, the locked joints fixed.

    Parameters
    ----------
    xml : str
        The robot's URDF text.
    locked : mapping, optional
        ``{joint name: value}`` [rad or m] of joints to fix at that value
        (:func:`pinilc.sim.plants.mujoco_plant.mujoco_urdf`).
    source : str
        Name of the robot in messages.

    Raises
    ------
    ModelError
        If the text is not XML or a locked joint is missing or not movable.
    """
    root = ET.fromstring(mujoco_urdf(xml, locked, source=source))
    for tag in _ROBOT_TAGS:
        for element in root.findall(tag):
            root.remove(element)
    for joint in root.iter("joint"):
        for tag in _JOINT_TAGS:
            for element in joint.findall(tag):
                joint.remove(element)
    return ET.tostring(root, encoding="unicode")


def root_link(xml: str) -> str:
    """The one link of the URDF that is no joint's child."""
    root = ET.fromstring(xml)
    children = {j.find("child").get("link") for j in root.iter("joint")
                if j.find("child") is not None}
    roots = [link.get("name") for link in root.iter("link") if link.get("name") not in children]
    if len(roots) != 1:
        raise ModelError("URDF", f"has {len(roots)} root links {roots}, expected one tree")
    return roots[0]


__all__ = ["drake_urdf", "mujoco_urdf", "root_link"]
