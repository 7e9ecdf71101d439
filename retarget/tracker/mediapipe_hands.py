"""MediaPipe hand tracking for ``retarget track``: video or camera frames -> 21 hand keypoints.

A standalone program run by ``retarget track`` under the tracker's own Python (MediaPipe
0.10.21 needs numpy < 2; retarget needs numpy 2). It imports only the standard library, numpy,
OpenCV, MediaPipe and pyzmq, never retarget::

    python -I mediapipe_hands.py (--video FILE | --camera N) [--output KEYPOINTS.npz]
        [--publish tcp://127.0.0.1:5557] [--hand any|right|left] [--hand-landmarker FILE.task]
        [--frames N] [--duration S] [--paced] [--mirrored] [--model-complexity 0|1]
        [--min-detection 0.5] [--min-tracking 0.5]
    python -I mediapipe_hands.py --check [--hand-landmarker FILE.task]

**Models.** By default the legacy ``mediapipe.solutions.hands`` graph with the hand model the
wheel bundles (``hand_landmark_full.tflite``, or ``_lite`` with ``--model-complexity 0``;
MediaPipe <= 0.10.21). ``--hand-landmarker FILE.task`` uses the Tasks API's
``HandLandmarker`` with that model bundle instead (any MediaPipe with the Tasks API; releases
from 0.10.30 ship no hand model, so this is how they are used: download
``hand_landmarker.task`` once from MediaPipe's model page).

**Each frame** (BGR from OpenCV, converted to RGB; ``--mirrored`` flips a mirror image back
first) gives at most one hand: the one of the side ``--hand`` asks for (``any``: either) with
the highest score. Its *keypoints* are MediaPipe's 21 world landmarks [m] in MediaPipe's order
(0 wrist; 1-4 thumb CMC, MCP, IP, tip; 5-8 index MCP, PIP, DIP, tip; 9-12 middle; 13-16 ring;
17-20 little), camera-aligned (x right, y down, z away from the camera), origin near the hand's
centre. Its *handedness* is the operator's real hand, ``right`` or ``left``: the legacy graph
labels hands as if the image were mirrored (MediaPipe's documented convention), so its label
is swapped; the Tasks API labels the image as it is. Its *confidence* is MediaPipe's
handedness score (in [0.5, 1] for a hand it reports), the only per-hand score both APIs give;
a frame without a hand has confidence 0.

**Output file** (``--output``, written when tracking ends, also on Ctrl-C / SIGTERM, via a
temporary file renamed into place): an ``.npz`` with ``keypoints`` (T, 21, 3) float64 [m] (NaN
for frames without a hand), ``time`` (T,) [s] since the first frame (a video: frame index /
its frame rate; a camera: the capture clock), ``handedness`` (T,) str (``right``, ``left``,
``""`` without a hand) and ``confidence`` (T,) float64 (0 without a hand). ``retarget map
--input-kind keypoints`` reads it.

**Messages** (``--publish ADDR``: a ZeroMQ PUB socket bound to ADDR; ``retarget teleop
--source zmq://HOST:PORT`` subscribes): one JSON object per frame, the keypoint message of
``retarget.teleop.devices.messages``::

    {"keypoints": [[x, y, z], ... 21] | null, "handedness": "right", "confidence": 0.97,
     "stamp": 1765600000.123, "frame": 17}

``stamp``: the frame's capture time, seconds since the Unix epoch; ``keypoints`` null (and
confidence 0, no handedness) for a frame without a hand. A video is tracked as fast as the
tracker runs (``--paced``: at its own frame rate, as a camera would deliver it).

Exit codes: 0 done (the summary on stdout), 2 bad input or a missing package (one line on
stderr, ``retarget track: error: ...``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from typing import Any

try:
    import cv2
    import mediapipe as mp
    import numpy as np
    import zmq
except ImportError as _missing:  # not the tracker's environment
    sys.stderr.write(
        f"retarget track: error: {sys.executable} cannot import {_missing.name!r}: it is not "
        "the tracker's environment; make one with `retarget track --setup DIR` and pass "
        "--python DIR/bin/python (or set RETARGET_TRACKER_PYTHON)\n"
    )
    raise SystemExit(2) from None

PROG = "retarget track"
POINTS = 21
SIDES = ("right", "left")
#: the legacy graph's label of a hand, for an unmirrored image, is the other side
LEGACY_SWAP = {"Left": "right", "Right": "left"}
TASKS_SIDE = {"Left": "left", "Right": "right"}
#: a video whose container gives no frame rate is taken at this many frames per second
DEFAULT_FPS = 30.0
#: a camera that fails this many reads in a row has gone away
CAMERA_RETRIES = 50


class TrackerError(Exception):
    """Bad input: one line on stderr, exit code 2."""


@dataclass(frozen=True)
class Hand:
    """One tracked hand: ``points`` (21, 3) world landmarks [m], the operator's ``side``
    (``right`` / ``left``), MediaPipe's handedness ``score``."""

    points: Any
    side: str
    score: float


# ---------------------------------------------------------------------- detectors
class LegacyHands:
    """``mediapipe.solutions.hands`` with the hand model the wheel bundles."""

    name = "mediapipe.solutions.hands"

    def __init__(self, hands: int, complexity: int, detection: float, tracking: float) -> None:
        solutions = getattr(mp, "solutions", None)
        if solutions is None or not hasattr(solutions, "hands"):
            raise TrackerError(
                f"MediaPipe {mp.__version__} has no legacy hand model (mediapipe.solutions was "
                "removed after 0.10.21): pass --hand-landmarker FILE.task, or install "
                "mediapipe==0.10.21"
            )
        self._hands = solutions.hands.Hands(
            static_image_mode=False,
            max_num_hands=hands,
            model_complexity=complexity,
            min_detection_confidence=detection,
            min_tracking_confidence=tracking,
        )

    def detect(self, rgb: Any, t_ms: int) -> list[Hand]:
        result = self._hands.process(rgb)
        worlds = result.multi_hand_world_landmarks or []
        labels = result.multi_handedness or []
        return [
            Hand(
                np.array([[p.x, p.y, p.z] for p in world.landmark], dtype=float),
                LEGACY_SWAP.get(label.classification[0].label, ""),
                float(label.classification[0].score),
            )
            for world, label in zip(worlds, labels)
        ]

    def close(self) -> None:
        self._hands.close()


class TasksHands:
    """The Tasks API's ``HandLandmarker`` with a ``.task`` model bundle, in video mode."""

    name = "mediapipe.tasks HandLandmarker"

    def __init__(self, task: str, hands: int, detection: float, tracking: float) -> None:
        if not os.path.isfile(task):
            raise TrackerError(f"--hand-landmarker {task}: no such file")
        vision = mp.tasks.vision
        options = vision.HandLandmarkerOptions(
            base_options=mp.tasks.BaseOptions(model_asset_path=task),
            running_mode=vision.RunningMode.VIDEO,
            num_hands=hands,
            min_hand_detection_confidence=detection,
            min_hand_presence_confidence=tracking,
            min_tracking_confidence=tracking,
        )
        try:
            self._landmarker = vision.HandLandmarker.create_from_options(options)
        except (RuntimeError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise TrackerError(
                f"--hand-landmarker {task}: not a hand landmarker model ({first})"
            ) from None
        self._last_ms = -1

    def detect(self, rgb: Any, t_ms: int) -> list[Hand]:
        t_ms = max(t_ms, self._last_ms + 1)  # the graph needs increasing timestamps
        self._last_ms = t_ms
        image = mp.Image(image_format=mp.ImageFormat.SRGB, data=np.ascontiguousarray(rgb))
        result = self._landmarker.detect_for_video(image, t_ms)
        return [
            Hand(
                np.array([[p.x, p.y, p.z] for p in world], dtype=float),
                TASKS_SIDE.get(label[0].category_name, ""),
                float(label[0].score),
            )
            for world, label in zip(result.hand_world_landmarks, result.handedness)
        ]

    def close(self) -> None:
        self._landmarker.close()


def pick_hand(hands: list[Hand], want: str) -> Hand | None:
    """The hand of side ``want`` (``any``: either) with the highest score, or None."""
    fitting = [h for h in hands if want == "any" or h.side == want]
    return max(fitting, key=lambda h: h.score) if fitting else None


# ---------------------------------------------------------------------- frames in
@dataclass(frozen=True)
class Image:
    """One camera or video frame: ``image`` BGR, ``time`` [s] since the first frame,
    ``stamp`` [s since the epoch] when it was captured."""

    image: Any
    time: float
    stamp: float


def open_video(path: str) -> Any:
    """An OpenCV capture of the video file ``path`` (checked now, before the model loads)."""
    if not os.path.isfile(path):
        raise TrackerError(f"--video {path}: no such file")
    capture = cv2.VideoCapture(path)
    if not capture.isOpened():
        raise TrackerError(f"--video {path}: OpenCV cannot open it as a video")
    return capture


def open_camera(index: int) -> Any:
    """An OpenCV capture of camera ``index`` (OpenCV's device number)."""
    capture = cv2.VideoCapture(index)
    if not capture.isOpened():
        raise TrackerError(f"--camera {index}: OpenCV cannot open this camera")
    return capture


def video_frames(
    capture: Any, path: str, paced: bool, stop: Callable[[], bool]
) -> Generator[Image, None, None]:
    """The frames of a video file's ``capture``, timed by its frame rate (``paced``:
    delivered at it)."""
    fps = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
    if not (math.isfinite(fps) and fps > 0):
        fps = DEFAULT_FPS
    start = time.time()
    k = 0
    try:
        while not stop():
            ok, image = capture.read()
            if not ok:
                if k == 0:
                    raise TrackerError(f"--video {path}: no frame could be read")
                return
            t = k / fps
            if paced:
                time.sleep(max(start + t - time.time(), 0.0))
            yield Image(image, t, time.time())
            k += 1
    finally:
        capture.release()


def camera_frames(
    capture: Any, index: int, stop: Callable[[], bool]
) -> Generator[Image, None, None]:
    """Frames of camera ``index``'s ``capture`` as they are captured."""
    start = time.monotonic()
    failures = 0
    try:
        while not stop():
            ok, image = capture.read()
            if not ok:
                failures += 1
                if failures >= CAMERA_RETRIES:
                    raise TrackerError(f"--camera {index}: the camera stopped delivering frames")
                time.sleep(0.01)
                continue
            failures = 0
            yield Image(image, time.monotonic() - start, time.time())
    finally:
        capture.release()


# ---------------------------------------------------------------------- frames out
def encode_frame(hand: Hand | None, stamp: float, frame: int) -> bytes:
    """The JSON keypoint message of one frame (module docstring)."""
    obj: dict[str, object] = {"stamp": float(stamp), "frame": int(frame)}
    if hand is None:
        obj.update(keypoints=None, confidence=0.0)
    else:
        obj.update(
            keypoints=[[float(v) for v in p] for p in hand.points],
            handedness=hand.side,
            confidence=float(hand.score),
        )
    return json.dumps(obj, allow_nan=False).encode("utf-8")


@dataclass
class Recorder:
    """Every frame's keypoints, time, handedness and confidence, for the output file."""

    keypoints: list[Any] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    handedness: list[str] = field(default_factory=list)
    confidence: list[float] = field(default_factory=list)

    def add(self, hand: Hand | None, t: float) -> None:
        self.keypoints.append(np.full((POINTS, 3), np.nan) if hand is None else hand.points)
        self.times.append(t)
        self.handedness.append("" if hand is None else hand.side)
        self.confidence.append(0.0 if hand is None else hand.score)

    def arrays(self) -> dict[str, Any]:
        return {
            "keypoints": np.array(self.keypoints, dtype=float).reshape(-1, POINTS, 3),
            "time": np.array(self.times, dtype=float),
            "handedness": np.array(self.handedness, dtype="<U5"),
            "confidence": np.array(self.confidence, dtype=float),
        }

    def save(self, path: str) -> None:
        """Write the ``.npz`` through a temporary file in the same folder, renamed into place."""
        folder = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(prefix=".keypoints-", suffix=".npz", dir=folder)
        try:
            with os.fdopen(fd, "wb") as handle:
                np.savez(handle, **self.arrays())
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise


class Publisher:
    """A ZeroMQ PUB socket bound to ``address``, one message per frame."""

    def __init__(self, address: str) -> None:
        self._socket: Any = zmq.Context.instance().socket(zmq.PUB)
        self._socket.setsockopt(zmq.LINGER, 200)
        try:
            self._socket.bind(address)
        except zmq.ZMQError as exc:
            self._socket.close(linger=0)
            raise TrackerError(f"--publish {address}: {exc}") from None

    def send(self, message: bytes) -> None:
        with contextlib.suppress(zmq.Again):  # no room (a stalled subscriber): dropped
            self._socket.send(message, zmq.NOBLOCK)

    def close(self) -> None:
        self._socket.close()


# ---------------------------------------------------------------------- the run
@dataclass
class Summary:
    frames: int = 0
    with_hand: int = 0
    sides: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0

    def line(self) -> str:
        share = 100.0 * self.with_hand / self.frames if self.frames else 0.0
        rate = self.frames / self.seconds if self.seconds > 0 else 0.0
        sides = ", ".join(f"{k} {v}" for k, v in sorted(self.sides.items()))
        return (
            f"tracked {self.frames} frames in {self.seconds:.1f} s ({rate:.1f} frames/s): a hand "
            f"in {self.with_hand} ({share:.1f}%)" + (f" ({sides})" if sides else "")
        )


def track(
    frames: Iterator[Image],
    detector: Any,
    want: str = "any",
    mirrored: bool = False,
    recorder: Recorder | None = None,
    publish: Callable[[bytes], None] | None = None,
    max_frames: int | None = None,
    duration: float | None = None,
    progress: Callable[[Summary], None] | None = None,
) -> Summary:
    """Track every frame (module docstring) until the frames end, ``max_frames`` or
    ``duration`` [s of frame time]; records and publishes each one."""
    summary = Summary()
    start = time.perf_counter()
    for k, frame in enumerate(frames):
        if (max_frames is not None and k >= max_frames) or (
            duration is not None and frame.time >= duration
        ):
            break
        image = cv2.flip(frame.image, 1) if mirrored else frame.image
        rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
        hand = pick_hand(detector.detect(rgb, round(frame.time * 1000)), want)
        summary.frames += 1
        if hand is not None:
            summary.with_hand += 1
            summary.sides[hand.side] = summary.sides.get(hand.side, 0) + 1
        if recorder is not None:
            recorder.add(hand, frame.time)
        if publish is not None:
            publish(encode_frame(hand, frame.stamp, k))
        summary.seconds = time.perf_counter() - start
        if progress is not None:
            progress(summary)
    summary.seconds = time.perf_counter() - start
    return summary


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    source = p.add_mutually_exclusive_group()
    source.add_argument("--video", metavar="FILE", help="track the frames of a video file")
    source.add_argument("--camera", metavar="N", type=int, help="track camera N (OpenCV's index)")
    p.add_argument("--output", metavar="FILE.npz", help="write the keypoints of every frame")
    p.add_argument("--publish", metavar="ADDR", help="publish each frame on ZeroMQ (bind ADDR)")
    p.add_argument("--hand", choices=("any", "right", "left"), default="any")
    p.add_argument("--hand-landmarker", metavar="FILE.task", help="Tasks API model bundle")
    p.add_argument("--frames", type=int, help="stop after this many frames")
    p.add_argument("--duration", type=float, help="stop after this many seconds of frames")
    p.add_argument("--paced", action="store_true", help="deliver a video at its frame rate")
    p.add_argument("--mirrored", action="store_true", help="the frames are a mirror image")
    p.add_argument("--model-complexity", type=int, choices=(0, 1), default=1)
    p.add_argument("--min-detection", type=float, default=0.5)
    p.add_argument("--min-tracking", type=float, default=0.5)
    p.add_argument("--check", action="store_true", help="report the environment and exit")
    return p.parse_args(argv)


def check_args(args: argparse.Namespace) -> None:
    if args.check:
        return
    if args.video is None and args.camera is None:
        raise TrackerError("give --video FILE or --camera N")
    if args.output is None and args.publish is None:
        raise TrackerError("give --output FILE.npz, --publish ADDR, or both")
    if args.output is not None and not args.output.lower().endswith(".npz"):
        raise TrackerError(f"--output {args.output}: the keypoint file is an .npz")
    if args.frames is not None and args.frames < 1:
        raise TrackerError(f"--frames must be >= 1, got {args.frames}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise TrackerError(f"--duration must be a number of seconds > 0, got {args.duration}")
    for name in ("min_detection", "min_tracking"):
        value = getattr(args, name)
        if not 0 <= value <= 1:
            raise TrackerError(f"--{name.replace('_', '-')} must be in [0, 1], got {value}")


def make_detector(args: argparse.Namespace) -> Any:
    hands = 1 if args.hand == "any" else 2  # to choose a side, see both hands
    if args.hand_landmarker:
        return TasksHands(args.hand_landmarker, hands, args.min_detection, args.min_tracking)
    return LegacyHands(hands, args.model_complexity, args.min_detection, args.min_tracking)


def environment(args: argparse.Namespace) -> dict[str, object]:
    """What ``--check`` reports: versions, and whether the model loads."""
    report: dict[str, object] = {
        "python": sys.executable,
        "numpy": np.__version__,
        "mediapipe": mp.__version__,
        "opencv": cv2.__version__,
        "pyzmq": zmq.__version__,
    }
    detector = make_detector(args)
    report["model"] = detector.name
    detector.close()
    return report


def run(args: argparse.Namespace) -> int:
    check_args(args)
    if args.check:
        print(json.dumps(environment(args)))
        return 0
    stopping: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stopping.append(signum)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _track(args, stopping)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _track(args: argparse.Namespace, stopping: list[int]) -> int:
    """Open the frames, the model and the outputs, track, write the file, report."""
    if args.video is not None:
        capture = open_video(args.video)
        frames = video_frames(capture, args.video, args.paced, lambda: bool(stopping))
    else:
        capture = open_camera(args.camera)
        frames = camera_frames(capture, args.camera, lambda: bool(stopping))
    try:
        detector = make_detector(args)
    except BaseException:
        capture.release()
        raise
    publisher = Publisher(args.publish) if args.publish else None
    recorder = Recorder() if args.output else None
    shown = [time.monotonic()]

    def progress(summary: Summary) -> None:
        if sys.stderr.isatty() and time.monotonic() - shown[0] > 1.0:
            shown[0] = time.monotonic()
            sys.stderr.write("\r" + summary.line())
            sys.stderr.flush()

    try:
        summary = track(
            frames,
            detector,
            args.hand,
            args.mirrored,
            recorder,
            publisher.send if publisher else None,
            args.frames,
            args.duration,
            progress,
        )
    finally:
        frames.close()
        capture.release()
        detector.close()
        if publisher is not None:
            publisher.close()
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    line = summary.line() + f", {detector.name}"
    if recorder is not None:
        recorder.save(args.output)
        line += f"; wrote {args.output}"
    if stopping:
        line += f" (stopped by {signal.Signals(stopping[0]).name})"
    print(line, flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        return run(args)
    except TrackerError as exc:
        sys.stderr.write(f"{PROG}: error: {exc}\n")
        return 2
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        sys.stderr.write(f"{PROG}: error: {where}{exc.strerror or exc}\n")
        return 2


if __name__ == "__main__":
    sys.exit(main())
