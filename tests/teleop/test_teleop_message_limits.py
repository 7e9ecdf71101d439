"""retarget.teleop.devices.messages is total and bounded (issue 13): a frame with a huge
integer, a 5000-digit number or deep nesting, each well under the 64 KiB limit, used to end
``retarget teleop`` with a traceback; now every one is a :class:`MessageError` with its reason,
and the ZeroMQ source counts it and drops it."""

from __future__ import annotations

import contextlib
import json
import time

import pytest

from retarget.errors import MessageError
from retarget.teleop.devices.messages import (
    MALFORMED_REASONS,
    MAX_BYTES,
    MAX_DEPTH,
    MAX_NUMBER,
    decode_message,
    encode_message,
)
from retarget.teleop.sources.network import ZmqSource


def glove(values: str, stamp: str = "1.5") -> bytes:
    """A one-joint glove message with ``values`` and ``stamp`` as raw JSON text."""
    return f'{{"stamp": {stamp}, "names": ["a"], "values": [{values}]}}'.encode()


def _wrist_overflow() -> bytes:
    """A message whose wrist x is an integer of 401 digits."""
    return (
        b'{"stamp": 1.0, "names": [], "values": [], "wrist": {"position": [1'
        + b"0" * 400
        + b", 0, 0], "
        b'"quaternion": [0, 0, 0, 1]}}'
    )


def _deep_inside() -> bytes:
    """A valid message with a field nested one level past the depth limit."""
    deep = "[" * MAX_DEPTH + "]" * MAX_DEPTH  # the object itself is one more level
    return f'{{"stamp": 1, "names": ["a"], "values": [0], "extra": {deep}}}'.encode()


CASES = [
    # the three: an int too large for a float, a number over Python's 4300 digits,
    # and nesting deeper than Python's recursion limit
    ("huge_int", glove("1" + "0" * 400), "bad_number"),
    ("5000_digits", glove("1" * 5000), "bad_number"),
    ("deep_lists", b"[" * 1000, "too_deep"),
    ("deep_objects", b'{"a":' * 1000, "too_deep"),
    ("deep_inside_a_message", _deep_inside(), "too_deep"),
    ("huge_int_stamp", glove("0", stamp="9" * 400), "bad_number"),
    ("5000_digit_stamp", glove("0", stamp="9" * 5000), "bad_number"),
    ("float_overflow", glove("1e400"), "bad_number"),
    ("tiny_exponent_overflow", glove("0." + "0" * 5000 + "1e5400"), "bad_number"),
    ("nan", glove("NaN"), "bad_number"),
    ("infinity", glove("-Infinity"), "bad_number"),
    ("out_of_range", glove(f"{MAX_NUMBER * 10:.1f}"), "bad_number"),
    ("out_of_range_stamp", glove("0", stamp="1e13"), "bad_number"),
    ("wrist_overflow", _wrist_overflow(), "bad_number"),
    ("invalid_utf8", b'{"stamp": 1, "names": ["\xff"]}', "not_json"),
]


@pytest.mark.parametrize(("name", "data", "reason"), CASES, ids=[c[0] for c in CASES])
def test_poison_is_a_message_error_with_its_reason(name: str, data: bytes, reason: str) -> None:
    assert len(data) < MAX_BYTES  # each one under the byte limit: the old parser took it
    with pytest.raises(MessageError) as info:
        decode_message(data)
    assert info.value.reason == reason, str(info.value)
    assert reason in MALFORMED_REASONS
    assert str(info.value).startswith(f"{reason}: ")
    assert len(str(info.value)) < 300  # the detail is short, never the message itself


def test_limits_are_exact() -> None:
    at_depth = "[" * (MAX_DEPTH - 1) + "]" * (MAX_DEPTH - 1)
    ok = f'{{"stamp": 1, "names": ["a"], "values": [0], "x": {at_depth}}}'.encode()
    assert decode_message(ok).names == ("a",)  # exactly MAX_DEPTH levels, the object counted
    # brackets inside strings are not nesting
    deep_name = "[" * 5000
    message = decode_message(encode_message([deep_name], [0.5], 2.0))
    assert message.names == (deep_name,)
    # the largest accepted number; long number texts are fine when their value is sane
    assert decode_message(glove(f"{MAX_NUMBER:.1f}")).values[0] == MAX_NUMBER
    assert decode_message(glove(f"-{MAX_NUMBER:.1f}")).values[0] == -MAX_NUMBER
    assert decode_message(glove("0." + "1" * 5000)).values[0] == pytest.approx(1 / 9)
    assert decode_message(glove("1" * 12)).values[0] == 111111111111.0  # an integer: a float
    with pytest.raises(MessageError, match=r"^bad_number: "):
        decode_message(glove("1" * 13))  # 1.1e12 > MAX_NUMBER
    # escaped quotes do not end a string early
    tricky = json.dumps({"stamp": 1, "names": ['a"[[[[[[[[[[[[[[[[[[[[\\'], "values": [0]})
    assert decode_message(tricky.encode()).names == ('a"[[[[[[[[[[[[[[[[[[[[\\',)


def test_the_parser_is_fast_on_its_worst_inputs() -> None:
    """Bounded work: the worst 64 KiB inputs take well under a millisecond or so each."""
    worst = [
        b"[" * (MAX_BYTES - 1),
        b'"\\"' * (MAX_BYTES // 3),  # an unterminated string of escaped quotes
        b"{" + b'"a":1,' * (MAX_BYTES // 7) + b'"b":2}',
        glove(",".join(["1" * 20] * 3000)),
        glove(",".join(["0.5"] * 12000)),
    ]
    for data in worst:
        assert len(data) <= MAX_BYTES
        start = time.perf_counter()
        for _ in range(10):
            with contextlib.suppress(MessageError):
                decode_message(data)
        per_message = (time.perf_counter() - start) / 10
        assert per_message < 0.02, (data[:20], per_message)


def test_the_zmq_source_counts_poison_by_reason() -> None:
    source = ZmqSource("tcp://127.0.0.1:1", ("a",))
    for _, data, _ in CASES:
        assert source._frame(data) is None
    counts = source.counters()
    assert counts["malformed"] == len(CASES)
    assert counts["malformed_bad_number"] == sum(r == "bad_number" for _, _, r in CASES)
    assert counts["malformed_too_deep"] == sum(r == "too_deep" for _, _, r in CASES)
    assert source._frame(glove("0.25")) is not None  # and the next good message is taken
