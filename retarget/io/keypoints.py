"""Keypoint recordings: frames of tracked hand keypoints in an ``.npz`` file.

The file holds ``keypoints`` (T, 21, 3) [m] in MediaPipe's order (wrist first), or (T, k, 3) in
another layout (26 OpenXR hand joints, MANO's 21: ``points=k``), and optionally ``time`` (T,)
[s], non-decreasing. What the keypoints mean (layouts, the hand frame, fingertips) is the
mappings layer's business (:mod:`retarget.mappings.keypoint_layouts`,
:mod:`retarget.mappings.keypoints`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from retarget.arrays import check_points
from retarget.errors import InputError, RecordingError, plain_list, quote, shorten
from retarget.io.limits import MAX_NUMBER, check_array_kind, label_of, read_npz_arrays

FloatArray = NDArray[np.float64]
KEYPOINTS = 21


@dataclass(frozen=True)
class KeypointRecording:
    """Frames of keypoints, (T, k, 3) [m] (k = 21 in MediaPipe's order), with optional
    ``time`` (T,) [s]."""

    keypoints: FloatArray
    time: FloatArray | None = None
    source: str = "<memory>"

    def __len__(self) -> int:
        return int(self.keypoints.shape[0])


def read_keypoints(path: str | Path, points: int = KEYPOINTS) -> KeypointRecording:
    """Read a ``.npz`` keypoint recording (``keypoints`` (T, points, 3), optional ``time``
    (T,)), bounded like every reader (:mod:`retarget.io.limits`); coordinates must be finite
    within +-1e12 m."""
    path = Path(path)
    source = label_of(path)
    if path.suffix.lower() != ".npz":
        raise RecordingError(
            f"{source}: keypoint recordings are .npz files with an array 'keypoints' "
            f"(T, {points}, 3) and optionally 'time' (T,); got "
            f"{quote(path.suffix or '(no extension)', 40)}"
        )
    arrays, keys = read_npz_arrays(path, RecordingError, source, ("keypoints", "time"))
    if "keypoints" not in arrays:
        raise RecordingError(
            f"{source}: a keypoint recording needs an array 'keypoints' (T, {points}, 3) "
            f"(and optionally 'time'); it has {shorten(plain_list(keys) or 'none', 300)}"
        )
    raw = arrays["keypoints"]
    check_array_kind(raw, "fiub", RecordingError, source, "keypoints", "numbers [m]")
    try:
        keypoints = check_points(raw, points, f"{source}: 'keypoints'", noun="keypoint")
    except InputError as exc:
        raise RecordingError(str(exc)) from None
    if keypoints.ndim != 3 or keypoints.shape[0] == 0:
        raise RecordingError(
            f"{source}: 'keypoints' must be (T, {points}, 3) with T >= 1, got {keypoints.shape}"
        )
    if np.any(np.abs(keypoints) > MAX_NUMBER):
        raise RecordingError(f"{source}: 'keypoints' holds coordinates beyond +-{MAX_NUMBER:g} m")
    time = None
    if "time" in arrays:
        check_array_kind(arrays["time"], "fiub", RecordingError, source, "time", "numbers [s]")
        time = np.asarray(arrays["time"], dtype=float)
        if time.shape != (keypoints.shape[0],):
            raise RecordingError(
                f"{source}: 'time' must be ({keypoints.shape[0]},), got {time.shape}"
            )
        if (
            not np.all(np.isfinite(time))
            or np.any(np.abs(time) > MAX_NUMBER)
            or np.any(np.diff(time) < 0)
        ):
            raise RecordingError(f"{source}: 'time' must be finite, non-decreasing seconds")
    return KeypointRecording(keypoints=keypoints, time=time, source=str(path))
