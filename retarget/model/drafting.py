"""Drafting a descriptor: the hand analysis turned into a complete descriptor, with anything
given by hand (tags, palm frame, fingertips, mount, fingertip map, origin, side) overriding it.

Tags may be given as glob patterns over the actuated joint names (``'hand_*_virtual_*=none'``,
:mod:`fnmatch` rules); the first pattern that matches a joint wins, and a pattern matching no
actuated joint is an error (it is almost always a typo). Units: radians / metres; frame offsets
``xyz`` [m] and ``rpy`` [rad] are relative to the named parent link.
"""

from __future__ import annotations

import fnmatch
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from retarget.errors import DescriptorError, choice_list, close_matches
from retarget.model.analysis import HandAnalysis, analyse_source
from retarget.model.descriptor import HUMAN_FINGERS, HandDescriptor, parse_descriptor
from retarget.model.subspace import TAGS
from retarget.model.urdf_tree import UrdfSource, process_urdf

#: wrist joint centre -> straight middle fingertip on the human model [m] (urdf/human_right.urdf)
HUMAN_REACH = 0.184


@dataclass(frozen=True)
class FrameOverride:
    """A frame given by hand: an existing frame (``xyz``/``rpy`` None), or one added at an
    offset ``xyz`` [m], ``rpy`` [rad] from the link ``name``."""

    name: str
    xyz: tuple[float, float, float] | None = None
    rpy: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Overrides:
    """Everything a person may give instead of the analysis (see the module docstring)."""

    tags: Sequence[tuple[str, str]] = ()
    origin: Mapping[str, float] = field(default_factory=dict)
    palm: FrameOverride | None = None
    fingertips: Mapping[str, str] = field(default_factory=dict)
    fingertip_map: Mapping[str, str] = field(default_factory=dict)
    mount_xyz: tuple[float, float, float] | None = None
    mount_rpy: tuple[float, float, float] | None = None
    side: str | None = None
    description: str = ""


def match_tags(
    patterns: Sequence[tuple[str, str]], joints: Sequence[str], hand: str
) -> dict[str, str]:
    """Joint -> tag from ``(pattern, tag)`` pairs; the first matching pattern wins.

    Raises :class:`DescriptorError` for an unknown tag or a pattern that matches no joint.
    """
    out: dict[str, str] = {}
    for pattern, tag in patterns:
        if tag not in TAGS:
            raise DescriptorError(
                f"hand {hand!r}: tag {pattern}={tag}: unknown tag {tag!r}"
                f"{close_matches(tag, TAGS)}; valid tags: {', '.join(TAGS)}"
            )
        regex = re.compile(fnmatch.translate(pattern))
        hits = [j for j in joints if regex.fullmatch(j)]
        if not hits:
            raise DescriptorError(
                f"hand {hand!r}: tag {pattern}={tag}: no actuated joint matches {pattern!r}"
                f"{close_matches(pattern, joints)}; actuated joints: {choice_list(joints)}"
            )
        for joint in hits:
            out.setdefault(joint, tag)
    return out


def _frame_name(wanted: str, taken: set[str]) -> str:
    name = wanted
    while name in taken:
        name = f"{name}_"
    taken.add(name)
    return name


def _links(source: UrdfSource) -> set[str]:
    return {link.get("name", "") for link in ET.fromstring(source.xml).iter("link")}


def draft_descriptor(
    urdf_ref: str,
    name: str,
    *,
    root_link: str | None = None,
    overrides: Overrides | None = None,
    source_path: Path | None = None,
) -> tuple[HandDescriptor, HandAnalysis]:
    """A complete descriptor for the model ``urdf_ref`` (the descriptor's ``urdf`` field form)
    worked out by :func:`~retarget.model.analysis.analyse_source`, with ``overrides`` applied.

    ``source_path`` is where the descriptor will be written (relative paths resolve there).
    Returns the descriptor (validated by :func:`parse_descriptor`, not yet by building the hand)
    and the analysis behind it.
    """
    given = overrides or Overrides()
    bare = parse_descriptor(
        {"name": name, "urdf": urdf_ref, **({"root_link": root_link} if root_link else {})},
        source=source_path,
    )
    source = process_urdf(bare)
    if not source.actuated_joints:
        raise DescriptorError(
            f"hand {name!r}: the model has no actuated joint below {source.root_link!r}; "
            "give --root LINK of the hand inside the robot"
        )
    for joint in given.origin:
        if joint not in source.actuated_joints:
            raise DescriptorError(
                f"hand {name!r}: --origin {joint}: no such actuated joint"
                f"{close_matches(joint, source.actuated_joints)}; actuated joints: "
                f"{choice_list(source.actuated_joints)}"
            )
    analysis = analyse_source(source, name, origin=given.origin)
    tags = analysis.tags | match_tags(given.tags, source.actuated_joints, name)
    taken = _links(source)
    data: dict[str, Any] = {
        "name": name,
        "description": given.description
        or f"added from {Path(source.path).name}"
        + (f" below {root_link}" if root_link else "")
        + f": {len(analysis.fingers)} fingers, {len(source.actuated_joints)} actuated joints",
        "urdf": urdf_ref,
        "side": given.side or analysis.side,
        "joints": {j: tags[j] for j in source.actuated_joints},
        "origin": {j: _round(analysis.origin[j]) for j in source.actuated_joints},
        "delta": {"from": "limits"},
    }
    if root_link:
        data["root_link"] = root_link
    palm: Any
    if given.palm is not None and given.palm.xyz is None and given.palm.rpy is None:
        palm = given.palm.name
    elif given.palm is not None:
        palm = {
            "name": _frame_name(f"{name}_palm", taken),
            "parent": given.palm.name,
            "xyz": list(given.palm.xyz or (0.0, 0.0, 0.0)),
            "rpy": list(given.palm.rpy or (0.0, 0.0, 0.0)),
        }
    else:
        palm = {
            "name": _frame_name(f"{name}_palm", taken),
            "parent": analysis.palm_link,
            "xyz": [_round(v) for v in analysis.palm_xyz],
            "rpy": [_round(v) for v in analysis.palm_rpy],
        }
    tips: dict[str, Any] = {}
    for finger in analysis.fingers:
        tips[finger.name] = {
            "name": _frame_name(f"{name}_{finger.name}_tip", taken),
            "parent": finger.tip_link,
            "xyz": [_round(v) for v in finger.tip_xyz],
            "rpy": [0.0, 0.0, 0.0],
        }
    for key, frame in given.fingertips.items():
        tips[key] = frame
    data["frames"] = {"palm": palm, "fingertips": tips}
    mapping = {f: f for f in HUMAN_FINGERS if f in tips}
    mapping.update(given.fingertip_map)
    if mapping:
        data["fingertip"] = {"map": mapping, "scale": _fingertip_scale(analysis)}
    if given.mount_xyz is not None or given.mount_rpy is not None:
        data["mount"] = {
            "xyz": list(given.mount_xyz or (0.0, 0.0, 0.0)),
            "rpy": list(given.mount_rpy or (0.0, 0.0, 0.0)),
        }
    descriptor = parse_descriptor(data, source=source_path)
    return descriptor, analysis


def _round(value: float) -> float:
    """Descriptor numbers to 1 um / 1 urad (and no -0.0)."""
    return round(float(value), 6) + 0.0


def _fingertip_scale(analysis: HandAnalysis) -> float:
    """Human -> robot fingertip scale: the robot's mean reach (palm origin to the non-thumb
    fingertips at the reference pose) over the human's wrist -> middle fingertip, to 0.01."""
    tips = [f.tip for f in analysis.fingers if f.name != "thumb"] or [
        f.tip for f in analysis.fingers
    ]
    reach = sum(sum(v * v for v in tip) ** 0.5 for tip in tips) / len(tips)
    return round(max(reach / HUMAN_REACH, 0.05), 2)
