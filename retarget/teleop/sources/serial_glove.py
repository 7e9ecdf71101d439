"""A CyberGlove on a serial port as a source of the live loop.

:class:`CyberGloveSource` speaks the protocol of :mod:`retarget.teleop.devices.cyberglove`
(``G`` for one record, ``S`` to stream) over pyserial, or over any :class:`ByteStream` (a
fake port in tests), turns raw values into degrees with the operator's raw-to-angle
calibration and degrees into master joint values [rad] with the glove's device layout.
"""

from __future__ import annotations

import contextlib
from typing import Any, Protocol

import serial

from retarget.errors import SourceError
from retarget.teleop.devices.cyberglove import (
    REQUEST,
    START_STREAM,
    STOP_STREAM,
    GloveCalibration,
    GloveParser,
)
from retarget.teleop.devices.layouts import LayoutMapper
from retarget.teleop.sources.base import Frame, Source

#: the most bytes one poll reads from the port (115200 baud brings about 115 per 10 ms)
MAX_READ_BYTES = 16384


class ByteStream(Protocol):
    """What the glove source needs of a serial port: pyserial's ``Serial`` or a fake."""

    def read(self, size: int = 1) -> bytes: ...

    def write(self, data: bytes, /) -> int | None: ...


class CyberGloveSource(Source):
    """A CyberGlove on a serial port (framing: :mod:`retarget.teleop.devices.cyberglove`).

    ``port``: a pyserial URL or device (``/dev/ttyUSB0``, ``loop://``) opened at ``baudrate``
    with a zero read timeout, or an already open :class:`ByteStream`. ``calibration`` turns
    raw values into degrees, ``mapper`` (the ``cyberglove22`` layout bound to the master)
    degrees into joint values. ``stream``: ask for continuous streaming (``S``) instead of
    one request (``G``) per record; a poll-mode request unanswered for ``timeout`` [s] is
    sent again. If the port fails while running (the glove unplugged, the connection lost),
    the source counts a ``read_errors``, delivers no frames (the loop's watchdog holds, then
    moves to the safe pose) and tries to reopen a port it opened itself every
    ``reopen_after`` [s] (``reopens`` counts the successes).
    """

    name = "serial"

    def __init__(
        self,
        port: str | ByteStream,
        calibration: GloveCalibration,
        mapper: LayoutMapper,
        bits: int = 16,
        stream: bool = False,
        baudrate: int = 115200,
        timeout: float = 0.1,
        reopen_after: float = 1.0,
    ) -> None:
        super().__init__()
        if len(calibration.sensors) != len(mapper.layout.columns):
            raise SourceError(
                f"glove calibration has {len(calibration.sensors)} sensors, layout "
                f"{mapper.layout.name!r} {len(mapper.layout.columns)}"
            )
        self.port = port
        self.calibration = calibration
        self.mapper = mapper
        self.parser = GloveParser(bits=bits, sensors=len(calibration.sensors))
        self.stream_mode = stream
        self.baudrate = baudrate
        self.timeout = timeout
        self._serial: Any = None
        self._owned = False
        self._requested: float | None = None
        self.reopen_after = reopen_after
        self.read_errors = 0
        self.reopens = 0
        self.last_error = ""
        self._failed_at: float | None = None

    def _connect(self) -> None:
        try:
            self._serial = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=0)
        except (serial.SerialException, ValueError) as exc:
            raise SourceError(f"serial port {self.port}: {exc}") from None

    def open(self, now: float) -> None:
        if isinstance(self.port, str):
            self._connect()
            self._owned = True
        else:
            self._serial = self.port
        self._serial.write(START_STREAM if self.stream_mode else REQUEST)
        self._requested = now

    def _fail(self, exc: Exception, now: float) -> None:
        self.read_errors += 1
        self.last_error = str(exc)
        self._failed_at = now
        if self._owned and self._serial is not None:
            with contextlib.suppress(Exception):  # the port is gone already
                self._serial.close()
            self._serial = None

    def _reopen(self, now: float) -> bool:
        if not self._owned or self._failed_at is None:
            return self._serial is not None
        if now - self._failed_at < self.reopen_after:
            return False
        try:
            self.open(now)
        except (SourceError, OSError) as exc:
            self._fail(exc, now)
            return False
        self._failed_at = None
        self.reopens += 1
        return True

    def _read(self) -> bytes:
        """What the port has, at most :data:`MAX_READ_BYTES` (the rest waits for the next
        poll: one poll's work stays bounded whatever the port holds)."""
        # pyserial's in_waiting is a byte count (or 0/1 for socket://); with the zero read
        # timeout, read(n) returns what is there, up to n bytes, without blocking
        waiting = getattr(self._serial, "in_waiting", None)
        if waiting == 0:
            return b""
        data = self._serial.read(MAX_READ_BYTES)
        return bytes(data[:MAX_READ_BYTES]) if data else b""

    def poll(self, now: float) -> Frame | None:
        if (self._serial is None or self._failed_at is not None) and not self._reopen(now):
            return None
        try:
            records = self.parser.feed(self._read())
            if not self.stream_mode and (
                records or (self._requested is not None and now - self._requested > self.timeout)
            ):
                self._serial.write(REQUEST)
                self._requested = now
        except OSError as exc:  # serial.SerialException is an OSError
            self._fail(exc, now)
            return None
        if not records:
            return None
        self.dropped += len(records) - 1
        self.frames += 1
        degrees = self.calibration(records[-1].raw)
        return Frame(self.mapper(degrees), now)

    def close(self) -> None:
        if self._serial is not None:
            try:
                if self.stream_mode and self._failed_at is None:
                    self._serial.write(STOP_STREAM)
            except OSError:  # the port is gone; nothing to stop
                pass
            finally:
                if self._owned:
                    self._serial.close()
                self._serial = None

    def counters(self) -> dict[str, int]:
        out = super().counters()
        out.update({f"serial_{k}": v for k, v in self.parser.counters().items()})
        out["serial_read_errors"] = self.read_errors
        out["serial_reopens"] = self.reopens
        return out
