"""An oversized message never silences a ZmqSource (issue 13): one message over 1 MiB used to
stop every later frame (ZeroMQ's size cap dropped the connection for good). Now a message over
the counted limit is dropped and counted, one over ZeroMQ's hard cap costs a reconnect, and
valid messages keep arriving; a flood never makes one poll take long. Real PUB/SUB sockets on
127.0.0.1, seeded, a few seconds in all."""

from __future__ import annotations

import random
import time
from collections.abc import Iterator

import numpy as np
import pytest
import zmq

from retarget.teleop.devices.messages import encode_message
from retarget.teleop.sources.base import Frame
from retarget.teleop.sources.network import ZmqSource

NAMES = ("a", "b", "c")


@pytest.fixture
def publisher() -> Iterator[tuple[zmq.Socket, str]]:
    socket = zmq.Context.instance().socket(zmq.PUB)
    socket.setsockopt(zmq.LINGER, 0)
    port = socket.bind_to_random_port("tcp://127.0.0.1")
    yield socket, f"tcp://127.0.0.1:{port}"
    socket.close()


def good(stamp: float) -> bytes:
    return encode_message(NAMES, [0.1, 0.2, 0.3], stamp)


def frames_while_sending(
    source: ZmqSource, socket: zmq.Socket, count: int, first_stamp: float
) -> list[Frame]:
    """Send ``count`` good messages, one every 2 ms or so, polling as it goes, then poll
    until the last one has arrived (at most 10 s); the frames received. Counted, not timed,
    so that a loaded machine only makes it slower."""
    frames: list[Frame] = []
    last = first_stamp + count - 1
    for k in range(count):
        socket.send(good(first_stamp + k))
        frame = source.poll(time.time())
        if frame is not None:
            frames.append(frame)
        time.sleep(0.002)
    deadline = time.monotonic() + 10
    while (not frames or frames[-1].stamp != last) and time.monotonic() < deadline:
        frame = source.poll(time.time())
        if frame is not None:
            frames.append(frame)
        time.sleep(0.002)
    return frames


def subscribe(source: ZmqSource, socket: zmq.Socket) -> None:
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        socket.send(good(0.0))
        if source.poll(time.time()) is not None:
            return
        time.sleep(0.01)
    raise AssertionError("the subscription never arrived")


@pytest.mark.parametrize("size", [70_000, 2 << 20], ids=["over_the_limit", "over_the_hard_cap"])
def test_an_oversized_message_is_dropped_and_frames_keep_coming(publisher, size: int) -> None:
    socket, address = publisher
    source = ZmqSource(address, NAMES)
    source.open(time.time())
    try:
        subscribe(source, socket)
        before = source.counters()
        socket.send(b"{" + b" " * (size - 2) + b"}")
        frames = frames_while_sending(source, socket, 200, first_stamp=1.0)
    finally:
        source.close()
    counters = source.counters()
    assert len(frames) > 20, counters  # the source kept receiving
    assert frames[-1].stamp == 200.0, counters  # up to the last message sent
    if size <= source.hard_cap_bytes:
        assert counters["malformed_oversized"] - before["malformed_oversized"] == 1
        assert counters["reconnects"] == 0
    else:  # ZeroMQ refused it and dropped the connection; the source connected again
        assert counters["reconnects"] >= 1
    np.testing.assert_allclose(frames[-1].q, [0.1, 0.2, 0.3])


def test_a_source_that_binds_survives_a_message_over_the_hard_cap() -> None:
    source = ZmqSource("tcp://127.0.0.1:*", NAMES, bind=True)
    source.open(time.time())
    socket = zmq.Context.instance().socket(zmq.PUB)
    socket.setsockopt(zmq.LINGER, 0)
    try:
        socket.connect(source.endpoint)
        subscribe(source, socket)
        socket.send(b"x" * (2 << 20))
        frames = frames_while_sending(source, socket, 300, first_stamp=1.0)
    finally:
        socket.close()
        source.close()
    assert frames and frames[-1].stamp == 300.0, source.counters()  # the publisher reconnected


def test_one_poll_is_bounded_under_a_flood(publisher) -> None:
    """Hundreds of poison messages waiting, a good one last: one poll parses for about its
    budget, then skips to the newest messages, so the good one is delivered at once; the
    messages skipped unparsed are counted, and the poll stays short."""
    socket, address = publisher
    rng = random.Random(13)
    source = ZmqSource(address, NAMES, poll_budget=0.002)
    source.open(time.time())
    try:
        subscribe(source, socket)
        deep = b"[" * 60_000  # about half a millisecond each to refuse
        for _ in range(400):
            socket.send(deep if rng.random() < 0.5 else b'{"stamp": 1e999}')
        socket.send(good(42.0))
        time.sleep(1.0)  # (nearly) everything has arrived: a backlog is waiting
        polls: list[float] = []
        frame = None
        deadline = time.monotonic() + 10
        while frame is None and time.monotonic() < deadline:
            start = time.perf_counter()
            frame = source.poll(time.time())
            polls.append(time.perf_counter() - start)
            time.sleep(0.005)
    finally:
        source.close()
    assert frame is not None and frame.stamp == 42.0
    assert len(polls) <= 3, polls  # at once, or nearly (a loaded machine may deliver late)
    assert max(polls) < 2 * 0.002 + 0.01  # two budgets, one message over, the rest, slack
    counters = source.counters()
    parsed = counters["malformed_too_deep"] + counters["malformed_bad_number"]
    assert counters["backlog_skipped"] > 200 and parsed + counters["backlog_skipped"] == 400


def test_a_steady_stream_is_parsed_in_full(publisher) -> None:
    """No backlog, no skipping: every message of a batch that fits the budget is counted."""
    socket, address = publisher
    source = ZmqSource(address, NAMES, poll_budget=0.05)
    source.open(time.time())
    try:
        subscribe(source, socket)
        for k in range(50):
            socket.send(b"[" * 100 if k % 2 else good(float(k)))
        socket.send(good(99.0))
        time.sleep(0.2)
        frame = source.poll(time.time())
    finally:
        source.close()
    assert frame is not None and frame.stamp == 99.0
    counters = source.counters()
    assert counters["malformed_too_deep"] == 25 and counters["backlog_skipped"] == 0
