"""A source that raises during the guided calibration ends it with one CalibrationError naming
the source (issue 13), not a traceback; the source is closed."""

from __future__ import annotations

import pytest

import retarget
from retarget.errors import CalibrationError
from retarget.teleop.guided import capture_poses
from retarget.teleop.sources import Frame, Source


class Exploding(Source):
    name = "exploding"

    def __init__(self) -> None:
        super().__init__()
        self.closed = False

    def poll(self, now: float) -> Frame | None:
        raise ZeroDivisionError("the device divided by zero\nand said so on two lines")

    def close(self) -> None:
        self.closed = True


def test_a_failing_source_is_one_calibration_error() -> None:
    clock = [0.0]

    def sleep(seconds: float) -> None:
        clock[0] += seconds

    source = Exploding()
    with pytest.raises(CalibrationError) as info:
        capture_poses(
            source,
            retarget.load_hand("human"),
            prompt=lambda _: None,
            countdown=1,
            clock=lambda: clock[0],
            sleep=sleep,
            wall=lambda: clock[0],
        )
    text = str(info.value)
    assert "the exploding source failed (ZeroDivisionError: the device divided" in text
    assert "\n" not in text
    assert source.closed
