"""The rate-controlled teleoperation loop: source -> input guard -> mapping -> safety -> sinks.

Every tick (default 100 Hz) :class:`TeleopLoop` polls its source for the newest frame,
rejects bad frames (:class:`~retarget.teleop.safety.InputGuard`; a hand tracker's keypoint
frame is first checked for its hand, confidence and side, then the master is fitted to its
keypoints), optionally filters, maps the
master frame to the slave with a :class:`~retarget.mappings.base.Mapping`, makes the result
safe (:class:`~retarget.teleop.safety.Safety`: limits, velocity, watchdog), optionally moves
an arm after a tracked wrist (:class:`retarget.arm.follower.ArmFollower`), and hands the resulting
:class:`~retarget.teleop.sinks.base.Command` to every sink.

Timing: ticks are scheduled on ``time.perf_counter`` (sleep, then a short spin for the last
``spin`` seconds); while a run lasts, the interpreter hands the GIL between threads at least
every quarter period (:func:`shorten_switch_interval`; restored at the end), so that a
recorder's or viewer's thread cannot hold a tick up for the default 5 ms; a tick that starts more than one period late is counted as an overrun and
the schedule restarts from now (no bursts of catch-up ticks). Frame stamps and command stamps
are wall-clock seconds (``time.time()``, taken once at the start and advanced with
``perf_counter``); latency is the command's stamp minus the stamp of the frame it came from,
counted for every tick that used a new good frame.

:meth:`TeleopLoop.run` stops after ``duration`` [s] or ``max_steps``, when the source is
finished (a replay at its end, ``x`` on the keyboard), on :meth:`TeleopLoop.stop`, or on
SIGINT / SIGTERM (when run from the main thread); in every case it closes the sources and
closes the sinks with the statistics (a recording sink flushes and saves them; sinks that
save statistics close last). A run that fails before its first tick discards the
recordings instead (no partial file). A sink's non-fatal problems (a viewer whose server went
away) are collected as ``warnings`` in the statistics and never stop the loop.

A source that raises (any :class:`Exception`, or a poll that returns something other than a
:class:`~retarget.teleop.sources.base.Frame`) never ends the run: the failure is counted
(``source_errors``, by role: ``source`` or ``pose_source``) and becomes a warning, the source
is closed and opened again once (``source_restarts``); if the restart fails, or the source
fails again later, it is dead (``dead_sources``): it is closed and never polled again. A
dead operator source delivers no frames, so the watchdog holds the command and then moves it
to the safe pose; once it is there the run stops (``stopped_by`` = ``"source failed"``),
closing the sinks as any run does. A dead pose source leaves the arm held where it is while
the hand goes on.

No non-finite value reaches a sink: a NaN/Inf input frame is rejected by the input guard, a
NaN/Inf mapping result or arm step is counted (``mapping_non_finite``, ``arm_non_finite``) and
not followed, and a last check before the sinks holds the previous command
(``command_non_finite``). Wrist poses pass the guard's workspace and jump checks
(:meth:`~retarget.teleop.safety.InputGuard.check_wrist`).

The loop calls only what its collaborators declare: :class:`~retarget.teleop.sources.base.Source`
(``open``, ``poll``, ``close``, ``counters``, ``finished``, ``status_text``),
:class:`~retarget.teleop.sinks.base.Sink` (``send``, ``close``, ``discard``,
``take_warnings``, ``saves_stats``), :class:`~retarget.teleop.safety.InputGuard` and
:class:`~retarget.teleop.safety.Safety` (``check``, ``check_wrist``, ``step``,
``count_rejection``, ``at_safe_pose`` and their counters),
:class:`~retarget.arm.follower.ArmFollower` (``step``, ``hold``),
:class:`~retarget.teleop.contacts.ContactMonitor` (``sample``). Statistics:
:mod:`retarget.teleop.stats`. Two sides on one clock: :mod:`retarget.teleop.bimanual` (it
starts, steps and finishes two loops with one shared start: :meth:`TeleopLoop._start`'s
``clock`` and :meth:`TeleopLoop._timed_step`).
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, TextIO

import numpy as np
from numpy.typing import NDArray

from retarget.errors import TeleopError
from retarget.teleop.contacts import ContactMonitor
from retarget.teleop.filters import Filter
from retarget.teleop.keep_apart import CollisionGuard, avoids_collisions
from retarget.teleop.safety import InputGuard, Safety, SafetyConfig
from retarget.teleop.sinks.base import Command, Sink
from retarget.teleop.sources.base import Frame, Source
from retarget.teleop.stats import LoopStats
from retarget.transforms import inverse_transform

if TYPE_CHECKING:
    from retarget.arm.follower import ArmFollower
    from retarget.mappings.base import Mapping

FloatArray = NDArray[np.float64]
FILTER_TARGETS = ("subspace", "joints")
#: after a rejected wrist pose the arm moves at the safe speed until the palm is this close
#: to its target [m] and [rad]
CAUGHT_UP_M = 0.01
CAUGHT_UP_RAD = 0.05
#: the longest text of a source's exception kept in a warning [characters]
MAX_ERROR_CHARS = 300
#: why a run stops when its operator source died and the command reached the safe pose
STOPPED_SOURCE_FAILED = "source failed"


@dataclass
class _Supervision:
    """How one source of a run fares: ``role`` (``source`` or ``pose_source``), whether it
    was restarted once already, whether it is dead (never polled again)."""

    role: str
    restarted: bool = False
    dead: bool = False


def _finite_stamp(stamp: object) -> float | None:
    """A frame's stamp [s] for the latency, or None when it is not a finite number."""
    if isinstance(stamp, (int, float)) and not isinstance(stamp, bool) and math.isfinite(stamp):
        return float(stamp)
    return None


def _describe(exc: BaseException) -> str:
    """``Type: message`` of an exception, on one line, at most :data:`MAX_ERROR_CHARS`."""
    text = " ".join(f"{type(exc).__name__}: {exc}".split())
    return text if len(text) <= MAX_ERROR_CHARS else text[: MAX_ERROR_CHARS - 3] + "..."


@dataclass
class _Held:
    """What one run holds until it finishes: the signal handlers it replaced, how to leave
    real-time scheduling, the interpreter's thread switch interval it replaced, and the
    sources it opened (closed at the end, in this order)."""

    previous: dict[signal.Signals, Any] = field(default_factory=dict)
    restore: Callable[[], None] | None = None
    opened: list[Source] = field(default_factory=list)
    switch_interval: float | None = None


class TeleopLoop:
    """The live loop (module docstring).

    ``mapping``: master -> slave (any method); ``source``: master frames; ``sinks``: command
    consumers; ``rate`` [Hz]; ``safety``: :class:`SafetyConfig` (default settings if None);
    ``filter`` (None: off) on the master's subspace coordinates (``filter_on="subspace"``) or
    on the slave joint targets (``"joints"``); ``arm`` + ``pose_source``: an
    :class:`~retarget.arm.follower.ArmFollower` whose palm follows the wrist poses (from
    ``pose_source``, or from the frames' ``wrist`` when ``pose_source`` is None), held while
    the poses are stale; ``status``: a stream for the live status line (None: silent),
    refreshed every ``status_period`` [s]; ``start``: the slave's assumed starting pose
    (default: the safe pose); ``priority`` (1..99, None: off): run the loop's thread with
    the real-time policy SCHED_FIFO at this priority (Linux; needs root, CAP_SYS_NICE or an
    rtprio limit), so that other processes on a busy machine cannot delay its ticks; the
    previous policy is restored when the run ends. ``base``: ``T_world_base`` (4, 4) [m],
    where the arm's base stands in the frame of the wrist poses (None: the same frame); the
    arm follows ``inv(T_world_base) @ T_world_wrist`` (two arms of a two-hand session stand
    apart, :mod:`retarget.teleop.bimanual`). Commands keep the pose as it arrived.
    ``contact_rate`` [Hz] (None or 0: off): sample the slave's contact measures (deepest
    self-penetration, pinch gap) of the issued commands about this often
    (:class:`~retarget.teleop.contacts.ContactMonitor`), into ``stats.contacts``.
    """

    def __init__(
        self,
        mapping: Mapping,
        source: Source,
        sinks: Sequence[Sink] = (),
        rate: float = 100.0,
        safety: SafetyConfig | None = None,
        filter: Filter | None = None,
        filter_on: str = "subspace",
        arm: ArmFollower | None = None,
        pose_source: Source | None = None,
        status: TextIO | None = None,
        status_period: float = 0.5,
        start: Sequence[float] | None = None,
        spin: float = 0.0003,
        priority: int | None = None,
        base: Sequence[Sequence[float]] | None = None,
        contact_rate: float | None = None,
    ) -> None:
        if not (math.isfinite(rate) and 0 < rate <= 20000):
            raise TeleopError(f"rate must be in (0, 20000] Hz, got {rate}")
        if filter_on not in FILTER_TARGETS:
            raise TeleopError(
                f"filter target {filter_on!r} unknown; targets: {', '.join(FILTER_TARGETS)}"
            )
        if priority is not None and not 1 <= priority <= 99:
            raise TeleopError(f"real-time priority must be 1..99, got {priority}")
        self.priority = priority
        self.base = None if base is None else np.asarray(base, dtype=float)
        if self.base is not None and (
            self.base.shape != (4, 4) or not np.isfinite(self.base).all()
        ):
            raise TeleopError(f"the arm's base must be a finite 4x4 transform, got {base!r}")
        self._base_inv = None if self.base is None else inverse_transform(self.base)
        self.mapping = mapping
        self.master = mapping.master
        self.slave = mapping.slave
        self.source = source
        self.sinks = list(sinks)
        self.rate = float(rate)
        self.period = 1.0 / self.rate
        self.config = safety if safety is not None else SafetyConfig()
        self.guard = InputGuard(
            self.master,
            self.config.input_margin,
            workspace=self.config.wrist_workspace,
            jump=self.config.wrist_jump,
            min_confidence=self.config.min_confidence,
        )
        self._fit_warned = False
        self.safety = Safety(self.slave, self.config, start)
        #: keeps commands out of self-collision between collision-free targets (on when the
        #: mapping avoids collisions: :mod:`retarget.teleop.keep_apart`)
        guard = CollisionGuard(self.slave) if avoids_collisions(mapping) else None
        self.collision_guard = guard if guard is not None and guard.active else None
        #: commands the guard moved before it failed and was switched off (0: it did not)
        self._kept_apart_before_failure = 0
        self._last_command: FloatArray = self.safety.command.copy()
        self._recovering = False
        self._caught_up_counts = False
        self._wrist_rejected = False
        self.filter = filter
        self.filter_on = filter_on
        self.arm = arm
        self.pose_source = pose_source
        self.status = status
        self.status_period = status_period
        self.spin = spin
        sub = self.master.subspace
        self._shift = np.asarray(sub.projection * sub.delta_star, dtype=float)
        self._stop = threading.Event()
        self.stats = LoopStats(rate=self.rate)
        self.contacts = (
            ContactMonitor(self.slave, self.rate, contact_rate) if contact_rate else None
        )
        self.stats.contacts = self.contacts.stats if self.contacts is not None else None
        self.stats.setup = self._setup_summary()
        self._last_good: float | None = None
        #: the mapping's own output of the last good frame (None: none, or joint-filtered):
        #: a command equal to it is clear by the mapping's avoidance, not checked again
        self._vouched: FloatArray | None = None
        self._last_pose: float | None = None
        self._wrist: FloatArray | None = None
        self._q_master: FloatArray | None = None
        self._t_master: FloatArray | None = None
        self._q_arm: FloatArray | None = None if arm is None else arm.q_arm
        self._perf0 = 0.0
        self._wall0 = 0.0
        self._supervision = {role: _Supervision(role) for role in ("source", "pose_source")}

    def _setup_summary(self) -> dict[str, Any]:
        """What the statistics record of the set-up (hands, method, source, arm, filter,
        safety settings, real-time priority)."""
        return {
            "master": self.master.name,
            "slave": self.slave.name,
            "method": self.mapping.method,
            "source": self.source.name,
            "pose_source": self.pose_source.name if self.pose_source is not None else None,
            "arm": self.arm.arm.name if self.arm is not None else None,
            "filter": type(self.filter).__name__ if self.filter is not None else None,
            "filter_on": self.filter_on if self.filter is not None else None,
            "safety": {
                k: v for k, v in vars(self.config).items() if k != "safe_pose" or v is not None
            },
            "priority": self.priority,
            "base": self.base.tolist() if self.base is not None else None,
        }

    # ------------------------------------------------------------------ clocks
    def wall(self, perf: float | None = None) -> float:
        """Wall-clock seconds (time.time() scale) for a ``perf_counter`` reading."""
        p = time.perf_counter() if perf is None else perf
        return self._wall0 + (p - self._perf0)

    def stop(self) -> None:
        """Ask the loop to stop after the current tick (thread- and signal-safe)."""
        self._stop.set()

    # ------------------------------------------------------------------ one tick
    def step(self, t: float) -> Command:
        """One tick at loop time ``t`` [s since start]: take the inputs, make the command safe,
        step the arm, check the command and hand it to the sinks; returns what was sent."""
        self._wrist_rejected = False
        target, fresh_stamp = self._take_inputs(t, self._wall0 + t)
        command = self.safety.step(target, t, self._last_good)
        if self.collision_guard is not None:
            vouched = self._vouched
            if vouched is not None and np.array_equal(command, vouched):
                self.collision_guard.vouched()
            else:
                command = self._kept_apart(command)
        if self._arm_follows(t):
            self._step_arm(command)
        out = self._issue(self._checked(command), t, fresh_stamp)
        if self.contacts is not None:
            self.contacts.sample(out.q)
        return out

    def _kept_apart(self, command: FloatArray) -> FloatArray:
        """``command`` moved out of the slave's self-collision by the guard (module
        :mod:`retarget.teleop.keep_apart`), within the velocity reach; a guard that fails
        (any exception) is switched off with a warning and the command is kept as it is."""
        assert self.collision_guard is not None
        try:
            apart = self.collision_guard.apart(command)
        except Exception as exc:  # the guard must never end the run (it only adds safety)
            self._kept_apart_before_failure = self.collision_guard.moved
            self.collision_guard = None
            text = " ".join(f"{type(exc).__name__}: {exc}".split())[:200]
            self._warn(f"collision guard failed and is off for this run: {text}")
            return command
        return command if apart is None else self.safety.replace_command(apart)

    def _take_inputs(self, t: float, wall: float) -> tuple[FloatArray | None, float | None]:
        """Poll the source (and the pose source) at wall time ``wall`` [s]; returns the mapped
        target of a new frame that passed the guard (None without one) and the frame's stamp
        when its target is good (for the latency). Wrist poses are taken on the way (a
        frame's own ``wrist`` only when the guard accepted the frame)."""
        frame = self._poll(self.source, "source", wall)
        target: FloatArray | None = None
        fresh_stamp: float | None = None
        if frame is not None:
            q = self._master_values(frame)
            if q is not None:
                target, fresh_stamp = self._map_frame(q, _finite_stamp(frame.stamp), t)
                # only a frame the guard accepted moves the arm (not one of the other hand)
                if frame.wrist is not None and self.pose_source is None:
                    self._take_wrist(frame.wrist, t)
        if self.pose_source is not None:
            pose = self._poll(self.pose_source, "pose_source", wall)
            if pose is not None and pose.wrist is not None:
                self._take_wrist(pose.wrist, t)
        return target, fresh_stamp

    def _master_values(self, frame: Frame) -> FloatArray | None:
        """The master's joint values of ``frame`` if it passes the guard, else None (counted):
        a joint frame's ``q``; for a hand tracker's keypoint frame whose hand, confidence and
        side pass (:meth:`~retarget.teleop.safety.InputGuard.check_tracked`), the keypoints
        fitted to the master by the mapping's own fit
        (:attr:`~retarget.mappings.base.Mapping.keypoint_fit`, warm-started frame to frame)."""
        q = self.guard.frame_joints(frame, self._fit_keypoints)
        if self.guard.fit_error is not None and not self._fit_warned:
            self._fit_warned = True
            self._warn(f"keypoint frames rejected: {self.guard.fit_error}")
        return q

    def _fit_keypoints(self, points: FloatArray) -> FloatArray:
        """MediaPipe keypoints (21, 3) [m] fitted to the master by the mapping's own fit."""
        return self.mapping.keypoint_fit.fit_frame(points)

    def _poll(self, source: Source, role: str, wall: float) -> Frame | None:
        """Poll ``source`` (its ``role``: ``source`` or ``pose_source``) at wall time
        ``wall`` [s]; a dead source gives None, a failing one is handled by
        :meth:`_source_failed` (module docstring) and gives None."""
        supervision = self._supervision[role]
        if supervision.dead:
            return None
        try:
            frame = source.poll(wall)
            if frame is not None and not isinstance(frame, Frame):
                raise TypeError(f"poll returned a {type(frame).__name__}, not a Frame")
        except Exception as exc:  # a source must never end the run (module docstring)
            self._source_failed(source, supervision, exc, wall)
            return None
        return frame

    def _source_failed(
        self, source: Source, supervision: _Supervision, exc: Exception, wall: float
    ) -> None:
        """Count a failure, warn, and restart the source once; a second failure, or a
        restart that fails, marks it dead (closed, never polled again)."""
        role = supervision.role
        stats = self.stats
        stats.source_errors[role] = stats.source_errors.get(role, 0) + 1
        what = f"{role.replace('_', ' ')} {source.name!r} failed ({_describe(exc)})"
        then = (
            "the watchdog holds the command, moves it to the safe pose and the run ends there"
            if role == "source"
            else "the arm holds where it is"
        )
        with contextlib.suppress(Exception):  # a failing source may fail to close too
            source.close()
        if supervision.restarted:
            self._mark_dead(supervision, f"{what} again; it is dead: {then}")
            return
        supervision.restarted = True
        try:
            source.open(wall)
        except Exception as again:
            with contextlib.suppress(Exception):
                source.close()
            self._mark_dead(
                supervision,
                f"{what} and could not be restarted ({_describe(again)}); it is dead: {then}",
            )
            return
        stats.source_restarts[role] = stats.source_restarts.get(role, 0) + 1
        self._warn(f"{what}; restarted it (once: another failure makes it dead)")

    def _mark_dead(self, supervision: _Supervision, text: str) -> None:
        supervision.dead = True
        self.stats.dead_sources.append(supervision.role)
        self._warn(text)

    def _map_frame(
        self, q: FloatArray, stamp: float | None, t: float
    ) -> tuple[FloatArray, float | None]:
        """Filter (optionally) and map a guarded master frame ``q``; returns the slave target
        and ``stamp`` (None: no latency is counted) if the target is good, else the bad target
        and None (Safety.step counts a non-finite target and does not follow it)."""
        if self.filter is not None and self.filter_on == "subspace":
            q = self._filter_master(q, t)
        result = self.mapping.map(q)
        self.stats.mapping_clamps += result.clamped
        target = np.asarray(result.q, dtype=float)
        if target.shape != (self.slave.n,) or not np.isfinite(target).all():
            return target, None
        self._vouched = target
        if self.filter is not None and self.filter_on == "joints":
            target = np.clip(self.filter(target, t), self.slave.lower, self.slave.upper)
            self.stats.filter_lag.add(self.filter.lag)
            self._vouched = None  # a filtered pose is not one the mapping made clear
        self._q_master = q
        self._t_master = self.master.subspace.to_subspace(q)
        self._last_good = t
        return target, stamp

    def _filter_master(self, q: FloatArray, t: float) -> FloatArray:
        assert self.filter is not None
        if self.filter_on != "subspace":
            return q
        tm = self.master.subspace.to_subspace(q)
        tf = self.filter(tm, t)
        self.stats.filter_lag.add(self.filter.lag)
        out: FloatArray = q + self._shift @ (tf - tm)
        return out

    def _take_wrist(self, wrist: FloatArray, t: float) -> None:
        """Accept a wrist pose that passes the guard; a rejected one is not followed and
        makes the arm catch up at the safe speed afterwards."""
        pose = self.guard.check_wrist(wrist)
        if pose is None:
            self._recovering = True
            self._caught_up_counts = False
            self._wrist_rejected = True
            return
        self._wrist = pose
        self._last_pose = t
        self._caught_up_counts = self._recovering  # only a pose after the rejection ends it

    def _arm_follows(self, t: float) -> bool:
        """Whether the arm steps at loop time ``t``: there is an arm and a wrist pose, the
        pose is fresh (younger than ``stale_after``) and none was rejected this tick."""
        return (
            self.arm is not None
            and self._wrist is not None
            and self._last_pose is not None
            and t - self._last_pose < self.config.stale_after
            and not self._wrist_rejected
        )

    def _step_arm(self, command: FloatArray) -> None:
        """One arm step toward the wrist; at ``safe_speed`` while recovering from a rejected
        pose (until the palm is within :data:`CAUGHT_UP_M` / :data:`CAUGHT_UP_RAD` of its
        target). A non-finite arm result is counted and the arm held."""
        arm = self.arm
        assert arm is not None and self._wrist is not None
        dt = arm.dt * self.config.safe_speed if self._recovering else None
        wrist = self._wrist if self._base_inv is None else self._base_inv @ self._wrist
        result = arm.step(wrist, command, dt=dt)
        self.stats.arm_steps += 1
        if not np.isfinite(result.q_arm).all():
            self.safety.count_rejection("arm_non_finite")
            held = self._q_arm if self._q_arm is not None else arm.arm.origin
            arm.hold(held, command)  # the IK state back where the arm is, offsets kept
            self._recovering = True
            return
        self._q_arm = result.q_arm
        if (
            self._recovering
            and self._caught_up_counts
            and result.position_error_m < CAUGHT_UP_M
            and result.angle_error_rad < CAUGHT_UP_RAD
        ):
            self._recovering = False

    def _checked(self, command: FloatArray) -> FloatArray:
        """The last line before the sinks: a non-finite command (never produced while Safety
        holds) is counted and replaced by the previous command."""
        if not np.isfinite(command).all():
            self.safety.count_rejection("command_non_finite")
            command = self._last_command.copy()
        self._last_command = command
        return command

    def _issue(self, command: FloatArray, t: float, fresh_stamp: float | None) -> Command:
        """Stamp the command, count its latency (when it came from a new good frame) and send
        it to every sink."""
        issued = self.wall()
        if fresh_stamp is not None:
            self.stats.latency.add(issued - fresh_stamp)
        out = Command(
            q=command,
            t=t,
            stamp=issued,
            q_master=self._q_master,
            t_master=self._t_master,
            state=self.safety.state,
            q_arm=self._q_arm,
            wrist=self._wrist,
        )
        for sink in self.sinks:
            sink.send(out)
        return out

    # ------------------------------------------------------------------ the loop
    def run(
        self,
        duration: float | None = None,
        max_steps: int | None = None,
        handle_signals: bool = True,
        stop_when_finished: bool = True,
    ) -> LoopStats:
        """Run until stopped (module docstring); returns the statistics.

        ``duration`` [s] and ``max_steps`` (None: no limit) end the run; ``handle_signals``:
        SIGINT / SIGTERM stop it (main thread only); ``stop_when_finished``: stop when the
        source is finished. Three steps: :meth:`_start` (checks, signals, real-time, open the
        sources), :func:`tick_until_stopped`, :meth:`_finish` (restore, close the sources,
        close the sinks). If it fails before its first tick (a bad ``duration``, a source that
        cannot open, no real-time permission), the sinks are discarded
        (:meth:`~retarget.teleop.sinks.base.Sink.discard`) instead of closed: no partial
        recording is left behind."""
        held = _Held()
        try:
            self._start(held, duration, max_steps, handle_signals)
            tick_until_stopped(self, duration, max_steps, stop_when_finished)
        except BaseException:
            self._finish(held, failed=True)
            raise
        self._finish(held, failed=False)
        return self.stats

    def _start(
        self,
        held: _Held,
        duration: float | None,
        max_steps: int | None,
        handle_signals: bool,
        clock: tuple[float, float] | None = None,
    ) -> None:
        """Check the run's limits, take over SIGINT / SIGTERM, enter real-time scheduling,
        start the clocks (``clock``: a shared start, (``perf_counter``, ``time.time()``),
        as the two sides of a two-hand loop use) and open the sources (each kept in ``held``
        for :meth:`_finish`)."""
        if duration is not None and not (duration > 0 and math.isfinite(duration)):
            raise TeleopError(f"duration must be a number of seconds > 0, got {duration}")
        if max_steps is not None and max_steps < 0:
            raise TeleopError(f"max_steps must be >= 0, got {max_steps}")
        if handle_signals and threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                held.previous[signum] = signal.signal(signum, self._on_signal)
        self._stop.clear()
        self._supervision = {role: _Supervision(role) for role in ("source", "pose_source")}
        held.restore = self._enter_realtime()
        if clock is None:  # a two-hand loop (a shared clock) sets the interval itself
            held.switch_interval = shorten_switch_interval(self.period)
        self._perf0, self._wall0 = (
            clock if clock is not None else (time.perf_counter(), time.time())
        )
        for src in (self.source, self.pose_source):
            if src is not None:
                src.open(self.wall())
                held.opened.append(src)

    def _ended(self, stop_when_finished: bool) -> str | None:
        """Why the run stops after a tick (None: it goes on): the source finished (with
        ``stop_when_finished``), or it is dead and the command has reached the safe pose."""
        if stop_when_finished and self.source.finished:
            return "source finished"
        if self._supervision["source"].dead and self.safety.at_safe_pose():
            return STOPPED_SOURCE_FAILED
        return None

    def _tick_once(self, tick: float, start: float) -> float:
        """One timed tick started at ``tick`` (``perf_counter``, run started at ``start``);
        returns when it was done."""
        return self._timed_step(tick, start, tick)[1]

    def _timed_step(self, tick: float, start: float, began: float) -> tuple[Command, float]:
        """:meth:`step` for the tick scheduled at ``tick`` (``perf_counter``; the run started
        at ``start``), its work begun at ``began``, counted in the statistics (steps,
        compute, elapsed); returns the command and when it was done."""
        command = self.step(tick - self._perf0)
        done = time.perf_counter()
        stats = self.stats
        stats.compute.add(done - began)
        stats.steps += 1
        stats.elapsed = tick - start
        return command, done

    def _report_status(self, t: float) -> None:
        """Collect the sinks' warnings and refresh the status line (at loop time ``t``)."""
        for sink in self.sinks:
            self._take_warnings(sink)
        if self.status is not None:
            self._collect()
            # a terminal gets one line rewritten in place; a log or pipe gets plain lines
            line = self.status_line(t)
            if _is_terminal(self.status):
                self.status.write("\r" + line)
            else:
                self.status.write(line + "\n")
            self.status.flush()

    def status_line(self, t: float) -> str:
        """The live status line at loop time ``t`` [s]: the statistics' line, then what the
        source shows of itself (:meth:`~retarget.teleop.sources.base.Source.status_text`:
        the keyboard's spread, size and curl)."""
        line = self.stats.status_line(t, self.safety.state)
        try:
            extra = self.source.status_text()
        except Exception:  # the status line never ends a run
            extra = ""
        return f"{line} | {extra}" if extra else line

    def _finish(self, held: _Held, failed: bool) -> None:
        """Leave real-time scheduling, give the signals back, collect the statistics, print
        the last status line, close the sources and then the sinks (discarded when the run
        ``failed`` before its first tick). Every source and sink is closed even if one
        fails; the first failure is raised unless the run itself ``failed``."""
        if held.restore is not None:
            held.restore()
        if held.switch_interval is not None:
            sys.setswitchinterval(held.switch_interval)
        for signum, handler in held.previous.items():
            signal.signal(signum, handler)
        self._collect()
        stats = self.stats
        if self.status is not None and stats.steps:
            start = "\r" if _is_terminal(self.status) else ""
            self.status.write(start + self.status_line(stats.elapsed) + "\n")
            self.status.flush()
        dead = [s for s, sup in self._supervised(held.opened) if sup.dead]
        errors = self._close_sources([src for src in held.opened if src not in dead])
        errors += self._close_sinks(discard=failed and stats.steps == 0)
        if errors and not failed:
            raise errors[0]

    def _supervised(self, sources: Sequence[Source]) -> list[tuple[Source, _Supervision]]:
        """Each of ``sources`` with its supervision record."""
        roles = {id(self.source): "source", id(self.pose_source): "pose_source"}
        return [(src, self._supervision[roles[id(src)]]) for src in sources]

    def _close_sources(self, opened: Sequence[Source]) -> list[Exception]:
        """Close every opened source; returns the failures."""
        errors: list[Exception] = []
        for src in opened:
            try:
                src.close()
            except Exception as exc:  # close everything, report the first failure
                errors.append(exc)
        return errors

    def _close_sinks(self, discard: bool) -> list[Exception]:
        """Close (or ``discard``) every sink, those that save the statistics last so that
        they save every other sink's warnings; returns the failures."""
        errors: list[Exception] = []
        for saving in (False, True):
            summary = self.stats.to_json()
            for sink in self.sinks:
                if sink.saves_stats != saving:
                    continue
                try:
                    if discard:
                        sink.discard()
                    else:
                        sink.close(summary)
                except Exception as exc:
                    errors.append(exc)
                self._take_warnings(sink)
        return errors

    def _take_warnings(self, sink: Sink) -> None:
        """Keep a sink's new warnings in the statistics; show them on the status stream."""
        for text in sink.take_warnings():
            self._warn(text)

    def _warn(self, text: str) -> None:
        """Keep a warning in the statistics and show it on the status stream."""
        self.stats.warnings.append(text)
        if self.status is not None:
            self.status.write(f"\nwarning: {text}\n")
            self.status.flush()

    def _enter_realtime(self) -> Callable[[], None] | None:
        """Switch this thread to SCHED_FIFO; returns how to switch back (None: unchanged)."""
        return enter_realtime(self.priority)

    def _collect(self) -> None:
        s = self.stats
        counters = _counters(self.source, s.source)
        if self.pose_source is not None:
            pose = _counters(self.pose_source, {})
            counters.update({f"pose_{k}": v for k, v in pose.items()})
        s.source = counters
        s.frames = counters.get("frames", 0)
        s.dropped = counters.get("dropped", 0)
        s.rejected = {**self.guard.rejected, **self.safety.rejected}
        s.input_clamps = self.guard.clamped
        s.velocity_clamps = self.safety.velocity_clamped
        guard = self.collision_guard
        s.kept_apart = guard.moved if guard is not None else self._kept_apart_before_failure
        s.limit_clamps = self.safety.limit_clamped
        s.states = dict(self.safety.state_ticks)

    def _on_signal(self, signum: int, _frame: object) -> None:
        self.stats.stopped_by = signal.Signals(signum).name
        self._stop.set()


def enter_realtime(priority: int | None) -> Callable[[], None] | None:
    """Switch this thread to SCHED_FIFO at ``priority`` (None: leave it); returns how to
    switch back (None: unchanged)."""
    if priority is None:
        return None
    if not hasattr(os, "sched_setscheduler"):
        raise TeleopError("real-time priority needs Linux (os.sched_setscheduler)")
    policy = os.sched_getscheduler(0)
    param = os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        raise TeleopError(
            f"real-time priority {priority}: not permitted; run as root, give "
            "python CAP_SYS_NICE, or raise the rtprio limit (ulimit -r)"
        ) from None
    return lambda: os.sched_setscheduler(0, policy, param)


#: the shortest thread switch interval a run sets [s]
MIN_SWITCH_INTERVAL_S = 1e-4


def shorten_switch_interval(period: float) -> float:
    """Make the interpreter hand the GIL between threads at least every quarter ``period``
    [s] (not below :data:`MIN_SWITCH_INTERVAL_S`; never longer than it was); returns the
    interval it replaced. Another thread of the process (the recorder's or bag writer's, a
    viewer's) may otherwise hold the GIL for the default 5 ms when a tick is due: with a
    2 ms period that is a missed tick even under SCHED_FIFO (two hands at 500 Hz recording
    a bag: 48-61 overruns in 5 s at 5 ms, 3-23 at 0.5 ms, interleaved runs on a loaded
    2-core machine)."""
    previous = sys.getswitchinterval()
    sys.setswitchinterval(min(previous, max(period / 4.0, MIN_SWITCH_INTERVAL_S)))
    return previous


class ScheduledStats(Protocol):
    """What :func:`tick_on_schedule` counts in a run's statistics (and
    :func:`requested_stop` reads)."""

    steps: int
    overruns: int
    stopped_by: str


def requested_stop(
    stop: threading.Event, stats: ScheduledStats, max_steps: int | None
) -> str | None:
    """Why a run stops before its next tick (None: it goes on): a stop request (or the
    signal that made it: ``stats.stopped_by``) or ``max_steps`` ticks reached."""
    if stop.is_set():
        return stats.stopped_by or "stop"
    if max_steps is not None and stats.steps >= max_steps:
        return "max_steps"
    return None


@dataclass(frozen=True)
class Schedule:
    """A run's timing: ``period`` [s] between ticks, the last ``spin`` [s] before each tick
    spun rather than slept, the status reported every ``status_period`` [s], and the run's
    ``duration`` [s] (None: until stopped)."""

    period: float
    spin: float
    status_period: float
    duration: float | None


class ScheduledLoop(Protocol):
    """A loop :func:`tick_until_stopped` runs (the one-hand and the two-hand loop)."""

    period: float
    spin: float
    status_period: float
    _stop: threading.Event

    @property
    def stats(self) -> ScheduledStats: ...

    def _tick_once(self, tick: float, start: float) -> float: ...

    def _ended(self, stop_when_finished: bool) -> str | None: ...

    def _report_status(self, t: float) -> None: ...


def tick_until_stopped(
    loop: ScheduledLoop, duration: float | None, max_steps: int | None, stop_when_finished: bool
) -> None:
    """Tick ``loop`` on schedule until a stop condition holds (recorded in its statistics'
    ``stopped_by``): a stop request or ``max_steps`` before a tick, the ``duration`` [s],
    or after a tick the loop's own reason (``_ended``)."""
    tick_on_schedule(
        loop.stats,
        Schedule(loop.period, loop.spin, loop.status_period, duration),
        before=lambda: requested_stop(loop._stop, loop.stats, max_steps),
        tick=loop._tick_once,
        after=lambda: loop._ended(stop_when_finished),
        report=loop._report_status,
    )


def tick_on_schedule(
    stats: ScheduledStats,
    schedule: Schedule,
    before: Callable[[], str | None],
    tick: Callable[[float, float], float],
    after: Callable[[], str | None],
    report: Callable[[float], None],
) -> None:
    """Tick on ``schedule`` until a stop condition holds, recorded in ``stats.stopped_by``:
    ``before`` each tick and ``after`` it give a reason to stop (None: go on), as does the
    duration. ``tick(scheduled, start)`` (``perf_counter`` readings) runs one tick and
    returns when it was done; a tick done more than a period after the next deadline counts
    the missed periods as overruns and restarts the schedule from then. ``report(t)`` shows
    the status at loop time ``t`` [s]. The one-hand and the two-hand loops share it."""
    period = schedule.period
    start = time.perf_counter()
    deadline = start
    next_status = start + schedule.status_period
    while True:
        reason = before()
        if reason is not None:
            stats.stopped_by = reason
            return
        sleep_until(deadline, schedule.spin)
        now = time.perf_counter()
        t = now - start
        if schedule.duration is not None and t >= schedule.duration:
            stats.stopped_by = "duration"
            return
        done = tick(now, start)
        deadline += period
        if done > deadline + period:
            stats.overruns += int((done - deadline) / period)
            deadline = done
        reason = after()
        if reason is not None:
            stats.stopped_by = reason
            return
        if done >= next_status:
            next_status = done + schedule.status_period
            report(t)


def sleep_until(deadline: float, spin: float) -> None:
    """Sleep until ``deadline`` (``perf_counter``), spinning for the last ``spin`` [s]."""
    remaining = deadline - time.perf_counter()
    if remaining > spin:
        time.sleep(remaining - spin)
    while time.perf_counter() < deadline:
        pass


def _counters(source: Source, previous: dict[str, int]) -> dict[str, int]:
    """A source's counters; if asking for them fails (a broken source), ``previous``."""
    try:
        return dict(source.counters())
    except Exception:  # the statistics never end a run
        return dict(previous)


def _is_terminal(stream: Any) -> bool:
    """Whether a status stream is an interactive terminal (else it gets plain lines)."""
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty()) if callable(isatty) else False
    except (OSError, ValueError):  # a closed or detached stream
        return False
