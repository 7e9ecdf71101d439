"""Playback timing of a recording in the viewer: frame times, the looping schedule, and
showing frames on it in real time."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def playback_times(frames: int, times: ArrayLike | None, rate_hz: float) -> FloatArray:
    """Frame times [s] from 0: the recording's own (shifted to start at 0) or ``k / rate_hz``."""
    if times is None:
        return np.arange(frames) / rate_hz
    stamps = np.asarray(times, dtype=float)
    return stamps - stamps[0]


def loop_schedule(stamps: FloatArray, loops: int | None) -> Iterator[tuple[int, float]]:
    """(frame index, time from the start [s]) over ``loops`` repetitions (None: forever); one
    repetition lasts the recording plus one mean frame interval, so the loop keeps the rate."""
    period = float(stamps[-1]) + (float(np.mean(np.diff(stamps))) if len(stamps) > 1 else 0.02)
    repetition = 0
    while loops is None or repetition < loops:
        for k, stamp in enumerate(stamps):
            yield k, repetition * period + float(stamp)
        repetition += 1


def play_on_schedule(
    stamps: FloatArray,
    loops: int | None,
    duration: float | None,
    show: Callable[[int], object],
) -> int:
    """Call ``show(k)`` for each frame ``k`` at its time on :func:`loop_schedule` (real time,
    from now), until the schedule or ``duration`` [s] ends. A frame whose successor is
    already due is skipped, so a slow ``show`` never stretches the recording's timing.
    Returns the number of frames shown."""
    schedule = loop_schedule(stamps, loops)
    shown = 0
    start = time.monotonic()
    current = next(schedule, None)
    while current is not None:
        k, offset = current
        if duration is not None and offset >= duration:
            break
        upcoming = next(schedule, None)
        now = time.monotonic() - start
        if upcoming is not None and upcoming[1] <= now:
            current = upcoming  # late: drop this frame to keep the timing
            continue
        if offset > now:
            time.sleep(offset - now)
        show(k)
        shown += 1
        current = upcoming
    return shown
