"""What every sink of the live loop is: a consumer of the :class:`Command` s the loop issues.

The :class:`Sink` interface declares everything the loop calls on a sink, in this order:
:meth:`Sink.send` every tick; :meth:`Sink.take_warnings` at every status refresh and after
closing; at the end of a run either :meth:`Sink.close` with the loop statistics (sinks whose
:attr:`Sink.saves_stats` is True last, so that the other sinks' warnings are in what they
save) or, when the run failed before its first tick, :meth:`Sink.discard`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Command:
    """What the loop issued at one tick.

    ``q``: slave joint command (n_slave,) [rad or m], safe; ``t``: loop time [s since start];
    ``stamp``: wall time it was issued [s, time.time()]; ``q_master``: the master frame it
    came from (after the input guard; None before the first good frame); ``t_master``: its
    subspace coordinates (3,) or None; ``state``: the watchdog state (live / hold / safe);
    ``q_arm``: arm joint command when following a wrist (else None); ``wrist``: the latest
    accepted wrist pose ``T_world_wrist`` (4, 4) [m] (None before the first; the same array
    object until a new pose is accepted).
    """

    q: FloatArray
    t: float
    stamp: float
    q_master: FloatArray | None
    t_master: FloatArray | None
    state: str
    q_arm: FloatArray | None = None
    wrist: FloatArray | None = None


class Sink(ABC):
    """A consumer of commands (the module docstring says when the loop calls what)."""

    #: True for sinks that save the statistics given to :meth:`close` (the loop closes them
    #: last, so that the other sinks' warnings are in what they save)
    saves_stats: bool = False

    @abstractmethod
    def send(self, command: Command) -> None:
        """Take one command (must not block for long)."""

    def close(self, stats: dict[str, Any] | None = None) -> None:
        """Finish (flush files, close sockets); ``stats`` are the loop statistics
        (:meth:`retarget.teleop.stats.LoopStats.to_json`), None when there are none. The
        default does nothing."""

    def discard(self) -> None:
        """Finish a run that failed before it began: leave no output behind (a recording
        deletes its file). The default closes the sink without statistics."""
        self.close(None)

    def take_warnings(self) -> list[str]:
        """Problems since the last call that did not stop the loop (e.g. a viewer that went
        away); the loop prints them and keeps them in its statistics. The default has none."""
        return []


class CallbackSink(Sink):
    """Calls ``function(command)`` for every command."""

    def __init__(self, function: Callable[[Command], None]) -> None:
        self.function = function

    def send(self, command: Command) -> None:
        self.function(command)
