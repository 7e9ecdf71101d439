"""URDF text handling: resolve a descriptor's URDF reference, cut a hand's sub-tree out of a
larger robot, add the descriptor's frames as fixed links, and read mimic joints.

Everything works on the XML text with the standard library, so ``retarget list`` can count a
hand's joints without importing Pinocchio. The processed text is what Pinocchio, MuJoCo and
the viewer all load, so all three see the same links and frames.

Limits: a model is refused, with one :class:`~retarget.errors.DescriptorError` naming the file,
the element and the limit, before Pinocchio or MuJoCo reads it, when

- the file is larger than :data:`MAX_MODEL_BYTES` (16 MiB), its XML nests deeper than
  :data:`MAX_XML_DEPTH` (64) or holds more than :data:`MAX_XML_ELEMENTS` (200,000) elements;
- it has more than :data:`MAX_LINKS` links or :data:`MAX_JOINTS` joints (1,000 each), a link
  or joint without a name or two of one name, or a path of more than :data:`MAX_TREE_DEPTH`
  (64) links from the root to a leaf;
- a number of the URDF elements Pinocchio and MuJoCo read is not a plain finite decimal
  number (``nan``, ``inf``, ``1e999``, ``0x10``, ``1_0`` are refused), a vector has the wrong
  count, or a value is out of range: lengths [m], angles [rad], axes, joint limits and mimic
  multipliers and offsets within +-:data:`MAX_GEOMETRY` (1e4); masses, inertias, efforts,
  velocities, damping, friction, safety-controller and calibration values within
  +-:data:`MAX_PHYSICAL` (1e9); masses, velocities, sizes, radii, lengths and colours not
  negative; an axis not zero; a moving joint's ``lower`` not above its ``upper``;
- a mesh reference leaves its package or the model's folders (the containment rule of
  :mod:`retarget.model.resources`).
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from retarget.errors import DescriptorError, choice_list, close_matches
from retarget.model.descriptor import FrameSpec, HandDescriptor
from retarget.model.mirror import mirror_urdf
from retarget.model.resources import (
    EXAMPLE_ROBOT_DATA_SCHEME,
    MAX_GEOMETRY,
    MAX_JOINTS,
    MAX_LINKS,
    MAX_MODEL_BYTES,
    MAX_PHYSICAL,
    MAX_TREE_DEPTH,
    MESH_RULE,
    PACKAGE_SCHEME,
    RETARGET_SCHEME,
    climbs_out,
    example_robot_data_dir,
    inside,
    mesh_problem,
    package_dirs,
    package_file,
    package_locations,
    split_package_uri,
    urdf_dir,
)

MOVING_TYPES = ("revolute", "continuous", "prismatic")

#: the deepest XML nesting of a URDF (a URDF needs 5: robot, link, visual, geometry, mesh)
MAX_XML_DEPTH = 64
#: the most XML elements in a URDF
MAX_XML_ELEMENTS = 200_000
#: a plain decimal number as urdfdom and MuJoCo both read it
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_G, _P = MAX_GEOMETRY, MAX_PHYSICAL
#: element tag -> attribute -> (how many numbers, bound on |x|, must not be negative)
_JOINT_NUMBERS: dict[str, dict[str, tuple[int, float, bool]]] = {
    "origin": {"xyz": (3, _G, False), "rpy": (3, _G, False)},
    "axis": {"xyz": (3, _G, False)},
    "limit": {
        "lower": (1, _G, False),
        "upper": (1, _G, False),
        "effort": (1, _P, False),
        "velocity": (1, _P, True),
    },
    "mimic": {"multiplier": (1, _G, False), "offset": (1, _G, False)},
    "dynamics": {"damping": (1, _P, False), "friction": (1, _P, False)},
    "safety_controller": {
        "soft_lower_limit": (1, _P, False),
        "soft_upper_limit": (1, _P, False),
        "k_position": (1, _P, False),
        "k_velocity": (1, _P, False),
    },
    "calibration": {"rising": (1, _P, False), "falling": (1, _P, False)},
}
_INERTIAL_NUMBERS: dict[str, dict[str, tuple[int, float, bool]]] = {
    "origin": _JOINT_NUMBERS["origin"],
    "mass": {"value": (1, _P, True)},
    "inertia": {k: (1, _P, False) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
}
_SHAPE_NUMBERS: dict[str, dict[str, tuple[int, float, bool]]] = {
    "box": {"size": (3, _G, True)},
    "cylinder": {"radius": (1, _G, True), "length": (1, _G, True)},
    "capsule": {"radius": (1, _G, True), "length": (1, _G, True)},
    "sphere": {"radius": (1, _G, True)},
    "mesh": {"scale": (3, _G, False)},
}
_COLOR_NUMBERS: dict[str, tuple[int, float, bool]] = {"rgba": (4, _G, True)}


@dataclass(frozen=True)
class MimicJoint:
    """A joint that follows ``leader``: q = multiplier * q_leader + offset."""

    name: str
    leader: str
    multiplier: float
    offset: float


@dataclass(frozen=True)
class UrdfSource:
    """A resolved URDF: the file, the folders ``package://`` URIs resolve against, and the
    processed XML text (sub-tree, continuous joints as revolute, descriptor frames added)."""

    path: Path
    package_dirs: tuple[Path, ...]
    xml: str
    root_link: str
    moving_joints: tuple[str, ...]
    mimic: tuple[MimicJoint, ...]

    @property
    def actuated_joints(self) -> tuple[str, ...]:
        """Moving joints that are not mimic joints, in file (depth-first) order."""
        followers = {m.name for m in self.mimic}
        return tuple(j for j in self.moving_joints if j not in followers)


_ACCEPTED = (
    "accepted: 'retarget:FILE', 'example-robot-data:PATH', 'package://NAME/PATH' or a path "
    "to a .urdf"
)


def _urdf_files(folder: Path, limit: int = 400) -> list[str]:
    """Relative paths of the URDFs below ``folder`` (for error hints; at most ``limit``)."""
    found: list[str] = []
    for path in sorted(folder.rglob("*.urdf")):
        found.append(path.relative_to(folder).as_posix())
        if len(found) >= limit:
            break
    return found


def _is_file(path: Path) -> bool:
    try:
        return path.is_file()
    except (OSError, ValueError):  # too long, a NUL character
        return False


def _contained(descriptor: HandDescriptor, path: Path, folder: Path, what: str) -> None:
    """Refuse a ``retarget:`` / ``example-robot-data:`` reference that leaves its folder."""
    if not inside(path, folder):
        raise DescriptorError(
            f"hand {descriptor.name!r}: field 'urdf': {descriptor.urdf!r} points outside "
            f"{what} ({folder}); accepted: a file inside that folder (no '..' that climbs out of "
            "it, no symbolic link that leads out of it)"
        )


def locate_urdf(descriptor: HandDescriptor) -> Path:
    """The URDF file a descriptor's ``urdf`` field points at (no file is read).

    ``retarget:FILE`` is a URDF in the project's ``urdf/`` folder, ``example-robot-data:PATH``
    one under example-robot-data's ``robots/`` folder, ``package://NAME/PATH`` the file
    ``PATH`` of the installed package ``NAME`` (see
    :func:`retarget.model.resources.package_locations`), anything else a path (relative to
    the descriptor's folder). :func:`retarget.model.resources.portable_reference` writes these
    forms. The three package forms must stay inside their folder (checked on the path with
    ``..`` taken and on the real path): one that climbs or links out of it is refused.
    """
    ref = descriptor.urdf
    hint = ""
    if "\0" in ref:
        raise DescriptorError(
            f"hand {descriptor.name!r}: field 'urdf': {ref!r} holds a NUL character; {_ACCEPTED}"
        )
    if ref.startswith(RETARGET_SCHEME):
        folder = urdf_dir()
        path = folder / ref.removeprefix(RETARGET_SCHEME)
        _contained(descriptor, path, folder, "the project's urdf folder")
        hint = f"; files there: {choice_list(sorted(p.name for p in folder.glob('*.urdf')))}"
    elif ref.startswith(EXAMPLE_ROBOT_DATA_SCHEME):
        robots = example_robot_data_dir() / "robots"
        rel = ref.removeprefix(EXAMPLE_ROBOT_DATA_SCHEME)
        path = robots / rel
        _contained(descriptor, path, robots, "example-robot-data's robots folder")
        if not _is_file(path):
            hint = close_matches(rel, _urdf_files(robots))
    elif ref.startswith(PACKAGE_SCHEME):
        parts = split_package_uri(ref)
        name, rest = parts if parts is not None else ("", "")
        found = package_file(name, rest) if rest else None
        if found is not None:
            return found
        if climbs_out(rest.lstrip("/")):
            raise DescriptorError(
                f"hand {descriptor.name!r}: field 'urdf': {ref!r} points outside the package "
                f"{name!r}; accepted: package://NAME/PATH with PATH inside the package (no '..' "
                "that climbs out of it, no symbolic link that leads out of it)"
            )
        locations = package_locations(name) if name else ()
        if not locations:
            raise DescriptorError(
                f"hand {descriptor.name!r}: field 'urdf': {ref!r}: no installed package "
                f"{name!r} (searched example-robot-data, Python packages, ROS_PACKAGE_PATH and "
                f"AMENT_PREFIX_PATH); {_ACCEPTED}"
            )
        files = [f for location in locations for f in _urdf_files(location)]
        raise DescriptorError(
            f"hand {descriptor.name!r}: field 'urdf': {ref!r}: package {name!r} "
            f"({', '.join(str(p) for p in locations)}) has no file {rest!r}"
            f"{close_matches(rest, files)}; URDFs there: {choice_list(files) or '(none)'}"
        )
    else:
        try:
            path = Path(ref).expanduser()
        except RuntimeError:  # no home folder to expand '~' into
            path = Path(ref)
        path = path if path.is_absolute() else descriptor.folder / path
    if not _is_file(path):
        raise DescriptorError(
            f"hand {descriptor.name!r}: field 'urdf': file not found: {path}{hint} ({_ACCEPTED})"
        )
    return path


def resolve_urdf(descriptor: HandDescriptor) -> tuple[Path, tuple[Path, ...]]:
    """The URDF file a descriptor points at (:func:`locate_urdf`), and the package folders its
    mesh URIs resolve against (:func:`retarget.model.resources.package_dirs`; reads the file).
    """
    path = locate_urdf(descriptor)
    return path, package_dirs(path, _read_text(path, descriptor.name)[1])


def _root_tag(data: bytes) -> str | None:
    """The root element's tag of an XML document (None when it is not XML), reading only up
    to that element."""
    parser: ET.XMLPullParser[ET.Element] = ET.XMLPullParser(events=("start",))
    try:
        for start in range(0, len(data), 4096):
            parser.feed(data[start : start + 4096])
            for event in parser.read_events():
                element: object = event[-1]
                if isinstance(element, ET.Element):
                    return str(element.tag)
    except ET.ParseError:
        return None
    return None


def _read_text(path: Path, hand: str) -> tuple[bytes, str]:
    """The URDF file's bytes (for the XML parser, which honours a declared encoding) and its
    text decoded as UTF-8 (for finding ``package://`` URIs; undecodable bytes replaced).

    An MJCF file (root ``<mujoco>``) is converted to URDF text first
    (:func:`retarget.model.mjcf.mjcf_to_urdf`), so everything downstream sees one format.
    """
    try:
        with path.open("rb") as file:
            data = file.read(MAX_MODEL_BYTES + 1)
    except OSError as exc:
        raise DescriptorError(
            f"hand {hand!r}: field 'urdf': {path} cannot be read: {exc}"
        ) from None
    if len(data) > MAX_MODEL_BYTES:
        raise DescriptorError(
            f"hand {hand!r}: field 'urdf': {path} is larger than {MAX_MODEL_BYTES} bytes, the "
            "limit for a model file"
        )
    if _root_tag(data) == "mujoco":
        # deferred: MuJoCo (about 0.1 s) loads only for an MJCF model, not for `retarget list`
        from retarget.model.mjcf import mjcf_to_urdf

        text = mjcf_to_urdf(path, f"hand {hand!r}: field 'urdf'")
        return text.encode("utf-8"), text
    return data, data.decode("utf-8", errors="replace")


def parse_model_xml(data: bytes, where: str) -> ET.Element:
    """The root element of a model's XML text, read within :data:`MAX_XML_DEPTH` and
    :data:`MAX_XML_ELEMENTS` (entity expansion is bounded by the XML parser itself)."""
    parser: ET.XMLPullParser[ET.Element] = ET.XMLPullParser(events=("start", "end"))
    root: ET.Element | None = None
    depth = count = 0
    try:
        for start in range(0, max(len(data), 1), 1 << 16):
            parser.feed(data[start : start + (1 << 16)])
            for item in parser.read_events():
                event, element = item[0], item[-1]
                if event == "end":
                    depth -= 1
                    continue
                depth, count = depth + 1, count + 1
                if root is None and isinstance(element, ET.Element):
                    root = element
                if depth > MAX_XML_DEPTH:
                    raise DescriptorError(
                        f"{where}: XML nested deeper than {MAX_XML_DEPTH} elements, the limit "
                        "for a model file"
                    )
                if count > MAX_XML_ELEMENTS:
                    raise DescriptorError(
                        f"{where}: more than {MAX_XML_ELEMENTS} XML elements, the limit for a "
                        "model file"
                    )
        parser.close()
    except ET.ParseError as exc:
        raise DescriptorError(f"{where} is not valid XML: {exc}") from None
    if root is None:  # pragma: no cover - a document without an element does not parse
        raise DescriptorError(f"{where} is not valid XML: no element")
    return root


def _check_names(robot: ET.Element, where: str) -> None:
    """At most :data:`MAX_LINKS` links and :data:`MAX_JOINTS` joints, each named, no name
    used twice."""
    for kind, limit in (("link", MAX_LINKS), ("joint", MAX_JOINTS)):
        elements = robot.findall(kind)
        if len(elements) > limit:
            raise DescriptorError(
                f"{where} has {len(elements)} <{kind}> elements; at most {limit} are accepted"
            )
        seen: set[str] = set()
        for element in elements:
            name = element.get("name")
            if not name:
                raise DescriptorError(
                    f"{where}: a <{kind}> has no name; accepted: every {kind} named, each name once"
                )
            if name in seen:
                raise DescriptorError(
                    f"{where}: two <{kind}> elements are named {name!r}; accepted: every {kind} "
                    "named, each name once"
                )
            seen.add(name)


def _numbers(text: str, count: int, bound: float, positive: bool, label: str) -> list[float]:
    """The numbers of one attribute, checked: ``count`` plain finite decimals, |x| <= bound,
    none negative when ``positive``."""
    tokens = text.split()
    what = "a finite number" if count == 1 else f"{count} finite numbers"
    values = []
    for token in tokens:
        value = float(token) if _NUMBER.fullmatch(token) else math.nan
        values.append(value)
    if len(tokens) != count or not all(math.isfinite(v) for v in values):
        raise DescriptorError(f"{label}={text[:80]!r} is not {what}")
    for value in values:
        if abs(value) > bound:
            raise DescriptorError(
                f"{label}={text[:80]!r}: {value:g} is beyond the limit |x| <= {bound:g} (lengths "
                f"[m], angles [rad], axes, joint limits, mimic factors: {MAX_GEOMETRY:g}; "
                f"masses, inertias, efforts, velocities, damping, friction: {MAX_PHYSICAL:g})"
            )
        if positive and value < 0:
            raise DescriptorError(f"{label}={text[:80]!r} is negative; accepted: a value >= 0")
    return values


def _check_element(
    element: ET.Element, table: dict[str, tuple[int, float, bool]], label: str
) -> dict[str, list[float]]:
    values = {}
    for attribute, (count, bound, positive) in table.items():
        text = element.get(attribute)
        if text is not None:
            values[attribute] = _numbers(text, count, bound, positive, f"{label}: {attribute}")
    return values


def _check_numbers(robot: ET.Element, where: str) -> None:
    """Every number Pinocchio or MuJoCo reads from the (sub)tree, checked (module docstring)."""
    for material in robot.findall("material"):
        for color in material.findall("color"):
            _check_element(
                color, _COLOR_NUMBERS, f"{where}: material {material.get('name')!r} <color>"
            )
    for joint in robot.findall("joint"):
        name = joint.get("name")
        found: dict[str, dict[str, list[float]]] = {}
        for child in joint:
            table = _JOINT_NUMBERS.get(str(child.tag))
            if table is not None:
                label = f"{where}: joint {name!r} <{child.tag}>"
                found[str(child.tag)] = _check_element(child, table, label)
        axis = found.get("axis", {}).get("xyz")
        moves = joint.get("type") in MOVING_TYPES
        # a fixed joint's axis means nothing (URDF parsers ignore it; so101.urdf has 0 0 0)
        if moves and axis is not None and math.hypot(*axis) < 1e-9:
            raise DescriptorError(
                f"{where}: joint {name!r} <axis>: xyz={joint.find('axis').get('xyz')!r} "  # type: ignore[union-attr]
                "has no direction; accepted: a non-zero vector"
            )
        lower, upper = (found.get("limit", {}).get(k, [-math.inf])[0] for k in ("lower", "upper"))
        if joint.get("type") in ("revolute", "prismatic") and lower > upper > -math.inf:
            raise DescriptorError(
                f"{where}: joint {name!r} <limit>: lower={lower:g} is above upper={upper:g}; "
                "accepted: lower <= upper"
            )
    for link in robot.findall("link"):
        name = link.get("name")
        for inertial in link.findall("inertial"):
            for child in inertial:
                table = _INERTIAL_NUMBERS.get(str(child.tag))
                if table is not None:
                    label = f"{where}: link {name!r} <inertial><{child.tag}>"
                    _check_element(child, table, label)
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                for origin in element.findall("origin"):
                    label = f"{where}: link {name!r} <{tag}><origin>"
                    _check_element(origin, _JOINT_NUMBERS["origin"], label)
                for shape in element.findall("geometry/*"):
                    table = _SHAPE_NUMBERS.get(str(shape.tag))
                    if table is not None:
                        label = f"{where}: link {name!r} <{tag}><{shape.tag}>"
                        _check_element(shape, table, label)
                for color in element.findall("material/color"):
                    label = f"{where}: link {name!r} <{tag}><material><color>"
                    _check_element(color, _COLOR_NUMBERS, label)


def _check_meshes(robot: ET.Element, dirs: tuple[Path, ...], where: str) -> None:
    """Every mesh of the (sub)tree names a file, inside its package or the model's folders
    (:func:`retarget.model.resources.mesh_problem`)."""
    for link in robot.findall("link"):
        for tag in ("visual", "collision"):
            for mesh in link.findall(f"{tag}/geometry/mesh"):
                uri = mesh.get("filename", "")
                label = f"{where}: link {link.get('name')!r} <{tag}> mesh"
                if not uri.strip():
                    raise DescriptorError(
                        f"{label} has no filename; accepted: a mesh file, {MESH_RULE}"
                    )
                problem = mesh_problem(uri, dirs)
                if problem is not None:
                    raise DescriptorError(
                        f"{label} {uri[:200]!r} is refused: {problem}; {MESH_RULE}"
                    )


def _float_attr(element: ET.Element, name: str, default: float, where: str) -> float:
    text = element.get(name)
    if text is None:
        return default
    return _numbers(text, 1, MAX_GEOMETRY, False, f"{where}: {name}")[0]


def _check_frame(spec: FrameSpec, hand: str) -> None:
    """An added frame's offset within the limits of a URDF origin."""
    for attribute, values in (("xyz", spec.xyz), ("rpy", spec.rpy)):
        if not all(math.isfinite(v) and abs(v) <= MAX_GEOMETRY for v in values):
            raise DescriptorError(
                f"hand {hand!r}: field 'frames': frame {spec.name!r} {attribute} = "
                f"{list(values)} must be 3 finite numbers within +-{MAX_GEOMETRY:g}"
            )


def _children(robot: ET.Element) -> dict[str, list[ET.Element]]:
    """Parent link -> its child joints, in file order."""
    children: dict[str, list[ET.Element]] = {}
    for joint in robot.findall("joint"):
        parent = joint.find("parent")
        if parent is not None:
            children.setdefault(parent.get("link", ""), []).append(joint)
    return children


def _child_link(joint: ET.Element) -> str:
    child = joint.find("child")
    return child.get("link", "") if child is not None else ""


def _subtree(robot: ET.Element, root_link: str, hand: str) -> ET.Element:
    """The links and joints below ``root_link`` (materials kept), in file order.

    Every link is expanded once, so a cyclic URDF cannot loop here; a joint that leads back to
    a link already kept stays in the result, where :func:`_depth_first` reports the cycle.
    """
    links = {link.get("name", ""): link for link in robot.findall("link")}
    if root_link not in links:
        raise DescriptorError(
            f"hand {hand!r}: field 'root_link': link {root_link!r} is not in the URDF"
            f"{close_matches(root_link, links)}; accepted: a link of the URDF: "
            f"{choice_list(sorted(links))}"
        )
    children = _children(robot)
    keep: set[str] = set()
    keep_joints: list[ET.Element] = []
    stack = [root_link]
    while stack:
        link = stack.pop()
        if link in keep:
            continue
        keep.add(link)
        for joint in reversed(children.get(link, [])):
            keep_joints.append(joint)
            stack.append(_child_link(joint))
    position = {id(element): k for k, element in enumerate(robot)}
    keep_joints.sort(key=lambda joint: position[id(joint)])
    new = ET.Element("robot", {"name": robot.get("name", "robot")})
    for element in robot:
        if element.tag in ("material",):
            new.append(element)
    for name, link_element in links.items():
        if name in keep:
            new.append(link_element)
    for joint in keep_joints:
        new.append(joint)
    return new


def _frame_joint(spec: FrameSpec) -> list[ET.Element]:
    link = ET.Element("link", {"name": spec.name})
    joint = ET.Element("joint", {"name": f"{spec.name}_fixed", "type": "fixed"})
    ET.SubElement(joint, "parent", {"link": spec.parent or ""})
    ET.SubElement(joint, "child", {"link": spec.name})
    ET.SubElement(
        joint,
        "origin",
        {"xyz": " ".join(repr(v) for v in spec.xyz), "rpy": " ".join(repr(v) for v in spec.rpy)},
    )
    return [link, joint]


def _depth_first(robot: ET.Element, root: str) -> tuple[list[ET.Element], set[str]]:
    """Moving joints in depth-first order from the root, sibling joints sorted by name: the
    order Pinocchio's URDF parser produces (urdfdom keeps a link's child joints sorted); and
    every link reached from the root."""
    children = _children(robot)
    order: list[ET.Element] = []
    seen = {root}

    def sorted_children(link: str) -> list[ET.Element]:
        return sorted(children.get(link, []), key=lambda j: j.get("name", ""))

    # Iterative pre-order (a deep or cyclic URDF must not exhaust Python's recursion).
    depth = {root: 1}
    stack = list(reversed(sorted_children(root)))
    while stack:
        joint = stack.pop()
        if joint.get("type") in MOVING_TYPES:
            order.append(joint)
        link = _child_link(joint)
        if link in seen:
            raise DescriptorError(
                f"URDF joint {joint.get('name')!r} leads back to link {link!r}: the links form "
                "a cycle or a link has two parents; a URDF must be a tree"
            )
        seen.add(link)
        parent = joint.find("parent")
        depth[link] = depth.get(parent.get("link", "") if parent is not None else "", 0) + 1
        if depth[link] > MAX_TREE_DEPTH:
            raise DescriptorError(
                f"the path from the root link {root!r} to link {link!r} passes more than "
                f"{MAX_TREE_DEPTH} links, the limit for a model"
            )
        stack.extend(reversed(sorted_children(link)))
    return order, seen


def _root_of(robot: ET.Element, hand: str, path: Path) -> str:
    """The one root link of a whole URDF (no ``root_link`` given)."""
    where = f"hand {hand!r}: field 'urdf': {path}"
    links = [link.get("name", "") for link in robot.findall("link")]
    if not links:
        raise DescriptorError(f"{where} has no <link>; a URDF needs a tree of links and joints")
    child_links = {_child_link(joint) for joint in robot.findall("joint")}
    roots = [name for name in links if name not in child_links]
    if not roots:  # every link is some joint's child: a cycle, which _depth_first reports
        return links[0]
    if len(roots) > 1:
        raise DescriptorError(
            f"{where} has {len(roots)} root links (links that are no joint's child): "
            f"{choice_list(roots)}; a URDF must be one tree: give root_link = the hand's base "
            "link to keep the sub-tree below it"
        )
    return roots[0]


def _check_joint_links(robot: ET.Element, links: set[str], known: set[str], where: str) -> None:
    """Every joint names a parent and a child link that the (sub)tree defines (``links``);
    ``known``: every link of the whole URDF, for the suggestion."""
    for joint in robot.findall("joint"):
        for end in ("parent", "child"):
            element = joint.find(end)
            link = element.get("link") if element is not None else None
            if link is None:
                raise DescriptorError(
                    f"{where}: joint {joint.get('name')!r} has no <{end} link=...>; every "
                    "joint needs a parent and a child link"
                )
            if link not in links:
                raise DescriptorError(
                    f"{where}: joint {joint.get('name')!r} has {end} link {link!r}, which is "
                    f"not a <link> of the URDF{close_matches(link, known)}"
                )


def _read_mimic(
    moving: list[ET.Element], all_joints: dict[str, str], cut: str | None, where: str
) -> list[MimicJoint]:
    """The mimic joints among ``moving`` (the (sub)tree's moving joints), each checked: its
    leader is a moving joint of the same (sub)tree and not itself a mimic joint.

    ``all_joints``: name -> type of every joint of the whole URDF (to say when a leader lies
    outside the sub-tree); ``cut``: the root link of the sub-tree, or None for the whole URDF.
    """
    tree = {j.get("name", ""): j for j in moving}
    rule = (
        "a mimic joint must follow a moving joint (revolute, continuous or prismatic) of the "
        "same tree that is not itself a mimic joint"
    )
    scope = f"the sub-tree below root_link {cut!r}" if cut else "the URDF"
    leaders = [n for n, j in tree.items() if j.find("mimic") is None]  # the valid leaders
    mimic: list[MimicJoint] = []
    for name, joint in tree.items():
        element = joint.find("mimic")
        if element is None:
            continue
        leader = element.get("joint", "")
        if not leader:
            raise DescriptorError(
                f"{where}: joint {name!r} has a <mimic> without joint=...; {rule}"
            )
        if leader == name:
            raise DescriptorError(f"{where}: joint {name!r} mimics itself; {rule}")
        if leader not in tree:
            if all_joints.get(leader) is None:
                reason = f"which is not a joint of {scope}{close_matches(leader, leaders)}"
            elif all_joints[leader] not in MOVING_TYPES:
                kind = all_joints[leader] or "typeless"
                reason = f"a {kind} joint, not a moving one (revolute, continuous, prismatic)"
            else:
                reason = f"which lies outside {scope} (pick a root link above both joints)"
            raise DescriptorError(f"{where}: joint {name!r} mimics {leader!r}, {reason}; {rule}")
        upstream = tree[leader].find("mimic")
        if upstream is not None:
            raise DescriptorError(
                f"{where}: joint {name!r} mimics {leader!r}, which itself mimics "
                f"{upstream.get('joint', '')!r}; chained mimic joints are not supported: make "
                f"{name!r} follow {upstream.get('joint', '')!r} directly"
            )
        label = f"{where}: joint {name!r} <mimic>"
        mimic.append(
            MimicJoint(
                name=name,
                leader=leader,
                multiplier=_float_attr(element, "multiplier", 1.0, label),
                offset=_float_attr(element, "offset", 0.0, label),
            )
        )
        # Pinocchio (mimic=False) loads the follower as an independent joint and the Hand
        # fills it in from its leader; MuJoCo compiles the tag into an equality constraint.
    return mimic


def process_urdf(descriptor: HandDescriptor, extra_frames: Iterable[FrameSpec] = ()) -> UrdfSource:
    """Load the descriptor's URDF and return its processed text and joint structure.

    Steps: cut the sub-tree below ``root_link`` (if given); turn ``continuous`` joints into
    ``revolute`` ones limited to [-pi, pi] rad (so every joint has one coordinate); add every
    frame the descriptor defines by offset (``xyz`` [m], ``rpy`` [rad] in its parent link) as
    a fixed child link; compute the package folders of its mesh URIs
    (:func:`retarget.model.resources.package_dirs`).

    A model that cannot make a hand raises one :class:`~retarget.errors.DescriptorError`
    naming the hand, the field and what is accepted, before anything is built: a root link
    not in the URDF or with nothing below it, several root links (no ``root_link`` given), no
    moving joint, a joint naming an undefined link, links that do not form a tree, a mimic
    joint whose leader is missing, outside the sub-tree, fixed, or itself a mimic joint, an
    added frame named like a link or joint of the URDF, and a model beyond the limits of the
    module docstring (size, counts, depth, numbers, mesh containment).
    """
    hand = descriptor.name
    path = locate_urdf(descriptor)
    data, text = _read_text(path, hand)
    in_file = f"hand {hand!r}: field 'urdf': {path}"
    robot = parse_model_xml(data, in_file)
    if robot.tag != "robot":
        raise DescriptorError(
            f"hand {hand!r}: field 'urdf': {path} has root <{robot.tag}>, not <robot> (a URDF) "
            "or <mujoco> (an MJCF)"
        )
    _check_names(robot, in_file)
    all_joints = {j.get("name", ""): j.get("type", "") for j in robot.findall("joint")}
    parent_of = {_child_link(j): j.find("parent") for j in robot.findall("joint")}
    known = {link.get("name", "") for link in robot.findall("link")}
    cut = descriptor.root_link
    field = "root_link" if cut is not None else "urdf"
    where = f"hand {hand!r}: field {field!r}: {path}"
    if cut is not None:
        robot = _subtree(robot, cut, hand)
        root = cut
    else:
        root = _root_of(robot, hand, path)
    _check_numbers(robot, in_file)
    dirs = package_dirs(path, text)
    _check_meshes(robot, dirs, in_file)
    if descriptor.mirrored:  # a left hand from a right one: reflected through the root's x-z
        robot = ET.fromstring(mirror_urdf(ET.tostring(robot, encoding="unicode")))
    links = {link.get("name", "") for link in robot.findall("link")}
    _check_joint_links(robot, links, known, f"hand {hand!r}: field 'urdf': {path}")
    root_has_children = bool(_children(robot).get(root))
    for joint in robot.findall("joint"):
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit", {"effort": "0", "velocity": "0"})
            limit.set("lower", repr(-math.pi))
            limit.set("upper", repr(math.pi))
    specs = [descriptor.palm, *descriptor.fingertips.values(), *extra_frames]
    joint_names = {j.get("name", "") for j in robot.findall("joint")}
    for spec in specs:
        if spec is None or not spec.added:
            continue
        _check_frame(spec, hand)
        if spec.name in joint_names or f"{spec.name}_fixed" in joint_names:
            raise DescriptorError(
                f"hand {hand!r}: field 'frames': the added frame {spec.name!r} has the name of a "
                "joint of the URDF, so two frames would answer to it; rename the added frame "
                f'(name = "{spec.name}_frame" in its table)'
            )
        if spec.parent not in links:
            raise DescriptorError(
                f"hand {hand!r}: field 'frames': frame {spec.name!r} has parent "
                f"{spec.parent!r}, which is not a link of the URDF"
                f"{close_matches(spec.parent or '', links)}"
            )
        if spec.name in links:
            raise DescriptorError(
                f"hand {hand!r}: field 'frames': frame {spec.name!r} already "
                "exists in the URDF; name the existing frame instead of adding it"
            )
        robot.extend(_frame_joint(spec))
        links.add(spec.name)
        joint_names.add(f"{spec.name}_fixed")
    try:
        moving, reached = _depth_first(robot, root)
    except DescriptorError as exc:
        raise DescriptorError(f"hand {hand!r}: field 'urdf': {path}: {exc}") from None
    unreached = sorted(links - reached)
    if unreached:
        raise DescriptorError(
            f"hand {hand!r}: field 'urdf': {path}: links {choice_list(unreached)} cannot be "
            f"reached from the root link {root!r}: their joints form a cycle; a URDF must be a "
            "tree"
        )
    if not root_has_children:
        parent = parent_of.get(root)
        hint = f" (its parent link: {parent.get('link', '')!r})" if parent is not None else ""
        raise DescriptorError(
            f"{where}: the root link {root!r} has no child links: there is nothing below it"
            f"{hint}; accepted: the hand's base link, with the finger joints below it"
        )
    if not moving:
        raise DescriptorError(
            f"{where}: no actuated joint below {root!r} (every joint of the tree is fixed, "
            "floating or planar); accepted: a tree with at least one revolute, continuous or "
            "prismatic joint"
        )
    mimic = _read_mimic(moving, all_joints, cut, f"hand {hand!r}: field 'urdf': {path}")
    return UrdfSource(
        path=path,
        package_dirs=dirs,
        xml=ET.tostring(robot, encoding="unicode"),
        root_link=root,
        moving_joints=tuple(j.get("name", "") for j in moving),
        mimic=tuple(mimic),
    )
