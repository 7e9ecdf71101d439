"""``retarget track`` with real MediaPipe, end to end (issue 12, part 3): the bundled video
(tests/data/human_hand_video.mp4, a right hand) has a hand in at least 90 % of its frames, the
keypoints drive ``retarget map`` with the subspace method, and the tracker's messages drive
``retarget teleop --source zmq://...``; the Tasks API path (``--hand-landmarker``) agrees with
the legacy one.

The tracker runs in its own environment, named by RETARGET_TRACKER_PYTHON (``retarget track
--setup DIR`` makes one; .ci/run does). Without it these tests skip, unless
RETARGET_REQUIRE_TRACKER is set (CI), where they fail.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.tracker

VIDEO = Path(__file__).resolve().parent.parent / "data" / "human_hand_video.mp4"
FRAMES = 621
RETARGET = [sys.executable, "-m", "retarget.cli.main"]


@pytest.fixture(scope="module")
def tracker_python() -> str:
    python = os.environ.get("RETARGET_TRACKER_PYTHON")
    if not python:
        message = (
            "no tracker environment: set RETARGET_TRACKER_PYTHON to its Python "
            "(make one with `retarget track --setup DIR`)"
        )
        if os.environ.get("RETARGET_REQUIRE_TRACKER"):
            pytest.fail(message + "; RETARGET_REQUIRE_TRACKER is set, so this is an error")
        pytest.skip(message)
    return python


def retarget(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*RETARGET, *args], capture_output=True, text=True, timeout=timeout, check=False
    )


@pytest.fixture(scope="module")
def tracked(tracker_python: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The whole video tracked once: ``retarget track --video ... --output k.npz``."""
    out = tmp_path_factory.mktemp("track") / "k.npz"
    start = time.perf_counter()
    done = retarget("track", "--video", str(VIDEO), "--output", str(out))
    seconds = time.perf_counter() - start
    assert done.returncode == 0, done.stderr
    print(f"\n{done.stdout.strip()} ({seconds:.1f} s with start-up)")
    assert "W0000" not in done.stderr  # MediaPipe's log lines are filtered
    return out


def test_the_video_has_a_hand_in_at_least_90_percent_of_its_frames(tracked: Path) -> None:
    data = np.load(tracked)
    keypoints, confidence = data["keypoints"], data["confidence"]
    assert keypoints.shape == (FRAMES, 21, 3) and confidence.shape == (FRAMES,)
    found = np.isfinite(keypoints).all(axis=(1, 2))
    assert found.mean() >= 0.9, f"a hand in {found.sum()} of {FRAMES} frames"
    assert np.array_equal(found, confidence > 0)
    assert np.isnan(keypoints[~found]).all()
    sides = data["handedness"][found]
    assert (sides == "right").mean() >= 0.9, "the video shows a right hand"
    assert (confidence[found] >= 0.5).all() and (confidence[found] <= 1).all()
    np.testing.assert_allclose(data["time"], np.arange(FRAMES) / 30.0, atol=1e-6)
    # world landmarks: metres, a hand's size (wrist to middle-finger MCP 6-12 cm)
    palm = np.linalg.norm(keypoints[found, 9] - keypoints[found, 0], axis=1)
    assert 0.06 < np.median(palm) < 0.12


def test_the_keypoints_drive_retarget_map_with_the_subspace_method(
    tracked: Path, tmp_path: Path
) -> None:
    out = tmp_path / "sdh8.csv"
    done = retarget(
        "map",
        "--from",
        "human",
        "--to",
        "sdh8",
        "--method",
        "subspace",
        "--input-kind",
        "keypoints",
        "--input",
        str(tracked),
        "--output",
        str(out),
    )
    assert done.returncode == 0, done.stderr
    assert f"mapped {FRAMES} frames human -> sdh8 (subspace)" in done.stdout
    with out.open() as handle:
        rows = list(csv.reader(handle))
    header, values = rows[0], np.array(rows[1:], dtype=float)
    assert header[0] == "time" and values.shape == (FRAMES, 9)
    assert np.isfinite(values).all()
    # the hand opens and closes: the slave's joints move
    assert (values[:, 1:].max(axis=0) - values[:, 1:].min(axis=0)).max() > 0.3


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_the_tracker_drives_retarget_teleop(tracker_python: str, tmp_path: Path) -> None:
    port = _free_port()
    record = tmp_path / "run.csv"
    teleop = subprocess.Popen(
        [
            *RETARGET,
            "teleop",
            "--from",
            "human",
            "--to",
            "sdh8",
            "--source",
            f"zmq://127.0.0.1:{port}",
            "--duration",
            "60",
            "--record",
            str(record),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        done = retarget(
            "track",
            "--video",
            str(VIDEO),
            "--publish",
            f"tcp://127.0.0.1:{port}",
            "--frames",
            "240",
            "--paced",
            timeout=120,
        )
        assert done.returncode == 0, done.stderr
        assert "tracked 240 frames" in done.stdout
    finally:
        teleop.send_signal(signal.SIGTERM)
        _out, err = teleop.communicate(timeout=60)
    assert teleop.returncode == 0, err
    stats = json.loads(Path(f"{record}.stats.json").read_text())
    print(
        f"\nteleop from the tracker: {json.dumps({k: stats[k] for k in ('frames', 'rejected_total', 'latency_p50_ms', 'states')})}"
    )
    assert stats["setup"]["source"] == "zmq"
    assert stats["frames"] >= 120, stats  # most of the 240 frames (8 s) arrive
    assert stats["source"]["malformed"] == 0
    assert stats["rejected"]["low_confidence"] <= 0.1 * stats["frames"]
    assert stats["rejected"]["wrong_side"] == 0 and stats["rejected"]["keypoint_fit"] == 0
    assert stats["states"].get("live", 0) > 0
    with record.open() as handle:
        rows = list(csv.reader(handle))
    values = np.array(rows[1:], dtype=float)
    assert len(values) > 100 and np.isfinite(values).all()
    moved = values[:, 1:].max(axis=0) - values[:, 1:].min(axis=0)
    assert moved.max() > 0.2  # the commands follow the hand


def test_the_tasks_api_agrees_with_the_legacy_graph(
    tracker_python: str, tracked: Path, tmp_path: Path
) -> None:
    """A ``hand_landmarker.task`` bundle made of the wheel's own two models (no download):
    the Tasks API finds the same right hand, landmarks within a few millimetres."""
    where = subprocess.run(
        [
            tracker_python,
            "-I",
            "-c",
            "import mediapipe, os; print(os.path.dirname(mediapipe.__file__))",
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    modules = Path(where) / "modules"
    task = tmp_path / "hand_landmarker.task"
    with zipfile.ZipFile(task, "w") as bundle:
        bundle.write(
            modules / "palm_detection" / "palm_detection_full.tflite", "hand_detector.tflite"
        )
        bundle.write(
            modules / "hand_landmark" / "hand_landmark_full.tflite",
            "hand_landmarks_detector.tflite",
        )
    out = tmp_path / "tasks.npz"
    done = retarget(
        "track",
        "--video",
        str(VIDEO),
        "--output",
        str(out),
        "--frames",
        "60",
        "--hand-landmarker",
        str(task),
    )
    assert done.returncode == 0, done.stderr
    assert "HandLandmarker" in done.stdout
    tasks, legacy = np.load(out), np.load(tracked)
    found = np.isfinite(tasks["keypoints"]).all(axis=(1, 2))
    assert found.mean() >= 0.9 and (tasks["handedness"][found] == "right").all()
    both = found & np.isfinite(legacy["keypoints"][:60]).all(axis=(1, 2))
    # the same points up to MediaPipe's origin (near the hand's centre): compare wrist-relative
    a = tasks["keypoints"][both] - tasks["keypoints"][both, :1]
    b = legacy["keypoints"][:60][both] - legacy["keypoints"][:60][both, :1]
    assert np.median(np.linalg.norm(a - b, axis=2)) < 0.01
