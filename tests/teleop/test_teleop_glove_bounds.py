"""The serial glove's bytes are bounded and junk never crashes it (issue 13): the parser keeps
at most one record's bytes pending whatever it is fed, scans junk at C speed, one poll reads at
most ``MAX_READ_BYTES`` from the port, and a glove calibration file with a huge integer is one
:class:`GloveCalibrationError`. Seeded junk; a second or so in all."""

from __future__ import annotations

import random
import time

import numpy as np
import pytest

import retarget
from retarget.errors import GloveCalibrationError
from retarget.teleop.devices.cyberglove import (
    ERROR_HEADER,
    RECORD_HEADER,
    GloveCalibration,
    GloveParser,
    encode_record,
    parse_glove_calibration,
    record_length,
)
from retarget.teleop.devices.layouts import load_layout
from retarget.teleop.sources.serial_glove import MAX_READ_BYTES, CyberGloveSource


def junk(n: int, seed: int) -> bytes:
    """``n`` seeded bytes, rich in the two header bytes and NULs (the worst kind of junk)."""
    rng = random.Random(seed)
    alphabet = [RECORD_HEADER, ERROR_HEADER, 0, 1, 3, 0xFF]
    return bytes(
        rng.choice(alphabet) if rng.random() < 0.6 else rng.randrange(256) for _ in range(n)
    )


@pytest.mark.parametrize("bits", [8, 16])
def test_pending_bytes_stay_below_one_record(bits: int) -> None:
    parser = GloveParser(bits=bits)
    size = record_length(bits)
    good = encode_record([1000 % (1 << bits)] * 22, bits)
    rng = random.Random(bits)
    found = 0
    for k in range(300):
        chunk = junk(rng.randrange(1, 400), seed=k) + (good if k % 3 == 0 else b"")
        for record in parser.feed(chunk):
            found += 1
            assert record.raw.shape == (22,) and np.all((record.raw >= 0) & (record.raw <= 1))
        assert parser.pending < size  # never more than an incomplete record
    assert found >= 100  # the good records amid the junk are found (junk may add a few)


def test_a_megabyte_of_junk_is_scanned_quickly() -> None:
    parser = GloveParser()
    data = bytes(range(1, 0x47)) * (2**20 // 0x46)  # no header byte in it at all
    start = time.perf_counter()
    assert parser.feed(data) == []
    assert time.perf_counter() - start < 0.5
    assert parser.skipped_bytes == len(data) and parser.pending == 0
    headers = bytes([RECORD_HEADER]) * 2**16  # every byte a header, no record valid
    start = time.perf_counter()
    assert parser.feed(headers) == []
    assert time.perf_counter() - start < 1.0
    assert parser.pending < record_length(16)


class Firehose:
    """A port with an endless amount of bytes waiting."""

    in_waiting = 50_000_000

    def __init__(self) -> None:
        self.asked: list[int] = []

    def read(self, size: int = 1) -> bytes:
        self.asked.append(size)
        return b"\x00" * size

    def write(self, data: bytes, /) -> int:
        return len(data)


def test_one_poll_reads_a_bounded_number_of_bytes() -> None:
    layout = load_layout("cyberglove22")
    calibration = GloveCalibration.linear(layout.columns, dict.fromkeys(layout.columns, (0, 90)))
    port = Firehose()
    source = CyberGloveSource(
        port, calibration, layout.mapper(retarget.load_hand("human")), stream=True
    )
    source.open(0.0)
    for k in range(5):
        assert source.poll(0.01 * k) is None
    assert port.asked and max(port.asked) <= MAX_READ_BYTES


@pytest.mark.parametrize(
    "points",
    [
        [[0, 0], [10**400, 90]],  # an integer too large for a float
        [[0, 0], [1, "90"]],
        [[0, 0], [1]],
        [[0, 0]],
        "0,0;1,90",
        {"raw": [0, 1]},
        [[0, float("nan")], [1, 90]],
        [[True, 0], [False, 90]],
    ],
)
def test_bad_calibration_points_are_one_error(points: object) -> None:
    sensors = ("thumb", "index")
    data = {
        "format": "retarget-glove-calibration/1",
        "sensors": {"thumb": [[0, 0], [1, 90]], "index": points},
    }
    with pytest.raises(GloveCalibrationError, match="sensor 'index'"):
        parse_glove_calibration(data, sensors, "op.json")
