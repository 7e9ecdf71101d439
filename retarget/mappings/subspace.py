"""Subspace mapping (the paper's method): master -> T -> slave as one precomposed affine map."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from retarget.errors import InputError
from retarget.mappings.base import FloatArray, Mapping, MappingResult, clamp_counts
from retarget.subspace import LinearMap, compose

if TYPE_CHECKING:
    from retarget.hand import Hand


class SubspaceMapping(Mapping):
    """q_s = clip(((q_m - o_m) A_m * delta_m * delta*_s) A_s^T + o_s) to the slave's limits.

    Raises :class:`~retarget.errors.CalibrationError` when the master's delta is zero on an
    axis the slave uses (the master could never move the slave along it).
    """

    method = "subspace"

    def __init__(self, master: Hand, slave: Hand) -> None:
        super().__init__(master, slave)
        master.require_used_axes(slave.subspace.used_axes, slave.name)
        composed = compose(master.subspace, slave.subspace)
        self.linear = LinearMap(composed.matrix, composed.offset, slave.lower, slave.upper)
        self._matrix = np.ascontiguousarray(self.linear.matrix)
        self._offset = self.linear.offset
        self._lower = slave.lower
        self._upper = slave.upper
        self._n = master.n

    def _unclamped(self, q_master: ArrayLike) -> FloatArray:
        arr = np.asarray(q_master, dtype=float)
        if arr.ndim not in (1, 2) or arr.shape[-1] != self._n:
            raise InputError(
                f"{self.master.name} joint values: expected {self._n} values per frame "
                f"({self._n},) or (T, {self._n}), got shape {arr.shape}"
            )
        out = arr @ self._matrix
        out += self._offset
        # NaN and Inf in any master value propagate to every output value (0 * NaN is NaN),
        # so one check on the (smaller) output covers the input.
        if not np.isfinite(out).all():
            self.master.check_frames(arr)
            raise InputError(f"{self.master.name} joint values: values too large to map")
        return out

    def map(self, q_master: ArrayLike) -> MappingResult:
        """Map one frame or a recording; see :class:`~retarget.mappings.base.MappingResult`."""
        q, clamped, frames = clamp_counts(self._unclamped(q_master), self._lower, self._upper)
        return MappingResult(q=q, clamped=clamped, clamped_frames=frames)

    def __call__(self, q_master: ArrayLike) -> FloatArray:
        """Map and clamp, without counting (the fast path for one frame)."""
        out = self._unclamped(q_master)
        np.maximum(out, self._lower, out=out)
        np.minimum(out, self._upper, out=out)
        return out

    def unclamped(self, q_master: ArrayLike) -> FloatArray:
        """The slave values before clamping (for limit-violation statistics)."""
        return self._unclamped(q_master)
