#!/usr/bin/env python3
"""Generate the project's own hand URDFs (and one MJCF) into ``urdf/``.

Run from anywhere (needs only the standard library and numpy):

  python scripts/make_urdfs.py                     write urdf/*.urdf, urdf/sdh8.xml, README.md
  python scripts/make_urdfs.py --output-dir DIR    write them into DIR instead
  python scripts/make_urdfs.py --check             write nothing; exit 1 if urdf/ differs

Writes
  human_right.urdf  23-joint human hand model (right), the CyberGlove joint set
  human_left.urdf   its mirror image across the hand's y = 0 plane
  sdh8.urdf         the 8-DOF SDH-like hand of Meeker et al. (ICRA 2018)
  sdh.urdf          the 7-DOF Schunk SDH (finger-2 base rotation = mimic of ``knuckle``)
  sdh8.xml          sdh8.urdf's model as MJCF (MuJoCo XML): the same numbers, default classes
  README.md         the models, their licences and where every number comes from

Hand frame convention (link ``palm`` of every hand):
  origin at the wrist (human: wrist joint centre; SDH-like: centre of the palm base),
  +z from the wrist toward the middle finger / along the open fingers (approach direction),
  +y toward the thumb on a right hand (away from it on a left hand),
  +x = y x z, out of the palm face (the grasping side).

Joint order.  Pinocchio's URDF reader (urdfdom) visits the children of a link sorted by
joint *name*, not in file order.  So that file order and Pinocchio order agree, every digit
hangs off the palm through a fixed joint named ``palm_mount_<letter>_<digit>``: the letters
sort in the wanted digit order, and each digit chain below its mount is a single chain.

All lengths are metres, angles radians (the script converts from the mm / deg of the sources).
Every number cites its source in the comment next to it, by the keys of the source list at
the end of ``README`` below ([P] the paper, [BK] Buryanov & Kotiuk 2010, [UA] ubi-agni/
human_hand, [TAMS] a CyberGlove driver, [SR] a CyberGlove calibration, [E] / [GP] / [H] ranges
of motion, [IPA] / [SDHL] the Schunk SDH), or says "chosen by us" and why.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

OUT_DIR = Path(__file__).resolve().parent.parent / "urdf"

DEG = math.pi / 180.0
MM = 1e-3

# ----------------------------------------------------------------------------------------
# small geometry helpers
# ----------------------------------------------------------------------------------------


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def tf(xyz=(0.0, 0.0, 0.0), R=None) -> np.ndarray:
    """A 4x4 homogeneous transform from a translation and an optional 3x3 rotation."""
    T = np.eye(4)
    T[:3, 3] = xyz
    if R is not None:
        T[:3, :3] = R
    return T


def rot_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2]))
    if abs(math.cos(pitch)) < 1e-9:  # gimbal lock: put everything into yaw
        return 0.0, pitch, math.atan2(-R[0, 1], R[1, 1])
    return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])


def fmt(values, digits: int = 6) -> str:
    out = []
    for v in values:
        s = f"{float(v):.{digits}f}".rstrip("0").rstrip(".")
        out.append("0" if s in ("-0", "") else s)
    return " ".join(out)


# ----------------------------------------------------------------------------------------
# a tiny in-memory URDF model
# ----------------------------------------------------------------------------------------


@dataclass
class Visual:
    shape: str  # "box" | "cylinder" | "sphere"
    size: tuple  # box: (sx, sy, sz); cylinder: (radius, length); sphere: (radius,)
    T: np.ndarray  # pose in the link frame
    material: str


@dataclass
class Inertial:
    mass: float
    com: np.ndarray
    diag: tuple  # principal moments about the COM, axes = link axes


@dataclass
class Link:
    name: str
    visuals: list = field(default_factory=list)
    inertial: Inertial | None = None


@dataclass
class Joint:
    name: str
    kind: str  # "revolute" | "fixed"
    parent: str
    child: str
    T: np.ndarray  # origin of the joint frame in the parent link frame
    axis: np.ndarray | None = None  # in the joint (= child link) frame
    lower: float = 0.0
    upper: float = 0.0
    # effort (N m) and velocity (rad/s) limits: chosen by us as placeholders, since URDF
    # requires a <limit> on every revolute joint; no mapping here reads them.  The SDH joints
    # pass their own velocities ([SDHL]).
    effort: float = 10.0
    velocity: float = 2.0
    mimic: tuple | None = None  # (leader, multiplier, offset)
    comment: str = ""


@dataclass
class Robot:
    name: str
    root: str
    materials: dict
    links: dict = field(default_factory=dict)
    joints: list = field(default_factory=list)

    def link(self, name: str, visuals=(), inertial: Inertial | None = None) -> str:
        assert name not in self.links, name
        self.links[name] = Link(name, list(visuals), inertial)
        return name

    def revolute(self, name, parent, child, T, axis, lower, upper, comment="", **kw):
        assert lower <= 0.0 <= upper, f"{name}: 0 must lie within [{lower}, {upper}]"
        self.joints.append(
            Joint(
                name, "revolute", parent, child, T, unit(axis), lower, upper, comment=comment, **kw
            )
        )

    def fixed(self, name, parent, child, T, comment=""):
        self.joints.append(Joint(name, "fixed", parent, child, T, comment=comment))


# ---- inertia of simple solids (about their centre) ----


def cylinder_inertial(radius, length, density, com) -> Inertial:
    m = density * math.pi * radius**2 * length
    ixx = m * (3 * radius**2 + length**2) / 12.0
    return Inertial(m, np.asarray(com, float), (ixx, ixx, m * radius**2 / 2.0))


def box_inertial(sx, sy, sz, density, com) -> Inertial:
    m = density * sx * sy * sz
    return Inertial(
        m,
        np.asarray(com, float),
        (m * (sy**2 + sz**2) / 12.0, m * (sx**2 + sz**2) / 12.0, m * (sx**2 + sy**2) / 12.0),
    )


def sphere_inertial(radius, density, com) -> Inertial:
    m = density * 4.0 / 3.0 * math.pi * radius**3
    i = 0.4 * m * radius**2
    return Inertial(m, np.asarray(com, float), (i, i, i))


# ---- mirror image (left hand from right hand) ----

M3 = np.diag([1.0, -1.0, 1.0])  # reflection across the hand's y = 0 plane
M4 = np.diag([1.0, -1.0, 1.0, 1.0])


def mirrored(robot: Robot, name: str) -> Robot:
    """The mirror image of ``robot`` across y = 0 of its frames.

    Every pose T becomes M T M (a proper rigid transform again), every joint axis a becomes
    -M a: for a reflection M, M R_a(q) M = R_{-M a}(q), so the left hand at joint vector q is
    exactly the mirror image of the right hand at the same q, and each joint's positive
    direction means the same anatomical motion on both hands.
    """
    left = Robot(name, robot.root, dict(robot.materials))
    for link in robot.links.values():
        vis = [Visual(v.shape, v.size, M4 @ v.T @ M4, v.material) for v in link.visuals]
        inert = None
        if link.inertial is not None:
            inert = Inertial(link.inertial.mass, M3 @ link.inertial.com, link.inertial.diag)
        left.links[link.name] = Link(link.name, vis, inert)
    for j in robot.joints:
        axis = None if j.axis is None else -M3 @ j.axis
        left.joints.append(
            Joint(
                j.name,
                j.kind,
                j.parent,
                j.child,
                M4 @ j.T @ M4,
                axis,
                j.lower,
                j.upper,
                j.effort,
                j.velocity,
                j.mimic,
                j.comment,
            )
        )
    return left


# ---- URDF text ----


def origin_xml(T: np.ndarray) -> str:
    return f'<origin xyz="{fmt(T[:3, 3])}" rpy="{fmt(rot_to_rpy(T[:3, :3]))}"/>'


def link_xml(link: Link) -> list[str]:
    if not link.visuals and link.inertial is None:
        return [f'  <link name="{link.name}"/>']
    out = [f'  <link name="{link.name}">']
    for v in link.visuals:
        if v.shape == "box":
            geom = f'<box size="{fmt(v.size)}"/>'
        elif v.shape == "cylinder":
            geom = f'<cylinder radius="{fmt([v.size[0]])}" length="{fmt([v.size[1]])}"/>'
        else:
            geom = f'<sphere radius="{fmt([v.size[0]])}"/>'
        out += [
            "    <visual>",
            f"      {origin_xml(v.T)}",
            f"      <geometry>{geom}</geometry>",
            f'      <material name="{v.material}"/>',
            "    </visual>",
        ]
    if link.inertial is not None:
        i = link.inertial
        ixx, iyy, izz = i.diag
        out += [
            "    <inertial>",
            f'      <origin xyz="{fmt(i.com)}" rpy="0 0 0"/>',
            f'      <mass value="{i.mass:.6g}"/>',
            f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>',
            "    </inertial>",
        ]
    out.append("  </link>")
    return out


def joint_xml(j: Joint) -> list[str]:
    out = []
    if j.comment:
        out.append(f"  <!-- {j.comment} -->")
    out += [
        f'  <joint name="{j.name}" type="{j.kind}">',
        f'    <parent link="{j.parent}"/>',
        f'    <child link="{j.child}"/>',
        f"    {origin_xml(j.T)}",
    ]
    if j.kind == "revolute":
        out += [
            f'    <axis xyz="{fmt(j.axis)}"/>',
            f'    <limit lower="{j.lower:.6f}" upper="{j.upper:.6f}" effort="{j.effort:g}" '
            f'velocity="{j.velocity:g}"/>',
        ]
        if j.mimic is not None:
            leader, mult, off = j.mimic
            out.append(f'    <mimic joint="{leader}" multiplier="{mult:g}" offset="{off:g}"/>')
    out.append("  </joint>")
    return out


def to_urdf(robot: Robot, header: str) -> str:
    """URDF text, written depth-first from the root (file order = Pinocchio order)."""
    lines = ['<?xml version="1.0"?>', f"<!-- {header.strip()} -->", f'<robot name="{robot.name}">']
    for mname, rgba in robot.materials.items():
        lines.append(f'  <material name="{mname}"><color rgba="{fmt(rgba, 3)}"/></material>')
    children: dict[str, list[Joint]] = {}
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j)

    def walk(link_name: str) -> None:
        lines.extend(link_xml(robot.links[link_name]))
        kids = children.get(link_name, [])
        # file order must equal the name order Pinocchio uses (see module docstring)
        assert [k.name for k in kids] == sorted(k.name for k in kids), (
            link_name,
            [k.name for k in kids],
        )
        for j in kids:
            lines.extend(joint_xml(j))
            walk(j.child)

    walk(robot.root)
    assert len([ln for ln in lines if ln.startswith("  <link ")]) == len(robot.links), (
        "unreachable links"
    )
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


# ---- MJCF text (the same model for MuJoCo) ----


def mjcf_pos(T: np.ndarray) -> str:
    """`` pos="x y z"`` of a pose (m), or nothing at the origin (MJCF's default)."""
    xyz = fmt(T[:3, 3])
    return "" if xyz == "0 0 0" else f' pos="{xyz}"'


def mjcf_euler(T: np.ndarray) -> str:
    """`` euler="r p y"`` with the URDF's printed roll-pitch-yaw, or nothing for no rotation.

    The file sets ``eulerseq="XYZ"`` (rotations about the fixed axes x, then y, then z), which
    is URDF's R = Rz(yaw) Ry(pitch) Rx(roll), and ``angle="radian"``.
    """
    rpy = fmt(rot_to_rpy(T[:3, :3]))
    return "" if rpy == "0 0 0" else f' euler="{rpy}"'


def is_site(robot: Robot, link: Link, parent_joint: Joint | None) -> bool:
    """A leaf frame without shapes or mass on a fixed joint (a fingertip) becomes a site."""
    return (
        parent_joint is not None
        and parent_joint.kind == "fixed"
        and not link.visuals
        and link.inertial is None
        and not any(j.parent == link.name for j in robot.joints)
    )


def to_mjcf(robot: Robot, header: str, joint_classes: dict[str, tuple[float, float]]) -> str:
    """MJCF text of ``robot``: the same bodies, joints, frames, shapes and inertias as
    :func:`to_urdf`, written with the same printed numbers (so both files hold the same model).

    Every link is a body; a leaf frame without shapes or mass (a fingertip) is a ``<site>``
    instead. A revolute joint is a hinge in its child body; a mimic joint becomes an
    ``<equality><joint>`` (follower = offset + multiplier * leader). Default classes hold the
    shared settings: class ``robot.name`` (the root's ``childclass``) makes every geom visual
    only (``contype`` = ``conaffinity`` = 0: the URDFs have no collision elements) and sets the
    joints' effort limit (``actuatorfrcrange``, N m) and hinge type; one class per joint range
    of ``joint_classes`` (rad); one class per material. Velocity limits have no MJCF attribute
    and are left out. Lengths are metres, angles radians (``angle="radian"``).
    """
    efforts = [j.effort for j in robot.joints if j.kind == "revolute"]
    effort = max(set(efforts), key=efforts.count)
    lines = [
        f"<!-- {header.strip()} -->",
        f'<mujoco model="{robot.name}">',
        '  <compiler angle="radian" eulerseq="XYZ" autolimits="true"/>',
        "",
        "  <default>",
        f'    <default class="{robot.name}">',
        f'      <joint type="hinge" actuatorfrcrange="{fmt([-effort, effort])}"/>',
        '      <geom contype="0" conaffinity="0" group="1"/>',
    ]
    for cname, (lower, upper) in joint_classes.items():
        lines.append(
            f'      <default class="{cname}"><joint range="{fmt([lower, upper])}"/></default>'
        )
    for mname in robot.materials:
        lines.append(f'      <default class="{mname}"><geom material="{mname}"/></default>')
    lines += ["    </default>", "  </default>", "", "  <asset>"]
    for mname, rgba in robot.materials.items():
        lines.append(f'    <material name="{mname}" rgba="{fmt(rgba, 3)}"/>')
    lines += ["  </asset>", "", "  <worldbody>"]
    children: dict[str, list[Joint]] = {}
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j)

    def joint_line(j: Joint, pad: str) -> str:
        cname = next((c for c, r in joint_classes.items() if r == (j.lower, j.upper)), None)
        attrs = f' class="{cname}"' if cname else f' range="{fmt([j.lower, j.upper])}"'
        if j.effort != effort:
            attrs += f' actuatorfrcrange="{fmt([-j.effort, j.effort])}"'
        return f'{pad}<joint name="{j.name}"{attrs} axis="{fmt(j.axis)}"/>'

    def geom_line(v: Visual, pad: str) -> str:
        if v.shape == "box":
            shape = f'type="box" size="{fmt(np.asarray(v.size) / 2.0, 9)}"'
        elif v.shape == "cylinder":
            shape = f'type="cylinder" size="{fmt([v.size[0], v.size[1] / 2.0], 9)}"'
        else:
            shape = f'type="sphere" size="{fmt([v.size[0]])}"'
        return f'{pad}<geom class="{v.material}" {shape}{mjcf_pos(v.T)}{mjcf_euler(v.T)}/>'

    def body(link_name: str, parent_joint: Joint | None, depth: int) -> None:
        pad = "  " * depth
        link = robot.links[link_name]
        if parent_joint is not None and parent_joint.comment:
            lines.append(f"{pad}<!-- {parent_joint.comment} -->")
        if is_site(robot, link, parent_joint):
            assert parent_joint is not None
            T = parent_joint.T
            lines.append(f'{pad}<site name="{link_name}"{mjcf_pos(T)}{mjcf_euler(T)}/>')
            return
        if parent_joint is None:
            lines.append(f'{pad}<body name="{link_name}" childclass="{robot.name}">')
        else:
            T = parent_joint.T
            lines.append(f'{pad}<body name="{link_name}"{mjcf_pos(T)}{mjcf_euler(T)}>')
        inner = pad + "  "
        if link.inertial is not None:
            i = link.inertial
            lines.append(
                f'{inner}<inertial pos="{fmt(i.com)}" mass="{i.mass:.6g}" '
                f'diaginertia="{" ".join(f"{d:.6g}" for d in i.diag)}"/>'
            )
        if parent_joint is not None and parent_joint.kind == "revolute":
            lines.append(joint_line(parent_joint, inner))
        lines.extend(geom_line(v, inner) for v in link.visuals)
        for j in children.get(link_name, []):
            body(j.child, j, depth + 1)
        lines.append(f"{pad}</body>")

    body(robot.root, None, 2)
    lines += ["  </worldbody>"]
    mimics = [j for j in robot.joints if j.mimic is not None]
    if mimics:
        lines += ["", "  <equality>"]
        for j in mimics:
            leader, mult, off = j.mimic
            lines.append(
                f'    <joint joint1="{j.name}" joint2="{leader}" polycoef="{off:g} {mult:g} 0 0 0"/>'
            )
        lines.append("  </equality>")
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


# ========================================================================================
# Human hand (right)
# ========================================================================================

# Joint set: the CyberGlove's 22 sensors ([TAMS]; the paper's operator wore a CyberGlove, [P]
# section IV-A): thumb rotation, MCP, IP, abduction; MCP, PIP, DIP of four fingers; three
# abductions *between* neighbouring fingers; palm arch; wrist pitch and yaw.  The model spreads
# the three relative abductions as four per-finger abductions about the middle finger, hence
# 23 joints (chosen by us: a kinematic chain needs each finger's own abduction).

SKIN = "skin"
SKIN_RGBA = (0.87, 0.70, 0.58, 1.0)  # display colour, chosen by us
# kg/m^3: chosen by us (about that of water), only so that every link has a valid inertia;
# nothing here uses the masses.
FLESH_DENSITY = 1100.0

# Bone lengths, mm: [BK] (mean adult lengths from hand radiographs).  The finger metacarpals
# are not links here (the four finger metacarpals are one rigid palm box), the thumb's is.
BONES_MM = {
    #          metacarpal, proximal, middle, distal
    "thumb": (46.2, 31.6, None, 21.7),
    "index": (68.1, 39.8, 22.4, 15.8),
    "middle": (64.6, 44.6, 26.3, 17.4),
    "ring": (58.0, 41.4, 25.7, 17.3),
    "pinkie": (53.7, 32.6, 18.1, 16.0),  # "little" in the source
}

# Thumb CMC and finger MCP positions, m: [UA], the ``position`` of each finger / thumb macro in
# model/human_hand.urdf.xacro (0.02475, 0.02175, -0.02225 and -0.04175 there, rounded here to
# 0.1 mm).  Its palm frame has +x toward the thumb, +z distal and (as we take it) +y toward the
# back of the hand; converted to ours: ours_x = -ua_y, ours_y = ua_x, ours_z = ua_z.
UA_BASES = {
    "thumb": (0.0248, -0.0125, 0.0125),  # thumb CMC
    "index": (0.0218, -0.002, 0.099),
    "middle": (-0.002, 0.0015, 0.0955),
    "ring": (-0.0223, 0.001, 0.090),
    "pinkie": (-0.0418, -0.003, 0.079),  # "little"
}


def ua_to_hand(p) -> np.ndarray:
    ux, uy, uz = p
    return np.array([-uy, ux, uz])


BASES = {k: ua_to_hand(v) for k, v in UA_BASES.items()}

# Finger phalanx radii, m: chosen by us to look like an adult hand (17.8 mm across the middle
# finger's proximal phalanx), tapering toward the tip; they shape only the look and the
# inertias, never the kinematics.
FINGER_RADIUS = {"index": 0.0085, "middle": 0.0089, "ring": 0.0082, "pinkie": 0.0072}
TAPER = (1.0, 0.92, 0.85)  # proximal, middle, distal; chosen by us

# Ranges, degrees, from [SR] (the CyberGlove calibration of one right-hand glove: each
# sensor's calibrated end points) and the clinical normal ranges of motion of [E] / [GP], cut by
# us where said so that the model's sign conventions hold and 0 (the flat, relaxed model pose)
# is inside every range.  All of them cover the functional flexion postures of [H] (MCP 61,
# PIP 60, DIP 39; thumb MCP 21, IP 18 deg).
R_WRIST_PITCH = (-30.0, 40.0)  # [SR] G_WristPitch -30..40; + = flexion (palm side), - = extension
R_WRIST_YAW = (-30.0, 10.0)  # [SR] G_WristYaw -30..10; + = radial (toward the thumb), - = ulnar.
#   (the larger side is the ulnar one, as clinically: radial 20 / ulnar 35 [E])
R_THUMB_ROTATE = (-30.0, 60.0)  # +60: [SR] G_ThumbRotate -60..60, + toward opposition.  -30:
#   chosen by us: the zero pose is already a flat (un-opposed) thumb, so only 30 deg of further
#   reposition (behind the palm) is allowed
R_THUMB_ABD = (-40.0, 50.0)  # +50: [SR] G_ThumbAb 0..50, measured from the thumb lying against
#   the index.  -40: chosen by us: our zero thumb is already 40 deg away from the index (see
#   THUMB_ZERO_SPLAY), so -40 brings it back alongside the index and +50 opens the web to
#   ~90 deg (an "L")
R_THUMB_MCP = (
    -10.0,
    55.0,
)  # [E] thumb MCP hyperextension 10 / flexion 55 ([SR] G_ThumbMPJ -30..30 is narrower)
R_THUMB_IP = (-15.0, 80.0)  # [E] thumb IP hyperextension 15 / flexion 80 ([SR] G_ThumbIJ 0..90)
R_FINGER_ABD = (-15.0, 20.0)  # +20: MCP abduction about 20 deg [GP]; + = away from the middle
#   finger.  -15 (toward it): chosen by us, the neighbouring finger is in the way
R_MIDDLE_ABD = (-10.0, 10.0)  # chosen by us: the middle finger is the centre line; small play
R_MCP = (-20.0, 90.0)  # +90: [E] (and [SR] 0..90).  [E] allows up to 45 of hyperextension,
#   limited to 20 by us: enough for a flat, slightly bent-back hand
R_PIP = (0.0, 100.0)  # [E] finger PIP extension 0 / flexion 100
R_DIP = (0.0, 80.0)  # [E] finger DIP extension 0 / flexion 80 ([SR] 0..90)
R_PALM_ARCH = (0.0, 40.0)  # [SR] G_PalmArch 0..40

# Thumb at the zero pose: chosen by us to look like a relaxed open hand: the thumb points 40 deg
# away from the index direction (+z) toward +y, tilted 15 deg out of the palm plane toward +x.
THUMB_ZERO_SPLAY = 40.0 * DEG
THUMB_ZERO_TILT = 15.0 * DEG

# Palm arch: chosen by us: axis along +z through the ring/pinkie metacarpal boundary, halfway
# between the ring MCP (y = -0.0223) and the pinkie MCP (y = -0.0418) of UA_BASES, near the
# carpals (z = 20 mm).
PALM_ARCH_ORIGIN = np.array([0.0, -0.032, 0.020])


def deg_range(r):
    return r[0] * DEG, r[1] * DEG


def segment(
    robot: Robot, name: str, length: float, radius: float, ball_at_end: bool = False
) -> str:
    """A phalanx link: cylinder along +z from the joint to ``length``, a joint ball at 0.

    The ball radii (5 % over the segment's, the knuckle balls 10 % over) are chosen by us, for
    the look only.
    """
    vis = [
        Visual("cylinder", (radius, length), tf((0, 0, length / 2)), SKIN),
        Visual("sphere", (radius * 1.05,), tf(), SKIN),
    ]
    if ball_at_end:
        vis.append(Visual("sphere", (radius,), tf((0, 0, length)), SKIN))
    return robot.link(
        name, vis, cylinder_inertial(radius, length, FLESH_DENSITY, (0, 0, length / 2))
    )


def small_ball(robot: Robot, name: str, radius: float) -> str:
    return robot.link(
        name,
        [Visual("sphere", (radius,), tf(), SKIN)],
        sphere_inertial(radius, FLESH_DENSITY, (0, 0, 0)),
    )


def human_finger(
    robot: Robot, parent: str, finger: str, mount_joint: str, base_xyz, abd_axis, abd_range
):
    """Abduction about the palm normal, then MCP / PIP / DIP flexion about the finger's y axis.

    Flexion axis +y: a positive rotation about +y turns the finger's +z toward +x (palm side).
    """
    _, prox, mid, dist = (b * MM for b in BONES_MM[finger])
    r = FINGER_RADIUS[finger]
    robot.link(f"{finger}_base")  # the mount point at the MCP (no geometry)
    robot.fixed(
        mount_joint,
        parent,
        f"{finger}_base",
        tf(base_xyz),
        comment=f"{finger} MCP position (ubi-agni/human_hand, converted)",
    )
    small_ball(robot, f"{finger}_knuckle", r * 1.1)
    robot.revolute(
        f"{finger}_abduction",
        f"{finger}_base",
        f"{finger}_knuckle",
        tf(),
        abd_axis,
        *deg_range(abd_range),
        comment=f"{finger} abduction; + = away from the middle finger",
    )
    segment(robot, f"{finger}_proximal", prox, r * TAPER[0])
    robot.revolute(
        f"{finger}_mcp",
        f"{finger}_knuckle",
        f"{finger}_proximal",
        tf(),
        (0, 1, 0),
        *deg_range(R_MCP),
        comment=f"{finger} MCP flexion; + closes toward +x",
    )
    segment(robot, f"{finger}_middle", mid, r * TAPER[1])
    robot.revolute(
        f"{finger}_pip",
        f"{finger}_proximal",
        f"{finger}_middle",
        tf((0, 0, prox)),
        (0, 1, 0),
        *deg_range(R_PIP),
        comment=f"{finger} PIP flexion",
    )
    segment(robot, f"{finger}_distal", dist, r * TAPER[2], ball_at_end=True)
    robot.revolute(
        f"{finger}_dip",
        f"{finger}_middle",
        f"{finger}_distal",
        tf((0, 0, mid)),
        (0, 1, 0),
        *deg_range(R_DIP),
        comment=f"{finger} DIP flexion",
    )
    robot.link(f"{finger}_tip")
    robot.fixed(
        f"{finger}_tip_joint",
        f"{finger}_distal",
        f"{finger}_tip",
        tf((0, 0, dist)),
        comment=f"{finger} fingertip frame, end of the distal phalanx",
    )


def thumb_frames():
    """Directions (palm frame) that define the thumb chain at the zero pose.

    d0      along the thumb (metacarpal and phalanges are straight at zero)
    pad     the direction the thumb pad faces = the direction thumb flexion moves the tip
    returns the thumb base rotation R0 = [pad, d0 x pad, d0] and the rotate / abduction axes
    """
    z, x = np.array([0.0, 0, 1]), np.array([1.0, 0, 0])
    d0 = np.array(
        [
            math.sin(THUMB_ZERO_TILT),
            math.cos(THUMB_ZERO_TILT) * math.sin(THUMB_ZERO_SPLAY),
            math.cos(THUMB_ZERO_TILT) * math.cos(THUMB_ZERO_SPLAY),
        ]
    )
    # w: perpendicular to d0, pointing away from the index direction (+z): opening the web
    w = unit((d0 @ z) * d0 - z)
    # pad of a relaxed flat thumb (chosen by us): facing half toward the index side (-w), half
    # toward the palm side (+x), so MCP/IP flexion sweeps the tip across the palm toward the
    # fingers
    pad = -w + x
    pad = unit(pad - (pad @ d0) * d0)
    R0 = np.column_stack([pad, np.cross(d0, pad), d0])
    # thumb_abduction: rotating about a moves d0 along a x d0; with a = d0 x w that is +w
    a_abd = np.cross(d0, w)
    # thumb_rotate (opposition): chosen by us, about an axis between the metacarpal and the
    # palm's long axis (bisector of d0 and +z, about 20 deg from the metacarpal).  Rotating
    # about +bisector swings the thumb tip along bisector x d0, which points to -x (behind the
    # palm); the opposition direction is the reverse: the thumb swings in front of the palm
    # (+x) and its pad turns to face the palm and fingers.  So the axis is -bisector.
    a_rot = -unit(d0 + z)
    assert np.cross(a_rot, d0)[0] > 0.0  # + rotation moves the thumb tip toward +x
    return d0, R0, a_rot, a_abd


def make_human_right() -> Robot:
    robot = Robot("human_right", "forearm", {SKIN: SKIN_RGBA})

    # forearm (root) and the two wrist joints, both at the wrist centre (the palm frame origin).
    # Chosen by us (a display stub): forearm radius 28 mm, 100 mm long, ending 10 mm before the
    # wrist centre; wrist ball radius 20 mm.
    robot.link(
        "forearm",
        [Visual("cylinder", (0.028, 0.10), tf((0, 0, -0.06)), SKIN)],
        cylinder_inertial(0.028, 0.10, FLESH_DENSITY, (0, 0, -0.06)),
    )
    small_ball(robot, "wrist", 0.02)
    # + rotation about +y turns the hand's +z toward +x (the palm side): flexion
    robot.revolute(
        "wrist_pitch",
        "forearm",
        "wrist",
        tf(),
        (0, 1, 0),
        *deg_range(R_WRIST_PITCH),
        comment="wrist flexion (+) / extension (-), CyberGlove wrist_pitch -30..40 deg",
    )
    # + rotation about -x turns +z toward +y (the thumb side): radial deviation
    # chosen by us: a box over the index..ring metacarpals (MCPs at y = +21.8..-22.3 mm plus a
    # finger radius each side) reaching from the wrist to the MCP line (z = 90..99 mm)
    palm_size = (0.026, 0.066, 0.090)  # thickness (x), width (y, index..ring), length (z)
    palm_centre = (0.0, 0.0, 0.050)
    robot.link(
        "palm",
        [Visual("box", palm_size, tf(palm_centre), SKIN)],
        box_inertial(*palm_size, FLESH_DENSITY, palm_centre),
    )
    robot.revolute(
        "wrist_yaw",
        "wrist",
        "palm",
        tf(),
        (-1, 0, 0),
        *deg_range(R_WRIST_YAW),
        comment="wrist radial (+, toward the thumb) / ulnar (-) deviation, CyberGlove -30..10 deg",
    )

    # ---- thumb (mount a) ----
    meta, prox, _, dist = (b * MM if b else None for b in BONES_MM["thumb"])
    _, R0, a_rot, a_abd = thumb_frames()
    robot.link("thumb_base")
    robot.fixed(
        "palm_mount_a_thumb",
        "palm",
        "thumb_base",
        tf(BASES["thumb"], R0),
        comment="thumb CMC (ubi-agni/human_hand, converted); z along the zero-pose thumb, x = pad",
    )
    # thumb radii chosen by us (look and inertias only): CMC ball 12 mm, metacarpal 11.5 mm,
    # proximal 10 mm, distal 9.5 mm
    small_ball(robot, "thumb_cmc", 0.012)
    robot.revolute(
        "thumb_rotate",
        "thumb_base",
        "thumb_cmc",
        tf(),
        R0.T @ a_rot,
        *deg_range(R_THUMB_ROTATE),
        comment="thumb rotation; + = toward opposition (thumb swings in front of the palm)",
    )
    segment(robot, "thumb_metacarpal", meta, 0.0115)
    robot.revolute(
        "thumb_abduction",
        "thumb_cmc",
        "thumb_metacarpal",
        tf(),
        R0.T @ a_abd,
        *deg_range(R_THUMB_ABD),
        comment="thumb abduction; + = away from the index (opens the web)",
    )
    segment(robot, "thumb_proximal", prox, 0.0100)
    robot.revolute(
        "thumb_mcp",
        "thumb_metacarpal",
        "thumb_proximal",
        tf((0, 0, meta)),
        (0, 1, 0),
        *deg_range(R_THUMB_MCP),
        comment="thumb MCP flexion; + moves the tip toward the pad side",
    )
    segment(robot, "thumb_distal", dist, 0.0095, ball_at_end=True)
    robot.revolute(
        "thumb_ip",
        "thumb_proximal",
        "thumb_distal",
        tf((0, 0, prox)),
        (0, 1, 0),
        *deg_range(R_THUMB_IP),
        comment="thumb IP flexion",
    )
    robot.link("thumb_tip")
    robot.fixed(
        "thumb_tip_joint",
        "thumb_distal",
        "thumb_tip",
        tf((0, 0, dist)),
        comment="thumb fingertip frame",
    )

    # ---- fingers (mounts b, c, d) ----
    # abduction axis: + rotation about -x turns +z toward +y, about +x toward -y
    human_finger(
        robot, "palm", "index", "palm_mount_b_index", BASES["index"], (-1, 0, 0), R_FINGER_ABD
    )  # + toward the thumb
    human_finger(
        robot, "palm", "middle", "palm_mount_c_middle", BASES["middle"], (-1, 0, 0), R_MIDDLE_ABD
    )  # + toward the index
    human_finger(
        robot, "palm", "ring", "palm_mount_d_ring", BASES["ring"], (1, 0, 0), R_FINGER_ABD
    )  # + toward the pinkie

    # ---- palm arch + pinkie (mount e) ----
    robot.link("palm_arch_base")
    robot.fixed(
        "palm_mount_e_arch",
        "palm",
        "palm_arch_base",
        tf(PALM_ARCH_ORIGIN),
        comment="palm arch axis at the ring/pinkie metacarpal boundary",
    )
    # the ulnar (hypothenar) strip of the palm rides on the arch joint; its size is chosen by us
    # to fill the palm from the ring/pinkie boundary to the pinkie side
    ulnar_size = (0.024, 0.020, 0.068)
    ulnar_centre = (0.0, -0.010, 0.027)  # in the arch frame: palm y -0.052..-0.032, z 0.013..0.081
    robot.link(
        "palm_ulnar",
        [Visual("box", ulnar_size, tf(ulnar_centre), SKIN)],
        box_inertial(*ulnar_size, FLESH_DENSITY, ulnar_centre),
    )
    # + rotation about +z moves points at -y (the pinkie side) toward +x: cupping
    robot.revolute(
        "palm_arch",
        "palm_arch_base",
        "palm_ulnar",
        tf(),
        (0, 0, 1),
        *deg_range(R_PALM_ARCH),
        comment="palm arch; + cups the ulnar side (pinkie base toward +x)",
    )
    human_finger(
        robot,
        "palm_ulnar",
        "pinkie",
        "arch_mount_pinkie",
        BASES["pinkie"] - PALM_ARCH_ORIGIN,
        (1, 0, 0),
        R_FINGER_ABD,
    )  # + away from the middle finger (-y)
    return robot


# ========================================================================================
# SDH-like hands
# ========================================================================================

# The paper's hand is "a custom-built robotic hand with kinematics similar to the Schunk SDH":
# a thumb and two opposing fingers, two links each, the two fingers adducting independently
# ([P] section IV-A).  The paper gives no dimensions, so both SDH-like models use the Schunk
# SDH's (chosen by us, following that sentence): [IPA] (the SDH description in
# schunk_description) and [SDHL] (SCHUNK's own SDH library).

# display colours, chosen by us
METAL = "sdh_grey"
METAL_RGBA = (0.62, 0.63, 0.66, 1.0)
DARK = "sdh_dark"
DARK_RGBA = (0.25, 0.25, 0.28, 1.0)

# SDH palm coordinates (X, Y) of [IPA] are mapped to ours by a -90 deg turn about z,
# ours_x = SDH_Y, ours_y = -SDH_X, so the thumb (SDH X = -38.1 mm) lands on +y.
SDH_BASE_HEIGHT = 74.5 * MM  # [IPA]: knuckle and thumb base joints at z = 0.0745
SDH_BASES = {
    "f0": np.array([0.0, 38.1 * MM, SDH_BASE_HEIGHT]),  # thumb, [IPA] SDH (-38.11, 0); 66/sqrt 3
    "f1": np.array(
        [33.0 * MM, -19.05 * MM, SDH_BASE_HEIGHT]
    ),  # [IPA] SDH (19.05, +33): its finger 1, the one on the knuckle joint (see below)
    "f2": np.array([-33.0 * MM, -19.05 * MM, SDH_BASE_HEIGHT]),  # [IPA] SDH (19.05, -33)
}  # equilateral triangle, side 66 mm ([SDHL] d = 66), circumradius 66 / sqrt(3) = 38.1 mm
# Which opposing finger is the paper's f1 the paper does not say: chosen by us to follow
# [IPA], whose finger 1 (links finger_11..13, on knuckle_joint) is the one at SDH +Y.
SDH_PROX_OFFSET = 16.5 * MM  # [IPA] finger_12_joint at z = 0.0165 ([SDHL] has h = 17.0 mm)
SDH_PROX_LEN = 86.5 * MM  # proximal link: [SDHL] l1 = 86.5 ([IPA] finger_13_joint z = 0.0865)
SDH_DIST_LEN = 68.5 * MM  # distal link, to the fingertip: [SDHL] l2 = 68.5
SDH_FLEX = (-90.0 * DEG, 90.0 * DEG)  # [SDHL] angle limits -90..90 ([IPA] +-1.5708 rad)
# base rotation 0..90 deg: [SDHL] axis 0 limits 0..90 ([IPA] knuckle 0..1.5708 rad);
# 0 = fingers 1, 2 parallel, facing the thumb
SDH_ROT = (0.0, 90.0 * DEG)
SDH_FLEX_VEL = 100.0 * DEG  # [SDHL] default maximum velocity 100 deg/s
SDH_ROT_VEL = 80.0 * DEG  # [SDHL] default maximum velocity of axis 0 (base rotation) 80 deg/s

# Sense of the base rotation.  On the real SDH a positive knuckle angle turns fingers 1 and 2
# about their own vertical axes so that their closing directions converge: at 60 deg all three
# fingers close toward the palm centre (three-finger "centrical" grasp), at 90 deg fingers 1
# and 2 face each other (as [SDHL]'s fingertip kinematics, cSDH::_GetFingerXYZ, give it).
# True reproduces that.  False turns them the other way (closing directions diverge, so flexed
# fingertips move apart as the angle grows).
SDH_ROTATION_CONVERGES = True

# Palm: a cylinder from the palm base (z = 0) up to the finger bases; its 52 mm radius is
# chosen by us (a display shape around the 38.1 mm base circle).  Masses: chosen by us, only so
# that every link has a valid inertia (nothing here uses them): 1.2 kg palm and per finger
# 0.05 + 0.12 + 0.08 kg (base, proximal, distal), 1.95 kg in all, the SDH mass public SDH
# descriptions are tuned to (not checked against SCHUNK's datasheet).
SDH_PALM_RADIUS = 0.052
# visual hinge cylinders lie along the flexion axis (x): 90 deg about y turns a cylinder's z onto x
HINGE_R = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
SDH_PALM_MASS = 1.2


def box_with_mass(sx, sy, sz, mass, com) -> Inertial:
    return box_inertial(sx, sy, sz, mass / (sx * sy * sz), com)


def cyl_with_mass(r, length, mass, com) -> Inertial:
    return cylinder_inertial(r, length, mass / (math.pi * r * r * length), com)


def sdh_finger(
    robot: Robot, finger: str, mount: str, base_joint: str | None, base_axis, mimic=None
) -> None:
    """One SDH finger: [base rotation about z], proximal and distal flexion, fingertip frame.

    Link frames keep the palm's orientation at the zero pose (fingers straight along +z).
    Flexion closes toward the hand's centre: the thumb (at +y) toward -y (axis +x), fingers 1
    and 2 (at -y) toward +y (axis -x); a positive rotation about +x turns +z toward -y.

    Link shapes and masses are chosen by us (look and valid inertias only; see the palm
    comment for the masses): base cylinder radius 17 mm, proximal box 22 x 26 mm, distal box
    20 x 24 mm ending in a 10 mm tip ball, hinge cylinders along the flexion axes.
    """
    flex_axis = (1, 0, 0) if finger == "f0" else (-1, 0, 0)
    base_len = SDH_PROX_OFFSET
    robot.link(f"{finger}_mount")
    robot.fixed(
        f"palm_mount_{mount}_{finger}",
        "palm",
        f"{finger}_mount",
        tf(SDH_BASES[finger]),
        comment=f"{finger} base on the 66 mm triangle, 74.5 mm above the palm base",
    )
    robot.link(
        f"{finger}_base",
        [Visual("cylinder", (0.017, base_len), tf((0, 0, base_len / 2)), DARK)],
        cyl_with_mass(0.017, base_len, 0.05, (0, 0, base_len / 2)),
    )
    if base_joint is None:
        robot.fixed(
            f"{finger}_base_joint",
            f"{finger}_mount",
            f"{finger}_base",
            tf(),
            comment="the thumb has no base rotation",
        )
    else:
        robot.revolute(
            base_joint,
            f"{finger}_mount",
            f"{finger}_base",
            tf(),
            base_axis,
            *SDH_ROT,
            velocity=SDH_ROT_VEL,
            mimic=mimic,
            comment=f"{finger} base rotation about the approach axis; + spreads (see SDH_ROTATION_CONVERGES)",
        )
    px, py = 0.022, 0.026  # proximal link cross-section, m
    robot.link(
        f"{finger}_proximal",
        [
            Visual("box", (px, py, SDH_PROX_LEN), tf((0, 0, SDH_PROX_LEN / 2)), METAL),
            Visual("cylinder", (0.011, px + 0.004), tf(R=HINGE_R), DARK),
        ],
        box_with_mass(px, py, SDH_PROX_LEN, 0.12, (0, 0, SDH_PROX_LEN / 2)),
    )
    robot.revolute(
        f"{finger}_prox",
        f"{finger}_base",
        f"{finger}_proximal",
        tf((0, 0, base_len)),
        flex_axis,
        *SDH_FLEX,
        velocity=SDH_FLEX_VEL,
        comment=f"{finger} proximal flexion; + closes toward the hand's centre",
    )
    dx, dy = 0.020, 0.024
    robot.link(
        f"{finger}_distal",
        [
            Visual(
                "box", (dx, dy, SDH_DIST_LEN - 0.010), tf((0, 0, (SDH_DIST_LEN - 0.010) / 2)), METAL
            ),
            Visual("sphere", (0.010,), tf((0, 0, SDH_DIST_LEN - 0.010)), METAL),
            Visual("cylinder", (0.010, dx + 0.004), tf(R=HINGE_R), DARK),
        ],
        box_with_mass(dx, dy, SDH_DIST_LEN, 0.08, (0, 0, SDH_DIST_LEN / 2)),
    )
    robot.revolute(
        f"{finger}_dist",
        f"{finger}_proximal",
        f"{finger}_distal",
        tf((0, 0, SDH_PROX_LEN)),
        flex_axis,
        *SDH_FLEX,
        velocity=SDH_FLEX_VEL,
        comment=f"{finger} distal flexion; + curls toward the hand's centre",
    )
    robot.link(f"{finger}_tip")
    robot.fixed(
        f"{finger}_tip_joint",
        f"{finger}_distal",
        f"{finger}_tip",
        tf((0, 0, SDH_DIST_LEN)),
        comment=f"{finger} fingertip frame, end of the distal link",
    )


def sdh_palm(robot: Robot) -> None:
    robot.link("base_link")
    h = SDH_BASE_HEIGHT
    robot.link(
        "palm",
        [Visual("cylinder", (SDH_PALM_RADIUS, h), tf((0, 0, h / 2)), METAL)],
        cyl_with_mass(SDH_PALM_RADIUS, h, SDH_PALM_MASS, (0, 0, h / 2)),
    )
    robot.fixed(
        "base_to_palm",
        "base_link",
        "palm",
        tf(),
        comment="palm = hand frame: origin at the palm base centre, +z approach, +y toward the thumb",
    )


def rotation_axes():
    """Base-rotation axes of fingers 1 (+x side) and 2 (-x side), mirrored so + spreads both.

    At zero, fingers 1 and 2 close toward +y.  A + rotation about +z turns +y toward -x.
    Converging (real SDH): finger 1 (at +x) must close toward -x -> axis +z; finger 2 -> -z.
    """
    s = 1.0 if SDH_ROTATION_CONVERGES else -1.0
    return (0.0, 0.0, s), (0.0, 0.0, -s)


def make_sdh8() -> Robot:
    """Paper's 8-DOF hand: f0_prox, f0_dist, f1_ad, f1_prox, f1_dist, f2_ad, f2_prox, f2_dist.

    The joint order is the paper's joint vector j ([P] section III-A-2).
    """
    robot = Robot("sdh8", "base_link", {METAL: METAL_RGBA, DARK: DARK_RGBA})
    sdh_palm(robot)
    ax1, ax2 = rotation_axes()
    sdh_finger(robot, "f0", "a", None, None)
    sdh_finger(robot, "f1", "b", "f1_ad", ax1)
    sdh_finger(robot, "f2", "c", "f2_ad", ax2)
    return robot


def make_sdh() -> Robot:
    """Real 7-DOF SDH: knuckle, f1_prox, f1_dist, f0_prox, f0_dist, [f2_ad = mimic], f2_prox, f2_dist.

    As in [IPA]: finger 2's base rotation mimics the knuckle (multiplier 1) about a mirrored axis.
    """
    robot = Robot("sdh", "base_link", {METAL: METAL_RGBA, DARK: DARK_RGBA})
    sdh_palm(robot)
    ax1, ax2 = rotation_axes()
    sdh_finger(robot, "f1", "a", "knuckle", ax1)
    sdh_finger(robot, "f0", "b", None, None)
    sdh_finger(robot, "f2", "c", "f2_ad", ax2, mimic=("knuckle", 1.0, 0.0))
    return robot


# ========================================================================================

README = """\
# Hand URDFs

The `*.urdf` files here and `sdh8.xml` (the `sdh8` model as MJCF, MuJoCo's XML format) are
generated by `scripts/make_urdfs.py`, and so is this README: do not edit them by hand; change
the script and regenerate with `python scripts/make_urdfs.py` (`--check` compares instead of
writing, `--output-dir DIR` writes elsewhere). `pytest tests/` checks that the committed files
are exactly what the script writes (`tests/model/test_urdf_generation.py`).

All hands share one palm frame (link `palm`): origin at the wrist (human: wrist joint centre;
SDH-like: centre of the palm base), +z toward the middle finger / along the open fingers, +y
toward the thumb on a right hand (away from it on a left hand), +x = y x z out of the palm face.
Geometry is simple boxes, cylinders and spheres with small, valid inertias (so MuJoCo compiles
them); there are no collision elements (in `sdh8.xml`: every geom has `contype` and
`conaffinity` 0).

## Models and licences

| hand | URDF | licence | where it comes from |
|---|---|---|---|
| `human` | `urdf/human_right.urdf` | Apache-2.0 (this project's licence, `pyproject.toml`) | generated here; numbers below |
| `human_left` | `urdf/human_left.urdf` | Apache-2.0 (this project's licence) | generated here: the mirror image of `human_right.urdf` |
| `sdh8` | `urdf/sdh8.urdf` | Apache-2.0 (this project's licence) | generated here; numbers below |
| `sdh` | `urdf/sdh.urdf` | Apache-2.0 (this project's licence) | generated here; numbers below |
| `sdh8` (MJCF) | `urdf/sdh8.xml` | Apache-2.0 (this project's licence) | generated here: the model of `sdh8.urdf` as MJCF, from the same parameters |
| `allegro`, `allegro_left` | `allegro_hand_description/urdf/allegro_{right,left}_hand.urdf` | BSD | example-robot-data; upstream Wonikrobotics-git/allegro_hand_linux_v4, `ros_source/src/allegro_hand_description` |
| `dex3`, `dex3_left` | `g1_description/urdf/g1_29dof_with_hand_rev_1_0.urdf` (the sub-trees below `{right,left}_hand_palm_link`) | BSD-3-Clause | example-robot-data; upstream unitreerobotics/unitree_ros, `robots/g1_description` |
| `panda_hand` | `panda_description/urdf/panda.urdf` (the sub-tree below `panda_hand`) | Apache-2.0 (its `LICENSE` ships beside it) | example-robot-data; upstream frankaemika/franka_ros, `franka_description` |
| `ur5` | `ur_description/urdf/ur5_robot.urdf` | BSD | example-robot-data; upstream ros-industrial/universal_robot, `ur_description` |

The example-robot-data models are not copied into this repository: they are read at run time
from the installed `example-robot-data` package (version 6.0.0 on PyPI; a dependency in
`pyproject.toml`), under its `share/example-robot-data/robots/`. Their licences are the ones that
each robot folder's `README.md` in that package states for its upstream (`BSD` without a clause
count for the Allegro and the UR5). example-robot-data's own `LICENSE` file is the BSD 2-Clause
text (copyright LAAS-CNRS, University of Edinburgh, INRIA, "valid unless otherwise stated in
individual files"); its PyPI metadata declares BSD-3-Clause. The numbers of our own URDFs are
taken from the sources below; no file of theirs is copied.

## `human_right.urdf`, `human_left.urdf`

23 revolute joints: 2 wrist, 4 thumb, 4 per finger, palm arch. The joint set is the
CyberGlove's 22 sensors [TAMS] (the paper's operator wore a CyberGlove, [P] section IV-A), with
the glove's three abductions between neighbouring fingers modelled as four per-finger
abductions about the middle finger (chosen by us: a kinematic chain needs each finger's own).

- Bone lengths [BK], mm (metacarpal / proximal / middle / distal): thumb 46.2 / 31.6 / - / 21.7,
  index 68.1 / 39.8 / 22.4 / 15.8, middle 64.6 / 44.6 / 26.3 / 17.4, ring 58.0 / 41.4 / 25.7 /
  17.3, little 53.7 / 32.6 / 18.1 / 16.0. The thumb metacarpal is a link; the four finger
  metacarpals are one rigid palm box.
- Thumb CMC and finger MCP positions [UA], m, in its palm frame (+x toward the thumb, +z
  distal): thumb (0.02475, -0.0125, 0.0125), index (0.02175, -0.002, 0.099), middle (-0.002,
  0.0015, 0.0955), ring (-0.02225, 0.001, 0.090), little (-0.04175, -0.003, 0.079); used rounded
  to 0.1 mm and turned into the frame above (ours x = -their y, y = their x, z = their z).
- Joint ranges, deg (+ as the joint comments in the URDF say: flexion + closes, abduction +
  away from the middle finger, `thumb_rotate` + toward opposition, `thumb_abduction` + opens
  the thumb-index web, `palm_arch` + cups). Every range contains 0 (the flat model pose) and
  covers the functional flexion postures of [H] (MCP 61, PIP 60, DIP 39, thumb MCP 21, thumb IP
  18 deg).

  | joint | range | source |
  |---|---|---|
  | `wrist_pitch` | -30 .. 40 | [SR] G_WristPitch -30 .. 40 (clinically extension 70 / flexion 75 [E]) |
  | `wrist_yaw` | -30 .. 10 | [SR] G_WristYaw -30 .. 10 (clinically ulnar 35 / radial 20 [E]) |
  | `thumb_rotate` | -30 .. 60 | +60: [SR] G_ThumbRotate -60 .. 60; -30 chosen by us: the zero-pose thumb is already un-opposed |
  | `thumb_abduction` | -40 .. 50 | +50: [SR] G_ThumbAb 0 .. 50 (from the thumb against the index); -40 chosen by us: the zero-pose thumb is 40 deg from the index |
  | `thumb_mcp` | -10 .. 55 | [E] hyperextension 10 / flexion 55 ([SR] G_ThumbMPJ -30 .. 30) |
  | `thumb_ip` | -15 .. 80 | [E] hyperextension 15 / flexion 80 ([SR] G_ThumbIJ 0 .. 90) |
  | `index_abduction`, `ring_abduction`, `pinkie_abduction` | -15 .. 20 | +20: MCP abduction of about 20 [GP]; -15 chosen by us: the neighbouring finger is in the way |
  | `middle_abduction` | -10 .. 10 | chosen by us: the middle finger is the centre line, a little sideways play |
  | `*_mcp` | -20 .. 90 | +90: [E] and [SR]; [E] allows 45 of hyperextension, cut to 20 by us |
  | `*_pip` | 0 .. 100 | [E] |
  | `*_dip` | 0 .. 80 | [E] ([SR] 0 .. 90) |
  | `palm_arch` | 0 .. 40 | [SR] G_PalmArch 0 .. 40 |

- Chosen by us (they shape the zero pose, the look or the inertias, not the joint set): the
  zero-pose thumb 40 deg from the index direction toward +y and tilted 15 deg toward the palm
  side (a relaxed open hand); `thumb_rotate` about the bisector of the metacarpal and +z (about
  20 deg off the metacarpal), then `thumb_abduction`, both at the CMC; the palm arch axis along
  +z at y = -32 mm (halfway between the ring and little MCPs) and z = 20 mm, carrying the
  pinkie; radii of the finger links 8.5 / 8.9 / 8.2 / 7.2 mm (index .. little) tapering by
  1 / 0.92 / 0.85, thumb 11.5 / 10 / 9.5 mm; the palm box 26 x 66 x 90 mm and the ulnar strip
  24 x 20 x 68 mm; a forearm stub (radius 28 mm, 100 mm long, ending 10 mm before the wrist
  centre); a density of 1100 kg/m^3 for the inertias; effort 10 N m and velocity 2 rad/s limits
  (URDF needs them; nothing here reads them); the colour.
- Simplified: every joint is a single revolute axis at the bone's end, the fingers are parallel
  to +z at the zero pose, the thumb CMC is two revolutes at one point.
- `human_left.urdf` is the exact mirror image of `human_right.urdf` across y = 0 (poses
  T -> M T M, axes a -> -M a with M = diag(1, -1, 1)), so each joint's positive direction is the
  same motion as on the right hand and the same joint vector gives the mirrored pose.

## `sdh8.urdf`, `sdh.urdf`, `sdh8.xml`

`sdh8` is the paper's hand: "a custom-built robotic hand with kinematics similar to the Schunk
SDH", a thumb and two opposing fingers of two links each, the two fingers adducting
independently ([P] section IV-A); its joint order is the paper's joint vector j = [f0_prox,
f0_dist, f1_ad, f1_prox, f1_dist, f2_ad, f2_prox, f2_dist] ([P] section III-A-2). `sdh` is the
real 7-DOF Schunk SDH: the two fingers' base rotations are one actuated joint `knuckle`
(finger 1) and a `<mimic joint="knuckle" multiplier="1"/>` joint `f2_ad` (finger 2) with a
mirrored axis so that both spread together, as in [IPA]. The paper gives no dimensions for its
hand, so both models take the SDH's (chosen by us, following "kinematics similar to the Schunk
SDH"):

- Finger bases 74.5 mm above the palm base [IPA], on an equilateral triangle of side 66 mm
  ([SDHL] d = 66; circumradius 66 / sqrt(3) = 38.1 mm): in SDH coordinates the thumb at
  (-38.1, 0) mm ([IPA] -38.11), finger 1 at (19.05, +33) mm, finger 2 at (19.05, -33) mm [IPA];
  ours are x = SDH Y, y = -SDH X.
  Which opposing finger is the paper's f1 the paper does not say: chosen by us to follow
  [IPA], whose finger 1 (on its knuckle joint) is the one at SDH +Y.
- Proximal flexion axis 16.5 mm above the finger base [IPA] ([SDHL] has 17.0 mm), proximal link
  86.5 mm ([SDHL] l1, [IPA]), distal link 68.5 mm to the fingertip ([SDHL] l2). Straight, a
  finger reaches 246 mm above the palm base.
- Flexion -90 .. 90 deg, base rotation 0 .. 90 deg ([SDHL] angle limits; [IPA] the same in
  radians); velocity limits 100 deg/s, base rotation 80 deg/s ([SDHL] default maximum
  velocities). A positive base rotation turns fingers 1 and 2 so that their closing directions
  converge: at 60 deg all three fingers close toward the palm centre, at 90 deg fingers 1 and 2
  face each other, as in [SDHL]'s fingertip kinematics (`cSDH::_GetFingerXYZ`).
- Chosen by us (look and valid inertias only): a cylinder palm of radius 52 mm up to the finger
  bases; box links 22 x 26 mm (proximal) and 20 x 24 mm (distal) in section with a 10 mm tip
  ball; base and hinge cylinders; masses 1.2 kg palm and 0.05 + 0.12 + 0.08 kg per finger, 1.95 kg
  in all, the SDH mass public SDH descriptions are tuned to (not checked against SCHUNK's
  datasheet); effort limit 10 N m; colours.

`sdh8.xml` is `sdh8.urdf` written as MJCF by the same script from the same parameters, with
the same printed numbers: bodies for the links (`angle="radian"`, orientations as `euler` with
`eulerseq="XYZ"`, which is URDF's roll-pitch-yaw), hinge joints, the fingertip frames as
`<site>`s, and default classes for the shared settings (class `sdh8`: visual-only geoms, effort
limit 10 N m; `flexion` and `base_rotation`: the joint ranges; one class per material). The
`sdh8` has no coupled joints, so the file has no `<equality>` (the generator writes mimic joints
as joint equalities). MJCF has no joint velocity limits: the 100 and 80 deg/s above are only
in the URDF.

## Sources

- [P] C. Meeker, T. Rasmussen, M. Ciocarlie, "Intuitive Hand Teleoperation by Novice Operators
  Using a Continuous Teleoperation Subspace", ICRA 2018: section III-A-2 (projection matrix, the
  hand's joint vector j), section IV-A (experimental setup: the CyberGlove, the custom SDH-like
  hand).
- [BK] A. Buryanov, V. Kotiuk, "Proportions of Hand Segments", Int. J. Morphol. 28(3):755-758,
  2010, doi:10.4067/S0717-95022010000300015 (mean bone lengths from hand radiographs). We could
  not re-read its table here; an independent transcription agrees with every value above
  except the little finger's proximal phalanx (32.7 mm there).
- [UA] ubi-agni/human_hand (GitHub), `model/human_hand.urdf.xacro`: the `position` of each finger
  and thumb macro (a URDF adapted from the Pisa soft hand description of WEARHAP/hand-models).
- [TAMS] TAMS-Group/cybergloveplus (GitHub), `cybergloveplus/src/cybergloveraw.cpp`: the 22
  CyberGlove sensors in stream order (G_ThumbRotate .. G_WristYaw).
- [SR] shadow-robot/sr_cyberglove_config (GitHub), `calibrations/right_cyberglove.yaml`: one
  right-hand CyberGlove's calibration, (raw, degrees) end points of each sensor.
- [E] C. Eaton, Electronic Textbook of Hand Surgery, "Normal Range of Motion Reference Values"
  (e-hand.com / eatonhand.com): wrist extension / flexion 70 / 75, radial / ulnar 20 / 35;
  thumb IP hyperextension / flexion 15 / 80, thumb MCP 10 / 55; finger DIP 0 / 80, PIP 0 / 100,
  MCP hyperextension 0-45 / flexion 90 (deg).
- [GP] GPnotebook, "Clinical examination of the hand: movement": abduction at the
  metacarpophalangeal joints 20 deg.
- [H] M. C. Hume, H. Gellman, H. McKellop, R. H. Brumfield, "Functional range of motion of the
  joints of the hand", J. Hand Surg. Am. 15(2):240-243, 1990, doi:10.1016/0363-5023(90)90102-w.
- [IPA] ipa320/schunk_modular_robotics (GitHub), `schunk_description/urdf/sdh/sdh.urdf.xacro`
  (its `package.xml` says LGPL): joint origins and limits of the SDH.
- [SDHL] SCHUNK SDHLibrary-C++ (copyright SCHUNK GmbH & Co. KG; the ROS package
  `sdhlibrary_cpp`), `sdh.cpp`: the `cSDH` constructor (l1 = 86.5, l2 = 68.5, d = 66, h = 17 mm;
  angle limits; default maximum velocities) and `cSDH::_GetFingerXYZ`.
"""


HEADER_SOURCE = "Generated by scripts/make_urdfs.py; do not edit, regenerate with: python scripts/make_urdfs.py."


def generate() -> dict[str, str]:
    """Every file the script writes: file name -> text (the four URDFs, the MJCF sdh8.xml and
    README.md)."""
    right = make_human_right()
    hands = {
        "human_right.urdf": (right, "Human hand (right), 23 joints. " + HEADER_SOURCE),
        "human_left.urdf": (
            mirrored(right, "human_left"),
            "Human hand (left) = mirror image of human_right.urdf across y = 0. " + HEADER_SOURCE,
        ),
        "sdh8.urdf": (make_sdh8(), "SDH-like 8-DOF hand (Meeker et al. 2018). " + HEADER_SOURCE),
        "sdh.urdf": (make_sdh(), "Schunk SDH, 7 DOF + 1 mimic. " + HEADER_SOURCE),
    }
    files = {fname: to_urdf(robot, header) for fname, (robot, header) in hands.items()}
    files["sdh8.xml"] = to_mjcf(
        make_sdh8(),
        "SDH-like 8-DOF hand (Meeker et al. 2018) as MJCF, the same model as sdh8.urdf. "
        + HEADER_SOURCE,
        {"flexion": SDH_FLEX, "base_rotation": SDH_ROT},
    )
    files["README.md"] = README
    return files


def check(files: dict[str, str], out_dir: Path) -> list[str]:
    """What in ``out_dir`` is not exactly what the script writes, one line per problem."""
    problems = []
    for fname, text in files.items():
        path = out_dir / fname
        if not path.is_file():
            problems.append(f"missing: {path}")
        elif path.read_bytes() != text.encode("utf-8"):
            problems.append(f"differs from the generator's output: {path}")
    for path in sorted([*out_dir.glob("*.urdf"), *out_dir.glob("*.xml")]):
        if path.name not in files:
            problems.append(f"not written by scripts/make_urdfs.py: {path}")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Generate the project's hand URDFs, sdh8.xml (MJCF) and urdf/README.md.",
    )
    parser.add_argument(
        "--output-dir",
        type=Path,
        default=OUT_DIR,
        metavar="DIR",
        help="where to write (with --check: what to compare); default: the repository's urdf/",
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 and list the files that differ from what would be written",
    )
    args = parser.parse_args(argv)
    files = generate()
    out_dir: Path = args.output_dir
    if args.check:
        problems = check(files, out_dir)
        for line in problems:
            print(line, file=sys.stderr)
        if problems:
            print("regenerate with: python scripts/make_urdfs.py", file=sys.stderr)
            return 1
        print(f"up to date: {out_dir} ({len(files)} files)")
        return 0
    out_dir.mkdir(parents=True, exist_ok=True)
    for fname, text in files.items():
        # bytes, not text mode: the files must come out byte for byte the same everywhere
        (out_dir / fname).write_bytes(text.encode("utf-8"))
        print("wrote", out_dir / fname)
    return 0


if __name__ == "__main__":
    sys.exit(main())
