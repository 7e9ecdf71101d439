"""A source that raises never kills the live loop (issue 13): the failure is counted and
warned about, the source is restarted once, a second failure (or a failed restart) marks it
dead, the watchdog takes the robot to its safe pose, and the run ends cleanly there with its
recordings closed and loadable. Real runs at 200 Hz with short watchdog times (about a
second each)."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

import retarget
from retarget.io.recorder import stats_path
from retarget.io.recording import read_recording
from retarget.teleop.loop import TeleopLoop
from retarget.teleop.safety import SafetyConfig
from retarget.teleop.sinks import CallbackSink, Command, RecordingSink
from retarget.teleop.sources import Frame, Source

FAST_WATCHDOG = SafetyConfig(stale_after=0.05, safe_after=0.1, safe_speed=1.0)


@pytest.fixture(scope="module")
def sdh8_mapping() -> retarget.mappings.base.Mapping:
    return retarget.mapping("human", "sdh8")


class Flaky(Source):
    """A fresh grasp frame at every poll; the polls numbered in ``fail_at`` raise ``error``
    (counted from 1, across restarts); ``fail_open`` makes every open after the first raise."""

    name = "flaky"

    def __init__(
        self,
        q: np.ndarray,
        fail_at: set[int],
        error: Exception | None = None,
        fail_open: bool = False,
        fail_close: bool = False,
    ) -> None:
        super().__init__()
        self.q = q
        self.fail_at = fail_at
        self.error = error if error is not None else RuntimeError("device went away")
        self.fail_open = fail_open
        self.fail_close = fail_close
        self.polls = 0
        self.opens = 0
        self.closes = 0

    def open(self, now: float) -> None:
        self.opens += 1
        if self.fail_open and self.opens > 1:
            raise OSError("no such device")

    def poll(self, now: float) -> Frame | None:
        self.polls += 1
        if self.polls in self.fail_at:
            raise self.error
        self.frames += 1
        return Frame(self.q.copy(), now)

    def close(self) -> None:
        self.closes += 1
        if self.fail_close:
            raise ValueError("close failed too")


def grasp(mapping: retarget.mappings.base.Mapping) -> np.ndarray:
    human = mapping.master
    return np.clip(np.asarray(human.origin) + 0.4, human.lower, human.upper)


def run(
    mapping: retarget.mappings.base.Mapping, source: Source, tmp_path, duration: float = 5.0
) -> tuple[retarget.teleop.LoopStats, list[Command], io.StringIO]:
    commands: list[Command] = []
    status = io.StringIO()
    recording = RecordingSink(tmp_path / "run.csv", mapping.slave.joint_names)
    loop = TeleopLoop(
        mapping,
        source,
        [CallbackSink(commands.append), recording],
        rate=200.0,
        safety=FAST_WATCHDOG,
        status=status,
        status_period=0.05,
    )
    stats = loop.run(duration=duration, handle_signals=False)
    return stats, commands, status


@pytest.mark.parametrize(
    "error",
    [RuntimeError("device went away"), KeyError("q"), ZeroDivisionError("x"), MemoryError()],
    ids=lambda e: type(e).__name__,
)
def test_one_failure_is_counted_and_the_source_restarted(sdh8_mapping, tmp_path, error) -> None:
    source = Flaky(grasp(sdh8_mapping), fail_at={20}, error=error)
    stats, commands, status = run(sdh8_mapping, source, tmp_path, duration=0.5)
    assert stats.stopped_by == "duration"
    assert stats.source_errors == {"source": 1}
    assert stats.source_restarts == {"source": 1} and stats.dead_sources == []
    assert source.opens == 2 and source.closes == 2  # closed for the restart, and at the end
    assert any("restarted" in w and type(error).__name__ in w for w in stats.warnings)
    assert "warning: source 'flaky' failed" in status.getvalue()
    assert commands[-1].state == "live"  # frames came again
    saved = json.loads(stats_path(tmp_path / "run.csv").read_text())
    assert saved["source_errors"] == {"source": 1}


def test_a_second_failure_marks_it_dead_and_the_run_ends_at_the_safe_pose(
    sdh8_mapping, tmp_path
) -> None:
    source = Flaky(grasp(sdh8_mapping), fail_at=set(range(20, 10**6)), fail_close=True)
    stats, commands, status = run(sdh8_mapping, source, tmp_path)
    assert stats.stopped_by == "source failed"
    assert stats.source_errors == {"source": 2} and stats.dead_sources == ["source"]
    assert source.polls == 20 + 1  # polled once after the restart, never after it died
    assert any("dead" in w for w in stats.warnings)
    states = [c.state for c in commands]
    assert states[:19] == ["live"] * 19 and "hold" in states and states[-1] == "safe"
    safe = sdh8_mapping.slave.origin
    np.testing.assert_allclose(commands[-1].q, safe, atol=1e-9)  # ends at the safe pose
    assert stats.elapsed < 3.0
    # the recording was closed: it loads, with every tick, and its statistics were saved
    recording = read_recording(tmp_path / "run.csv")
    assert len(recording.q) == len(commands)
    np.testing.assert_allclose(recording.q[-1], safe, atol=1e-6)
    saved = json.loads(stats_path(tmp_path / "run.csv").read_text())
    assert saved["stopped_by"] == "source failed" and saved["dead_sources"] == ["source"]
    assert "warning:" in status.getvalue()


def test_a_restart_that_fails_marks_it_dead_at_once(sdh8_mapping, tmp_path) -> None:
    source = Flaky(grasp(sdh8_mapping), fail_at={10}, fail_open=True)
    stats, commands, _ = run(sdh8_mapping, source, tmp_path)
    assert stats.stopped_by == "source failed" and stats.dead_sources == ["source"]
    assert stats.source_errors == {"source": 1} and stats.source_restarts == {}
    assert any("could not be restarted" in w and "OSError" in w for w in stats.warnings)
    assert commands[-1].state == "safe"


class NotAFrame(Source):
    """A broken custom source: its poll returns a tuple."""

    name = "broken"

    def poll(self, now: float) -> Frame | None:
        return (1, 2)  # type: ignore[return-value]


def test_a_source_that_returns_garbage_is_a_failing_source(sdh8_mapping, tmp_path) -> None:
    stats, _, _ = run(sdh8_mapping, NotAFrame(), tmp_path)
    assert stats.stopped_by == "source failed" and stats.source_errors == {"source": 2}
    assert any("not a Frame" in w for w in stats.warnings)


def test_a_failing_pose_source_holds_the_arm_and_the_hand_goes_on(tmp_path) -> None:
    from retarget.arm.follower import ArmFollower
    from retarget.teleop.sources import SyntheticPoseSource

    class FlakyPoses(SyntheticPoseSource):
        name = "flaky-poses"

        def __init__(self) -> None:
            super().__init__(radius=0.02, period=1.0)
            self.polls = 0
            self.failed_at: float | None = None

        def poll(self, now: float) -> Frame | None:
            self.polls += 1
            if self.polls >= 30:
                self.failed_at = now if self.failed_at is None else self.failed_at
                raise BrokenPipeError("tracker gone")
            return super().poll(now)

    m = retarget.mapping("human", "sdh8")
    follower = ArmFollower("ur5", m.slave, dt=0.005)
    commands: list[Command] = []
    hand = Flaky(grasp(m), fail_at=set())
    poses = FlakyPoses()
    loop = TeleopLoop(
        m,
        hand,
        [CallbackSink(commands.append)],
        rate=200.0,
        safety=FAST_WATCHDOG,
        arm=follower,
        pose_source=poses,
    )
    stats = loop.run(duration=0.8, handle_signals=False)
    assert stats.stopped_by == "duration"  # the operator's hand is still live
    assert stats.source_errors == {"pose_source": 2} and stats.dead_sources == ["pose_source"]
    assert commands[-1].state == "live"
    assert poses.failed_at is not None
    # held since the tracker died (once its last pose went stale)
    held = [c.q_arm for c in commands if c.stamp > poses.failed_at + 0.1]
    assert len(held) > 5
    np.testing.assert_array_equal(np.array(held), np.tile(held[-1], (len(held), 1)))


class OddFrames(Source):
    """A custom source whose frames hold strings, a huge int, ragged lists and odd stamps."""

    name = "odd"

    def __init__(self, good: np.ndarray) -> None:
        super().__init__()
        self.good = good
        self.k = 0

    def poll(self, now: float) -> Frame | None:
        self.k += 1
        odd = [["a"] * 23, [10**400] * 23, [[1, 2], [3]], None, {"q": 1}]
        if self.k % 2:
            return Frame(odd[self.k // 2 % len(odd)], now)  # type: ignore[arg-type]
        stamp = [now, float("nan"), "yesterday", None][self.k // 2 % 4]
        return Frame(self.good, stamp)  # type: ignore[arg-type]


def test_odd_frames_are_rejected_by_the_guard_not_raised(sdh8_mapping, tmp_path) -> None:
    stats, commands, _ = run(sdh8_mapping, OddFrames(grasp(sdh8_mapping)), tmp_path, 0.3)
    assert stats.stopped_by == "duration" and stats.source_errors == {}
    assert stats.rejected["shape"] > 10  # every odd frame, counted
    assert commands[-1].state == "live"  # the good frames (whatever their stamps) drive it
    assert stats.latency.count > 0 and np.isfinite(stats.latency.max)
