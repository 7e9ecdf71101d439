"""Import a hand model in the paper authors' XML format into a registry descriptor.

The format: a root ``<hand Name=".." Dimensions="N">`` with children ``Spread_Dimension``,
``Size_Dimension`` and ``Curl_Dimension``, each holding one ``<DimVals dK="value" ...>`` that
lists the non-zero signed entries by joint index K; ``Origin``, ``Joint_Maxima`` and
``Joint_Minima`` (``<DimVals d0=".." ...>``, possibly empty) and ``Joint_Names``. Values may
be degrees or radians (the file does not say: pass ``degrees=True`` to convert).

The signs of the entries become joint tags (their magnitudes are re-normalised by
:func:`retarget.model.subspace.projection_matrix`). With a URDF, joint names, limits and kinematics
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

from retarget.errors import XmlImportError
from retarget.io.files import atomic_path
from retarget.model.descriptor import HandDescriptor, descriptor_to_toml, parse_descriptor
from retarget.model.hand import Hand
from retarget.model.registry import RegistryArg, descriptor_paths, writable_folder
from retarget.model.resources import portable_reference
from retarget.model.subspace import AXES
from retarget.model.urdf_tree import process_urdf

_DIMENSIONS = {"Spread_Dimension": "spread", "Size_Dimension": "size", "Curl_Dimension": "curl"}
_KEY = re.compile(r"^d(\d+)$")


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
                f"{source}: <{field}><DimVals>: attribute {key!r} is not of the form dK "
                "(d0, d1, ...)"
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
                raise XmlImportError(f"{source}: <{field}> {key}={text!r}: not a number") from None
            if not math.isfinite(value):
                raise XmlImportError(f"{source}: <{field}> {key}={text!r}: not finite")
            out[index] = value
        else:
            out[index] = text.strip()
    return out  # type: ignore[return-value]


def parse_xml(path: str | Path) -> XmlHand:
    """Read and check an XML hand model."""
    source = str(path)
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise XmlImportError(f"{source}: file not found") from None
    except OSError as exc:
        raise XmlImportError(f"{source}: cannot read: {exc.strerror}") from None
    except ET.ParseError as exc:
        raise XmlImportError(f"{source}: not valid XML: {exc}") from None
    if root.tag != "hand":
        raise XmlImportError(f"{source}: root element is <{root.tag}>, expected <hand>")
    try:
        n = int(root.get("Dimensions", ""))
    except ValueError:
        raise XmlImportError(
            f"{source}: <hand Dimensions=...> must be the number of joints, got "
            f"{root.get('Dimensions')!r}"
        ) from None
    if n <= 0:
        raise XmlImportError(f"{source}: <hand Dimensions={n}> must be positive")
    entries = {axis: _values(root.find(tag), n, source, tag) for tag, axis in _DIMENSIONS.items()}
    missing = [tag for tag in _DIMENSIONS if root.find(tag) is None]
    if len(missing) == 3:
        raise XmlImportError(f"{source}: no dimension elements; expected {', '.join(_DIMENSIONS)}")
    return XmlHand(
        name=root.get("Name", Path(path).stem),
        n=n,
        entries=entries,  # type: ignore[arg-type]
        origin=_values(root.find("Origin"), n, source, "Origin"),  # type: ignore[arg-type]
        maxima=_values(root.find("Joint_Maxima"), n, source, "Joint_Maxima"),  # type: ignore[arg-type]
        minima=_values(root.find("Joint_Minima"), n, source, "Joint_Minima"),  # type: ignore[arg-type]
        names=_values(root.find("Joint_Names"), n, source, "Joint_Names", numeric=False),  # type: ignore[arg-type]
    )


def tags_from_xml(hand: XmlHand, source: str) -> list[str]:
    """One tag per joint from the signs of the dimension entries (winner-take-all)."""
    tags = []
    for k in range(hand.n):
        found = [
            (axis, values[k]) for axis, values in hand.entries.items() if values.get(k, 0.0) != 0.0
        ]
        if len(found) > 1:
            raise XmlImportError(
                f"{source}: joint {k} has entries in {' and '.join(a for a, _ in found)}; "
                "winner-take-all allows one dimension per joint"
            )
        if not found:
            tags.append("none")
        else:
            axis, value = found[0]
            tags.append(("-" if value < 0 else "") + axis)
    return tags


def _safe_name(text: str) -> str:
    name = re.sub(r"[^A-Za-z0-9_-]+", "_", text).strip("_")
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
) -> Path:
    """Write a descriptor (and, without ``urdf``, a joints-only URDF) for an XML hand model
    into a user registry folder; returns the descriptor's path."""
    source = str(xml)
    model = parse_xml(xml)
    hand_name = _safe_name(name or model.name)
    existing = descriptor_paths(registry)
    if hand_name in existing and not force:
        raise XmlImportError(
            f"hand {hand_name!r} is already registered ({existing[hand_name]}); pass --force "
            "to replace it, or --name to pick another name"
        )
    scale = math.pi / 180.0 if degrees else 1.0
    tags = tags_from_xml(model, source)
    folder = writable_folder(registry)
    urdf_text = None
    if urdf is not None:
        urdf_path = Path(urdf).expanduser().resolve()
        if not urdf_path.is_file():
            raise XmlImportError(f"--urdf {urdf}: file not found")

        probe = process_urdf(HandDescriptor(name=hand_name, urdf=str(urdf_path), joints={}))
        actuated = list(probe.actuated_joints)
        if len(actuated) != model.n:
            raise XmlImportError(
                f"{source}: Dimensions={model.n} but {urdf_path.name} has {len(actuated)} "
                f"actuated joints ({', '.join(actuated)})"
            )
        if model.names:
            joints = [model.names.get(k, "") for k in range(model.n)]
            unknown = [j for j in joints if j not in actuated]
            if unknown:
                raise XmlImportError(
                    f"{source}: Joint_Names {unknown} are not joints of {urdf_path.name}; "
                    f"its actuated joints: {', '.join(actuated)}"
                )
        else:
            joints = actuated
    else:
        joints = [model.names.get(k) or f"j{k}" for k in range(model.n)]
        missing = [k for k in range(model.n) if k not in model.maxima or k not in model.minima]
        if missing:
            raise XmlImportError(
                f"{source}: without --urdf the limits come from Joint_Maxima / Joint_Minima, "
                f"which miss joints {missing}; give both for every joint or pass --urdf"
            )
        lower = [model.minima[k] * scale for k in range(model.n)]
        upper = [model.maxima[k] * scale for k in range(model.n)]
        bad = [k for k in range(model.n) if lower[k] > upper[k]]
        if bad:
            raise XmlImportError(f"{source}: Joint_Minima > Joint_Maxima for joints {bad}")
        urdf_path = folder / f"{hand_name}.urdf"
        urdf_text = _joints_only_urdf(hand_name, joints, lower, upper)
    if len(set(joints)) != len(joints):
        dupes = sorted({j for j in joints if joints.count(j) > 1})
        raise XmlImportError(f"{source}: Joint_Names names joints twice: {', '.join(dupes)}")
    data = {
        "name": hand_name,
        "description": f"imported from {Path(xml).name}"
        + (" (joints only, limits from the XML)" if urdf is None else ""),
        # a generated URDF sits beside the descriptor (relative), a given one is absolute
        "urdf": f"{hand_name}.urdf" if urdf_text is not None else portable_reference(urdf_path),
        "side": "none",
        "joints": dict(zip(joints, tags)),
        "origin": {joints[k]: v * scale for k, v in model.origin.items()},
        "delta": {"from": "limits"},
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
        with atomic_path(urdf_path, make_parents=True) as tmp:
            tmp.write_text(urdf_text, encoding="utf-8")
    with atomic_path(path, make_parents=True) as tmp:
        tmp.write_text(descriptor_to_toml(descriptor), encoding="utf-8")
    return path


__all__ = ["AXES", "XmlHand", "import_xml", "parse_xml", "tags_from_xml"]
