"""The yaw-pitch-pitch arm's forward kinematics and its URDF (docs/controller.md section 2.1's
conventions): for the 3D views (Foxglove), not for control. Pure.

Frames: ``base`` (z up); ``link1`` turns about base z by q1, its top l1 above the base (the column);
``link2`` is at link1's top, pitched by q2 from the horizontal (positive lifts the arm: a rotation by
-q2 about y); ``link3`` is l2 along link2's x, pitched by q3 relative to link2; ``tool`` is l3 along
link3's x. The links are uniform rods, as the model has them (masses and rod inertias in the URDF).
"""

from __future__ import annotations

import math

from ndoarm.control.model import ArmParams, Vec3

Quat = tuple[float, float, float, float]  # x, y, z, w
FRAMES = ("base", "link1", "link2", "link3", "tool")


def _about_z(a: float) -> Quat:
    return (0.0, 0.0, math.sin(0.5 * a), math.cos(0.5 * a))


def _about_y(a: float) -> Quat:
    return (0.0, math.sin(0.5 * a), 0.0, math.cos(0.5 * a))


def transforms(p: ArmParams, q: Vec3) -> list[tuple[str, str, Vec3, Quat]]:
    """(parent, child, translation, rotation) of each joint's frame in its parent's, at the angles q."""
    l1, l2, l3 = p.link_lengths
    return [
        ("base", "link1", (0.0, 0.0, 0.0), _about_z(q[0])),
        ("link1", "link2", (0.0, 0.0, l1), _about_y(-q[1])),
        ("link2", "link3", (l2, 0.0, 0.0), _about_y(-q[2])),
        ("link3", "tool", (l3, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ]


def tip(p: ArmParams, q: Vec3) -> Vec3:
    """The tool's position in the base frame (closed form; tests check it against ``transforms``)."""
    l1, l2, l3 = p.link_lengths
    r = l2 * math.cos(q[1]) + l3 * math.cos(q[1] + q[2])
    z = l1 + l2 * math.sin(q[1]) + l3 * math.sin(q[1] + q[2])
    return (r * math.cos(q[0]), r * math.sin(q[0]), z)


def urdf(p: ArmParams, names: tuple[str, ...], limits: tuple[tuple[float, float], ...], name: str) -> str:
    """The arm as URDF: the frames above, revolute joints named as the config's, their position limits,
    and each link a rod (a cylinder of radius ROD_RADIUS) with the model's mass and inertia."""
    l1, l2, l3 = p.link_lengths
    m1, m2, m3 = p.link_masses
    r = ROD_RADIUS

    def rod(link: str, length: float, mass: float, along: str) -> str:
        rpy = "0 1.5707963 0" if along == "x" else "0 0 0"
        xyz = f"{length / 2:g} 0 0" if along == "x" else f"0 0 {length / 2:g}"
        i_end = mass * length * length / 12.0  # a rod about its centre, across its axis
        ixx, izz = (1e-6, i_end) if along == "x" else (i_end, 1e-6)
        return (
            f'  <link name="{link}">\n'
            f'    <visual><origin xyz="{xyz}" rpy="{rpy}"/><geometry><cylinder radius="{r:g}"'
            f' length="{length:g}"/></geometry></visual>\n'
            f'    <inertial><origin xyz="{xyz}"/><mass value="{max(mass, 1e-6):g}"/><inertia ixx="{ixx:g}"'
            f' ixy="0" ixz="0" iyy="{i_end:g}" iyz="0" izz="{izz:g}"/></inertial>\n'
            "  </link>\n"
        )

    def joint(i: int, parent: str, child: str, xyz: str, axis: str) -> str:
        lo, hi = limits[i]
        return (
            f'  <joint name="{names[i]}" type="revolute">\n'
            f'    <parent link="{parent}"/><child link="{child}"/><origin xyz="{xyz}"/>'
            f'<axis xyz="{axis}"/>\n'
            f'    <limit lower="{lo:g}" upper="{hi:g}" effort="1000" velocity="100"/>\n'
            "  </joint>\n"
        )

    return (
        f'<?xml version="1.0"?>\n<robot name="{name}">\n'
        '  <link name="base"/>\n'
        + rod("link1", max(l1, 1e-3), m1, "z")
        + rod("link2", l2, m2, "x")
        + rod("link3", l3, m3, "x")
        + '  <link name="tool"/>\n'
        + joint(0, "base", "link1", "0 0 0", "0 0 1")
        + joint(1, "link1", "link2", f"0 0 {l1:g}", "0 -1 0")
        + joint(2, "link2", "link3", f"{l2:g} 0 0", "0 -1 0")
        + f'  <joint name="tool_fixed" type="fixed"><parent link="link3"/><child link="tool"/>'
        f'<origin xyz="{l3:g} 0 0"/></joint>\n'
        "</robot>\n"
    )


ROD_RADIUS = 0.02  # m, CHOSEN: how thick the links are drawn
