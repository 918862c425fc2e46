"""URDF of the screw-driven three-joint arm: generate, write, load and validate.

The arm of the paper's Fig. 1 (§II) as a URDF with three movable joints:

* ``lift`` -- prismatic along +z, parent ``base`` (the vertical screw rod), child ``nut``
  (mass m1). Its coordinate is the nut travel q1 [m] (the "nut_position" coordinate).
* ``shoulder`` -- revolute about z at the top of the nut, child ``rear_arm`` (mass m2), a
  uniform rod of length l1 along its local x.
* ``elbow`` -- revolute about z at (l1, 0, 0) of ``rear_arm``, child ``forearm`` (mass m3),
  a uniform rod of length l2 along its local x.

A fixed joint ``tool_joint`` places the massless link ``tool`` at (l2, 0, 0) of the forearm;
its frame is the tool tip whose path the viewer and the plots draw.

Inertial data follow the paper's rod model (eq. (5)/(8)): izz = iyy = m l^2 / 12 about the
centre of mass at l/2. The rods also get the inertia of a solid circular cross-section of
radius :data:`ROD_RADIUS` about their own axis, ixx = m r^2 / 2, so that every principal
moment is positive and the triangle inequality holds: the tensor is physically realisable, the
condition simulators check before they accept it (MuJoCo does, tested). No joint turns about a
rod's axis (all three axes are z), so ixx never enters M, C or G. Visual geometry (boxes and
cylinders only, no meshes) is sized for a viewer; ``<collision>`` geometry repeats it, except
for the parts that surround the screw rod in the real machine and, drawn solid, would
intersect it at every pose (the nut, which threads on it; the shoulder hub; the first
:data:`HUB_RADIUS` of the rear arm's box), and the tool-tip marker. With these exceptions
MuJoCo finds no contact at sampled poses with abs(q1) <= 1 m (the paper's q1d = sin(pi t / 4)
m), any shoulder and elbow angle. A ``<mujoco>`` extension element (Pinocchio and yourdfpy
ignore it) sets MuJoCo's compiler options :data:`MUJOCO_COMPILER`.

The file shipped with the package (``pinilc/data/pinilc_arm.urdf``) and the repository copy
(``urdf/pinilc_arm.urdf``) are ``generate_urdf(ArmParameters.paper())``; regenerate both from a
source checkout with::

    python -m pinilc.model.urdf

(``--out PATH`` writes one file anywhere; outside a checkout the command writes nothing
without it). To open the arm in MuJoCo: ``mujoco.MjModel.from_xml_path(str(packaged_urdf_path()))``.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib.resources
import math
import pathlib
import re
import sys
import xml.etree.ElementTree as ET

import numpy as np

from pinilc.errors import InvalidParameterError, ModelError
from pinilc.files import atomic_write
from pinilc.model.parameters import ArmParameters

#: Name of the robot in the URDF.
ROBOT_NAME = "pinilc_arm"
#: File name of the shipped URDF.
URDF_FILENAME = "pinilc_arm.urdf"
#: The movable joints, in model order, with their URDF type.
MOVABLE_JOINTS = (("lift", "prismatic"), ("shoulder", "revolute"), ("elbow", "revolute"))
#: Joint axis of all three movable joints (in the joint frame).
JOINT_AXIS = (0.0, 0.0, 1.0)

#: Position limits [m] of the lift; the paper's q1d = sin(pi t / 4) m stays well inside.
LIFT_LIMITS = (-1.5, 1.5)
#: Position limits [rad] of shoulder and elbow. Revolute, not "continuous": a continuous joint
#: would have nq = 2 (cos, sin) in Pinocchio.
REVOLUTE_LIMITS = (-2.0 * math.pi, 2.0 * math.pi)
#: Nominal effort [N] and velocity [m/s] limits of the lift: the simulation does not enforce
#: them; the efforts bound the run-time controller's safe command (and, under
#: ``on_fault = "hold"``, every command); the velocities are not enforced on the paper's arm.
LIFT_EFFORT, LIFT_VELOCITY = 2000.0, 5.0
#: Nominal effort [N m] and velocity [rad/s] limits of shoulder and elbow (as the lift's).
REVOLUTE_EFFORT, REVOLUTE_VELOCITY = 500.0, 50.0

# Nut body used for the nominal inertia of the nut (a solid cylinder around the screw) [m].
# The nut only translates, so its rotational inertia never enters the dynamics.
NUT_RADIUS = 0.045
NUT_HEIGHT = 0.08
#: Default radius [m] of the rods' solid circular cross-section, which gives them
#: ixx = m r^2 / 2 about their own axis. 25 mm: a solid steel rod (7850 kg/m^3) of the
#: paper's lengths and masses has a radius of 26.5 mm (rear arm) and 27.5 mm (forearm), and the
#: rear arm's drawn 50 x 40 mm box has the area of a 25.2 mm circle. The value never enters
#: the dynamics (no joint turns about a rod's axis).
ROD_RADIUS = 0.025
#: Density of steel [kg/m^3], the material behind :data:`ROD_RADIUS`.
STEEL_DENSITY = 7850.0
#: MuJoCo compiler options written into the URDF's ``<mujoco>`` extension element: keep the
#: visual geometry (MuJoCo discards it from a URDF by default), keep the massless ``base`` and
#: ``tool`` bodies (the tool frame stays findable by name), and take masses and inertias from
#: the ``<inertial>`` elements only, never from the collision shapes.
MUJOCO_COMPILER = (("discardvisual", "false"), ("fusestatic", "false"),
                   ("inertiafromgeom", "false"))
# Visual-only sizes [m].
SCREW_RADIUS = 0.016
SCREW_HALF_LENGTH = 1.2
PLATE_SIZE = (0.4, 0.4, 0.05)
REAR_ARM_SECTION = (0.05, 0.04)  # (y, z) extent of the rear arm's box
FOREARM_SECTION = (0.04, 0.03)
HUB_RADIUS, HUB_LENGTH = 0.03, 0.06
TOOL_RADIUS, TOOL_LENGTH = 0.008, 0.06

_MATERIALS = (
    ("steel", "0.6 0.6 0.65 1"),
    ("bronze", "0.8 0.5 0.2 1"),
    ("blue", "0.2 0.4 0.8 1"),
    ("orange", "0.95 0.55 0.1 1"),
    ("dark", "0.15 0.15 0.15 1"),
)


def _f(x: float) -> str:
    """Deterministic float text: the shortest repr that round-trips exactly."""
    x = float(x)
    if x == 0.0:
        return "0"  # also turns -0.0 into 0
    if x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x)


def _r(xs) -> tuple[float, ...]:
    """Visual-only sizes and positions rounded to 12 significant digits (tidier text)."""
    return tuple(float(f"{x:.12g}") for x in xs)


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _origin(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> str:
    return f'<origin xyz="{_v(*xyz)}" rpy="{_v(*rpy)}"/>'


def _box(tag: str, name: str, xyz, size, material: str | None = None) -> list[str]:
    """A ``<visual>`` (with a material) or ``<collision>`` (without) box element."""
    xyz, size = _r(xyz), _r(size)
    return [
        f'    <{tag} name="{name}">',
        f"      {_origin(xyz)}",
        f'      <geometry><box size="{_v(*size)}"/></geometry>',
        *([f'      <material name="{material}"/>'] if material else []),
        f"    </{tag}>",
    ]


def _cylinder(tag: str, name: str, xyz, radius: float, length: float,
              material: str | None = None, rpy=(0.0, 0.0, 0.0)) -> list[str]:
    """A ``<visual>`` (with a material) or ``<collision>`` (without) cylinder along local z."""
    xyz, (radius, length) = _r(xyz), _r((radius, length))
    return [
        f'    <{tag} name="{name}">',
        f"      {_origin(xyz, rpy)}",
        f'      <geometry><cylinder radius="{_f(radius)}" length="{_f(length)}"/></geometry>',
        *([f'      <material name="{material}"/>'] if material else []),
        f"    </{tag}>",
    ]


def _box_visual(name: str, xyz, size, material: str) -> list[str]:
    return _box("visual", name, xyz, size, material)


def _cylinder_visual(name: str, xyz, radius: float, length: float, material: str,
                     rpy=(0.0, 0.0, 0.0)) -> list[str]:
    return _cylinder("visual", name, xyz, radius, length, material, rpy)


def _box_both(name: str, xyz, size, material: str) -> list[str]:
    """The same box as visual and as collision geometry (``<name>_collision``)."""
    return _box_visual(name, xyz, size, material) + _box("collision", f"{name}_collision",
                                                         xyz, size)


def _cylinder_both(name: str, xyz, radius: float, length: float, material: str) -> list[str]:
    """The same cylinder as visual and as collision geometry (``<name>_collision``)."""
    return (_cylinder_visual(name, xyz, radius, length, material)
            + _cylinder("collision", f"{name}_collision", xyz, radius, length))


def _inertial(mass: float, com, ixx: float, iyy: float, izz: float) -> list[str]:
    return [
        "    <inertial>",
        f"      {_origin(com)}",
        f'      <mass value="{_f(mass)}"/>',
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>',
        "    </inertial>",
    ]


def _joint(name: str, jtype: str, parent: str, child: str, xyz, limits=None,
           effort: float = 0.0, velocity: float = 0.0) -> list[str]:
    lines = [
        f'  <joint name="{name}" type="{jtype}">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{child}"/>',
        f"    {_origin(xyz)}",
    ]
    if jtype != "fixed":
        lines.append(f'    <axis xyz="{_v(*JOINT_AXIS)}"/>')
    if limits is not None:
        lo, hi = limits
        lines.append(f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="{_f(effort)}" '
                     f'velocity="{_f(velocity)}"/>')
    lines.append("  </joint>")
    return lines


def rod_inertia(mass: float, length: float, rod_radius: float = ROD_RADIUS
                ) -> tuple[float, float, float]:
    """Principal moments (ixx, iyy, izz) [kg m^2] of a rod along x about its centre of mass.

    iyy = izz = m l^2 / 12, the paper's rod model (eq. (5)/(8)); ixx = m r^2 / 2, a solid
    circular cross-section of radius r about the rod's own axis. A body with these moments
    exists (the triangle inequality holds) when r^2 <= l^2 / 3; only izz (and the mass and the
    centre of mass) enters the dynamics of an arm whose joints all turn about z.

    Parameters
    ----------
    mass : float
        Rod mass m [kg].
    length : float
        Rod length l [m].
    rod_radius : float
        Cross-section radius r [m], 0 < r <= l / sqrt(3).

    Raises
    ------
    InvalidParameterError
        If ``rod_radius`` is not finite, not positive or larger than l / sqrt(3).
    """
    r = _check_rod_radius(rod_radius, length)
    i_perp = mass * length**2 / 12.0
    return mass * r**2 / 2.0, i_perp, i_perp


def _check_rod_radius(rod_radius, length: float) -> float:
    limit = length / math.sqrt(3.0)
    if isinstance(rod_radius, bool) or not isinstance(rod_radius, (int, float)):
        raise InvalidParameterError("rod_radius", rod_radius, "a number of metres, "
                                    f"0 < rod_radius <= l / sqrt(3) = {limit:.6g} m")
    r = float(rod_radius)
    if not (math.isfinite(r) and 0.0 < r <= limit):
        raise InvalidParameterError(
            "rod_radius", rod_radius, f"0 < rod_radius <= l / sqrt(3) = {limit:.6g} m (a "
            "positive cross-section, and ixx <= iyy + izz for a rod of length "
            f"l = {length:.6g} m)")
    return r


def generate_urdf(params: ArmParameters | None = None, *,
                  rod_radius: float = ROD_RADIUS) -> str:
    """URDF text of the arm for the given masses and lengths (paper §II, Fig. 1).

    Inertial data (the model behind eq. (5) and (8)): the nut is a point-like body of mass m1
    (a small nominal solid-cylinder inertia, irrelevant because the nut only translates);
    rear arm and forearm are uniform rods along their local x with centres of mass at l1/2 and
    l2/2 and inertia about the centre of mass :func:`rod_inertia`, diag(m r^2/2, m l^2/12,
    m l^2/12). The joints being about z, only izz, the masses and the centres of mass enter
    M, C and G; ``rod_radius`` changes ixx alone.

    Parameters
    ----------
    params : ArmParameters, optional
        Masses [kg] and lengths [m]; default :meth:`ArmParameters.paper`. ``g`` is not part
        of a URDF.
    rod_radius : float, optional
        Radius [m] of the rods' circular cross-section (default :data:`ROD_RADIUS`); at most
        min(l1, l2) / sqrt(3).

    Returns
    -------
    str
        The URDF document. Deterministic: the same parameters give the same bytes (floats
        written with their shortest exact ``repr``).

    Raises
    ------
    InvalidParameterError
        If ``rod_radius`` is out of range (see :func:`rod_inertia`).
    """
    p = ArmParameters.paper() if params is None else params
    if not isinstance(p, ArmParameters):
        raise TypeError(f"`params` must be an ArmParameters or None, got {type(p).__name__}")
    nut_ixx = p.m1 * (3.0 * NUT_RADIUS**2 + NUT_HEIGHT**2) / 12.0
    nut_izz = p.m1 * NUT_RADIUS**2 / 2.0
    rear = rod_inertia(p.m2, p.l1, rod_radius)
    fore = rod_inertia(p.m3, p.l2, rod_radius)
    shoulder_z = NUT_HEIGHT / 2.0  # top of the nut
    plate_z = -SCREW_HALF_LENGTH - PLATE_SIZE[2] / 2.0
    # the rear arm's collision box starts at the hub's rim, clear of the screw it turns about
    rear_start = min(HUB_RADIUS, p.l1 / 2.0)

    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by pinilc.model.urdf.generate_urdf; do not edit by hand.",
        "     Regenerate with: python -m pinilc.model.urdf",
        f"     m1={_f(p.m1)} kg, m2={_f(p.m2)} kg, m3={_f(p.m3)} kg, "
        f"l1={_f(p.l1)} m, l2={_f(p.l2)} m, rod radius={_f(float(rod_radius))} m -->",
        f'<robot name="{ROBOT_NAME}">',
        "  <!-- MuJoCo compiler options (other URDF readers skip this element) -->",
        "  <mujoco><compiler " + " ".join(f'{k}="{v}"' for k, v in MUJOCO_COMPILER) + "/></mujoco>",
    ]
    for name, rgba in _MATERIALS:
        out.append(f'  <material name="{name}"><color rgba="{rgba}"/></material>')

    out.append('  <link name="base">')
    out += _cylinder_both("screw_rod", (0.0, 0.0, 0.0), SCREW_RADIUS,
                          2.0 * SCREW_HALF_LENGTH, "steel")
    out += _box_both("base_plate", (0.0, 0.0, plate_z), PLATE_SIZE, "dark")
    out.append("  </link>")

    out += _joint("lift", "prismatic", "base", "nut", (0.0, 0.0, 0.0), LIFT_LIMITS,
                  LIFT_EFFORT, LIFT_VELOCITY)
    out.append('  <link name="nut">')
    out += _inertial(p.m1, (0.0, 0.0, 0.0), nut_ixx, nut_ixx, nut_izz)
    # no collision shape: the nut threads on the screw (that contact is the lift joint)
    out += _cylinder_visual("nut_body", (0.0, 0.0, 0.0), NUT_RADIUS, NUT_HEIGHT, "bronze")
    out.append("  </link>")

    out += _joint("shoulder", "revolute", "nut", "rear_arm", (0.0, 0.0, shoulder_z),
                  REVOLUTE_LIMITS, REVOLUTE_EFFORT, REVOLUTE_VELOCITY)
    out.append('  <link name="rear_arm">')
    out += _inertial(p.m2, (p.l1 / 2.0, 0.0, 0.0), *rear)
    # the hub is a ring around the screw: drawn solid, but no collision shape
    out += _cylinder_visual("shoulder_hub", (0.0, 0.0, 0.0), HUB_RADIUS, HUB_LENGTH, "dark")
    out += _box_visual("rear_arm_rod", (p.l1 / 2.0, 0.0, 0.0), (p.l1, *REAR_ARM_SECTION), "blue")
    out += _box("collision", "rear_arm_rod_collision", ((rear_start + p.l1) / 2.0, 0.0, 0.0),
                (p.l1 - rear_start, *REAR_ARM_SECTION))
    out.append("  </link>")

    out += _joint("elbow", "revolute", "rear_arm", "forearm", (p.l1, 0.0, 0.0),
                  REVOLUTE_LIMITS, REVOLUTE_EFFORT, REVOLUTE_VELOCITY)
    out.append('  <link name="forearm">')
    out += _inertial(p.m3, (p.l2 / 2.0, 0.0, 0.0), *fore)
    out += _cylinder_both("elbow_hub", (0.0, 0.0, 0.0), HUB_RADIUS, HUB_LENGTH, "dark")
    out += _box_both("forearm_rod", (p.l2 / 2.0, 0.0, 0.0), (p.l2, *FOREARM_SECTION), "orange")
    out.append("  </link>")

    out += _joint("tool_joint", "fixed", "forearm", "tool", (p.l2, 0.0, 0.0))
    out.append('  <link name="tool">')
    out += _cylinder_visual("tool_tip", (0.0, 0.0, -TOOL_LENGTH / 2.0), TOOL_RADIUS,
                            TOOL_LENGTH, "dark")
    out.append("  </link>")
    out.append("</robot>")
    return "\n".join(out) + "\n"


def write_urdf(path, params: ArmParameters | None = None) -> pathlib.Path:
    """Write :func:`generate_urdf` ``(params)`` to ``path`` atomically.

    The text goes to a temporary file in the same directory which then replaces ``path``
    (``os.replace``), so a reader never sees a half-written file.

    Parameters
    ----------
    path : str or os.PathLike
        Destination file; its directory must exist.
    params : ArmParameters, optional
        Default :meth:`ArmParameters.paper`.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    path = pathlib.Path(path)
    text = generate_urdf(params)
    return atomic_write(path, text)


_resource_stack = contextlib.ExitStack()
atexit.register(_resource_stack.close)


def packaged_urdf_path() -> pathlib.Path:
    """Path of the URDF shipped inside the installed package (``pinilc/data/pinilc_arm.urdf``).

    Found with :mod:`importlib.resources`, so it works for an installed package as well as
    for a source checkout; a package inside a zip archive is extracted to a temporary file
    that lives until the interpreter exits.
    """
    res = importlib.resources.files("pinilc") / "data" / URDF_FILENAME
    if isinstance(res, pathlib.Path):
        return res
    return _resource_stack.enter_context(importlib.resources.as_file(res))


def find_checkout(*starts) -> pathlib.Path | None:
    """The root of a pinilc source checkout containing one of ``starts``, or None.

    A checkout is a directory holding ``pyproject.toml`` (of the project named ``pinilc``),
    ``src/pinilc/__init__.py`` and ``urdf/``; each start directory and its parents are tried in
    turn. An installed package (site-packages) has no such directory above it.

    Parameters
    ----------
    *starts : str or os.PathLike
        Directories to search from, in order (e.g. the package's own directory, then the
        working directory).
    """
    for start in starts:
        for d in (pathlib.Path(start).resolve(), *pathlib.Path(start).resolve().parents):
            pyproject = d / "pyproject.toml"
            if not ((d / "src" / "pinilc" / "__init__.py").is_file() and (d / "urdf").is_dir()
                    and pyproject.is_file()):
                continue
            with contextlib.suppress(OSError, UnicodeDecodeError):
                text = pyproject.read_text(encoding="utf-8")
                if re.search(r'^name\s*=\s*"pinilc"', text, flags=re.MULTILINE):
                    return d
    return None


def repo_urdf_path() -> pathlib.Path:
    """Path of ``urdf/pinilc_arm.urdf`` beside the package's source (absent when installed)."""
    return pathlib.Path(__file__).resolve().parents[3] / "urdf" / URDF_FILENAME


def checkout_urdf_paths(root) -> tuple[pathlib.Path, pathlib.Path]:
    """The two URDF files of a checkout ``root``: the packaged copy and ``urdf/``."""
    root = pathlib.Path(root)
    return (root / "src" / "pinilc" / "data" / URDF_FILENAME, root / "urdf" / URDF_FILENAME)


# ----------------------------------------------------------------------------- loading


def _check_xml(path: pathlib.Path) -> None:
    """Strict XML parse (yourdfpy itself silently falls back to a recovering parser)."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ModelError(str(path), f"is not well-formed XML: {e}") from e
    except OSError as e:
        raise ModelError(str(path), f"cannot be read: {e}") from e
    if root.tag != "robot":
        raise ModelError(str(path), f"root element is <{root.tag}>, expected <robot>")


def load_urdf(path):
    """Read a URDF with yourdfpy and check that it describes a pinilc arm.

    Checks: the file exists and is well-formed XML with a ``<robot>`` root that yourdfpy
    parses; its movable joints are exactly ``lift`` (prismatic), ``shoulder`` and ``elbow``
    (revolute), all with axis (0, 0, 1), finite limits lower < upper, forming the chain
    ``lift -> shoulder -> elbow``; each of their child links has an ``<inertial>`` with a
    positive, finite mass. Other joints must be ``fixed``.

    Parameters
    ----------
    path : str or os.PathLike
        The URDF file.

    Returns
    -------
    yourdfpy.URDF
        The parsed robot (built without scene graph or meshes).

    Raises
    ------
    ModelError
        Naming the file and what is wrong, e.g. ``"joint 'elbow' is missing"``.
    """
    robot = parse_urdf(path)
    _validate(robot, str(path))
    return robot


def parse_urdf(path):
    """Read any URDF with yourdfpy after a strict XML parse (no scene graph, no meshes).

    Raises
    ------
    ModelError
        Naming the file: missing, not a file, not well-formed XML, not a ``<robot>``, or
        rejected by yourdfpy.
    """
    import yourdfpy

    path = pathlib.Path(path)
    src = str(path)
    if not path.is_file():
        raise ModelError(src, "file does not exist" if not path.exists() else "is not a file")
    _check_xml(path)
    try:
        return yourdfpy.URDF.load(src, build_scene_graph=False, load_meshes=False,
                                  build_collision_scene_graph=False, load_collision_meshes=False)
    except Exception as e:  # yourdfpy raises ValueError, KeyError, its URDFError, ...
        raise ModelError(src, f"yourdfpy cannot parse it: {type(e).__name__}: {e}") from e


def _validate(robot, src: str) -> None:
    joints = {j.name: j for j in robot.robot.joints}
    links = {lk.name: lk for lk in robot.robot.links}
    expected = dict(MOVABLE_JOINTS)
    for name, jtype in MOVABLE_JOINTS:
        j = joints.get(name)
        if j is None:
            raise ModelError(src, f"joint '{name}' is missing (need joints "
                                  f"{', '.join(repr(n) for n, _ in MOVABLE_JOINTS)})")
        if j.type != jtype:
            raise ModelError(src, f"joint '{name}' has type {j.type}, expected {jtype}")
        axis = np.array(JOINT_AXIS if j.axis is None else j.axis, dtype=float)
        if axis.shape != (3,) or not np.allclose(axis, JOINT_AXIS, rtol=0.0, atol=1e-12):
            raise ModelError(src, f"joint '{name}' has axis {axis.tolist()}, expected "
                                  f"{list(JOINT_AXIS)}")
        lim = j.limit
        if lim is None or lim.lower is None or lim.upper is None:
            raise ModelError(src, f"joint '{name}' has no <limit lower=... upper=...>")
        lo, hi = float(lim.lower), float(lim.upper)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ModelError(src, f"joint '{name}' has limits [{lo}, {hi}], expected finite "
                                  "lower < upper")
        link = links.get(j.child)
        if link is None:
            raise ModelError(src, f"joint '{name}' has child link '{j.child}' which is missing")
        inertial = link.inertial
        if inertial is None or inertial.mass is None:
            raise ModelError(src, f"link '{link.name}' (child of joint '{name}') has no "
                                  "<inertial> with a <mass>")
        mass = float(inertial.mass)
        if not (math.isfinite(mass) and mass > 0.0):
            raise ModelError(src, f"link '{link.name}' (child of joint '{name}') has mass "
                                  f"{mass}, expected a finite mass > 0 kg")
    for j in robot.robot.joints:
        if j.name not in expected and j.type != "fixed":
            raise ModelError(src, f"joint '{j.name}' has type {j.type}; only "
                                  f"{', '.join(repr(n) for n, _ in MOVABLE_JOINTS)} may move, "
                                  "other joints must be fixed")
    chain = [n for n, _ in MOVABLE_JOINTS]
    for parent_joint, child_joint in zip(chain[:-1], chain[1:], strict=True):
        if joints[child_joint].parent != joints[parent_joint].child:
            raise ModelError(src, f"joint '{child_joint}' has parent link "
                                  f"'{joints[child_joint].parent}', expected "
                                  f"'{joints[parent_joint].child}' (the child of "
                                  f"'{parent_joint}')")


def parameters_from_urdf(robot, g: float = 9.81, *, source: str = "URDF") -> ArmParameters:
    """Masses and lengths of a validated pinilc URDF (see :func:`load_urdf`).

    m1, m2, m3 are the masses of the children of ``lift``, ``shoulder`` and ``elbow`` [kg];
    l1 is the x of the ``elbow`` origin and l2 the x of the ``tool_joint`` origin [m].

    Parameters
    ----------
    robot : yourdfpy.URDF
        As returned by :func:`load_urdf`.
    g : float, optional
        Gravitational acceleration [m/s^2] (not stored in a URDF).
    source : str, optional
        Name used in error messages.

    Raises
    ------
    ModelError
        If ``tool_joint`` is missing or the values do not make valid :class:`ArmParameters`.
    """
    joints = {j.name: j for j in robot.robot.joints}
    links = {lk.name: lk for lk in robot.robot.links}
    for name in ("lift", "shoulder", "elbow", "tool_joint"):
        if name not in joints:
            raise ModelError(source, f"joint '{name}' is missing")

    def mass(joint):
        return float(links[joints[joint].child].inertial.mass)

    def origin_x(joint):
        origin = joints[joint].origin
        return 0.0 if origin is None else float(np.asarray(origin)[0, 3])

    try:
        return ArmParameters(m1=mass("lift"), m2=mass("shoulder"), m3=mass("elbow"),
                             l1=origin_x("elbow"), l2=origin_x("tool_joint"), g=g)
    except ValueError as e:
        raise ModelError(source, f"does not give valid arm parameters: {e}") from e


def main(argv: list[str] | None = None) -> int:
    """``python -m pinilc.model.urdf [--check] [--out PATH]``: (re)write or check the URDF files.

    Without ``--out`` the targets are the two files of the source checkout that holds the
    package (an editable install) or the working directory: ``src/pinilc/data/`` and
    ``urdf/``. Outside a checkout nothing is written (exit status 2, saying so): the files of
    an installed package are not regenerated in place. ``--out PATH`` writes one file there.
    Every path written is printed.
    """
    import argparse

    ap = argparse.ArgumentParser(prog="python -m pinilc.model.urdf", description=(
        "Write generate_urdf(ArmParameters.paper()) into the source checkout (the package's, "
        "or the one holding the working directory): src/pinilc/data/ and urdf/. Outside a "
        "checkout, give --out."))
    ap.add_argument("--check", action="store_true",
                    help="only check that the files are up to date (exit status 1 if not)")
    ap.add_argument("--out", metavar="PATH", type=pathlib.Path,
                    help="write (or check) this one file instead of the checkout's two")
    args = ap.parse_args(argv)
    if args.out is not None:
        targets = [args.out]
    else:
        root = find_checkout(pathlib.Path(__file__).resolve().parent, pathlib.Path.cwd())
        if root is None:
            where = pathlib.Path(__file__).resolve().parents[1]
            print(f"python -m pinilc.model.urdf: no pinilc source checkout holds the package "
                  f"({where}) or the working directory ({pathlib.Path.cwd()}); nothing written. "
                  "Run it inside a checkout, or give --out PATH.", file=sys.stderr)
            return 2
        targets = list(checkout_urdf_paths(root))
    text = generate_urdf(ArmParameters.paper())
    stale = []
    for t in targets:
        if args.check:
            if not t.is_file() or t.read_text(encoding="utf-8") != text:
                stale.append(t)
        else:
            t.parent.mkdir(parents=True, exist_ok=True)
            written = write_urdf(t, ArmParameters.paper())
            print(f"wrote {written.resolve()}")
    for t in stale:
        print(f"out of date: {t} (run: python -m pinilc.model.urdf)", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    raise SystemExit(main())
