"""Import a hand model in the paper authors' XML format into a registry descriptor.

The format: a root ``<hand Name=".." Dimensions="N">`` with children ``Spread_Dimension``,
``Size_Dimension`` and ``Curl_Dimension``, each holding one ``<DimVals dK="value" ...>`` that
lists the non-zero signed entries by joint index K; ``Origin``, ``Joint_Maxima`` and
``Joint_Minima`` (``<DimVals d0=".." ...>``, possibly empty) and ``Joint_Names``. Values may
be degrees or radians (the file does not say: pass ``degrees=True`` to convert).

The signs of the entries become joint tags (their magnitudes are re-normalised by
:func:`retarget.model.subspace.projection_matrix`); a file that puts a joint in several
dimensions gives A itself, written as the descriptor's ``[projection]`` (each column normalised
like the tags'). An origin at most 0.01 rad outside its limits is moved onto the limit (with a
note); values beyond 2 pi without ``degrees`` are refused as degrees. With a URDF, joint names, limits and kinematics
come from it; without one, a joints-only URDF (every joint a revolute joint on one base link,
no geometry) is generated from the XML's limits as a serial chain (keeping the joint order), so the hand can be mapped but has no frames.
"""

from __future__ import annotations

import math
import re
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from retarget.errors import XmlImportError, plain_list, quote, shorten
from retarget.io.files import atomic_path
from retarget.io.limits import (
    MAX_TEXT_BYTES,
    NUMBER_RANGE,
    duplicates,
    label_of,
    number_in_range,
    os_reason,
    read_limited,
)
from retarget.model.descriptor import HandDescriptor, descriptor_to_toml, parse_descriptor
from retarget.model.hand import Hand
from retarget.model.registry import RegistryArg, descriptor_paths, writable_folder
from retarget.model.resources import portable_reference
from retarget.model.subspace import AXES, dominant_tag
from retarget.model.urdf_tree import process_urdf

_DIMENSIONS = {"Spread_Dimension": "spread", "Size_Dimension": "size", "Curl_Dimension": "curl"}
_KEY = re.compile(r"^d([0-9]{1,7})$")
#: the most joints an XML hand model may declare (``Dimensions``)
MAX_DIMENSIONS = 1024
#: the longest hand or joint name read from an XML file
MAX_NAME_CHARS = 128


@dataclass(frozen=True)
class XmlHand:
    """The content of an XML hand model, values as written in the file."""

    name: str
    n: int
    entries: dict[str, dict[int, float]]
    origin: dict[int, float]
    maxima: dict[int, float]
    minima: dict[int, float]
    names: dict[int, str]


def _indices(indices: list[int]) -> str:
    """A short list of joint indices for a message."""
    text = ", ".join(str(k) for k in indices[:20])
    return f"[{text}{', ...' if len(indices) > 20 else ''}]" + (
        f" ({len(indices)} in all)" if len(indices) > 20 else ""
    )


def _values(
    element: ET.Element | None, n: int, source: str, field: str, numeric: bool = True
) -> dict[int, float] | dict[int, str]:
    if element is None:
        return {}
    vals = element.find("DimVals")
    if vals is None:
        return {}
    out: dict[int, object] = {}
    for key, text in vals.attrib.items():
        match = _KEY.match(key)
        if not match:
            raise XmlImportError(
                f"{source}: <{field}><DimVals>: attribute {quote(key, 60)} is not of the form dK "
                f"(d0, d1, ... d{n - 1})"
            )
        index = int(match.group(1))
        if index >= n:
            raise XmlImportError(
                f"{source}: <{field}>: joint index {index} is out of range for "
                f"Dimensions={n} (valid: 0..{n - 1})"
            )
        if numeric:
            try:
                value = float(text)
            except ValueError:
                raise XmlImportError(
                    f"{source}: <{field}> {key}={quote(text, 60)}: not a number"
                ) from None
            if number_in_range(value) is None:
                raise XmlImportError(
                    f"{source}: <{field}> {key}={quote(text, 60)}: not {NUMBER_RANGE}"
                )
            out[index] = value
        else:
            name = text.strip()
            if len(name) > MAX_NAME_CHARS:
                raise XmlImportError(
                    f"{source}: <{field}> {key}={quote(name, 60)}: a joint name may have at "
                    f"most {MAX_NAME_CHARS} characters"
                )
            out[index] = name
    return out  # type: ignore[return-value]


def parse_xml(path: str | Path) -> XmlHand:
    """Read and check an XML hand model (bounded: at most 4 MiB, ``Dimensions`` at most
    :data:`MAX_DIMENSIONS`, every number finite within +-1e12, names of at most
    :data:`MAX_NAME_CHARS` characters)."""
    source = label_of(path)
    data = read_limited(path, XmlImportError, source, limit=MAX_TEXT_BYTES, kind="XML file")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise XmlImportError(f"{source}: not valid XML: {shorten(exc, 160)}") from None
    except (ValueError, RecursionError) as exc:  # e.g. entities the parser refuses
        raise XmlImportError(f"{source}: not valid XML: {shorten(exc, 160)}") from None
    if root.tag != "hand":
        raise XmlImportError(
            f"{source}: root element is <{shorten(root.tag, 60)}>, expected <hand>"
        )
    dimensions = root.get("Dimensions", "").strip()
    if not re.fullmatch(r"[+-]?[0-9]{1,12}", dimensions):
        raise XmlImportError(
            f"{source}: <hand Dimensions=...> must be the number of joints (1 to "
            f"{MAX_DIMENSIONS}), got {quote(root.get('Dimensions'), 60)}"
        )
    n = int(dimensions)
    if n <= 0:
        raise XmlImportError(f"{source}: <hand Dimensions={n}> must be positive")
    if n > MAX_DIMENSIONS:
        raise XmlImportError(
            f"{source}: <hand Dimensions={n}>: at most {MAX_DIMENSIONS} joints are read"
        )
    entries = {axis: _values(root.find(tag), n, source, tag) for tag, axis in _DIMENSIONS.items()}
    missing = [tag for tag in _DIMENSIONS if root.find(tag) is None]
    if len(missing) == 3:
        raise XmlImportError(f"{source}: no dimension elements; expected {', '.join(_DIMENSIONS)}")
    name = root.get("Name", Path(path).stem)
    if len(name) > MAX_NAME_CHARS:
        raise XmlImportError(
            f"{source}: <hand Name={quote(name, 60)}>: a hand name may have at most "
            f"{MAX_NAME_CHARS} characters"
        )
    return XmlHand(
        name=name,
        n=n,
        entries=entries,  # type: ignore[arg-type]
        origin=_values(root.find("Origin"), n, source, "Origin"),  # type: ignore[arg-type]
        maxima=_values(root.find("Joint_Maxima"), n, source, "Joint_Maxima"),  # type: ignore[arg-type]
        minima=_values(root.find("Joint_Minima"), n, source, "Joint_Minima"),  # type: ignore[arg-type]
        names=_values(root.find("Joint_Names"), n, source, "Joint_Names", numeric=False),  # type: ignore[arg-type]
    )


def tags_from_xml(hand: XmlHand) -> list[str]:
    """One tag per joint: the sign and axis of its entry, or of its largest entry when the file
    puts a joint in several dimensions (then :func:`weights_from_xml` carries A itself)."""
    return [dominant_tag(row) for row in weights_from_xml(hand)]


def weights_from_xml(hand: XmlHand) -> list[tuple[float, float, float]]:
    """Each joint's entries in spread, size and curl as written in the file (0 where absent)."""
    return [
        (
            hand.entries["spread"].get(k, 0.0),
            hand.entries["size"].get(k, 0.0),
            hand.entries["curl"].get(k, 0.0),
        )
        for k in range(hand.n)
    ]


def shared_joints(hand: XmlHand) -> list[int]:
    """Joints the file puts in more than one dimension."""
    return [k for k, row in enumerate(weights_from_xml(hand)) if sum(v != 0.0 for v in row) > 1]


#: an origin this far outside its joint's limits [rad] is moved inside with a note (rounding
#: in the published files); farther is an error
ORIGIN_TOLERANCE = 0.01


def _check_units(model: XmlHand, source: str, degrees: bool) -> None:
    """Values only degrees can explain (beyond 2 pi) without ``degrees`` are an error."""
    if degrees:
        return
    values = [*model.maxima.values(), *model.minima.values(), *model.origin.values()]
    largest = max((abs(v) for v in values), default=0.0)
    if largest > 2 * math.pi + 1e-9:
        raise XmlImportError(
            f"{source}: joint values reach {largest:.6g}, beyond 2 pi: as radians that is more "
            "than a full turn; these look like degrees: pass --degrees (degrees=True)"
        )


def _origin_inside(
    origin: dict[int, float],
    lower: dict[int, float],
    upper: dict[int, float],
    joints: list[str],
    notes: list[str] | None,
) -> dict[int, float]:
    """The origin with values within ORIGIN_TOLERANCE outside the limits moved onto them."""
    out = dict(origin)
    for k, value in origin.items():
        if k not in lower or k not in upper:
            continue
        inside = min(max(value, lower[k]), upper[k])
        miss = abs(value - inside)
        if 0.0 < miss <= ORIGIN_TOLERANCE:
            out[k] = inside
            if notes is not None:
                notes.append(
                    f"origin of joint {joints[k]!r} ({value:.6g} rad) lies {miss:.3g} rad outside "
                    f"its limits [{lower[k]:.6g}, {upper[k]:.6g}]: moved onto the limit"
                )
    return out


def _safe_name(text: str) -> str:
    name = re.sub(r"[^A-Za-z0-9_-]+", "_", text).strip("_")[:MAX_NAME_CHARS]
    return name or "imported_hand"


def _joints_only_urdf(name: str, joints: list[str], lower: list[float], upper: list[float]) -> str:
    """A URDF of revolute joints in a serial chain (which keeps the XML's joint order: Pinocchio
    sorts sibling joints by name), no geometry; names are escaped by ElementTree."""
    robot = ET.Element("robot", {"name": name})
    ET.SubElement(robot, "link", {"name": "base_link"})
    parent = "base_link"
    for joint, lo, hi in zip(joints, lower, upper):
        child = f"{joint}_link"
        ET.SubElement(robot, "link", {"name": child})
        element = ET.SubElement(robot, "joint", {"name": joint, "type": "revolute"})
        ET.SubElement(element, "parent", {"link": parent})
        ET.SubElement(element, "child", {"link": child})
        ET.SubElement(element, "axis", {"xyz": "0 0 1"})
        ET.SubElement(
            element, "limit", {"lower": repr(lo), "upper": repr(hi), "effort": "1", "velocity": "1"}
        )
        parent = child
    ET.indent(robot)
    return ET.tostring(robot, encoding="unicode") + "\n"


def import_xml(
    xml: str | Path,
    *,
    urdf: str | Path | None = None,
    name: str | None = None,
    degrees: bool = False,
    registry: RegistryArg = None,
    force: bool = False,
    notes: list[str] | None = None,
) -> Path:
    """Write a descriptor (and, without ``urdf``, a joints-only URDF) for an XML hand model
    into a user registry folder; returns the descriptor's path. What was adjusted (an origin
    moved onto a limit) is appended to ``notes``."""
    source = label_of(xml)
    model = parse_xml(xml)
    _check_units(model, source, degrees)
    hand_name = _safe_name(name or model.name)
    existing = descriptor_paths(registry, allow_missing=True)
    if hand_name in existing and not force:
        raise XmlImportError(
            f"hand {hand_name!r} is already registered ({existing[hand_name]}); pass --force "
            "to replace it, or --name to pick another name"
        )
    scale = math.pi / 180.0 if degrees else 1.0
    tags = tags_from_xml(model)
    folder = writable_folder(registry)
    urdf_text = None
    if urdf is not None:
        try:
            urdf_path = Path(urdf).expanduser().resolve()
            found = urdf_path.is_file()
        except OSError as exc:
            raise XmlImportError(f"--urdf {label_of(urdf)}: {os_reason(exc)}") from None
        if not found:
            raise XmlImportError(f"--urdf {label_of(urdf)}: file not found")

        probe = process_urdf(HandDescriptor(name=hand_name, urdf=str(urdf_path), joints={}))
        actuated = list(probe.actuated_joints)
        if len(actuated) != model.n:
            raise XmlImportError(
                f"{source}: Dimensions={model.n} but {label_of(urdf_path.name)} has "
                f"{len(actuated)} actuated joints ({shorten(plain_list(actuated, 40), 400)})"
            )
        if model.names:
            joints = [model.names.get(k, "") for k in range(model.n)]
            unknown = [j for j in joints if j not in actuated]
            if unknown:
                raise XmlImportError(
                    f"{source}: Joint_Names {quote(unknown)} are not joints of "
                    f"{label_of(urdf_path.name)}; its actuated joints: "
                    f"{shorten(plain_list(actuated, 40), 400)}"
                )
        else:
            joints = actuated
    else:
        joints = [model.names.get(k) or f"j{k}" for k in range(model.n)]
        missing = [k for k in range(model.n) if k not in model.maxima or k not in model.minima]
        if missing:
            raise XmlImportError(
                f"{source}: without --urdf the limits come from Joint_Maxima / Joint_Minima, "
                f"which miss joints {_indices(missing)}; give both for every joint or pass --urdf"
            )
        lower = [model.minima[k] * scale for k in range(model.n)]
        upper = [model.maxima[k] * scale for k in range(model.n)]
        bad = [k for k in range(model.n) if lower[k] > upper[k]]
        if bad:
            raise XmlImportError(
                f"{source}: Joint_Minima > Joint_Maxima for joints {_indices(bad)}"
            )
        urdf_path = folder / f"{hand_name}.urdf"
        urdf_text = _joints_only_urdf(hand_name, joints, lower, upper)
    dupes = duplicates(joints)
    if dupes:
        raise XmlImportError(
            f"{source}: Joint_Names names joints twice: {shorten(plain_list(dupes), 300)}"
        )
    scaled = {k: v * scale for k, v in model.origin.items()}
    origin = _origin_inside(
        scaled,
        {k: v * scale for k, v in model.minima.items()},
        {k: v * scale for k, v in model.maxima.items()},
        joints,
        notes,
    )
    data: dict[str, object] = {
        "name": hand_name,
        "description": f"imported from {shorten(Path(xml).name, 100)}"
        + (" (joints only, limits from the XML)" if urdf is None else ""),
        # a generated URDF sits beside the descriptor (relative), a given one is absolute
        "urdf": f"{hand_name}.urdf" if urdf_text is not None else portable_reference(urdf_path),
        "side": "none",
        "joints": dict(zip(joints, tags)),
        "origin": {joints[k]: v for k, v in origin.items()},
        "delta": {"from": "limits"},
    }
    if shared_joints(model):  # the file's A itself: a joint weighs on several axes
        data["projection"] = {
            joints[k]: list(row) for k, row in enumerate(weights_from_xml(model)) if any(row)
        }
    path = folder / f"{hand_name}.toml"
    # Validate against the URDF in a scratch folder first, so a failed import (even with
    # --force) leaves an existing hand of that name untouched.
    with tempfile.TemporaryDirectory() as scratch:
        scratch_descriptor = Path(scratch) / path.name
        if urdf_text is not None:
            (Path(scratch) / f"{hand_name}.urdf").write_text(urdf_text, encoding="utf-8")
        Hand(parse_descriptor(data, source=scratch_descriptor))
    descriptor = parse_descriptor(data, source=path)
    if urdf_text is not None:
        with atomic_path(urdf_path, make_parents=True, force=force) as tmp:
            tmp.write_text(urdf_text, encoding="utf-8")
    with atomic_path(path, make_parents=True, force=force) as tmp:
        tmp.write_text(descriptor_to_toml(descriptor), encoding="utf-8")
    return path


__all__ = ["AXES", "XmlHand", "import_xml", "parse_xml", "tags_from_xml", "weights_from_xml"]
