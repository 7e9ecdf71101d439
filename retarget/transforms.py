"""Rigid transforms: 4x4 homogeneous matrices [m] and URDF roll-pitch-yaw rotations [rad].

Transforms are named by direction (``T_a_b`` maps coordinates in frame b into frame a).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def rpy_matrix(rpy: ArrayLike) -> FloatArray:
    """Rotation (3, 3) from URDF roll-pitch-yaw [rad]: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in np.asarray(rpy, dtype=float))
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def transform(xyz: ArrayLike = (0.0, 0.0, 0.0), rotation: ArrayLike | None = None) -> FloatArray:
    """A 4x4 homogeneous transform from a translation [m] and a (3, 3) rotation."""
    out = np.eye(4)
    out[:3, 3] = np.asarray(xyz, dtype=float)
    if rotation is not None:
        out[:3, :3] = np.asarray(rotation, dtype=float)
    return out


def inverse_transform(T: FloatArray) -> FloatArray:
    """The inverse of a rigid 4x4 transform."""
    out = np.eye(4)
    rt = T[:3, :3].T
    out[:3, :3] = rt
    out[:3, 3] = -rt @ T[:3, 3]
    return out
