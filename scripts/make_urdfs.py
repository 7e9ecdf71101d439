#!/usr/bin/env python3
"""Generate the project's own hand URDFs into ``urdf/``.

Run from anywhere:  ``python scripts/make_urdfs.py``  (needs only the standard library and numpy).

Writes
  urdf/human_right.urdf  23-joint human hand model (right), CyberGlove-like joint set
  urdf/human_left.urdf   its mirror image across the hand's y = 0 plane
  urdf/sdh8.urdf         the 8-DOF SDH-like hand of Meeker et al. (ICRA 2018)
  urdf/sdh.urdf          the 7-DOF Schunk SDH (finger-2 base rotation = mimic of ``knuckle``)
  urdf/README.md         where the numbers come from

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
Numbers and their sources are in the comments next to them; the source table is the project's
facts file (shared/facts/KINEMATICS.md, sections 1, 4, 5).
"""

from __future__ import annotations

import math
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


# ========================================================================================
# Human hand (right)
# ========================================================================================

SKIN = "skin"
SKIN_RGBA = (0.87, 0.70, 0.58, 1.0)
FLESH_DENSITY = 1100.0  # kg/m^3, soft tissue + bone, only to give valid inertias

# Bone lengths, mm: Buryanov & Kotiuk 2010, Int. J. Morphol. 28(3):755-758 (facts section 4).
BONES_MM = {
    #          metacarpal, proximal, middle, distal
    "thumb": (46.2, 31.6, None, 21.7),
    "index": (68.1, 39.8, 22.4, 15.8),
    "middle": (64.6, 44.6, 26.3, 17.4),
    "ring": (58.0, 41.4, 25.7, 17.3),
    "pinkie": (53.7, 32.6, 18.1, 16.0),  # "little" in the source
}

# MCP / CMC positions, m, from the public ubi-agni/human_hand URDF as quoted in facts
# section 4, given there in a frame with +x toward the thumb, +z distal, +y out of the back of
# the hand.  Converted to ours: ours_x = -facts_y, ours_y = facts_x, ours_z = facts_z.
FACTS_BASES = {
    "thumb": (0.0248, -0.0125, 0.0125),  # thumb CMC
    "index": (0.0218, -0.002, 0.099),
    "middle": (-0.002, 0.0015, 0.0955),
    "ring": (-0.0223, 0.001, 0.090),
    "pinkie": (-0.0418, -0.003, 0.079),  # "little"
}


def facts_to_hand(p) -> np.ndarray:
    fx, fy, fz = p
    return np.array([-fy, fx, fz])


BASES = {k: facts_to_hand(v) for k, v in FACTS_BASES.items()}

# Finger phalanx radii (visual only, and for the inertias), m: typical finger widths
# (~17-19 mm at the proximal phalanx for the middle finger), tapering toward the tip.
FINGER_RADIUS = {"index": 0.0085, "middle": 0.0089, "ring": 0.0082, "pinkie": 0.0072}
TAPER = (1.0, 0.92, 0.85)  # proximal, middle, distal

# Ranges, degrees.  Clinical range of motion (facts section 4) and the CyberGlove typical
# calibrated ranges (facts section 1), restricted so that the model's sign conventions hold
# and 0 (the flat, relaxed model pose) is inside every range.
R_WRIST_PITCH = (-30.0, 40.0)  # CyberGlove wrist_pitch; + = flexion (palm side), - = extension
R_WRIST_YAW = (-30.0, 10.0)  # CyberGlove wrist_yaw; + = radial (toward the thumb), - = ulnar.
#   (the larger side is the ulnar one, as clinically: radial 20 / ulnar 35)
R_THUMB_ROTATE = (-30.0, 60.0)  # CyberGlove -60..60 toward opposition; the zero pose is already a
#   flat (un-opposed) thumb, so only 30 deg of further reposition (behind the palm) is allowed
R_THUMB_ABD = (-40.0, 50.0)  # CyberGlove 0..50 is measured from the thumb lying against the index;
#   our zero thumb is already 40 deg away from the index (see THUMB_ZERO_SPLAY), so -40 brings it
#   back alongside the index and +50 opens the web to ~90 deg (an "L")
R_THUMB_MCP = (
    -10.0,
    55.0,
)  # clinical thumb MCP -10..55 (CyberGlove -30..30 is narrower in flexion)
R_THUMB_IP = (-15.0, 80.0)  # clinical thumb IP -15..80 (CyberGlove 0..90)
R_FINGER_ABD = (-15.0, 20.0)  # clinical MCP abduction about +-20; + = away from the middle finger,
#   - = toward it (limited to 15: the neighbouring finger is in the way)
R_MIDDLE_ABD = (-10.0, 10.0)  # the middle finger is the centre line; small sideways play
R_MCP = (-20.0, 90.0)  # clinical -45..90; hyper-extension limited to 20 (CyberGlove 0..90)
R_PIP = (0.0, 100.0)  # clinical
R_DIP = (0.0, 80.0)  # clinical
R_PALM_ARCH = (0.0, 40.0)  # CyberGlove palm_arch 0..40

# Thumb at the zero pose: in a relaxed open hand the thumb points ~40 deg away from the index
# direction (+z) toward +y, tilted a little (15 deg) out of the palm plane toward +x.
THUMB_ZERO_SPLAY = 40.0 * DEG
THUMB_ZERO_TILT = 15.0 * DEG

# Palm arch: axis along +z through the ring/pinkie metacarpal boundary (halfway between the
# ring MCP y = -0.0223 and the pinkie MCP y = -0.0418), near the carpals (z = 20 mm).
PALM_ARCH_ORIGIN = np.array([0.0, -0.032, 0.020])


def deg_range(r):
    return r[0] * DEG, r[1] * DEG


def segment(
    robot: Robot, name: str, length: float, radius: float, ball_at_end: bool = False
) -> str:
    """A phalanx link: cylinder along +z from the joint to ``length``, a joint ball at 0."""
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
    # pad of a relaxed flat thumb: facing half toward the index side (-w), half toward the
    # palm side (+x), so MCP/IP flexion sweeps the tip across the palm toward the fingers
    pad = -w + x
    pad = unit(pad - (pad @ d0) * d0)
    R0 = np.column_stack([pad, np.cross(d0, pad), d0])
    # thumb_abduction: rotating about a moves d0 along a x d0; with a = d0 x w that is +w
    a_abd = np.cross(d0, w)
    # thumb_rotate (opposition): about an axis between the metacarpal and the palm's long
    # axis (bisector of d0 and +z, 20 deg from the metacarpal).  Rotating about +bisector
    # swings the thumb tip along bisector x d0, which points to -x (behind the palm); the
    # opposition direction is the reverse: the thumb swings in front of the palm (+x) and its
    # pad turns to face the palm and fingers.  So the axis is -bisector.
    a_rot = -unit(d0 + z)
    assert np.cross(a_rot, d0)[0] > 0.0  # + rotation moves the thumb tip toward +x
    return d0, R0, a_rot, a_abd


def make_human_right() -> Robot:
    robot = Robot("human_right", "forearm", {SKIN: SKIN_RGBA})

    # forearm (root) and the two wrist joints, both at the wrist centre (the palm frame origin)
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
    # the ulnar (hypothenar) strip of the palm rides on the arch joint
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

METAL = "sdh_grey"
METAL_RGBA = (0.62, 0.63, 0.66, 1.0)
DARK = "sdh_dark"
DARK_RGBA = (0.25, 0.25, 0.28, 1.0)

# Schunk SDH numbers (facts section 5: ipa320 schunk_description, Apache-2.0, and Schunk's SDH
# library).  SDH palm coordinates (X, Y) are mapped to ours by a -90 deg turn about z,
# ours_x = SDH_Y, ours_y = -SDH_X, so the thumb (SDH X = -38.1 mm) lands on +y.
SDH_BASE_HEIGHT = 74.5 * MM  # finger bases 74.5 mm above the palm base
SDH_BASES = {
    "f0": np.array([0.0, 38.1 * MM, SDH_BASE_HEIGHT]),  # thumb, SDH (-38.1, 0)
    "f1": np.array(
        [33.0 * MM, -19.05 * MM, SDH_BASE_HEIGHT]
    ),  # SDH (19.05, +33), assumed = finger 1
    "f2": np.array([-33.0 * MM, -19.05 * MM, SDH_BASE_HEIGHT]),  # SDH (19.05, -33)
}  # equilateral triangle, side 66 mm (circumradius 38.1 mm)
SDH_PROX_OFFSET = 16.5 * MM  # proximal flexion axis 16.5 mm above the finger base
SDH_PROX_LEN = 86.5 * MM  # proximal link
SDH_DIST_LEN = 68.5 * MM  # distal link, to the fingertip
SDH_FLEX = (-90.0 * DEG, 90.0 * DEG)  # flexion limits +-90 deg
SDH_ROT = (0.0, 90.0 * DEG)  # base rotation 0..90 deg (0 = fingers 1, 2 parallel, facing the thumb)
SDH_FLEX_VEL = 100.0 * DEG  # max speed 100 deg/s
SDH_ROT_VEL = 80.0 * DEG  # base rotation 80 deg/s

# Sense of the base rotation.  On the real SDH a positive knuckle angle turns fingers 1 and 2
# about their own vertical axes so that their closing directions converge: at 60 deg all three
# fingers close toward the palm centre (three-finger "centrical" grasp), at 90 deg fingers 1
# and 2 face each other.  True reproduces that.  False turns them the other way (closing
# directions diverge, so flexed fingertips move apart as the angle grows).
SDH_ROTATION_CONVERGES = True

# Palm: a cylinder from the palm base (z = 0) up to the finger bases.  Masses: the SDH weighs
# 1.95 kg (facts section 5); split ~1.2 kg palm, ~0.25 kg per finger (base, proximal, distal).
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
    """Paper's 8-DOF hand: f0_prox, f0_dist, f1_ad, f1_prox, f1_dist, f2_ad, f2_prox, f2_dist."""
    robot = Robot("sdh8", "base_link", {METAL: METAL_RGBA, DARK: DARK_RGBA})
    sdh_palm(robot)
    ax1, ax2 = rotation_axes()
    sdh_finger(robot, "f0", "a", None, None)
    sdh_finger(robot, "f1", "b", "f1_ad", ax1)
    sdh_finger(robot, "f2", "c", "f2_ad", ax2)
    return robot


def make_sdh() -> Robot:
    """Real 7-DOF SDH: knuckle, f1_prox, f1_dist, f0_prox, f0_dist, [f2_ad = mimic], f2_prox, f2_dist."""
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

Generated by `scripts/make_urdfs.py`: do not edit by hand, change the script and regenerate
with `python scripts/make_urdfs.py`. All hands share one palm frame (link `palm`): origin at the
wrist (human: wrist joint centre; SDH-like: centre of the palm base), +z toward the middle
finger / along the open fingers, +y toward the thumb on a right hand (away from it on a left
hand), +x = y x z out of the palm face. Geometry is simple boxes, cylinders and spheres with
small, valid inertias (so MuJoCo compiles them); there are no collision elements.

- `human_right.urdf`: 23-joint human hand (2 wrist, 4 thumb, 4 per finger, palm arch), the
  CyberGlove joint set. Bone lengths: Buryanov & Kotiuk 2010 (Int. J. Morphol. 28(3):755-758).
  Thumb CMC and finger MCP positions: the public ubi-agni/human_hand URDF, as quoted in the
  project's facts file, converted to the frame above. Ranges: CyberGlove typical calibrated
  ranges and clinical ranges of motion, cut so that 0 lies inside and the signs hold (flexion +
  closes, abduction + away from the middle finger, thumb_rotate + toward opposition,
  thumb_abduction + opens the thumb-index web, palm_arch + cups). Simplified: every joint is a
  single revolute axis at the bone's end, fingers are parallel to +z at the zero pose, the thumb
  CMC is two revolutes at one point (rotation about an axis 20 deg off the metacarpal, then
  abduction), the palm arch is one revolute along +z carrying the pinkie, and the metacarpals
  of the four fingers are one rigid palm box.
- `human_left.urdf`: the exact mirror image of `human_right.urdf` across y = 0 (poses T -> M T M,
  axes a -> -M a with M = diag(1, -1, 1)), so each joint's positive direction is the same
  motion as on the right hand and the same joint vector gives the mirrored pose.
- `sdh8.urdf`: the 8-DOF SDH-like hand of Meeker et al. ICRA 2018 (thumb: proximal and distal
  flexion; fingers 1 and 2: independent base rotation about the approach axis, proximal and
  distal flexion). Numbers from the Schunk SDH (ipa320 schunk_description and Schunk's SDH
  library, as quoted in the facts file): finger bases on a 66 mm equilateral triangle 74.5 mm
  above the palm base, proximal axis 16.5 mm above the base, links 86.5 and 68.5 mm, flexion
  +-90 deg, base rotation 0..90 deg. Simplified: box links, a cylinder palm, masses split
  from the SDH's 1.95 kg; finger 1 is assumed to be the finger at SDH +Y.
- `sdh.urdf`: the 7-DOF Schunk SDH, same geometry; the two fingers' base rotations are one
  actuated joint `knuckle` (finger 1) and a `<mimic joint="knuckle" multiplier="1"/>` joint
  `f2_ad` (finger 2, mirrored axis so both spread together).
"""


def main() -> None:
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    src = "Generated by scripts/make_urdfs.py; do not edit, regenerate with: python scripts/make_urdfs.py."
    right = make_human_right()
    hands = {
        "human_right.urdf": (right, "Human hand (right), 23 joints. " + src),
        "human_left.urdf": (
            mirrored(right, "human_left"),
            "Human hand (left) = mirror image of human_right.urdf across y = 0. " + src,
        ),
        "sdh8.urdf": (make_sdh8(), "SDH-like 8-DOF hand (Meeker et al. 2018). " + src),
        "sdh.urdf": (make_sdh(), "Schunk SDH, 7 DOF + 1 mimic. " + src),
    }
    for fname, (robot, header) in hands.items():
        (OUT_DIR / fname).write_text(to_urdf(robot, header))
        print("wrote", OUT_DIR / fname)
    (OUT_DIR / "README.md").write_text(README)
    print("wrote", OUT_DIR / "README.md")


if __name__ == "__main__":
    main()
