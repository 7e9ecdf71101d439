"""Grasp measures: three quantities of a hand's own geometry, the one owner of their definitions.

For a hand at joint values ``q`` (forward kinematics, fingertip frames of the descriptor, in the
hand's root frame; distances do not depend on the frame):

- **spread** [m]: the mean distance between the tips of the non-thumb fingers, over all pairs
  (0 for a hand with fewer than two non-thumb fingers);
- **size** [m]: the aperture, the mean distance from the thumb tip to the other fingertips (the
  fingertip key ``thumb``; a hand without one: the mean distance over all pairs of tips);
- **curl** [rad]: how far the fingers bend beyond their base: per non-thumb finger (every finger
  when there is no thumb) the angle between its proximal segment (first joint to the next
  distinct joint along the chain, 2 mm apart at least) and its distal part (that joint to the
  tip), averaged over the fingers that have two distinct joints (0 when none has). A fist and a
  wide power grasp have similar apertures but differ here.

:class:`GraspMeasures` computes them for (n,) or (T, n) joint values, and their *reachable
range*: the smallest and largest value over 4,000 seeded random poses within the limits plus
the origin, the lower limits, the upper limits and the mid-range pose, so that
:meth:`GraspMeasures.normalized` puts each hand's quantities on [0, 1] and hands compare.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from retarget.model.hand import Hand
from retarget.model.kinematics import Kinematics

FloatArray = NDArray[np.float64]

MEASURES = ("spread", "size", "curl")
#: joint anchors closer than this along a finger count as one joint (an MCP's two axes) [m]
SAME_JOINT = 2e-3
#: random poses behind a hand's reachable range
RANGE_SAMPLES = 4000


def tip_spread_size(tips: FloatArray, thumb: int | None) -> tuple[FloatArray, FloatArray]:
    """Spread and size [m] per frame from fingertip positions (T, k, 3) in any one frame, the
    thumb at index ``thumb`` (None: no thumb): the definitions of the module docstring, for
    fingertips that do not come from a hand model (tracked keypoints)."""
    k = tips.shape[1]
    others = [i for i in range(k) if i != thumb]

    def mean_pairwise(indices: list[int]) -> FloatArray:
        pairs = [(i, j) for n, i in enumerate(indices) for j in indices[n + 1 :]]
        if not pairs:
            return np.zeros(tips.shape[0])
        gaps = [np.linalg.norm(tips[:, i] - tips[:, j], axis=-1) for i, j in pairs]
        return np.asarray(np.mean(gaps, axis=0))

    spread = mean_pairwise(others)
    if thumb is None or k < 2:
        return spread, mean_pairwise(list(range(k)))
    size = np.linalg.norm(tips[:, others] - tips[:, thumb : thumb + 1], axis=-1).mean(axis=1)
    return spread, np.asarray(size)


@dataclass(frozen=True)
class Ranges:
    """Reachable range of each measure: ``low`` and ``high`` (3,) in spread [m], size [m],
    curl [rad]; ``usable`` (3,) is False where the hand can barely change the measure (its
    range is under 2 mm / 0.05 rad)."""

    low: FloatArray
    high: FloatArray
    usable: NDArray[np.bool_]


class GraspMeasures:
    """The grasp measures of one hand (see the module docstring), with its own kinematics."""

    def __init__(self, hand: Hand) -> None:
        self.hand = hand
        self.kinematics = Kinematics(hand.model, hand.name)
        tips = dict(hand.fingertip_frames)
        self.thumb: str | None = "thumb" if "thumb" in tips else None
        self.tip_keys = tuple(tips)
        self.tip_frames = tuple(tips.values())
        model = hand.model
        self._tip_ids = [self.kinematics.frame_id(f) for f in self.tip_frames]
        k = len(self.tip_keys)
        self._thumb_index = self.tip_keys.index(self.thumb) if self.thumb is not None else None
        non_thumb = [i for i in range(k) if i != self._thumb_index]
        self._spread_members = non_thumb
        # the point pairs behind spread (non-thumb tips) and size (thumb to each other tip; all
        # pairs without a thumb), as index arrays into the tips
        pairs = [(i, j) for n, i in enumerate(non_thumb) for j in non_thumb[n + 1 :]]
        if self._thumb_index is not None and k >= 2:
            size = [(i, self._thumb_index) for i in non_thumb]
        else:
            size = [(i, j) for i in range(k) for j in range(i + 1, k)]
        self.fingers = non_thumb or list(range(k))
        # curl: per finger, its first joint below the root and the next joint whose anchor is
        # SAME_JOINT away from it (constant: both sit on the finger's rigid chain)
        self._curl_fingers: list[int] = []
        self._base_joints: list[int] = []
        self._knuckle_joints: list[int] = []
        data = model.createData()
        pin.forwardKinematics(model, data, hand.full_configuration(hand.origin))
        for f in self.fingers:
            frame = self._tip_ids[f]
            chain = [int(j) for j in model.supports[int(model.frames[frame].parentJoint)] if j > 0]
            if len(chain) < 2:
                continue
            base = data.oMi[chain[0]].translation
            for j in chain[1:]:
                if float(np.linalg.norm(data.oMi[j].translation - base)) > SAME_JOINT:
                    self._curl_fingers.append(f)
                    self._base_joints.append(chain[0])
                    self._knuckle_joints.append(j)
                    break
        # incidence rows over the points (tips, bases, knuckles): spread pairs, size pairs,
        # proximal segments (knuckle - base), distal parts (tip - knuckle)
        c = len(self._curl_fingers)
        m = k + 2 * c

        def row(plus: int, minus: int) -> FloatArray:
            r = np.zeros(m)
            r[plus] += 1.0
            r[minus] -= 1.0
            return r

        rows = [row(i, j) for i, j in pairs] + [row(i, j) for i, j in size]
        rows += [row(k + c + n, k + n) for n in range(c)]
        rows += [row(f, k + c + n) for n, f in enumerate(self._curl_fingers)]
        self._incidence = np.array(rows).reshape(-1, m)
        self._rows = (len(pairs), len(size), c)

    def _points(self, q_full: FloatArray) -> FloatArray:
        """(T, m, 3) [m] in the root frame: the fingertips, then each curl finger's base and
        knuckle joint anchors."""
        model, data = self.kinematics.model, self.kinematics.data
        k = len(self._tip_ids)
        joints = [*self._base_joints, *self._knuckle_joints]
        points = np.empty((q_full.shape[0], k + len(joints), 3))
        update = pin.updateFramePlacement
        for t in range(q_full.shape[0]):
            pin.forwardKinematics(model, data, q_full[t])
            row = points[t]
            for i, frame_id in enumerate(self._tip_ids):
                row[i] = update(model, data, frame_id).translation
            oMi = data.oMi
            for i, j in enumerate(joints):
                row[k + i] = oMi[j].translation
        return points

    def measure(self, q: ArrayLike) -> FloatArray:
        """Spread [m], size [m], curl [rad] for (n,) -> (3,) or (T, n) -> (T, 3)."""
        arr = self.hand.check_frames(q)
        if arr.ndim == 1:
            return self._measure_one(arr)
        frames = arr
        # every vector the measures need, as rows of one incidence product (T, rows, 3)
        vectors = self._incidence @ self._points(self.hand.full_configuration(frames))
        lengths = np.sqrt(np.einsum("trk,trk->tr", vectors, vectors))
        out = np.zeros((frames.shape[0], 3))
        s, z, c = self._rows
        if s:
            out[:, 0] = lengths[:, :s].sum(axis=1) / s
        if z:
            out[:, 1] = lengths[:, s : s + z].sum(axis=1) / z
        if c:
            proximal, distal = vectors[:, s + z : s + z + c], vectors[:, s + z + c :]
            dot = np.einsum("tck,tck->tc", proximal, distal)
            norms = lengths[:, s + z : s + z + c] * lengths[:, s + z + c :]
            cos = np.clip(dot / np.maximum(norms, 1e-12), -1.0, 1.0)
            out[:, 2] = np.arccos(cos).sum(axis=1) / c
        return out

    def _measure_one(self, q: FloatArray) -> FloatArray:
        """:meth:`measure` of one frame (n,) -> (3,), with two-dimensional arrays only (the
        live loop's path: a third of the batch path's per-call overhead)."""
        vectors = self._incidence @ self._points(self.hand.full_configuration(q[None]))[0]
        lengths = np.sqrt((vectors * vectors).sum(axis=1))
        s, z, c = self._rows
        out = np.zeros(3)
        if s:
            out[0] = lengths[:s].sum() / s
        if z:
            out[1] = lengths[s : s + z].sum() / z
        if c:
            dot = (vectors[s + z : s + z + c] * vectors[s + z + c :]).sum(axis=1)
            norms = lengths[s + z : s + z + c] * lengths[s + z + c :]
            out[2] = np.arccos(np.clip(dot / np.maximum(norms, 1e-12), -1.0, 1.0)).sum() / c
        return out

    @cached_property
    def ranges(self) -> Ranges:
        """The hand's reachable range of each measure (see the module docstring; seeded)."""
        rng = np.random.default_rng(0)
        hand = self.hand
        poses = rng.uniform(hand.lower, hand.upper, size=(RANGE_SAMPLES, hand.n))
        corners = np.vstack([hand.origin, hand.lower, hand.upper, hand.mid_range])
        values = self.measure(np.vstack([poses, corners]))
        low = values.min(axis=0)
        high = values.max(axis=0)
        usable = (high - low) > np.array([2e-3, 2e-3, 0.05])
        return Ranges(low=low, high=high, usable=usable)

    def normalized(self, q: ArrayLike, ranges: Ranges | None = None) -> FloatArray:
        """The measures mapped onto [0, 1] by ``ranges`` (default: the reachable ones), not
        clipped; unusable axes give 0.5."""
        scale, shift = self.normalization(ranges)
        return self.measure(q) * scale + shift

    def normalization(
        self, ranges: Ranges | None = None, axes: NDArray[np.bool_] | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """(scale, shift) (3,) with ``normalized = measure * scale + shift``; axes that are
        unusable, or not in ``axes``, get scale 0 and shift 0.5."""
        r = ranges or self.ranges
        keep = r.usable if axes is None else r.usable & axes
        scale = np.where(keep, 1.0 / np.where(keep, r.high - r.low, 1.0), 0.0)
        shift = np.where(keep, -r.low * scale, 0.5)
        return scale, shift
