"""Adding hands to the registry: ``retarget add`` and :func:`retarget.add_robot`.

A model file (URDF or MJCF) becomes a descriptor drafted from the kinematics
(:mod:`retarget.model.drafting`, :mod:`retarget.model.analysis`), validated by building the
hand, checked (:mod:`retarget.model.check`) and written atomically into a user registry folder
(never the packaged one); :func:`add_mirror` writes a ``mirror_of`` descriptor. Kept apart from
:mod:`retarget.model.registry` so that looking hands up never loads the analysis (MuJoCo).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from retarget.errors import RegistryError, close_matches
from retarget.io.files import atomic_path
from retarget.io.limits import label_of, os_reason
from retarget.model.analysis import TABLE_HEADER, HandAnalysis
from retarget.model.check import check_hand
from retarget.model.descriptor import (
    HandDescriptor,
    Mount,
    descriptor_to_toml,
    mirrored_descriptor,
    parse_descriptor,
)
from retarget.model.drafting import FrameOverride, Overrides, draft_descriptor
from retarget.model.hand import Hand
from retarget.model.registry import (
    RegistryArg,
    clear_cache,
    descriptor_paths,
    find_descriptor,
    writable_folder,
)
from retarget.model.resources import portable_reference, robots_dir
from retarget.model.subspace import TAGS
from retarget.transforms import inverse_transform, matrix_to_rpy, translation

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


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
    existing = descriptor_paths(registry, allow_missing=True)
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
    try:
        path = Path(model).expanduser().resolve()
        found = path.is_file()
    except OSError as exc:
        raise RegistryError(f"model file {label_of(model)}: {os_reason(exc)}") from None
    if not found:
        raise RegistryError(f"model file not found: {label_of(path)} (give a URDF or MJCF file)")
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
    base = find_descriptor(mirror_of, registry, allow_missing=True)
    Hand(mirrored_descriptor(base, stub))
    with atomic_path(target, make_parents=True) as tmp:
        tmp.write_text(text, encoding="utf-8")
    clear_cache()
    return target


def _toml_string(value: str) -> str:
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
