"""The MuJoCo twin of a URDF, for mink: the same links and frames Pinocchio sees.

:func:`mujoco_model` compiles a processed URDF text (cached per process and text; an
``MjModel`` is never written after compilation, so it is shared); :class:`MujocoTwin` joins a
hand with its compiled model and the index maps between the hand's actuated ``q`` and MuJoCo's
``qpos``. Consumers make their own ``MjData`` (:meth:`MujocoTwin.make_data`).

MuJoCo's own URDF importer compiles the text given that: ``package://`` URIs are
replaced by real paths (:func:`~retarget.model.resources.resolve_package_uri` against the
source's ``package_dirs``, so no ``ROS_PACKAGE_PATH`` is needed); ``.dae`` meshes (which
MuJoCo cannot decode) are dropped, visuals discarded; fixed links are kept as bodies
(``fusestatic="false"``), so every descriptor frame is a body; and inertias are balanced
(``balanceinertia="true"``; the Allegro URDF needs it). Mimic joints become MuJoCo equality
constraints. Visual and collision elements get names unique in the model (a URDF may repeat
one, as the SAKE gripper does, or leave them out), so MuJoCo has no duplicate geom names to
warn about; what MuJoCo still prints while it compiles is captured
(:class:`~retarget.model.resources.NativeOutput`): folded into the error line when the compile
fails, else shown as one ``note:`` line. Twins are built once per process and text.
"""

from __future__ import annotations

import hashlib
import weakref
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.errors import DescriptorError, InputError, choice_list, close_matches
from retarget.model.resources import NativeOutput, resolve_package_uri

# ``resolve_package_uri`` lives in :mod:`retarget.model.resources` (next to ``package_dirs``,
# which computes the folders it searches); it stays importable from here.
__all__ = [
    "MujocoTwin",
    "compile_quietly",
    "mujoco_model",
    "mujoco_twin",
    "mujoco_xml",
    "resolve_package_uri",
]

if TYPE_CHECKING:
    from retarget.model.hand import Hand

_COMPILER = {
    "fusestatic": "false",
    "discardvisual": "true",
    "balanceinertia": "true",
    "strippath": "false",
    # links a URDF gives no inertia (frames, massless linkage parts) get a floor instead of
    # failing the compile; kinematics do not depend on it
    "boundmass": "1e-6",
    "boundinertia": "1e-10",
}
_CACHE: dict[str, mujoco.MjModel] = {}


def mujoco_xml(urdf_xml: str, package_dirs: Sequence[Path], mimic: bool = True) -> str:
    """URDF text prepared for MuJoCo: mesh paths resolved, DAE meshes dropped, compiler set;
    with ``mimic=False`` the ``<mimic>`` tags are removed (no equality constraints)."""
    robot = ET.fromstring(urdf_xml)
    if not mimic:
        for joint in robot.findall("joint"):
            for element in joint.findall("mimic"):
                joint.remove(element)
    for link in robot.findall("link"):
        for tag in ("visual", "collision"):
            for element in list(link.findall(tag)):
                mesh = element.find("geometry/mesh")
                if mesh is None:
                    continue
                path = resolve_package_uri(mesh.get("filename", ""), package_dirs)
                if path is None or not path.lower().endswith((".stl", ".obj", ".msh")):
                    link.remove(element)
                else:
                    mesh.set("filename", path)
    _unique_geom_names(robot)
    for old in robot.findall("mujoco"):
        robot.remove(old)
    extension = ET.SubElement(robot, "mujoco")
    ET.SubElement(extension, "compiler", _COMPILER)
    return ET.tostring(robot, encoding="unicode")


def _unique_geom_names(robot: ET.Element) -> None:
    """Name every visual and collision element uniquely: a repeated or missing name becomes
    ``<link>__<tag><k>`` (k counts that link's elements of the tag, from 0), made unique."""
    elements = [
        (link.get("name", ""), tag, k, element)
        for link in robot.findall("link")
        for tag in ("visual", "collision")
        for k, element in enumerate(link.findall(tag))
    ]
    taken = {e.get("name") for *_, e in elements if e.get("name")}
    seen: set[str] = set()
    for link, tag, k, element in elements:
        name = element.get("name")
        if name and name not in seen:
            seen.add(name)
            continue
        new, extra = f"{link}__{tag}{k}", 0
        while new in taken or new in seen:
            extra += 1
            new = f"{link}__{tag}{k}_{extra}"
        element.set("name", new)
        seen.add(new)


def compile_quietly(text: str, label: str) -> mujoco.MjModel:
    """``mujoco.MjModel.from_xml_string(text)`` with MuJoCo's console output captured: a failed
    compile is one :class:`~retarget.errors.DescriptorError` naming ``label`` (with what MuJoCo
    printed, shortened); the warnings of a good one become one ``note:`` line."""
    capture = NativeOutput(note=f"{label}: MuJoCo")
    try:
        with capture:
            return mujoco.MjModel.from_xml_string(text)
    except ValueError as exc:
        reason = " ".join(str(exc).split())  # MuJoCo's message spans lines
        detail = capture.summary()
        if detail and detail not in reason:
            reason = f"{reason}; {detail}"
        raise DescriptorError(f"{label}: MuJoCo cannot compile the URDF: {reason}") from None


def mujoco_model(
    urdf_xml: str, package_dirs: Sequence[Path], label: str = "model", mimic: bool = True
) -> mujoco.MjModel:
    """Compile (once per process) the MuJoCo twin of a processed URDF text.

    ``label`` names the hand or robot in the error raised when MuJoCo refuses the model;
    ``mimic=False`` compiles it without the mimic equality constraints.
    """
    text = mujoco_xml(urdf_xml, package_dirs, mimic)
    key = hashlib.sha1(text.encode()).hexdigest()
    if key not in _CACHE:
        _CACHE[key] = compile_quietly(text, label)
    return _CACHE[key]


FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int_]


class MujocoTwin:
    """The MuJoCo model of a hand and the maps between the hand's ``q`` and MuJoCo's ``qpos``.

    ``actuated_qpos``: qpos address of each actuated joint (hand order); ``mimic_qpos``,
    ``mimic_leader``, ``mimic_gain``, ``mimic_offset``: each mimic follower's address, the
    position of its leader in ``q``, and its affine law. ``body(frame)`` is the MuJoCo body of
    a URDF link or descriptor frame. Build with :func:`mujoco_twin` (cached).
    """

    def __init__(self, hand: Hand) -> None:
        self.hand = hand
        self.model: mujoco.MjModel = mujoco_model(
            hand.source.xml, hand.source.package_dirs, f"hand {hand.name!r}"
        )
        m = self.model

        def qpos_address(joint: str) -> int:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)
            if jid < 0:  # pragma: no cover - the twin is compiled from the same URDF
                raise InputError(f"hand {hand.name!r}: MuJoCo twin has no joint {joint!r}")
            return int(m.jnt_qposadr[jid])

        self.actuated_qpos: IntArray = np.array(
            [qpos_address(j) for j in hand.joint_names], dtype=int
        )
        mimic = hand.source.mimic
        self.mimic_qpos: IntArray = np.array([qpos_address(mj.name) for mj in mimic], dtype=int)
        self.mimic_leader: IntArray = np.array(
            [hand.joint_names.index(mj.leader) for mj in mimic], dtype=int
        )
        self.mimic_gain: FloatArray = np.array([mj.multiplier for mj in mimic], dtype=float)
        self.mimic_offset: FloatArray = np.array([mj.offset for mj in mimic], dtype=float)
        self.actuated_dof: IntArray = np.array(
            [
                int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)])
                for j in hand.joint_names
            ],
            dtype=int,
        )

    @cached_property
    def ik_model(self) -> mujoco.MjModel:
        """The twin without equality constraints (mimic joints are independent joints here),
        for IK that keeps the coupling exact itself; the same bodies, joints and addresses
        (the same model when the hand has no mimic joints)."""
        if not self.hand.source.mimic:
            return self.model
        return mujoco_model(
            self.hand.source.xml, self.hand.source.package_dirs, f"hand {self.hand.name!r}", False
        )

    def make_data(self) -> mujoco.MjData:
        """A fresh ``MjData`` of the twin, for one consumer."""
        return mujoco.MjData(self.model)

    def body(self, frame: str) -> int:
        """MuJoCo body id of a URDF link / descriptor frame."""
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, frame)
        if bid < 0:
            names = [self.model.body(i).name for i in range(self.model.nbody)]
            raise InputError(
                f"hand {self.hand.name!r}: the MuJoCo twin has no body {frame!r}"
                f"{close_matches(frame, names)}; bodies: {choice_list(names)}"
            )
        return int(bid)

    def qpos(self, q: ArrayLike, out: FloatArray | None = None) -> FloatArray:
        """MuJoCo ``qpos`` (nq,) for actuated joint values ``q`` (n,), mimic joints filled in."""
        arr = np.asarray(q, dtype=float)
        qpos = out if out is not None else np.zeros(self.model.nq)
        qpos[self.actuated_qpos] = arr
        if self.mimic_qpos.size:
            qpos[self.mimic_qpos] = arr[self.mimic_leader] * self.mimic_gain + self.mimic_offset
        return qpos

    def q(self, qpos: ArrayLike) -> FloatArray:
        """The hand's actuated joint values (n,) from a MuJoCo ``qpos``."""
        return np.asarray(qpos, dtype=float)[self.actuated_qpos].copy()

    def ancestor_dofs(self, frame: str) -> list[int]:
        """DOF addresses of the joints that move ``frame`` relative to the model's root
        (e.g. the human wrist joints for the palm): they cannot change palm-relative positions."""
        m = self.model
        chain = set()
        body = self.body(frame)
        while body > 0:
            chain.add(body)
            body = int(m.body_parentid[body])
        return [int(m.jnt_dofadr[j]) for j in range(m.njnt) if int(m.jnt_bodyid[j]) in chain]

    def body_placements(self, q: ArrayLike, frames: Sequence[str]) -> FloatArray:
        """``T_world_body`` of ``frames`` at actuated ``q`` (n,) or (T, n): (k, 4, 4) or
        (T, k, 4, 4) [m], from MuJoCo's own forward kinematics (``mj_kinematics``)."""
        arr = self.hand.check_frames(q)
        frames_2d = np.atleast_2d(arr)
        ids = [self.body(f) for f in frames]
        data = self.make_data()
        out = np.zeros((frames_2d.shape[0], len(ids), 4, 4))
        out[..., 3, 3] = 1.0
        for t, qt in enumerate(frames_2d):
            self.qpos(qt, out=data.qpos)
            mujoco.mj_kinematics(self.model, data)
            for k, bid in enumerate(ids):
                out[t, k, :3, :3] = data.xmat[bid].reshape(3, 3)
                out[t, k, :3, 3] = data.xpos[bid]
        return out[0] if arr.ndim == 1 else out


_TWINS: weakref.WeakKeyDictionary[Hand, MujocoTwin] = weakref.WeakKeyDictionary()


def mujoco_twin(hand: Hand) -> MujocoTwin:
    """The :class:`MujocoTwin` of ``hand``, built once per hand object (it holds no mutable
    state: consumers make their own ``MjData``)."""
    if hand not in _TWINS:
        _TWINS[hand] = MujocoTwin(hand)
    return _TWINS[hand]
