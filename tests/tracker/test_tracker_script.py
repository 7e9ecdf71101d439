"""The tracker program (retarget/tracker/mediapipe_hands.py) without MediaPipe: it imports
nothing of retarget, its messages decode with the live loop's decoder, its output file reads
with the keypoint reader, the legacy labels are swapped to the operator's side, and a Python
without MediaPipe gets one error line. OpenCV and MediaPipe are stand-ins here; tests/tracker/
test_track.py runs the real ones."""

from __future__ import annotations

import ast
import importlib.util
import subprocess
import sys
import types
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import ClassVar

import numpy as np
import pytest

from retarget.io.keypoints import read_keypoints
from retarget.teleop.devices.messages import decode_message
from retarget.tracker import SCRIPT

#: what the tracker may import: the standard library's modules it uses, and its four packages
ALLOWED = {
    "__future__",
    "argparse",
    "contextlib",
    "json",
    "math",
    "os",
    "signal",
    "sys",
    "tempfile",
    "time",
    "collections",
    "dataclasses",
    "typing",
    "cv2",
    "mediapipe",
    "numpy",
    "zmq",
}


def test_the_tracker_imports_nothing_of_retarget() -> None:
    tree = ast.parse(SCRIPT.read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, "no relative imports: it runs as a script"
            imported.add((node.module or "").split(".")[0])
    assert imported <= ALLOWED, imported - ALLOWED


def test_a_python_without_mediapipe_gets_one_error_line(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-I", str(SCRIPT), "--video", "x.mp4", "--output", "k.npz"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("retarget track: error: ")
    assert "cannot import" in lines[0] and "retarget track --setup" in lines[0]
    assert not (tmp_path / "k.npz").exists()


# ---------------------------------------------------------------------- stand-ins
class FakeLegacyHands:
    """``mediapipe.solutions.hands.Hands``: returns the scripted results in turn."""

    script: ClassVar[list[list[tuple[np.ndarray, str, float]]]] = []

    def __init__(self, **options: object) -> None:
        self.options = options
        self.calls = 0

    def process(self, rgb: np.ndarray) -> SimpleNamespace:
        hands = self.script[self.calls % len(self.script)]
        self.calls += 1
        if not hands:
            return SimpleNamespace(multi_hand_world_landmarks=None, multi_handedness=None)
        worlds = [
            SimpleNamespace(landmark=[SimpleNamespace(x=x, y=y, z=z) for x, y, z in pts])
            for pts, _, _ in hands
        ]
        labels = [
            SimpleNamespace(classification=[SimpleNamespace(label=label, score=score)])
            for _, label, score in hands
        ]
        return SimpleNamespace(multi_hand_world_landmarks=worlds, multi_handedness=labels)

    def close(self) -> None:
        pass


class FakeLandmarker:
    """The Tasks API's ``HandLandmarker`` in video mode; records the timestamps it gets."""

    stamps: ClassVar[list[int]] = []

    @classmethod
    def create_from_options(cls, options: SimpleNamespace) -> FakeLandmarker:
        return cls()

    def detect_for_video(self, image: SimpleNamespace, t_ms: int) -> SimpleNamespace:
        self.stamps.append(t_ms)
        points = [SimpleNamespace(x=0.01 * i, y=0.0, z=0.0) for i in range(21)]
        label = [SimpleNamespace(category_name="Right", score=0.8)]
        return SimpleNamespace(hand_world_landmarks=[points], handedness=[label])

    def close(self) -> None:
        pass


@pytest.fixture
def tracker(monkeypatch: pytest.MonkeyPatch) -> Iterator[types.ModuleType]:
    """The tracker program loaded as a module, with stand-ins for OpenCV and MediaPipe."""
    cv2 = types.ModuleType("cv2")
    cv2.COLOR_BGR2RGB = 4  # type: ignore[attr-defined]
    cv2.flip = lambda image, code: image[:, ::-1]  # type: ignore[attr-defined]
    cv2.cvtColor = lambda image, code: image[..., ::-1]  # type: ignore[attr-defined]
    mp = types.ModuleType("mediapipe")
    mp.__version__ = "0.10.21"  # type: ignore[attr-defined]
    mp.solutions = SimpleNamespace(hands=SimpleNamespace(Hands=FakeLegacyHands))  # type: ignore[attr-defined]
    vision = SimpleNamespace(
        HandLandmarkerOptions=lambda **kw: SimpleNamespace(**kw),
        RunningMode=SimpleNamespace(VIDEO="VIDEO"),
        HandLandmarker=FakeLandmarker,
    )
    mp.tasks = SimpleNamespace(vision=vision, BaseOptions=lambda **kw: SimpleNamespace(**kw))  # type: ignore[attr-defined]
    mp.Image = lambda **kw: SimpleNamespace(**kw)  # type: ignore[attr-defined]
    mp.ImageFormat = SimpleNamespace(SRGB="SRGB")  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "cv2", cv2)
    monkeypatch.setitem(sys.modules, "mediapipe", mp)
    spec = importlib.util.spec_from_file_location("retarget_tracker_program", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)
    spec.loader.exec_module(module)
    yield module


def _frames(module: types.ModuleType, n: int) -> Iterator[object]:
    image = np.zeros((4, 6, 3), dtype=np.uint8)
    return iter(module.Image(image, k / 30.0, 1.7e9 + k / 30.0) for k in range(n))


def _points(scale: float) -> np.ndarray:
    return np.linspace(0, scale, 63).reshape(21, 3)


# ---------------------------------------------------------------------- the program
def test_legacy_labels_are_swapped_and_the_chosen_side_is_kept(tracker) -> None:  # type: ignore[no-untyped-def]
    FakeLegacyHands.script = [
        [(_points(0.1), "Left", 0.9)],  # MediaPipe's "Left" on an unmirrored image: a right hand
        [],  # no hand
        [(_points(0.2), "Right", 0.7), (_points(0.3), "Left", 0.6)],  # both hands
    ]
    detector = tracker.LegacyHands(hands=2, complexity=1, detection=0.5, tracking=0.5)
    rgb = np.zeros((2, 2, 3))
    first = detector.detect(rgb, 0)
    assert [(h.side, h.score) for h in first] == [("right", 0.9)]
    np.testing.assert_allclose(first[0].points, _points(0.1))
    assert detector.detect(rgb, 33) == []
    both = detector.detect(rgb, 66)
    assert tracker.pick_hand(both, "any").side == "left"  # the higher score
    right = tracker.pick_hand(both, "right")
    assert right.side == "right" and right.score == 0.6
    assert tracker.pick_hand(both[:1], "right") is None


def test_tracking_records_and_publishes_every_frame(tracker, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    FakeLegacyHands.script = [[(_points(0.1), "Left", 0.9)], [], [(_points(0.2), "Left", 0.8)]]
    detector = tracker.LegacyHands(hands=1, complexity=1, detection=0.5, tracking=0.5)
    recorder = tracker.Recorder()
    sent: list[bytes] = []
    summary = tracker.track(
        _frames(tracker, 10), detector, recorder=recorder, publish=sent.append, max_frames=6
    )
    assert (summary.frames, summary.with_hand, summary.sides) == (6, 4, {"right": 4})
    assert "a hand in 4 (66.7%)" in summary.line()
    # the messages are the live loop's keypoint messages
    messages = [decode_message(data) for data in sent]
    assert len(messages) == 6 and all(m.kind == "keypoints" for m in messages)
    assert messages[0].keypoints is not None and messages[0].handedness == "right"
    np.testing.assert_allclose(messages[0].keypoints, _points(0.1))
    assert messages[0].confidence == 0.9 and messages[0].stamp == pytest.approx(1.7e9)
    assert messages[1].keypoints is None and messages[1].confidence == 0.0
    # the output file reads with the keypoint reader; the frames without a hand are filled
    path = tmp_path / "k.npz"
    recorder.save(str(path))
    raw = np.load(path)
    assert sorted(raw.files) == ["confidence", "handedness", "keypoints", "time"]
    assert np.isnan(raw["keypoints"][1]).all() and raw["handedness"][1] == ""
    recording = read_keypoints(path)
    assert len(recording) == 6 and recording.missing == 2
    np.testing.assert_allclose(recording.keypoints[1], _points(0.1))
    assert recording.time is not None
    np.testing.assert_allclose(recording.time, np.arange(6) / 30.0)
    assert [p.name for p in tmp_path.iterdir()] == ["k.npz"]  # no temporary file left


def test_duration_and_mirrored_frames(tracker) -> None:  # type: ignore[no-untyped-def]
    seen: list[np.ndarray] = []

    class Detector:
        name = "probe"

        def detect(self, rgb: np.ndarray, t_ms: int) -> list[object]:
            seen.append(rgb)
            return []

    frames = list(_frames(tracker, 10))
    frames[0].image[0, 0] = (1, 2, 3)  # BGR, top left
    summary = tracker.track(iter(frames), Detector(), mirrored=True, duration=0.1)
    assert summary.frames == 3  # 0, 1/30, 2/30 s
    assert tuple(seen[0][0, -1]) == (3, 2, 1)  # flipped back, and RGB


def test_the_tasks_api_labels_the_image_as_it_is(tracker, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    task = tmp_path / "hand_landmarker.task"
    task.write_bytes(b"model")
    detector = tracker.TasksHands(str(task), hands=1, detection=0.5, tracking=0.5)
    FakeLandmarker.stamps = []
    hands = detector.detect(np.zeros((2, 2, 3)), 0)
    detector.detect(np.zeros((2, 2, 3)), 0)  # the same time again: made increasing
    assert [(h.side, h.score) for h in hands] == [("right", 0.8)]
    assert FakeLandmarker.stamps == [0, 1]
    with pytest.raises(tracker.TrackerError, match="no such file"):
        tracker.TasksHands(str(tmp_path / "none.task"), 1, 0.5, 0.5)


def test_bad_arguments_are_one_error_line(tracker, capsys: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    for argv, match in [
        (["--output", "k.npz"], "give --video FILE or --camera N"),
        (["--video", "v.mp4"], "give --output FILE.npz, --publish ADDR"),
        (["--video", "v.mp4", "--output", "k.csv"], "is an .npz"),
        (["--video", "v.mp4", "--output", "k.npz", "--frames", "0"], "--frames must be >= 1"),
        (["--video", "missing.mp4", "--output", "k.npz"], "--video missing.mp4: no such file"),
    ]:
        assert tracker.main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("retarget track: error: ") and match in err, err
