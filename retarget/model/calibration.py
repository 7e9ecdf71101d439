"""Operator calibration: origin and delta from recorded calibration poses (the five-pose protocol).

The paper authors' protocol asks the operator for five poses:

1. ``spread_min_size_max``: fingers together, hand wide open (largest object);
2. ``spread_max``: fingers spread as far as they go;
3. ``size_min``: the smallest grasp (fingertips pinched together);
4. ``curl_max``: fingers curled into a fist;
5. ``curl_min``: the flat hand; its joint values become the origin.

A poses file is a recording CSV with a ``pose`` column naming each row's pose (``1`` .. ``5``
are accepted as aliases); rows of one pose are averaged. delta is computed from all rows by
:func:`retarget.model.subspace.delta_from_poses`. A calibration file is JSON (radians).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from retarget.errors import CalibrationError, RecordingError, quote
from retarget.io.files import atomic_path, read_json
from retarget.io.limits import NUMBER_RANGE, label_of, number_in_range
from retarget.io.recording import read_recording
from retarget.model.subspace import AXES, delta_from_poses

if TYPE_CHECKING:
    from retarget.model.hand import Hand

FloatArray = NDArray[np.float64]
POSE_NAMES: tuple[str, ...] = (
    "spread_min_size_max",
    "spread_max",
    "size_min",
    "curl_max",
    "curl_min",
)
ORIGIN_POSE = "curl_min"
FORMAT = "retarget-calibration/1"


@dataclass(frozen=True)
class Calibration:
    """An operator's origin (one value per joint, in ``joint_names`` order) and delta (3,)."""

    hand: str
    joint_names: tuple[str, ...]
    origin: tuple[float, ...]
    delta: tuple[float, float, float]
    poses_file: str = ""

    def check_hand(self, hand: Hand) -> None:
        """Raise :class:`CalibrationError` unless this calibration fits ``hand``."""
        if self.hand != hand.name:
            raise CalibrationError(
                f"calibration is for hand {quote(self.hand, 60)}, not {hand.name!r}; calibrate "
                f"{hand.name!r} with: retarget calibrate --hand {hand.name} --poses FILE --output FILE"
            )
        if tuple(self.joint_names) != hand.joint_names:
            raise CalibrationError(
                f"calibration for {quote(self.hand, 60)} lists other joints than the hand has "
                "now; "
                "calibrate again"
            )

    def origin_vector(self, hand: Hand) -> FloatArray:
        """The origin in ``hand``'s joint order, clamped check included."""
        origin = np.asarray(self.origin, dtype=float)
        outside = (origin < hand.lower - 1e-9) | (origin > hand.upper + 1e-9)
        if outside.any():
            joint = hand.joint_names[int(np.argmax(outside))]
            raise CalibrationError(
                f"calibration origin of {self.hand!r}: joint {joint!r} is outside its limits"
            )
        return origin

    def to_json(self) -> dict[str, Any]:
        """The JSON object written by :func:`save_calibration`."""
        return {
            "format": FORMAT,
            "hand": self.hand,
            "joint_names": list(self.joint_names),
            "origin": list(self.origin),
            "delta": dict(zip(AXES, self.delta)),
            "poses_file": self.poses_file,
        }


def _pose_name(label: str, source: str, row: int) -> str:
    if label in POSE_NAMES:
        return label
    aliases = {str(k + 1): name for k, name in enumerate(POSE_NAMES)}
    if label in aliases:
        return aliases[label]
    raise CalibrationError(
        f"{source}: data row {row + 1}: unknown pose {quote(label, 60)}; poses: "
        f"{', '.join(POSE_NAMES)} (or 1..5)"
    )


def read_calibration_poses(path: str | Path, hand: Hand) -> Mapping[str, FloatArray]:
    """Read a poses file: pose name -> its rows (k, n) in ``hand``'s joint order."""
    try:
        recording = read_recording(path)
    except RecordingError as exc:
        raise CalibrationError(str(exc)) from None
    if recording.labels is None:
        raise CalibrationError(
            f"{label_of(path)}: a poses file needs a 'pose' column naming each row's pose "
            f"({', '.join(POSE_NAMES)})"
        )
    try:
        q = recording.for_hand(hand)
    except RecordingError as exc:
        raise CalibrationError(str(exc)) from None
    poses: dict[str, list[FloatArray]] = {}
    for row, label in enumerate(recording.labels):
        poses.setdefault(_pose_name(label, label_of(path), row), []).append(q[row])
    missing = [p for p in POSE_NAMES if p not in poses]
    if missing:
        raise CalibrationError(
            f"{label_of(path)}: poses missing: {', '.join(missing)}; the five-pose protocol needs "
            f"{', '.join(POSE_NAMES)}"
        )
    return {name: np.array(rows) for name, rows in poses.items()}


def calibrate(hand: Hand, poses_path: str | Path) -> Calibration:
    """Origin (the averaged ``curl_min`` pose) and delta (from every pose row) for ``hand``."""
    poses = read_calibration_poses(poses_path, hand)
    origin = poses[ORIGIN_POSE].mean(axis=0)
    outside = (origin < hand.lower - 1e-9) | (origin > hand.upper + 1e-9)
    if outside.any():
        joint = hand.joint_names[int(np.argmax(outside))]
        raise CalibrationError(
            f"{label_of(poses_path)}: the {ORIGIN_POSE} pose puts joint {joint!r} outside its limits "
            f"[{hand.lower[np.argmax(outside)]:.4g}, {hand.upper[np.argmax(outside)]:.4g}]"
        )
    rows = np.concatenate([poses[p] for p in POSE_NAMES])
    delta = delta_from_poses(rows, origin, hand.projection)
    return Calibration(
        hand=hand.name,
        joint_names=hand.joint_names,
        origin=tuple(float(v) for v in origin),
        delta=(float(delta[0]), float(delta[1]), float(delta[2])),
        poses_file=str(poses_path),
    )


def save_calibration(calibration: Calibration, path: str | Path, force: bool = False) -> None:
    """Write a calibration JSON file atomically (through a symbolic link or into a non-regular
    file only with ``force``)."""
    with atomic_path(Path(path), force=force) as tmp:
        tmp.write_text(json.dumps(calibration.to_json(), indent=2) + "\n", encoding="utf-8")


def _numbers(value: Any, field: str, source: str) -> tuple[float, ...]:
    if not isinstance(value, list):
        raise CalibrationError(
            f"{source}: calibration field {field!r}: expected a list of numbers, got "
            f"{quote(value, 60)}"
        )
    out = []
    for k, item in enumerate(value):
        number = number_in_range(item)
        if number is None:
            raise CalibrationError(
                f"{source}: calibration field '{field}[{k}]': expected {NUMBER_RANGE}, got "
                f"{quote(item, 60)}"
            )
        out.append(number)
    return tuple(out)


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration JSON file written by :func:`save_calibration` (bounded: see
    :func:`retarget.io.files.read_json`)."""
    path = Path(path)
    source = label_of(path)
    data = read_json(path, CalibrationError, "calibration file")
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CalibrationError(
            f'{source}: not a retarget calibration (expected "format": "{FORMAT}"); write one '
            "with: retarget calibrate --hand HAND --poses FILE --output FILE"
        )
    for key in ("delta", "origin", "joint_names", "hand"):
        if key not in data:
            raise CalibrationError(f"{source}: calibration field missing: {key!r}")
    delta = data["delta"]
    if not isinstance(delta, dict) or any(a not in delta for a in AXES):
        raise CalibrationError(
            f"{source}: calibration field 'delta': expected an object with {', '.join(AXES)}, "
            f"got {quote(delta, 60)}"
        )
    values = _numbers([delta[a] for a in AXES], "delta", source)
    origin = _numbers(data["origin"], "origin", source)
    names = data["joint_names"]
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise CalibrationError(
            f"{source}: calibration field 'joint_names': expected a list of joint names, got "
            f"{quote(names, 60)}"
        )
    hand = data["hand"]
    if not isinstance(hand, str):
        raise CalibrationError(
            f"{source}: calibration field 'hand': expected a hand name, got {quote(hand, 60)}"
        )
    if len(origin) != len(names) or any(v < 0 for v in values):
        raise CalibrationError(
            f"{source}: origin or delta malformed (negative delta or not one origin value per "
            "joint)"
        )
    poses_file = data.get("poses_file", "")
    return Calibration(
        hand=hand,
        joint_names=tuple(names),
        origin=origin,
        delta=(values[0], values[1], values[2]),
        poses_file=poses_file if isinstance(poses_file, str) else "",
    )
