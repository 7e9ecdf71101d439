"""Guided live calibration: walk the operator through the five calibration poses.

For each pose of :data:`retarget.model.calibration.POSE_NAMES`: an instruction, a countdown (the
operator gets into the pose), then a short window during which the source's good frames are
collected and averaged. The five averaged poses are the calibration poses
(:func:`retarget.model.calibration.calibrate`: the origin is the ``curl_min`` pose, delta comes from
the extremes of all five). Frames with NaN/Inf values or far outside the hand's limits are
rejected (:class:`~retarget.teleop.safety.InputGuard`); a pose window without a single good
frame is an error naming the pose. A hand tracker's keypoint frames (``retarget track
--publish``, XR hand joints; any layout) are fitted to the human model first, as in the live
loop; frames without a hand, below the confidence threshold or of the other hand are rejected.

Before each countdown the source is told which pose is asked for
(:meth:`~retarget.teleop.sources.base.Source.perform`): the synthetic operator and scripted
test sources hold it; real devices ignore it.

Time is injectable: ``clock`` [s] and ``sleep`` default to ``time.monotonic`` and
``time.sleep``; a test passes a fake clock whose ``sleep`` advances it, and runs in
milliseconds.
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from retarget.errors import CalibrationError, RetargetError
from retarget.io.recording import Recording, write_recording
from retarget.mappings.keypoint_fit import KeypointFit
from retarget.model.calibration import POSE_NAMES, Calibration, calibrate, save_calibration
from retarget.teleop.safety import InputGuard

if TYPE_CHECKING:
    from retarget.model.hand import Hand
    from retarget.teleop.sources.base import Frame, Source

FloatArray = NDArray[np.float64]
#: the longest countdown before a pose window and the longest window [s]
MAX_COUNTDOWN_S = 30
MAX_WINDOW_S = 30.0
INSTRUCTIONS: dict[str, str] = {
    "spread_min_size_max": "fingers together, hand wide open (as around the largest object)",
    "spread_max": "spread the fingers as far as they go",
    "size_min": "the smallest grasp: pinch the fingertips together",
    "curl_max": "curl the fingers into a fist",
    "curl_min": "flat, relaxed hand (this pose becomes the origin)",
}


@dataclass(frozen=True)
class PoseCapture:
    """One captured pose: its name, the averaged joint values (n,), how many good frames were
    averaged and how many were rejected, and the spread (max std over joints) [rad]."""

    name: str
    q: FloatArray
    frames: int
    rejected: int
    spread: float


def _poll(source: Source, now: float) -> Frame | None:
    """Poll ``source``; an unexpected exception from it becomes one
    :class:`~retarget.errors.CalibrationError` naming the source (nothing is written)."""
    try:
        return source.poll(now)
    except RetargetError:
        raise
    except Exception as exc:  # a source's failure ends the calibration with one line
        text = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
        raise CalibrationError(
            f"guided calibration: the {source.name} source failed ({text}); check it and try again"
        ) from None


class _FrameJoints:
    """The hand's joint values of a source frame, or None (rejected and counted by the
    guard): a joint frame's ``q``; a hand tracker's keypoint frame (``kind ==
    "keypoints"``: any layout, a frame of the other hand or below the guard's confidence
    rejected) fitted to the hand by a :class:`~retarget.mappings.keypoint_fit.KeypointFit`
    warm-started across frames (the human model only)."""

    def __init__(self, hand: Hand, guard: InputGuard) -> None:
        self.hand = hand
        self.guard = guard
        self._fit: KeypointFit | None = None

    def __call__(self, frame: Frame) -> FloatArray | None:
        return self.guard.frame_joints(frame, self._fit_keypoints)

    def _fit_keypoints(self, points: FloatArray) -> FloatArray:
        if self._fit is None:
            self._fit = KeypointFit(self.hand)
        return self._fit.fit_frame(points)


def capture_poses(
    source: Source,
    hand: Hand,
    prompt: Callable[[str], None] = print,
    countdown: int = 3,
    window: float = 1.0,
    rate: float = 100.0,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    wall: Callable[[], float] = time.time,
    wait: Callable[[str], None] | None = None,
    margin: float = 0.5,
) -> list[PoseCapture]:
    """Capture the five poses from ``source`` (opened and closed here).

    ``prompt`` shows a line to the operator; ``wait`` (optional) blocks until the operator is
    ready (e.g. waits for Enter); ``countdown`` [s, whole seconds]; ``window`` [s] of frames
    averaged, polled at ``rate`` [Hz]; ``margin``: see :class:`InputGuard`.
    """
    if not (
        0 <= countdown <= MAX_COUNTDOWN_S
        and 0 < window <= MAX_WINDOW_S
        and 0 < rate <= 10000
        and math.isfinite(window)
    ):
        raise CalibrationError(
            f"guided calibration: countdown 0..{MAX_COUNTDOWN_S} s, window in (0, "
            f"{MAX_WINDOW_S:g}] s and rate in (0, 10000] Hz needed, got {countdown}, "
            f"{window:g}, {rate:g}"
        )
    guard = InputGuard(hand, margin)
    joints = _FrameJoints(hand, guard)
    captures: list[PoseCapture] = []
    source.open(wall())
    try:
        for k, name in enumerate(POSE_NAMES, start=1):
            prompt(f"pose {k}/{len(POSE_NAMES)}: {name}: {INSTRUCTIONS[name]}")
            source.perform(name)  # a scripted operator holds it; a real one reads the prompt
            if wait is not None:
                wait(name)
            for remaining in range(countdown, 0, -1):
                prompt(f"  {remaining} ...")
                end = clock() + 1.0
                while clock() < end:
                    _poll(source, wall())  # keep the stream drained while the operator moves
                    sleep(min(1.0 / rate, max(0.0, end - clock())))
            prompt(f"  hold still: recording {window:g} s")
            rows: list[FloatArray] = []
            before = guard.rejected_total
            end = clock() + window
            while clock() < end:
                frame = _poll(source, wall())
                if frame is not None:
                    q = joints(frame)
                    if q is not None:
                        rows.append(q)
                sleep(1.0 / rate)
            rejected = guard.rejected_total - before
            if not rows:
                raise CalibrationError(
                    f"guided calibration: no good frames from the {source.name} source during "
                    f"pose {name!r} ({rejected} rejected"
                    + (f", last: {guard.last_reason}" if rejected else "")
                    + f") in {window:g} s; check the source and try again"
                )
            data = np.array(rows)
            captures.append(
                PoseCapture(name, data.mean(axis=0), len(rows), rejected, float(data.std(0).max()))
            )
            prompt(f"  got {len(rows)} frames" + (f" ({rejected} rejected)" if rejected else ""))
    finally:
        source.close()
    return captures


def poses_recording(captures: list[PoseCapture], hand: Hand) -> Recording:
    """The captured poses as a labelled poses recording (one averaged row per pose)."""
    return Recording(
        q=np.array([c.q for c in captures]),
        joint_names=hand.joint_names,
        labels=tuple(c.name for c in captures),
    )


def calibrate_captures(
    captures: list[PoseCapture],
    hand: Hand,
    output: str | Path,
    poses_output: str | Path,
) -> Calibration:
    """Calibrate ``hand`` from the captures; write the poses file and the calibration file
    only when calibrating succeeded (no partial output)."""
    recording = poses_recording(captures, hand)
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder) / "poses.csv"
        write_recording(tmp, recording)
        calibration = calibrate(hand, tmp)
    calibration = replace(calibration, poses_file=str(poses_output))
    write_recording(poses_output, recording)
    save_calibration(calibration, output)
    return calibration


def default_poses_path(output: str | Path) -> Path:
    """Where the captured poses go beside a calibration file ``NAME.json``: ``NAME.poses.csv``."""
    path = Path(output)
    return path.with_name(path.stem + ".poses.csv")
