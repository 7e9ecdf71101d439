"""Tracked hand keypoints -> the human model's 23 joint angles (the one owner of the fit).

A frame of 21 keypoints in MediaPipe's order (:mod:`retarget.mappings.keypoints`; other
layouts convert with :mod:`retarget.mappings.keypoint_layouts`) becomes joint values of the
human model (``retarget.load_hand("human")``, or ``human_left`` for a left hand), so that every
mapping method can be driven by a camera or a headset (:meth:`Mapping.map_keypoints
<retarget.mappings.base.Mapping.map_keypoints>`).

**The model's keypoints** (:func:`model_keypoints`, the definition the fit inverts), in the
model's palm frame [m]: the wrist is the palm frame's origin (the wrist joint centre); the thumb
CMC is the centre of the thumb's two base joints (``thumb_rotate``, ``thumb_abduction``); the
MCP of a finger the centre of its abduction and MCP joints (the little finger's sits on the palm
arch); PIP, DIP, thumb MCP and IP the centres of those joints; the tips the descriptor's
fingertip frames.

**The fit**, per frame:

1. *Hand frame*: origin at the wrist, +z toward the middle-finger MCP, +y toward the index MCP
   from the ring MCP (its z part removed), +x = y x z; the same frame of the model's keypoints
   (all four points are rigid in its palm) maps the keypoints into the model's palm frame.
   (The ring MCP, not the little finger's as in :func:`~retarget.mappings.keypoints.hand_frames`:
   the model's little-finger MCP moves with the palm arch.) A left hand is mirrored first and
   fitted as a right one: the left model is the right one's mirror image, joint for joint.
2. *Operator scale*: the ratio of the operator's palm length (wrist to middle MCP) to the
   model's, the running mean over the frames since :meth:`KeypointFit.reset` (or a fixed
   ``scale``). It places the little-finger MCP against the model's palm arch; the angles
   themselves come from bone directions and do not depend on it.
3. *Palm arch*: the angle about the arch axis between the model's little-finger MCP and the
   scaled keypoint.
4. *Fingers*, closed form: the abduction from the proximal (MCP) bone's direction across the
   palm (its y-z part; as the finger flexes toward the palm normal and that part shrinks
   below 30 % of the bone, the distal bones, turned to point away from the wrist, count in;
   a finger pointing straight out of the palm keeps the previous frame's abduction), each
   flexion the angle between consecutive bones projected on the finger's flexion plane (the
   little finger's bones first turned back by the arch).
5. *Thumb*: its MCP and IP flexions are closed form (the bone angles in the metacarpal's
   flexion plane); its two base angles (rotation, abduction) come from the metacarpal's
   direction and the thumb's flexion plane: ``iterations`` damped Gauss-Newton steps on the
   keypoints of the thumb (each bone's vector at the model's length, so that an operator's
   longer or shorter thumb segments do not bend the fit; the flexions eliminated in closed
   form), warm-started from the previous frame, pulled toward it by ``smoothing`` (the
   thumb's rotation is barely visible when its metacarpal points along the rotation axis,
   which tracked hands often do) and weakly toward the model's origin, each step at most
   ``max_step`` and within the limits. The closed form (the two exact solutions for the
   metacarpal's direction, Paden-Kahan subproblem 2) starts the first frame after a reset,
   and is tried whenever the tracked fit is lost (its bone error above ``relock`` [m], or four
   times the previous frame's and more than (0.5 mm)^2 in squared error): it is taken when
   its squared error is under a quarter of the tracked one's.

Every angle is clipped to the model's limits; the wrist joints stay at 0 (the keypoints give
the hand frame, not the forearm). The keypoints' own positions are not matched (bone
directions are): on the bundled MediaPipe sample the fitted model's keypoints, at the
operator's scale, lie 12 mm from the tracked ones on average (the operator's proportions
and the tracker's non-rigid palm against the model's). One frame costs about 24 us
(:meth:`KeypointFit.fit_frame`, the live loop's path, Python floats where numpy's per-call
cost would dominate); :meth:`KeypointFit.fit_frames` fits a recording with the alignment,
scale, arch and fingers vectorised and the thumb frame by frame (it is warm-started), giving
the same values.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from retarget.arrays import check_points
from retarget.errors import InputError, MappingError, choice_list
from retarget.mappings.keypoints import KEYPOINT_NAMES
from retarget.mappings.options import resolve_options
from retarget.model.hand import Hand
from retarget.model.kinematics import HandKinematics
from retarget.model.mirror import S as _MIRROR

FloatArray = NDArray[np.float64]

#: the model's keypoints: the human model's frame (joint frames carry the joint's name) behind
#: each MediaPipe keypoint; ``palm`` and ``tip:FINGER`` name the descriptor's frames
KEYPOINT_FRAMES: tuple[str, ...] = (
    "palm",
    "thumb_rotate",
    "thumb_mcp",
    "thumb_ip",
    "tip:thumb",
    "index_mcp",
    "index_pip",
    "index_dip",
    "tip:index",
    "middle_mcp",
    "middle_pip",
    "middle_dip",
    "tip:middle",
    "ring_mcp",
    "ring_pip",
    "ring_dip",
    "tip:ring",
    "pinkie_mcp",
    "pinkie_pip",
    "pinkie_dip",
    "tip:pinkie",
)
FINGERS = ("index", "middle", "ring", "pinkie")
THUMB_JOINTS = ("thumb_rotate", "thumb_abduction", "thumb_mcp", "thumb_ip")
ARCH_JOINT = "palm_arch"
WRIST_JOINTS = ("wrist_pitch", "wrist_yaw")
#: keypoint indices of each finger's MCP, PIP, DIP and tip
FINGER_POINTS = ((5, 6, 7, 8), (9, 10, 11, 12), (13, 14, 15, 16), (17, 18, 19, 20))
THUMB_POINTS = (1, 2, 3, 4)
_ALIGNED = 0.999  # |cos| above which two model axes count as parallel
_PROXIMAL = 0.3  # below this share of its length across the palm, the proximal bone alone
#                  no longer tells the abduction: the distal bones count in, more as it shrinks
_DEGENERATE = 0.05  # a finger spanning less than this share (of its proximal bone's length)
#                     across the palm keeps the previous frame's abduction
_FIT_FLOOR = 2.5e-7  # [m^2]: a thumb error rise above 4x the last frame's plus (0.5 mm)^2 is a jump


def keypoint_frames(hand: Hand) -> tuple[str, ...]:
    """The 21 frames of ``hand`` behind its keypoints (:data:`KEYPOINT_FRAMES` resolved: the
    palm frame and the fingertip frames of the descriptor); :class:`MappingError` when the
    hand lacks one (it is not the human model)."""
    frames = []
    for name in KEYPOINT_FRAMES:
        if name == "palm":
            frame = hand.palm_frame or ""
        elif name.startswith("tip:"):
            frame = hand.fingertip_frames.get(name[4:], "")
        else:
            frame = name
        if not frame or not hand.model.existFrame(frame):
            raise MappingError(
                f"keypoints are fitted to the human hand model; hand {hand.name!r} has no "
                f"{name.replace('tip:', 'fingertip ')!r} (keypoint frames: "
                f"{choice_list(KEYPOINT_FRAMES)}); use human or human_left as the master"
            )
        frames.append(frame)
    return tuple(frames)


def model_keypoints(hand: Hand, q: ArrayLike) -> FloatArray:
    """The model's 21 keypoints (MediaPipe order, see the module docstring) in its palm frame
    [m] for joint values (n,) -> (21, 3) or (T, n) -> (T, 21, 3), by Pinocchio."""
    kin = HandKinematics(hand)
    T = kin.root_placements(q, keypoint_frames(hand))
    palm = T[..., :1, :, :]
    rel = T[..., :, :3, 3] - palm[..., 0, :3, 3][..., None, :]
    return np.einsum("...ji,...kj->...ki", palm[..., 0, :3, :3], rel)


@dataclass(frozen=True)
class KeypointFitOptions:
    """Options of :class:`KeypointFit` (see the module docstring).

    ``scale``: the operator's palm length over the model's (None: estimated from the
    keypoints, a running mean); ``iterations``: Gauss-Newton steps of the thumb's base angles
    per frame (1..20); ``smoothing`` [m^2/rad^2]: the pull of those angles toward the previous
    frame (1e-4: 0.1 rad costs as much as a 1 mm bone error); ``origin_pull`` [m^2/rad^2]: the
    pull toward the model's origin (a tie-breaker); ``max_step`` [rad]: the largest change of
    either angle in one step; ``relock`` [m]: a thumb fitting worse than this (bone error,
    root of the sum of squares) is tried again from the closed form.
    """

    scale: float | None = None
    iterations: int = 1
    smoothing: float = 1e-4
    origin_pull: float = 1e-6
    max_step: float = 0.25
    relock: float = 0.02

    def __post_init__(self) -> None:
        def number(name: str, value: Any, low: float, high: float = math.inf) -> None:
            ok = (
                isinstance(value, (int, float))
                and not isinstance(value, bool)
                and math.isfinite(value)
                and low <= value <= high
            )
            if not ok:
                raise MappingError(
                    f"keypoint fit option {name!r} must be a finite number in "
                    f"[{low:g}, {high:g}], got {value!r}"
                )

        if self.scale is not None:
            number("scale", self.scale, 1e-3, 1e3)
        if (
            isinstance(self.iterations, bool)
            or not isinstance(self.iterations, int)
            or not 1 <= self.iterations <= 20
        ):
            raise MappingError(
                f"keypoint fit option 'iterations' must be an integer in 1..20, got "
                f"{self.iterations!r}"
            )
        number("smoothing", self.smoothing, 0.0, 1.0)
        number("origin_pull", self.origin_pull, 0.0, 1.0)
        number("max_step", self.max_step, 1e-3, math.pi)
        number("relock", self.relock, 0.0, 1.0)


def _unit(v: FloatArray) -> FloatArray:
    return np.asarray(v / np.linalg.norm(v))


def _hand_frame(wrist: FloatArray, index: FloatArray, middle: FloatArray, ring: FloatArray) -> Any:
    """Rotation (T, 3, 3) (columns x, y, z) of the fit's hand frame, and the palm lengths (T,)."""
    z = middle - wrist
    length = np.sqrt(np.einsum("ti,ti->t", z, z))
    across = index - ring
    bad = np.flatnonzero(length < 1e-6)
    if bad.size == 0:
        z = z / length[:, None]
        across = across - np.einsum("ti,ti->t", across, z)[:, None] * z
        width = np.sqrt(np.einsum("ti,ti->t", across, across))
        bad = np.flatnonzero(width < 1e-6)
    if bad.size:
        raise InputError(
            f"keypoints: frame {bad[0]}: the wrist (0), index MCP (5), middle MCP (9) and ring "
            "MCP (13) do not span a palm, so no hand frame can be built; keypoints must follow "
            "MediaPipe's order"
        )
    y = across / width[:, None]
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1), length


class KeypointFit:
    """The fit of one human hand model (``human`` or ``human_left``) to keypoints, with its own
    warm-start state (see the module docstring). :meth:`fit` takes (21, 3) or (T, 21, 3)
    keypoints [m] in MediaPipe's order and returns (n,) or (T, n) joint values within the
    limits; frames are fitted in order, each warm-started from the one before."""

    def __init__(self, hand: Hand, options: KeypointFitOptions | None = None, **keywords: Any):
        self.options = opts = resolve_options(KeypointFitOptions, options, keywords, "keypoint fit")
        self.hand = hand
        self.left = hand.side == "left"
        names = list(hand.joint_names)
        needed = [
            *WRIST_JOINTS,
            *THUMB_JOINTS,
            ARCH_JOINT,
            *(f"{f}_{j}" for f in FINGERS for j in ("abduction", "mcp", "pip", "dip")),
        ]
        missing = [j for j in needed if j not in names]
        if missing:
            raise MappingError(
                f"keypoints are fitted to the human hand model; hand {hand.name!r} lacks the "
                f"joints {choice_list(missing)}; use human or human_left as the master"
            )
        self.frames = keypoint_frames(hand)
        self._index = {j: names.index(j) for j in needed}
        self._build_geometry()
        self._smoothing = float(opts.smoothing)
        self._origin_pull = float(opts.origin_pull)
        self._max_step = float(opts.max_step)
        self._relock2 = float(opts.relock) ** 2
        self._iterations = int(opts.iterations)
        self._fixed_scale = None if opts.scale is None else float(opts.scale)
        self.reset()

    # ------------------------------------------------------------------ geometry
    def _build_geometry(self) -> None:
        """Read the model at q = 0 (palm frame; mirrored into a right hand for a left model)
        and check that it has the human model's structure."""
        hand = self.hand
        zero = np.zeros(hand.n)
        kin = HandKinematics(hand)
        placements = kin.root_placements(zero, self.frames)
        R_palm, p_palm = placements[0, :3, :3], placements[0, :3, 3]
        points = (placements[:, :3, 3] - p_palm) @ R_palm
        model = hand.model
        data = model.createData()
        pin.computeJointJacobians(model, data, hand.full_configuration(zero))
        axes: dict[str, FloatArray] = {}
        centres: dict[str, FloatArray] = {}
        for name in self._index:
            jid = model.getJointId(name)
            J = pin.getJointJacobian(model, data, jid, pin.ReferenceFrame.WORLD)
            axes[name] = R_palm.T @ J[3:, model.joints[jid].idx_v]
            centres[name] = R_palm.T @ (data.oMi[jid].translation - p_palm)
        if self.left:
            points = points @ _MIRROR
            axes = {k: -(_MIRROR @ v) for k, v in axes.items()}
            centres = {k: _MIRROR @ v for k, v in centres.items()}
        self.model_points = points  # (21, 3), right-hand equivalent, at q = 0

        def fail(what: str) -> MappingError:
            return MappingError(
                f"keypoints are fitted to the human hand model; hand {hand.name!r} does not "
                f"have its structure ({what})"
            )

        x, y, z = np.eye(3)
        R_model, lengths = _hand_frame(
            points[None, 0], points[None, 5], points[None, 9], points[None, 13]
        )
        self._R_model_T = R_model[0].T.copy()
        self.model_palm_length = float(lengths[0])
        # fingers: abduction about +-x, flexions about +y, bones along +z at q = 0
        self._abduction_sign = []
        self._finger_bones = []
        for finger, idx in zip(FINGERS, FINGER_POINTS):
            w = axes[f"{finger}_abduction"]
            if abs(float(w @ x)) < _ALIGNED:
                raise fail(f"{finger}_abduction is not about the palm normal")
            self._abduction_sign.append(-1.0 if w @ x > 0 else 1.0)
            for joint in ("mcp", "pip", "dip"):
                if float(axes[f"{finger}_{joint}"] @ y) < _ALIGNED:
                    raise fail(f"{finger}_{joint} does not flex toward the palm")
            bones = np.diff(points[list(idx)], axis=0)
            if np.any(bones @ z < _ALIGNED * np.linalg.norm(bones, axis=1)):
                raise fail(f"the {finger} finger does not point along +z at zero")
            self._finger_bones.append(np.linalg.norm(bones, axis=1))
        arch = axes[ARCH_JOINT]
        if abs(float(arch @ z)) < _ALIGNED:
            raise fail("the palm arch is not about the finger direction")
        self._arch_sign = 1.0 if arch @ z > 0 else -1.0
        self._arch_centre = centres[ARCH_JOINT]
        self._pinkie_mcp = points[17]
        lever = points[17] - self._arch_centre
        #: the little-finger MCP's distance from the palm arch axis [m], model scale
        self.arch_lever = float(np.linalg.norm(lever - (lever @ z) * z))
        # thumb: two base axes through the CMC, parallel MCP and IP axes, straight at zero
        w1, w2, w3, w4 = (axes[j] for j in THUMB_JOINTS)
        bones = np.diff(points[list(THUMB_POINTS)], axis=0)
        lengths = np.linalg.norm(bones, axis=1)
        b = _unit(bones[0])
        if (
            abs(float(w3 @ w4)) < _ALIGNED
            or np.any(bones @ b < _ALIGNED * lengths)
            or abs(float(w3 @ b)) > 1 - _ALIGNED
            or np.linalg.norm(centres["thumb_rotate"] - points[1]) > 1e-6
            or np.linalg.norm(centres["thumb_abduction"] - points[1]) > 1e-6
        ):
            raise fail("the thumb is not two base joints at the CMC and two parallel flexions")
        w3 = _unit(w3 - (w3 @ b) * b)
        self._thumb_lengths = lengths
        self._w1, self._w2, self._b = w1, w2, b
        # the metacarpal's frame at zero: bone, flexion direction, flexion axis
        self._F0 = np.stack([b, np.cross(w3, b), w3], axis=1)
        K1 = np.array([[0, -w1[2], w1[1]], [w1[2], 0, -w1[0]], [-w1[1], w1[0], 0]])
        self._K1, self._K1K1 = K1, K1 @ K1
        K2 = np.array([[0, -w2[2], w2[1]], [w2[2], 0, -w2[0]], [-w2[1], w2[0], 0]])
        self._K2F0, self._K2K2F0 = K2 @ self._F0, K2 @ K2 @ self._F0
        thumb = [self._index[j] for j in THUMB_JOINTS]
        self._thumb_lower = hand.lower[thumb]
        self._thumb_upper = hand.upper[thumb]
        self._thumb_origin = hand.origin[thumb]
        # the same constants as Python floats, for the one-frame path
        self._c_F0 = self._F0.T.ravel().tolist()
        self._c_K2F0 = self._K2F0.T.ravel().tolist()
        self._c_K2K2F0 = self._K2K2F0.T.ravel().tolist()
        self._c_K1 = K1.ravel().tolist()
        self._c_K1K1 = self._K1K1.ravel().tolist()
        self._c_w1 = w1.tolist()
        self._c_w2 = w2.tolist()
        self._c_b = b.tolist()
        self._c_lengths = tuple(lengths.tolist())
        cross = np.cross(w1, w2)
        self._c_pk = (float(w1 @ w2), float(b @ w2), cross.tolist())
        lo, hi = hand.lower[thumb].tolist(), hand.upper[thumb].tolist()
        self._c_thumb_box = (lo[0], lo[1], hi[0], hi[1])
        self._c_flex_box = (lo[2], lo[3], hi[2], hi[3])
        self._c_thumb_origin = (float(hand.origin[thumb[0]]), float(hand.origin[thumb[1]]))
        self._c_R_model_T = self._R_model_T.ravel().tolist()
        u = self._pinkie_mcp - self._arch_centre
        self._c_arch = (*self._arch_centre[:2].tolist(), float(u[0]), float(u[1]), self._arch_sign)
        self._c_lower = hand.lower.tolist()
        self._c_upper = hand.upper.tolist()
        fingers: list[tuple[int, int, int, int]] = []
        for finger in FINGERS:
            a, m, p, d = (self._index[f"{finger}_{j}"] for j in ("abduction", "mcp", "pip", "dip"))
            fingers.append((a, m, p, d))
        self._finger_joints = fingers
        self._c_fingers = tuple(
            (k[0], k[1], k[2], k[3], j[0], j[1], j[2], j[3], sign)
            for k, j, sign in zip(FINGER_POINTS, fingers, self._abduction_sign)
        )
        self._q_template = [0.0] * hand.n
        self._thumb_joint_index = thumb
        self._arch_index = self._index[ARCH_JOINT]

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the previous frame (warm start) and the running operator scale."""
        self._previous: tuple[float, float] | None = None  # thumb rotation, abduction
        self._previous_error = math.inf
        self._abduction = [0.0, 0.0, 0.0, 0.0]
        self._length_sum = 0.0
        self._length_count = 0

    @property
    def scale(self) -> float:
        """The operator's palm length over the model's: fixed, or the running estimate (1
        before any frame)."""
        if self._fixed_scale is not None:
            return self._fixed_scale
        if self._length_count == 0:
            return 1.0
        return self._length_sum / self._length_count / self.model_palm_length

    # ------------------------------------------------------------------ fitting
    def fit(self, keypoints: ArrayLike) -> FloatArray:
        """Joint values (n,) for keypoints (21, 3), (T, n) for (T, 21, 3)."""
        arr = (
            np.asarray(keypoints, dtype=float)
            if not isinstance(keypoints, np.ndarray)
            else keypoints
        )
        if arr.ndim == 2:
            return self.fit_frame(arr)
        return self.fit_frames(arr)

    def _checked(self, keypoints: ArrayLike) -> FloatArray:
        arr = check_points(keypoints, 21, "keypoints", KEYPOINT_NAMES, "keypoint")
        if self.left:
            arr = arr @ _MIRROR
        return arr

    def fit_frame(self, keypoints: ArrayLike) -> FloatArray:
        """Fit one frame (21, 3) [m] -> (n,): the live loop's path (Python floats where numpy's
        per-call cost would dominate)."""
        P = keypoints
        if (
            type(P) is not np.ndarray
            or P.dtype != np.float64
            or P.shape != (21, 3)
            or not math.isfinite(float(P.sum()))
        ):
            P = self._checked(P)
        elif self.left:
            P = P @ _MIRROR
        rows = P.tolist()
        wx, wy, wz = rows[0]
        ix, iy, iz = rows[5]
        mx, my, mz = rows[9]
        rx, ry, rz = rows[13]
        zx, zy, zz = mx - wx, my - wy, mz - wz
        length = math.sqrt(zx * zx + zy * zy + zz * zz)
        ax, ay, az = ix - rx, iy - ry, iz - rz
        if length < 1e-6:
            _hand_frame(P[None, 0], P[None, 5], P[None, 9], P[None, 13])  # raises
        zx, zy, zz = zx / length, zy / length, zz / length
        d = ax * zx + ay * zy + az * zz
        ax, ay, az = ax - d * zx, ay - d * zy, az - d * zz
        width = math.sqrt(ax * ax + ay * ay + az * az)
        if width < 1e-6:
            _hand_frame(P[None, 0], P[None, 5], P[None, 9], P[None, 13])  # raises
        yx, yy, yz = ax / width, ay / width, az / width
        xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx
        m0, m1, m2, m3, m4, m5, m6, m7, m8 = self._c_R_model_T
        # M = R_input @ R_model^T: keypoint rows times M are the model's palm coordinates (up
        # to the wrist's offset, which bones do not see)
        M = [
            [xx * m0 + yx * m3 + zx * m6, xx * m1 + yx * m4 + zx * m7, xx * m2 + yx * m5 + zx * m8],
            [xy * m0 + yy * m3 + zy * m6, xy * m1 + yy * m4 + zy * m7, xy * m2 + yy * m5 + zy * m8],
            [xz * m0 + yz * m3 + zz * m6, xz * m1 + yz * m4 + zz * m7, xz * m2 + yz * m5 + zz * m8],
        ]
        X = (P @ np.array(M)).tolist()
        if self._fixed_scale is None:
            self._length_sum += length
            self._length_count += 1
        q = self._q_template.copy()
        lower, upper = self._c_lower, self._c_upper
        # palm arch: the little-finger MCP about the arch axis
        cx, cy, ux, uy, sign = self._c_arch
        s = 1.0 / self.scale
        x0, x17 = X[0], X[17]
        vx, vy = (x17[0] - x0[0]) * s - cx, (x17[1] - x0[1]) * s - cy
        arch = sign * math.atan2(ux * vy - uy * vx, ux * vx + uy * vy)
        k = self._arch_index
        lo, hi = lower[k], upper[k]
        arch = lo if arch < lo else hi if arch > hi else arch
        q[k] = arch
        ca, sa = math.cos(sign * arch), math.sin(sign * arch)
        # fingers
        atan2, sin, cos, sqrt = math.atan2, math.sin, math.cos, math.sqrt
        abductions = self._abduction
        for n, (i0, i1, i2, i3, j_ab, j1, j2, j3, ab_sign) in enumerate(self._c_fingers):
            a0, a1, a2, a3 = X[i0], X[i1], X[i2], X[i3]
            b1x, b1y, b1z = a1[0] - a0[0], a1[1] - a0[1], a1[2] - a0[2]
            b2x, b2y, b2z = a2[0] - a1[0], a2[1] - a1[1], a2[2] - a1[2]
            b3x, b3y, b3z = a3[0] - a2[0], a3[1] - a2[1], a3[2] - a2[2]
            if n == 3:  # the little finger: undo the arch
                b1x, b1y = ca * b1x + sa * b1y, ca * b1y - sa * b1x
                b2x, b2y = ca * b2x + sa * b2y, ca * b2y - sa * b2x
                b3x, b3y = ca * b3x + sa * b3y, ca * b3y - sa * b3x
            # the abduction: the proximal bone's direction across the palm (y-z), the distal
            # bones (each turned to point away from the wrist) counting in as it shrinks
            vy, vz = b1y, b1z
            across = b1y * b1y + b1z * b1z
            along = across + b1x * b1x + 1e-30  # a bone of no length: degenerate below
            weight = 1.0 - across / (_PROXIMAL * _PROXIMAL * along)
            if weight > 0.0:
                for by, bz, bx in ((b2y, b2z, b2x), (b3y, b3z, b3x)):
                    soft = (
                        weight * bz / sqrt(bz * bz + 0.04 * (bx * bx + by * by + bz * bz) + 1e-30)
                    )
                    vy += soft * by
                    vz += soft * bz
            if vy * vy + vz * vz > _DEGENERATE * _DEGENERATE * along:
                v = ab_sign * atan2(vy, vz)
                lo, hi = lower[j_ab], upper[j_ab]
                abduction = lo if v < lo else hi if v > hi else v
                abductions[n] = abduction
            else:
                abduction = abductions[n]
            theta = ab_sign * abduction
            sn, cs = sin(theta), cos(theta)
            c1, c2, c3 = b1y * sn + b1z * cs, b2y * sn + b2z * cs, b3y * sn + b3z * cs
            q[j_ab] = abduction
            v = atan2(b1x, c1)
            lo, hi = lower[j1], upper[j1]
            q[j1] = lo if v < lo else hi if v > hi else v
            v = atan2(c1 * b2x - b1x * c2, c1 * c2 + b1x * b2x)
            lo, hi = lower[j2], upper[j2]
            q[j2] = lo if v < lo else hi if v > hi else v
            v = atan2(c2 * b3x - b2x * c3, c2 * c3 + b2x * b3x)
            lo, hi = lower[j3], upper[j3]
            q[j3] = lo if v < lo else hi if v > hi else v
        # thumb
        t0, t1, t2, t3 = X[1], X[2], X[3], X[4]
        D = [
            _unit_list(t1[0] - t0[0], t1[1] - t0[1], t1[2] - t0[2]),
            _unit_list(t2[0] - t1[0], t2[1] - t1[1], t2[2] - t1[2]),
            _unit_list(t3[0] - t2[0], t3[1] - t2[1], t3[2] - t2[2]),
        ]
        j0, j1, j2, j3 = self._thumb_joint_index
        q[j0], q[j1], q[j2], q[j3] = self._fit_thumb(D)
        return np.array(q)

    # ------------------------------------------------------------------ the thumb
    def _frame_of(self, r: float, a: float) -> tuple[float, ...]:
        """The metacarpal's frame at base angles (r, a) in the palm frame: its bone, flexion
        direction and flexion axis, then the abduction axis (12 floats, vector by vector)."""
        s, c = math.sin(a), 1.0 - math.cos(a)
        f, k, kk = self._c_F0, self._c_K2F0, self._c_K2K2F0
        bx, by, bz = (
            f[0] + s * k[0] + c * kk[0],
            f[1] + s * k[1] + c * kk[1],
            f[2] + s * k[2] + c * kk[2],
        )
        cx, cy, cz = (
            f[3] + s * k[3] + c * kk[3],
            f[4] + s * k[4] + c * kk[4],
            f[5] + s * k[5] + c * kk[5],
        )
        yx, yy, yz = (
            f[6] + s * k[6] + c * kk[6],
            f[7] + s * k[7] + c * kk[7],
            f[8] + s * k[8] + c * kk[8],
        )
        s, c = math.sin(r), 1.0 - math.cos(r)
        K, KK = self._c_K1, self._c_K1K1
        r0, r1, r2 = 1.0 + s * K[0] + c * KK[0], s * K[1] + c * KK[1], s * K[2] + c * KK[2]
        r3, r4, r5 = s * K[3] + c * KK[3], 1.0 + s * K[4] + c * KK[4], s * K[5] + c * KK[5]
        r6, r7, r8 = s * K[6] + c * KK[6], s * K[7] + c * KK[7], 1.0 + s * K[8] + c * KK[8]
        wx, wy, wz = self._c_w2
        return (
            r0 * bx + r1 * by + r2 * bz,
            r3 * bx + r4 * by + r5 * bz,
            r6 * bx + r7 * by + r8 * bz,
            r0 * cx + r1 * cy + r2 * cz,
            r3 * cx + r4 * cy + r5 * cz,
            r6 * cx + r7 * cy + r8 * cz,
            r0 * yx + r1 * yy + r2 * yz,
            r3 * yx + r4 * yy + r5 * yz,
            r6 * yx + r7 * yy + r8 * yz,
            r0 * wx + r1 * wy + r2 * wz,
            r3 * wx + r4 * wy + r5 * wz,
            r6 * wx + r7 * wy + r8 * wz,
        )

    def _thumb_error(self, F: tuple[float, ...], D: list[list[float]]) -> float:
        """Squared bone error [m^2] of the thumb with metacarpal frame ``F`` and its flexions
        at their best: the metacarpal's vector error, the other bones' out-of-plane parts."""
        L0, L1, L2 = self._c_lengths
        d0, d1, d2 = D
        ex, ey, ez = F[0] - d0[0], F[1] - d0[1], F[2] - d0[2]
        o1 = d1[0] * F[6] + d1[1] * F[7] + d1[2] * F[8]
        o2 = d2[0] * F[6] + d2[1] * F[7] + d2[2] * F[8]
        return L0 * L0 * (ex * ex + ey * ey + ez * ez) + L1 * L1 * o1 * o1 + L2 * L2 * o2 * o2

    def _thumb_step(
        self, r: float, a: float, D: list[list[float]], anchor: tuple[float, float]
    ) -> tuple[float, float]:
        """One damped Gauss-Newton step of the base angles (r, a): the metacarpal's vector
        and the other bones' out-of-plane parts, pulled toward ``anchor`` and the origin."""
        F = self._frame_of(r, a)
        L0, L1, L2 = self._c_lengths
        d0, d1, d2 = D
        ux, uy, uz, _, _, _, yx, yy, yz, vx, vy, vz = F
        wx, wy, wz = self._c_w1
        # d(bone)/dr = w1 x u, d(bone)/da = w2' x u; the same for the flexion axis
        rx, ry, rz = wy * uz - wz * uy, wz * ux - wx * uz, wx * uy - wy * ux
        ax, ay, az = vy * uz - vz * uy, vz * ux - vx * uz, vx * uy - vy * ux
        yrx, yry, yrz = wy * yz - wz * yy, wz * yx - wx * yz, wx * yy - wy * yx
        yax, yay, yaz = vy * yz - vz * yy, vz * yx - vx * yz, vx * yy - vy * yx
        ex, ey, ez = ux - d0[0], uy - d0[1], uz - d0[2]
        p, q_, s = d1
        e1 = L1 * (p * yx + q_ * yy + s * yz)
        j1r = L1 * (p * yrx + q_ * yry + s * yrz)
        j1a = L1 * (p * yax + q_ * yay + s * yaz)
        p, q_, s = d2
        e2 = L2 * (p * yx + q_ * yy + s * yz)
        j2r = L2 * (p * yrx + q_ * yry + s * yrz)
        j2a = L2 * (p * yax + q_ * yay + s * yaz)
        L00 = L0 * L0
        lam, pull = self._smoothing, self._origin_pull
        o0, o1 = self._c_thumb_origin
        damping = lam + pull + 1e-12
        hrr = L00 * (rx * rx + ry * ry + rz * rz) + j1r * j1r + j2r * j2r + damping
        hra = L00 * (rx * ax + ry * ay + rz * az) + j1r * j1a + j2r * j2a
        haa = L00 * (ax * ax + ay * ay + az * az) + j1a * j1a + j2a * j2a + damping
        gr = L00 * (rx * ex + ry * ey + rz * ez) + j1r * e1 + j2r * e2
        ga = L00 * (ax * ex + ay * ey + az * ez) + j1a * e1 + j2a * e2
        gr += lam * (r - anchor[0]) + pull * (r - o0)
        ga += lam * (a - anchor[1]) + pull * (a - o1)
        det = hrr * haa - hra * hra
        dr = (haa * gr - hra * ga) / det
        da = (hrr * ga - hra * gr) / det
        biggest = max(abs(dr), abs(da))
        if biggest > self._max_step:
            dr *= self._max_step / biggest
            da *= self._max_step / biggest
        lo_r, lo_a, hi_r, hi_a = self._c_thumb_box
        r, a = r - dr, a - da
        return min(max(r, lo_r), hi_r), min(max(a, lo_a), hi_a)

    def _closed_form(self, d0: list[float]) -> list[tuple[float, float]]:
        """The base angles that point the metacarpal along ``d0`` (the two solutions of two
        rotations about fixed axes, Paden-Kahan subproblem 2; clipped to the limits)."""
        mu, c2, cr = self._c_pk
        w1, w2, b = self._c_w1, self._c_w2, self._c_b
        c1 = d0[0] * w1[0] + d0[1] * w1[1] + d0[2] * w1[2]
        alpha = (c1 - mu * c2) / (1 - mu * mu)
        beta = (c2 - mu * c1) / (1 - mu * mu)
        gamma2 = (1 - alpha * alpha - beta * beta - 2 * alpha * beta * mu) / (
            cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]
        )
        gamma = math.sqrt(max(gamma2, 0.0))
        lo_r, lo_a, hi_r, hi_a = self._c_thumb_box
        out = []
        for sign in (1.0, -1.0):
            g = sign * gamma
            c = [alpha * w1[i] + beta * w2[i] + g * cr[i] for i in range(3)]
            a = _angle_about(w2, b, c)
            r = _angle_about(w1, c, d0)
            out.append((min(max(r, lo_r), hi_r), min(max(a, lo_a), hi_a)))
        return out

    def _fit_thumb(self, D: list[list[float]]) -> list[float]:
        """The thumb's four angles for unit bone directions ``D`` (palm frame)."""
        previous = self._previous
        step = self._thumb_step
        if previous is not None:
            r, a = previous
            for _ in range(self._iterations):
                r, a = step(r, a, D, previous)
            F = self._frame_of(r, a)
            error = self._thumb_error(F, D)
            lost = error > self._relock2 or error > 4.0 * self._previous_error + _FIT_FLOOR
        if previous is None or lost:
            best = math.inf
            for start in self._closed_form(D[0]):
                e = self._thumb_error(self._frame_of(*start), D)
                if e < best:
                    best, anchor = e, start
            if previous is None or best < 0.25 * error:
                r, a = anchor
                for _ in range(self._iterations):
                    r, a = step(r, a, D, anchor)
                F = self._frame_of(r, a)
                error = self._thumb_error(F, D)
        self._previous = (r, a)
        self._previous_error = error
        # flexions in the metacarpal's plane: MCP from the proximal bone, IP from the distal
        d1, d2 = D[1], D[2]
        phi1 = math.atan2(
            d1[0] * F[3] + d1[1] * F[4] + d1[2] * F[5], d1[0] * F[0] + d1[1] * F[1] + d1[2] * F[2]
        )
        phi2 = math.atan2(
            d2[0] * F[3] + d2[1] * F[4] + d2[2] * F[5], d2[0] * F[0] + d2[1] * F[1] + d2[2] * F[2]
        )
        ip = (phi2 - phi1 + math.pi) % (2 * math.pi) - math.pi
        lo_m, lo_i, hi_m, hi_i = self._c_flex_box
        return [r, a, min(max(phi1, lo_m), hi_m), min(max(ip, lo_i), hi_i)]

    # ------------------------------------------------------------------ batch
    def fit_frames(self, keypoints: ArrayLike) -> FloatArray:
        """Fit frames (T, 21, 3) [m] in order -> (T, n): the alignment, scale, arch and
        fingers vectorised, the thumb frame by frame (it is warm-started); the values equal
        :meth:`fit_frame`'s one frame at a time."""
        P = self._checked(keypoints)
        if P.ndim != 3:
            raise InputError(f"keypoints: expected shape (T, 21, 3), got {P.shape}")
        T = P.shape[0]
        q = np.zeros((T, self.hand.n))
        if T == 0:
            return q
        R_in, length = _hand_frame(P[:, 0], P[:, 5], P[:, 9], P[:, 13])
        X = np.einsum("tki,tij->tkj", P - P[:, :1], R_in @ self._R_model_T)
        if self._fixed_scale is None:
            sums = self._length_sum + np.cumsum(length)
            counts = self._length_count + np.arange(1, T + 1)
            scale = sums / counts / self.model_palm_length
            self._length_sum, self._length_count = float(sums[-1]), int(counts[-1])
        else:
            scale = np.full(T, self._fixed_scale)
        lower, upper = self.hand.lower, self.hand.upper
        # palm arch
        v = X[:, 17, :2] / scale[:, None] - self._arch_centre[:2]
        u = self._pinkie_mcp[:2] - self._arch_centre[:2]
        arch = self._arch_sign * np.arctan2(u[0] * v[:, 1] - u[1] * v[:, 0], u @ v.T)
        k = self._arch_index
        arch = np.clip(arch, lower[k], upper[k])
        q[:, k] = arch
        # fingers
        B = np.diff(X[:, np.array(FINGER_POINTS)], axis=2)  # (T, 4, 3, 3): finger, bone, xyz
        ca, sa = np.cos(self._arch_sign * arch), np.sin(self._arch_sign * arch)
        bx, by = B[:, 3, :, 0].copy(), B[:, 3, :, 1].copy()
        B[:, 3, :, 0] = ca[:, None] * bx + sa[:, None] * by
        B[:, 3, :, 1] = ca[:, None] * by - sa[:, None] * bx
        Bx, By, Bz = B[..., 0], B[..., 1], B[..., 2]
        sign = np.array(self._abduction_sign)
        joints = np.array(self._finger_joints)  # (4, 4)
        across = By[..., 0] ** 2 + Bz[..., 0] ** 2
        along = across + Bx[..., 0] ** 2 + 1e-30
        weight = np.maximum(1.0 - across / (_PROXIMAL * _PROXIMAL * along), 0.0)
        lengths2 = Bx[..., 1:] ** 2 + By[..., 1:] ** 2 + Bz[..., 1:] ** 2
        soft = weight[..., None] * Bz[..., 1:] / np.sqrt(Bz[..., 1:] ** 2 + 0.04 * lengths2 + 1e-30)
        vy = By[..., 0] + (soft * By[..., 1:]).sum(-1)
        vz = Bz[..., 0] + (soft * Bz[..., 1:]).sum(-1)
        ab = np.clip(sign * np.arctan2(vy, vz), lower[joints[:, 0]], upper[joints[:, 0]])
        good = vy**2 + vz**2 > _DEGENERATE**2 * along
        # a degenerate frame keeps the abduction of the last good one (the warm start)
        last = np.where(good, np.arange(T)[:, None], -1)
        last = np.maximum.accumulate(last, axis=0)
        start = np.array(self._abduction)
        ab = np.where(last >= 0, ab[np.maximum(last, 0), np.arange(4)], start)
        self._abduction = ab[-1].tolist()
        theta = sign * ab
        sn, cs = np.sin(theta)[..., None], np.cos(theta)[..., None]
        C = By * sn + Bz * cs
        f1 = np.arctan2(Bx[..., 0], C[..., 0])
        f23 = np.arctan2(
            C[..., :2] * Bx[..., 1:] - Bx[..., :2] * C[..., 1:],
            C[..., :2] * C[..., 1:] + Bx[..., :2] * Bx[..., 1:],
        )
        q[:, joints[:, 0]] = ab
        q[:, joints[:, 1]] = np.clip(f1, lower[joints[:, 1]], upper[joints[:, 1]])
        q[:, joints[:, 2]] = np.clip(f23[..., 0], lower[joints[:, 2]], upper[joints[:, 2]])
        q[:, joints[:, 3]] = np.clip(f23[..., 1], lower[joints[:, 3]], upper[joints[:, 3]])
        # thumb, frame by frame
        bones = np.diff(X[:, list(THUMB_POINTS)], axis=1)
        norms = np.linalg.norm(bones, axis=-1, keepdims=True)
        bones = np.where(norms >= 1e-12, bones / np.maximum(norms, 1e-12), 0.0)  # as _unit_list
        idx = self._thumb_joint_index
        for t, D in enumerate(bones.tolist()):
            q[t, idx] = self._fit_thumb(D)
        return q

    # ------------------------------------------------------------------ checks
    def keypoints(self, q: ArrayLike) -> FloatArray:
        """The model's keypoints at ``q`` scaled by :attr:`scale`, in the model's palm frame
        [m] (compare with :meth:`aligned` keypoints)."""
        return model_keypoints(self.hand, q) * self.scale

    def aligned(self, keypoints: ArrayLike) -> FloatArray:
        """Keypoints (21, 3) or (T, 21, 3) moved into the model's palm frame by the fit's hand
        frame (left hands stay left), [m]."""
        arr = self._checked(keypoints)
        kp = arr.reshape(-1, 21, 3)
        R_in, _ = _hand_frame(kp[:, 0], kp[:, 5], kp[:, 9], kp[:, 13])
        out = np.einsum("tki,tij->tkj", kp - kp[:, :1], R_in @ self._R_model_T)
        if self.left:
            out = out @ _MIRROR
        return out[0] if arr.ndim == 2 else out

    def __repr__(self) -> str:
        return f"KeypointFit({self.hand.name!r})"


def _unit_list(x: float, y: float, z: float) -> list[float]:
    n = math.sqrt(x * x + y * y + z * z)
    if n < 1e-12:
        return [0.0, 0.0, 0.0]
    return [x / n, y / n, z / n]


def _cross(a: Sequence[float], b: Sequence[float]) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _angle_about(w: Sequence[float], u: Sequence[float], v: Sequence[float]) -> float:
    """The angle rotating ``u`` onto ``v`` about the unit axis ``w`` (Paden-Kahan subproblem 1:
    their parts across the axis)."""
    du = u[0] * w[0] + u[1] * w[1] + u[2] * w[2]
    dv = v[0] * w[0] + v[1] * w[1] + v[2] * w[2]
    up = [u[i] - du * w[i] for i in range(3)]
    vp = [v[i] - dv * w[i] for i in range(3)]
    cx, cy, cz = _cross(up, vp)
    return math.atan2(
        cx * w[0] + cy * w[1] + cz * w[2], up[0] * vp[0] + up[1] * vp[1] + up[2] * vp[2]
    )


#: each joint's bones in the keypoints, (parent, child) as (from, to) keypoint indices: the
#: joint's angle changes by at most the sum of the two bones' direction changes when it is
#: the only joint between them
_JOINT_BONES: dict[str, tuple[tuple[int, int], tuple[int, int]]] = {
    "thumb_rotate": ((0, 1), (1, 2)),
    "thumb_abduction": ((0, 1), (1, 2)),
    "thumb_mcp": ((1, 2), (2, 3)),
    "thumb_ip": ((2, 3), (3, 4)),
    "palm_arch": ((0, 13), (0, 17)),
    **{
        f"{finger}_{joint}": bones
        for finger, (mcp, pip, dip, tip) in zip(FINGERS, FINGER_POINTS)
        for joint, bones in (
            ("abduction", ((0, mcp), (mcp, pip))),
            ("mcp", ((0, mcp), (mcp, pip))),
            ("pip", ((mcp, pip), (pip, dip))),
            ("dip", ((pip, dip), (dip, tip))),
        )
    },
}


@dataclass(frozen=True)
class MotionReport:
    """Frame-to-frame jumps of fitted angles against the keypoints' own motion.

    A joint's keypoint-implied change between two frames is the sum of the direction changes
    [rad] of the two bones it joins (its parent and child bone in the keypoints, in the fit's
    hand frame); the palm arch's, read from a position, is the little-finger MCP's move over
    its distance to the arch axis. ``largest_jump`` [rad] is the largest change of any fitted angle (``joint``,
    between frames ``frame`` and ``frame + 1``), ``implied`` what the keypoints imply for that
    joint there, ``largest_implied`` the largest implied change of the recording and
    ``ratio`` = ``largest_jump / largest_implied``; ``worst_ratio`` is the largest per-joint,
    per-transition ratio (implied changes under ``floor`` count as ``floor``), at
    ``worst_joint`` between ``worst_frame`` and the next.
    """

    largest_jump: float
    joint: str
    frame: int
    implied: float
    largest_implied: float
    ratio: float
    worst_ratio: float
    worst_joint: str
    worst_frame: int
    floor: float


def motion_report(
    fit: KeypointFit, keypoints: ArrayLike, q: ArrayLike, floor: float = 0.05
) -> MotionReport:
    """:class:`MotionReport` of fitted angles ``q`` (T, n) for keypoints (T, 21, 3) (T >= 2),
    ``fit`` giving the hand and its hand frame; ``floor`` [rad] bounds the per-transition
    ratio's denominator from below (tracker noise)."""
    aligned = fit.aligned(keypoints)
    angles = fit.hand.check_frames(q)
    if aligned.ndim != 3 or angles.ndim != 2 or len(aligned) != len(angles) or len(angles) < 2:
        raise InputError(
            "motion report: keypoints (T, 21, 3) and joint values (T, n) of the same T >= 2"
        )
    names = [j for j in fit.hand.joint_names if j in _JOINT_BONES]
    columns = [fit.hand.joint_names.index(j) for j in names]
    jumps = np.abs(np.diff(angles[:, columns], axis=0))  # (T-1, J)

    def turn(bone: tuple[int, int]) -> FloatArray:
        v = aligned[:, bone[1]] - aligned[:, bone[0]]
        v = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)
        return np.asarray(np.arccos(np.clip(np.sum(v[1:] * v[:-1], axis=-1), -1.0, 1.0)))

    turns: dict[tuple[int, int], FloatArray] = {}
    implied = np.empty_like(jumps)
    for c, name in enumerate(names):
        if name == ARCH_JOINT:
            # read from a position: the little-finger MCP's move over its lever to the arch
            # axis (the angle it subtends there)
            moved = np.linalg.norm(np.diff(aligned[:, 17] - aligned[:, 0], axis=0), axis=-1)
            implied[:, c] = moved / (fit.arch_lever * fit.scale)
            continue
        total = np.zeros(len(jumps))
        for bone in _JOINT_BONES[name]:
            if bone not in turns:
                turns[bone] = turn(bone)
            total = total + turns[bone]
        implied[:, c] = total
    t, j = (int(i) for i in np.unravel_index(int(np.argmax(jumps)), jumps.shape))
    ratios = jumps / np.maximum(implied, floor)
    wt, wj = (int(i) for i in np.unravel_index(int(np.argmax(ratios)), ratios.shape))
    largest_implied = float(implied.max())
    return MotionReport(
        largest_jump=float(jumps[t, j]),
        joint=names[j],
        frame=t,
        implied=float(implied[t, j]),
        largest_implied=largest_implied,
        ratio=float(jumps[t, j] / largest_implied) if largest_implied > 0 else math.inf,
        worst_ratio=float(ratios[wt, wj]),
        worst_joint=names[wj],
        worst_frame=wt,
        floor=float(floor),
    )
