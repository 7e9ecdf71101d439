"""Property-based tests of everything that arrives over the network or the serial line (issue
13): the ZeroMQ message parser and source, and the CyberGlove byte parser, source and
raw-to-angle file. For any input the answer is a valid result or the parser's own error
(:class:`MessageError`, :class:`GloveCalibrationError`; the byte parser and the sources never
raise at all), never another exception, and every result satisfies its invariants.

Seeded (tests/conftest.py): the ``ci`` profile runs 150 inputs per property in the normal
suite; ``RETARGET_FUZZ=1`` runs 20,000 per property.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
from hypothesis import event, given
from hypothesis import strategies as st

import retarget
from retarget.errors import GloveCalibrationError, MessageError
from retarget.io.poses import quat_to_matrix
from retarget.teleop.devices.cyberglove import (
    ERROR_HEADER,
    RECORD_HEADER,
    STATUS_PLUGGED,
    STATUS_SWITCH,
    GloveCalibration,
    GloveParser,
    encode_record,
    parse_glove_calibration,
    record_length,
)
from retarget.teleop.devices.layouts import load_layout
from retarget.teleop.devices.messages import (
    MALFORMED_REASONS,
    MAX_BYTES,
    MAX_DEPTH,
    MAX_NUMBER,
    Message,
    decode_message,
    encode_message,
    json_depth,
)
from retarget.teleop.sources.network import ZmqSource
from retarget.teleop.sources.serial_glove import CyberGloveSource

NAMES = ("a", "b", "c")


# ---------------------------------------------------------------------------- JSON-ish text
class Raw(str):
    """JSON text put into a document as it is (a number of any size, NaN, a fragment)."""


def dump(value: Any) -> str:
    """JSON text of ``value`` (no recursion limit issues at the depths generated); floats
    as Python writes them, NaN / Infinity included; :class:`Raw` as it is."""
    if isinstance(value, Raw):
        return str(value)
    if value is None or isinstance(value, bool):
        return json.dumps(value)
    if isinstance(value, float):
        return json.dumps(value, allow_nan=True)
    if isinstance(value, (int, str)):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ",".join(dump(v) for v in value) + "]"
    return "{" + ",".join(f"{json.dumps(str(k))}:{dump(v)}" for k, v in value.items()) + "}"


def depth_of(value: Any) -> int:
    if isinstance(value, list):
        return 1 + max((depth_of(v) for v in value), default=0)
    if isinstance(value, dict):
        return 1 + max((depth_of(v) for v in value.values()), default=0)
    return 0


digits = st.one_of(
    st.text("0123456789", min_size=1, max_size=25),
    st.integers(300, 6000).map(lambda n: "9" * n),  # past float range, past 4300 digits
)
number_text = st.builds(
    lambda sign, whole, frac, exp: Raw(sign + whole + frac + exp),
    st.sampled_from(["", "-"]),
    digits,
    st.one_of(st.just(""), digits.map(lambda d: "." + d[:60])),
    st.one_of(st.just(""), st.integers(-999, 999).map(lambda e: f"e{e}")),
)
poison_number = st.sampled_from(
    [Raw("NaN"), Raw("Infinity"), Raw("-Infinity"), Raw("1e400"), Raw("-1e309"), 1e13, -2e12]
)
numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-10, 10),
    st.integers(),
    number_text,
    poison_number,
)
scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=20))
jsonish = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=5)
    ),
    max_leaves=30,
)


def nested(opener: str, n: int, closed: bool) -> Raw:
    """``n`` arrays (``[``) or objects (``{"a":``) inside each other, closed or not."""
    closer = "]" if opener == "[" else "}"
    return Raw(opener * n + (closer * n if closed else ""))


deep = st.builds(
    nested, st.sampled_from(["[", '{"a":']), st.integers(MAX_DEPTH - 2, 3000), st.booleans()
)
value_lists = st.one_of(
    st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    st.lists(numbers | deep, min_size=0, max_size=5),
    jsonish,
)
good_stamp = st.floats(0, 2e9)
good_values = st.lists(st.floats(-3, 3), min_size=3, max_size=3)
good_wrist = st.fixed_dictionaries(
    {
        "position": st.lists(st.floats(-2, 2), min_size=3, max_size=3),
        "quaternion": st.lists(st.floats(-1, 1), min_size=4, max_size=4),
    }
)


def mostly(good: st.SearchStrategy[Any], bad: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """``good`` three times in four, else ``bad``."""
    return st.integers(0, 3).flatmap(lambda k: bad if k == 0 else good)


# each field mostly good, so that a good share of the messages parse and the rest fail on
# one field or a few
messages = st.fixed_dictionaries(
    {
        "stamp": mostly(good_stamp, numbers | jsonish),
        "names": mostly(st.just(list(NAMES)), st.lists(st.text(max_size=5), max_size=4) | jsonish),
        "values": mostly(good_values, value_lists),
    },
    optional={
        "wrist": mostly(
            good_wrist,
            st.fixed_dictionaries(
                {
                    "position": st.lists(numbers, min_size=3, max_size=3),
                    "quaternion": st.lists(numbers, min_size=4, max_size=4),
                }
            )
            | jsonish,
        ),
        "state": mostly(st.sampled_from(["live", "hold", "safe"]), jsonish),
        "extra": mostly(jsonish, deep),
    },
)


def check_message(message: Message) -> None:
    """What every decoded message satisfies."""
    assert isinstance(message, Message)
    assert all(isinstance(n, str) for n in message.names)
    assert message.values.dtype == np.float64 and message.values.shape == (len(message.names),)
    assert np.all(np.abs(message.values) <= MAX_NUMBER)  # finite, sane
    assert math.isfinite(message.stamp) and abs(message.stamp) <= MAX_NUMBER
    if message.wrist is not None:
        assert message.wrist.shape == (4, 4) and np.isfinite(message.wrist).all()
        rotation = message.wrist[:3, :3]
        np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-9)
    assert isinstance(message.state, str)


def decode_or_error(data: bytes, need_values: bool = True) -> Message | None:
    try:
        message = decode_message(data, need_values=need_values)
    except MessageError as exc:
        assert exc.reason in MALFORMED_REASONS
        assert str(exc).startswith(exc.reason + ": ") and len(str(exc)) < 400
        event(exc.reason)
        return None
    check_message(message)
    event("parsed")
    return message


# ---------------------------------------------------------------------------- the parser
@given(st.binary(max_size=4096), st.booleans())
def test_any_bytes_give_a_message_or_a_message_error(data: bytes, need_values: bool) -> None:
    decode_or_error(data, need_values)


@given(jsonish | deep)
def test_any_json_value_gives_a_message_or_a_message_error(value: Any) -> None:
    decode_or_error(dump(value).encode())


@given(messages, st.booleans())
def test_any_message_shaped_object_gives_a_message_or_a_message_error(
    obj: dict[str, Any], need_values: bool
) -> None:
    text = dump(obj).encode()
    message = decode_or_error(text, need_values)
    if len(text) > MAX_BYTES:
        assert message is None


@given(
    st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    st.floats(0, 2e9),
    st.lists(st.integers(0, 255), min_size=1, max_size=12),
    st.data(),
)
def test_a_damaged_valid_message_gives_a_message_or_a_message_error(
    values: list[float], stamp: float, edits: list[int], data: st.DataObject
) -> None:
    raw = bytearray(encode_message(NAMES, values, stamp))
    for byte in edits:
        where = data.draw(st.integers(0, len(raw)))
        kind = data.draw(st.sampled_from(["insert", "replace", "delete", "repeat"]))
        if kind == "insert":
            raw[where:where] = bytes([byte])
        elif kind == "replace" and where < len(raw):
            raw[where] = byte
        elif kind == "delete":
            del raw[where : where + 1]
        elif kind == "repeat":
            raw[where:where] = bytes([byte]) * data.draw(st.integers(1, 2000))
    decode_or_error(bytes(raw))


@given(
    st.lists(st.text(max_size=10), max_size=6).flatmap(
        lambda names: st.tuples(
            st.just(names),
            st.lists(st.floats(-MAX_NUMBER, MAX_NUMBER), min_size=len(names), max_size=len(names)),
        )
    ),
    st.floats(-MAX_NUMBER, MAX_NUMBER),
    st.one_of(st.none(), st.lists(st.floats(-1, 1), min_size=4, max_size=4)),
)
def test_valid_messages_round_trip(
    pair: tuple[list[str], list[float]], stamp: float, quaternion: list[float] | None
) -> None:
    names, values = pair
    wrist = None
    if quaternion is not None and np.linalg.norm(quaternion) > 0.1:
        wrist = np.eye(4)
        wrist[:3, :3] = quat_to_matrix(np.asarray(quaternion) / np.linalg.norm(quaternion))
        wrist[:3, 3] = [0.1, -0.2, 0.3]
    data = encode_message(names, values, stamp, wrist=wrist)
    message = decode_message(data, max_bytes=len(data))
    check_message(message)
    assert message.names == tuple(names) and message.stamp == stamp
    np.testing.assert_array_equal(message.values, values)
    if wrist is not None:
        assert message.wrist is not None
        np.testing.assert_allclose(message.wrist, wrist, atol=1e-9)


@given(jsonish)
def test_json_depth_is_the_nesting_of_the_parsed_value(value: Any) -> None:
    text = dump(value).encode()
    assert json_depth(text) == depth_of(value)


@given(st.lists(st.binary(max_size=300), max_size=20))
def test_the_zmq_source_takes_any_messages(batch: list[bytes]) -> None:
    source = ZmqSource("tcp://127.0.0.1:1", NAMES)
    good = 0
    for data in batch:
        frame = source._frame(data)
        if frame is not None:
            good += 1
            assert frame.q.shape == (3,) and np.all(np.abs(frame.q) <= MAX_NUMBER)
    counters = source.counters()
    assert counters["malformed"] + good == len(batch)


# ---------------------------------------------------------------------------- serial glove
glove_bytes = st.lists(
    st.one_of(
        st.binary(max_size=64),
        st.sampled_from([bytes([RECORD_HEADER]), bytes([ERROR_HEADER]), b"\x00", b"e g\x00"]),
        st.lists(st.integers(0, 65535), min_size=22, max_size=22).flatmap(
            lambda v: st.sampled_from([STATUS_PLUGGED, STATUS_PLUGGED | STATUS_SWITCH, 0, 4]).map(
                lambda status: encode_record(v, 16, status)
            )
        ),
    ),
    max_size=30,
).map(b"".join)


@given(glove_bytes, st.sampled_from([8, 16]), st.lists(st.integers(1, 60), max_size=40))
def test_glove_bytes_in_any_chunks_give_the_same_records(
    data: bytes, bits: int, cuts: list[int]
) -> None:
    whole = GloveParser(bits=bits)
    expected = whole.feed(data)
    chunked = GloveParser(bits=bits)
    got = []
    start = 0
    for size in [*cuts, len(data)]:
        got += chunked.feed(data[start : start + size])
        start += size
        assert chunked.pending < record_length(bits)
    assert len(got) == len(expected) == whole.records
    for a, b in zip(got, expected):
        np.testing.assert_array_equal(a.raw, b.raw)
        assert a.status == b.status and a.status & STATUS_PLUGGED
        assert a.raw.shape == (22,) and np.all((a.raw >= 0) & (a.raw <= 1))
    assert whole.pending == chunked.pending < record_length(bits)


class Port:
    """A fake serial port holding ``data``."""

    def __init__(self, data: bytes) -> None:
        self.data = bytearray(data)

    @property
    def in_waiting(self) -> int:
        return len(self.data)

    def read(self, size: int = 1) -> bytes:
        out = bytes(self.data[:size])
        del self.data[:size]
        return out

    def write(self, data: bytes, /) -> int:
        return len(data)


_LAYOUT = load_layout("cyberglove22")
_CALIBRATION = GloveCalibration.linear(_LAYOUT.columns, dict.fromkeys(_LAYOUT.columns, (0, 90)))
_MAPPER = _LAYOUT.mapper(retarget.load_hand("human"))


@given(glove_bytes, st.booleans())
def test_the_glove_source_takes_any_bytes(data: bytes, stream: bool) -> None:
    source = CyberGloveSource(Port(data), _CALIBRATION, _MAPPER, stream=stream)
    source.open(0.0)
    for k in range(3):
        frame = source.poll(0.01 * k)
        if frame is not None:
            assert frame.q.shape == (23,) and np.isfinite(frame.q).all()
    source.close()


# the glove calibration parser takes parsed JSON (its file reader is retarget.io's): Python
# values, integers of any size included
py_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
    st.integers(-(10**400), 10**400),
    st.booleans(),
)
py_jsonish = st.recursive(
    st.none() | py_numbers | st.text(max_size=10),
    lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=5)
    ),
    max_leaves=20,
)
calibration_points = st.one_of(
    st.lists(st.lists(py_numbers, min_size=2, max_size=2), max_size=5),
    st.lists(st.tuples(st.floats(0, 1), st.floats(-90, 90)).map(list), min_size=2, max_size=5).map(
        sorted
    ),
    py_jsonish,
)


@given(
    st.fixed_dictionaries(
        {
            "format": st.one_of(st.just("retarget-glove-calibration/1"), py_jsonish),
            "sensors": st.one_of(
                st.fixed_dictionaries({"thumb": calibration_points, "index": calibration_points}),
                py_jsonish,
            ),
        }
    )
    | py_jsonish
)
def test_any_glove_calibration_json_gives_a_calibration_or_its_error(data: Any) -> None:
    try:
        calibration = parse_glove_calibration(data, ("thumb", "index"), "op.json")
    except GloveCalibrationError as exc:
        assert str(exc).startswith("op.json: ")
        return
    out = calibration(np.array([[0.0, 0.5], [1.0, 0.25]]))
    assert np.isfinite(out).all()
    for raw in calibration.raw_points:
        assert np.all(np.diff(raw) > 0)
