"""Limits on everything read from outside, and the bounded readers that enforce them.

Every file the project reads goes through these readers, so no input can make it read without
end, allocate without bound, recurse too deep, hang on a FIFO or carry a number that overflows
later. Each violation is one error naming the file, the field and the limit:

==========================  =====================================================================
:data:`MAX_TEXT_BYTES`      4 MiB: descriptors, joint tables, layouts (TOML), calibration, glove
                            calibration and frame calibration files (JSON), authors' XML
:data:`MAX_DATA_BYTES`      512 MiB: recordings (CSV, NPZ), wrist-pose CSV, keypoint NPZ, device
                            text; also the arrays of one NPZ file, uncompressed, together
:data:`MAX_COLUMNS`         1,024 columns in a CSV header or names in an NPZ ``joint_names``
:data:`MAX_FIELD_CHARS`     131,072 characters in one CSV field (the ``csv`` module's limit)
:data:`MAX_DEPTH`           32 levels of nested arrays / tables in JSON and TOML
:data:`MAX_NUMBER`          every number finite, ``|x| <= 1e12`` (integers too, before any
                            conversion); JSON integers have at most 16 digits
==========================  =====================================================================

Inputs must be regular files: a FIFO, a device or a socket is refused before it is read (so a
FIFO with no writer cannot stall a command).
"""

from __future__ import annotations

import errno
import json
import math
import os
import stat
import sys
import zipfile
import zlib
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from retarget.errors import RetargetError, quote, shorten

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

MAX_TEXT_BYTES = 4 * 2**20
MAX_DATA_BYTES = 512 * 2**20
MAX_COLUMNS = 1024
MAX_FIELD_CHARS = 131_072
MAX_DEPTH = 32
MAX_NUMBER = 1e12
MAX_INT_DIGITS = 16
NUMBER_RANGE = "a finite number within +-1e12"

_NPY_MAGIC = b"\x93NUMPY"
#: what a damaged archive can raise while it is read (zipfile, zlib, bz2, lzma, numpy's header)
_ARCHIVE_ERRORS: tuple[type[BaseException], ...] = (
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    zlib.error,
    NotImplementedError,
    RuntimeError,
    EOFError,
    OSError,
    ValueError,
    TypeError,
    KeyError,
    OverflowError,
    SyntaxError,
)
try:
    import lzma

    _ARCHIVE_ERRORS += (lzma.LZMAError,)
except ImportError:  # pragma: no cover - Python built without lzma
    pass


def label_of(path: str | Path) -> str:
    """A path as it appears in messages: shortened to about 200 characters."""
    return shorten(str(path))


def os_reason(exc: OSError) -> str:
    """What went wrong with a path, in words (a too-long path says so)."""
    if exc.errno == errno.ENAMETOOLONG:
        return "path too long for the file system (at most 255 characters per name)"
    return exc.strerror or type(exc).__name__


def _file_kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "character device"
    if stat.S_ISBLK(mode):
        return "block device"
    if stat.S_ISSOCK(mode):
        return "socket"
    return "special file"


@contextmanager
def open_limited(
    path: str | Path,
    error: type[RetargetError],
    label: str,
    *,
    limit: int,
    kind: str,
    missing: str | None = None,
) -> Iterator[IO[bytes]]:
    """Open ``path`` for reading after checking it is a regular file of at most ``limit``
    bytes; every refusal is one ``error`` starting with ``label`` (``missing`` replaces the
    message for a file that does not exist)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise error(missing or f"{label}: file not found") from None
    except IsADirectoryError:
        raise error(f"{label}: is a folder, not a {kind}") from None
    except OSError as exc:
        raise error(f"{label}: cannot read: {os_reason(exc)}") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise error(f"{label}: is a folder, not a {kind}")
        if not stat.S_ISREG(info.st_mode):
            raise error(
                f"{label}: is a {_file_kind(info.st_mode)}, not a regular file; give a {kind}"
            )
        if info.st_size > limit:
            raise error(too_big(label, info.st_size, limit, kind))
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        handle = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with handle:
        yield handle


def too_big(label: str, size: int, limit: int, kind: str) -> str:
    """The message for a file over its size limit."""
    return f"{label}: {size:,} bytes; a {kind} may have at most {limit:,} bytes"


def read_limited(
    path: str | Path,
    error: type[RetargetError],
    label: str,
    *,
    limit: int,
    kind: str,
    missing: str | None = None,
) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (see :func:`open_limited`)."""
    with open_limited(path, error, label, limit=limit, kind=kind, missing=missing) as handle:
        try:
            data = handle.read(limit + 1)
        except OSError as exc:
            raise error(f"{label}: cannot read: {os_reason(exc)}") from None
    if len(data) > limit:  # grew while being read
        raise error(too_big(label, len(data), limit, kind))
    return data


# ----------------------------------------------------------------------------- numbers, trees
def number_in_range(value: object) -> float | None:
    """``value`` as a float when it is an int or a float (not a bool), finite and within
    +-:data:`MAX_NUMBER`; else None. Huge integers are compared exactly, never converted."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if not -MAX_NUMBER <= value <= MAX_NUMBER:
        return None
    return float(value)


def _join(where: str, key: object) -> str:
    if isinstance(key, int):
        return f"{where}[{key}]"
    text = shorten(str(key), 80)
    return f"{where}.{text}" if where else text


class _Digits(str):
    """A JSON integer with more than :data:`MAX_INT_DIGITS` digits, kept as its text."""


def _json_int(text: str) -> int | _Digits:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        return _Digits(text)
    return int(text)


def _out_of_range(value: object) -> str | None:
    """What is wrong with a parsed scalar, or None when it is fine."""
    if isinstance(value, _Digits):
        return f"an integer of {len(value.lstrip('-')):,} digits is not {NUMBER_RANGE}"
    numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
    if numeric and number_in_range(value) is None:
        return f"{quote(value)} is not {NUMBER_RANGE}"
    return None


def check_tree(data: object, error: type[RetargetError], label: str) -> None:
    """Raise ``error`` for nesting deeper than :data:`MAX_DEPTH` or a number that is not
    finite within +-:data:`MAX_NUMBER` anywhere in parsed JSON / TOML ``data``; the message
    names the field (``origin[3]``, ``delta.spread``)."""
    stack: list[tuple[object, str, int]] = [(data, "", 0)]
    while stack:
        value, where, depth = stack.pop()
        if isinstance(value, Mapping):
            children: Any = value.items()
        elif isinstance(value, (list, tuple)):
            children = enumerate(value)
        else:
            problem = _out_of_range(value)
            if problem is not None:
                raise error(f"{label}: field {shorten(where or '(top)', 120)!r}: {problem}")
            continue
        if depth >= MAX_DEPTH:
            raise error(
                f"{label}: field {shorten(where, 120)!r}: nested deeper than {MAX_DEPTH} levels"
            )
        for key, child in children:
            stack.append((child, _join(where, key), depth + 1))


def parse_json_text(text: str, error: type[RetargetError], label: str, what: str) -> Any:
    """Parse JSON ``text`` within the limits (depth, numbers); ``what`` names the file kind."""
    try:
        data = json.loads(text, parse_int=_json_int)
    except RecursionError:
        raise error(f"{label}: not a JSON {what}: nested deeper than {MAX_DEPTH} levels") from None
    except ValueError as exc:  # JSONDecodeError
        raise error(f"{label}: not a JSON {what}: {shorten(exc)}") from None
    check_tree(data, error, label)
    return data


def parse_toml_text(
    text: str, error: type[RetargetError], label: str, bad: str = "not valid TOML"
) -> dict[str, Any]:
    """Parse TOML ``text`` within the limits (depth, numbers); a failure reads
    ``LABEL: BAD: why``."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{label}: {bad}: {shorten(exc)}") from None
    except RecursionError:
        raise error(f"{label}: {bad}: nested deeper than {MAX_DEPTH} levels") from None
    except ValueError as exc:  # an integer beyond Python's digit limit
        raise error(
            f"{label}: {bad}: {shorten(exc, 120)}; numbers must be {NUMBER_RANGE}"
        ) from None
    check_tree(data, error, label)
    return data


# ----------------------------------------------------------------------------- NPZ archives
def _read_member(
    archive: zipfile.ZipFile,
    info: zipfile.ZipInfo,
    name: str,
    error: type[RetargetError],
    label: str,
) -> NDArray[Any]:
    with archive.open(info) as member:
        version = np.lib.format.read_magic(member)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(member)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(member)
        else:
            raise error(f"{label}: array {name!r}: unsupported .npy format version {version}")
        if dtype.hasobject:
            raise error(
                f"{label}: array {name!r} holds Python objects; only numbers and text are read "
                "(pickles are never loaded)"
            )
        count = math.prod(shape)
        if dtype.itemsize == 0 or count * dtype.itemsize > info.file_size:
            raise error(
                f"{label}: array {name!r}: its header declares shape {shape} of {dtype}, more "
                "data than the archive holds for it"
            )
        data = member.read(count * dtype.itemsize)
    if len(data) != count * dtype.itemsize:
        raise error(f"{label}: array {name!r}: cut short (damaged archive)")
    flat = np.frombuffer(data, dtype=dtype, count=count).copy()
    return flat.reshape(shape, order="F" if fortran else "C")


def read_npz_arrays(
    path: str | Path,
    error: type[RetargetError],
    label: str,
    wanted: Sequence[str],
    missing: str | None = None,
) -> tuple[dict[str, NDArray[Any]], tuple[str, ...]]:
    """The arrays ``wanted`` that an ``.npz`` file holds (and the names of all it holds),
    within :data:`MAX_DATA_BYTES` on disk and uncompressed, never unpickling; a damaged
    archive is one ``error``."""
    with open_limited(
        path, error, label, limit=MAX_DATA_BYTES, kind="NPZ file", missing=missing
    ) as handle:
        try:
            head = handle.read(len(_NPY_MAGIC))
            if head == _NPY_MAGIC:
                raise error(f"{label}: a .npy array, not an .npz archive of named arrays")
            handle.seek(0)
            with zipfile.ZipFile(handle) as archive:
                members = {
                    info.filename[: -len(".npy")]: info
                    for info in archive.infolist()
                    if info.filename.endswith(".npy")
                }
                names = tuple(sorted(members))
                budget = MAX_DATA_BYTES
                arrays: dict[str, NDArray[Any]] = {}
                for name in wanted:
                    info = members.get(name)
                    if info is None:
                        continue
                    if info.file_size > budget:
                        raise error(
                            f"{label}: array {name!r} is {info.file_size:,} bytes uncompressed; "
                            f"the arrays of an NPZ file may have at most {MAX_DATA_BYTES:,} "
                            "bytes in all"
                        )
                    budget -= info.file_size
                    arrays[name] = _read_member(archive, info, name, error, label)
        except RetargetError:
            raise
        except MemoryError:
            raise error(f"{label}: not a readable NPZ file: out of memory") from None
        except _ARCHIVE_ERRORS as exc:
            reason = shorten(f"{type(exc).__name__}: {exc}", 160)
            raise error(f"{label}: not a readable NPZ file ({reason})") from None
    return arrays, names


def check_array_kind(
    array: NDArray[Any], kinds: str, error: type[RetargetError], label: str, name: str, what: str
) -> None:
    """Raise ``error`` unless ``array``'s dtype kind is one of ``kinds`` (numpy's codes)."""
    if array.dtype.kind not in kinds:
        raise error(f"{label}: array {name!r} holds {array.dtype}, expected {what}")


def check_column_count(count: int, error: type[RetargetError], label: str, what: str) -> None:
    """Raise ``error`` when a header (or name list) has more than :data:`MAX_COLUMNS` entries."""
    if count > MAX_COLUMNS:
        raise error(f"{label}: {what} has {count:,} columns; at most {MAX_COLUMNS:,} are read")


def duplicates(names: Sequence[str]) -> list[str]:
    """The names that occur more than once, sorted (linear time)."""
    seen: set[str] = set()
    twice: set[str] = set()
    for name in names:
        if name in seen:
            twice.add(name)
        seen.add(name)
    return sorted(twice)


def path_exists(path: Path) -> bool:
    """``path.exists()`` that says False for a path the system cannot even look up (too long)."""
    try:
        return path.exists()
    except OSError:
        return False


def path_is_file(path: Path) -> bool:
    """``path.is_file()`` that says False for a path the system cannot even look up."""
    try:
        return path.is_file()
    except OSError:
        return False
