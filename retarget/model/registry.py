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
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from retarget.errors import (
    CalibrationError,
    RegistryError,
    UnknownHandError,
    choice_list,
    close_matches,
)
from retarget.io.files import atomic_path
from retarget.model.analysis import TABLE_HEADER, HandAnalysis
from retarget.model.calibration import Calibration, load_calibration
from retarget.model.check import check_hand
from retarget.model.descriptor import (
    HandDescriptor,
    Mount,
    descriptor_to_toml,
    load_descriptor,
    mirrored_descriptor,
    parse_descriptor,
)
from retarget.model.drafting import FrameOverride, Overrides, draft_descriptor
from retarget.model.hand import Hand
from retarget.model.resources import portable_reference, robots_dir
from retarget.model.subspace import AXES, TAGS
from retarget.model.urdf_tree import locate_urdf, process_urdf
from retarget.transforms import inverse_transform, matrix_to_rpy, translation

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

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
        if folder.exists() and not folder.is_dir():
            raise RegistryError(
                f"{where} {folder}: is a file, not a folder of hand descriptors (*.toml)"
            )


def registry_folders(registry: RegistryArg = None) -> list[Path]:
    """Every folder searched for descriptors, in precedence order (see the module docstring).

    A given folder that is a file is an error; one that does not exist (yet) holds no hands.
    """
    folders = _as_paths(registry)
    _check_folders(folders, "--registry")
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


def descriptor_paths(registry: RegistryArg = None) -> dict[str, Path]:
    """Hand name -> descriptor file, the first folder winning for names found twice."""
    found: dict[str, Path] = {}
    for folder in registry_folders(registry):
        if not folder.is_dir():
            continue
        for path in sorted(folder.glob("*.toml")):
            if path.is_file():
                found.setdefault(path.stem, path)
    return found


def hand_names(registry: RegistryArg = None) -> list[str]:
    """All registered hand names, sorted."""
    return sorted(descriptor_paths(registry))


_resolving: set[str] = set()


def find_descriptor(name: str, registry: RegistryArg = None) -> HandDescriptor:
    """The descriptor registered as ``name``; :class:`UnknownHandError` suggests close names."""
    paths = descriptor_paths(registry)
    if not isinstance(name, str):
        raise UnknownHandError(f"a hand name must be a string, got {name!r}")
    if name not in paths:
        missing = [str(f) for f in _as_paths(registry) if not f.exists()]
        note = f"; registry folders that do not exist: {', '.join(missing)}" if missing else ""
        raise UnknownHandError(
            f"unknown hand {name!r}{close_matches(name, paths)}; registered hands: "
            f"{choice_list(sorted(paths))} (add one with: retarget add MODEL.urdf|MODEL.xml "
            f"--name NAME; tags are worked out from the kinematics){note}"
        )
    descriptor = load_descriptor(paths[name])
    if descriptor.mirror_of is not None:
        if descriptor.mirror_of == name or descriptor.mirror_of in _resolving:
            raise RegistryError(
                f"{paths[name]}: mirror_of = {descriptor.mirror_of!r} leads back to {name!r}; "
                "name a hand described by its own model"
            )
        _resolving.add(name)
        try:
            base = find_descriptor(descriptor.mirror_of, registry)
        finally:
            _resolving.discard(name)
        descriptor = mirrored_descriptor(base, descriptor)
    if descriptor.name != name:
        raise RegistryError(
            f"{paths[name]}: the file is named {name!r} but its name field says "
            f"{descriptor.name!r}; make them equal"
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


TagsArg = Mapping[str, str] | Sequence[tuple[str, str]] | None


@dataclass(frozen=True)
class Draft:
    """A descriptor ready to be written: the descriptor, the analysis behind it, its TOML text
    (the analysis table as comments first), where it goes, and what ``check`` says of it."""

    descriptor: HandDescriptor
    analysis: HandAnalysis
    text: str
    path: Path
    warnings: tuple[str, ...]


def _check_name(name: str) -> None:
    if not name or not name.replace("_", "").replace("-", "").isalnum():
        raise RegistryError(f"invalid hand name {name!r}: use letters, digits, '_' and '-' only")


def _target(name: str, registry: RegistryArg, force: bool) -> Path:
    existing = descriptor_paths(registry)
    if name in existing and not force:
        raise RegistryError(
            f"hand {name!r} is already registered ({existing[name]}); pass --force "
            "(force=True) to replace it"
        )
    folder = writable_folder(registry)
    if folder.resolve() == robots_dir().resolve():
        raise RegistryError("refusing to write into the packaged robots/ folder; give --registry")
    return folder / f"{name}.toml"


def _commented(analysis: HandAnalysis, text: str) -> str:
    rows = [TABLE_HEADER, *analysis.table()]
    widths = [max(len(r[i]) for r in rows) for i in range(len(TABLE_HEADER))]
    lines = [
        "# Written by `retarget add` from the kinematics (retarget.model.analysis): palm frame "
        f"on {analysis.palm_link!r},",
        f"# side {analysis.side}, fingers "
        + ", ".join(f"{f.name} ({f.tip_link})" for f in analysis.fingers)
        + ". Per joint, what the tag rests on",
        "# (tip motion over the range; aperture / spread change around the origin):",
        *("#   " + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows),
        "",
    ]
    return "\n".join(lines) + text


def draft_robot(
    model: str | Path,
    name: str | None = None,
    tags: TagsArg = None,
    *,
    root_link: str | None = None,
    side: str | None = None,
    description: str = "",
    origin: Mapping[str, float] | None = None,
    palm: str | FrameOverride | None = None,
    fingertips: Mapping[str, str] | None = None,
    fingertip_map: Mapping[str, str] | None = None,
    mount_xyz: tuple[float, float, float] | None = None,
    mount_rpy: tuple[float, float, float] | None = None,
    registry: RegistryArg = None,
    force: bool = False,
) -> Draft:
    """Work out a complete descriptor for the hand in ``model`` (a URDF or MJCF file) from its
    kinematics (:mod:`retarget.model.analysis`), apply what is given by hand, build the hand to
    validate it and run :func:`~retarget.model.check.check_hand`; nothing is written.

    ``tags`` maps joints or glob patterns (``'hand_*_virtual_*'``) to tags, the first
    matching pattern winning; ``palm`` is an existing frame name or a :class:`FrameOverride`
    (a parent link with ``xyz`` [m] / ``rpy`` [rad]); ``fingertips`` maps fingertip keys to
    existing frames; ``fingertip_map`` human finger -> fingertip key. ``name`` defaults to the
    file's stem. The model's path is written in its package form when it lies inside an
    installed package (:func:`~retarget.model.resources.portable_reference`).
    """
    path = Path(model).expanduser().resolve()
    if not path.is_file():
        raise RegistryError(f"model file not found: {path} (give a URDF or MJCF file)")
    name = name or path.stem.replace(".", "_")
    _check_name(name)
    pairs = list(tags.items()) if isinstance(tags, Mapping) else list(tags or [])
    for joint, tag in pairs:
        if tag not in TAGS:
            raise RegistryError(
                f"--tag {joint}={tag}: unknown tag {tag!r}{close_matches(tag, TAGS)}; "
                f"valid tags: {', '.join(TAGS)}"
            )
    target = _target(name, registry, force)
    palm_override = FrameOverride(palm) if isinstance(palm, str) else palm
    overrides = Overrides(
        tags=pairs,
        origin=dict(origin or {}),
        palm=palm_override,
        fingertips=dict(fingertips or {}),
        fingertip_map=dict(fingertip_map or {}),
        mount_xyz=mount_xyz,
        mount_rpy=mount_rpy,
        side=side,
        description=description,
    )
    descriptor, analysis = draft_descriptor(
        portable_reference(path),
        name,
        root_link=root_link,
        overrides=overrides,
        source_path=target,
    )
    hand = Hand(descriptor)  # full validation against the model before anything is written
    if mount_xyz is None and mount_rpy is None and hand.palm_frame is not None:
        descriptor = replace(descriptor, mount=_flange_mount(hand))
        hand = Hand(descriptor)
    warnings = tuple(check_hand(hand))
    text = _commented(analysis, descriptor_to_toml(descriptor))
    return Draft(descriptor, analysis, text, target, warnings)


#: where a drafted hand's palm frame sits on the arm's flange: same axes, 5 mm out [m]
FLANGE_TO_PALM = 0.005


def _flange_mount(hand: Hand) -> Mount:
    """The mount that puts the palm frame on the flange axis with the flange's axes, its
    origin ``FLANGE_TO_PALM`` out (the palm frame at the hand's origin pose)."""
    T_root_palm = hand.frame_placements(hand.origin, [hand.palm_frame or ""])[0]
    T_flange_root = translation((0.0, 0.0, FLANGE_TO_PALM)) @ inverse_transform(T_root_palm)
    xyz = [float(v) + 0.0 for v in T_flange_root[:3, 3]]
    rpy = [float(v) + 0.0 for v in matrix_to_rpy(T_flange_root[:3, :3])]
    return Mount(xyz=(xyz[0], xyz[1], xyz[2]), rpy=(rpy[0], rpy[1], rpy[2]))


def write_draft(draft: Draft) -> Path:
    """Write a :class:`Draft` atomically; returns its path."""
    with atomic_path(draft.path, make_parents=True) as tmp:
        tmp.write_text(draft.text, encoding="utf-8")
    clear_cache()
    return draft.path


def add_robot(
    model: str | Path,
    name: str | None = None,
    tags: TagsArg = None,
    *,
    root_link: str | None = None,
    side: str | None = None,
    description: str = "",
    origin: Mapping[str, float] | None = None,
    palm: str | FrameOverride | None = None,
    fingertips: Mapping[str, str] | None = None,
    fingertip_map: Mapping[str, str] | None = None,
    mount_xyz: tuple[float, float, float] | None = None,
    mount_rpy: tuple[float, float, float] | None = None,
    registry: RegistryArg = None,
    force: bool = False,
) -> Path:
    """Add the hand in ``model`` (URDF or MJCF) to a user registry folder; returns the path.

    Everything not given is worked out from the kinematics (see :func:`draft_robot`, which
    takes the same arguments); the descriptor is validated by building the hand before it is
    written. An existing name needs ``force=True``.
    """
    return write_draft(
        draft_robot(
            model,
            name,
            tags,
            root_link=root_link,
            side=side,
            description=description,
            origin=origin,
            palm=palm,
            fingertips=fingertips,
            fingertip_map=fingertip_map,
            mount_xyz=mount_xyz,
            mount_rpy=mount_rpy,
            registry=registry,
            force=force,
        )
    )


def add_mirror(
    name: str,
    mirror_of: str,
    *,
    description: str = "",
    registry: RegistryArg = None,
    force: bool = False,
) -> Path:
    """Add ``name`` as the mirror image of the registered hand ``mirror_of`` (a left hand from
    a right one: the model reflected through its root link's x-z plane, tags and signs carried
    over, the side flipped) by writing a ``mirror_of`` descriptor; returns its path. The hand
    is built (and checked) before anything is written."""
    _check_name(name)
    target = _target(name, registry, force)
    lines = [f"name = {_toml_string(name)}", f"mirror_of = {_toml_string(mirror_of)}"]
    if description:
        lines.append(f"description = {_toml_string(description)}")
    text = "\n".join(lines) + "\n"
    stub = parse_descriptor(tomllib.loads(text), source=target)
    base = find_descriptor(mirror_of, registry)
    Hand(mirrored_descriptor(base, stub))
    with atomic_path(target, make_parents=True) as tmp:
        tmp.write_text(text, encoding="utf-8")
    clear_cache()
    return target


def _toml_string(value: str) -> str:
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'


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
