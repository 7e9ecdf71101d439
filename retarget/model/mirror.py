"""A left hand from a right one (and back): the model reflected through the x-z plane of its
root link.

The reflection is ``S = diag(1, -1, 1)`` in the root link's frame. Every transform of the tree
``T = (R, p)`` (joint origins, visual / collision / inertial origins) becomes
``S T S = (S R S, S p)``, so every frame of the mirrored model at joint values ``q`` sits at
``S T_root_frame(q) S``: its origin is the reflected point, its x and z axes the reflected x
and z axes and its y axis the negated reflected y axis (a right-handed frame again). With the
URDF roll-pitch-yaw convention ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (:func:`retarget.transforms.
rpy_matrix`), ``S Rx(a) S = Rx(-a)``, ``S Ry(a) S = Ry(a)`` and ``S Rz(a) S = Rz(-a)``, so the
mirror of ``xyz = (x, y, z)``, ``rpy = (roll, pitch, yaw)`` is exactly ``(x, -y, z)``,
``(-roll, pitch, -yaw)``: no angle is recomputed, every number is negated as text, and the
mirror of the mirror is the original text (a joint axis or mesh scale that was left out comes
back written out).

Joints keep their names, limits and mimic laws: a revolute (continuous, planar) axis ``a``
becomes ``-S a`` and a prismatic axis ``S a``, so that ``+q`` on the mirror moves exactly as
the reflection of ``+q`` on the original (``S R(a, q) S = R(-S a, q)``). Inertia tensors
become ``S I S`` (``ixy`` and ``iyz`` change sign) in their mirrored inertial frames. Boxes,
cylinders, spheres and capsules are symmetric under ``S`` in their own frames and only get
their origins mirrored; meshes get their scale multiplied by ``(1, -1, 1)`` (URDF
``<mesh scale="sx -sy sz">``).

Consumers of a negative mesh scale (checked by ``tests/model/test_mirror.py``): Pinocchio /
coal scale the vertices at load time (the triangles' winding is then inside out: coal's
``computeVolume`` turns negative, which no consumer here uses); MuJoCo's URDF importer passes
the scale to the mesh asset and the compiler accepts it (checked with MuJoCo 4.0.1: the mesh
volume and mass stay positive); meshcat draws it, since the viewer puts the scale into the
part's transform (``placement @ diag(scale)``) and three.js decomposes a mirroring matrix and
renders it with the triangle winding flipped.

Only the URDF tree is reflected: ``<gazebo>``, ``<transmission>`` and other extension
elements are copied unchanged. Nothing here touches the file system.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
from numpy.typing import ArrayLike

from retarget.errors import DescriptorError
from retarget.transforms import FloatArray

#: the reflection through the x-z plane of the root link
S = np.diag([1.0, -1.0, 1.0])
S.flags.writeable = False

_REVOLUTE_LIKE = ("revolute", "continuous", "planar")
_PRISMATIC = ("prismatic",)
#: URDF's default joint axis
_DEFAULT_AXIS = ("1", "0", "0")


def mirror_transform(T: ArrayLike) -> FloatArray:
    """``S T S`` for rigid transforms (..., 4, 4) [m]: the transform between the mirrored
    frames of ``T``'s two frames (both expressed in or below the mirrored root link)."""
    arr = np.array(T, dtype=float)
    arr[..., 1, :] *= -1.0
    arr[..., :, 1] *= -1.0
    return arr


def mirror_xyz_rpy(
    xyz: ArrayLike, rpy: ArrayLike
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """The mirror of a frame given by an offset ``xyz`` [m] and URDF roll-pitch-yaw ``rpy``
    [rad] from its parent link: ``(x, -y, z)``, ``(-roll, pitch, -yaw)``.

    This is the offset of the mirrored frame from the mirrored parent (``S T S`` of
    ``T = (rpy_matrix(rpy), xyz)``, exact: ``rpy_matrix`` composes ``Rz Ry Rx``), for the frames
    a descriptor adds (palm, fingertips, mount) to a hand made by :func:`mirror_urdf`.
    """
    position = np.asarray(xyz, dtype=float)
    angles = np.asarray(rpy, dtype=float)
    if position.shape != (3,) or angles.shape != (3,):
        raise DescriptorError(
            "mirror_xyz_rpy: xyz and rpy must have 3 values each, got shapes "
            f"{position.shape} and {angles.shape}"
        )
    x, y, z = (float(v) for v in position)
    roll, pitch, yaw = (float(v) for v in angles)
    # "+ 0.0" turns -0.0 into 0.0 (a mirrored zero prints as 0.0, not -0.0).
    return (x, -y + 0.0, z), (-roll + 0.0, pitch, -yaw + 0.0)


def _negate(token: str, where: str) -> str:
    """``-token`` as text, exact (the decimal digits are kept; zero stays unsigned)."""
    try:
        value = float(token)
    except ValueError:
        raise DescriptorError(f"{where}: {token!r} is not a number") from None
    if value == 0.0:
        return token
    if token.startswith("-"):
        return token[1:]
    if token.startswith("+"):
        return "-" + token[1:]
    return "-" + token


def _triple(element: ET.Element, attribute: str, default: tuple[str, ...], where: str) -> list[str]:
    text = element.get(attribute)
    tokens = list(default) if text is None else text.split()
    if len(tokens) != 3:
        raise DescriptorError(f"{where}: {attribute}={text!r} must have 3 numbers")
    return tokens


def _set_triple(element: ET.Element, attribute: str, tokens: list[str]) -> None:
    element.set(attribute, " ".join(tokens))


def _mirror_origin(parent: ET.Element, where: str) -> None:
    """``S T S`` of a ``<origin xyz rpy>`` (an absent origin or attribute is the identity)."""
    origin = parent.find("origin")
    if origin is None:
        return
    if origin.get("xyz") is not None:
        xyz = _triple(origin, "xyz", ("0", "0", "0"), f"{where} <origin>")
        xyz[1] = _negate(xyz[1], f"{where} <origin xyz>")
        _set_triple(origin, "xyz", xyz)
    if origin.get("rpy") is not None:
        rpy = _triple(origin, "rpy", ("0", "0", "0"), f"{where} <origin>")
        rpy[0] = _negate(rpy[0], f"{where} <origin rpy>")
        rpy[2] = _negate(rpy[2], f"{where} <origin rpy>")
        _set_triple(origin, "rpy", rpy)


def _mirror_joint(joint: ET.Element) -> None:
    name = joint.get("name", "")
    where = f"joint {name!r}"
    _mirror_origin(joint, where)
    kind = joint.get("type", "")
    if kind not in (*_REVOLUTE_LIKE, *_PRISMATIC):
        return  # fixed and floating joints have no axis
    axis = joint.find("axis")
    if axis is None:
        axis = ET.SubElement(joint, "axis", {"xyz": " ".join(_DEFAULT_AXIS)})
    xyz = _triple(axis, "xyz", _DEFAULT_AXIS, f"{where} <axis>")
    if kind in _PRISMATIC:  # a displacement: S a
        xyz[1] = _negate(xyz[1], f"{where} <axis xyz>")
    else:  # a rotation axis (a pseudovector): -S a
        xyz[0] = _negate(xyz[0], f"{where} <axis xyz>")
        xyz[2] = _negate(xyz[2], f"{where} <axis xyz>")
    _set_triple(axis, "xyz", xyz)


def _mirror_link(link: ET.Element) -> None:
    name = link.get("name", "")
    for tag in ("visual", "collision"):
        for element in link.findall(tag):
            where = f"link {name!r} <{tag}>"
            _mirror_origin(element, where)
            mesh = element.find("geometry/mesh")
            if mesh is None:
                continue  # box, cylinder, sphere, capsule: symmetric about their own x-z plane
            text = mesh.get("scale")
            tokens = ["1", "1", "1"] if text is None else text.split()
            if len(tokens) == 1:  # a uniform scale written as one number
                tokens = tokens * 3
            if len(tokens) != 3:
                raise DescriptorError(f"{where} <mesh>: scale={text!r} must have 3 numbers")
            tokens[1] = _negate(tokens[1], f"{where} <mesh scale>")
            _set_triple(mesh, "scale", tokens)
    inertial = link.find("inertial")
    if inertial is not None:
        where = f"link {name!r} <inertial>"
        _mirror_origin(inertial, where)
        inertia = inertial.find("inertia")
        if inertia is not None:
            for attribute in ("ixy", "iyz"):
                value = inertia.get(attribute)
                if value is not None:
                    inertia.set(attribute, _negate(value, f"{where} <inertia {attribute}>"))


def mirror_urdf(xml: str) -> str:
    """The URDF text of the model reflected through the x-z plane of its root link.

    Link, joint and material names, limits and mimic laws are unchanged; lengths stay in
    metres and angles in radians. At any joint values ``q`` every link frame of the result
    sits at ``S T S``, where ``T`` [m] is that frame's placement in the root link of the input
    and ``S = diag(1, -1, 1)``. Comments inside ``<robot>`` are kept; the XML declaration and what precedes ``<robot>``
    are not written.
    ``mirror_urdf(mirror_urdf(xml))`` describes the same model as ``xml``.
    """
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    try:
        robot = ET.fromstring(xml, parser=parser)
    except ET.ParseError as exc:
        raise DescriptorError(f"mirror_urdf: the URDF text is not valid XML: {exc}") from exc
    if robot.tag != "robot":
        raise DescriptorError(f"mirror_urdf: the URDF text has root <{robot.tag}>, not <robot>")
    for link in robot.findall("link"):
        _mirror_link(link)
    for joint in robot.findall("joint"):
        _mirror_joint(joint)
    return ET.tostring(robot, encoding="unicode")
