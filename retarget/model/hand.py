"""Hand: a descriptor joined with its Pinocchio model.

Joint names, order, limits and axes come from the URDF through Pinocchio; the descriptor adds
tags, origin, delta, frames. The vector ``q`` of a hand holds its *actuated* joints in
Pinocchio's order (mimic joints excluded: they follow their leader); :meth:`Hand.full_configuration`
expands it to Pinocchio's configuration. Units: radians (revolute), metres (prismatic).
Frame placements are 4x4 homogeneous transforms ``T_root_frame`` from the frame to the hand's
root link (metres).
"""

from __future__ import annotations

import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from types import MappingProxyType
from typing import Any

import numpy as np
import pinocchio
from numpy.typing import ArrayLike, NDArray

from retarget.arrays import check_frames, readonly
from retarget.errors import (
    CalibrationError,
    DescriptorError,
    choice_list,
    close_matches,
)
from retarget.model.calibration import Calibration, read_calibration_poses
from retarget.model.descriptor import HandDescriptor
from retarget.model.kinematics import Kinematics
from retarget.model.resources import NativeOutput
from retarget.model.subspace import (
    AXES,
    Subspace,
    delta_from_limits,
    delta_from_poses,
    parse_tag,
    projection_matrix,
    weighted_projection_matrix,
)
from retarget.model.urdf_tree import UrdfSource, process_urdf

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class JointInfo:
    """One actuated joint as ``retarget show`` prints it."""

    name: str
    tag: str
    axis: str | None
    sign: float
    lower: float
    upper: float
    origin: float
    kind: str


def _build_model(source: UrdfSource, hand: str) -> pinocchio.Model:
    """Pinocchio's model of a processed URDF text. What urdfdom prints on standard error
    while it parses is captured (:class:`~retarget.model.resources.NativeOutput`) and, when
    the build fails, folded into the one error line."""
    capture = NativeOutput(note=f"hand {hand!r}: urdfdom")
    try:
        with capture:
            return pinocchio.buildModelFromXML(source.xml)
    except (RuntimeError, ValueError) as exc:
        reason = " ".join(str(exc).split())
        detail = capture.summary()
        if detail and detail not in reason:
            reason = f"{reason.rstrip('.')}: {detail}"
        raise DescriptorError(
            f"hand {hand!r}: field 'urdf': Pinocchio cannot load {source.path}: {reason}"
        ) from None


def _link_of(model: pinocchio.Model, frame: str) -> str:
    """The link (body frame) among the frames named ``frame``, else the name itself."""
    for f in model.frames:
        if f.name == frame and f.type == pinocchio.FrameType.BODY:
            return str(f.name)
    return frame


class Hand:
    """A registered hand: its descriptor, Pinocchio model, limits, frames and subspace.

    Build with :func:`retarget.load_hand`. Arrays handed out are read-only; the Pinocchio model
    is never written after loading, so one ``Hand`` is shared by every consumer. Mutable
    kinematic state (Pinocchio ``Data``, MuJoCo ``MjData``) belongs to consumers: a mapping,
    follower or viewer builds its own :class:`~retarget.model.kinematics.HandKinematics`;
    :meth:`frame_placements` uses one ``Data`` per thread.
    """

    def __init__(
        self,
        descriptor: HandDescriptor,
        source: UrdfSource | None = None,
        model: pinocchio.Model | None = None,
        calibration: Calibration | None = None,
    ) -> None:
        self.descriptor = descriptor
        self.source = source if source is not None else process_urdf(descriptor)
        if model is None:
            model = _build_model(self.source, descriptor.name)
        self.model: pinocchio.Model = model
        self._per_thread = threading.local()
        names = list(model.names)[1:]
        if model.nq != len(names):
            raise DescriptorError(
                f"hand {descriptor.name!r}: field 'urdf': only one-coordinate joints are "
                "supported (revolute, prismatic; continuous joints are read as revolute)"
            )
        self.full_joint_names: tuple[str, ...] = tuple(names)
        mimic = {m.name: m for m in self.source.mimic}
        self.joint_names: tuple[str, ...] = tuple(n for n in names if n not in mimic)
        self._check_joints(mimic)
        index = {n: i for i, n in enumerate(names)}
        self._actuated_index = np.array([index[n] for n in self.joint_names], dtype=int)
        self._mimic_index = np.array([index[m] for m in mimic], dtype=int)
        self._mimic_leader = np.array(
            [self.joint_names.index(m.leader) for m in mimic.values()], dtype=int
        )
        self._mimic_gain = np.array([m.multiplier for m in mimic.values()])
        self._mimic_offset = np.array([m.offset for m in mimic.values()])
        kinds = {}
        for joint_id in range(1, model.njoints):
            short = model.joints[joint_id].shortname()
            prismatic = short.removeprefix("JointModel").startswith("P")
            kinds[names[joint_id - 1]] = "prismatic" if prismatic else "revolute"
        self.joint_kinds: tuple[str, ...] = tuple(kinds[n] for n in self.joint_names)
        self.lower = readonly(model.lowerPositionLimit[self._actuated_index])
        self.upper = readonly(model.upperPositionLimit[self._actuated_index])
        if not (np.all(np.isfinite(self.lower)) and np.all(np.isfinite(self.upper))):
            bad = [
                n
                for n, lo, hi in zip(self.joint_names, self.lower, self.upper)
                if not (np.isfinite(lo) and np.isfinite(hi))
            ]
            raise DescriptorError(
                f"hand {descriptor.name!r}: field 'urdf': joints without finite limits: {bad}"
            )
        self.tags: tuple[str, ...] = tuple(descriptor.joints[n] for n in self.joint_names)
        if descriptor.projection:
            # explicit weights (the authors' XML files give A itself); other joints by tag
            weights = projection_matrix(self.tags) * 0.0
            for i, (joint, tag) in enumerate(zip(self.joint_names, self.tags)):
                if joint in descriptor.projection:
                    weights[i] = descriptor.projection[joint]
                else:
                    axis, sign = parse_tag(tag)
                    if axis is not None:
                        weights[i, axis] = sign
            self.projection = readonly(weighted_projection_matrix(weights))
        else:
            self.projection = readonly(projection_matrix(self.tags))
        descriptor_origin = self._origin_from_descriptor()
        self.calibration = calibration
        if calibration is not None:
            calibration.check_hand(self)
            origin = calibration.origin_vector(self)
            delta = np.asarray(calibration.delta, dtype=float)
        else:
            origin = descriptor_origin
            delta = self._descriptor_delta(origin)
        self.origin = readonly(origin)
        self.subspace = Subspace(
            origin=origin, projection=self.projection, delta=delta, name=self.name
        )
        velocity = model.velocityLimit[self._actuated_index].copy()
        for joint, value in descriptor.velocity_limits.items():
            if joint not in self.joint_names:
                raise DescriptorError(
                    f"hand {self.name!r}: field 'velocity_limits.{joint}': no such actuated joint"
                    f"{close_matches(joint, self.joint_names)}; joints: {choice_list(self.joint_names)}"
                )
            velocity[self.joint_names.index(joint)] = value
        self.velocity_limits = readonly(velocity)
        self.palm_frame: str | None = descriptor.palm.name if descriptor.palm else None
        self.fingertip_frames: Mapping[str, str] = MappingProxyType(
            {key: spec.name for key, spec in descriptor.fingertips.items()}
        )
        keys = {spec.name: f"frames.fingertips.{k}" for k, spec in descriptor.fingertips.items()}
        if descriptor.palm is not None:
            keys[descriptor.palm.name] = "frames.palm"
        for frame in self.frame_names:
            if not model.existFrame(frame):
                frames = [f.name for f in model.frames]
                raise DescriptorError(
                    f"hand {self.name!r}: field 'frames': frame {frame!r} is not in the URDF"
                    f"{close_matches(frame, frames)}; frames: {choice_list(frames)}"
                )
            if sum(f.name == frame for f in model.frames) > 1:
                key = keys.get(frame, "frames")
                raise DescriptorError(
                    f"hand {self.name!r}: field {key!r}: frame {frame!r} is the name of both a "
                    "joint and a link of the URDF, so Pinocchio cannot tell which is meant "
                    "(several frames match); add the frame under a new name instead: "
                    f'{key.rsplit(".", 1)[-1]} = {{ name = "{frame}_frame", parent = '
                    f'"{_link_of(model, frame)}" }}, or rename the joint in the URDF'
                )

    # ----------------------------------------------------------------- validation
    def _check_joints(self, mimic: Mapping[str, Any]) -> None:
        d = self.descriptor
        for joint in d.joints:
            if joint in mimic:
                raise DescriptorError(
                    f"hand {d.name!r}: field 'joints.{joint}': {joint!r} is a mimic joint "
                    f"(it follows {mimic[joint].leader!r}) and must not be tagged"
                )
            if joint not in self.joint_names:
                raise DescriptorError(
                    f"hand {d.name!r}: field 'joints.{joint}': the URDF has no actuated joint "
                    f"{joint!r}{close_matches(joint, self.joint_names)}; actuated joints: "
                    f"{choice_list(self.joint_names)}"
                )
        missing = [j for j in self.joint_names if j not in d.joints]
        if missing:
            raise DescriptorError(
                f"hand {d.name!r}: field 'joints': actuated joints left untagged: "
                f"{choice_list(missing)}; tag each with spread, size, curl (a leading '-' "
                "when the angle decreases along the axis) or none"
            )

    def _origin_from_descriptor(self) -> FloatArray:
        d = self.descriptor
        origin = np.zeros(self.n)
        for joint, value in d.origin.items():
            if joint not in self.joint_names:
                raise DescriptorError(
                    f"hand {d.name!r}: field 'origin.{joint}': no such actuated joint"
                    f"{close_matches(joint, self.joint_names)}; joints: {choice_list(self.joint_names)}"
                )
            origin[self.joint_names.index(joint)] = value
        for i, joint in enumerate(self.joint_names):
            if not (self.lower[i] - 1e-12 <= origin[i] <= self.upper[i] + 1e-12):
                given = "given" if joint in d.origin else "not given, so 0"
                raise DescriptorError(
                    f"hand {d.name!r}: field 'origin.{joint}': {origin[i]:.6g} ({given}) is "
                    f"outside the joint limits [{self.lower[i]:.6g}, {self.upper[i]:.6g}]; "
                    "give a value within them"
                )
        return origin

    def _descriptor_delta(self, origin: FloatArray) -> FloatArray:
        spec = self.descriptor.delta
        if spec.source == "explicit" and spec.values is not None:
            return np.array(spec.values, dtype=float)
        if spec.source == "poses" and spec.poses is not None:
            poses = read_calibration_poses(spec.poses, self)
            return delta_from_poses(np.concatenate(list(poses.values())), origin, self.projection)
        return delta_from_limits(self.lower, self.upper, origin, self.projection)

    # ----------------------------------------------------------------- properties
    @property
    def name(self) -> str:
        """The registry name."""
        return self.descriptor.name

    @property
    def n(self) -> int:
        """Number of actuated joints (the length of this hand's ``q``)."""
        return len(self.joint_names)

    @property
    def kind(self) -> str:
        """``hand`` or ``arm``."""
        return self.descriptor.kind

    @property
    def side(self) -> str:
        """``right``, ``left`` or ``none``."""
        return self.descriptor.side

    @property
    def frame_names(self) -> tuple[str, ...]:
        """The palm frame (if any) followed by the fingertip frames."""
        palm = (self.palm_frame,) if self.palm_frame else ()
        return palm + tuple(self.fingertip_frames.values())

    @property
    def delta(self) -> FloatArray:
        """The scaling (3,) along spread, size, curl."""
        return self.subspace.delta

    @cached_property
    def mid_range(self) -> FloatArray:
        """The middle of every joint's range, (n,)."""
        return readonly((self.lower + self.upper) / 2)

    def joints(self) -> list[JointInfo]:
        """Per-joint tag, axis, sign, limits and origin."""
        infos = []
        for i, joint in enumerate(self.joint_names):
            axis, sign = parse_tag(self.tags[i])
            infos.append(
                JointInfo(
                    name=joint,
                    tag=self.tags[i],
                    axis=AXES[axis] if axis is not None else None,
                    sign=sign,
                    lower=float(self.lower[i]),
                    upper=float(self.upper[i]),
                    origin=float(self.origin[i]),
                    kind=self.joint_kinds[i],
                )
            )
        return infos

    def tags_summary(self) -> str:
        """A short count of tagged joints per axis, e.g. ``spread 5, size 6, curl 9, none 3``."""
        counts = {axis: 0 for axis in (*AXES, "none")}
        for tag in self.tags:
            counts[tag.lstrip("-")] += 1
        return ", ".join(f"{k} {v}" for k, v in counts.items() if v)

    # ----------------------------------------------------------------- arrays
    def check_frames(self, q: ArrayLike, what: str = "joint values") -> FloatArray:
        """``q`` as (n,) or (T, n) floats, finite; raises :class:`InputError` naming the hand."""
        return check_frames(q, self.n, f"{self.name} {what}", self.joint_names)

    def clamp(self, q: ArrayLike) -> tuple[FloatArray, int]:
        """Clamp to the joint limits; returns (clamped q, number of values that were clamped)."""
        arr = np.asarray(q, dtype=float)
        out = np.minimum(np.maximum(arr, self.lower), self.upper)
        return out, int(np.count_nonzero(out != arr))

    def full_configuration(self, q: ArrayLike) -> FloatArray:
        """Actuated ``q`` (n,) or (T, n) -> Pinocchio configuration (nq,) or (T, nq), mimic
        joints filled in from their leaders."""
        arr = np.asarray(q, dtype=float)
        full = np.zeros((*arr.shape[:-1], self.model.nq))
        full[..., self._actuated_index] = arr
        if self._mimic_index.size:
            full[..., self._mimic_index] = (
                arr[..., self._mimic_leader] * self._mimic_gain + self._mimic_offset
            )
        return full

    def frame_placements(self, q: ArrayLike, frames: Sequence[str] | None = None) -> FloatArray:
        """Forward kinematics: ``T_root_frame`` of each frame, (k, 4, 4) or (T, k, 4, 4) [m].

        ``frames`` defaults to :attr:`frame_names` (palm, then fingertips). Uses a Pinocchio
        ``Data`` of the calling thread (see :class:`~retarget.model.kinematics.Kinematics`).
        """
        kin: Kinematics | None = getattr(self._per_thread, "kinematics", None)
        if kin is None:
            kin = self._per_thread.kinematics = Kinematics(self.model, self.name)
        names = tuple(frames) if frames is not None else self.frame_names
        ids = [kin.frame_id(frame) for frame in names]
        arr = self.check_frames(q)
        return kin.frame_placements(self.full_configuration(arr), ids)

    def frame_positions(self, q: ArrayLike, frames: Sequence[str] | None = None) -> FloatArray:
        """Positions of frames in the root link, (k, 3) or (T, k, 3) [m]."""
        return self.frame_placements(q, frames)[..., :3, 3]

    def with_calibration(self, calibration: Calibration) -> Hand:
        """This hand with the origin and delta of an operator calibration."""
        return Hand(self.descriptor, self.source, self.model, calibration=calibration)

    def require_used_axes(self, axes: NDArray[np.bool_], other: str) -> None:
        """Raise :class:`CalibrationError` if this hand's delta is 0 on an axis ``other`` uses."""
        zero = [
            AXES[i]
            for i in range(3)
            if axes[i] and self.delta[i] == 0 and np.linalg.norm(self.projection[:, i]) > 0
        ]
        if zero:
            source = (
                "calibration poses"
                if self.calibration is not None or self.descriptor.delta.source == "poses"
                else "delta"
            )
            raise CalibrationError(
                f"{self.name}: the {source} give a zero range on axis "
                f"{', '.join(zero)}, which {other} uses; record poses that move the hand along "
                f"{', '.join(zero)} (the five-pose protocol: see the README, 'Usage')"
            )

    def __repr__(self) -> str:
        return f"Hand({self.name!r}, n={self.n}, tags: {self.tags_summary()})"
