"""The teleoperation subspace of Meeker, Rasmussen and Ciocarlie (ICRA 2018), section III.

Pure numpy, batched. A hand with N joints projects its joint space into the three-dimensional
subspace T (axes spread ``alpha``, size ``sigma``, curl ``epsilon``) with an origin pose
``o`` (N,), a projection matrix ``A`` (N, 3) and a scaling ``delta`` (3,):

    t = ((q - o) @ A) * delta                 (eq. to_subspace)
    q = ((t * delta_star) @ A.T) + o          (eq. from_subspace)

Joint values are in the joint's own unit (radians for revolute joints, metres for prismatic
ones); ``t`` is unitless, and spans a range of 1 along every axis the hand uses. One frame is an
array of shape (N,), a recording (T, N); every function here accepts both.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.arrays import check_frames, readonly
from retarget.errors import InputError

AXES: tuple[str, str, str] = ("spread", "size", "curl")
"""The subspace axes in column order of ``A``: spread (alpha), size (sigma), curl (epsilon)."""

TAGS: tuple[str, ...] = ("spread", "-spread", "size", "-size", "curl", "-curl", "none")
"""Every valid joint tag. A leading ``-`` means the angle decreases as the hand moves along
the axis (spreads, opens, curls)."""

FloatArray = NDArray[np.float64]


def parse_tag(tag: str) -> tuple[int | None, float]:
    """Split a joint tag into (axis index or None for ``none``, sign +1.0 / -1.0).

    Raises ``ValueError`` on an unknown tag; callers that know the hand and the joint wrap it
    into a message naming them.
    """
    if tag not in TAGS:
        raise ValueError(f"unknown tag {tag!r}; valid tags: {', '.join(TAGS)}")
    if tag == "none":
        return None, 1.0
    sign = -1.0 if tag.startswith("-") else 1.0
    return AXES.index(tag.lstrip("-")), sign


def projection_matrix(tags: Sequence[str]) -> FloatArray:
    """Build the projection matrix ``A`` (N, 3) from one tag per joint.

    Winner-take-all: each joint contributes to one column only, with the tag's sign; each
    column is then normalised to unit length, and a column no joint is tagged with stays zero.
    """
    matrix = np.zeros((len(tags), 3))
    for row, tag in enumerate(tags):
        axis, sign = parse_tag(tag)
        if axis is not None:
            matrix[row, axis] = sign
    norms = np.linalg.norm(matrix, axis=0)
    used = norms > 0
    matrix[:, used] /= norms[used]
    return matrix


def weighted_projection_matrix(weights: ArrayLike) -> FloatArray:
    """``A`` (N, 3) from explicit per-joint weights (N, 3) (a model that gives A itself, such
    as the authors' XML files, where a joint may weigh on several axes): each column is
    normalised to unit length like :func:`projection_matrix`; an all-zero column stays zero."""
    matrix = np.array(weights, dtype=float).reshape(-1, 3)
    norms = np.linalg.norm(matrix, axis=0)
    used = norms > 0
    matrix[:, used] /= norms[used]
    return matrix


def dominant_tag(weights: ArrayLike) -> str:
    """The tag naming a joint's largest-magnitude weight (spread, size, curl), signed; ``none``
    for an all-zero row (for listing a hand given by explicit weights)."""
    row = np.asarray(weights, dtype=float).reshape(3)
    if not np.any(row):
        return "none"
    axis = int(np.argmax(np.abs(row)))
    return ("-" if row[axis] < 0 else "") + AXES[axis]


def _reciprocal_or_zero(values: FloatArray) -> FloatArray:
    """Element-wise 1/x, with 0 where x is 0 (the paper's rule for delta and delta_star)."""
    out = np.zeros_like(values, dtype=float)
    nonzero = values != 0
    out[nonzero] = 1.0 / values[nonzero]
    return out


def scale_from_extremes(t_min: FloatArray, t_max: FloatArray) -> FloatArray:
    """delta per axis from the unscaled extremes: range = |max| + |min|, delta = 1 / range or 0."""
    return _reciprocal_or_zero(np.abs(t_max) + np.abs(t_min))


def delta_from_poses(poses: ArrayLike, origin: ArrayLike, projection: ArrayLike) -> FloatArray:
    """delta (3,) from calibration poses (P, N): the extremes of their unscaled projections.

    ``origin`` (N,) is the hand's origin pose and ``projection`` its matrix ``A`` (N, 3). As
    for the limits, the origin (t = 0) is counted in: with the paper's protocol the origin is
    one of the poses and this changes nothing; otherwise |max| + |min| is still the range.
    """
    q = np.atleast_2d(np.asarray(poses, dtype=float))
    t = (q - np.asarray(origin, dtype=float)) @ np.asarray(projection, dtype=float)
    return scale_from_extremes(np.minimum(t.min(axis=0), 0.0), np.maximum(t.max(axis=0), 0.0))


def limit_extremes(
    lower: ArrayLike, upper: ArrayLike, origin: ArrayLike, projection: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Closed-form extremes of ``(q - o) @ A`` over the joint-limit box, origin counted in.

    Each joint contributes independently, so the maximum over the box is the sum over joints of
    the larger of ``psi_i (lower_i - o_i)`` and ``psi_i (upper_i - o_i)`` (the minimum: the
    smaller). That equals enumerating all 2^N min/max combinations, in O(N). The origin
    projects to 0, so the extremes are widened to include 0. Returns (t_min, t_max), each (3,).
    """
    psi = np.asarray(projection, dtype=float)
    o = np.asarray(origin, dtype=float)
    low = (np.asarray(lower, dtype=float) - o)[:, None] * psi
    high = (np.asarray(upper, dtype=float) - o)[:, None] * psi
    t_max = np.maximum(low, high).sum(axis=0)
    t_min = np.minimum(low, high).sum(axis=0)
    return np.minimum(t_min, 0.0), np.maximum(t_max, 0.0)


def delta_from_limits(
    lower: ArrayLike, upper: ArrayLike, origin: ArrayLike, projection: ArrayLike
) -> FloatArray:
    """delta (3,) from the joint limits, through :func:`limit_extremes`."""
    t_min, t_max = limit_extremes(lower, upper, origin, projection)
    return scale_from_extremes(t_min, t_max)


def inverse_scale(delta: ArrayLike) -> FloatArray:
    """delta_star (3,): 1/delta per axis, 0 where delta is 0 (the paper's inverse scaling)."""
    return _reciprocal_or_zero(np.asarray(delta, dtype=float))


@dataclass(frozen=True)
class Subspace:
    """One hand's projection into T: origin ``o`` (N,), matrix ``A`` (N, 3), scaling ``delta``.

    Arrays are copied and made read-only on construction. ``name`` labels error messages.
    """

    origin: FloatArray
    projection: FloatArray
    delta: FloatArray
    name: str = "hand"
    delta_star: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        origin = readonly(self.origin)
        projection = readonly(self.projection)
        delta = readonly(self.delta)
        if projection.ndim != 2 or projection.shape[1] != 3:
            raise InputError(f"{self.name}: projection must be (N, 3), got {projection.shape}")
        if origin.shape != (projection.shape[0],):
            raise InputError(
                f"{self.name}: origin must be ({projection.shape[0]},), got {origin.shape}"
            )
        if delta.shape != (3,) or not np.all(np.isfinite(delta)) or np.any(delta < 0):
            raise InputError(f"{self.name}: delta must be 3 finite values >= 0, got {delta}")
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "projection", projection)
        object.__setattr__(self, "delta", delta)
        object.__setattr__(self, "delta_star", readonly(inverse_scale(delta)))

    @property
    def n_joints(self) -> int:
        """Number of joints N."""
        return int(self.projection.shape[0])

    @property
    def used_axes(self) -> NDArray[np.bool_]:
        """(3,) True where the hand moves along the axis: a tagged joint and a nonzero delta."""
        return (np.linalg.norm(self.projection, axis=0) > 0) & (self.delta > 0)

    def to_subspace(self, q: ArrayLike) -> FloatArray:
        """Joint values (N,) or (T, N) -> subspace coordinates (3,) or (T, 3)."""
        arr = check_frames(q, self.n_joints, self.name, finite=False)
        return ((arr - self.origin) @ self.projection) * self.delta

    def from_subspace(self, t: ArrayLike) -> FloatArray:
        """Subspace coordinates (3,) or (T, 3) -> joint values (N,) or (T, N), not clamped."""
        arr = check_frames(t, 3, f"{self.name} subspace coordinates", finite=False)
        return ((arr * self.delta_star) @ self.projection.T) + self.origin


@dataclass(frozen=True)
class LinearMap:
    """A precomposed master -> slave subspace map ``q_s = clip(q_m @ matrix + offset)``.

    ``matrix`` is (N_master, N_slave), ``offset`` (N_slave,); ``lower`` and ``upper`` are the
    slave's joint limits. Built by :func:`compose`.
    """

    matrix: FloatArray
    offset: FloatArray
    lower: FloatArray
    upper: FloatArray

    def __post_init__(self) -> None:
        for name in ("matrix", "offset", "lower", "upper"):
            object.__setattr__(self, name, readonly(getattr(self, name)))

    def unclamped(self, q_master: FloatArray) -> FloatArray:
        """The slave's joint values before clamping, (N_slave,) or (T, N_slave)."""
        return q_master @ self.matrix + self.offset


def compose(master: Subspace, slave: Subspace) -> LinearMap:
    """The paper's master -> slave map as one affine map, with the slave's limits unset.

    q_s = (((q_m - o_m) @ A_m) * delta_m * delta_star_s) @ A_s.T + o_s
        = q_m @ M + b,  M = A_m diag(delta_m * delta_star_s) A_s.T,  b = o_s - o_m @ M.
    Limits are filled in by the caller (:class:`retarget.mappings.subspace.SubspaceMapping`).
    """
    gain = master.delta * slave.delta_star
    matrix = (master.projection * gain) @ slave.projection.T
    offset = slave.origin - master.origin @ matrix
    infinite = np.full(slave.n_joints, np.inf)
    return LinearMap(matrix=matrix, offset=offset, lower=-infinite, upper=infinite)
