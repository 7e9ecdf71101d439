"""retarget.teleop.sources.network: a ZmqSource on a real local TCP socket: frames in the master's
joint order, the newest one kept, every malformed message counted by reason, wrist-only
messages for a pose source, and the socket released on close."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator

import numpy as np
import pytest
import zmq

import retarget
from retarget.errors import SourceError
from retarget.teleop.devices.messages import encode_message
from retarget.teleop.sources.base import Frame
from retarget.teleop.sources.network import ZmqSource

SENTINEL = 9.0e9  # the stamp of the last message of a batch
FENCE = 8.0e9  # the stamp of a message after the probes (once it is in, so are they)


@pytest.fixture
def publisher() -> Iterator[tuple[zmq.Socket, str]]:
    socket = zmq.Context.instance().socket(zmq.PUB)
    socket.setsockopt(zmq.LINGER, 0)
    port = socket.bind_to_random_port("tcp://127.0.0.1")
    yield socket, f"tcp://127.0.0.1:{port}"
    socket.close()


def subscribed(source: ZmqSource, socket: zmq.Socket, probe: bytes) -> None:
    """Send ``probe`` until the source has one (ZeroMQ subscriptions take a moment)."""
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        socket.send(probe)
        if source.poll(time.time()) is not None:
            return
        time.sleep(0.01)
    raise AssertionError("the subscription never arrived")


def until_sentinel(source: ZmqSource, stamp: float = SENTINEL) -> list[Frame]:
    """Poll until the frame stamped ``stamp`` arrives; every frame polled on the way."""
    frames: list[Frame] = []
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        frame = source.poll(time.time())
        if frame is not None:
            frames.append(frame)
            if frame.stamp == stamp:
                return frames
        time.sleep(0.002)
    raise AssertionError(f"no sentinel; got {len(frames)} frames, {source.counters()}")


def test_frames_arrive_in_the_master_order_and_bad_messages_are_counted(publisher) -> None:
    socket, address = publisher
    human = retarget.load_hand("human")
    names = list(reversed(human.joint_names))  # a sender with its own joint order
    q = np.clip(np.asarray(human.origin) + 0.05, human.lower, human.upper)
    sent_values = q[::-1]
    source = ZmqSource(address, human.joint_names, max_bytes=4096)
    source.open(time.time())
    try:
        subscribed(source, socket, encode_message(names, sent_values, 1.0))
        socket.send(encode_message(names, sent_values, FENCE))
        until_sentinel(source, FENCE)  # every probe still in flight is counted now
        before = source.counters()
        batch = [
            encode_message(names, sent_values, 2.0),
            b"{not json",
            b"x" * 5000,  # over max_bytes
            json.dumps({"stamp": 3.0, "names": names[:-1], "values": [0.0] * 22}).encode(),
            json.dumps({"names": names, "values": [0.0] * 23}).encode(),  # no stamp
            json.dumps({"stamp": 4.0, "names": names, "values": ["a"] * 23}).encode(),
            encode_message(names, sent_values, 5.0),
            encode_message(names, sent_values, SENTINEL),
        ]
        for data in batch:
            socket.send(data)
        frames = until_sentinel(source)
    finally:
        source.close()
    assert source._socket is None  # released
    counters = source.counters()
    reasons = ("not_json", "oversized", "bad_names", "bad_fields", "bad_values")
    skipped = counters.get("backlog_skipped", 0) - before.get("backlog_skipped", 0)
    if skipped == 0:  # every message parsed: each bad one counted by its reason
        assert all(counters[f"malformed_{r}"] == 1 for r in reasons), counters
        assert counters["malformed"] == 5
    else:  # a loaded machine: a backlog beyond the poll's budget is skipped unparsed
        assert all(counters[f"malformed_{r}"] <= 1 for r in reasons), counters
        assert counters["malformed"] + skipped >= 5
    good = 3  # stamps 2, 5 and the sentinel: each delivered, superseded or skipped
    delivered = counters["frames"] - before["frames"]
    assert delivered == len(frames)
    assert delivered + counters["dropped"] - before["dropped"] + skipped >= good
    assert [f.stamp for f in frames] == sorted(f.stamp for f in frames)
    np.testing.assert_allclose(frames[-1].q, q)  # back in the master's order
    assert frames[-1].wrist is None
    if skipped == 0:
        assert "bad_values" in source.last_error or "bad_fields" in source.last_error


def test_a_pose_only_source_takes_wrist_messages(publisher) -> None:
    socket, address = publisher
    wrist = np.eye(4)
    wrist[:3, 3] = [0.4, 0.1, 1.0]
    source = ZmqSource(address, (), pose_only=True)
    source.open(time.time())
    try:
        subscribed(source, socket, encode_message(None, None, 1.0, wrist=wrist))
        socket.send(json.dumps({"stamp": 2.0}).encode())  # neither values nor a wrist
        socket.send(encode_message(None, None, SENTINEL, wrist=wrist))
        frames = until_sentinel(source)
    finally:
        source.close()
    last = frames[-1]
    assert last.q.shape == (0,) and last.wrist is not None
    np.testing.assert_allclose(last.wrist, wrist, atol=1e-12)
    assert source.counters()["malformed_bad_fields"] == 1


def test_open_errors_name_the_address() -> None:
    with pytest.raises(SourceError, match="max_bytes must be > 0"):
        ZmqSource("tcp://127.0.0.1:5555", ("a",), max_bytes=0)
    source = ZmqSource("tcp://no-such-host-name:not-a-port", ("a",))
    with pytest.raises(SourceError, match="zmq source tcp://no-such-host-name:not-a-port"):
        source.open(time.time())
    assert source._socket is None
