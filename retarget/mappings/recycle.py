"""Recycled output memory for a mapping's large results.

A fresh result array of a large batch (1e6 frames x 16 joints = 128 MB) costs the kernel a
page fault and a zeroed page per 4 KiB the first time it is written: about a third of a
memory-bound call. :class:`OutputPool` hands out result arrays whose memory comes back to the
pool once the caller has let go of the array (and of every view of it), so the next call of the
same size writes into memory that is already mapped: the caller still gets a new array each
call, never one it still holds.

The pool keeps at most one free buffer (the memory of the last result dropped), only for results
of at least :data:`MIN_BYTES` and at most :data:`MAX_BYTES`. Buffers come from numpy (which asks the kernel for transparent huge pages
where it offers them: on the benchmark machine the first call of a process then took 1.5x the
warm call's time, against 1.9-2.6x with normal pages, plain anonymous maps).
"""

from __future__ import annotations

import sys
import threading
import weakref
from math import prod

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Results smaller than this [bytes] come from numpy's allocator (it recycles small blocks).
MIN_BYTES = 1 << 20
#: Results larger than this [bytes] are not kept for reuse.
MAX_BYTES = 1 << 31


def _give_back(pool_ref: weakref.ref[OutputPool], backing: FloatArray, expected: int) -> None:
    """The result array died: return its buffer unless something else still refers to it (a
    view the caller kept refers to ``backing`` directly)."""
    pool = pool_ref()
    if pool is None or sys.getrefcount(backing) > expected:
        return
    pool._put(backing)


class OutputPool:
    """Float64 result arrays whose memory is reused once the caller drops them (see the module
    docstring). Thread-safe."""

    def __init__(self) -> None:
        self._free: FloatArray | None = None
        self._lock = threading.Lock()
        self._expected: int | None = None

    def empty(self, shape: tuple[int, ...]) -> FloatArray:
        """An uninitialised C-contiguous float64 array of ``shape``."""
        count = prod(shape)
        nbytes = count * 8
        if nbytes < MIN_BYTES or nbytes > MAX_BYTES:
            return np.empty(shape)
        with self._lock:
            backing, self._free = self._free, None
        if backing is None or backing.size < count or backing.size > 2 * count:
            backing = np.empty(count)
        result = backing[:count].reshape(shape)
        expected = self._expected_refs()
        weakref.finalize(result, _give_back, weakref.ref(self), backing, expected)
        return result

    def _put(self, backing: FloatArray) -> None:
        with self._lock:
            self._free = backing

    def _expected_refs(self) -> int:
        """References to a buffer when its result dies and nothing else holds it (measured
        once: the dying result's base, the finalizer's arguments, the call's own)."""
        if self._expected is None:
            seen: list[int] = []
            probe = np.empty(4)
            view = probe[:2]

            def record(_: object, b: FloatArray, __: int) -> None:
                seen.append(sys.getrefcount(b))

            weakref.finalize(view, record, None, probe, 0)
            del view
            self._expected = seen[0] - 1 if seen else 0  # the local name `probe` here
        return self._expected
