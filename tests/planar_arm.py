"""A two-link planar arm as URDF text, shared by the tests of any robot and of
scenario file paths: its masses, lengths, centres of mass and inertias are named so that a test
can state the analytic dynamics."""

from __future__ import annotations

M1, M2, L1, C1, C2, I1, I2 = 1.3, 0.7, 0.5, 0.2, 0.15, 0.03, 0.02


def planar_urdf(joint2="revolute", extra="") -> str:
    """Two links in the x-y plane, joints about z, gravity along -y (the links' x axis)."""
    lim = '<limit lower="-3" upper="3" effort="100" velocity="10"/>'
    lim2 = lim if joint2 == "revolute" else ('<limit effort="100" velocity="10"/>'
                                             if joint2 == "continuous" else lim)
    return f"""<?xml version="1.0"?>
<robot name="planar2">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="{C1} 0 0"/><mass value="{M1}"/>
    <inertia ixx="1e-3" ixy="0" ixz="0" iyy="{I1}" iyz="0" izz="{I1}"/></inertial></link>
  <link name="l2"><inertial><origin xyz="{C2} 0 0"/><mass value="{M2}"/>
    <inertia ixx="1e-3" ixy="0" ixz="0" iyy="{I2}" iyz="0" izz="{I2}"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/>{lim}</joint>
  <joint name="j2" type="{joint2}"><parent link="l1"/><child link="l2"/>
    <origin xyz="{L1} 0 0"/><axis xyz="0 0 1"/>{lim2}</joint>
  {extra}
</robot>
"""
