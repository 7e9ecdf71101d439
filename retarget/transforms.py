"""Rigid transforms, the one owner: 4x4 homogeneous matrices [m], URDF roll-pitch-yaw [rad],
unit quaternions in the order x, y, z, w (scalar last, as Pinocchio), rotation angles.

Transforms are named by direction (``T_a_b`` maps coordinates in frame b into frame a). Every
function accepts one transform or a stack (..., 4, 4) where it says so.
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


def matrix_to_rpy(rotation: ArrayLike) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw [rad] of a rotation (3, 3), the inverse of :func:`rpy_matrix`
    (pitch in [-pi/2, pi/2]; at pitch = +-pi/2 the roll is taken as 0)."""
    R = np.asarray(rotation, dtype=float)
    pitch = math.asin(max(-1.0, min(1.0, -float(R[2, 0]))))
    if abs(float(R[2, 0])) > 1.0 - 1e-12:
        return (0.0, pitch, math.atan2(-float(R[0, 1]), float(R[1, 1])))
    roll = math.atan2(float(R[2, 1]), float(R[2, 2]))
    yaw = math.atan2(float(R[1, 0]), float(R[0, 0]))
    return (roll, pitch, yaw)


def transform(xyz: ArrayLike = (0.0, 0.0, 0.0), rotation: ArrayLike | None = None) -> FloatArray:
    """A 4x4 homogeneous transform from a translation [m] and a (3, 3) rotation."""
    out = np.eye(4)
    out[:3, 3] = np.asarray(xyz, dtype=float)
    if rotation is not None:
        out[:3, :3] = np.asarray(rotation, dtype=float)
    return out


def translation(xyz: ArrayLike) -> FloatArray:
    """A 4x4 pure translation by ``xyz`` [m]."""
    return transform(xyz)


def rotation_z(angle: float) -> FloatArray:
    """A 4x4 rotation about z by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return transform(rotation=[[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def inverse_transform(T: ArrayLike) -> FloatArray:
    """The inverse of rigid transforms (..., 4, 4): ``R^T``, ``-R^T p``."""
    arr = np.asarray(T, dtype=float)
    out = np.zeros_like(arr)
    R_t = np.swapaxes(arr[..., :3, :3], -1, -2)
    out[..., :3, :3] = R_t
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", R_t, arr[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def rotation_angle(R: ArrayLike) -> float:
    """The angle [rad] of a rotation matrix (3, 3), in [0, pi], accurate near 0 and near pi."""
    m = np.asarray(R, dtype=float)
    c = (m[0, 0] + m[1, 1] + m[2, 2] - 1.0) / 2.0
    s = 0.5 * math.sqrt(
        (m[2, 1] - m[1, 2]) ** 2 + (m[0, 2] - m[2, 0]) ** 2 + (m[1, 0] - m[0, 1]) ** 2
    )
    return math.atan2(s, c)


def quat_to_matrix(quat_xyzw: ArrayLike) -> FloatArray:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4) in the order x, y, z, w."""
    q = np.asarray(quat_xyzw, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty((*q.shape[:-1], 3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def matrix_to_quat(rotation: ArrayLike) -> FloatArray:
    """Unit quaternions (..., 4), order x, y, z, w with w >= 0, from rotation matrices
    (..., 3, 3) (Shepperd's method: the largest of w, x, y, z is computed first)."""
    r = np.asarray(rotation, dtype=float)
    flat = r.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for k, m in enumerate(flat):
        trace = m[0, 0] + m[1, 1] + m[2, 2]
        diag = (trace, m[0, 0], m[1, 1], m[2, 2])
        i = int(np.argmax(diag))
        if i == 0:
            s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
            q = (
                (m[2, 1] - m[1, 2]) / s,
                (m[0, 2] - m[2, 0]) / s,
                (m[1, 0] - m[0, 1]) / s,
                s / 4,
            )
        elif i == 1:
            s = 2.0 * math.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))
            q = (
                s / 4,
                (m[0, 1] + m[1, 0]) / s,
                (m[0, 2] + m[2, 0]) / s,
                (m[2, 1] - m[1, 2]) / s,
            )
        elif i == 2:
            s = 2.0 * math.sqrt(max(1.0 - m[0, 0] + m[1, 1] - m[2, 2], 0.0))
            q = (
                (m[0, 1] + m[1, 0]) / s,
                s / 4,
                (m[1, 2] + m[2, 1]) / s,
                (m[0, 2] - m[2, 0]) / s,
            )
        else:
            s = 2.0 * math.sqrt(max(1.0 - m[0, 0] - m[1, 1] + m[2, 2], 0.0))
            q = (
                (m[0, 2] + m[2, 0]) / s,
                (m[1, 2] + m[2, 1]) / s,
                s / 4,
                (m[1, 0] - m[0, 1]) / s,
            )
        quat = np.array(q)
        quat /= np.linalg.norm(quat)
        out[k] = quat if quat[3] >= 0 else -quat
    return out.reshape(*r.shape[:-2], 4)
