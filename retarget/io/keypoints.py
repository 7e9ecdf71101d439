"""Keypoint recordings: frames of tracked hand keypoints in an ``.npz`` file.

The file holds ``keypoints`` (T, 21, 3) [m] in MediaPipe's order (wrist first), or (T, k, 3) in
another layout (26 OpenXR hand joints, MANO's 21: ``points=k``), and optionally ``time`` (T,)
[s], non-decreasing. What the keypoints mean (layouts, the hand frame, fingertips) is the
mappings layer's business (:mod:`retarget.mappings.keypoint_layouts`,
:mod:`retarget.mappings.keypoints`).

A tracker's file (``retarget track --output``) also holds ``confidence`` (T,) in [0, 1] and
``handedness`` (T,) strings (``right``, ``left``, ``""``). A frame of confidence 0 is one in
which the tracker found no hand: its keypoints may be NaN, and it is read as a copy of the
nearest earlier frame with a hand (the first frame with a hand for those before it), as a
live loop holds its last good frame; :attr:`KeypointRecording.missing` counts them, and a file
in which no frame has a hand is an error. Every other frame must be finite.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from retarget.arrays import check_points
from retarget.errors import InputError, RecordingError, plain_list, quote, shorten
from retarget.io.limits import MAX_NUMBER, check_array_kind, label_of, read_npz_arrays

FloatArray = NDArray[np.float64]
KEYPOINTS = 21
#: the sides a tracker's ``handedness`` array may hold (``""``: no hand)
SIDES = ("right", "left", "")


@dataclass(frozen=True)
class KeypointRecording:
    """Frames of keypoints, (T, k, 3) [m] (k = 21 in MediaPipe's order), with optional
    ``time`` (T,) [s]."""

    keypoints: FloatArray
    time: FloatArray | None = None
    source: str = "<memory>"
    #: the tracker's confidence per frame (T,) in [0, 1] (0: no hand), if the file has it
    confidence: FloatArray | None = None
    #: the tracker's side per frame (``right``, ``left``, ``""``), if the file has it
    handedness: tuple[str, ...] | None = None
    #: frames without a hand, filled from the nearest earlier frame with one
    missing: int = 0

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
    arrays, keys = read_npz_arrays(
        path, RecordingError, source, ("keypoints", "time", "confidence", "handedness")
    )
    if "keypoints" not in arrays:
        raise RecordingError(
            f"{source}: a keypoint recording needs an array 'keypoints' (T, {points}, 3) "
            f"(and optionally 'time'); it has {shorten(plain_list(keys) or 'none', 300)}"
        )
    raw = arrays["keypoints"]
    check_array_kind(raw, "fiub", RecordingError, source, "keypoints", "numbers [m]")
    frames = int(raw.shape[0]) if raw.ndim == 3 else 0
    confidence = _confidence(arrays.get("confidence"), frames, source)
    handedness = _handedness(arrays.get("handedness"), frames, source)
    missing = 0
    if confidence is not None:
        raw, missing = _fill_missing(np.asarray(raw, dtype=float), confidence == 0, source)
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
    return KeypointRecording(
        keypoints=keypoints,
        time=time,
        source=str(path),
        confidence=confidence,
        handedness=handedness,
        missing=missing,
    )


def _confidence(raw: NDArray[Any] | None, frames: int, source: str) -> FloatArray | None:
    """The ``confidence`` array (T,) in [0, 1], checked; None when the file has none."""
    if raw is None:
        return None
    check_array_kind(raw, "fiub", RecordingError, source, "confidence", "numbers in [0, 1]")
    out = np.asarray(raw, dtype=float)
    if out.shape != (frames,):
        raise RecordingError(f"{source}: 'confidence' must be ({frames},), got {out.shape}")
    if not np.all((out >= 0) & (out <= 1)):
        k = int(np.argmax(~((out >= 0) & (out <= 1))))
        raise RecordingError(
            f"{source}: 'confidence' must be numbers in [0, 1]; frame {k} has {out[k]}"
        )
    return out


def _handedness(raw: NDArray[Any] | None, frames: int, source: str) -> tuple[str, ...] | None:
    """The ``handedness`` array (T,) of ``right``, ``left`` or ``""``, checked; None when
    the file has none."""
    if raw is None:
        return None
    check_array_kind(raw, "U", RecordingError, source, "handedness", "strings")
    if raw.shape != (frames,):
        raise RecordingError(f"{source}: 'handedness' must be ({frames},), got {raw.shape}")
    sides = tuple(str(v) for v in raw.tolist())
    bad = sorted(set(sides) - set(SIDES))
    if bad:
        raise RecordingError(
            f"{source}: 'handedness' holds {shorten(plain_list(bad), 200)}; "
            "expected 'right', 'left' or '' (no hand)"
        )
    return sides


def _fill_missing(
    keypoints: FloatArray, no_hand: NDArray[np.bool_], source: str
) -> tuple[FloatArray, int]:
    """``keypoints`` (T, k, 3) with each frame of ``no_hand`` replaced by the nearest earlier
    frame with a hand (the first one for the frames before it); how many were replaced."""
    if not no_hand.any():
        return keypoints, 0
    tracked = np.flatnonzero(~no_hand)
    if tracked.size == 0:
        raise RecordingError(
            f"{source}: no frame has a hand (every 'confidence' is 0): nothing to map"
        )
    # for every frame, the last tracked frame at or before it (the first tracked one before it)
    latest = np.maximum.accumulate(np.where(no_hand, -1, np.arange(len(no_hand))))
    latest[latest < 0] = tracked[0]
    return keypoints[latest], int(np.count_nonzero(no_hand))
