"""The hand registry: descriptor folders, looked up by hand name.

Folders are searched in this order, the first holding ``NAME.toml`` wins:

1. folders given explicitly (``--registry DIR`` on the command line, ``registry=`` in Python);
2. the folders of the ``RETARGET_REGISTRY`` environment variable (separated by ``os.pathsep``);
3. the per-user folder (``$XDG_DATA_HOME/retarget/robots``, default ``~/.local/share/retarget/robots``);
4. the descriptors packaged with retarget (never written to).

``retarget add`` writes into the first of 1-3 (the per-user folder when none is given).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from retarget.errors import (
    CalibrationError,
    RegistryError,
    UnknownHandError,
    choice_list,
    close_matches,
    quote,
    shorten,
)
from retarget.io.limits import label_of, os_reason, path_exists
from retarget.model.calibration import Calibration, load_calibration
from retarget.model.descriptor import (
    HandDescriptor,
    descriptor_to_toml,
    load_descriptor,
    mirrored_descriptor,
)
from retarget.model.hand import Hand
from retarget.model.resources import robots_dir
from retarget.model.subspace import AXES
from retarget.model.urdf_tree import locate_urdf, process_urdf

RegistryArg = str | Path | Sequence[str | Path] | None


def user_registry_dir() -> Path:
    """The per-user registry folder (may not exist yet)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "retarget" / "robots"


def _as_paths(registry: RegistryArg) -> list[Path]:
    if registry is None:
        return []
    if isinstance(registry, (str, Path)):
        return [Path(registry)]
    return [Path(p) for p in registry]


def _check_folders(folders: list[Path], where: str) -> None:
    for folder in folders:
        try:
            is_file = folder.exists() and not folder.is_dir()
        except OSError as exc:
            raise RegistryError(f"{where} {label_of(folder)}: {os_reason(exc)}") from None
        if is_file:
            raise RegistryError(
                f"{where} {label_of(folder)}: is a file, not a folder of hand descriptors (*.toml)"
            )


def path_is_dir(path: Path) -> bool:
    """``path.is_dir()`` that says False for a path the system cannot look up."""
    try:
        return path.is_dir()
    except OSError:
        return False


def registry_folders(registry: RegistryArg = None, allow_missing: bool = False) -> list[Path]:
    """Every folder searched for descriptors, in precedence order (see the module docstring).

    A given folder that is a file is an error; so is one that does not exist, unless
    ``allow_missing`` (``retarget add`` creates it). Folders of ``RETARGET_REGISTRY`` and the
    per-user folder that do not exist (yet) hold no hands.
    """
    folders = _as_paths(registry)
    _check_folders(folders, "--registry")
    if not allow_missing:
        missing = [label_of(f) for f in folders if not path_is_dir(f)]
        if missing:
            raise UnknownHandError(
                f"registry folders that do not exist: {shorten(', '.join(missing), 400)}; give "
                "existing folders of hand descriptors (retarget add --registry DIR creates one)"
            )
    env = [Path(p) for p in os.environ.get("RETARGET_REGISTRY", "").split(os.pathsep) if p]
    _check_folders(env, "RETARGET_REGISTRY folder")
    folders += env
    folders.append(user_registry_dir())
    folders.append(robots_dir())
    unique: list[Path] = []
    for folder in folders:
        if folder not in unique:
            unique.append(folder)
    return unique


def writable_folder(registry: RegistryArg = None) -> Path:
    """The folder ``add`` writes to: the first explicit or environment folder, else the user's."""
    folders = _as_paths(registry)
    env = os.environ.get("RETARGET_REGISTRY", "")
    folders += [Path(p) for p in env.split(os.pathsep) if p]
    return folders[0] if folders else user_registry_dir()


def descriptor_paths(registry: RegistryArg = None, allow_missing: bool = False) -> dict[str, Path]:
    """Hand name -> descriptor file, the first folder winning for names found twice (a given
    folder must exist unless ``allow_missing``, see :func:`registry_folders`)."""
    found: dict[str, Path] = {}
    for folder in registry_folders(registry, allow_missing):
        if not path_is_dir(folder):
            continue
        for path in sorted(folder.glob("*.toml")):
            if path.is_file():
                found.setdefault(path.stem, path)
    return found


def hand_names(registry: RegistryArg = None) -> list[str]:
    """All registered hand names, sorted."""
    return sorted(descriptor_paths(registry))


_resolving: set[str] = set()


def find_descriptor(
    name: str, registry: RegistryArg = None, allow_missing: bool = False
) -> HandDescriptor:
    """The descriptor registered as ``name``; :class:`UnknownHandError` suggests close names.
    Given registry folders must exist unless ``allow_missing``."""
    paths = descriptor_paths(registry, allow_missing)
    if not isinstance(name, str):
        raise UnknownHandError(f"a hand name must be a string, got {quote(name)}")
    if name not in paths:
        missing = [label_of(f) for f in _as_paths(registry) if not path_exists(f)]
        note = f"; registry folders that do not exist: {', '.join(missing)}" if missing else ""
        hint = close_matches(name, paths) if len(name) < 100 else ""
        raise UnknownHandError(
            f"unknown hand {quote(name, 80)}{hint}; registered hands: "
            f"{choice_list(sorted(paths))} (add one with: retarget add MODEL.urdf|MODEL.xml "
            f"--name NAME; tags are worked out from the kinematics){note}"
        )
    descriptor = load_descriptor(paths[name])
    if descriptor.mirror_of is not None:
        if descriptor.mirror_of == name or descriptor.mirror_of in _resolving:
            raise RegistryError(
                f"{paths[name]}: mirror_of = {quote(descriptor.mirror_of, 80)} leads back to "
                f"{name!r}; "
                "name a hand described by its own model"
            )
        _resolving.add(name)
        try:
            base = find_descriptor(descriptor.mirror_of, registry, allow_missing)
        finally:
            _resolving.discard(name)
        descriptor = mirrored_descriptor(base, descriptor)
    if descriptor.name != name:
        raise RegistryError(
            f"{paths[name]}: the file is named {name!r} but its name field says "
            f"{quote(descriptor.name, 80)}; make them equal"
        )
    return descriptor


@dataclass(frozen=True)
class HandSummary:
    """One row of ``retarget list``: read from the descriptor and the URDF text only."""

    name: str
    dof: int
    kind: str
    side: str
    source: str
    tags: str
    description: str
    path: Path


def summarize(descriptor: HandDescriptor) -> HandSummary:
    """A :class:`HandSummary` without building the Pinocchio model (fast)."""
    source = process_urdf(descriptor)
    counts = dict.fromkeys((*AXES, "none"), 0)
    for tag in descriptor.joints.values():
        counts[tag.lstrip("-")] += 1
    origin = descriptor.urdf
    if descriptor.root_link:
        origin += f" [{descriptor.root_link}]"
    return HandSummary(
        name=descriptor.name,
        dof=len(source.actuated_joints),
        kind=descriptor.kind,
        side=descriptor.side,
        source=origin,
        tags=", ".join(f"{k} {v}" for k, v in counts.items() if v),
        description=descriptor.description,
        path=descriptor.source or Path(),
    )


#: one file a hand is built from, as (path, modification time [ns], size [bytes])
FileStamp = tuple[str, int, int]
_CACHE: dict[tuple[str, tuple[FileStamp, ...]], Hand] = {}


def clear_cache() -> None:
    """Forget hands loaded so far (not needed after an edit: the cache key sees it)."""
    _CACHE.clear()


def _stamp(path: Path) -> FileStamp:
    try:
        info = path.stat()
    except OSError:
        return (str(path), -1, -1)
    return (str(path), info.st_mtime_ns, info.st_size)


def source_files(descriptor: HandDescriptor) -> tuple[Path, ...]:
    """Every file a hand is built from: the descriptor, its URDF, its delta poses file."""
    files = [descriptor.source] if descriptor.source is not None else []
    files.append(locate_urdf(descriptor))
    if descriptor.delta.poses is not None:
        files.append(descriptor.delta.poses)
    return tuple(files)


def cached_hand(descriptor: HandDescriptor) -> Hand:
    """One :class:`~retarget.model.hand.Hand` per version of the files it is built from.

    The key holds the path, modification time and size of the descriptor, the URDF and the
    poses file, so an edit of any of them is picked up by the next call (no restart). Hands
    are immutable and shared; consumers keep their kinematic state themselves.
    """
    key = (
        descriptor_to_toml(descriptor),
        tuple(_stamp(p) for p in source_files(descriptor)),
    )
    hand = _CACHE.get(key)
    if hand is None:
        hand = _CACHE[key] = Hand(descriptor)
    return hand


def as_calibration(calibration: Calibration | str | Path | None) -> Calibration | None:
    """A :class:`~retarget.model.calibration.Calibration` from itself or a file path."""
    if calibration is None or isinstance(calibration, Calibration):
        return calibration
    if isinstance(calibration, (str, Path)):
        return load_calibration(calibration)
    raise CalibrationError(
        f"calibration must be a Calibration or a calibration file path, got {calibration!r}"
    )


def list_hands(registry: RegistryArg = None) -> list[HandSummary]:
    """Every registered hand (name, DOF, source, tags summary), sorted by name."""
    return [summarize(find_descriptor(name, registry)) for name in hand_names(registry)]


def load_hand(
    name: str,
    registry: RegistryArg = None,
    calibration: Calibration | str | Path | None = None,
) -> Hand:
    """The registered hand ``name`` (joint names, limits, frames, subspace); with an operator
    ``calibration`` (a :class:`~retarget.model.calibration.Calibration` or a file) its origin
    and delta."""
    hand = cached_hand(find_descriptor(name, registry))
    cal = as_calibration(calibration)
    return hand.with_calibration(cal) if cal is not None else hand
