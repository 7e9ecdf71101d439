"""Obstacles for arm following, and the arm + hand model the collision avoidance queries.

An :class:`Obstacle` is a plane (a half-space: the side its normal points to is free) or a
box, in the arm's base frame (the URDF root, ``world`` for the UR5) [m]. From the command
line (:func:`parse_obstacle`)::

    plane:z=0          the table top: z >= 0 is free (also x, y; the normal is +axis)
    plane:-x=0.8       a wall: x <= 0.8 is free (the normal is -axis)
    box:CX,CY,CZ,SX,SY,SZ    an axis-aligned box: centre and full edge lengths [m]

or from a TOML scene file (:func:`load_scene`; read bounded, :mod:`retarget.io.limits`)::

    [[plane]]
    name = "table"               # optional
    normal = [0.0, 0.0, 1.0]     # toward the free side (need not be unit length)
    point = [0.0, 0.0, 0.0]      # a point on the plane [m] (default: the origin)

    [[box]]
    name = "bin"
    center = [0.5, -0.3, 0.1]    # [m]
    size = [0.2, 0.3, 0.2]       # full edge lengths [m], > 0
    rpy = [0.0, 0.0, 0.3]        # optional orientation [rad], URDF convention

:func:`arm_contacts` compiles the arm + hand model with the obstacles as world geoms into a
:class:`~retarget.model.contact.ContactQuery` for the follower's collision limit: pairs of an
obstacle and a link of the arm or the hand, and (``self_collision``) pairs of two arm links
or of an arm link and a hand link. Skipped: two links joined by a joint (MuJoCo's rule, and
the base and the first link), two hand links (the hand's joints are the glove mapping's,
held in the arm IK; its self-collision is the mapping's business), the arm's base and an
obstacle (both fixed), and robot pairs already touching at the home pose (arm at its
origin, hand at its origin).
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from retarget.errors import ArmError, quote
from retarget.io.limits import (
    MAX_TEXT_BYTES,
    NUMBER_RANGE,
    label_of,
    number_in_range,
    parse_toml_text,
    read_limited,
)
from retarget.model.contact import ContactQuery, contact_model, same_layout
from retarget.model.twin import mujoco_xml
from retarget.transforms import rpy_matrix

if TYPE_CHECKING:
    from retarget.arm.follower import ArmHandModel

FloatArray = NDArray[np.float64]

#: robot link pairs closer than this [m] at the home pose are skipped (touching there)
TOUCH_AT_HOME_M = 1e-4
#: obstacles per scene at most
MAX_OBSTACLES = 256
OBSTACLE_PREFIX = "obstacle:"
_FORMS = "plane:AXIS=VALUE, plane:-AXIS=VALUE (AXIS x, y or z) or box:CX,CY,CZ,SX,SY,SZ [m]"


@dataclass(frozen=True)
class Obstacle:
    """A plane or a box in the arm's base frame [m].

    ``kind``: ``"plane"`` or ``"box"``; ``position``: a point on the plane or the box's
    centre; ``normal``: the plane's unit normal toward the free side (boxes: unused);
    ``size``: the box's full edge lengths (planes: zeros); ``rpy``: the box's orientation
    [rad]; ``name``: for messages and the geom's name.
    """

    kind: str
    position: tuple[float, float, float]
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = ""

    def describe(self) -> str:
        """One short phrase: ``plane z >= 0`` style or ``box 0.2 x 0.3 x 0.2 m at (...)``."""
        label = f"{self.name}: " if self.name else ""
        if self.kind == "plane":
            n, p = self.normal, self.position
            for axis in range(3):
                if abs(abs(n[axis]) - 1.0) < 1e-12:
                    side = ">=" if n[axis] > 0 else "<="
                    return f"{label}plane {'xyz'[axis]} {side} {p[axis]:g} m"
            return (
                f"{label}plane through ({p[0]:g}, {p[1]:g}, {p[2]:g}) m, free side along "
                f"({n[0]:.3g}, {n[1]:.3g}, {n[2]:.3g})"
            )
        s, c = self.size, self.position
        return f"{label}box {s[0]:g} x {s[1]:g} x {s[2]:g} m at ({c[0]:g}, {c[1]:g}, {c[2]:g}) m"

    def add_to(self, spec: mujoco.MjSpec, index: int) -> None:
        """Add this obstacle to ``spec``'s world body as geom ``obstacle:<index>[:name]``."""
        geom = spec.worldbody.add_geom()
        geom.name = f"{OBSTACLE_PREFIX}{index}" + (f":{self.name}" if self.name else "")
        geom.pos = list(self.position)
        quat = np.zeros(4)
        if self.kind == "plane":
            geom.type = mujoco.mjtGeom.mjGEOM_PLANE
            geom.size = [0.0, 0.0, 1.0]
            mujoco.mju_quatZ2Vec(quat, np.asarray(self.normal, dtype=float))
        else:
            geom.type = mujoco.mjtGeom.mjGEOM_BOX
            geom.size = [0.5 * v for v in self.size]
            mujoco.mju_mat2Quat(quat, rpy_matrix(np.asarray(self.rpy)).reshape(9))
        geom.quat = quat.tolist()


def plane(axis: str, value: float, below: bool = False, name: str = "") -> Obstacle:
    """The plane ``axis = value`` (axis ``x``, ``y`` or ``z``), free above it (``below``:
    free below it)."""
    index = "xyz".index(axis)
    point = [0.0, 0.0, 0.0]
    point[index] = float(value)
    normal = [0.0, 0.0, 0.0]
    normal[index] = -1.0 if below else 1.0
    return Obstacle(
        "plane", (point[0], point[1], point[2]), (normal[0], normal[1], normal[2]), name=name
    )


def parse_obstacle(text: str) -> Obstacle:
    """An obstacle from its command-line form (module docstring); :class:`ArmError` names the
    forms accepted."""
    spec = str(text).strip()
    plane_form = re.fullmatch(r"plane:(-?)([xyz])\s*=\s*(\S+)", spec)
    if plane_form:
        value = _float(plane_form.group(3))
        if value is not None:
            return plane(plane_form.group(2), value, below=plane_form.group(1) == "-")
    elif spec.startswith("box:"):
        parts = [_float(p) for p in spec[4:].split(",")]
        if len(parts) == 6 and all(p is not None for p in parts):
            numbers = [float(p) for p in parts if p is not None]
            if all(v > 0 for v in numbers[3:]):
                return Obstacle(
                    "box",
                    (numbers[0], numbers[1], numbers[2]),
                    size=(numbers[3], numbers[4], numbers[5]),
                )
            raise ArmError(f"--obstacle {quote(spec)}: a box's edge lengths must be > 0 [m]")
    raise ArmError(f"--obstacle {quote(spec)}: expected {_FORMS}")


def _float(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) and abs(value) <= 1e12 else None


def _triple(label: str, where: str, value: Any) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise ArmError(f"{label}: {where}: expected a list of 3 numbers, got {quote(value)}")
    numbers = [number_in_range(v) for v in value]
    if any(n is None for n in numbers):
        raise ArmError(
            f"{label}: {where}: expected 3 numbers, each {NUMBER_RANGE}, got {quote(value)}"
        )
    x, y, z = (float(n) for n in numbers if n is not None)
    return (x, y, z)


def _entries(label: str, data: dict[str, Any], key: str) -> list[dict[str, Any]]:
    value = data.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise ArmError(
            f"{label}: {key!r} must be an array of tables ([[{key}]]), got {quote(value)}"
        )
    return value


def _check_keys(label: str, where: str, table: dict[str, Any], allowed: tuple[str, ...]) -> None:
    for key in table:
        if key not in allowed:
            raise ArmError(
                f"{label}: {where}: unknown field {quote(key, 40)}; fields: {', '.join(allowed)}"
            )


def load_scene(path: str | Path) -> tuple[Obstacle, ...]:
    """The obstacles of a TOML scene file (module docstring); :class:`ArmError` names the
    file, the entry and the field of what is wrong."""
    label = f"scene {label_of(path)}"
    raw = read_limited(
        path,
        ArmError,
        label,
        limit=MAX_TEXT_BYTES,
        kind="scene (TOML)",
        missing=f"scene file not found: {label_of(path)}",
    )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ArmError(f"{label}: cannot be read as TOML text: {exc.reason}") from None
    data = parse_toml_text(text, ArmError, label)
    _check_keys(label, "top level", data, ("plane", "box"))
    obstacles: list[Obstacle] = []
    for i, entry in enumerate(_entries(label, data, "plane")):
        where = f"plane {i + 1}"
        _check_keys(label, where, entry, ("name", "normal", "point"))
        normal = np.asarray(_triple(label, f"{where}.normal", entry.get("normal")))
        length = float(np.linalg.norm(normal))
        if not length > 1e-9:
            raise ArmError(f"{label}: {where}.normal: must not be zero")
        unit = normal / length
        obstacles.append(
            Obstacle(
                "plane",
                _triple(label, f"{where}.point", entry.get("point", [0.0, 0.0, 0.0])),
                normal=(float(unit[0]), float(unit[1]), float(unit[2])),
                name=_name(label, where, entry),
            )
        )
    for i, entry in enumerate(_entries(label, data, "box")):
        where = f"box {i + 1}"
        _check_keys(label, where, entry, ("name", "center", "size", "rpy"))
        if "center" not in entry or "size" not in entry:
            raise ArmError(
                f"{label}: {where}: needs center = [x, y, z] and size = [sx, sy, sz] [m]"
            )
        size = _triple(label, f"{where}.size", entry["size"])
        if not all(v > 0 for v in size):
            raise ArmError(f"{label}: {where}.size: edge lengths must be > 0 [m], got {list(size)}")
        obstacles.append(
            Obstacle(
                "box",
                _triple(label, f"{where}.center", entry["center"]),
                size=size,
                rpy=_triple(label, f"{where}.rpy", entry.get("rpy", [0.0, 0.0, 0.0])),
                name=_name(label, where, entry),
            )
        )
    if len(obstacles) > MAX_OBSTACLES:
        raise ArmError(f"{label}: {len(obstacles)} obstacles; at most {MAX_OBSTACLES}")
    return tuple(obstacles)


def _name(label: str, where: str, entry: dict[str, Any]) -> str:
    name = entry.get("name", "")
    if not isinstance(name, str) or len(name) > 64 or not re.fullmatch(r"[\w.\- ]*", name):
        raise ArmError(f"{label}: {where}.name: a short name (letters, digits, _ . - and spaces)")
    return name


def obstacles_from(
    specs: Sequence[str] = (), scene: str | Path | None = None
) -> tuple[Obstacle, ...]:
    """The obstacles of command-line forms ``specs`` (:func:`parse_obstacle`) and of a
    ``scene`` file (:func:`load_scene`), in that order."""
    found = [parse_obstacle(spec) for spec in specs]
    if scene is not None:
        found += load_scene(scene)
    if len(found) > MAX_OBSTACLES:
        raise ArmError(f"{len(found)} obstacles; at most {MAX_OBSTACLES}")
    return tuple(found)


# --------------------------------------------------------------------------- contact model
_MODELS: dict[str, tuple[mujoco.MjModel, tuple[tuple[str, str], ...]]] = {}


def _robot_bodies(model: mujoco.MjModel, names: set[str]) -> list[int]:
    return [b for b in range(1, model.nbody) if model.body(b).name in names]


def arm_contacts(
    arm_hand: ArmHandModel,
    obstacles: Sequence[Obstacle],
    margin: float,
    self_collision: bool,
    home_qpos: NDArray[np.float64],
) -> ContactQuery:
    """The contact query of the follower's collision limit (module docstring): the arm + hand
    model with ``obstacles``, every geom with collision ``margin`` [m] (the detection
    distance), ``home_qpos`` the home pose (touching robot pairs there are skipped).
    Compiled once per process for the same model, obstacles, margin and choice."""
    text = mujoco_xml(arm_hand.xml, arm_hand.package_dirs)
    key = hashlib.sha1(
        repr((text, tuple(obstacles), margin, self_collision, home_qpos.tolist())).encode()
    ).hexdigest()
    if key not in _MODELS:
        _MODELS[key] = _compile(arm_hand, text, obstacles, margin, self_collision, home_qpos)
    model, _ = _MODELS[key]
    return ContactQuery(model, margin)


def _compile(
    arm_hand: ArmHandModel,
    text: str,
    obstacles: Sequence[Obstacle],
    margin: float,
    self_collision: bool,
    home_qpos: NDArray[np.float64],
) -> tuple[mujoco.MjModel, tuple[tuple[str, str], ...]]:
    base = arm_hand.mj_model
    hand_names = set(arm_hand.names.values())
    arm_names = {base.body(b).name for b in range(1, base.nbody)} - hand_names
    with_geoms = set(np.asarray(base.geom_bodyid, dtype=int).tolist())
    hand = [b for b in _robot_bodies(base, hand_names) if b in with_geoms]
    arm = [b for b in _robot_bodies(base, arm_names) if b in with_geoms]
    welds = np.asarray(base.body_weldid, dtype=int)
    parents = np.asarray(base.body_parentid, dtype=int)

    def joined(a: int, b: int) -> bool:
        wa, wb = int(welds[a]), int(welds[b])
        return wa == wb or int(welds[parents[wa]]) == wb or int(welds[parents[wb]]) == wa

    robot = sorted(hand + arm)
    pairs: set[tuple[int, int]] = set()
    for i, a in enumerate(robot):
        for b in robot[i + 1 :]:
            if not self_collision or (a in hand and b in hand) or joined(a, b):
                pairs.add((a, b))

    def edit(spec: mujoco.MjSpec) -> None:
        for index, obstacle in enumerate(obstacles):
            obstacle.add_to(spec, index)

    def names(body_pairs: set[tuple[int, int]]) -> tuple[tuple[str, str], ...]:
        return tuple(sorted((base.body(a).name, base.body(b).name) for a, b in body_pairs))

    if self_collision:  # robot pairs touching at the home pose
        probe = contact_model(text, names(pairs), TOUCH_AT_HOME_M, edit)
        if probe is None or not same_layout(probe, base, len(obstacles)):
            raise ArmError(f"{arm_hand.label}: MuJoCo cannot build the model with the obstacles")
        data = mujoco.MjData(probe)
        data.qpos[:] = home_qpos
        mujoco.mj_kinematics(probe, data)
        mujoco.mj_collision(probe, data)
        bodies = np.asarray(probe.geom_bodyid, dtype=int)
        for g1, g2 in data.contact.geom[: data.ncon].tolist():
            a, b = sorted((int(bodies[g1]), int(bodies[g2])))
            if a > 0 and b > 0 and a < base.nbody and b < base.nbody:
                pairs.add((a, b))
    excludes = names(pairs)
    model = contact_model(text, excludes, margin, edit)
    if model is None or not same_layout(model, base, len(obstacles)):
        raise ArmError(f"{arm_hand.label}: MuJoCo cannot build the model with the obstacles")
    return model, excludes
