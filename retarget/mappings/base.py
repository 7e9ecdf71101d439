"""The one interface every mapping (subspace, joint, fingertip, geometric) follows.

A mapping turns master joint values into slave joint values: one frame (n_master,) or a
recording (T, n_master) in, (n_slave,) or (T, n_slave) out, always within the slave's joint
limits. ``mapping(q)`` returns just the joint values; ``mapping.map(q)`` also reports how many
values were clamped and, where the method has one, a per-frame residual.
``mapping.map_keypoints(keypoints)`` takes tracked hand keypoints instead: the master (the
human model) is fitted to them (:mod:`retarget.mappings.keypoint_fit`) and its angles mapped;
the fingertip method uses the keypoints' fingertips directly.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.errors import MappingError
from retarget.mappings.keypoint_fit import KeypointFit
from retarget.mappings.keypoint_layouts import KeypointLayout, to_mediapipe
from retarget.model.hand import Hand

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class MappingResult:
    """What one call of :meth:`Mapping.map` produced.

    ``q``: slave joint values, (n_slave,) or (T, n_slave), clamped to the limits.
    ``clamped``: how many joint values had to be clamped (before-clamp limit violations).
    ``clamped_frames``: how many frames had at least one clamped value.
    ``residual``: per-frame error of the method's own objective (metres of fingertip error for
    fingertip mapping), or None where the method has none.
    """

    q: FloatArray
    clamped: int
    clamped_frames: int
    residual: FloatArray | None = None


class Mapping(ABC):
    """A master -> slave mapping; subclasses set :attr:`method` and :attr:`options_type` (the
    frozen dataclass of its options, :mod:`retarget.mappings.options`) and implement
    :meth:`map`. Each mapping keeps its own mutable state (kinematics data, warm starts), so
    mappings of the same hands never share it. :meth:`reset` always forgets the keypoint
    fit's state too: a subclass's own ``reset`` is extended to do so (it need not call
    ``super().reset()`` for it)."""

    method: ClassVar[str] = ""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        own = cls.__dict__.get("reset")
        if own is None or getattr(own, "_resets_keypoint_fit", False):
            return

        @functools.wraps(own)
        def reset(self: Mapping, *args: Any, **kw: Any) -> Any:
            result = own(self, *args, **kw)
            self._reset_keypoint_fit()
            return result

        reset._resets_keypoint_fit = True  # type: ignore[attr-defined]
        cls.reset = reset  # type: ignore[method-assign]

    def __init__(self, master: Hand, slave: Hand) -> None:
        self.master = master
        self.slave = slave
        self._keypoint_fit: KeypointFit | None = None

    @abstractmethod
    def map(self, q_master: ArrayLike) -> MappingResult:
        """Map (n_master,) or (T, n_master) joint values, reporting clamps and residuals."""

    @property
    def keypoint_fit(self) -> KeypointFit:
        """The fit of the master to keypoints (built on first use; the master must be the
        human model, ``human`` or ``human_left``); assign a
        :class:`~retarget.mappings.keypoint_fit.KeypointFit` of the master to change its
        options."""
        if self._keypoint_fit is None:
            self._keypoint_fit = KeypointFit(self.master)
        return self._keypoint_fit

    @keypoint_fit.setter
    def keypoint_fit(self, fit: KeypointFit) -> None:
        if not isinstance(fit, KeypointFit) or fit.hand.name != self.master.name:
            raise MappingError(
                f"keypoint_fit must be a KeypointFit of the master {self.master.name!r}"
            )
        self._keypoint_fit = fit

    def check_keypoint_side(self, side: str | None) -> str:
        """The side of keypoints: ``side`` (left or right) or, for None, the master's; a side
        the master does not have is a :class:`~retarget.errors.MappingError`."""
        own = self.master.side if self.master.side in ("left", "right") else "right"
        if side is None:
            return own
        if side not in ("left", "right"):
            raise MappingError(f"keypoint side must be 'left' or 'right', got {side!r}")
        if side != own:
            other = "human_left" if side == "left" else "human"
            raise MappingError(
                f"keypoints of a {side} hand drive a {side} master, and {self.master.name!r} "
                f"is a {own} hand: map from {other!r} (retarget map --from {other})"
            )
        return own

    def map_keypoints(
        self,
        keypoints: ArrayLike,
        layout: str | KeypointLayout = "mediapipe",
        side: str | None = None,
    ) -> MappingResult:
        """Map tracked hand keypoints: (k, 3) or (T, k, 3) [m] in ``layout``
        (:mod:`retarget.mappings.keypoint_layouts`: ``mediapipe``, ``openxr``, ``mano``) of a
        ``side`` hand (None: the master's). The master's joint angles are fitted to them
        (:attr:`keypoint_fit`, warm-started from the previous call) and mapped."""
        if side is not None:
            self.check_keypoint_side(side)
        fit = self._keypoint_fit if self._keypoint_fit is not None else self.keypoint_fit
        if layout != "mediapipe" and getattr(layout, "name", None) != "mediapipe":
            keypoints = to_mediapipe(keypoints, layout)
        if type(keypoints) is np.ndarray and keypoints.ndim == 2:
            return self.map(fit.fit_frame(keypoints))  # the live loop's path
        return self.map(fit.fit(keypoints))

    def __call__(self, q_master: ArrayLike) -> FloatArray:
        """Map and return only the slave joint values."""
        return self.map(q_master).q

    def to_subspace(self, q_master: ArrayLike) -> FloatArray:
        """The master's pose in the teleoperation subspace, (3,) or (T, 3)."""
        return self.master.subspace.to_subspace(self.master.check_frames(q_master))

    def reset(self) -> None:
        """Forget any state carried between frames (warm starts, the keypoint fit's)."""
        self._reset_keypoint_fit()

    def _reset_keypoint_fit(self) -> None:
        fit = getattr(self, "_keypoint_fit", None)
        if fit is not None:
            fit.reset()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.master.name!r} -> {self.slave.name!r})"


def clamp_counts(
    unclamped: FloatArray, lower: FloatArray, upper: FloatArray
) -> tuple[FloatArray, int, int]:
    """Clamp to [lower, upper]; return (clamped values, values clamped, frames with a clamp)."""
    outside = (unclamped < lower) | (unclamped > upper)
    clamped = np.minimum(np.maximum(unclamped, lower), upper)
    frames = int(np.count_nonzero(outside.any(axis=-1))) if outside.ndim > 1 else int(outside.any())
    return clamped, int(np.count_nonzero(outside)), frames
