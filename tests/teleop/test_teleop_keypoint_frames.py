"""Keypoint frames of a hand tracker (issue 12, part 3), without MediaPipe: the keypoint message
(decoded, checked, every malformed one with its reason), the zmq source passing keypoint frames
on, and the loop fitting the master to them while frames without a hand, of low confidence or
of the other hand are rejected and counted like any bad frame."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator

import numpy as np
import pytest
import zmq
from hypothesis import given
from hypothesis import strategies as st

import retarget
from retarget.cli.main import build_parser, main
from retarget.cli.teleop import session_options
from retarget.errors import MessageError, TeleopError
from retarget.mappings.keypoint_fit import model_keypoints
from retarget.mappings.keypoint_layouts import from_mediapipe
from retarget.teleop.devices.messages import (
    MALFORMED_REASONS,
    decode_message,
    encode_keypoint_message,
    encode_message,
)
from retarget.teleop.loop import TeleopLoop
from retarget.teleop.safety import InputGuard, SafetyConfig
from retarget.teleop.sinks import CallbackSink, Command
from retarget.teleop.sources import Frame, Source
from retarget.teleop.sources.network import ZmqSource

SENTINEL = 9.0e9


@pytest.fixture(scope="module")
def human() -> retarget.model.hand.Hand:
    return retarget.load_hand("human")


@pytest.fixture(scope="module")
def poses(human) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Seeded joint values of the human model, well inside the limits (wrists at 0)."""
    rng = np.random.default_rng(12)
    lo, hi = np.asarray(human.lower), np.asarray(human.upper)
    q = lo + (hi - lo) * rng.uniform(0.25, 0.75, size=(6, human.n))
    q[:, [human.joint_names.index(j) for j in ("wrist_pitch", "wrist_yaw")]] = 0.0
    return q


def _message(**fields: object) -> bytes:
    return json.dumps({"stamp": 1.5, **fields}).encode()


def _points(value: float = 0.01, k: int = 21) -> list[list[float]]:
    return [[value * i, -value * i, 0.5 * value] for i in range(k)]


# ---------------------------------------------------------------------- the message
def test_a_keypoint_message_decodes_with_its_side_confidence_and_stamp() -> None:
    message = decode_message(
        _message(keypoints=_points(), handedness="right", confidence=0.9, frame=3)
    )
    assert message.kind == "keypoints" and message.names == () and message.values.shape == (0,)
    assert message.keypoints is not None and message.keypoints.shape == (21, 3)
    np.testing.assert_allclose(message.keypoints, _points())
    assert message.handedness == "right" and message.confidence == 0.9
    assert message.stamp == 1.5 and message.layout == "mediapipe" and message.wrist is None
    # optional fields: no side, no confidence; another layout (OpenXR's 26 joints)
    bare = decode_message(_message(keypoints=_points(k=26), layout="openxr"))
    assert bare.handedness == "" and bare.confidence is None and bare.layout == "openxr"
    assert bare.keypoints is not None and bare.keypoints.shape == (26, 3)


def test_a_frame_without_a_hand_is_null_keypoints_with_confidence_zero() -> None:
    message = decode_message(_message(keypoints=None))
    assert message.kind == "keypoints" and message.keypoints is None
    assert message.confidence == 0.0
    again = decode_message(encode_keypoint_message(None, 2.0, confidence=0.8))
    assert again.keypoints is None and again.confidence == 0.0  # null means no hand


def test_encode_keypoint_message_round_trips() -> None:
    points = np.array(_points(0.003))
    wrist = np.eye(4)
    wrist[:3, 3] = [0.1, 0.2, 0.3]
    data = encode_keypoint_message(points, 7.25, "left", 0.75, wrist=wrist)
    message = decode_message(data)
    assert message.keypoints is not None
    np.testing.assert_allclose(message.keypoints, points)
    assert (message.handedness, message.confidence, message.stamp) == ("left", 0.75, 7.25)
    assert message.wrist is not None
    np.testing.assert_allclose(message.wrist, wrist, atol=1e-12)


@pytest.mark.parametrize(
    ("fields", "reason"),
    [
        ({"keypoints": _points(k=20)}, "bad_keypoints"),  # one point short
        ({"keypoints": _points(k=21), "layout": "openxr"}, "bad_keypoints"),  # openxr has 26
        ({"keypoints": [[0.0, 0.0]] * 21}, "bad_keypoints"),  # two coordinates
        ({"keypoints": [0.0] * 21}, "bad_keypoints"),  # not points
        ({"keypoints": "hand"}, "bad_keypoints"),
        ({"keypoints": _points(), "layout": "kinect"}, "bad_keypoints"),
        ({"keypoints": _points(), "handedness": "up"}, "bad_keypoints"),
        ({"keypoints": _points(), "handedness": 1}, "bad_keypoints"),
        ({"keypoints": _points(), "confidence": 1.5}, "bad_keypoints"),
        ({"keypoints": _points(), "confidence": -0.1}, "bad_keypoints"),
        ({"keypoints": _points(), "confidence": True}, "bad_keypoints"),
        ({"keypoints": _points(), "confidence": "high"}, "bad_keypoints"),
        ({"keypoints": [*_points(k=20), [1e13, 0.0, 0.0]]}, "bad_number"),
        ({"keypoints": _points(), "wrist": {"position": [0, 0]}}, "bad_wrist"),
    ],
)
def test_malformed_keypoint_messages_name_their_reason(fields: dict, reason: str) -> None:
    assert reason in MALFORMED_REASONS
    with pytest.raises(MessageError) as info:
        decode_message(_message(**fields))
    assert info.value.reason == reason


def test_a_nan_keypoint_is_a_bad_number() -> None:
    text = json.dumps({"stamp": 1.0, "keypoints": _points()}).replace("0.005", "NaN", 1)
    assert "NaN" in text
    with pytest.raises(MessageError) as info:
        decode_message(text.encode())
    assert info.value.reason == "bad_number"


_JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.integers(-(10**15), 10**15)
    | st.sampled_from(["right", "left", "", "mediapipe", "openxr", "mano", "x"]),
    lambda inner: (
        st.lists(inner, max_size=30) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=40,
)
_POINT = st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=2, max_size=4) | (
    st.none() | st.floats() | st.text(max_size=3)
)


@given(
    keypoints=st.none() | st.lists(_POINT, min_size=19, max_size=27) | _JSON,
    extra=st.dictionaries(
        st.sampled_from(["layout", "handedness", "confidence", "wrist", "names", "frame"]),
        _JSON | st.floats(0, 1),
        max_size=4,
    ),
)
def test_any_keypoint_message_decodes_or_is_counted_malformed(
    keypoints: object, extra: dict
) -> None:
    data = json.dumps({"stamp": 1.0, "keypoints": keypoints, **extra}).encode()
    try:
        message = decode_message(data)
    except MessageError as exc:
        assert exc.reason in MALFORMED_REASONS
        return
    assert message.kind == "keypoints"
    assert message.handedness in ("right", "left", "")
    assert message.confidence is None or 0 <= message.confidence <= 1
    if message.keypoints is None:
        assert message.confidence == 0.0
    else:
        assert message.keypoints.shape[1] == 3 and np.isfinite(message.keypoints).all()


# ---------------------------------------------------------------------- the zmq source
@pytest.fixture
def publisher() -> Iterator[tuple[zmq.Socket, str]]:
    socket = zmq.Context.instance().socket(zmq.PUB)
    socket.setsockopt(zmq.LINGER, 0)
    port = socket.bind_to_random_port("tcp://127.0.0.1")
    yield socket, f"tcp://127.0.0.1:{port}"
    socket.close()


def _frames_until(source: ZmqSource, socket: zmq.Socket, probe: bytes) -> list[Frame]:
    """Send ``probe`` until the subscription is up, then poll until the sentinel arrives."""
    frames: list[Frame] = []
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and not frames:
        socket.send(probe)
        frame = source.poll(time.time())
        if frame is not None:
            frames.append(frame)
        time.sleep(0.01)
    assert frames, "the subscription never arrived"
    return frames


def test_the_zmq_source_passes_keypoint_frames_on(human, publisher) -> None:  # type: ignore[no-untyped-def]
    socket, address = publisher
    source = ZmqSource(address, human.joint_names)
    source.open(time.time())
    try:
        _frames_until(source, socket, encode_keypoint_message(np.zeros((21, 3)), 1.0, "right"))
        for data in (
            encode_keypoint_message(None, 2.0),
            _message(keypoints=_points(k=5)),  # malformed: counted, dropped
            encode_message(human.joint_names, human.origin, 3.0),  # joint frames still work
            encode_keypoint_message(np.array(_points()), SENTINEL, "left", 0.8),
        ):
            socket.send(data)
        frames: list[Frame] = []
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and not (frames and frames[-1].stamp == SENTINEL):
            frame = source.poll(time.time())
            if frame is not None:
                frames.append(frame)
            time.sleep(0.002)
    finally:
        source.close()
    last = frames[-1]
    assert last.stamp == SENTINEL and last.kind == "keypoints" and last.q.shape == (0,)
    assert last.keypoints is not None and last.keypoints.shape == (21, 3)
    assert (last.handedness, last.confidence, last.layout) == ("left", 0.8, "mediapipe")
    assert source.counters()["malformed_bad_keypoints"] == 1


# ---------------------------------------------------------------------- the guard
def test_the_guard_rejects_no_hand_low_confidence_and_the_other_hand(human) -> None:  # type: ignore[no-untyped-def]
    guard = InputGuard(human, min_confidence=0.7)
    assert guard.check_tracked(True, 0.9, "right")
    assert guard.check_tracked(True, None, "")  # a tracker without confidence or side
    assert not guard.check_tracked(False, 0.0, "")
    assert not guard.check_tracked(True, 0.69, "right")
    assert "0.69 < minimum 0.7" in guard.last_reason
    assert not guard.check_tracked(True, math.nan, "right")
    assert not guard.check_tracked(True, 0.95, "left")
    assert "left hand" in guard.last_reason and "'human' is right" in guard.last_reason
    rejected = {k: v for k, v in guard.rejected.items() if v}
    assert rejected == {"low_confidence": 3, "wrong_side": 1}
    left = InputGuard(retarget.load_hand("human_left"))
    assert left.check_tracked(True, 0.9, "left") and not left.check_tracked(True, 0.9, "right")


@pytest.mark.parametrize("value", [-0.1, 1.1, math.nan])
def test_min_confidence_is_checked(value: float) -> None:
    with pytest.raises(TeleopError, match="min_confidence"):
        SafetyConfig(min_confidence=value)


# ---------------------------------------------------------------------- the loop
class KeypointSource(Source):
    """Keypoint frames from a list, one per poll (a stand-in for the tracker)."""

    name = "tracker"

    def __init__(self, frames: list[Frame]) -> None:
        super().__init__()
        self.items = list(frames)

    def poll(self, now: float) -> Frame | None:
        if not self.items:
            self.finished = True
            return None
        self.frames += 1
        item = self.items.pop(0)
        return Frame(
            item.q,
            now,
            kind=item.kind,
            keypoints=item.keypoints,
            layout=item.layout,
            handedness=item.handedness,
            confidence=item.confidence,
        )


def _frame(points: np.ndarray | None, side: str = "right", confidence: float = 0.95) -> Frame:
    return Frame(
        np.zeros(0),
        0.0,
        kind="keypoints",
        keypoints=points,
        handedness=side if points is not None else "",
        confidence=confidence if points is not None else 0.0,
    )


def _run(
    mapping: retarget.mappings.base.Mapping, frames: list[Frame]
) -> tuple[TeleopLoop, list[Command]]:
    commands: list[Command] = []
    loop = TeleopLoop(mapping, KeypointSource(frames), [CallbackSink(commands.append)], rate=500)
    loop.run(max_steps=len(frames) + 2, handle_signals=False)
    return loop, commands


def test_the_loop_fits_keypoint_frames_and_counts_the_bad_ones(human, poses) -> None:  # type: ignore[no-untyped-def]
    keypoints = model_keypoints(human, poses) * 1.1  # an operator 10 % larger than the model
    frames = [
        _frame(keypoints[0]),
        _frame(None),  # no hand
        _frame(keypoints[1], confidence=0.3),  # low confidence
        _frame(keypoints[2], side="left"),  # the other hand
        *[_frame(k) for k in keypoints[3:]],
    ]
    loop, commands = _run(retarget.mapping("human", "sdh8"), frames)
    rejected = {k: v for k, v in loop.stats.rejected.items() if v}
    assert rejected == {"low_confidence": 2, "wrong_side": 1}
    assert loop.stats.frames == len(frames)
    masters = [c.q_master for c in commands if c.q_master is not None]
    assert masters, "no keypoint frame reached the mapping"
    # the last command's master is the fit of the last frame: the pose it came from
    np.testing.assert_allclose(commands[-1].q_master, poses[-1], atol=0.02)
    assert all(np.isfinite(c.q).all() for c in commands)
    assert commands[-1].state == "live"


def test_openxr_keypoint_frames_are_converted_before_the_fit(human, poses) -> None:  # type: ignore[no-untyped-def]
    xr = from_mediapipe(model_keypoints(human, poses[0]), "openxr")
    frame = Frame(np.zeros(0), 0.0, kind="keypoints", keypoints=xr, layout="openxr")
    _, commands = _run(retarget.mapping("human", "allegro"), [frame])
    assert commands[-1].q_master is not None
    np.testing.assert_allclose(commands[-1].q_master, poses[0], atol=0.02)


def test_keypoints_for_a_master_that_is_not_the_human_model_are_rejected(human, poses) -> None:  # type: ignore[no-untyped-def]
    frames = [_frame(k) for k in model_keypoints(human, poses[:3])]
    loop, commands = _run(retarget.mapping("sdh8", "allegro"), frames)
    assert loop.stats.rejected["keypoint_fit"] == 3
    assert len(loop.stats.warnings) == 1 and "human" in loop.stats.warnings[0]
    assert all(c.q_master is None for c in commands)


def test_teleop_takes_min_confidence(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["teleop", "--to", "sdh8", "--source", "zmq://127.0.0.1:5557", "--min-confidence"]
    args = build_parser("teleop").parse_args([*argv, "0.9"])
    assert session_options(args).safety.min_confidence == 0.9
    assert (
        session_options(build_parser("teleop").parse_args(argv[:-1])).safety.min_confidence == 0.6
    )
    assert main([*argv, "1.5", "--duration", "0.1"]) == 2
    assert "min_confidence=1.5 is invalid" in capsys.readouterr().err
