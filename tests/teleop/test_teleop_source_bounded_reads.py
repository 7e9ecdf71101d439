"""Local device sources read a bounded amount per poll (issue 13: nothing can stall the
loop): a gamepad "device" that never runs dry (``gamepad:/dev/zero``) and a keyboard on an
endless stdin (``yes | retarget teleop --source keyboard``) used to spin in one poll forever;
now each poll reads at most a fixed number of bytes and returns."""

from __future__ import annotations

import os
import time

import numpy as np

import retarget
from retarget.teleop.sources import GamepadSource, KeyboardSource
from retarget.teleop.sources.direct import MAX_GAMEPAD_BYTES
from retarget.teleop.sources.keys import MAX_KEY_BYTES, TerminalKeys


def test_a_gamepad_that_never_runs_dry_does_not_stall_a_poll() -> None:
    source = GamepadSource(retarget.load_hand("human"), "/dev/zero")
    source.open(0.0)
    try:
        for k in range(3):
            start = time.perf_counter()
            frame = source.poll(0.01 * (k + 1))
            assert time.perf_counter() - start < 0.5
            assert frame is not None and np.isfinite(frame.q).all()
    finally:
        source.close()
    assert MAX_GAMEPAD_BYTES <= 65536


def test_gamepad_junk_events_never_raise(tmp_path) -> None:
    """Random bytes as joystick events: axes and buttons of any number and value."""
    junk = tmp_path / "js"
    junk.write_bytes(np.random.default_rng(13).integers(0, 256, 8 * 5000, dtype=np.uint8).tobytes())
    source = GamepadSource(retarget.load_hand("human"), str(junk))
    source.open(0.0)
    try:
        for k in range(1, 30):
            frame = source.poll(0.01 * k)
            assert frame is not None and np.isfinite(frame.q).all()
    finally:
        source.close()


def test_an_endless_stdin_does_not_stall_the_keyboard() -> None:
    fd = os.open("/dev/zero", os.O_RDONLY)
    try:
        keys = TerminalKeys(fd)
        source = KeyboardSource(retarget.load_hand("human"), keys)
        source.open(0.0)
        start = time.perf_counter()
        assert len(keys.read()) <= MAX_KEY_BYTES
        assert source.poll(0.01) is not None
        assert time.perf_counter() - start < 0.5
        source.close()
    finally:
        os.close(fd)
