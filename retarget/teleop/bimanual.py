"""Two hands at once: a left and a right pair driven in one loop, on one clock.

:class:`BimanualLoop` ticks two :class:`~retarget.teleop.loop.TeleopLoop` s, one per side
(``left``, ``right``), at one rate: each tick, at the same loop time, the left side and then
the right side take their newest operator frame, map it and make it safe, each with its own
mapping, calibration, input guard, safety, watchdog, filter and arm; then one
:class:`PairCommand` carrying both commands goes to every :class:`PairSink` (one recording
holds both hands: :mod:`retarget.teleop.sinks.pair`). The sides share nothing but the clock:
one side's input going stale makes *its* watchdog hold and then move to its safe pose while
the other side keeps following its operator.

Sources: each side has its own (a glove per hand, a synthetic operator per hand), or both
read one stream of both hands (a ZeroMQ publisher whose messages name their ``side``:
:class:`~retarget.teleop.sources.sided.SideView`). Arms: each side may carry its slave on
an arm, standing at ``T_world_base`` in the frame of the wrist poses
(:class:`~retarget.teleop.loop.TeleopLoop`'s ``base``): the two bases give the transform
between the two arms.

The run stops after ``duration`` / ``max_steps``, on :meth:`BimanualLoop.stop` or SIGINT /
SIGTERM, or when neither side can go on (each side's source finished, or dead with its
command at the safe pose); a side whose replay ended holds and then goes to its safe pose
while the other goes on. Statistics: :class:`~retarget.teleop.stats.PairStats` (the shared
clock, and each side's :class:`~retarget.teleop.stats.LoopStats`).

Python use (or :func:`retarget.teleop.bimanual_session.build_bimanual` from options)::

    import retarget
    from retarget.teleop import BimanualLoop, SyntheticSource, TeleopLoop
    from retarget.teleop.sinks.pair import PairRecordingSink

    sides = {}
    for side, (master, slave) in {"left": ("human_left", "allegro_left"),
                                  "right": ("human", "allegro")}.items():
        m = retarget.mapping(master, slave)
        sides[side] = TeleopLoop(m, SyntheticSource(m.master), rate=200)
    sink = PairRecordingSink.for_commands("both.csv", sides)
    stats = BimanualLoop(sides, [sink], rate=200).run(duration=2.0)
    print(stats.summary())
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TextIO

from retarget.errors import TeleopError
from retarget.teleop.loop import (
    STOPPED_SOURCE_FAILED,
    TeleopLoop,
    _Held,
    _is_terminal,
    enter_realtime,
    shorten_switch_interval,
    tick_until_stopped,
)
from retarget.teleop.sinks.base import Command
from retarget.teleop.sinks.pair_base import SIDES, PairCommand, PairSink, SideSink
from retarget.teleop.stats import PairStats

__all__ = ["SIDES", "BimanualLoop", "PairCommand", "PairSink", "SideSink"]


@dataclass
class _PairHeld:
    """What one two-hand run holds until it finishes: its own signal handlers and real-time
    restore, and each side's :class:`~retarget.teleop.loop._Held`."""

    previous: dict[signal.Signals, Any] = field(default_factory=dict)
    restore: Callable[[], None] | None = None
    sides: dict[str, _Held] = field(default_factory=dict)
    switch_interval: float | None = None


class BimanualLoop:
    """Two sides on one clock (module docstring).

    ``sides``: ``{"left": TeleopLoop, "right": TeleopLoop}`` (each built with its mapping,
    source, safety, filter, arm, at the pair's rate; without sinks, status or priority of
    their own, which the pair has for both: a side that has them is refused); ``sinks``: :class:`PairSink` s; ``rate`` [Hz] (None: the sides' rate, which
    must agree); ``status``: a stream for the live status line of both sides, refreshed every
    ``status_period`` [s]; ``priority``: SCHED_FIFO priority (1..99) of the loop's thread.
    """

    def __init__(
        self,
        sides: Mapping[str, TeleopLoop],
        sinks: Sequence[PairSink] = (),
        rate: float | None = None,
        status: TextIO | None = None,
        status_period: float = 0.5,
        spin: float = 0.0003,
        priority: int | None = None,
    ) -> None:
        if set(sides) != set(SIDES):
            raise TeleopError(
                f"a two-hand loop needs the sides {' and '.join(SIDES)}, got "
                f"{', '.join(sides) or 'none'}"
            )
        self.sides = {side: sides[side] for side in SIDES}
        left, right = self.sides.values()
        if left is right:
            raise TeleopError("the two sides are one loop; give each side its own TeleopLoop")
        if left.source is right.source:
            raise TeleopError(
                "the two sides share one source object; give each its own (one stream of both "
                "hands: a SideView per side, retarget.teleop.sources.sided)"
            )
        for side, loop in self.sides.items():
            own = [
                what
                for what, used in (
                    ("sinks", loop.sinks),
                    ("status", loop.status is not None),
                    ("priority", loop.priority is not None),
                )
                if used
            ]
            if own:
                raise TeleopError(
                    f"the {side} side's TeleopLoop has its own {', '.join(own)}; a two-hand "
                    "loop has one set for both sides: give them to BimanualLoop (sinks: a "
                    "SideSink per side)"
                )
        if rate is not None and not (math.isfinite(rate) and 0 < rate <= 20000):
            raise TeleopError(f"rate must be in (0, 20000] Hz, got {rate}")
        rates = {loop.rate for loop in self.sides.values()}
        if len(rates) != 1:
            raise TeleopError(f"the two sides tick at different rates {sorted(rates)} Hz")
        if rate is None:
            rate = rates.pop()
        elif rate not in rates:
            raise TeleopError(
                f"rate {rate:g} Hz: the sides were built at {rates.pop():g} Hz; build each "
                "side's TeleopLoop at the pair's rate (its contact sampling and arm step "
                "follow it)"
            )
        if not (math.isfinite(rate) and 0 < rate <= 20000):
            raise TeleopError(f"rate must be in (0, 20000] Hz, got {rate}")
        if priority is not None and not 1 <= priority <= 99:
            raise TeleopError(f"real-time priority must be 1..99, got {priority}")
        self.rate = float(rate)
        self.period = 1.0 / self.rate
        self.sinks = list(sinks)
        self.status = status
        self.status_period = status_period
        self.spin = spin
        self.priority = priority
        self._stop = threading.Event()
        self.stats = PairStats(rate=self.rate, sides={s: lp.stats for s, lp in self.sides.items()})
        for side, loop in self.sides.items():
            loop.stats.setup["side"] = side

    def stop(self) -> None:
        """Ask the loop to stop after the current tick (thread- and signal-safe)."""
        self._stop.set()

    @property
    def states(self) -> dict[str, str]:
        """Each side's watchdog state (live / hold / safe)."""
        return {side: loop.safety.state for side, loop in self.sides.items()}

    # ------------------------------------------------------------------ one tick
    def step(self, tick: float, start: float) -> PairCommand:
        """One tick scheduled at ``tick`` (``perf_counter``; the run started at ``start``):
        each side steps at the same loop time, then both commands go to the sinks."""
        commands: dict[str, Command] = {}
        began = tick
        for side, loop in self.sides.items():
            commands[side], began = loop._timed_step(tick, start, began)
        any_side = self.sides[SIDES[0]]
        pair = PairCommand(commands, tick - any_side._perf0, commands[SIDES[-1]].stamp)
        for sink in self.sinks:
            sink.send(pair)
        return pair

    # ------------------------------------------------------------------ the run
    def run(
        self,
        duration: float | None = None,
        max_steps: int | None = None,
        handle_signals: bool = True,
        stop_when_finished: bool = True,
    ) -> PairStats:
        """Run until stopped (module docstring); returns the statistics. A run that fails
        before its first tick discards the sinks (no partial recording)."""
        held = _PairHeld()
        try:
            self._start(held, duration, max_steps, handle_signals)
            tick_until_stopped(self, duration, max_steps, stop_when_finished)
        except BaseException:
            self._finish(held, failed=True)
            raise
        self._finish(held, failed=False)
        return self.stats

    def _start(
        self, held: _PairHeld, duration: float | None, max_steps: int | None, handle_signals: bool
    ) -> None:
        if duration is not None and not (duration > 0 and duration < float("inf")):
            raise TeleopError(f"duration must be a number of seconds > 0, got {duration}")
        if max_steps is not None and max_steps < 0:
            raise TeleopError(f"max_steps must be >= 0, got {max_steps}")
        if handle_signals and threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                held.previous[signum] = signal.signal(signum, self._on_signal)
        self._stop.clear()
        held.restore = enter_realtime(self.priority)
        held.switch_interval = shorten_switch_interval(self.period)
        clock = (time.perf_counter(), time.time())
        for side, loop in self.sides.items():
            held.sides[side] = _Held()
            loop._start(held.sides[side], None, None, False, clock)

    def _tick_once(self, tick: float, start: float) -> float:
        """Both sides' tick scheduled at ``tick`` (counted); returns when it was done."""
        self.step(tick, start)
        done = time.perf_counter()
        stats = self.stats
        stats.compute.add(done - tick)
        stats.steps += 1
        stats.elapsed = tick - start
        return done

    def _ended(self, stop_when_finished: bool) -> str | None:
        """Why neither side can go on (None while one can): every side's source finished
        (with ``stop_when_finished``), or is dead with its command at the safe pose."""
        finished = 0
        for loop in self.sides.values():
            if stop_when_finished and loop.source.finished:
                finished += 1
            elif not (loop._supervision["source"].dead and loop.safety.at_safe_pose()):
                return None
        return "source finished" if finished == len(self.sides) else STOPPED_SOURCE_FAILED

    def _report_status(self, t: float) -> None:
        for sink in self.sinks:
            self._take_warnings(sink)
        if self.status is None:
            return
        for loop in self.sides.values():
            loop._collect()
        line = self.stats.status_line(t, self.states)
        if _is_terminal(self.status):
            self.status.write("\r" + line)
        else:
            self.status.write(line + "\n")
        self.status.flush()

    def _finish(self, held: _PairHeld, failed: bool) -> None:
        """Leave real-time scheduling, give the signals back, finish each side (its
        statistics collected, its sources closed), then close (or discard, when the run
        failed before its first tick) the pair's sinks, those that save the statistics
        last. The first failure is raised unless the run itself failed."""
        if held.restore is not None:
            held.restore()
        if held.switch_interval is not None:
            sys.setswitchinterval(held.switch_interval)
        for signum, handler in held.previous.items():
            signal.signal(signum, handler)
        errors: list[Exception] = []
        for side, loop in self.sides.items():
            try:
                loop._finish(held.sides.get(side, _Held()), failed)
            except Exception as exc:
                errors.append(exc)
        stats = self.stats
        if self.status is not None and stats.steps:
            start = "\r" if _is_terminal(self.status) else ""
            self.status.write(start + stats.status_line(stats.elapsed, self.states) + "\n")
            self.status.flush()
        discard = failed and stats.steps == 0
        for saving in (False, True):
            summary = stats.to_json()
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
        if errors and not failed:
            raise errors[0]

    def _take_warnings(self, sink: PairSink) -> None:
        for text in sink.take_warnings():
            self.stats.warnings.append(text)
            if self.status is not None:
                self.status.write(f"\nwarning: {text}\n")
                self.status.flush()

    def _on_signal(self, signum: int, _frame: object) -> None:
        self.stats.stopped_by = signal.Signals(signum).name
        self._stop.set()
