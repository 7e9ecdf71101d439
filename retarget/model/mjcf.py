"""MJCF (MuJoCo XML) hand models, converted into the URDF text the rest of the pipeline loads.

:func:`is_mjcf` tells an MJCF file (root element ``<mujoco>``) from a URDF; :func:`mjcf_to_urdf`
compiles it with MuJoCo's own compiler (so default classes, ``childclass``, ``<include>``,
``meshdir``/``assetdir``, ``angle="degree"``, ``eulerseq`` and every orientation form --
``quat``, ``euler``, ``axisangle``, ``xyaxes``, ``zaxis``, ``fromto`` -- are resolved exactly as
MuJoCo resolves them) and writes the compiled model as URDF text. Nothing is read or written
at import; the conversion reads only the MJCF file, its includes and its mesh files.

Units and frames
    Lengths are metres, angles radians (MuJoCo's compiled values, whatever the file's
    ``<compiler angle>``), masses kilograms, inertias kg m^2. Every URDF pose is relative to its
    parent link. The URDF root link is the first child body of ``worldbody``, at its own frame:
    its pose in the world (and a free joint on it) is dropped. When that body has hinge or slide
    joints, a fixed root link ``world`` (MuJoCo's world frame) is added above it instead.

What the URDF holds
    * one link per body, named after the body, whose frame is the MuJoCo body frame;
    * one URDF joint per hinge (``revolute``) or slide (``prismatic``) joint, named after the
      joint, with the joint's axis (a unit vector in the body frame) and ``range`` as
      ``<limit lower upper>`` (rad or m; an unlimited hinge gets [-pi, pi]). The URDF joint frame
      sits at the MJCF joint anchor (``pos``), so a joint ``pos`` offset is honoured, and a
      joint's ``ref`` is kept: URDF q = MuJoCo ``qpos`` for every joint. A body with several
      joints becomes a chain of links ``<body>__<joint>`` (one per joint except the last) ending
      in the body's link; when the last joint's anchor is not at the body origin, it ends in
      ``<body>__<joint>`` too and a fixed joint moves from the anchor to the body's link. The
      ``<body>__<joint>`` links carry a negligible placeholder inertial (1e-6 kg, 1e-12 kg m^2
      about their origin), since MuJoCo refuses moving bodies without mass when the twin loads
      the URDF; the body's own mass is on its link. Bodies without joints hang from their
      parent by a fixed joint; the fixed joint into link X is named ``X__fixed``. ``effort``
      (N m or N) is the joint's ``actuatorfrcrange`` bound when limited, else 0; MJCF has no
      velocity limits, so ``velocity`` is 0 (give ``velocity_limits`` in the hand descriptor);
    * the body's inertial (``body_mass``, ``body_inertia`` about ``body_ipos`` along
      ``body_iquat``) when its mass is positive;
    * its geoms: a geom that collides (``contype`` or ``conaffinity`` non-zero) is a
      ``<collision>``; a body's non-colliding geoms are its ``<visual>`` elements, or all its
      geoms when it has no non-colliding one (so a Menagerie model shows its visual meshes, a
      plain model its primitives). Sphere, box (full sizes), cylinder and mesh convert exactly; a
      capsule becomes its exact union of a cylinder and two end spheres; an ellipsoid (URDF has
      none) its bounding box; planes, height fields and SDF geoms are dropped. A mesh geom names
      the mesh file by absolute path (resolved by MuJoCo against ``meshdir``/``assetdir``; no
      package folders needed) with the mesh ``scale``; its origin undoes MuJoCo's re-centring of
      the mesh at its inertial frame (``mesh_pos``, ``mesh_quat``), so the file's vertices land
      where MuJoCo puts them. Colours come from the geom ``rgba`` or its material;
    * every site of a converted body as a fixed child link named after the site, at the site's
      pose (fingertip frames);
    * joint couplings as ``<mimic joint multiplier offset>`` on the follower: an active
      ``<equality><joint joint1 joint2 polycoef>`` makes joint1 follow joint2 when the
      polynomial is linear (MuJoCo's law: ``q1 - ref1 = c0 + c1 (q2 - ref2)``); an active
      ``<equality><tendon>`` on a fixed tendon of two joints, ``a q1 + b q2`` held at its
      reference length (plus ``polycoef[0]``), makes the later joint of the tree follow the
      earlier one; a tendon equality between two one-joint fixed tendons likewise. Chains of
      couplings are composed so that every follower names an independent leader.

What is refused (:class:`~retarget.errors.DescriptorError`, naming the element)
    files larger than ``MAX_MODEL_BYTES`` (16 MiB), ``<include>`` files outside the MJCF's
    folder and its ROS package or more than ``MAX_INCLUDES`` (100) of them, more than ``MAX_LINKS`` bodies or sites or
    ``MAX_JOINTS`` joints (1,000 each), bodies nested deeper than ``MAX_TREE_DEPTH`` (64), all
    checked before MuJoCo compiles the model (:mod:`retarget.model.resources`); asset files
    (meshes, height fields, skins, textures) outside the MJCF's folder and its ROS package
    (the nearest folder above it with a ``package.xml``), checked before MuJoCo reads them;
    compiled numbers that are not finite (MuJoCo reads ``nan`` and ``inf``) or beyond
    ``MAX_GEOMETRY`` (lengths, angles, axes, ranges, couplings: 1e4) or ``MAX_PHYSICAL``
    (masses, inertias, forces: 1e9); ball joints and free joints below the root (URDF joints have one DOF), unlimited slide
    joints, non-linear ``polycoef`` (c2, c3 or c4 non-zero), joint equalities without
    ``joint2``, active connect / weld / distance / flex equalities (closed loops), tendon
    equalities URDF cannot express (spatial tendons, more than two joints, a coupling of a joint
    with itself), a joint with two leaders, cyclic couplings, and names that would clash in the
    URDF (MuJoCo keeps sites and bodies in separate name spaces, URDF links share one).

What MuJoCo prints while it parses and compiles (warnings such as "XML contains a 'NaN'") is
captured (:class:`~retarget.model.resources.NativeOutput`) and folded into the error line, or
shown as one ``note:`` line when the model is good.

Unnamed elements get names: a body ``body<id>`` (its MuJoCo body id), a joint
``<body>__joint<k>`` and a site ``<body>__site<k>`` (the k-th of its body, from 0).

Dropped silently: bodies that are not below the first child of ``worldbody`` (a scene's other
bodies), the world body's own geoms and sites, cameras, lights, actuators, sensors, contact
settings, textures, tendons without an equality, inactive equalities and those that involve
no converted body, and geoms of the shapes
listed above. Meshes given inline (vertices in the XML, no file) are dropped too.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.errors import DescriptorError
from retarget.model.resources import (
    MAX_GEOMETRY,
    MAX_JOINTS,
    MAX_LINKS,
    MAX_MODEL_BYTES,
    MAX_PHYSICAL,
    MAX_TREE_DEPTH,
    NativeOutput,
    inside,
    own_package,
)

FloatArray = NDArray[np.float64]

_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
_BALL = int(mujoco.mjtJoint.mjJNT_BALL)
_FREE = int(mujoco.mjtJoint.mjJNT_FREE)
_JOINT_KIND = {_HINGE: "hinge", _SLIDE: "slide", _BALL: "ball", _FREE: "free"}
_EQ_NAMES = {int(v): k.removeprefix("mjEQ_").lower() for k, v in mujoco.mjtEq.__members__.items()}
_WRAP_JOINT = int(mujoco.mjtWrap.mjWRAP_JOINT)
_SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX, _MESH = (
    int(getattr(mujoco.mjtGeom, f"mjGEOM_{n}"))
    for n in ("SPHERE", "CAPSULE", "ELLIPSOID", "CYLINDER", "BOX", "MESH")
)
_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)  # MuJoCo's default geom colour
_PLACEHOLDER_MASS = 1e-6  # kg, on the '<body>__<joint>' links (see _add_placeholder_inertial)
_PLACEHOLDER_INERTIA = 1e-12  # kg m^2
_LINEAR_TOL = 1e-12  # polycoef entries c2..c4 and tendon coefficients this small count as 0


def is_mjcf(path: Path) -> bool:
    """True if ``path`` is an XML file whose root element is ``<mujoco>`` (an MJCF model).

    Only the root element's tag is read; a missing file or one that is not XML is not MJCF.
    """
    try:
        for _, element in ET.iterparse(path, events=("start",)):
            return element.tag == "mujoco"
    except (ET.ParseError, OSError):
        return False
    return False


# ----------------------------------------------------------------------------- rigid transforms


def _quat_matrix(quat: FloatArray) -> FloatArray:
    """The rotation matrix of a MuJoCo quaternion (w, x, y, z), normalised first."""
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _pose(pos: ArrayLike | None = None, rot: ArrayLike | None = None) -> FloatArray:
    """A 4x4 homogeneous transform from a translation (m) and a 3x3 rotation."""
    T = np.eye(4)
    if rot is not None:
        T[:3, :3] = rot
    if pos is not None:
        T[:3, 3] = pos
    return T


def _pose_quat(pos: FloatArray, quat: FloatArray) -> FloatArray:
    return _pose(pos, _quat_matrix(quat))


def _inverse(T: FloatArray) -> FloatArray:
    R = T[:3, :3]
    return _pose(-R.T @ T[:3, 3], R.T)


def _axis_rotation(axis: FloatArray, angle: float) -> FloatArray:
    """Rotation by ``angle`` (rad) about the unit vector ``axis`` (Rodrigues)."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def _rpy(R: FloatArray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw (rad) of a rotation matrix: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: roll and yaw share one axis
        return 0.0, pitch, math.atan2(-R[0, 1], R[1, 1])
    return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])


def _num(value: float) -> str:
    """Shortest text that reads back as the same float (no ``-0``)."""
    value = float(value)
    return "0" if value == 0.0 else repr(value)


def _nums(values: object) -> str:
    return " ".join(_num(v) for v in np.asarray(values, dtype=float).ravel())


def _origin(parent: ET.Element, T: FloatArray) -> None:
    ET.SubElement(parent, "origin", {"xyz": _nums(T[:3, 3]), "rpy": _nums(_rpy(T[:3, :3]))})


# ----------------------------------------------------------------------------- the conversion


@dataclass
class _Mimic:
    """follower = multiplier * leader + offset (URDF ``<mimic>``); ``source`` names the MJCF
    element it comes from, for error messages."""

    leader: int
    multiplier: float
    offset: float
    source: str


@dataclass
class _Urdf:
    """The URDF being written: links and joints in depth-first order, names kept unique."""

    label: str
    path: Path
    robot: ET.Element
    link_names: set[str] = field(default_factory=set)
    joint_names: set[str] = field(default_factory=set)
    joints: dict[str, ET.Element] = field(default_factory=dict)

    def fail(self, message: str) -> DescriptorError:
        return DescriptorError(f"{self.label}: MJCF {self.path}: {message}")

    def link(self, name: str, what: str) -> ET.Element:
        if name in self.link_names:
            raise self.fail(
                f"{what} {name!r} would be a second URDF link of that name (URDF links share "
                "one name space with bodies, sites and the '<body>__<joint>' links): rename it"
            )
        self.link_names.add(name)
        return ET.SubElement(self.robot, "link", {"name": name})

    def joint(self, name: str, kind: str, parent: str, child: str, T: FloatArray) -> ET.Element:
        if name in self.joint_names:
            raise self.fail(
                f"joint name {name!r} is used twice in the URDF (MJCF joints and the fixed "
                "joints 'X__fixed' share one name space): rename it"
            )
        self.joint_names.add(name)
        element = ET.SubElement(self.robot, "joint", {"name": name, "type": kind})
        ET.SubElement(element, "parent", {"link": parent})
        ET.SubElement(element, "child", {"link": child})
        _origin(element, T)
        self.joints[name] = element
        return element


#: the most ``<include>`` elements an MJCF model (with its included files) may hold
MAX_INCLUDES = 100


def _check_includes(path: Path, where: str) -> None:
    """Every ``<include file>`` of the model (and of the files it includes) inside the MJCF's
    folder or its ROS package, each file within the size limit, before MuJoCo reads them.
    MuJoCo resolves an include against the main file's folder."""
    roots = [path.parent, *filter(None, [own_package(path)])]
    pending, seen = [path], {os.path.abspath(path)}
    while pending:
        current = pending.pop()
        try:
            elements = [e for _, e in ET.iterparse(current) if e.tag == "include"]
        except (ET.ParseError, OSError):
            return  # MuJoCo reports the file it cannot read or parse
        for element in elements:
            file = element.get("file", "")
            target = Path(file) if Path(file).is_absolute() else path.parent / file
            if "\0" in file or not any(inside(target, root) for root in roots):
                raise DescriptorError(
                    f"{where}: <include file={file[:200]!r}> is refused: it lies outside the "
                    f"MJCF's folder; accepted: files below {path.parent} or its ROS package "
                    "(the folder with the package.xml)"
                )
            try:
                size = target.stat().st_size if target.is_file() else 0
            except (OSError, ValueError):
                size = 0
            if size > MAX_MODEL_BYTES:
                raise DescriptorError(
                    f"{where}: <include file={file[:200]!r}> is larger than {MAX_MODEL_BYTES} "
                    "bytes, the limit for a model file"
                )
            if os.path.abspath(target) not in seen and size:
                seen.add(os.path.abspath(target))
                pending.append(target)
            if len(seen) > MAX_INCLUDES:
                raise DescriptorError(
                    f"{where}: more than {MAX_INCLUDES} included files, the limit for a model"
                )


def _check_spec(spec: mujoco.MjSpec, path: Path, where: str) -> None:
    """The parsed model within the counts and depth limits, and its asset files inside the
    MJCF's folder or its ROS package, before MuJoCo compiles it (and reads the assets)."""
    for what, count, limit in (
        ("bodies", len(spec.bodies) - 1, MAX_LINKS),
        ("sites", len(spec.sites), MAX_LINKS),
        ("joints", len(spec.joints), MAX_JOINTS),
    ):
        if count > limit:
            raise DescriptorError(f"{where}: {count} {what}; at most {limit} are accepted")
    stack = [(spec.worldbody, 0)]
    while stack:
        body, depth = stack.pop()
        if depth > MAX_TREE_DEPTH:
            raise DescriptorError(
                f"{where}: bodies nested deeper than {MAX_TREE_DEPTH}, the limit for a model "
                f"(body {str(body.name) or '(unnamed)'!r})"
            )
        stack.extend((child, depth + 1) for child in body.bodies)
    base = Path(spec.modelfiledir) if spec.modelfiledir else path.parent
    roots = [path.parent, *filter(None, [own_package(path)])]

    def located(file: str, folder: str) -> Path:
        name = Path(Path(file).name if spec.strippath else file)
        if name.is_absolute():
            return name
        directory = Path(folder)
        return (directory if directory.is_absolute() else base / directory) / name

    files = [(f"mesh {m.name!r}", located(m.file, spec.meshdir)) for m in spec.meshes if m.file]
    files += [(f"hfield {h.name!r}", located(h.file, spec.meshdir)) for h in spec.hfields if h.file]
    files += [(f"skin {k.name!r}", located(k.file, spec.meshdir)) for k in spec.skins if k.file]
    for texture in spec.textures:
        for file in [texture.file, *texture.cubefiles]:
            if file:
                files.append((f"texture {texture.name!r}", located(file, spec.texturedir)))
    for what, file in files:
        if "\0" in str(file) or not any(inside(file, root) for root in roots):
            raise DescriptorError(
                f"{where}: {what}: file {os.path.abspath(file)[:200]!r} is refused: it lies outside the "
                f"MJCF's folder; accepted: asset files below {path.parent} or its ROS package "
                "(the folder with the package.xml)"
            )


def _compile(path: Path, label: str) -> tuple[mujoco.MjSpec, mujoco.MjModel]:
    """Parse and compile an MJCF file, keeping every body (no static fusing) and every geom;
    inertias that violate the triangle inequality are balanced (``balanceinertia``)."""
    where = f"{label}: MJCF {path}"
    try:
        size = path.stat().st_size if path.is_file() else -1
    except (OSError, ValueError):
        size = -1
    if size < 0:
        raise DescriptorError(f"{where}: file not found")
    if size > MAX_MODEL_BYTES:
        raise DescriptorError(
            f"{where}: larger than {MAX_MODEL_BYTES} bytes, the limit for a model file"
        )
    if not is_mjcf(path):
        try:
            tag = ET.parse(path).getroot().tag
        except ET.ParseError as exc:
            raise DescriptorError(f"{where}: not an MJCF file (not valid XML: {exc})") from None
        raise DescriptorError(
            f"{where}: not an MJCF file: its root element is <{tag}>, expected <mujoco>"
        )
    _check_includes(path, where)
    capture = NativeOutput(note=f"{where}: MuJoCo")
    try:
        with capture:
            spec = mujoco.MjSpec.from_file(str(path))
            _check_spec(spec, path, where)
            spec.compiler.fusestatic = False
            spec.compiler.discardvisual = False
            spec.compiler.balanceinertia = True  # as the twin compiles URDFs; only fixes bad ones
            model = spec.compile()
            _check_numbers(model, where)  # a refusal here drops MuJoCo's NaN warning
    except ValueError as exc:
        reason = " ".join(str(exc).split())  # MuJoCo's message spans lines
        detail = capture.summary()
        if detail and detail not in reason:
            reason = f"{reason}; {detail}"
        raise DescriptorError(f"{where}: MuJoCo cannot compile it: {reason}") from None
    return spec, model


#: compiled arrays the conversion reads -> the bound on |x| (module docstring)
_BOUNDED = {
    "body_pos": MAX_GEOMETRY,
    "body_quat": MAX_GEOMETRY,
    "body_ipos": MAX_GEOMETRY,
    "body_iquat": MAX_GEOMETRY,
    "body_mass": MAX_PHYSICAL,
    "body_inertia": MAX_PHYSICAL,
    "jnt_pos": MAX_GEOMETRY,
    "jnt_axis": MAX_GEOMETRY,
    "jnt_range": MAX_GEOMETRY,
    "jnt_actfrcrange": MAX_PHYSICAL,
    "qpos0": MAX_GEOMETRY,
    "geom_pos": MAX_GEOMETRY,
    "geom_quat": MAX_GEOMETRY,
    "geom_size": MAX_GEOMETRY,
    "geom_rgba": MAX_GEOMETRY,
    "mesh_pos": MAX_GEOMETRY,
    "mesh_quat": MAX_GEOMETRY,
    "mesh_scale": MAX_GEOMETRY,
    "mat_rgba": MAX_GEOMETRY,
    "site_pos": MAX_GEOMETRY,
    "site_quat": MAX_GEOMETRY,
    "eq_data": MAX_GEOMETRY,
    "tendon_length0": MAX_GEOMETRY,
    "wrap_prm": MAX_GEOMETRY,
}


def _check_numbers(model: mujoco.MjModel, where: str) -> None:
    """Every compiled number the conversion writes, finite and within its bound."""
    for attribute, bound in _BOUNDED.items():
        values = np.asarray(getattr(model, attribute), dtype=float)
        if attribute == "eq_data":
            values = values[:, :5] if values.size else values  # polycoef; the rest is unused
        bad = ~np.isfinite(values) | (np.abs(values) > bound)
        if np.any(bad):
            value = values[bad][0]
            raise DescriptorError(
                f"{where}: MuJoCo's {attribute} holds {value:g}; accepted: finite numbers within "
                f"+-{bound:g} (lengths [m], angles [rad], axes, ranges, couplings: "
                f"{MAX_GEOMETRY:g}; masses, inertias, forces: {MAX_PHYSICAL:g})"
            )


def _body_name(model: mujoco.MjModel, body: int) -> str:
    """A body's name; an unnamed body is ``body<id>``."""
    return str(model.body(body).name) or f"body{body}"


def _joint_name(model: mujoco.MjModel, j: int) -> str:
    """A joint's name; an unnamed joint is ``<body>__joint<k>`` (k-th joint of its body)."""
    body = int(model.jnt_bodyid[j])
    return (
        str(model.joint(j).name) or f"{_body_name(model, body)}__joint{j - model.body_jntadr[body]}"
    )


def _body_joints(model: mujoco.MjModel, body: int) -> range:
    first = int(model.body_jntadr[body])
    return range(first, first + int(model.body_jntnum[body])) if first >= 0 else range(0)


def _mesh_file(model: mujoco.MjModel, mesh: int, base: Path) -> str | None:
    """Absolute path of a mesh's file as MuJoCo resolved it, or None for an inline mesh."""
    address = int(model.mesh_pathadr[mesh])
    if address < 0:
        return None
    raw = bytes(model.paths[address:]).split(b"\0", 1)[0].decode()
    if not raw:
        return None
    file = Path(raw)
    return str(file if file.is_absolute() else (base / file).resolve())


def _geometry(
    model: mujoco.MjModel, g: int, base: Path
) -> list[tuple[FloatArray, str, dict[str, str]]]:
    """URDF shapes of geom ``g``: (pose in the body frame, shape tag, attributes); empty for
    shapes URDF cannot show."""
    kind = int(model.geom_type[g])
    size = model.geom_size[g]
    T = _pose_quat(model.geom_pos[g], model.geom_quat[g])
    if kind == _SPHERE:
        return [(T, "sphere", {"radius": _num(size[0])})]
    if kind == _BOX:
        return [(T, "box", {"size": _nums(2.0 * size[:3])})]
    if kind == _ELLIPSOID:  # URDF has no ellipsoid: its bounding box
        return [(T, "box", {"size": _nums(2.0 * size[:3])})]
    if kind == _CYLINDER:
        return [(T, "cylinder", {"radius": _num(size[0]), "length": _num(2.0 * size[1])})]
    if kind == _CAPSULE:  # URDF has no capsule: a cylinder and two end spheres
        radius = {"radius": _num(size[0])}
        ends = [T @ _pose((0.0, 0.0, s * size[1])) for s in (-1.0, 1.0)]
        return [
            (T, "cylinder", {"radius": _num(size[0]), "length": _num(2.0 * size[1])}),
            (ends[0], "sphere", radius),
            (ends[1], "sphere", dict(radius)),
        ]
    if kind == _MESH:
        mesh = int(model.geom_dataid[g])
        file = _mesh_file(model, mesh, base)
        if file is None:
            return []
        # MuJoCo stores mesh vertices re-centred at the mesh's inertial frame: compiled vertex
        # c = Rm^T (scale * v_file - pm), and moves the geom frame by (pm, Rm) to compensate, so
        # the file's vertices sit at T_geom * inverse(pm, Rm) * (scale * v_file).
        offset = _pose_quat(model.mesh_pos[mesh], model.mesh_quat[mesh])
        attrs = {"filename": file, "scale": _nums(model.mesh_scale[mesh])}
        return [(T @ _inverse(offset), "mesh", attrs)]
    return []  # plane, height field, SDF


def _rgba(model: mujoco.MjModel, g: int) -> FloatArray:
    rgba = np.array(model.geom_rgba[g], dtype=float)
    material = int(model.geom_matid[g])
    if material >= 0 and np.allclose(rgba, _DEFAULT_RGBA):
        rgba = np.array(model.mat_rgba[material], dtype=float)
    return rgba


def _add_geoms(link: ET.Element, model: mujoco.MjModel, body: int, base: Path) -> None:
    geoms = range(
        int(model.body_geomadr[body]), int(model.body_geomadr[body] + model.body_geomnum[body])
    )
    colliding = [g for g in geoms if model.geom_contype[g] or model.geom_conaffinity[g]]
    visual_only = [g for g in geoms if g not in colliding]
    shown = visual_only or list(geoms)
    for tag, selection in (("visual", shown), ("collision", colliding)):
        for g in selection:
            for T, shape, attrs in _geometry(model, g, base):
                element = ET.SubElement(link, tag)
                _origin(element, T)
                ET.SubElement(ET.SubElement(element, "geometry"), shape, attrs)
                if tag == "visual":
                    rgba = _rgba(model, g)
                    material = ET.SubElement(
                        element, "material", {"name": "rgba_" + "_".join(f"{c:.6g}" for c in rgba)}
                    )
                    ET.SubElement(material, "color", {"rgba": " ".join(f"{c:.6g}" for c in rgba)})


def _add_inertial(link: ET.Element, model: mujoco.MjModel, body: int) -> None:
    mass = float(model.body_mass[body])
    if mass <= 0.0:
        return
    inertial = ET.SubElement(link, "inertial")
    _origin(inertial, _pose_quat(model.body_ipos[body], model.body_iquat[body]))
    ET.SubElement(inertial, "mass", {"value": _num(mass)})
    ixx, iyy, izz = (float(v) for v in model.body_inertia[body])
    ET.SubElement(
        inertial,
        "inertia",
        {"ixx": _num(ixx), "ixy": "0", "ixz": "0", "iyy": _num(iyy), "iyz": "0", "izz": _num(izz)},
    )


def _add_placeholder_inertial(link: ET.Element) -> None:
    """A negligible inertial for a ``<body>__<joint>`` link: MuJoCo refuses a moving body without
    mass when the twin loads the URDF, and the MJCF body's own mass sits on the body's link."""
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
    ET.SubElement(inertial, "mass", {"value": _num(_PLACEHOLDER_MASS)})
    moment = _num(_PLACEHOLDER_INERTIA)
    ET.SubElement(
        inertial,
        "inertia",
        {"ixx": moment, "ixy": "0", "ixz": "0", "iyy": moment, "iyz": "0", "izz": moment},
    )


def _limit(urdf: _Urdf, model: mujoco.MjModel, j: int, name: str) -> dict[str, str]:
    if model.jnt_limited[j]:
        lower, upper = (float(v) for v in model.jnt_range[j])
    elif int(model.jnt_type[j]) == _HINGE:
        lower, upper = -math.pi, math.pi
    else:
        raise urdf.fail(
            f"slide joint {name!r} has no range: a URDF prismatic joint needs limits; give it "
            'range="lower upper" (metres)'
        )
    effort = 0.0
    if model.jnt_actfrclimited[j]:
        effort = float(np.max(np.abs(model.jnt_actfrcrange[j])))
    return {"lower": _num(lower), "upper": _num(upper), "effort": _num(effort), "velocity": "0"}


def _add_body(
    urdf: _Urdf,
    model: mujoco.MjModel,
    body: int,
    parent_link: str | None,
    T_parent: FloatArray,
    base: Path,
) -> str:
    """Write body ``body``: its joints (a chain when it has several), its link, inertial and
    geoms. ``T_parent`` is the body frame relative to ``parent_link`` (MJCF ``pos``/``quat``);
    ``parent_link`` is None for the URDF root. Return the body's link name."""
    name = _body_name(model, body)
    moving: list[int] = []
    for j in _body_joints(model, body):
        kind = int(model.jnt_type[j])
        if kind == _FREE and parent_link is None:
            continue  # the root's free joint: the URDF root is the root body itself
        if kind in (_BALL, _FREE):
            raise urdf.fail(
                f"joint {_joint_name(model, j)!r} of body {name!r} is a {_JOINT_KIND[kind]} "
                "joint; only one-DOF joints (hinge, slide) convert to URDF joints"
            )
        moving.append(j)
    previous_link, previous_anchor, T = parent_link, np.zeros(3), T_parent
    for k, j in enumerate(moving):
        assert previous_link is not None  # a moving root hangs from the world link
        jname = _joint_name(model, j)
        anchor = np.array(model.jnt_pos[j], dtype=float)
        axis = np.array(model.jnt_axis[j], dtype=float)
        axis /= np.linalg.norm(axis)
        ref = float(model.qpos0[model.jnt_qposadr[j]])
        hinge = int(model.jnt_type[j]) == _HINGE
        # MuJoCo moves the body frame by T(p) R(a, q - ref) T(-p) (hinge) or T(a (q - ref))
        # (slide), joint after joint: the URDF joint frame sits at the anchor p, and its origin
        # carries the -ref part, so that URDF q = MuJoCo qpos.
        at_ref = _pose(None, _axis_rotation(axis, -ref)) if hinge else _pose(-ref * axis)
        origin = T @ _pose(anchor - previous_anchor) @ at_ref
        last = k == len(moving) - 1
        child = name if last and not anchor.any() else f"{name}__{jname}"
        urdf_type = "revolute" if hinge else "prismatic"
        element = urdf.joint(jname, urdf_type, previous_link, child, origin)
        ET.SubElement(element, "axis", {"xyz": _nums(axis)})
        ET.SubElement(element, "limit", _limit(urdf, model, j, jname))
        if child != name:
            _add_placeholder_inertial(
                urdf.link(child, f"the link of joint {jname!r} of body {name!r},")
            )
        previous_link, previous_anchor, T = child, anchor, np.eye(4)
    if previous_link is not None and previous_link != name:
        urdf.joint(f"{name}__fixed", "fixed", previous_link, name, T @ _pose(-previous_anchor))
    link = urdf.link(name, "body")
    _add_inertial(link, model, body)
    _add_geoms(link, model, body, base)
    return name


def _add_sites(urdf: _Urdf, model: mujoco.MjModel, links: dict[int, str]) -> None:
    """Every site of a converted body as a fixed child link at the site's pose."""
    count: dict[int, int] = {}
    for s in range(model.nsite):
        body = int(model.site_bodyid[s])
        if body not in links:
            continue
        count[body] = count.get(body, -1) + 1
        name = str(model.site(s).name) or f"{links[body]}__site{count[body]}"
        urdf.link(name, "site")
        T = _pose_quat(model.site_pos[s], model.site_quat[s])
        urdf.joint(f"{name}__fixed", "fixed", links[body], name, T)


def _tendon_terms(urdf: _Urdf, model: mujoco.MjModel, t: int, what: str) -> list[tuple[int, float]]:
    """(joint id, coef) of a fixed tendon, length L = sum coef * q; refuse spatial tendons."""
    tname = str(model.tendon(t).name) or f"tendon {t}"
    start, count = int(model.tendon_adr[t]), int(model.tendon_num[t])
    wraps = range(start, start + count)
    if any(int(model.wrap_type[w]) != _WRAP_JOINT for w in wraps):
        raise urdf.fail(
            f"{what} uses tendon {tname!r}, a spatial tendon; only fixed tendons couple joints"
        )
    terms = [(int(model.wrap_objid[w]), float(model.wrap_prm[w])) for w in wraps]
    return [(j, c) for j, c in terms if abs(c) > _LINEAR_TOL]


def _coupling(urdf: _Urdf, model: mujoco.MjModel, e: int, what: str) -> tuple[int, _Mimic]:
    """The (follower joint, coupling) of active joint or tendon equality ``e``."""

    def ref(j: int) -> float:
        return float(model.qpos0[model.jnt_qposadr[j]])

    kind = int(model.eq_type[e])
    coef = np.array(model.eq_data[e][:5], dtype=float)
    if np.any(np.abs(coef[2:]) > _LINEAR_TOL):
        raise urdf.fail(
            f"{what} has polycoef {_nums(coef)}: only linear couplings (c2 = c3 = c4 = 0) "
            "convert to URDF mimic joints"
        )
    obj1, obj2 = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
    if kind == int(mujoco.mjtEq.mjEQ_JOINT):
        if obj2 < 0:
            raise urdf.fail(
                f"{what} holds joint {_joint_name(model, obj1)!r} at a constant (no joint2); "
                "only couplings of two joints convert to URDF mimic joints"
            )
        # MuJoCo: q1 - ref1 = c0 + c1 (q2 - ref2)
        return obj1, _Mimic(obj2, coef[1], ref(obj1) + coef[0] - coef[1] * ref(obj2), what)
    # tendon equality; MuJoCo: L1 - L1_0 = c0 [+ c1 (L2 - L2_0)], L = sum coef_i q_i
    terms = _tendon_terms(urdf, model, obj1, what)
    constant = float(model.tendon_length0[obj1]) + coef[0]
    if obj2 < 0:
        if len(terms) != 2 or terms[0][0] == terms[1][0]:
            raise urdf.fail(
                f"{what}: its fixed tendon must couple exactly two joints (a q1 + b q2 = "
                f"constant) to become a URDF mimic joint; it has {len(terms)} joint term(s)"
            )
        (leader, c_leader), (follower, c_follower) = sorted(terms)  # the later joint follows
        return follower, _Mimic(leader, -c_leader / c_follower, constant / c_follower, what)
    other = _tendon_terms(urdf, model, obj2, what)
    if len(terms) != 1 or len(other) != 1:
        raise urdf.fail(
            f"{what} couples two tendons; only two one-joint fixed tendons convert to a URDF "
            "mimic joint"
        )
    (follower, c_follower), (leader, c_leader) = terms[0], other[0]
    # c_follower q_follower = constant + c1 (c_leader q_leader - L2_0)
    shift = constant - coef[1] * float(model.tendon_length0[obj2])
    return follower, _Mimic(leader, coef[1] * c_leader / c_follower, shift / c_follower, what)


def _equality_bodies(model: mujoco.MjModel, e: int) -> set[int] | None:
    """The bodies equality ``e`` involves (world = 0), or None when that is not worked out
    (flex constraints)."""
    kind = int(model.eq_type[e])
    obj1, obj2 = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
    if kind == int(mujoco.mjtEq.mjEQ_JOINT):
        return {int(model.jnt_bodyid[j]) for j in (obj1, obj2) if j >= 0}
    if kind == int(mujoco.mjtEq.mjEQ_TENDON):
        bodies = set()
        for t in (obj1, obj2):
            if t < 0:
                continue
            for w in range(
                int(model.tendon_adr[t]), int(model.tendon_adr[t] + model.tendon_num[t])
            ):
                wrap, obj = int(model.wrap_type[w]), int(model.wrap_objid[w])
                if wrap == _WRAP_JOINT:
                    bodies.add(int(model.jnt_bodyid[obj]))
                elif wrap == int(mujoco.mjtWrap.mjWRAP_SITE):
                    bodies.add(int(model.site_bodyid[obj]))
                elif wrap in (
                    int(mujoco.mjtWrap.mjWRAP_SPHERE),
                    int(mujoco.mjtWrap.mjWRAP_CYLINDER),
                ):
                    bodies.add(int(model.geom_bodyid[obj]))
        return bodies
    if kind in (int(mujoco.mjtEq.mjEQ_CONNECT), int(mujoco.mjtEq.mjEQ_WELD)):
        on_sites = int(model.eq_objtype[e]) == int(mujoco.mjtObj.mjOBJ_SITE)
        ids = [obj1, obj2] if obj2 >= 0 else [obj1]
        bodies = {int(model.site_bodyid[i]) if on_sites else i for i in ids}
        return bodies | ({0} if obj2 < 0 else set())
    return None


def _couplings(
    urdf: _Urdf, model: mujoco.MjModel, links: Mapping[int, str], kept: set[int]
) -> dict[int, _Mimic]:
    """Follower joint id -> its coupling to an independent leader, from the active equalities
    (those that involve no converted body, such as a scene's, are left out)."""
    found: dict[int, _Mimic] = {}
    for e in range(model.neq):
        if not model.eq_active0[e]:
            continue
        bodies = _equality_bodies(model, e)
        if bodies is not None and not bodies & set(links):
            continue
        name = str(model.equality(e).name)
        kind = int(model.eq_type[e])
        what = f"{_EQ_NAMES.get(kind, str(kind))} equality " + (repr(name) if name else f"#{e}")
        if kind not in (int(mujoco.mjtEq.mjEQ_JOINT), int(mujoco.mjtEq.mjEQ_TENDON)):
            raise urdf.fail(
                f"{what} is a constraint URDF cannot express (a closed loop); only joint and "
                'fixed-tendon couplings convert (set active="false" if the hand works without it)'
            )
        follower, mimic = _coupling(urdf, model, e, what)
        for j in (follower, mimic.leader):
            if j not in kept:
                raise urdf.fail(
                    f"{what} couples joint {_joint_name(model, j)!r}, which is not a converted "
                    "hinge or slide joint"
                )
        if follower == mimic.leader:
            raise urdf.fail(f"{what} couples joint {_joint_name(model, follower)!r} with itself")
        if follower in found:
            raise urdf.fail(
                f"joint {_joint_name(model, follower)!r} follows two leaders ("
                f"{found[follower].source} and {what}); a URDF mimic joint has one"
            )
        found[follower] = mimic
    resolved: dict[int, _Mimic] = {}
    for follower, mimic in found.items():  # a follower of a follower follows the first leader
        multiplier, offset, leader, seen = mimic.multiplier, mimic.offset, mimic.leader, [follower]
        while leader in found:
            if leader in seen:
                cycle = " -> ".join(_joint_name(model, j) for j in [*seen, leader])
                raise urdf.fail(f"the joint couplings form a cycle: {cycle}")
            seen.append(leader)
            up = found[leader]
            multiplier, offset = multiplier * up.multiplier, multiplier * up.offset + offset
            leader = up.leader
        resolved[follower] = _Mimic(leader, multiplier, offset, mimic.source)
    return resolved


def mjcf_to_urdf(path: Path, label: str) -> str:
    """The URDF text of the MJCF model in ``path`` (the module docstring gives the rules).

    ``label`` starts every error message (e.g. ``"hand 'shadow'"``). The result is one
    ``<robot>`` in metres and radians, its root link the first body of ``worldbody``, its mesh
    files absolute paths (it loads with no package folders). Raises
    :class:`~retarget.errors.DescriptorError` if the file is missing, is not MJCF, does not
    compile, or holds something URDF cannot express.
    """
    path = Path(path).expanduser().resolve()
    spec, model = _compile(path, label)
    robot = ET.Element("robot", {"name": str(spec.modelname) or path.stem})
    robot.append(ET.Comment(f" converted by retarget.model.mjcf from the MJCF model {path} "))
    urdf = _Urdf(label, path, robot)
    if model.nbody < 2:
        raise urdf.fail("its worldbody has no body to convert")
    base = path.parent
    root_moves = any(int(model.jnt_type[j]) != _FREE for j in _body_joints(model, 1))
    root_parent: str | None = None
    if root_moves:  # hinge or slide joints on the root body: hang it from the world frame
        root_parent = str(model.body(0).name) or "world"
        urdf.link(root_parent, "the world body")
    links: dict[int, str] = {}
    for body in range(1, model.nbody):
        parent = int(model.body_parentid[body])
        if body == 1:
            T = _pose_quat(model.body_pos[1], model.body_quat[1]) if root_moves else np.eye(4)
            links[body] = _add_body(urdf, model, body, root_parent, T, base)
        elif parent in links:  # bodies not below the root body are dropped
            T = _pose_quat(model.body_pos[body], model.body_quat[body])
            links[body] = _add_body(urdf, model, body, links[parent], T, base)
    _add_sites(urdf, model, links)
    kept = {
        j
        for j in range(model.njnt)
        if int(model.jnt_bodyid[j]) in links and int(model.jnt_type[j]) in (_HINGE, _SLIDE)
    }
    for follower, mimic in _couplings(urdf, model, links, kept).items():
        attrs = {
            "joint": _joint_name(model, mimic.leader),
            "multiplier": _num(mimic.multiplier),
            "offset": _num(mimic.offset),
        }
        ET.SubElement(urdf.joints[_joint_name(model, follower)], "mimic", attrs)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
