"""Hand analysis: fingers, fingertips, palm frame, side, tags, signs and origin worked out from
the kinematic tree and the geometry alone (no descriptor needed).

The analysis runs MuJoCo's forward kinematics on the processed URDF text (the same text
Pinocchio and the viewer load; mimic joints follow their leaders) and reads the collision
geometry (or the visual geometry when there is none) of every link. Steps:

1. **Fingers**: every leaf of the tree reached through a moving joint ends a finger; the palm is
   the deepest link every finger hangs from; joints above it (a wrist) move no fingertip
   relative to the palm. Linkage bars and passive leaves that end near another finger's tip, or
   reach less than half as far as the longest finger, are folded into it.
2. **Fingertips** at the geometric tip: the centre of the cap of the distal link's geometry
   farthest along the finger (base joint -> distal link), not the link origin.
3. **Thumb**: the finger whose own joints bring its tip closest to the other fingertips
   (opposition), sampled over its joint ranges.
4. **Palm frame** by the hand frame convention: +z along the fingers (their mean direction,
   base to tip, straight), origin at the palm base below the middle finger's base (below the
   centre of the finger bases for hands that close along the thumb axis): the end of the palm's
   geometry opposite the fingers; +x out of the palm toward where the fingers close, +y = z x x; the side
   is ``right`` when the thumb lies at +y. Hands that close along the thumb axis (SDH-like,
   grippers) take +y toward the thumb.
5. **Tags and signs** in the paper's sense: per finger, joints whose axis moves the tip across
   the fingers are ``spread`` (the centre finger's is ``none``), the first flexion joint is
   ``size``, later flexions are ``curl``; along the thumb the last joint is ``curl``, the one
   before ``size``, earlier ones ``spread``. Signs come from FK over the joint's range: ``size``
   and ``curl`` by the change of the aperture (thumb tip to opposing fingertips), ``spread`` by
   the change of the fingertip spread (mean distance between tips).
6. **Origin**: open and relaxed, inside the limits: flexion joints 15 % of the way from the
   open pose (0, or the open limit when 0 is the closed one) toward closing; other joints at 0
   (moved 5 % of the range inside when 0 is at or beyond a limit).

Every figure is reported per joint (:class:`JointFinding`), so a person can check the choice.
Units: metres and radians; positions are in the palm frame unless said otherwise.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import NDArray

from retarget.errors import DescriptorError
from retarget.model.resources import NativeOutput
from retarget.model.subspace import parse_tag
from retarget.model.twin import mujoco_xml
from retarget.model.urdf_tree import UrdfSource
from retarget.transforms import matrix_to_rpy

FloatArray = NDArray[np.float64]

#: finger names in order from the thumb, as the fingertip mapping knows them
FINGER_NAMES = ("thumb", "index", "middle", "ring", "pinkie")
#: a joint moving no fingertip more than this over its range (m, palm frame) is tagged none
STILL = 1e-3
#: a fingertip cap: geometry points within this distance of the farthest one (m)
CAP = 1.5e-3


@dataclass(frozen=True)
class Finger:
    """One finger: ``name`` (thumb, index, ... or ``finger_K`` beyond five), its moving joints
    from the palm outward (mimic followers included), the link its tip is fixed to, the tip
    in that link's frame [m], its base (first joint anchor) and its tip at the reference pose
    in the palm frame [m], and whether the tip was found on geometry (else a link origin)."""

    name: str
    joints: tuple[str, ...]
    tip_link: str
    tip_xyz: tuple[float, float, float]
    base: tuple[float, float, float]
    tip: tuple[float, float, float]
    from_geometry: bool


@dataclass(frozen=True)
class JointFinding:
    """The analysis of one actuated joint: its ``tag`` (with sign), the finger it belongs to,
    its role (``wrist``, ``spread``, ``flexion``, ``roll``, ``still``), the tip motion over its
    range [mm], the change of aperture and spread over its range [mm], the joint axis in the
    palm frame, and a sentence giving the reason."""

    joint: str
    tag: str
    finger: str
    role: str
    tip_motion_mm: float
    aperture_change_mm: float
    spread_change_mm: float
    axis: tuple[float, float, float]
    reason: str


@dataclass(frozen=True)
class HandAnalysis:
    """What the kinematics say about a hand; see the module docstring."""

    label: str
    palm_link: str
    palm_xyz: tuple[float, float, float]
    palm_rpy: tuple[float, float, float]
    side: str
    closes_along_thumb: bool
    fingers: tuple[Finger, ...]
    joints: tuple[JointFinding, ...]
    origin: Mapping[str, float]
    has_geometry: bool
    palm_rotation: FloatArray = field(repr=False)

    @property
    def tags(self) -> dict[str, str]:
        """Actuated joint -> tag with sign."""
        return {f.joint: f.tag for f in self.joints}

    def finding(self, joint: str) -> JointFinding:
        """The finding of one actuated joint."""
        for f in self.joints:
            if f.joint == joint:
                return f
        raise KeyError(joint)

    def table(self) -> list[list[str]]:
        """Rows for printing: joint, tag, finger, role, tip motion, aperture, spread, reason."""
        return [
            [
                f.joint,
                f.tag,
                f.finger,
                f.role,
                f"{f.tip_motion_mm:.1f}",
                f"{f.aperture_change_mm:+.1f}",
                f"{f.spread_change_mm:+.1f}",
                f.reason,
            ]
            for f in self.joints
        ]


TABLE_HEADER = ["joint", "tag", "finger", "role", "tip mm", "aperture mm", "spread mm", "why"]


class _Model:
    """MuJoCo FK of a processed URDF with mimic joints filled in from their leaders."""

    def __init__(self, source: UrdfSource, label: str) -> None:
        self.model = _geometry_model(source, label)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.label = label

        def joint_id(name: str) -> int:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:  # pragma: no cover - compiled from the same text
                raise DescriptorError(f"{label}: MuJoCo lost joint {name!r}")
            return int(jid)

        self.actuated = source.actuated_joints
        self.moving = source.moving_joints
        self.jid = {name: joint_id(name) for name in self.moving}
        self.lower = np.array([m.jnt_range[self.jid[j]][0] for j in self.actuated])
        self.upper = np.array([m.jnt_range[self.jid[j]][1] for j in self.actuated])
        self.prismatic = np.array(
            [m.jnt_type[self.jid[j]] == mujoco.mjtJoint.mjJNT_SLIDE for j in self.actuated]
        )
        index = {j: i for i, j in enumerate(self.actuated)}
        self.followers = [
            (self.jid[mj.name], index[mj.leader], mj.multiplier, mj.offset)
            for mj in source.mimic
            if mj.leader in index
        ]
        self.leader_of = {mj.name: mj.leader for mj in source.mimic}

    def body(self, name: str) -> int:
        return int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name))

    def set(self, q: FloatArray) -> None:
        """Forward kinematics at actuated ``q``."""
        qpos = self.data.qpos
        qpos[:] = 0.0
        for j, name in enumerate(self.actuated):
            qpos[self.model.jnt_qposadr[self.jid[name]]] = q[j]
        for jid, leader, gain, offset in self.followers:
            qpos[self.model.jnt_qposadr[jid]] = gain * q[leader] + offset
        mujoco.mj_kinematics(self.model, self.data)

    def point(self, body: int, local: FloatArray) -> FloatArray:
        """World position of a point fixed in ``body``."""
        return self.data.xpos[body] + self.data.xmat[body].reshape(3, 3) @ local

    def geometry_points(self, bodies: Sequence[int]) -> FloatArray:
        """World positions (k, 3) of points on the geometry of ``bodies`` (mesh vertices, box
        corners, sphere / cylinder / capsule extremes)."""
        m, d = self.model, self.data
        out: list[FloatArray] = []
        wanted = set(bodies)
        for g in range(m.ngeom):
            if int(m.geom_bodyid[g]) not in wanted:
                continue
            local = _geom_points(m, g)
            if local.size:
                rotation = d.geom_xmat[g].reshape(3, 3)
                out.append(local @ rotation.T + d.geom_xpos[g])
        return np.concatenate(out) if out else np.zeros((0, 3))


def _geometry_model(source: UrdfSource, label: str) -> mujoco.MjModel:
    """MuJoCo model of the processed URDF with visual geometry kept (the twin drops it) and
    no mimic equalities (the analysis fills mimic joints in itself)."""
    robot = ET.fromstring(mujoco_xml(source.xml, source.package_dirs, mimic=False))
    for compiler in robot.iter("compiler"):
        compiler.set("discardvisual", "false")
    capture = NativeOutput(note=f"hand {label!r}: MuJoCo")  # its warnings: one note line
    try:
        with capture:
            return mujoco.MjModel.from_xml_string(ET.tostring(robot, encoding="unicode"))
    except ValueError as exc:
        reason = " ".join(str(exc).split())  # MuJoCo's message spans lines
        detail = capture.summary()
        if detail and detail not in reason:
            reason = f"{reason}; {detail}"
        raise DescriptorError(
            f"hand {label!r}: field 'urdf': MuJoCo cannot compile the model: {reason} "
            "(meshes must be readable STL or OBJ files)"
        ) from exc


def _geom_points(m: mujoco.MjModel, g: int) -> FloatArray:
    kind = int(m.geom_type[g])
    size = m.geom_size[g]
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = int(m.geom_dataid[g])
        start, count = int(m.mesh_vertadr[mesh]), int(m.mesh_vertnum[mesh])
        return np.asarray(m.mesh_vert[start : start + count], dtype=float)
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return signs * size
    axes = np.vstack([np.eye(3), -np.eye(3)])
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return axes * size[0]
    if kind in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
        r, h = size[0], size[1]
        cap = r if kind == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
        ring = np.array([[r, 0, 0], [-r, 0, 0], [0, r, 0], [0, -r, 0]])
        lift = np.array([0.0, 0.0, h])
        ends = np.array([[0.0, 0.0, h + cap], [0.0, 0.0, -h - cap]])
        return np.vstack([ring + lift, ring - lift, ends])
    if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return axes * np.concatenate([size, size])
    return np.zeros((0, 3))


def _children(m: mujoco.MjModel) -> dict[int, list[int]]:
    children: dict[int, list[int]] = {b: [] for b in range(m.nbody)}
    for b in range(1, m.nbody):
        children[int(m.body_parentid[b])].append(b)
    return children


def _chain(m: mujoco.MjModel, body: int) -> list[int]:
    """Bodies from the model's root body down to ``body`` (world excluded)."""
    chain = []
    while body > 0:
        chain.append(body)
        body = int(m.body_parentid[body])
    return chain[::-1]


def _unit(v: FloatArray) -> FloatArray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else np.zeros_like(v)


@dataclass
class _Work:
    """Intermediate state of one analysis."""

    fk: _Model
    q: FloatArray
    palm_body: int
    finger_joints: list[list[str]]
    tip_bodies: list[int]
    tip_local: list[FloatArray]
    from_geometry: list[bool]
    palm_rotation_axes: FloatArray = field(default_factory=lambda: np.eye(3))

    def tips(self, q: FloatArray) -> FloatArray:
        """Fingertips (f, 3) in the palm body's frame at ``q``."""
        self.fk.set(q)
        R = self.fk.data.xmat[self.palm_body].reshape(3, 3)
        p = self.fk.data.xpos[self.palm_body]
        world = np.array([self.fk.point(b, t) for b, t in zip(self.tip_bodies, self.tip_local)])
        return (world - p) @ R


def _reference(fk: _Model) -> FloatArray:
    """0 clipped into the limits, moved 5 % of the range inside where it lands on a limit."""
    q = np.clip(0.0, fk.lower, fk.upper)
    span = fk.upper - fk.lower
    q = np.where(q <= fk.lower, fk.lower + 0.05 * span, q)
    return np.where(q >= fk.upper, fk.upper - 0.05 * span, q)


def _find_fingers(fk: _Model) -> tuple[int, list[list[str]], list[int]]:
    """Palm body, each finger's moving joints (palm outward), each finger's distal body."""
    m = fk.model
    children = _children(m)
    joint_body = {name: int(m.jnt_bodyid[jid]) for name, jid in fk.jid.items()}
    moving_bodies = set(joint_body.values())
    leaves = [b for b in range(1, m.nbody) if not children[b]]
    chains = {leaf: _chain(m, leaf) for leaf in leaves}
    candidates = [leaf for leaf in leaves if moving_bodies & set(chains[leaf])]
    if not candidates:
        raise DescriptorError(f"{fk.label}: no moving joint leads to a leaf link: no fingers")
    while True:
        common = chains[candidates[0]]
        for leaf in candidates[1:]:
            n = 0
            while n < min(len(common), len(chains[leaf])) and common[n] == chains[leaf][n]:
                n += 1
            common = common[:n]
        depth = len(common)
        # one finger (or fingers sharing every joint): the palm is above the last joint
        while depth > 1 and not any(
            moving_bodies & set(chains[leaf][depth:]) for leaf in candidates
        ):
            depth -= 1
        palm = common[depth - 1] if depth else 1
        kept = [leaf for leaf in candidates if moving_bodies & set(chains[leaf][depth:])]
        if kept == candidates or not kept:
            break
        candidates = kept
    by_distal: dict[int, list[str]] = {}
    for leaf in candidates:
        below = chains[leaf][depth:]
        moving = [b for b in below if b in moving_bodies]
        distal = moving[-1]
        names = [n for b in below for n, jb in joint_body.items() if jb == b]
        by_distal.setdefault(distal, names)
    order = sorted(by_distal, key=lambda b: b)
    return palm, [by_distal[b] for b in order], order


def _rigid_set(m: mujoco.MjModel, body: int, stop: set[int]) -> list[int]:
    """``body`` and every descendant joined to it without a joint (its rigid set)."""
    children = _children(m)
    out, stack = [], [body]
    while stack:
        b = stack.pop()
        out.append(b)
        stack.extend(c for c in children[b] if int(m.body_jntnum[c]) == 0 and c not in stop)
    return out


def _tip(work: _Work, distal: int, joints: Sequence[str]) -> tuple[int, FloatArray, bool]:
    """The geometric tip of a finger: (body, point in the body frame, found on geometry)."""
    fk = work.fk
    fk.set(work.q)
    m = fk.model
    first = fk.jid[joints[0]]
    base = fk.data.xanchor[first].copy()
    bodies = _rigid_set(m, distal, set())
    points = fk.geometry_points(bodies)
    origins = np.array([fk.data.xpos[b] for b in bodies])
    R = fk.data.xmat[distal].reshape(3, 3)
    p = fk.data.xpos[distal]
    if points.shape[0] == 0:
        far = origins[np.argmax(np.linalg.norm(origins - base, axis=1))]
        return distal, R.T @ (far - p), False
    direction = fk.data.xpos[distal] - base
    if np.linalg.norm(direction) < 5e-3:
        direction = points.mean(axis=0) - base
    direction = _unit(direction)
    along = points @ direction
    cap = points[along >= along.max() - CAP]
    return distal, R.T @ (cap.mean(axis=0) - p), True


def _aperture(tips: FloatArray, thumb: int) -> float:
    others = [i for i in range(len(tips)) if i != thumb]
    if not others:
        return 0.0
    return float(np.mean(np.linalg.norm(tips[others] - tips[thumb], axis=1)))


def _spread(tips: FloatArray, members: Sequence[int]) -> float:
    if len(members) < 2:
        return 0.0
    pts = tips[list(members)]
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    return float(d.sum() / (len(members) * (len(members) - 1)))


def _finger_actuated(work: _Work, f: int) -> list[int]:
    """Indices (in the actuated vector) of the joints that drive finger ``f``."""
    fk = work.fk
    index = {j: i for i, j in enumerate(fk.actuated)}
    out: list[int] = []
    for joint in work.finger_joints[f]:
        leader = fk.leader_of.get(joint, joint)
        if leader in index and index[leader] not in out:
            out.append(index[leader])
    return out


def _opposition(work: _Work, rng: np.random.Generator) -> list[float]:
    """Per finger: the closest its own joints bring its tip to the other tips, relative to the
    distance at the reference pose (smaller = opposes more)."""
    fk = work.fk
    reference = work.tips(work.q)
    scores = []
    for f in range(len(work.tip_bodies)):
        others = [i for i in range(len(reference)) if i != f]
        if not others:  # a one-finger hand opposes nothing
            scores.append(1.0)
            continue
        start = float(np.mean(np.linalg.norm(reference[others] - reference[f], axis=1)))
        joints = _finger_actuated(work, f)
        best = start
        samples = rng.uniform(size=(300, len(joints)))
        grid = np.array([[a] * len(joints) for a in (0.0, 0.25, 0.5, 0.75, 1.0)])
        for s in np.vstack([samples, grid]):
            q = work.q.copy()
            for k, j in enumerate(joints):
                q[j] = fk.lower[j] + s[k] * (fk.upper[j] - fk.lower[j])
            tip = work.tips(q)[f]
            best = min(best, float(np.mean(np.linalg.norm(reference[others] - tip, axis=1))))
        scores.append(best / start if start > 0 else 1.0)
    return scores


def _sweep(
    work: _Work, j: int, q: FloatArray, window: tuple[float, float] | None = None, steps: int = 9
) -> FloatArray:
    """Fingertips (steps, f, 3) with joint ``j`` swept from ``q`` over ``window`` (its whole
    range by default)."""
    fk = work.fk
    out = []
    low, high = window if window is not None else (fk.lower[j], fk.upper[j])
    for value in np.linspace(low, high, steps):
        qs = q.copy()
        qs[j] = value
        out.append(work.tips(qs))
    return np.array(out)


def analyse_source(
    source: UrdfSource,
    label: str,
    *,
    origin: Mapping[str, float] | None = None,
    seed: int = 0,
) -> HandAnalysis:
    """Analyse the hand in a processed URDF (see the module docstring). ``origin`` values
    (joint -> rad or m) replace the computed ones; spread signs are read at the origin.

    Raises :class:`~retarget.errors.DescriptorError` when the model has no finger (no moving
    joint leads to a leaf link).
    """
    fk = _Model(source, label)
    if not fk.actuated:
        raise DescriptorError(f"{label}: the model has no actuated joint below its root")
    rng = np.random.default_rng(seed)
    q_ref = _reference(fk)
    palm, finger_joints, distal = _find_fingers(fk)
    work = _Work(fk, q_ref, palm, finger_joints, [], [], [])
    for joints, body in zip(finger_joints, distal):
        tip_body, local, geometric = _tip(work, body, joints)
        work.tip_bodies.append(tip_body)
        work.tip_local.append(local)
        work.from_geometry.append(geometric)
    _fold_linkages(work)
    if len(work.tip_bodies) == 1:
        _add_fixed_jaw(work)
    n_fingers = len(work.tip_bodies)
    scores = _opposition(work, rng)
    thumb = int(np.argmin(scores)) if n_fingers > 1 else 0
    if n_fingers == 2 and abs(scores[0] - scores[1]) < 0.05 * max(scores):
        thumb = 0  # a symmetric gripper: either finger is the "thumb"; take the first
    tips = work.tips(q_ref)
    bases = _bases(work)
    others = [i for i in range(n_fingers) if i != thumb]
    pointing = _unit(np.mean(tips[others or [thumb]] - bases[others or [thumb]], axis=0))
    ordered, across = _lateral_order(thumb, others, tips, bases, pointing)
    palm_axes, palm_origin, along_thumb, side = _palm_frame(
        work, thumb, ordered, tips, bases, across
    )
    work.palm_rotation_axes = palm_axes
    names = _name_fingers(thumb, ordered)
    findings, chosen = _tag_joints(work, thumb, ordered, names, across, dict(origin or {}))
    rank = {name: k for k, name in enumerate(FINGER_NAMES)}
    fingers = tuple(
        Finger(
            name=names[f],
            joints=tuple(work.finger_joints[f]),
            tip_link=fk.model.body(work.tip_bodies[f]).name,
            tip_xyz=_triple(work.tip_local[f]),
            base=_triple((bases[f] - palm_origin) @ palm_axes),
            tip=_triple((tips[f] - palm_origin) @ palm_axes),
            from_geometry=work.from_geometry[f],
        )
        for f in sorted(range(n_fingers), key=lambda f: rank.get(names[f], len(rank) + f))
    )
    return HandAnalysis(
        label=label,
        palm_link=fk.model.body(palm).name,
        palm_xyz=_triple(palm_origin),
        palm_rpy=matrix_to_rpy(palm_axes),
        side=side,
        closes_along_thumb=along_thumb,
        fingers=fingers,
        joints=tuple(findings),
        origin=chosen,
        has_geometry=any(work.from_geometry),
        palm_rotation=palm_axes,
    )


def _triple(v: FloatArray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _bases(work: _Work) -> FloatArray:
    """Each finger's base (its first joint's anchor) in the palm body frame at the reference."""
    fk = work.fk
    fk.set(work.q)
    R = fk.data.xmat[work.palm_body].reshape(3, 3)
    p = fk.data.xpos[work.palm_body]
    return np.array(
        [
            (fk.data.xanchor[fk.jid[joints[0]]] - p) @ R if joints else tip
            for joints, tip in zip(work.finger_joints, work.tips(work.q))
        ]
    )


def _add_fixed_jaw(work: _Work) -> None:
    """A hand with one moving finger that closes against a fixed jaw of its palm (a one-jaw
    gripper): the cap of the palm's geometry farthest along the finger becomes a fingertip
    without joints, when it reaches at least half as far as the finger's tip."""
    fk = work.fk
    fk.set(work.q)
    moving = {int(fk.model.jnt_bodyid[fk.jid[j]]) for j in work.finger_joints[0]}
    bodies = _rigid_set(fk.model, work.palm_body, moving)
    R = fk.data.xmat[work.palm_body].reshape(3, 3)
    p = fk.data.xpos[work.palm_body]
    points = (fk.geometry_points(bodies) - p) @ R
    if points.shape[0] == 0:
        return
    tip = work.tips(work.q)[0]
    base = _bases(work)[0]
    direction = _unit(tip - base)
    along = points @ direction
    cap = points[along >= along.max() - CAP].mean(axis=0)
    if float(np.linalg.norm(cap)) < 0.5 * float(np.linalg.norm(tip)):
        return
    work.finger_joints.append([])
    work.tip_bodies.append(work.palm_body)
    work.tip_local.append(cap)
    work.from_geometry.append(True)


def _fold_linkages(work: _Work) -> None:
    """Drop leaves that are linkage bars or passive stubs: any leaf reaching less than 0.35 as
    far from the palm as the longest finger (a motor or sensor link), and a chain driven only
    by joints that also drive a longer finger, whose tip reaches less than half as far, or
    moves the same way as that finger's tip and stays within its own length of it (at the
    reference and at both ends of the ranges)."""
    fk = work.fk
    tips = work.tips(work.q)
    opened, closed = work.tips(fk.lower), work.tips(fk.upper)
    bases = _bases(work)
    reach = np.linalg.norm(tips, axis=1)
    drivers = [set(_finger_actuated(work, f)) for f in range(len(tips))]
    keep: list[int] = []

    def follows(f: int, k: int) -> bool:
        """Tip f moves with tip k (the same way) and stays near it: a linkage bar of k."""
        near = max(float(np.linalg.norm(tips[f] - bases[f])), 5e-3)
        step_f, step_k = closed[f] - opened[f], closed[k] - opened[k]
        same_way = float(_unit(step_f) @ _unit(step_k)) > 0.5
        apart = max(float(np.linalg.norm(t[f] - t[k])) for t in (tips, opened, closed))
        return same_way and apart < near

    for f in (int(i) for i in np.argsort(-reach)):
        stub = bool(keep) and reach[f] < 0.35 * reach[keep[0]]  # a motor or sensor link
        folded = stub or any(
            drivers[f] <= drivers[k] and (reach[f] < 0.5 * reach[k] or follows(f, k)) for k in keep
        )
        if not folded:
            keep.append(f)
    keep.sort()
    work.finger_joints = [work.finger_joints[f] for f in keep]
    work.tip_bodies = [work.tip_bodies[f] for f in keep]
    work.tip_local = [work.tip_local[f] for f in keep]
    work.from_geometry = [work.from_geometry[f] for f in keep]


def _closing_motion(work: _Work, fingers: Sequence[int], across: FloatArray) -> FloatArray:
    """Mean tip displacement (palm body frame) of ``fingers`` when each of their flexion-like
    joints (axis across the fingers, when there is such an axis) moves toward the side with
    the larger range from the reference (flexion outranges extension)."""
    fk = work.fk
    q = work.q.copy()
    fk.set(q)
    body_R = fk.data.xmat[work.palm_body].reshape(3, 3)
    for f in fingers:
        for j in _finger_actuated(work, f):
            axis = body_R.T @ fk.data.xaxis[fk.jid[fk.actuated[j]]]
            if np.any(across) and not fk.prismatic[j] and abs(float(axis @ across)) < 0.6:
                continue
            up, down = fk.upper[j] - q[j], q[j] - fk.lower[j]
            q[j] += 0.5 * up if up >= down else -0.5 * down
    before, after = work.tips(work.q), work.tips(q)
    return np.mean(after[list(fingers)] - before[list(fingers)], axis=0)


def _palm_frame(
    work: _Work,
    thumb: int,
    others: list[int],
    tips: FloatArray,
    bases: FloatArray,
    across: FloatArray,
) -> tuple[FloatArray, FloatArray, bool, str]:
    """Palm axes (columns x, y, z in the palm body frame), origin, whether the hand closes
    along the thumb axis, and the side; ``others`` are the non-thumb fingers in lateral order."""
    fk = work.fk
    fingers = others if len(others) >= 2 else list(range(len(tips)))
    pointing = _unit(np.mean(tips[fingers] - bases[fingers], axis=0))
    fk.set(work.q)
    finger_bodies = {
        int(fk.model.jnt_bodyid[fk.jid[joints[0]]]) for joints in work.finger_joints if joints
    }
    palm_bodies = _rigid_set(fk.model, work.palm_body, finger_bodies)
    R = fk.data.xmat[work.palm_body].reshape(3, 3)
    p = fk.data.xpos[work.palm_body]
    points = (fk.geometry_points(palm_bodies) - p) @ R
    if points.shape[0] == 0:
        points = np.zeros((1, 3))
    along = points @ pointing

    def across_z(v: FloatArray, z: FloatArray) -> FloatArray:
        return _unit(v - (v @ z) * z)

    thumb_point = (bases[thumb] + tips[thumb]) / 2 if len(tips) > 1 else bases[thumb]
    closing = _closing_motion(work, others, across) if others else np.zeros(3)
    to_thumb = across_z(thumb_point - bases.mean(axis=0), pointing)
    along_thumb = len(others) <= 1 or abs(float(across_z(closing, pointing) @ to_thumb)) > 0.7
    if along_thumb:
        target = bases.mean(axis=0)
    elif len(others) >= 3:
        target = bases[others[1]]
    else:
        target = bases[others].mean(axis=0)
    origin = target + (along.min() - target @ pointing) * pointing
    z = pointing
    to_thumb = across_z(thumb_point - origin, z)
    if along_thumb or not np.any(closing):
        y = to_thumb if np.any(to_thumb) else across_z(np.array([0.0, 1.0, 0.0]), z)
        x = np.cross(y, z)
        side = "right" if len(others) >= 2 else "none"
    else:
        x = across_z(closing, z)
        y = np.cross(z, x)
        side = "right" if float(y @ to_thumb) > 0 else "left"
    u, _, vt = np.linalg.svd(np.column_stack([x, y, z]))
    return u @ vt, origin, along_thumb, side


def _lateral_order(
    thumb: int, others: list[int], tips: FloatArray, bases: FloatArray, pointing: FloatArray
) -> tuple[list[int], FloatArray]:
    """Non-thumb fingers ordered across the palm from the thumb's side, and the unit axis
    across the fingers (zero when there are fewer than two non-thumb fingers)."""
    if len(others) < 2:
        return list(others), np.zeros(3)
    pts = tips[others] - (tips[others] @ pointing)[:, None] * pointing
    centred = pts - pts.mean(axis=0)
    across = _unit(np.linalg.svd(centred, full_matrices=False)[2][0])
    thumb_side = bases[thumb] - pts.mean(axis=0)
    if float(across @ thumb_side) < 0:
        across = -across
    return sorted(others, key=lambda f: -float(tips[f] @ across)), across


def _name_fingers(thumb: int, ordered: list[int]) -> dict[int, str]:
    """Thumb, then index, middle, ring, pinkie across the palm; ``finger_K`` beyond."""
    names = {thumb: "thumb"}
    for k, f in enumerate(ordered):
        names[f] = FINGER_NAMES[k + 1] if k + 1 < len(FINGER_NAMES) else f"finger_{k + 1}"
    return names


def _probe(fk: _Model, q_ref: FloatArray) -> FloatArray:
    """The pose measurements start from: every joint 20 % of its range toward its longer side
    from the reference (fingers slightly bent, so base rotations move the tips)."""
    up, down = fk.upper - q_ref, q_ref - fk.lower
    span = fk.upper - fk.lower
    return np.where(
        up >= down, q_ref + np.minimum(0.2 * span, up), q_ref - np.minimum(0.2 * span, down)
    )


@dataclass
class _Effect:
    """What moving one joint does, measured around a pose."""

    moved: FloatArray  # per finger: largest tip displacement over the whole range [m]
    motion: FloatArray  # unit main direction of the primary finger's tip (palm body frame)
    aperture: float  # aperture change over the local window [m]
    primary: int


def _window(fk: _Model, j: int, centre: float, fraction: float = 0.15) -> tuple[float, float]:
    span = fk.upper[j] - fk.lower[j]
    return (max(fk.lower[j], centre - fraction * span), min(fk.upper[j], centre + fraction * span))


def _effect(work: _Work, j: int, q: FloatArray, thumb: int) -> _Effect:
    fk = work.fk
    here = work.tips(q)
    moved = np.linalg.norm(_sweep(work, j, q) - here[None], axis=-1).max(axis=0)
    sweep = _sweep(work, j, q, _window(fk, j, float(q[j])))
    primary = int(np.argmax(moved))
    displacement = sweep[:, primary] - sweep[0, primary]
    aperture = _aperture(sweep[-1], thumb) - _aperture(sweep[0], thumb) if len(here) > 1 else 0.0
    motion = _principal(displacement) if np.abs(displacement).max() > 0 else np.zeros(3)
    return _Effect(moved, motion, aperture, primary)


def _tag_joints(
    work: _Work,
    thumb: int,
    ordered: list[int],
    names: dict[int, str],
    across: FloatArray,
    given: Mapping[str, float],
) -> tuple[list[JointFinding], dict[str, float]]:
    """Tag, sign and origin of every actuated joint (see the module docstring); ``given``
    origin values replace the computed ones.

    Joints are classified where the fingers are straight (the reference pose) unless a joint
    barely moves its tip there (a base rotation of a straight finger), then where they are
    bent (the probe pose); size and curl signs come from the aperture around the reference;
    spread signs from the fingertip spread around the origin (a tag's sign is read there: a
    base twist spreads the tips one way when the finger is bent one way, the other way when it
    is bent the other way).
    """
    fk = work.fk
    q_probe = _probe(fk, work.q)
    n_tips = len(work.tip_bodies)
    thumb_joints = _finger_actuated(work, thumb) if n_tips > 1 else []
    centre = ordered[1] if len(ordered) >= 3 else None
    palm_chain = set(_chain(fk.model, work.palm_body))
    flexions_seen: dict[int, int] = {}
    first: list[tuple[str, str, str]] = []
    effects: list[_Effect] = []
    for j in range(len(fk.actuated)):
        at_ref = _effect(work, j, work.q, thumb)
        at_probe = _effect(work, j, q_probe, thumb)
        moved = np.maximum(at_ref.moved, at_probe.moved)
        step_ref = float(at_ref.moved[at_ref.primary])
        effect = at_ref if step_ref >= 0.2 * float(at_probe.moved[at_probe.primary]) else at_probe
        effect = _Effect(
            moved, effect.motion, at_ref.aperture or at_probe.aperture, int(np.argmax(moved))
        )
        effects.append(effect)
        first.append(
            _classify(
                work, j, effect, thumb, thumb_joints, centre, across, palm_chain, flexions_seen
            )
        )
    origin = {
        joint: given[joint] if joint in given else _origin_value(work, j, first[j][0], thumb)
        for j, joint in enumerate(fk.actuated)
    }
    q_origin = np.array([origin[joint] for joint in fk.actuated])
    findings: list[JointFinding] = []
    fk.set(work.q)
    body_R = fk.data.xmat[work.palm_body].reshape(3, 3)
    for j, joint in enumerate(fk.actuated):
        tag, role, reason = first[j]
        effect = effects[j]
        group = (
            list(range(n_tips))
            if effect.primary == thumb
            else [f for f in range(n_tips) if f != thumb]
        )
        d_spread = 0.0
        for pose in (q_origin, q_probe):  # a straight finger's base twist moves no tip
            sweep = _sweep(work, j, pose, _window(fk, j, float(pose[j]), 0.05))
            if effect.primary == thumb and ordered and np.any(across):
                measure = [abs(float((t[thumb] - t[ordered].mean(axis=0)) @ across)) for t in sweep]
            else:
                measure = [_spread(t, group) for t in sweep]
            d_spread = measure[-1] - measure[0]
            if abs(d_spread) > 2e-4:
                break
        if role == "spread" and tag != "none":
            tag = "spread" if d_spread >= 0 else "-spread"
        axis_palm = work.palm_rotation_axes.T @ (body_R.T @ fk.data.xaxis[fk.jid[joint]])
        findings.append(
            JointFinding(
                joint=joint,
                tag=tag,
                finger=names.get(effect.primary, "?") if role not in ("wrist", "still") else "-",
                role=role,
                tip_motion_mm=1e3 * float(effect.moved.max()),
                aperture_change_mm=1e3 * effect.aperture,
                spread_change_mm=1e3 * d_spread,
                axis=_triple(axis_palm),
                reason=reason,
            )
        )
    return findings, origin


def _classify(
    work: _Work,
    j: int,
    effect: _Effect,
    thumb: int,
    thumb_joints: list[int],
    centre: int | None,
    across: FloatArray,
    palm_chain: set[int],
    flexions_seen: dict[int, int],
) -> tuple[str, str, str]:
    """(tag, role, reason) of one joint; spread signs are settled later."""
    fk = work.fk
    joint = fk.actuated[j]
    if effect.moved.max() < STILL:
        body = int(fk.model.jnt_bodyid[fk.jid[joint]])
        role = "wrist" if body in palm_chain else "still"
        return "none", role, "moves no fingertip relative to the palm"
    closes = "-" if effect.aperture < 0 else ""
    opens = "" if effect.aperture < 0 else "-"
    primary = effect.primary
    if primary == thumb and j in thumb_joints:
        k, n = thumb_joints.index(j), len(thumb_joints)
        if k == n - 1 and n > 1:
            return opens + "curl", "flexion", f"last thumb joint ({k + 1} of {n})"
        if k == n - 2 or n == 1:
            return closes + "size", "flexion", f"thumb joint {k + 1} of {n}: closes the grasp"
        return "spread", "spread", f"thumb base joint {k + 1} of {n}"
    fk.set(work.q)
    body_R = fk.data.xmat[work.palm_body].reshape(3, 3)
    axis_body = body_R.T @ fk.data.xaxis[fk.jid[joint]]
    has_across = bool(np.any(across))
    lateral = abs(float(effect.motion @ across)) if has_across else 0.0
    axis_across = abs(float(axis_body @ across)) if has_across else 1.0
    if lateral > 0.7:
        if primary == centre:
            return "none", "spread", "abduction of the centre finger (the hand's centre line)"
        return "spread", "spread", f"moves the tip across the fingers ({lateral:.2f})"
    if fk.prismatic[j] or axis_across >= 0.6:
        count = flexions_seen.get(primary, 0)
        flexions_seen[primary] = count + 1
        if count == 0:
            return closes + "size", "flexion", "first flexion of the finger"
        return opens + "curl", "flexion", f"flexion {count + 1} along the finger"
    return closes + "size", "roll", "base roll: moves the finger toward the palm"


def _principal(displacements: FloatArray) -> FloatArray:
    """The main direction of a swept tip's displacements (3,)."""
    centred = displacements - displacements.mean(axis=0)
    direction = np.linalg.svd(centred, full_matrices=False)[2][0]
    return np.asarray(direction, dtype=float)


def _origin_value(work: _Work, j: int, tag: str, thumb: int) -> float:
    """Open, relaxed origin of one joint (see the module docstring): 15 % of the way toward
    closing from 0, or from the open limit when 0 leaves the hand (nearly) closed: within the
    last 10 % of the aperture this joint spans (a gripper whose 0 is shut)."""
    fk = work.fk
    axis, sign = parse_tag(tag)
    lo, hi = float(fk.lower[j]), float(fk.upper[j])
    if axis is None or axis == 0:
        return float(work.q[j])
    closes_up = (sign < 0) if axis == 1 else (sign > 0)
    closed, opened = (hi, lo) if closes_up else (lo, hi)
    start = min(max(0.0, lo), hi)
    if len(work.tip_bodies) > 1:
        values = np.linspace(lo, hi, 21)
        aperture = [_aperture(t, thumb) for t in _sweep(work, j, work.q, (lo, hi), 21)]
        at_zero = float(np.interp(start, values, aperture))
        span = max(aperture) - min(aperture)
        if span > 0 and (at_zero - min(aperture)) < 0.1 * span:
            start = opened
    if abs(start - closed) < 1e-9:
        start = opened
    return start + 0.15 * (closed - start)
