"""Safety of the live loop: input checks on the master side, limits and a watchdog on the slave.

:class:`InputGuard` checks each master frame before it is mapped: a frame with a NaN or Inf
value, the wrong length, or a value further than ``input_margin`` outside the master's joint
limits is *rejected* (counted by reason; the loop keeps the last good command). Values within
the margin are clamped to the limits (counted as input clamps). A hand tracker's keypoint
frame is checked first (:meth:`InputGuard.check_tracked`): one without a hand or with a
confidence below ``min_confidence`` is rejected as ``low_confidence``, one of the other hand
(its handedness is not the master's side) as ``wrong_side``; keypoints the master cannot be
fitted to (a master that is not the human model) count as ``keypoint_fit``. The fitted
joint values then pass the checks above like any frame.

:class:`Safety` turns the mapped target into the command sent to the robot, every tick:

* joint limits: the command always lies within the slave's limits;
* velocity: no joint moves faster than ``velocity_scale`` times its velocity limit (the
  descriptor's ``velocity_limits``, else the URDF's) [rad/s or m/s]; a tick's step is based
  on the measured time since the last tick, capped at :data:`MAX_STEP_S`;
* watchdog: while good frames arrive the command follows the target. When no good frame has
  arrived for ``stale_after`` seconds the command is held where it is (state ``hold``); after
  ``safe_after`` seconds it moves to the safe pose (the slave's origin unless given) at
  ``safe_speed`` times the velocity limits (state ``safe``). The next good frame resumes
  following (state ``live``), velocity-limited from wherever the command is.

The first command starts from ``start`` (default: the safe pose): the loop assumes the robot
begins there, and moves from there to the operator's pose at the velocity limit.

A mapped target with a NaN or Inf value (a mapping that failed numerically) is never
followed: :meth:`Safety.step` counts it (``mapping_non_finite``) and treats the tick as one
without a new target, so the command stays where the last good target put it.

Wrist poses (for an arm) are checked by :meth:`InputGuard.check_wrist`: a pose that is not a
finite 4x4 transform, whose position leaves the box of half-width ``wrist_workspace`` [m]
around the first accepted pose, or that jumped more than ``wrist_jump`` [m] from the
previous pose received, is rejected (``wrist_non_finite``, ``wrist_workspace``,
``wrist_jump``); the loop then holds the arm, and after a rejection moves it on at
``safe_speed`` until it has caught up with the wrist again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.errors import RetargetError, TeleopError
from retarget.mappings.keypoint_layouts import to_mediapipe

if TYPE_CHECKING:
    from collections.abc import Callable

    from retarget.model.hand import Hand
    from retarget.teleop.sources.base import Frame

FloatArray = NDArray[np.float64]
MAX_STEP_S = 0.05
STATES = ("live", "hold", "safe")
REJECT_REASONS = (
    "non_finite",
    "out_of_range",
    "shape",
    "low_confidence",
    "wrong_side",
    "keypoint_fit",
)
WRIST_REJECT_REASONS = ("wrist_non_finite", "wrist_workspace", "wrist_jump")
OUTPUT_REJECT_REASONS = ("mapping_non_finite", "arm_non_finite", "command_non_finite")


@dataclass(frozen=True)
class SafetyConfig:
    """Safety settings; see the module docstring.

    ``input_margin`` [rad or m]: how far outside the master's limits a value may be before
    its frame is rejected. ``velocity_scale``: fraction (0, 1] of the velocity limits.
    ``stale_after``, ``safe_after`` [s]: watchdog times (``stale_after <= safe_after``).
    ``safe_speed``: fraction (0, 1] of the velocity limits for the move to the safe pose.
    ``safe_pose``: slave joint values; None = the slave's origin.
    ``wrist_workspace`` [m]: half-width of the box around the first accepted wrist position
    that later wrist positions must stay in; ``wrist_jump`` [m]: the largest move between two
    consecutive wrist poses (both > 0). ``min_confidence`` in [0, 1]: keypoint frames of a
    hand tracker with a lower confidence are rejected (MediaPipe's is its handedness score,
    at least 0.5 for any hand it reports; 0 for a frame without a hand).
    """

    input_margin: float = 0.5
    velocity_scale: float = 1.0
    stale_after: float = 0.25
    safe_after: float = 2.0
    safe_speed: float = 0.2
    safe_pose: tuple[float, ...] | None = None
    wrist_workspace: float = 2.0
    wrist_jump: float = 0.1
    min_confidence: float = 0.6

    def __post_init__(self) -> None:
        checks = (
            ("input_margin", self.input_margin >= 0),
            ("velocity_scale", 0 < self.velocity_scale <= 1),
            ("stale_after", self.stale_after > 0),
            ("safe_after", self.safe_after >= self.stale_after),
            ("safe_speed", 0 < self.safe_speed <= 1),
            ("wrist_workspace", self.wrist_workspace > 0),
            ("wrist_jump", self.wrist_jump > 0),
            ("min_confidence", 0 <= self.min_confidence <= 1),
        )
        for name, ok in checks:
            value = getattr(self, name)
            if not (math.isfinite(value) and ok):
                raise TeleopError(
                    f"safety option {name}={value!r} is invalid: input_margin >= 0, "
                    "0 < velocity_scale <= 1, stale_after > 0, safe_after >= stale_after, "
                    "0 < safe_speed <= 1, wrist_workspace > 0 [m], wrist_jump > 0 [m], "
                    "0 <= min_confidence <= 1"
                )


def _floats(values: ArrayLike) -> FloatArray | None:
    """``values`` as a float array, or None when they are not numbers at all (a source's
    frame is checked, never trusted)."""
    try:
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return None


@dataclass
class InputGuard:
    """Checks master frames: reject non-finite, malformed and far out-of-range frames."""

    master: Hand
    margin: float = 0.5
    workspace: float = 2.0
    jump: float = 0.1
    min_confidence: float = 0.6
    rejected: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(REJECT_REASONS + WRIST_REJECT_REASONS, 0)
    )
    clamped: int = 0
    last_reason: str = ""
    #: why the last frame's keypoints could not be fitted (None: they were, or no fit ran)
    fit_error: str | None = None
    anchor: FloatArray | None = None
    _previous_wrist: FloatArray | None = None

    def check_wrist(self, pose: ArrayLike) -> FloatArray | None:
        """The wrist pose ``T_tracker_wrist`` (4, 4) [m] if it is acceptable, else None
        (rejected and counted: not a finite 4x4 transform, outside the workspace box of
        half-width ``workspace`` [m] around the first accepted position, or more than ``jump``
        [m] from the previous pose received)."""
        arr = _floats(pose)
        if arr is None or arr.shape != (4, 4) or not np.isfinite(arr).all():
            shape = "no numbers" if arr is None else arr.shape
            self._reject("wrist_non_finite", f"expected a finite 4x4 transform, got {shape}")
            return None
        position = arr[:3, 3].copy()
        previous, self._previous_wrist = self._previous_wrist, position
        if self.anchor is not None:
            offset = np.abs(position - self.anchor)
            if offset.max() > self.workspace:
                self._reject(
                    "wrist_workspace",
                    f"wrist at {np.round(position, 4).tolist()} m is {offset.max():.4g} m from "
                    f"the first pose, more than the workspace {self.workspace:g} m",
                )
                return None
        if previous is not None:
            jump = float(np.linalg.norm(position - previous))
            if jump > self.jump:
                self._reject(
                    "wrist_jump", f"wrist moved {jump:.4g} m in one step, more than {self.jump:g} m"
                )
                return None
        if self.anchor is None:
            self.anchor = position
        return arr

    def check_tracked(self, has_hand: bool, confidence: float | None, handedness: str) -> bool:
        """Whether a hand tracker's keypoint frame may be fitted: it has a hand
        (``has_hand``), a ``confidence`` (None: the tracker gives none) of at least
        ``min_confidence`` and a ``handedness`` (``""``: unknown) that is the master's side;
        else it is rejected and counted (``low_confidence``, ``wrong_side``)."""
        if not has_hand:
            self._reject("low_confidence", "no hand in the tracker's frame")
            return False
        if confidence is not None and not confidence >= self.min_confidence:
            self._reject(
                "low_confidence", f"confidence {confidence:.3g} < minimum {self.min_confidence:g}"
            )
            return False
        side = self.master.side
        if handedness and side in ("left", "right") and handedness != side:
            self._reject(
                "wrong_side", f"a {handedness} hand; the master {self.master.name!r} is {side}"
            )
            return False
        return True

    def check_side(self, side: str) -> bool:
        """Whether a frame that names its ``side`` (``""``: not said) is of the master's
        hand; a frame of the other hand is rejected and counted (``wrong_side``)."""
        master = self.master.side
        if side and master in ("left", "right") and side != master:
            self._reject(
                "wrong_side", f"a {side} hand; the master {self.master.name!r} is {master}"
            )
            return False
        return True

    def reject_fit(self, detail: str) -> None:
        """Count a keypoint frame whose keypoints could not be fitted (``keypoint_fit``)."""
        self._reject("keypoint_fit", detail)

    def frame_joints(
        self, frame: Frame, fit: Callable[[FloatArray], FloatArray]
    ) -> FloatArray | None:
        """The master's joint values of a source frame if it passes, else None (counted): a
        joint frame's ``q`` (:meth:`check_side`, :meth:`check`); a hand tracker's keypoint
        frame whose hand, confidence and side pass (:meth:`check_tracked`), its keypoints
        (any layout, as MediaPipe's 21 [m]) fitted by ``fit`` (a
        :class:`~retarget.errors.RetargetError` from it is counted as ``keypoint_fit``,
        its message kept in :attr:`fit_error`) and then checked."""
        self.fit_error = None
        if frame.kind != "keypoints":
            return self.check(frame.q) if self.check_side(frame.side) else None
        points = frame.keypoints
        if not self.check_tracked(
            points is not None, frame.confidence, frame.handedness or frame.side
        ):
            return None
        assert points is not None
        try:
            q = fit(to_mediapipe(points, frame.layout))
        except RetargetError as exc:
            self.fit_error = str(exc)
            self.reject_fit(self.fit_error)
            return None
        return self.check(q)

    def check(self, q: ArrayLike) -> FloatArray | None:
        """The frame clamped to the master's limits, or None if it is rejected (not numbers
        or the wrong length: ``shape``; NaN or Inf: ``non_finite``; too far outside the
        limits: ``out_of_range``)."""
        arr = _floats(q)
        if arr is None or arr.shape != (self.master.n,):
            shape = "no numbers" if arr is None else arr.shape
            self._reject("shape", f"expected {self.master.n} values, got {shape}")
            return None
        if not np.isfinite(arr).all():
            bad = int(np.argmax(~np.isfinite(arr)))
            self._reject("non_finite", f"{self.master.joint_names[bad]} = {arr[bad]}")
            return None
        lower, upper = self.master.lower, self.master.upper
        far = (arr < lower - self.margin) | (arr > upper + self.margin)
        if far.any():
            k = int(np.argmax(far))
            self._reject(
                "out_of_range",
                f"{self.master.joint_names[k]} = {arr[k]:.4g} outside "
                f"[{lower[k]:.4g}, {upper[k]:.4g}] by more than {self.margin}",
            )
            return None
        out = np.minimum(np.maximum(arr, lower), upper)
        self.clamped += int(np.count_nonzero(out != arr))
        return out

    def _reject(self, reason: str, detail: str) -> None:
        self.rejected[reason] += 1
        self.last_reason = f"{reason}: {detail}"

    @property
    def rejected_total(self) -> int:
        """Frames rejected for any reason."""
        return sum(self.rejected.values())


class Safety:
    """Limits, velocity limiting and the watchdog for one slave hand (module docstring)."""

    def __init__(
        self,
        slave: Hand,
        config: SafetyConfig | None = None,
        start: ArrayLike | None = None,
    ) -> None:
        self.slave = slave
        self.config = config if config is not None else SafetyConfig()
        safe = (
            np.array(self.config.safe_pose, dtype=float)
            if self.config.safe_pose is not None
            else np.array(slave.origin, dtype=float)
        )
        if safe.shape != (slave.n,) or not np.all(np.isfinite(safe)):
            raise TeleopError(
                f"safe pose for {slave.name!r}: expected {slave.n} finite values, got {safe.shape}"
            )
        if np.any((safe < slave.lower - 1e-9) | (safe > slave.upper + 1e-9)):
            raise TeleopError(f"safe pose for {slave.name!r} is outside the joint limits")
        self.safe_pose = safe
        velocity = np.array(slave.velocity_limits, dtype=float)
        bad = ~np.isfinite(velocity) | (velocity <= 0)
        if bad.any():
            joint = slave.joint_names[int(np.argmax(bad))]
            raise TeleopError(
                f"{slave.name}: joint {joint!r} has no usable velocity limit "
                f"({velocity[np.argmax(bad)]}); give velocity_limits in its descriptor"
            )
        self.velocity = velocity * self.config.velocity_scale
        first = self.safe_pose if start is None else np.asarray(start, dtype=float)
        if first.shape != (slave.n,) or not np.all(np.isfinite(first)):
            raise TeleopError(
                f"start pose for {slave.name!r}: expected {slave.n} finite values, got "
                f"{first.shape}"
            )
        self.command: FloatArray = np.clip(first, slave.lower, slave.upper)
        self.target: FloatArray = self.command.copy()
        self.state = "live"
        self.velocity_clamped = 0
        self.limit_clamped = 0
        self.state_ticks = dict.fromkeys(STATES, 0)
        self.rejected = dict.fromkeys(OUTPUT_REJECT_REASONS, 0)
        self._t: float | None = None
        self._previous: FloatArray = self.command  # the command before this tick's step
        self._reach: FloatArray | float = 0.0  # this tick's largest move per joint

    def count_rejection(self, reason: str) -> None:
        """Count one rejected output: ``reason`` is one of :data:`OUTPUT_REJECT_REASONS`
        (``mapping_non_finite``: a mapped target; ``arm_non_finite``: an arm step;
        ``command_non_finite``: a command about to reach the sinks). The counts are in
        :attr:`rejected`; an unknown reason is a :class:`~retarget.errors.TeleopError`."""
        if reason not in self.rejected:
            raise TeleopError(
                f"unknown output rejection {reason!r}; reasons: {', '.join(OUTPUT_REJECT_REASONS)}"
            )
        self.rejected[reason] += 1

    def replace_command(self, command: FloatArray) -> FloatArray:
        """Replace this tick's command by ``command`` (n,) [rad or m], e.g. the pose out of
        collision nearest to it: kept within the tick's velocity reach of the previous
        command and within the limits. Returns the command now held; a ``command`` that is not
        (n,) finite values is refused (counted as ``command_non_finite``) and this tick's
        command is kept."""
        command = np.asarray(command, dtype=float)
        if command.shape != (self.slave.n,) or not np.isfinite(command).all():
            self.count_rejection("command_non_finite")
            return self.command.copy()
        near = np.clip(command, self._previous - self._reach, self._previous + self._reach)
        self.command = np.minimum(np.maximum(near, self.slave.lower), self.slave.upper)
        return self.command.copy()

    def at_safe_pose(self, tolerance: float = 1e-9) -> bool:
        """True when the watchdog is in its ``safe`` state and the command has reached the
        safe pose (within ``tolerance`` [rad or m] per joint)."""
        return self.state == "safe" and bool(
            np.all(np.abs(self.command - self.safe_pose) <= tolerance)
        )

    def step(self, target: FloatArray | None, now: float, last_good: float | None) -> FloatArray:
        """The command for this tick [rad or m], (n,).

        ``target``: the mapped slave values of a good frame received this tick, else None;
        ``now``: the loop clock [s]; ``last_good``: when the last good frame arrived (None:
        never). A target with a NaN or Inf value is counted (``mapping_non_finite``) and
        treated as no target.
        """
        cfg = self.config
        if target is not None:
            target = np.asarray(target, dtype=float)
            if target.shape != (self.slave.n,) or not np.isfinite(target).all():
                self.count_rejection("mapping_non_finite")
                target = None
        age = math.inf if last_good is None else now - last_good
        speed = self.velocity
        if target is not None:
            self.target = np.asarray(target, dtype=float)
            self.state = "live"
            goal = self.target
        elif age >= cfg.safe_after:
            self.state = "safe"
            goal = self.safe_pose
            speed = self.velocity * cfg.safe_speed
        elif age >= cfg.stale_after:
            self.state = "hold"
            goal = self.command
        else:
            self.state = "live"
            goal = self.target
        self.state_ticks[self.state] += 1
        dt = 0.0 if self._t is None else min(max(now - self._t, 0.0), MAX_STEP_S)
        self._t = now
        reach = speed * dt
        delta = goal - self.command
        limited = np.abs(delta) > reach
        if self.state != "hold":
            self.velocity_clamped += int(np.count_nonzero(limited))
        step = np.clip(delta, -reach, reach)
        self._previous, self._reach = self.command, reach
        command = self.command + step
        lower, upper = self.slave.lower, self.slave.upper
        outside = (command < lower) | (command > upper)
        if outside.any():
            self.limit_clamped += int(np.count_nonzero(outside))
            command = np.minimum(np.maximum(command, lower), upper)
        self.command = command
        return command.copy()
