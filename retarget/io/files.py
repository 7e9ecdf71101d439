"""Files in and out: atomic writes, checks before long work, JSON reading.

Every writer goes through :func:`atomic_path`, so a file appears complete or not at all; every
command checks its outputs with :func:`check_writable` (and :func:`refuse_overwriting`) before
it starts work that would otherwise end in a refusal.

An output that is a symbolic link (dangling or not) or not a regular file (a device node, a
FIFO, a socket) is refused unless ``force`` is given (``--force``): then a link is followed
and its target written (atomically), and a device or FIFO is written into in place.
"""

from __future__ import annotations

import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from retarget.errors import OutputError, RetargetError
from retarget.io.limits import (
    MAX_TEXT_BYTES,
    label_of,
    os_reason,
    parse_json_text,
    read_limited,
)


def _special_kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device node"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def output_target(path: str | Path, force: bool = False) -> tuple[Path, bool]:
    """The file an output ``path`` really writes, and whether it is written in place.

    A missing path or a regular file: itself, atomically. A folder is refused. A symbolic link
    (dangling or not) or a non-regular file (device node, FIFO, socket) is refused with one
    :class:`~retarget.errors.OutputError` unless ``force``: then a link is followed (its
    target written atomically) and a device or FIFO is written in place.
    """
    path = Path(path)
    label = label_of(path)
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        return path, False
    except NotADirectoryError:
        raise OutputError(f"{label}: the folder {label_of(path.parent)} is not a folder") from None
    except OSError as exc:
        raise OutputError(f"{label}: cannot write: {os_reason(exc)}") from None
    if stat.S_ISLNK(info.st_mode):
        try:
            link = os.readlink(path)
        except OSError:
            link = "?"
        if not force:
            dangling = "" if path.exists() else ", which does not exist"
            raise OutputError(
                f"{label}: is a symbolic link (to {label_of(link)}{dangling}); refusing to "
                "replace it; remove it, give another output, or pass --force (force=True) to "
                "write to its target"
            )
        real = Path(os.path.realpath(path))
        if real.is_symlink():
            raise OutputError(f"{label}: is a loop of symbolic links; give another output")
        return output_target(real, force=True)
    if stat.S_ISDIR(info.st_mode):
        raise OutputError(f"{label}: is a folder; give a file path")
    if not stat.S_ISREG(info.st_mode):
        if not force:
            raise OutputError(
                f"{label}: is {_special_kind(info.st_mode)}, not a regular file; refusing to "
                "write to it; give a file path, or pass --force (force=True) to write into it"
            )
        return path, True
    return path, False


@contextmanager
def atomic_path(path: Path, make_parents: bool = False, force: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on error it is
    removed, so no partial output file is ever left behind.

    The finished file gets the usual permissions (0666 less the umask). A missing parent folder
    is an :class:`~retarget.errors.OutputError` unless ``make_parents`` (registry folders); so are
    a target that is a folder, a symbolic link or not a regular file (unless ``force``, see
    :func:`output_target`) and any operating-system refusal (permissions, read-only places).
    """
    path = Path(path)
    label = label_of(path)
    target, in_place = output_target(path, force)
    if in_place:
        with _write_in_place(path, target) as tmp_path:
            yield tmp_path
        return
    if not make_parents or target.parent.is_dir():
        check_writable(target, force=force)
    else:
        if target.parent.exists():
            raise OutputError(f"{label}: {label_of(target.parent)} is not a folder")
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(
                f"{label}: cannot create the folder {label_of(target.parent)}: {os_reason(exc)}"
            ) from None
    try:
        fd, tmp = tempfile.mkstemp(
            prefix=f".{target.name[:64]}.", suffix=target.suffix[:16], dir=target.parent
        )
    except OSError as exc:
        raise OutputError(f"{label}: cannot write here: {os_reason(exc)}") from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        try:
            yield tmp_path
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp_path, 0o666 & ~umask)
            os.replace(tmp_path, target)
        except OSError as exc:
            raise OutputError(f"{label}: cannot write: {os_reason(exc)}") from None
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


@contextmanager
def _write_in_place(path: Path, target: Path) -> Iterator[Path]:
    """A forced write into a device or FIFO: the content goes to a scratch file first, then is
    copied into ``target`` in one pass (nothing reaches it when the writer fails)."""
    with tempfile.TemporaryDirectory(prefix="retarget-out-") as scratch:
        tmp_path = Path(scratch) / (target.name[:64] or "out")
        yield tmp_path
        try:
            with tmp_path.open("rb") as source, target.open("wb") as sink:
                shutil.copyfileobj(source, sink)
        except FileNotFoundError:
            return  # the writer wrote nothing
        except OSError as exc:
            raise OutputError(f"{label_of(path)}: cannot write: {os_reason(exc)}") from None


def check_writable(path: str | Path, force: bool = False) -> None:
    """Raise :class:`~retarget.errors.OutputError` unless a file could be written at ``path``
    (checked before long work, so that it does not end in a refusal); a symbolic link or a
    non-regular file is refused unless ``force`` (see :func:`output_target`)."""
    path = Path(path)
    label = label_of(path)
    target, in_place = output_target(path, force)
    if in_place:
        if not os.access(target, os.W_OK):
            raise OutputError(f"{label}: cannot write: permission denied")
        return
    try:
        parent_ok = target.parent.is_dir()
    except OSError as exc:
        raise OutputError(f"{label}: cannot write: {os_reason(exc)}") from None
    if not parent_ok:
        raise OutputError(f"{label}: the folder {label_of(target.parent)} does not exist")
    # Permission bits do not tell everything (root in /proc, read-only mounts): really create
    # and remove a probe file beside the target.
    try:
        fd, probe = tempfile.mkstemp(
            prefix=f".{target.name[:64]}.", suffix=".probe", dir=target.parent
        )
    except OSError as exc:
        raise OutputError(
            f"{label}: cannot write in the folder {label_of(target.parent)}: {os_reason(exc)}"
        ) from None
    os.close(fd)
    os.unlink(probe)


def refuse_overwriting(output: str | Path, *inputs: str | Path | None) -> None:
    """Raise :class:`~retarget.errors.OutputError` when ``output`` is one of the ``inputs``."""
    try:
        target = Path(output).resolve()
        resolved = [(item, Path(item).resolve()) for item in inputs if item is not None]
    except OSError as exc:
        raise OutputError(f"{label_of(output)}: cannot write: {os_reason(exc)}") from None
    for item, path in resolved:
        if path == target:
            raise OutputError(
                f"{label_of(output)}: the output would overwrite the input {label_of(item)}; "
                "choose another output path"
            )


def read_json(path: str | Path, error: type[RetargetError], what: str) -> Any:
    """Parse a JSON file, turning every way it can fail into one ``error`` naming ``what``.

    Bounded (:mod:`retarget.io.limits`): at most 4 MiB, 32 levels deep, every number finite
    within +-1e12 (integers of at most 16 digits).
    """
    label = label_of(path)
    data = read_limited(
        path,
        error,
        label,
        limit=MAX_TEXT_BYTES,
        kind=what,
        missing=f"{what} not found: {label}",
    )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{label}: not a JSON {what}: not UTF-8 text (byte {exc.start})") from None
    return parse_json_text(text, error, label, what)
