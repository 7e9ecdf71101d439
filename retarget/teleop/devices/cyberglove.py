"""The CyberGlove serial protocol (framing and parser) and the per-operator raw-to-angle file.

Framing (the classic CyberGlove command set, as this project implements it):

* host -> glove: ``b"G"`` requests one record (poll mode); ``b"S"`` starts streaming records
  continuously and ``b"\\x03"`` (Ctrl-C) stops streaming.
* glove -> host, one record: ``b"G"``, then 22 sensor values in stream order (the layout
  ``cyberglove22``), then one status byte, then a NUL byte ``b"\\x00"``. In 16-bit mode each
  value is 2 bytes, unsigned, big-endian (0..65535): 47 bytes per record; in 8-bit mode one
  unsigned byte (0..255): 25 bytes per record.
* status byte: bit 0 = glove plugged in, bit 1 = the wrist switch is on; other bits must be 0.
* an error reply is ``b"e"``, one code byte (for instance ``b"g"``: no glove plugged in), NUL.

The protocol has no checksum. The parser resynchronises on the next ``G`` whenever a record's
NUL terminator or status byte is wrong (counted as ``corrupted``), skips bytes between records
(``skipped_bytes``), keeps an incomplete record until more bytes arrive (``pending``), and
drops records whose status says no glove is plugged in (``unplugged``). Values are reported
normalised to 0..1 (value / 65535 or / 255), so one raw-to-angle calibration serves both modes.
Any bytes are accepted: the parser never raises on them, keeps fewer than one record's bytes
pending, and finds the next header by a byte search, so junk costs time linear in its length.

Raw-to-angle calibration file (JSON, one per operator)::

    {"format": "retarget-glove-calibration/1",
     "sensors": {"thumb_rotate": [[0.20, -60.0], [0.80, 60.0]], ...}}

Per sensor, two or more (raw 0..1, degrees) points with strictly increasing raw values, each
a JSON number (not a string or a boolean) of magnitude at most :data:`MAX_POINT_VALUE`;
between points the angle is interpolated linearly, beyond the end points it is held at the
end point's angle (no extrapolation). Every column of the glove's layout needs an entry.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.errors import GloveCalibrationError, TeleopError, choice_list, close_matches
from retarget.io.files import atomic_path, read_json

FloatArray = NDArray[np.float64]
SENSORS = 22
REQUEST = b"G"
START_STREAM = b"S"
STOP_STREAM = b"\x03"
RECORD_HEADER = 0x47  # "G"
ERROR_HEADER = 0x65  # "e"
_RECORD_BYTE = bytes([RECORD_HEADER])
_ERROR_BYTE = bytes([ERROR_HEADER])
STATUS_PLUGGED = 0x01
STATUS_SWITCH = 0x02
_STATUS_MASK = STATUS_PLUGGED | STATUS_SWITCH
CALIBRATION_FORMAT = "retarget-glove-calibration/1"
#: the largest magnitude of a calibration point's raw value or angle [deg]
MAX_POINT_VALUE = 1e12


def record_length(bits: int, sensors: int = SENSORS) -> int:
    """Bytes in one record: header, values, status, NUL."""
    return 1 + sensors * (bits // 8) + 2


def _check_bits(bits: int) -> None:
    if bits not in (8, 16):
        raise TeleopError(f"CyberGlove: bits must be 8 or 16, got {bits}")


def encode_record(values: Sequence[int], bits: int = 16, status: int = STATUS_PLUGGED) -> bytes:
    """One glove record (the bytes a glove sends) from integer sensor values."""
    _check_bits(bits)
    top = (1 << bits) - 1
    if any(not 0 <= int(v) <= top for v in values):
        raise TeleopError(f"CyberGlove: {bits}-bit values must be in 0..{top}")
    body = b"".join(int(v).to_bytes(bits // 8, "big") for v in values)
    return bytes([RECORD_HEADER]) + body + bytes([status, 0])


@dataclass(frozen=True)
class GloveRecord:
    """One parsed record: ``raw`` (sensors,) normalised to 0..1, the status byte."""

    raw: FloatArray
    status: int

    @property
    def switch(self) -> bool:
        """The wrist switch state."""
        return bool(self.status & STATUS_SWITCH)


@dataclass
class GloveParser:
    """Incremental parser of a glove's byte stream; :meth:`feed` bytes, get records."""

    bits: int = 16
    sensors: int = SENSORS
    records: int = 0
    corrupted: int = 0
    skipped_bytes: int = 0
    errors: int = 0
    unplugged: int = 0
    last_error: str = ""
    _buffer: bytearray = field(default_factory=bytearray, repr=False)

    def __post_init__(self) -> None:
        _check_bits(self.bits)

    @property
    def pending(self) -> int:
        """Bytes kept for an incomplete record (a truncated stream leaves them here)."""
        return len(self._buffer)

    def feed(self, data: bytes) -> list[GloveRecord]:
        """Parse ``data`` (appended to what is pending); returns the complete records."""
        buf = self._buffer
        buf.extend(data)
        out: list[GloveRecord] = []
        size = record_length(self.bits, self.sensors)
        width = self.bits // 8
        scale = float((1 << self.bits) - 1)
        while buf:
            head = buf[0]
            if head == ERROR_HEADER:
                if len(buf) < 3:
                    break
                if buf[2] == 0:
                    self.errors += 1
                    self.last_error = chr(buf[1]) if 32 <= buf[1] < 127 else f"0x{buf[1]:02x}"
                    del buf[:3]
                else:
                    self.corrupted += 1
                    del buf[:1]
                continue
            if head != RECORD_HEADER:
                cut = self._next_header(1)
                self.skipped_bytes += cut
                del buf[:cut]
                continue
            if len(buf) < size:
                break
            status = buf[size - 2]
            if buf[size - 1] != 0 or status & ~_STATUS_MASK:
                self.corrupted += 1
                cut = self._next_header(1)
                self.skipped_bytes += cut
                del buf[:cut]
                continue
            body = bytes(buf[1 : size - 2])
            del buf[:size]
            if not status & STATUS_PLUGGED:
                self.unplugged += 1
                continue
            dtype = ">u2" if width == 2 else "u1"
            raw = np.frombuffer(body, dtype=dtype).astype(float) / scale
            self.records += 1
            out.append(GloveRecord(raw=raw, status=status))
        return out

    def _next_header(self, start: int) -> int:
        """Index of the next possible record or error header at or after ``start`` (the
        buffer's length if there is none); a C-speed search, so junk costs little."""
        buf = self._buffer
        found = [k for k in (buf.find(_RECORD_BYTE, start), buf.find(_ERROR_BYTE, start)) if k >= 0]
        return min(found) if found else len(buf)

    def counters(self) -> dict[str, int]:
        """The parser's counts (records, corrupted, skipped_bytes, errors, unplugged, pending)."""
        return {
            "records": self.records,
            "corrupted": self.corrupted,
            "skipped_bytes": self.skipped_bytes,
            "errors": self.errors,
            "unplugged": self.unplugged,
            "pending": self.pending,
        }


def parse_stream(data: bytes, bits: int = 16) -> tuple[list[GloveRecord], GloveParser]:
    """Parse a whole recorded byte stream; returns the records and the parser (its counts)."""
    parser = GloveParser(bits=bits)
    return parser.feed(data), parser


@dataclass(frozen=True)
class GloveCalibration:
    """Per-sensor piecewise-linear raw (0..1) -> degrees tables, in ``sensors`` order."""

    sensors: tuple[str, ...]
    raw_points: tuple[FloatArray, ...]
    degree_points: tuple[FloatArray, ...]
    source: str = "<memory>"

    def __call__(self, raw: ArrayLike) -> FloatArray:
        """Raw values (sensors,) or (T, sensors), 0..1 -> angles [deg], same shape."""
        x = np.asarray(raw, dtype=float)
        if x.shape[-1] != len(self.sensors):
            raise GloveCalibrationError(
                f"{self.source}: expected {len(self.sensors)} raw values, got shape {x.shape}"
            )
        out = np.empty_like(x)
        for k in range(len(self.sensors)):
            out[..., k] = np.interp(x[..., k], self.raw_points[k], self.degree_points[k])
        return out

    def to_json(self) -> dict[str, object]:
        """The JSON object :func:`save_glove_calibration` writes."""
        return {
            "format": CALIBRATION_FORMAT,
            "sensors": {
                name: [[float(r), float(d)] for r, d in zip(raw, deg)]
                for name, raw, deg in zip(self.sensors, self.raw_points, self.degree_points)
            },
        }

    @classmethod
    def linear(
        cls, sensors: Sequence[str], ranges: Mapping[str, tuple[float, float]]
    ) -> GloveCalibration:
        """Raw 0 -> ``ranges[s][0]`` deg, raw 1 -> ``ranges[s][1]`` deg for every sensor."""
        raw = tuple(np.array([0.0, 1.0]) for _ in sensors)
        deg = tuple(np.array(ranges[s], dtype=float) for s in sensors)
        return cls(tuple(sensors), raw, deg)


def _is_point_list(points: object) -> bool:
    """Whether ``points`` is a list of two or more ``[raw, degrees]`` pairs of numbers (not
    booleans, not strings), each finite with magnitude at most :data:`MAX_POINT_VALUE`:
    checked before numpy sees them, so no value can overflow or be parsed from text."""
    return (
        isinstance(points, list)
        and len(points) >= 2
        and all(
            isinstance(p, list)
            and len(p) == 2
            and all(
                isinstance(v, (int, float))
                and not isinstance(v, bool)
                and abs(v) <= MAX_POINT_VALUE
                for v in p
            )
            for p in points
        )
    )


def parse_glove_calibration(
    data: object, sensors: Sequence[str], source: str = "<memory>"
) -> GloveCalibration:
    """Validate parsed JSON against the glove's sensor names (the layout's columns)."""
    if not isinstance(data, dict) or data.get("format") != CALIBRATION_FORMAT:
        raise GloveCalibrationError(
            f'{source}: not a glove calibration (expected "format": "{CALIBRATION_FORMAT}" '
            'and "sensors": {name: [[raw, degrees], ...]})'
        )
    table = data.get("sensors")
    if not isinstance(table, dict):
        raise GloveCalibrationError(f"{source}: field 'sensors' must be an object")
    unknown = [s for s in table if s not in sensors]
    if unknown:
        raise GloveCalibrationError(
            f"{source}: unknown sensor {unknown[0]!r}{close_matches(unknown[0], sensors)}; "
            f"sensors: {choice_list(sensors)}"
        )
    missing = [s for s in sensors if s not in table]
    if missing:
        raise GloveCalibrationError(
            f"{source}: sensors without calibration points: {choice_list(missing)}"
        )
    raws, degs = [], []
    for name in sensors:
        points = table[name]
        if not _is_point_list(points):
            raise GloveCalibrationError(
                f"{source}: sensor {name!r}: expected two or more [raw, degrees] points, "
                f"numbers of magnitude <= {MAX_POINT_VALUE:g}"
            )
        arr = np.array(points, dtype=float)
        if not np.all(np.isfinite(arr)) or np.any(np.diff(arr[:, 0]) <= 0):
            raise GloveCalibrationError(
                f"{source}: sensor {name!r}: points must be finite with strictly increasing raw "
                "values"
            )
        raws.append(arr[:, 0].copy())
        degs.append(arr[:, 1].copy())
    return GloveCalibration(tuple(sensors), tuple(raws), tuple(degs), source)


def load_glove_calibration(path: str | Path, sensors: Sequence[str]) -> GloveCalibration:
    """Read an operator's raw-to-angle file for a glove with ``sensors``."""
    path = Path(path)
    data = read_json(path, GloveCalibrationError, "glove calibration file")
    return parse_glove_calibration(data, sensors, str(path))


def save_glove_calibration(calibration: GloveCalibration, path: str | Path) -> None:
    """Write a raw-to-angle file atomically."""
    with atomic_path(Path(path)) as tmp:
        tmp.write_text(json.dumps(calibration.to_json(), indent=1) + "\n", encoding="utf-8")


def records_from_angles(
    degrees: Iterable[Sequence[float]],
    calibration: GloveCalibration,
    bits: int = 16,
    status: int = STATUS_PLUGGED,
) -> bytes:
    """The byte stream a glove would send for these angles [deg] (inverse of the
    calibration; angles outside a sensor's table are held at its end points). For tests,
    demos and fake gloves."""
    top = (1 << bits) - 1
    out = bytearray()
    for row in degrees:
        values = []
        for k, angle in enumerate(row):
            deg, raw = calibration.degree_points[k], calibration.raw_points[k]
            order = np.argsort(deg)
            r = float(np.interp(angle, deg[order], raw[order]))
            values.append(min(top, max(0, math.floor(r * top + 0.5))))
        out += encode_record(values, bits, status)
    return bytes(out)
