"""A teleop run under a flood of poison (issue 13's done-when, short): a publisher in another
process sends valid glove frames at 500 Hz and 1,000 poison messages per second among them
(the issue's huge integers, 5000-digit numbers and deep nesting, NaN, oversized messages,
bad UTF-8, wrong fields, and one message over 1 MiB). The session that ``retarget teleop
--source zmq://...`` builds keeps >= 95 % of its rate, never leaves the live state once it
has a frame (no gap between good frames reaches the watchdog's ``stale_after``), counts the
poison by reason and raises nothing. Two seconds at 250 Hz, with SCHED_FIFO where permitted;
``benchmarks/poison.py`` is the long run at 1 kHz.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np

import retarget
from retarget.errors import TeleopError
from retarget.teleop.session import SessionOptions, build_session
from retarget.teleop.sinks import CallbackSink, Command

RATE = 250.0
SECONDS = 2.0
#: the loop runs with SCHED_FIFO where that is permitted (as ``retarget teleop --realtime``),
#: so that other work on a shared machine does not make it miss ticks: what is measured is
#: what the poison costs the loop, not what the machine's other processes cost it
REALTIME_PRIORITY = 10

PUBLISHER = textwrap.dedent(
    """
    import json, random, sys, time
    import zmq
    names, values, seconds = json.loads(sys.argv[1]), json.loads(sys.argv[2]), float(sys.argv[3])
    rng = random.Random(13)
    head = '{"stamp": %r, "names": ' % time.time() + json.dumps(names) + ', "values": '
    n = len(names)
    poison = [
        (head + "[1" + "0" * 400 + "]}").encode(),            # an int too large for a float
        (head + "[" + "1" * 5000 + "]}").encode(),            # 5000 digits
        b"[" * 1000,                                          # deep nesting
        b'{"a":' * 1000,
        (head + json.dumps([float("nan")] * n) + "}").encode(),
        (head + "[" + ",".join(["1e400"] * n) + "]}").encode(),
        (head + "[" + ",".join(["1e13"] * n) + "]}").encode(),
        (head + json.dumps(values) + ', "x": ' + "[" * 40 + "]" * 40 + "}").encode(),
        b"not json {", b"\\xff\\xfe\\xfd", b"", b"[1, 2]",
        b"{" + b" " * 70000 + b"}",                           # over the 64 KiB limit
        json.dumps({"stamp": 1.0, "names": names[:-1] + ["elbow"], "values": values}).encode(),
        json.dumps({"stamp": 1.0, "names": names, "values": values[:-1]}).encode(),
        json.dumps({"stamp": True, "names": names, "values": values}).encode(),
        json.dumps({"stamp": 1.0, "names": names, "values": ["0.1"] * n}).encode(),
        json.dumps({"stamp": 1.0, "names": list(range(n)), "values": values}).encode(),
    ]
    socket = zmq.Context.instance().socket(zmq.PUB)
    socket.setsockopt(zmq.LINGER, 0)
    socket.setsockopt(zmq.SNDHWM, 100000)
    socket.bind("tcp://127.0.0.1:*")
    print(socket.getsockopt(zmq.LAST_ENDPOINT).decode(), flush=True)
    sent = {"valid": 0, "poison": 0, "huge": 0}
    start = time.monotonic()
    next_valid = next_poison = start
    huge_at = start + 1.0
    while time.monotonic() - start < seconds:
        now = time.monotonic()
        if now >= next_valid:
            socket.send(json.dumps({"stamp": time.time(), "names": names, "values": values}).encode())
            sent["valid"] += 1
            next_valid += 0.002
        if now >= next_poison:
            socket.send(rng.choice(poison))
            sent["poison"] += 1
            next_poison += 0.001
        if now >= huge_at:
            socket.send(b"x" * (2 << 20))                     # over ZeroMQ's 1 MiB hard cap
            sent["huge"] += 1
            huge_at += 1.0
        time.sleep(0.0002)
    print(json.dumps(sent), flush=True)
    """
)


def test_a_teleop_run_keeps_its_rate_and_stays_live_under_poison() -> None:
    human = retarget.load_hand("human")
    values = np.clip(np.asarray(human.origin) + 0.2, human.lower, human.upper)
    publisher = subprocess.Popen(
        [
            sys.executable,
            "-c",
            PUBLISHER,
            json.dumps(list(human.joint_names)),
            json.dumps(values.tolist()),
            str(SECONDS + 3.0),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    commands: list[Command] = []
    try:
        assert publisher.stdout is not None
        endpoint = publisher.stdout.readline().strip()
        assert endpoint.startswith("tcp://127.0.0.1:"), publisher.communicate()
        host_port = endpoint.removeprefix("tcp://")
        stats = None
        for realtime in (REALTIME_PRIORITY, None):
            options = SessionOptions(
                slave="sdh8",
                source=f"zmq://{host_port}",
                rate=RATE,
                duration=SECONDS,
                realtime=realtime,
            )
            session = build_session(options, [CallbackSink(commands.append)])
            try:
                stats = session.run(handle_signals=False)
                break
            except TeleopError as exc:  # an unprivileged account: the normal scheduler
                assert "not permitted" in str(exc)
        assert stats is not None
        out, err = publisher.communicate(timeout=30)
        assert publisher.returncode == 0, err
    finally:
        if publisher.poll() is None:
            publisher.kill()
            publisher.communicate()
    sent = json.loads(out.strip().splitlines()[-1])
    counters = stats.source
    print(
        f"\npoison at 1000/s: {stats.achieved_rate:.1f} Hz of {RATE:g}, frames {stats.frames}, "
        f"malformed {counters['malformed']}, reconnects {counters['reconnects']}, sent {sent}, "
        f"SCHED_FIFO {options.realtime}"
    )
    assert stats.stopped_by == "duration" and stats.source_errors == {}
    assert sent["poison"] >= 0.9 * 1000 * (SECONDS + 3.0)  # the flood was real
    assert stats.achieved_rate >= 0.95 * RATE
    # the poison arrived and was counted by reason (two seconds' worth, roughly)
    assert counters["malformed"] >= 0.6 * 1000 * SECONDS
    for reason in ("too_deep", "bad_number", "not_json", "oversized", "bad_names", "bad_values"):
        assert counters[f"malformed_{reason}"] > 0, reason
    assert counters["reconnects"] >= 1  # the message over the hard cap dropped a connection
    # once live, always live: no gap between good frames reached stale_after
    states = [c.state for c in commands]
    first = states.index("live") if "live" in states else len(states)
    fresh = [c.t for c, prev in zip(commands[1:], commands) if c.q_master is not prev.q_master]
    assert first < len(states) * 0.2  # live within the first fifth of the run
    assert set(states[first:]) == {"live"}, {s: states.count(s) for s in set(states)}
    gaps = np.diff(fresh)
    assert gaps.max() < options.safety.stale_after, gaps.max()
    assert stats.frames + stats.dropped > 0.8 * SECONDS * 500  # valid frames got through
    assert stats.frames > 0.5 * stats.steps  # most ticks had a new one
