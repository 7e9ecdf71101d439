"""Wrist-pose streams: CSV files of timed rigid poses (a tracker on the back of the hand).

CSV layout: a header row ``time,x,y,z,qx,qy,qz,qw`` (any column order; lines starting with
``#`` are comments), then one pose per row: ``time`` in seconds (non-decreasing), the position
``x, y, z`` in metres and the orientation as a unit quaternion in the order **x, y, z, w**
(scalar last, as Pinocchio and ROS write it), all in the tracker's frame. Each row is the
transform ``T_tracker_wrist`` from the tracked body to the tracker's frame.

Quaternions within :data:`QUAT_NORM_TOLERANCE` of unit length are normalised; a zero or
clearly non-unit quaternion is an error naming its line. Writes are atomic.
"""

from __future__ import annotations

import csv
import io
import math
from array import array
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.errors import PoseFileError, close_matches, quote, shorten
from retarget.io.files import atomic_path
from retarget.io.limits import (
    MAX_COLUMNS,
    MAX_DATA_BYTES,
    MAX_FIELD_CHARS,
    MAX_NUMBER,
    duplicates,
    label_of,
    read_limited,
)
from retarget.transforms import matrix_to_quat, quat_to_matrix

FloatArray = NDArray[np.float64]

COLUMNS: tuple[str, ...] = ("time", "x", "y", "z", "qx", "qy", "qz", "qw")
QUAT_NORM_TOLERANCE = 1e-2
HEADER_COMMENT = (
    "# wrist poses: time [s]; position x, y, z [m]; orientation quaternion qx, qy, qz, qw "
    "(order x, y, z, w; scalar last); tracker frame"
)


@dataclass(frozen=True)
class PoseStream:
    """Timed wrist poses: ``time`` (T,) [s], ``position`` (T, 3) [m] and ``quat_xyzw`` (T, 4)
    unit quaternions (x, y, z, w), each the transform from the tracked body to the tracker
    frame."""

    time: FloatArray
    position: FloatArray
    quat_xyzw: FloatArray
    source: str = "<memory>"

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def matrices(self) -> FloatArray:
        """The poses as homogeneous transforms ``T_tracker_wrist``, (T, 4, 4)."""
        out = np.zeros((len(self), 4, 4))
        out[:, :3, :3] = quat_to_matrix(self.quat_xyzw)
        out[:, :3, 3] = self.position
        out[:, 3, 3] = 1.0
        return out

    @classmethod
    def from_matrices(
        cls, time: ArrayLike, matrices: ArrayLike, source: str = "<memory>"
    ) -> PoseStream:
        """A stream from (T,) times [s] and (T, 4, 4) transforms."""
        mats = np.asarray(matrices, dtype=float)
        return cls(
            time=np.asarray(time, dtype=float),
            position=mats[:, :3, 3].copy(),
            quat_xyzw=matrix_to_quat(mats[:, :3, :3]),
            source=source,
        )


def _number(text: str, source: str, line: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise PoseFileError(
            f"{source}: line {line}, column {column!r}: {quote(text)} is not a number"
        ) from None
    if not math.isfinite(value) or abs(value) > MAX_NUMBER:
        raise PoseFileError(
            f"{source}: line {line}, column {column!r}: value {quote(text)} is not finite "
            f"within +-{MAX_NUMBER:g}; every value must be a finite number (seconds, metres, "
            "quaternion components)"
        )
    return value


def _rows(path: Path, source: str) -> Iterator[tuple[int, list[str]]]:
    """The non-blank, non-comment rows of a pose CSV with their line numbers (bounded; decoded
    as they are read)."""
    raw = read_limited(path, PoseFileError, source, limit=MAX_DATA_BYTES, kind="CSV file")
    reader = csv.reader(io.TextIOWrapper(io.BytesIO(raw), encoding="utf-8", newline=""))
    try:
        for row in reader:
            if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#"):
                if len(row) > MAX_COLUMNS:
                    raise PoseFileError(
                        f"{source}: line {reader.line_num} has {len(row):,} values; at most "
                        f"{MAX_COLUMNS:,} are read (the header names {len(COLUMNS)})"
                    )
                yield reader.line_num, row
    except UnicodeDecodeError:
        raise PoseFileError(f"{source}: not a text CSV file") from None
    except csv.Error as exc:
        reason = str(exc)
        if "field larger than field limit" in reason:
            reason = f"a field is longer than {MAX_FIELD_CHARS:,} characters"
        raise PoseFileError(
            f"{source}: line {reader.line_num}: not a readable CSV row ({shorten(reason, 120)})"
        ) from None


def read_pose_stream(path: str | Path, tolerance: float = QUAT_NORM_TOLERANCE) -> PoseStream:
    """Read a wrist-pose CSV (layout in the module docstring).

    Raises :class:`PoseFileError` naming the file, line and column for: a missing file, missing
    or unknown columns, a row of the wrong length, a value that is not a finite number, a
    quaternion whose norm is zero or differs from 1 by more than ``tolerance`` (those within
    it are normalised), or time going backwards. Bounded like every reader
    (:mod:`retarget.io.limits`).
    """
    path = Path(path)
    source = label_of(path)
    numbered = _rows(path, source)
    expected = ", ".join(COLUMNS)
    first = next(numbered, None)
    if first is None:
        raise PoseFileError(f"{source}: empty file; expected a header row: {expected}")
    header_line, header_row = first
    header = [h.strip() for h in header_row]
    unknown = [h for h in header if h not in COLUMNS]
    if unknown:
        hints = "".join(close_matches(u, COLUMNS) for u in unknown[:1] if len(u) < 100)
        raise PoseFileError(
            f"{source}: line {header_line}: unknown column(s) "
            f"{shorten(', '.join(map(quote, unknown[:10])), 200)}"
            f"{hints}; the header must name exactly: {expected} (quaternion order x, y, z, w)"
        )
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise PoseFileError(
            f"{source}: line {header_line}: missing column(s) {', '.join(missing)}; the header "
            f"must name: {expected} (quaternion order x, y, z, w)"
        )
    dupes = duplicates(header)
    if dupes:
        raise PoseFileError(f"{source}: line {header_line}: columns named twice: {dupes}")
    order = [header.index(c) for c in COLUMNS]
    flat = array("d")
    lines = array("q")
    for line, row in numbered:
        if len(row) != len(header):
            raise PoseFileError(
                f"{source}: line {line} has {len(row)} values, the header has {len(header)}"
            )
        for k, c in enumerate(order):
            flat.append(_number(row[c].strip(), source, line, COLUMNS[k]))
        lines.append(line)
    if not lines:
        raise PoseFileError(f"{source}: no pose rows after the header")
    values = np.frombuffer(flat, dtype=float).reshape(len(lines), len(COLUMNS)).copy()
    time, position, quat = values[:, 0], values[:, 1:4], values[:, 4:8]
    norms = np.linalg.norm(quat, axis=1)
    bad = np.abs(norms - 1.0) > tolerance
    if bad.any():
        r = int(np.argmax(bad))
        kind = "zero" if norms[r] < 1e-12 else f"not unit (norm {norms[r]:.6g})"
        raise PoseFileError(
            f"{source}: line {lines[r]}: quaternion (qx, qy, qz, qw) = "
            f"{tuple(float(v) for v in quat[r])} is {kind}; a unit quaternion is expected "
            f"(norms within {tolerance:g} of 1 are normalised)"
        )
    quat = quat / norms[:, None]
    back = np.diff(time) < 0
    if back.any():
        r = int(np.argmax(back)) + 1
        raise PoseFileError(
            f"{source}: line {lines[r]}: time goes backwards ({time[r - 1]:.6g} -> "
            f"{time[r]:.6g} s); times must be non-decreasing seconds"
        )
    return PoseStream(time=time, position=position, quat_xyzw=quat, source=str(path))


def write_pose_stream(
    path: str | Path, stream: PoseStream, comment: str = HEADER_COMMENT, force: bool = False
) -> None:
    """Write a wrist-pose CSV atomically (a ``#`` comment line stating units and the quaternion
    order, the header :data:`COLUMNS`, then full-precision rows); through a symbolic link or
    into a non-regular file only with ``force``."""
    path = Path(path)
    if path.suffix.lower() != ".csv":
        raise PoseFileError(
            f"{label_of(path)}: wrist poses are written as .csv, got {quote(path.suffix, 40)}"
        )
    with (
        atomic_path(path, force=force) as tmp,
        tmp.open("w", newline="", encoding="utf-8") as handle,
    ):
        if comment:
            handle.write(comment.rstrip("\n") + "\n")
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(COLUMNS)
        data = np.column_stack([stream.time, stream.position, stream.quat_xyzw])
        for row in data:
            writer.writerow([repr(float(v)) for v in row])
