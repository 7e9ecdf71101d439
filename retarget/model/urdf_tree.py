"""URDF text handling: resolve a descriptor's URDF reference, cut a hand's sub-tree out of a
larger robot, add the descriptor's frames as fixed links, and read mimic joints.

Everything works on the XML text with the standard library, so ``retarget list`` can count a
hand's joints without importing Pinocchio. The processed text is what Pinocchio, MuJoCo and
the viewer all load, so all three see the same links and frames.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from retarget.errors import DescriptorError, choice_list, close_matches
from retarget.model.descriptor import FrameSpec, HandDescriptor
from retarget.model.mirror import mirror_urdf
from retarget.model.resources import (
    EXAMPLE_ROBOT_DATA_SCHEME,
    PACKAGE_SCHEME,
    RETARGET_SCHEME,
    example_robot_data_dir,
    package_dirs,
    package_file,
    package_locations,
    split_package_uri,
    urdf_dir,
)

MOVING_TYPES = ("revolute", "continuous", "prismatic")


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


def locate_urdf(descriptor: HandDescriptor) -> Path:
    """The URDF file a descriptor's ``urdf`` field points at (no file is read).

    ``retarget:FILE`` is a URDF in the project's ``urdf/`` folder, ``example-robot-data:PATH``
    one under example-robot-data's ``robots/`` folder, ``package://NAME/PATH`` the file
    ``PATH`` of the installed package ``NAME`` (see
    :func:`retarget.model.resources.package_locations`), anything else a path (relative to
    the descriptor's folder). :func:`retarget.model.resources.portable_reference` writes these
    forms.
    """
    ref = descriptor.urdf
    hint = ""
    if ref.startswith(RETARGET_SCHEME):
        folder = urdf_dir()
        path = folder / ref.removeprefix(RETARGET_SCHEME)
        hint = f"; files there: {choice_list(sorted(p.name for p in folder.glob('*.urdf')))}"
    elif ref.startswith(EXAMPLE_ROBOT_DATA_SCHEME):
        robots = example_robot_data_dir() / "robots"
        rel = ref.removeprefix(EXAMPLE_ROBOT_DATA_SCHEME)
        path = robots / rel
        if not path.is_file():
            hint = close_matches(rel, _urdf_files(robots))
    elif ref.startswith(PACKAGE_SCHEME):
        parts = split_package_uri(ref)
        name, rest = parts if parts is not None else ("", "")
        found = package_file(name, rest) if rest else None
        if found is not None:
            return found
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
        path = Path(ref).expanduser()
        path = path if path.is_absolute() else descriptor.folder / path
    if not path.is_file():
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
        data = path.read_bytes()
    except OSError as exc:
        raise DescriptorError(
            f"hand {hand!r}: field 'urdf': {path} cannot be read: {exc}"
        ) from None
    if _root_tag(data) == "mujoco":
        # deferred: MuJoCo (about 0.1 s) loads only for an MJCF model, not for `retarget list`
        from retarget.model.mjcf import mjcf_to_urdf

        text = mjcf_to_urdf(path, f"hand {hand!r}: field 'urdf'")
        return text.encode("utf-8"), text
    return data, data.decode("utf-8", errors="replace")


def _float_attr(element: ET.Element, name: str, default: float, where: str) -> float:
    text = element.get(name)
    if text is None:
        return default
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise DescriptorError(f"{where}: {name}={text!r} is not a finite number")
    return value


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
    moving joint, a joint naming an undefined link, links that do not form a tree, and a mimic
    joint whose leader is missing, outside the sub-tree, fixed, or itself a mimic joint.
    """
    hand = descriptor.name
    path = locate_urdf(descriptor)
    data, text = _read_text(path, hand)
    try:
        robot = ET.fromstring(data)
    except ET.ParseError as exc:
        raise DescriptorError(
            f"hand {hand!r}: field 'urdf': {path} is not valid XML: {exc}"
        ) from exc
    if robot.tag != "robot":
        raise DescriptorError(
            f"hand {hand!r}: field 'urdf': {path} has root <{robot.tag}>, not <robot> (a URDF) "
            "or <mujoco> (an MJCF)"
        )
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
    for spec in specs:
        if spec is None or not spec.added:
            continue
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
        package_dirs=package_dirs(path, text),
        xml=ET.tostring(robot, encoding="unicode"),
        root_link=root,
        moving_joints=tuple(j.get("name", "") for j in moving),
        mimic=tuple(mimic),
    )
