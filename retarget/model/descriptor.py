"""The hand descriptor: what a URDF cannot say about a hand, loaded strictly from TOML.

A descriptor names the URDF (and optionally the root link of the hand's sub-tree inside a
larger robot), tags every actuated joint with a subspace axis, gives the origin pose, says how
delta is obtained, and names the palm and fingertip frames. Joint names, order, limits and axes
come from the URDF (see :mod:`retarget.model.hand`, which checks the descriptor against it).

Units: radians for revolute joints, metres for prismatic joints and frame offsets; ``rpy`` is
roll-pitch-yaw in radians with the URDF convention R = Rz(yaw) Ry(pitch) Rx(roll).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from retarget.errors import DescriptorError, choice_list, close_matches, quote, shorten
from retarget.io.limits import (
    MAX_TEXT_BYTES,
    NUMBER_RANGE,
    label_of,
    number_in_range,
    os_reason,
    parse_toml_text,
    read_limited,
)
from retarget.model.mirror import mirror_xyz_rpy
from retarget.model.subspace import TAGS

SIDES = ("right", "left", "none")
KINDS = ("hand", "arm")
DELTA_SOURCES = ("limits", "poses", "explicit")
HUMAN_FINGERS = ("thumb", "index", "middle", "ring", "pinkie")

_TOP_KEYS = (
    "name",
    "description",
    "urdf",
    "root_link",
    "side",
    "kind",
    "joints",
    "origin",
    "delta",
    "frames",
    "fingertip",
    "mount",
    "velocity_limits",
    "mirror_of",
    "mirrored",
    "projection",
)
#: the fields a ``mirror_of`` descriptor may give itself (everything else comes from the hand
#: it mirrors)
_MIRROR_KEYS = ("name", "description", "mirror_of", "side")


@dataclass(frozen=True)
class FrameSpec:
    """A frame of the hand: an existing URDF frame (``parent`` is None) or one added at an
    offset ``xyz`` [m], ``rpy`` [rad] from the link ``parent``."""

    name: str
    parent: str | None = None
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def added(self) -> bool:
        """True when the descriptor adds this frame (it is not in the URDF)."""
        return self.parent is not None


@dataclass(frozen=True)
class DeltaSpec:
    """How delta is obtained: from the joint ``limits``, calibration ``poses`` (a CSV file of
    named poses), or ``explicit`` values (spread, size, curl)."""

    source: str = "limits"
    poses: Path | None = None
    values: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class FingertipSpec:
    """Fingertip mapping settings: human finger -> this hand's fingertip key, the scale from
    human to robot fingertip positions, and an optional extra rotation (rpy, rad) from the human
    hand frame into this hand's palm frame (identity when the hand follows the convention).

    ``pinch_mm``: the master's thumb-to-fingertip distance [mm] at or below which this hand's
    corresponding tips close to contact (the pinch of :mod:`retarget.mappings.avoidance`,
    fading out at 1.5 times it); 0 turns pinching off; None: the default (20 mm)."""

    map: Mapping[str, str]
    scale: float = 1.5
    rotation_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pinch_mm: float | None = None


@dataclass(frozen=True)
class Mount:
    """Transform from the arm's flange frame (UR5 ``tool0``) to the hand's root link."""

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class HandDescriptor:
    """Everything a descriptor file says about one hand. Construct with :func:`parse_descriptor`
    or :func:`load_descriptor`; URDF-dependent checks happen in :class:`retarget.model.hand.Hand`."""

    name: str
    urdf: str
    joints: Mapping[str, str]
    description: str = ""
    root_link: str | None = None
    side: str = "right"
    kind: str = "hand"
    origin: Mapping[str, float] = field(default_factory=dict)
    delta: DeltaSpec = field(default_factory=DeltaSpec)
    palm: FrameSpec | None = None
    fingertips: Mapping[str, FrameSpec] = field(default_factory=dict)
    fingertip: FingertipSpec | None = None
    mount: Mount = field(default_factory=Mount)
    velocity_limits: Mapping[str, float] = field(default_factory=dict)
    source: Path | None = None
    mirror_of: str | None = None
    mirrored: bool = False
    projection: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)

    @property
    def folder(self) -> Path:
        """The folder relative paths in the descriptor are resolved against."""
        return self.source.parent if self.source is not None else Path.cwd()


def _fail(hand: str, where: str, message: str) -> DescriptorError:
    return DescriptorError(f"hand {quote(hand, 80)}: field {shorten(where, 120)!r}: {message}")


def _check_keys(hand: str, where: str, table: Mapping[str, Any], allowed: tuple[str, ...]) -> None:
    for key in table:
        if key not in allowed:
            raise _fail(
                hand,
                f"{where}.{key}" if where else key,
                f"unknown field{close_matches(key, allowed)}; valid fields: {', '.join(allowed)}",
            )


def _string(hand: str, where: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise _fail(hand, where, f"expected a non-empty string, got {quote(value)}")
    return value


def _number(hand: str, where: str, value: Any) -> float:
    number = number_in_range(value)
    if number is None:
        raise _fail(hand, where, f"expected {NUMBER_RANGE}, got {quote(value)}")
    return number


def _triple(hand: str, where: str, value: Any) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise _fail(hand, where, f"expected a list of 3 numbers, got {quote(value)}")
    x, y, z = (_number(hand, f"{where}[{i}]", v) for i, v in enumerate(value))
    return (x, y, z)


def _description(hand: str, data: Mapping[str, Any]) -> str:
    value = data.get("description", "")
    if not isinstance(value, str):
        raise _fail(hand, "description", f"expected a string, got {quote(value)}")
    return value


def _table(hand: str, where: str, value: Any) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(hand, where, f"expected a table, got {quote(value)}")
    return value


def _choice(hand: str, where: str, value: Any, choices: tuple[str, ...]) -> str:
    text = _string(hand, where, value)
    if text not in choices:
        raise _fail(
            hand,
            where,
            f"{quote(text)} is not valid{close_matches(text, choices) if len(text) < 100 else ''}; "
            f"valid choices: {', '.join(choices)}",
        )
    return text


def _frame(hand: str, where: str, name: str, value: Any) -> FrameSpec:
    if isinstance(value, str):
        return FrameSpec(name=_string(hand, where, value))
    table = _table(hand, where, value)
    _check_keys(hand, where, table, ("parent", "xyz", "rpy", "name"))
    if "parent" not in table:
        raise _fail(hand, where, "an added frame needs 'parent' (a link of the URDF)")
    return FrameSpec(
        name=_string(hand, f"{where}.name", table.get("name", name)),
        parent=_string(hand, f"{where}.parent", table["parent"]),
        xyz=_triple(hand, f"{where}.xyz", table.get("xyz", [0.0, 0.0, 0.0])),
        rpy=_triple(hand, f"{where}.rpy", table.get("rpy", [0.0, 0.0, 0.0])),
    )


def _delta(hand: str, value: Any, folder: Path) -> DeltaSpec:
    table = _table(hand, "delta", value)
    _check_keys(hand, "delta", table, ("from", "poses", "values"))
    source = _choice(hand, "delta.from", table.get("from", "limits"), DELTA_SOURCES)
    if source == "poses":
        if "poses" not in table:
            raise _fail(hand, "delta.poses", "delta from 'poses' needs a poses file (CSV)")
        path = Path(_string(hand, "delta.poses", table["poses"]))
        path = path if path.is_absolute() else folder / path
        try:
            found = path.is_file()
        except OSError as exc:
            raise _fail(hand, "delta.poses", f"{label_of(path)}: {os_reason(exc)}") from None
        if not found:
            raise _fail(hand, "delta.poses", f"file not found: {label_of(path)}")
        return DeltaSpec(source=source, poses=path)
    if source == "explicit":
        if "values" not in table:
            raise _fail(hand, "delta.values", "explicit delta needs values = [spread, size, curl]")
        values = _triple(hand, "delta.values", table["values"])
        if any(v < 0 for v in values):
            raise _fail(hand, "delta.values", f"delta values must be >= 0, got {list(values)}")
        return DeltaSpec(source=source, values=values)
    return DeltaSpec(source=source)


def parse_descriptor(data: Mapping[str, Any], source: Path | None = None) -> HandDescriptor:
    """Validate a descriptor table (as read from TOML) into a :class:`HandDescriptor`.

    Unknown keys, unknown tags, wrong types and missing required fields raise
    :class:`~retarget.errors.DescriptorError` naming the hand, the field and the valid choices.
    The input mapping is not modified.
    """
    label = source.stem if source is not None else "?"
    name = data.get("name", label)
    hand = name if isinstance(name, str) else label
    _check_keys(hand, "", data, _TOP_KEYS)
    name = _string(hand, "name", data.get("name"))
    folder = source.parent if source is not None else Path.cwd()
    if "mirror_of" in data:
        _check_keys(hand, "", data, _MIRROR_KEYS)
        side = data.get("side")
        return HandDescriptor(
            name=name,
            urdf="",
            joints=MappingProxyType({}),
            description=_description(hand, data),
            side=_choice(hand, "side", side, SIDES) if side is not None else "",
            source=source,
            mirror_of=_string(hand, "mirror_of", data["mirror_of"]),
        )
    mirrored = data.get("mirrored", False)
    if not isinstance(mirrored, bool):
        raise _fail(hand, "mirrored", f"expected true or false, got {quote(mirrored)}")
    if "urdf" not in data:
        raise _fail(
            hand,
            "urdf",
            "missing: give the URDF ('retarget:FILE', 'example-robot-data:PATH' or a path)",
        )
    joints_table = _table(hand, "joints", data.get("joints", {}))
    joints: dict[str, str] = {}
    for joint, tag in joints_table.items():
        joints[joint] = _choice(hand, f"joints.{joint}", tag, TAGS)
    origin = {
        joint: _number(hand, f"origin.{joint}", value)
        for joint, value in _table(hand, "origin", data.get("origin", {})).items()
    }
    frames = _table(hand, "frames", data.get("frames", {}))
    _check_keys(hand, "frames", frames, ("palm", "fingertips"))
    palm = _frame(hand, "frames.palm", "palm", frames["palm"]) if "palm" in frames else None
    fingertips = {
        key: _frame(hand, f"frames.fingertips.{key}", f"{key}_tip", value)
        for key, value in _table(hand, "frames.fingertips", frames.get("fingertips", {})).items()
    }
    fingertip = None
    if "fingertip" in data:
        table = _table(hand, "fingertip", data["fingertip"])
        _check_keys(hand, "fingertip", table, ("map", "scale", "rotation_rpy", "pinch_mm"))
        correspondence = {
            _choice(hand, "fingertip.map", human, HUMAN_FINGERS): _choice(
                hand, f"fingertip.map.{human}", robot, tuple(fingertips) or ("(none defined)",)
            )
            for human, robot in _table(hand, "fingertip.map", table.get("map", {})).items()
        }
        scale = _number(hand, "fingertip.scale", table.get("scale", 1.5))
        if scale <= 0:
            raise _fail(hand, "fingertip.scale", f"must be > 0, got {scale}")
        pinch = None
        if "pinch_mm" in table:
            pinch = _number(hand, "fingertip.pinch_mm", table["pinch_mm"])
            if pinch < 0:
                raise _fail(
                    hand, "fingertip.pinch_mm", f"must be >= 0 [mm] (0: no pinch), got {pinch}"
                )
        fingertip = FingertipSpec(
            map=MappingProxyType(correspondence),
            scale=scale,
            rotation_rpy=_triple(
                hand, "fingertip.rotation_rpy", table.get("rotation_rpy", [0.0, 0.0, 0.0])
            ),
            pinch_mm=pinch,
        )
    mount_table = _table(hand, "mount", data.get("mount", {}))
    _check_keys(hand, "mount", mount_table, ("xyz", "rpy"))
    mount = Mount(
        xyz=_triple(hand, "mount.xyz", mount_table.get("xyz", [0.0, 0.0, 0.0])),
        rpy=_triple(hand, "mount.rpy", mount_table.get("rpy", [0.0, 0.0, 0.0])),
    )
    velocity = {
        joint: _number(hand, f"velocity_limits.{joint}", value)
        for joint, value in _table(hand, "velocity_limits", data.get("velocity_limits", {})).items()
    }
    for joint, value in velocity.items():
        if value <= 0:
            raise _fail(hand, f"velocity_limits.{joint}", f"must be > 0, got {value}")
    projection = {
        joint: _triple(hand, f"projection.{joint}", value)
        for joint, value in _table(hand, "projection", data.get("projection", {})).items()
    }
    for joint in projection:
        if joint not in joints:
            raise _fail(
                hand,
                f"projection.{joint}",
                "a joint with explicit weights must also be listed in [joints] (its tag names "
                "the weights' largest axis)",
            )
    root = data.get("root_link")
    frozen = MappingProxyType  # cached hands share descriptors: hand out read-only tables
    return HandDescriptor(
        name=name,
        urdf=_string(hand, "urdf", data["urdf"]),
        joints=frozen(joints),
        description=_description(hand, data),
        root_link=_string(hand, "root_link", root) if root is not None else None,
        side=_choice(hand, "side", data.get("side", "right"), SIDES),
        kind=_choice(hand, "kind", data.get("kind", "hand"), KINDS),
        origin=frozen(origin),
        delta=_delta(hand, data.get("delta", {}), folder),
        palm=palm,
        fingertips=frozen(fingertips),
        fingertip=fingertip,
        mount=mount,
        velocity_limits=frozen(velocity),
        source=source,
        mirrored=mirrored,
        projection=frozen(projection),
    )


def load_descriptor(path: Path) -> HandDescriptor:
    """Read and validate a descriptor TOML file (bounded: at most 4 MiB, 32 levels deep, every
    number finite within +-1e12; see :mod:`retarget.io.limits`)."""
    label = f"descriptor {label_of(path)}"
    raw = read_limited(
        path,
        DescriptorError,
        label,
        limit=MAX_TEXT_BYTES,
        kind="descriptor (TOML)",
        missing=f"descriptor file not found: {label_of(path)}",
    )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DescriptorError(f"{label}: cannot be read as TOML text: {exc.reason}") from None
    data = parse_toml_text(text, DescriptorError, label)
    return parse_descriptor(data, source=path)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return (
            "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + " }"
        )
    raise TypeError(f"cannot write {value!r} to TOML")


def _toml_string(text: str) -> str:
    """A TOML basic string: backslash, quote and control characters escaped (a newline or DEL
    written raw would not read back)."""
    escaped = text.replace("\\", "\\\\").replace('"', '\\"')
    escaped = _CONTROL.sub(lambda m: f"\\u{ord(m.group()):04x}", escaped)
    return f'"{escaped}"'


_CONTROL = re.compile("[\x00-\x1f\x7f]")
_BARE_KEY = re.compile("[A-Za-z0-9_-]+")


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def _frame_value(spec: FrameSpec) -> Any:
    if not spec.added:
        return spec.name
    return {"name": spec.name, "parent": spec.parent, "xyz": list(spec.xyz), "rpy": list(spec.rpy)}


def descriptor_to_toml(descriptor: HandDescriptor) -> str:
    """Serialise a descriptor to TOML text that :func:`parse_descriptor` reads back equal."""
    lines = [
        f"name = {_toml_value(descriptor.name)}",
        f"description = {_toml_value(descriptor.description)}",
        f"urdf = {_toml_value(descriptor.urdf)}",
    ]
    if descriptor.root_link is not None:
        lines.append(f"root_link = {_toml_value(descriptor.root_link)}")
    lines += [f"side = {_toml_value(descriptor.side)}", f"kind = {_toml_value(descriptor.kind)}"]
    if descriptor.mirrored:
        lines.append("mirrored = true")
    lines += ["", "[joints]"] + [
        f"{_toml_key(j)} = {_toml_value(t)}" for j, t in descriptor.joints.items()
    ]
    lines += ["", "[origin]"] + [
        f"{_toml_key(j)} = {_toml_value(v)}" for j, v in descriptor.origin.items()
    ]
    lines += ["", "[delta]", f"from = {_toml_value(descriptor.delta.source)}"]
    if descriptor.delta.poses is not None:
        lines.append(f"poses = {_toml_value(str(descriptor.delta.poses))}")
    if descriptor.delta.values is not None:
        lines.append(f"values = {_toml_value(list(descriptor.delta.values))}")
    lines += ["", "[frames]"]
    if descriptor.palm is not None:
        lines.append(f"palm = {_toml_value(_frame_value(descriptor.palm))}")
    if descriptor.fingertips:
        lines += ["", "[frames.fingertips]"] + [
            f"{_toml_key(k)} = {_toml_value(_frame_value(v))}"
            for k, v in descriptor.fingertips.items()
        ]
    if descriptor.fingertip is not None:
        spec = descriptor.fingertip
        lines += [
            "",
            "[fingertip]",
            f"map = {_toml_value(dict(spec.map))}",
            f"scale = {_toml_value(spec.scale)}",
            f"rotation_rpy = {_toml_value(list(spec.rotation_rpy))}",
        ]
        if spec.pinch_mm is not None:
            lines.append(f"pinch_mm = {_toml_value(spec.pinch_mm)}")
    if descriptor.mount != Mount():
        lines += [
            "",
            "[mount]",
            f"xyz = {_toml_value(list(descriptor.mount.xyz))}",
            f"rpy = {_toml_value(list(descriptor.mount.rpy))}",
        ]
    if descriptor.projection:
        lines += [
            "",
            "[projection]   # explicit A rows (spread, size, curl), normalised per axis",
        ] + [f"{_toml_key(j)} = {_toml_value(list(v))}" for j, v in descriptor.projection.items()]
    if descriptor.velocity_limits:
        lines += ["", "[velocity_limits]"] + [
            f"{_toml_key(j)} = {_toml_value(v)}" for j, v in descriptor.velocity_limits.items()
        ]
    return "\n".join(lines) + "\n"


def mirrored_descriptor(base: HandDescriptor, stub: HandDescriptor) -> HandDescriptor:
    """The hand ``stub`` (a ``mirror_of`` descriptor) as the mirror image of ``base``: the
    same model reflected through its root link's x-z plane, tags, origin and delta carried
    over, added frames and the mount reflected, the side flipped (unless the stub gives one)."""

    def frame(spec: FrameSpec) -> FrameSpec:
        if not spec.added:
            return spec
        xyz, rpy = mirror_xyz_rpy(spec.xyz, spec.rpy)
        return replace(spec, xyz=xyz, rpy=rpy)

    flipped = {"right": "left", "left": "right"}.get(base.side, base.side)
    mount_xyz, mount_rpy = mirror_xyz_rpy(base.mount.xyz, base.mount.rpy)
    fingertip = base.fingertip
    if fingertip is not None:
        _, rotation = mirror_xyz_rpy((0.0, 0.0, 0.0), fingertip.rotation_rpy)
        fingertip = replace(fingertip, rotation_rpy=rotation)
    return replace(
        base,
        name=stub.name,
        description=stub.description or f"mirror image of {base.name}: {base.description}",
        side=stub.side or flipped,
        palm=frame(base.palm) if base.palm is not None else None,
        fingertips=MappingProxyType({k: frame(v) for k, v in base.fingertips.items()}),
        fingertip=fingertip,
        mount=Mount(xyz=mount_xyz, rpy=mount_rpy),
        source=stub.source,
        mirror_of=stub.mirror_of,
        mirrored=not base.mirrored,
    )


def valid_fields() -> str:
    """The descriptor's top-level fields, for help texts."""
    return choice_list(_TOP_KEYS)
