#!/usr/bin/env python3
"""Write ``meshes/palm_shell.stl``, the one mesh of the two-finger test hand (binary STL).

A 40 x 20 x 60 mm box, turned 30 deg about the axis (1, 2, 3) and moved by (10, 5, 30) mm, so
that neither its centre nor its principal axes are those of the file's frame: MuJoCo's compiler
re-centres and re-orients such a mesh at its inertial frame (``mesh_pos``, ``mesh_quat``), which
is what the conversion test checks. 12 triangles, outward normals, 684 bytes; coordinates in
metres. Run from anywhere: ``python tests/data/mjcf/two_finger_hand/make_mesh.py``.
"""

from __future__ import annotations

import itertools
import math
import struct
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "meshes" / "palm_shell.stl"
HALF = np.array([0.020, 0.010, 0.030])  # half sizes, m
AXIS = np.array([1.0, 2.0, 3.0]) / math.sqrt(14.0)
ANGLE = math.radians(30.0)
SHIFT = np.array([0.010, 0.005, 0.030])  # m


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def box_triangles() -> list[np.ndarray]:
    """The 12 triangles of the box centred at 0, each wound counter-clockwise from outside."""
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=3))) * HALF
    triangles = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            face = [c for c in corners if c[axis] * sign > 0]
            centre = np.mean(face, axis=0)
            u, v = (a for a in range(3) if a != axis)
            face.sort(key=lambda c: math.atan2(c[v] - centre[v], c[u] - centre[u]))
            for tri in ([face[0], face[1], face[2]], [face[0], face[2], face[3]]):
                normal = np.cross(tri[1] - tri[0], tri[2] - tri[0])
                if normal[axis] * sign < 0:
                    tri = [tri[0], tri[2], tri[1]]
                triangles.append(np.array(tri))
    return triangles


def main() -> None:
    R = rotation(AXIS, ANGLE)
    data = bytearray(b"palm_shell: a turned, shifted box for retarget's MJCF tests".ljust(80))
    triangles = box_triangles()
    data += struct.pack("<I", len(triangles))
    for tri in triangles:
        points = tri @ R.T + SHIFT
        normal = np.cross(points[1] - points[0], points[2] - points[0])
        normal /= np.linalg.norm(normal)
        data += struct.pack("<12fH", *normal, *points.ravel(), 0)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_bytes(bytes(data))
    print("wrote", OUT, len(data), "bytes")


if __name__ == "__main__":
    main()
