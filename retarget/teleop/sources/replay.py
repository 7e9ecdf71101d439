"""Replayed sources: a recording of master joints, or of wrist poses, at its own timing.

* :class:`ReplaySource`: a recording (``.csv`` / ``.npz`` of master joints, or a device text
  file read through a device layout, :func:`load_replay`) at its own timing scaled by
  ``speed``, or one frame per poll (``speed = 0``);
* :class:`PoseReplaySource`: wrist poses (:class:`retarget.io.poses.PoseStream`), timed the
  same way.
"""

from __future__ import annotations

import math
import sys
from abc import abstractmethod
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from retarget.errors import RecordingError, SourceError, TeleopError
from retarget.io.bags import INPUT_TOPIC, is_bag, read_bag
from retarget.io.poses import PoseStream
from retarget.io.recorder import read_recording_tolerant
from retarget.io.recording import Recording
from retarget.teleop.devices.layouts import DeviceLayout, layout_names, read_device_text
from retarget.teleop.sources.base import FloatArray, Frame, Source

if TYPE_CHECKING:
    from retarget.model.hand import Hand


def recording_columns(recording: Recording, master: Hand) -> FloatArray:
    """The recording's values in ``master``'s joint order, (T, n); non-finite values are
    kept (the loop rejects those frames)."""
    names = list(recording.joint_names)
    if sorted(names) != sorted(master.joint_names):
        recording.for_hand(master)  # raises, naming missing and unknown joints
    return np.asarray(recording.q[:, [names.index(j) for j in master.joint_names]], dtype=float)


class _TimedReplay(Source):
    """Replays frames at times ``time`` (T,) [s]: at their own timing times ``speed`` (from
    :meth:`open`), or one frame per poll when ``speed`` is 0. ``loop`` restarts at the end."""

    def __init__(self, time_s: FloatArray, speed: float, loop: bool, what: str) -> None:
        super().__init__()
        if not (math.isfinite(speed) and speed >= 0):
            raise TeleopError(f"replay speed must be >= 0 (0 = as fast as possible), got {speed}")
        if len(time_s) == 0:
            raise SourceError(f"{what}: nothing to replay (no frames)")
        self.time = np.asarray(time_s, dtype=float) - float(time_s[0])
        self.speed = speed
        self.loop = loop
        self._start = 0.0
        self._index = -1
        self._offset = 0.0

    def open(self, now: float) -> None:
        self._start = now
        self._index = -1
        self._offset = 0.0

    @abstractmethod
    def _frame(self, index: int, stamp: float) -> Frame:
        """The frame at ``index`` with ``stamp``."""

    def poll(self, now: float) -> Frame | None:
        if self.finished:
            return None
        last = len(self.time) - 1
        if self.speed == 0:
            index = self._index + 1
            stamp = now
        else:
            elapsed = (now - self._start) * self.speed - self._offset
            if self.loop and elapsed > self.time[-1]:
                step = self.time[1] - self.time[0] if last > 0 else 0.01
                period = self.time[-1] + step
                self.dropped += max(0, last - self._index)
                self._offset += period
                self._index = -1
                elapsed -= period
            index = int(np.searchsorted(self.time, elapsed, side="right")) - 1
            if index <= self._index:
                return None
            self.dropped += index - self._index - 1
            stamp = self._start + (self.time[index] + self._offset) / self.speed
        self._index = index
        if index == last:
            if not self.loop:
                self.finished = True
            elif self.speed == 0:
                self._index = -1
        self.frames += 1
        return self._frame(index, stamp)


class ReplaySource(_TimedReplay):
    """Replay a recording of master joint values: at its own timing times ``speed``, or one
    frame per poll when ``speed`` is 0 (as fast as the loop runs); ``loop`` restarts at the
    end. Recordings without a time column play at ``rate`` [Hz]."""

    name = "replay"

    def __init__(
        self,
        recording: Recording,
        master: Hand,
        speed: float = 1.0,
        loop: bool = False,
        rate: float = 100.0,
    ) -> None:
        q = recording_columns(recording, master)
        t = recording.time if recording.time is not None else np.arange(len(q)) / rate
        super().__init__(np.asarray(t, dtype=float), speed, loop, recording.source)
        self.q = q

    def _frame(self, index: int, stamp: float) -> Frame:
        return Frame(self.q[index], stamp)


class PoseReplaySource(_TimedReplay):
    """Replay wrist poses (a :class:`retarget.io.poses.PoseStream`, e.g. read from a wrist-pose
    CSV) as frames carrying only ``wrist`` = ``T_tracker_wrist``; timing as
    :class:`ReplaySource`."""

    name = "pose-replay"

    def __init__(self, poses: PoseStream, speed: float = 1.0, loop: bool = False) -> None:
        super().__init__(poses.time, speed, loop, poses.source)
        self.matrices = poses.matrices()

    def _frame(self, index: int, stamp: float) -> Frame:
        return Frame(np.zeros(0), stamp, self.matrices[index])


def load_replay(
    path: str | Path,
    master: Hand,
    layout: DeviceLayout | None = None,
) -> Recording:
    """A recording to replay: ``.csv`` / ``.npz`` master joints (a recording cut short by a
    crash is read up to its last complete line), a ROS 2 bag (``.mcap``: its only
    ``sensor_msgs/msg/JointState`` topic, or the operator's topic of a ``teleop --record``
    bag, read up to its last whole chunk), or a device text file read with ``layout``."""
    path = Path(path)
    if is_bag(path):
        recording = read_bag(path, prefer=INPUT_TOPIC, flag="a bag with one JointState topic")
        if recording.notice:
            print(f"note: {recording.notice}", file=sys.stderr)
        return recording
    if path.suffix.lower() in (".csv", ".npz"):
        recording, report = read_recording_tolerant(path)
        if report.truncated or report.from_journal:
            print(f"note: {path}: {report.describe()}", file=sys.stderr)
        return recording
    if layout is None:
        raise RecordingError(
            f"{path}: a device text recording needs --layout NAME (layouts: "
            f"{', '.join(layout_names())}); recordings of joint values are .csv or .npz"
        )
    device = read_device_text(path, layout)
    q = layout.mapper(master)(device.values)
    return Recording(q=q, joint_names=master.joint_names, time=device.time, source=str(path))
