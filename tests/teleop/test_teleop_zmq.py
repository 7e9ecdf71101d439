"""The network message format and two processes over ZeroMQ on 127.0.0.1: a glove publisher
in a subprocess (good, malformed, oversized and NaN messages) -> the loop -> a command
publisher -> a subscriber."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import retarget
from retarget.errors import MessageError
from retarget.teleop.devices.messages import decode_message, encode_message
from retarget.teleop.loop import TeleopLoop
from retarget.teleop.sinks import ZmqPublisher
from retarget.teleop.sources import ZmqSource, open_pose_source, open_source


def test_message_round_trip_with_wrist() -> None:
    wrist = np.eye(4)
    wrist[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    wrist[:3, 3] = [0.1, 0.2, 0.3]
    data = encode_message(["a", "b"], [1.0, 2.0], 12.5, wrist=wrist)
    message = decode_message(data)
    assert message.names == ("a", "b") and message.stamp == 12.5
    np.testing.assert_allclose(message.values, [1, 2])
    assert message.wrist is not None
    np.testing.assert_allclose(message.wrist, wrist, atol=1e-12)
    pose = decode_message(encode_message(None, None, 1.0, wrist=wrist), need_values=False)
    assert pose.names == () and pose.wrist is not None


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"x" * 70000, "oversized"),
        (b"\xff\xfe", "not_json"),
        (b"[1, 2]", "not_json"),
        (b'{"names": ["a"], "values": [1]}', "bad_fields"),
        (b'{"names": ["a"], "values": [1], "stamp": true}', "bad_fields"),
        (b'{"names": "a", "values": [1], "stamp": 1}', "bad_names"),
        (b'{"names": ["a", "b"], "values": [1], "stamp": 1}', "bad_values"),
        (b'{"names": ["a"], "values": ["1"], "stamp": 1}', "bad_values"),
        (b'{"names": ["a"], "values": [1], "stamp": 1, "wrist": [1]}', "bad_wrist"),
        (
            b'{"names": [], "values": [], "stamp": 1, '
            b'"wrist": {"position": [0, 0, 0], "quaternion": [0, 0, 0, 0]}}',
            "bad_wrist",
        ),
    ],
)
def test_malformed_messages_are_named(data: bytes, reason: str) -> None:
    with pytest.raises(MessageError, match=f"^{reason}: ") as info:
        decode_message(data)
    assert info.value.reason == reason


PUBLISHER = textwrap.dedent(
    """
    import json, sys, time
    import zmq
    names = json.loads(sys.argv[1])
    values = json.loads(sys.argv[2])
    socket = zmq.Context.instance().socket(zmq.PUB)
    socket.setsockopt(zmq.LINGER, 0)
    socket.bind("tcp://127.0.0.1:*")
    print(socket.getsockopt(zmq.LAST_ENDPOINT).decode(), flush=True)
    order = list(reversed(range(len(names))))  # any order of names is fine
    for i in range(5000):  # at most ~10 s; the test stops us sooner
        good = {"names": [names[k] for k in order], "values": [values[k] for k in order],
                "stamp": time.time()}
        socket.send(json.dumps(good).encode())
        if i % 10 == 5:
            socket.send(b"not json")
            socket.send(b"{" + b" " * 70000 + b"}")
            socket.send(json.dumps(dict(good, names=names[:-1] + ["elbow"])).encode())
            socket.send(json.dumps(dict(good, values=values[:-1])).encode())
            nan = dict(good, values=[float("nan")] * len(values))
            socket.send(json.dumps(nan).encode())  # JSON's "NaN": the parser drops it
        time.sleep(0.002)
    """
)


def test_two_processes_over_zmq() -> None:
    m = retarget.mapping("human", "sdh8")
    human = m.master
    values = np.clip(np.array(human.origin) + 0.3, human.lower, human.upper)
    publisher = subprocess.Popen(
        [
            sys.executable,
            "-c",
            PUBLISHER,
            json.dumps(list(human.joint_names)),
            json.dumps(values.tolist()),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert publisher.stdout is not None
        endpoint = publisher.stdout.readline().strip()
        assert endpoint.startswith("tcp://127.0.0.1:"), publisher.communicate()
        host, port = endpoint.removeprefix("tcp://").rsplit(":", 1)
        source = open_source(f"zmq://{host}:{port}", human)
        assert isinstance(source, ZmqSource)
        commands = ZmqPublisher("tcp://127.0.0.1:*", m.slave.joint_names)
        import zmq

        subscriber = zmq.Context.instance().socket(zmq.SUB)
        subscriber.setsockopt(zmq.SUBSCRIBE, b"")
        subscriber.setsockopt(zmq.LINGER, 0)
        subscriber.connect(commands.endpoint)
        loop = TeleopLoop(m, source, [commands], rate=200.0)
        stats = loop.run(duration=1.5, handle_signals=False)
    finally:
        publisher.kill()
        publisher.communicate()
    counters = stats.source
    assert stats.frames > 20
    assert counters["malformed_not_json"] > 0
    assert counters["malformed_oversized"] > 0
    assert counters["malformed_bad_names"] > 0
    assert counters["malformed_bad_values"] > 0
    assert counters["malformed_bad_number"] > 0  # NaN never reaches numpy or the guard
    assert stats.rejected["non_finite"] == 0
    assert counters["malformed"] == sum(
        v for k, v in counters.items() if k.startswith("malformed_")
    )
    p99 = stats.latency.percentile_ms(99)
    print(f"zmq: {stats.frames} frames, latency p99 {p99:.3f} ms, malformed {counters}")
    assert math.isfinite(p99)
    received = []
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:  # everything queued (the loop has finished)
        try:
            received.append(decode_message(subscriber.recv(zmq.NOBLOCK)))
        except zmq.Again:
            if len(received) >= 20:
                break
            time.sleep(0.01)
    subscriber.close()
    assert len(received) >= 20
    last = received[-1]
    assert last.names == m.slave.joint_names
    assert last.state in ("live", "hold", "safe")
    assert np.all(last.values >= m.slave.lower) and np.all(last.values <= m.slave.upper)
    # the commands converge on the mapped glove pose
    np.testing.assert_allclose(last.values, m(values), atol=1e-9)


def test_zmq_errors() -> None:
    human = retarget.load_hand("human")
    with pytest.raises(retarget.RetargetError, match="expected zmq://HOST:PORT"):
        open_source("zmq://localhost", human)
    with pytest.raises(retarget.RetargetError, match="unknown pose source 'imu'"):
        open_pose_source("imu")
    first = ZmqPublisher("tcp://127.0.0.1:*", ["a"])
    try:
        with pytest.raises(retarget.RetargetError, match="cannot publish on tcp://"):
            ZmqPublisher(first.endpoint, ["a"])
    finally:
        first.close()


def test_wrist_in_glove_messages_drives_the_arm() -> None:
    """Glove frames that carry the wrist pose move the arm without a separate pose source."""
    import threading

    import zmq

    from retarget.arm.follower import ArmFollower
    from retarget.teleop.sources import SyntheticPoseSource

    m = retarget.mapping("human", "sdh8")
    human = m.master
    publisher = zmq.Context.instance().socket(zmq.PUB)
    publisher.setsockopt(zmq.LINGER, 0)
    publisher.bind("tcp://127.0.0.1:*")
    endpoint = publisher.getsockopt(zmq.LAST_ENDPOINT).decode()
    done = threading.Event()
    wrist = SyntheticPoseSource(radius=0.05, period=0.5)

    def publish() -> None:
        start = time.time()
        while not done.is_set() and time.time() - start < 10:
            now = time.time()
            publisher.send(
                encode_message(human.joint_names, human.origin, now, wrist=wrist.at(now - start))
            )
            time.sleep(0.002)

    thread = threading.Thread(target=publish, daemon=True)
    thread.start()
    try:
        follower = ArmFollower("ur5", m.slave, dt=0.01)
        start = follower.q_arm
        source = ZmqSource(endpoint, human.joint_names)
        loop = TeleopLoop(m, source, rate=100.0, arm=follower)
        stats = loop.run(duration=0.6, handle_signals=False)
    finally:
        done.set()
        thread.join(timeout=5)
        publisher.close()
    assert stats.frames > 10 and stats.arm_steps > 10
    assert np.abs(follower.q_arm - start).max() > 1e-4
