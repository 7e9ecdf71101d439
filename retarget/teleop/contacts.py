"""Contact measures of the slave's commands in the live loop, sampled at a low rate.

:class:`ContactMonitor` measures, on the slave's MuJoCo twin
(:class:`retarget.model.contact.HandContacts`), the command the loop just issued: the
deepest self-penetration between distinct links [mm] and the pinch gap (thumb distal link
to the nearest opposing fingertip's distal link, surface distance [mm]; negative when they
overlap). One measure costs about 50 us on the Allegro (collision detection and a few
distance queries), so it is *sampled*: every ``ceil(rate / sample_rate)`` ticks (default
:data:`DEFAULT_SAMPLE_HZ`, 20 Hz), in the loop's thread, after the command went to the sinks
(the latency does not include it; the tick's compute time does). In a two-hand loop each
side samples after its own command, before the other side's step and before the pair's sinks
(both sides sample on the same ticks). The figures
(:class:`~retarget.teleop.stats.ContactStats`) are part of the loop statistics: on the
status line, in the end-of-session summary and in what is saved with the recording. A slave
without collision geometry (the SDH-like hands) has no measures, and the statistics say so.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from retarget.errors import TeleopError
from retarget.model.contact import NO_GEOMETRY, HandContacts
from retarget.teleop.stats import ContactStats

if TYPE_CHECKING:
    from retarget.model.hand import Hand

#: the default rate of contact samples [Hz]
DEFAULT_SAMPLE_HZ = 20.0


class ContactMonitor:
    """Sample the contact measures of ``hand`` (the slave) at about ``sample_rate`` [Hz] of a
    loop ticking at ``rate`` [Hz]; the figures go into ``stats`` (a
    :class:`~retarget.teleop.stats.ContactStats`, made here when None)."""

    def __init__(self, hand: Hand, rate: float, sample_rate: float = DEFAULT_SAMPLE_HZ) -> None:
        if not (math.isfinite(sample_rate) and sample_rate > 0):
            raise TeleopError(
                f"--contact-rate {sample_rate:g}: give samples per second > 0 (0 turns it off)"
            )
        self.every = max(1, math.ceil(rate / sample_rate))
        self.stats = ContactStats(sample_rate_hz=rate / self.every)
        self._contacts = HandContacts(hand)
        if not self._contacts.has_geometry:
            self.stats.unavailable = f"{hand.name} has {NO_GEOMETRY}"
        self._tick = 0

    def sample(self, q: NDArray[np.float64]) -> None:
        """Count one tick; on every ``every``-th, measure the command ``q`` (n,)."""
        self._tick += 1
        if self.stats.unavailable or (self._tick - 1) % self.every:
            return
        began = time.perf_counter()
        contacts = self._contacts
        contacts.update(q)
        depth, _ = contacts.penetration()
        gaps = contacts.pinch_gaps()
        gap = min(gaps.values()) if gaps else None
        self.stats.add(depth * 1e3, None if gap is None else gap * 1e3)
        self.stats.measure.add(time.perf_counter() - began)
