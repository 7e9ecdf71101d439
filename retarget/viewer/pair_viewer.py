"""PairViewer: a master hand and a slave hand side by side in meshcat, with the subspace cube.

World frame of the scene (meshcat's, z up): each hand's palm frame (at the hand's origin pose)
is placed with its axes along the world axes, so +z (wrist -> middle finger) points up and +x
(out of the palm) toward the default camera. The master stands at -y (the left of the
picture), the slave at +y (the right), the subspace cube between them. With an arm, the slave
hangs from the arm's flange instead (``T_flange_root`` = the slave descriptor's ``mount``).

The subspace cube spans the slave's reachable subspace (its joint-limit extremes of t along
spread, size, curl, one unit per axis); the master's t (the three numbers the mapping passes
on) is the larger marker, a wire ball of three rings, the slave's achieved t the smaller,
solid ball inside or beside it (neither hides the other); below the cube both t are written
as numbers (spread, size, curl). With keypoint input the tracked keypoints stand beside the
master as a skeleton (points and bones), in the master's palm frame.

A frame's :meth:`PairViewer.update` computes the transforms of the moving nodes and sends only
those that changed: an unchanged frame costs one comparison, a changed one a forward kinematics
pass per hand and one message per moving joint whose placement changed, all of a frame's
messages pipelined to a live server in one round trip.
"""

from __future__ import annotations

import time
import uuid
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import meshcat.geometry as mg
import numpy as np
import umsgpack
from meshcat.commands import SetObject, SetProperty, SetTransform
from meshcat.path import Path
from numpy.typing import ArrayLike, NDArray

from retarget.arm.follower import DEFAULT_MOUNT, FLANGE_FRAMES
from retarget.arrays import check_points
from retarget.errors import InputError, ViewerError
from retarget.model.contact import HandContacts
from retarget.model.descriptor import Mount
from retarget.model.subspace import AXES, limit_extremes
from retarget.transforms import rotation_z, rpy_matrix, transform, translation
from retarget.viewer.html import SceneRecorder
from retarget.viewer.playback import play_on_schedule, playback_times
from retarget.viewer.scene import (
    ARM_COLOR,
    BONE_COLOR,
    CONTACT_COLOR,
    KEYPOINT_COLOR,
    MASTER_COLOR,
    SLAVE_COLOR,
    HandVisual,
    rgb_int,
)
from retarget.viewer.server import MeshcatServer, ServedViewer

if TYPE_CHECKING:
    from retarget.model.hand import Hand
    from retarget.viewer.server import MeshcatServer

FloatArray = NDArray[np.float64]

BACKGROUND = (0.96, 0.96, 0.95)
ROOT = "/meshcat/retarget"
CUBE_SIDE = 0.10
"""Side of the subspace cube in the scene [m]."""
MASTER_MARKER_RADIUS = 0.012
"""Radius of the master's marker (a wire ball) in the cube [m]."""
SLAVE_MARKER_RADIUS = 0.0065
"""Radius of the slave's marker (a solid ball) in the cube [m]."""
NUMBERS_WIDTH = 0.16
"""Width of the text of the cube's t numbers [m]."""
NUMBERS_DROP = 0.105
"""How far below the cube's centre the first line of t numbers stands [m]."""
NUMBERS_SHIFT = 0.03
"""How far from below the cube's centre toward the master the numbers stand [m] (clear of a
slave hanging from an arm)."""
SKELETON_BONES: tuple[tuple[int, int], ...] = (
    (0, 1), (1, 2), (2, 3), (3, 4),
    (0, 5), (5, 6), (6, 7), (7, 8),
    (9, 10), (10, 11), (11, 12),
    (13, 14), (14, 15), (15, 16),
    (0, 17), (17, 18), (18, 19), (19, 20),
    (5, 9), (9, 13), (13, 17),
)  # fmt: skip
"""The bones of MediaPipe's 21 hand keypoints (point indices)."""
_BONE_STARTS = np.array([a for a, _ in SKELETON_BONES])
_BONE_ENDS = np.array([b for _, b in SKELETON_BONES])
SKELETON_OFFSET = 0.17
"""How far beside the master (toward -y) the keypoint skeleton stands [m]."""
KEYPOINT_RADIUS = 0.0045
BONE_RADIUS = 0.0018
AXIS_COLORS = {"spread": "#c0392b", "size": "#27ae60", "curl": "#2c3e9f"}
# Cube axes in the cube node's frame: spread -> +y (right), curl -> +z (up), size -> -x (back).
_AXIS_DIRECTIONS = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def check_points_21(keypoints: ArrayLike) -> FloatArray:
    """Keypoints as floats (21, 3), finite; else :class:`~retarget.errors.InputError`."""
    return check_points(keypoints, 21, "keypoints")


class _TextTexture:
    """meshcat's ``_text`` texture (text drawn on a 256 x 256 canvas by the viewer)."""

    def __init__(self, text: str, font_size: int = 36, font_face: str = "sans-serif") -> None:
        self.uuid = str(uuid.uuid1())
        self.text = text
        self.font_size = font_size
        self.font_face = font_face

    def lower_in_object(self, object_data: dict[str, Any]) -> str:
        object_data.setdefault("textures", []).append(
            {
                "uuid": self.uuid,
                "type": "_text",
                "text": self.text,
                "font_size": self.font_size,
                "font_face": self.font_face,
            }
        )
        return self.uuid


def _text_material(text: str) -> Any:
    """A material drawing ``text`` (black) on a transparent plane; the transparent pixels are
    discarded (``alphaTest``), so a label never hides what lies behind it."""
    material = mg.MeshBasicMaterial(color=0xFFFFFF, transparent=True, alphaTest=0.05)
    material.map = _TextTexture(text)
    return material


def _rings(radius: float, segments: int = 32) -> FloatArray:
    """Line-segment end points (2 * 3 * segments, 3) of three great circles of a ball [m]."""
    angles = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    c, s = radius * np.cos(angles), radius * np.sin(angles)
    zero = np.zeros_like(c)
    points = []
    for circle in (np.stack([c, s, zero], 1), np.stack([c, zero, s], 1), np.stack([zero, c, s], 1)):
        for k in range(segments):
            points += [circle[k], circle[k + 1]]
    return np.array(points)


def _plane(width: float, height: float) -> Any:
    class Plane(mg.Geometry):
        def lower(self, object_data: Any) -> dict[str, Any]:
            return {"uuid": self.uuid, "type": "PlaneGeometry", "width": width, "height": height}

    return Plane()


# A text plane faces +x (the default camera), reads along +y, up along +z.
_FACE_CAMERA = np.array(
    [[0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


@dataclass(frozen=True)
class Layout:
    """Where things stand in the scene [m]: the hands' palm frames at ``(0, -/+ spacing / 2,
    0)``, the cube's centre, the labels' height; ``lift`` shifts everything down so the
    camera's orbit centre (the world origin) sits at mid-height of the hands; ``camera`` is the
    default camera position (world frame)."""

    spacing: float = 0.40
    cube_center: tuple[float, float, float] = (0.0, 0.0, 0.02)
    label_height: float = 0.235
    lift: float = 0.09
    camera: tuple[float, float, float] = (0.46, 0.07, 0.13)

    @classmethod
    def with_arm(cls) -> Layout:
        """Wider and seen from farther away: the arm stands behind the slave's place."""
        return cls(spacing=0.5, lift=-0.08, camera=(0.80, 0.28, 0.22))


class PairViewer(ServedViewer):
    """Master and slave hands side by side in meshcat; call :meth:`update` once per frame.

    ``window``: where meshcat commands go: a :class:`~retarget.viewer.server.ZmqWindow` of a
    running server (see :meth:`serve`), any meshcat ``ViewerWindow``, a ``meshcat.Visualizer``,
    or None for an in-memory :class:`~retarget.viewer.html.SceneRecorder` (no server, e.g.
    for :func:`~retarget.viewer.html.render_html` or for timing).
    ``method``: shown in the slave's label. ``arm``: a hand of kind ``arm`` (e.g. ``ur5``)
    that carries the slave; then :meth:`update` takes the arm's joint values too.
    ``tolerance``: a node's transform is re-sent when an entry changed by more than this.
    ``show_contacts``: colour the slave's links that overlap another of its links (the
    contact measures of :mod:`retarget.model.contact`; nothing for a slave without
    collision geometry) in :data:`~retarget.viewer.scene.CONTACT_COLOR`; :attr:`in_contact`
    names them for the last frame.
    ``root``: the meshcat path of this pair's scene (several pairs share one window under
    different roots, see :class:`~retarget.viewer.bimanual.BimanualViewer`); ``offset``: where
    that root stands in the world [m]; ``scene_setup``: also set the background and the camera
    (False for the second pair of a window). ``numbers_interval``: the cube's t numbers (text
    drawn by the browser) are re-sent at most this often [s] while they change.
    ``keypoints``: also draw the tracked keypoints the master was fitted to as a skeleton
    (MediaPipe's 21 points and their bones) beside the master; each frame then takes them
    (``keypoints=`` of :meth:`update`, (21, 3) [m] in the master's palm frame, as
    :meth:`retarget.mappings.keypoint_fit.KeypointFit.aligned` gives them).
    """

    def __init__(
        self,
        master: Hand,
        slave: Hand,
        window: Any = None,
        method: str | None = None,
        arm: Hand | None = None,
        layout: Layout | None = None,
        tolerance: float = 1e-9,
        show_contacts: bool = False,
        root: str = ROOT,
        offset: ArrayLike = (0.0, 0.0, 0.0),
        scene_setup: bool = True,
        numbers_interval: float = 0.05,
        keypoints: bool = False,
    ) -> None:
        if arm is not None and arm.kind != "arm":
            raise ViewerError(
                f"{arm.name!r} is a {arm.kind}, not an arm; the viewer mounts the slave on an arm"
            )
        if window is None:
            window = SceneRecorder()
        self.window = getattr(window, "window", window)
        self.master = master
        self.slave = slave
        self.arm = arm
        self.method = method
        self.layout = layout or (Layout.with_arm() if arm is not None else Layout())
        self.tolerance = tolerance
        self.root = "/" + root.strip("/")
        self.offset = np.asarray(offset, dtype=float).reshape(3)
        self.scene_setup = scene_setup
        self.numbers_interval = float(numbers_interval)
        self.keypoints = keypoints
        self._numbers_shown: tuple[str, ...] = ()
        self._numbers_pending: tuple[str, ...] | None = None
        self._numbers_sent_at = -np.inf
        self.server: MeshcatServer | None = None
        self._visuals = {"master": HandVisual(master), "slave": HandVisual(slave)}
        if arm is not None:
            self._visuals["arm"] = HandVisual(arm)
        self._sent: dict[str, FloatArray] = {}
        self._last_inputs: dict[str, FloatArray] = {}
        self._paths = {
            role: [f"{self.root}/{role}/{visual.joint_nodes[j]}" for j in visual.joint_ids]
            for role, visual in self._visuals.items()
        }
        self._contacts: HandContacts | None = None
        self._part_objects: dict[str, bytes | None] = {}
        if show_contacts:
            probe = HandContacts(slave)
            self._contacts = probe if probe.has_geometry else None
        #: the slave's links in contact at the last frame shown (show_contacts)
        self.in_contact: frozenset[str] = frozenset()
        self._cube_low, self._cube_span = self._cube_range()
        self._root_T = self._static_roots()
        self.stats = UpdateStats()
        self.draw()
        self.stats = UpdateStats()  # count the caller's updates, not the initial one

    # ------------------------------------------------------------------ construction
    @classmethod
    def serve(
        cls,
        master: Hand,
        slave: Hand,
        host: str = "127.0.0.1",
        port: int | None = None,
        **options: Any,
    ) -> PairViewer:
        """Start a meshcat server on ``host:port`` and a viewer drawing into it; the browser
        URL is :attr:`url`. :meth:`close` stops the server."""
        return cls._served(host, port, master, slave, **options)

    @property
    def skipped(self) -> dict[str, tuple[str, ...]]:
        """Per role, the visuals meshcat cannot draw (unsupported mesh formats)."""
        return {role: v.skipped for role, v in self._visuals.items() if v.skipped}

    def _cube_range(self) -> tuple[FloatArray, FloatArray]:
        low, high = [], []
        for hand in (self.slave, self.master):
            t_min, t_max = limit_extremes(hand.lower, hand.upper, hand.origin, hand.projection)
            low.append(t_min * hand.delta)
            high.append(t_max * hand.delta)
        lo = low[0].copy()
        hi = high[0].copy()
        for axis in range(3):
            if hi[axis] - lo[axis] <= 1e-12:
                lo[axis], hi[axis] = low[1][axis], high[1][axis]
            if hi[axis] - lo[axis] <= 1e-12:
                lo[axis], hi[axis] = -0.5, 0.5
        return lo, hi - lo

    def _static_roots(self) -> dict[str, FloatArray]:
        half = self.layout.spacing / 2
        roots = {}
        for role, y in (("master", -half), ("slave", half)):
            visual = self._visuals[role]
            roots[role] = translation((0.0, y, 0.0)) @ np.linalg.inv(visual.root_to_palm())
        if self.arm is not None:
            roots["arm"] = self._arm_base()
        return roots

    def _arm_base(self) -> FloatArray:
        """``T_world_armbase``: the arm stands behind the slave's place so that its flange,
        at the arm's origin pose, carries the slave hand's palm to the slave's place."""
        assert self.arm is not None
        flange = self._arm_flange_frame()
        T_base_flange = self.arm.frame_placements(self.arm.origin, [flange])[0]
        T_palm = self._visuals["slave"].root_to_palm()
        T_base_palm = T_base_flange @ self._mount() @ T_palm
        target = translation((0.0, self.layout.spacing / 2, 0.0))
        # Keep the arm upright: translate only, so the base stays level.
        return translation(target[:3, 3] - T_base_palm[:3, 3])

    def _arm_flange_frame(self) -> str:
        assert self.arm is not None

        return FLANGE_FRAMES.get(self.arm.name, self.arm.palm_frame or "")

    def _mount(self) -> FloatArray:
        """``T_flange_root`` of the slave: its descriptor's mount, or arm following's default
        (the same rule :class:`retarget.arm.follower.ArmHandModel` uses)."""
        mount = self.slave.descriptor.mount
        if mount == Mount():
            mount = DEFAULT_MOUNT
        return transform(mount.xyz, rpy_matrix(mount.rpy))

    # ------------------------------------------------------------------ scene
    def _send(self, command: Any) -> None:
        self.window.send(command)

    def _set_transform(self, path: str, matrix: FloatArray) -> None:
        send_lowered = getattr(self.window, "send_lowered", None)
        if send_lowered is None:
            self.window.send(SetTransform(matrix, Path(tuple(path.strip("/").split("/")))))
            return

        data = {"type": "set_transform", "path": path, "matrix": matrix.T.ravel().tolist()}
        send_lowered("set_transform", path, umsgpack.packb(data))

    def _send_transforms(self, items: list[tuple[str, FloatArray]]) -> None:
        """Send several transforms: pipelined where the window can (``send_many``)."""
        send_many = getattr(self.window, "send_many", None)
        if send_many is None or getattr(self.window, "send_lowered", None) is None:
            for path, matrix in items:
                self._set_transform(path, matrix)
            return

        send_many(
            [
                (
                    "set_transform",
                    path,
                    umsgpack.packb(
                        {"type": "set_transform", "path": path, "matrix": m.T.ravel().tolist()}
                    ),
                )
                for path, m in items
            ]
        )

    def _set_object(self, path: str, geometry: Any, material: Any) -> None:
        self._send(SetObject(geometry, material, Path(tuple(path.strip("/").split("/")))))

    def _set_object_kept(self, path: str, geometry: Any, material: Any) -> bytes | None:
        """Send an object and return its packed bytes (None when the window takes only
        command objects): re-sending the same bytes later makes a meshcat server drop the
        node's properties without forwarding anything to the browsers."""
        send_lowered = getattr(self.window, "send_lowered", None)
        command = SetObject(geometry, material, Path(tuple(path.strip("/").split("/"))))
        if send_lowered is None:
            self._send(command)
            return None
        packed: bytes = umsgpack.packb(command.lower())
        send_lowered("set_object", path, packed)
        return packed

    def _set_property(self, path: str, key: str, value: Any) -> None:
        self._send(SetProperty(key, value, Path(tuple(path.strip("/").split("/")))))

    def _text(self, path: str, text: str, width: float, pose: FloatArray) -> None:
        self._set_object(f"{path}/text", _plane(width, width), _text_material(text))
        self._set_transform(f"{path}/text", _FACE_CAMERA)
        self._set_transform(path, pose)

    def draw(self) -> None:
        """Send the whole scene: background, camera, both hands (and arm), labels, cube."""
        layout = self.layout
        self._sent.clear()
        self._last_inputs.clear()
        self.in_contact = frozenset()  # every part is drawn in its own colour again
        self._numbers_shown = ()
        self._numbers_pending = None
        self._numbers_sent_at = -np.inf
        if self.scene_setup:
            self.setup_scene(self.window, layout.camera)
        self._set_transform(self.root, self._root_pose())
        # Labels, cube and numbers first, the hands' (possibly large) meshes last: a browser
        # that is still loading meshes already shows what the scene is.
        half = layout.spacing / 2
        master_text = f"{self.master.name}  (master)"
        slave_text = f"{self.slave.name}  (slave" + (f", {self.method})" if self.method else ")")
        self._text(
            f"{self.root}/labels/master",
            master_text,
            0.22,
            translation((0, -half, layout.label_height)),
        )
        self._text(
            f"{self.root}/labels/slave",
            slave_text,
            0.22,
            translation((0, half, layout.label_height)),
        )
        self._draw_cube()
        if self.keypoints:
            self._draw_skeleton()
        colors = {"master": MASTER_COLOR, "slave": SLAVE_COLOR, "arm": ARM_COLOR}
        for role, visual in self._visuals.items():
            material = mg.MeshPhongMaterial(color=rgb_int(colors[role]), reflectivity=0.4)
            self._set_transform(f"{self.root}/{role}", self._root_T[role])
            for part in visual.parts:
                node = f"{self.root}/{role}/{visual.joint_nodes[part.joint_id]}/{part.name}"
                if role == "slave" and self._contacts is not None:
                    self._part_objects[node] = self._set_object_kept(node, part.geometry, material)
                else:
                    self._set_object(node, part.geometry, material)
                self._set_transform(node, part.placement)
        self.update(self.master.origin, self.slave.origin, self.arm.origin if self.arm else None)
        self._numbers_sent_at = -np.inf  # the caller's first frame shows its numbers at once

    @staticmethod
    def setup_scene(window: Any, camera: tuple[float, float, float]) -> None:
        """Background, no grid or axes, and the default camera at ``camera`` (world frame
        [m]), sent to ``window``."""

        def prop(path: str, key: str, value: Any) -> None:
            window.send(SetProperty(key, value, Path(tuple(path.strip("/").split("/")))))

        prop("/Background", "top_color", list(BACKGROUND))
        prop("/Background", "bottom_color", list(BACKGROUND))
        prop("/Grid", "visible", False)
        prop("/Axes", "visible", False)
        x, y, z = camera
        # The camera object sits in a frame rotated +90 deg about x: world (x, y, z) = (x, -z', y').
        prop("/Cameras/default/rotated/<object>", "position", [x, z, -y])

    def _root_pose(self) -> FloatArray:
        """This pair's root in the world: its ``offset``, lowered by the layout's ``lift``."""
        return translation(self.offset + np.array([0.0, 0.0, -self.layout.lift]))

    def _cube_pose(self) -> FloatArray:
        cx, cy, cz = self.layout.cube_center
        # Turned about z so the depth axis (size) shows as a diagonal.
        return translation((cx, cy, cz)) @ rotation_z(np.radians(-35.0))

    def _draw_cube(self) -> None:
        s = CUBE_SIDE
        base = f"{self.root}/subspace"
        corner = -s / 2 * _AXIS_DIRECTIONS.sum(axis=0)
        self._set_transform(base, self._cube_pose())
        corners = np.array(
            [
                corner
                + s * (i * _AXIS_DIRECTIONS[0] + j * _AXIS_DIRECTIONS[1] + k * _AXIS_DIRECTIONS[2])
                for i in (0, 1)
                for j in (0, 1)
                for k in (0, 1)
            ]
        )
        edges = []
        for a in range(8):
            for b in range(a + 1, 8):
                if bin(a ^ b).count("1") == 1:
                    edges += [corners[a], corners[b]]
        self._send_line(f"{base}/edges", np.array(edges), 0x555555)
        for axis, name in enumerate(AXES):
            tip = corner + 1.25 * s * _AXIS_DIRECTIONS[axis]
            self._send_line(
                f"{base}/axis_{name}", np.array([corner, tip]), rgb_int(AXIS_COLORS[name])
            )
            label_pose = translation(corner + 1.45 * s * _AXIS_DIRECTIONS[axis])
            # Labels face the camera whatever the cube's turn.
            label_pose[:3, :3] = np.linalg.inv(self._cube_pose()[:3, :3])
            self._text(f"{base}/label_{name}", f"+ {name}", 0.09, label_pose)
            # ticks at the slave's low end, middle and high end of t along the axis, with the
            # t values they stand for
            across = _AXIS_DIRECTIONS[(axis + 1) % 3] * 0.04 * s
            for fraction in (0.0, 0.5, 1.0):
                at = corner + fraction * s * _AXIS_DIRECTIONS[axis]
                self._send_line(
                    f"{base}/tick_{name}_{int(fraction * 2)}",
                    np.array([at - across, at + across]),
                    rgb_int(AXIS_COLORS[name]),
                )
                value = self._cube_low[axis] + fraction * self._cube_span[axis]
                tick_pose = translation(at - 3.0 * across)
                tick_pose[:3, :3] = label_pose[:3, :3]
                self._text(
                    f"{base}/tick_label_{name}_{int(fraction * 2)}",
                    f"{value:+.2f}",
                    0.05,
                    tick_pose,
                )
        # The master's marker is a wire ball (three rings) around the slave's solid one:
        # neither hides the other, wherever they are.
        self._send_line(
            f"{base}/marker_master", _rings(MASTER_MARKER_RADIUS), rgb_int(MASTER_COLOR)
        )
        slave = mg.MeshPhongMaterial(color=rgb_int(SLAVE_COLOR))
        self._set_object(f"{base}/marker_slave", mg.Sphere(SLAVE_MARKER_RADIUS), slave)
        self._cube_corner = corner
        cx, cy, cz = self.layout.cube_center
        for k, text in enumerate(("t = (spread, size, curl)", "master  ...", "slave  ...")):
            self._text(
                f"{self.root}/numbers/line_{k}",
                text,
                NUMBERS_WIDTH,
                translation((cx, cy - NUMBERS_SHIFT, cz - NUMBERS_DROP - 0.018 * k)),
            )

    def _skeleton_pose(self) -> FloatArray:
        """Where the skeleton's wrist stands (this pair's root frame): beside the master,
        its palm frame along the world axes like the master's."""
        return translation((0.0, -self.layout.spacing / 2 - SKELETON_OFFSET, -0.09))

    def _draw_skeleton(self) -> None:
        base = f"{self.root}/keypoints"
        self._set_transform(base, self._skeleton_pose())
        point = mg.MeshPhongMaterial(color=rgb_int(KEYPOINT_COLOR))
        bone = mg.MeshPhongMaterial(color=rgb_int(BONE_COLOR))
        for k in range(21):
            self._set_object(f"{base}/point_{k}", mg.Sphere(KEYPOINT_RADIUS), point)
        for a, b in SKELETON_BONES:
            # a unit-length cylinder along +y, stretched per frame (see skeleton_transforms)
            self._set_object(f"{base}/bone_{a}_{b}", mg.Cylinder(1.0, BONE_RADIUS), bone)
        self._text(
            f"{self.root}/labels/keypoints",
            "keypoints (input)",
            0.16,
            translation(
                (0, -self.layout.spacing / 2 - SKELETON_OFFSET, self.layout.label_height - 0.03)
            ),
        )

    def skeleton_transforms(self, keypoints: ArrayLike) -> dict[str, FloatArray]:
        """The skeleton's node transforms for keypoints (21, 3) [m] in the master's palm
        frame: a translation per point, and per bone a transform taking the unit cylinder
        along +y onto the bone (rotation, stretch along y, translation to its middle)."""
        kp = check_points_21(keypoints)
        kp = kp - kp[0]
        base = f"{self.root}/keypoints"
        points = np.broadcast_to(np.eye(4), (21, 4, 4)).copy()
        points[:, :3, 3] = kp
        out = {f"{base}/point_{k}": points[k] for k in range(21)}
        start, end = kp[_BONE_STARTS], kp[_BONE_ENDS]
        d = end - start
        length = np.linalg.norm(d, axis=1)
        y = np.where(length[:, None] > 1e-9, d / np.maximum(length, 1e-9)[:, None], [0, 0, 1.0])
        helper = np.where(np.abs(y[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
        x = np.cross(y, helper)
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        z = np.cross(x, y)
        bones = np.zeros((len(SKELETON_BONES), 4, 4))
        bones[:, :3, 0], bones[:, :3, 2] = x, z
        bones[:, :3, 1] = y * np.maximum(length, 1e-6)[:, None]
        bones[:, :3, 3] = (start + end) / 2
        bones[:, 3, 3] = 1.0
        for (a, b), T in zip(SKELETON_BONES, bones):
            out[f"{base}/bone_{a}_{b}"] = T
        return out

    def _send_line(self, path: str, points: FloatArray, color: int) -> None:
        geometry = mg.PointsGeometry(np.asarray(points, dtype=np.float32).T)
        line = mg.LineSegments(geometry, mg.LineBasicMaterial(color=color, linewidth=2))
        self._set_object(path, line, None)

    # ------------------------------------------------------------------ per frame
    def cube_coordinates(self, t: ArrayLike) -> FloatArray:
        """Subspace coordinates t (3,) -> the marker's place in the unit cube (3,), clipped to a
        little beyond [0, 1] so a clamped master shows just outside the cube."""
        u = (np.asarray(t, dtype=float) - self._cube_low) / self._cube_span
        return np.clip(u, -0.08, 1.08)

    def _marker(self, t: FloatArray) -> FloatArray:
        u = self.cube_coordinates(t)
        return translation(self._cube_corner + CUBE_SIDE * (u @ _AXIS_DIRECTIONS))

    def frame_transforms(
        self,
        q_master: ArrayLike,
        q_slave: ArrayLike,
        q_arm: ArrayLike | None = None,
        t_master: ArrayLike | None = None,
    ) -> dict[str, FloatArray]:
        """Every moving node's transform (path -> 4x4, in its parent node's frame) for one
        frame: joint placements of each hand (and the arm), the slave's root when an arm
        carries it, and the two subspace markers. ``t_master`` defaults to the master's own
        subspace coordinates."""
        return self.frame(q_master, q_slave, q_arm, t_master).transforms

    def frame(
        self,
        q_master: ArrayLike,
        q_slave: ArrayLike,
        q_arm: ArrayLike | None = None,
        t_master: ArrayLike | None = None,
        keypoints: ArrayLike | None = None,
    ) -> Frame:
        """One frame's :class:`Frame`: the moving nodes' transforms (see
        :meth:`frame_transforms`; with ``keypoints`` (21, 3) also the skeleton's, see
        :meth:`skeleton_transforms`) and the master's and slave's subspace coordinates t."""
        qm = self.master.check_frames(q_master, "master joint values")
        qs = self.slave.check_frames(q_slave, "slave joint values")
        out: dict[str, FloatArray] = {}
        inputs = {"master": qm, "slave": qs}
        if self.arm is not None:
            if q_arm is None:
                q_arm = self.arm.origin
            inputs["arm"] = self.arm.check_frames(q_arm, "arm joint values")
        for role, q in inputs.items():
            if q.ndim != 1:
                raise InputError(
                    f"{role} joint values: the viewer shows one frame at a time, shape "
                    f"({q.shape[-1]},), got {q.shape}"
                )
            placements = self._visuals[role].joint_placements(q)
            out.update(zip(self._paths[role], placements))
        if self.arm is not None:
            out[f"{self.root}/slave"] = self._slave_on_arm(inputs["arm"])
        tm = self.master.subspace.to_subspace(qm) if t_master is None else np.asarray(t_master)
        ts = self.slave.subspace.to_subspace(qs)
        out[f"{self.root}/subspace/marker_master"] = self._marker(tm)
        out[f"{self.root}/subspace/marker_slave"] = self._marker(ts)
        if keypoints is not None and self.keypoints:
            out.update(self.skeleton_transforms(keypoints))
        return Frame(out, np.asarray(tm, dtype=float), np.asarray(ts, dtype=float))

    def numbers(self, t_master: ArrayLike, t_slave: ArrayLike) -> tuple[str, str]:
        """The two lines of t numbers under the cube: the master's and the slave's t
        (spread, size, curl), two decimals."""

        def line(who: str, t: ArrayLike) -> str:
            return f"{who}  " + "  ".join(f"{v:+.2f}" for v in np.asarray(t, dtype=float))

        return line("master", t_master), line("slave", t_slave)

    def _show_numbers(self, lines: tuple[str, ...], force: bool = False) -> int:
        """Send the t numbers when they changed, at most every :attr:`numbers_interval`
        seconds (``force``: now); returns how many texts were sent."""
        if lines == self._numbers_shown:
            self._numbers_pending = None
            return 0
        now = time.monotonic()
        if not force and now - self._numbers_sent_at < self.numbers_interval:
            self._numbers_pending = lines
            return 0
        sent = 0
        for k, text in enumerate(lines, start=1):
            if k - 1 < len(self._numbers_shown) and self._numbers_shown[k - 1] == text:
                continue
            geometry = _plane(NUMBERS_WIDTH, NUMBERS_WIDTH)
            path = f"{self.root}/numbers/line_{k}/text"
            self._set_object(path, geometry, _text_material(text))
            sent += 1
        self._numbers_shown = lines
        self._numbers_pending = None
        self._numbers_sent_at = now
        return sent

    def flush(self) -> int:
        """Send t numbers held back by :attr:`numbers_interval` (the last frame's); returns
        how many texts were sent."""
        if self._numbers_pending is None:
            return 0
        return self._show_numbers(self._numbers_pending, force=True)

    def _slave_on_arm(self, q_arm: FloatArray) -> FloatArray:
        assert self.arm is not None
        flange = self.arm.frame_placements(q_arm, [self._arm_flange_frame()])[0]
        return np.asarray(self._root_T["arm"] @ flange @ self._mount())

    def update(
        self,
        q_master: ArrayLike,
        q_slave: ArrayLike,
        q_arm: ArrayLike | None = None,
        t_master: ArrayLike | None = None,
        keypoints: ArrayLike | None = None,
    ) -> int:
        """Show one frame: master joint values (n_master,), slave joint values (n_slave,),
        the arm's (n_arm,) when there is an arm, the keypoints (21, 3) [m] when the viewer
        draws them. Sends only transforms that changed; returns how many were sent (0 when
        nothing changed)."""
        start = time.perf_counter()
        inputs = [np.asarray(q_master, dtype=float), np.asarray(q_slave, dtype=float)]
        if q_arm is not None:
            inputs.append(np.asarray(q_arm, dtype=float))
        if t_master is not None:
            inputs.append(np.asarray(t_master, dtype=float))
        if keypoints is not None:
            inputs.append(np.asarray(keypoints, dtype=float))
        key = np.concatenate([a.ravel() for a in inputs])
        last = self._last_inputs.get("frame")
        if last is not None and last.shape == key.shape and np.array_equal(last, key):
            held = self._numbers_pending
            sent = 0 if held is None else self._show_numbers(held)
            self.stats.add(time.perf_counter() - start, sent)
            return sent
        changed = []
        frame = self.frame(q_master, q_slave, q_arm, t_master, keypoints)
        for path, matrix in frame.transforms.items():
            previous = self._sent.get(path)
            if previous is not None and np.max(np.abs(previous - matrix)) <= self.tolerance:
                continue
            changed.append((path, matrix))
        self._send_transforms(changed)
        for path, matrix in changed:
            self._sent[path] = matrix
        sent = len(changed)
        sent += self._show_numbers(self.numbers(frame.t_master, frame.t_slave))
        if self._contacts is not None:
            sent += self._colour_contacts(q_slave)
        self._last_inputs["frame"] = key
        self.stats.add(time.perf_counter() - start, sent)
        return sent

    def part_links(self, role: str) -> dict[str, str]:
        """Node path -> URDF link of every visual part of ``role`` (master, slave, arm)."""
        visual = self._visuals[role]
        return {
            f"{self.root}/{role}/{visual.joint_nodes[p.joint_id]}/{p.name}": p.link
            for p in visual.parts
        }

    def contact_links(self, q_slave: ArrayLike) -> frozenset[str]:
        """The slave's links in contact at ``q_slave`` (empty without ``show_contacts`` or
        collision geometry)."""
        if self._contacts is None:
            return frozenset()
        self._contacts.update(np.asarray(q_slave, dtype=float))
        return frozenset(self._contacts.contact_links())

    def contact_copies(self, links: frozenset[str]) -> dict[str, str]:
        """For an HTML page: draw a hidden copy in :data:`CONTACT_COLOR` of every slave part of
        ``links`` beside the part itself; returns part path -> copy path (a frame in contact
        shows the copy and hides the part)."""
        visual = self._visuals["slave"]
        material = mg.MeshPhongMaterial(color=rgb_int(CONTACT_COLOR), reflectivity=0.4)
        out = {}
        for part in visual.parts:
            if part.link not in links:
                continue
            node = f"{self.root}/slave/{visual.joint_nodes[part.joint_id]}/{part.name}"
            copy = f"{node}__contact"
            self._set_object(copy, part.geometry, material)
            self._set_transform(copy, part.placement)
            self._set_property(copy, "visible", False)
            out[node] = copy
        return out

    def _colour_contacts(self, q_slave: ArrayLike) -> int:
        """Colour the slave's parts whose links are in contact (and restore the others);
        returns how many colours were sent."""
        assert self._contacts is not None
        self._contacts.update(np.asarray(q_slave, dtype=float))
        now = frozenset(self._contacts.contact_links())
        if now == self.in_contact:
            return 0
        visual = self._visuals["slave"]
        sent = 0
        for part in visual.parts:
            was, is_ = part.link in self.in_contact, part.link in now
            if was == is_:
                continue
            color = CONTACT_COLOR if is_ else SLAVE_COLOR
            rgb = [((rgb_int(color) >> shift) & 0xFF) / 255.0 for shift in (16, 8, 0)]
            node = f"{self.root}/slave/{visual.joint_nodes[part.joint_id]}/{part.name}"
            kept = self._part_objects.get(node)
            if kept is not None:
                # the same object again: the server's (and a recorder's) list of the node's
                # properties starts afresh, so a long session does not pile up colours that
                # a browser opened later would replay
                self.window.send_lowered("set_object", node, kept)
            self._set_property(node, "color", [*rgb, 1.0])
            sent += 1
        self.in_contact = now
        return sent

    # ------------------------------------------------------------------ playback
    def play(
        self,
        q_master: ArrayLike,
        q_slave: ArrayLike,
        times: ArrayLike | None = None,
        q_arm: ArrayLike | None = None,
        loops: int | None = 1,
        duration: float | None = None,
        rate_hz: float = 50.0,
        keypoints: ArrayLike | None = None,
    ) -> int:
        """Play frames (T, n) (and ``keypoints`` (T, 21, 3) [m] when the viewer draws them)
        at their own timing ``times`` [s] (default ``rate_hz``), looping
        ``loops`` times (None: until ``duration`` [s] or Ctrl-C). A frame whose successor is
        already due is skipped, so a slow update never stretches the recording's timing.
        Returns the number of frames shown."""
        qm = np.atleast_2d(np.asarray(q_master, dtype=float))
        qs = np.atleast_2d(np.asarray(q_slave, dtype=float))
        qa = None if q_arm is None else np.atleast_2d(np.asarray(q_arm, dtype=float))
        kp = None if keypoints is None else np.asarray(keypoints, dtype=float).reshape(-1, 21, 3)
        stamps = playback_times(len(qm), times, rate_hz)

        def show(k: int) -> None:
            self.update(
                qm[k],
                qs[k],
                None if qa is None else qa[k],
                keypoints=None if kp is None else kp[k],
            )

        shown = play_on_schedule(stamps, loops, duration, show)
        self.flush()
        return shown

    # ------------------------------------------------------------------ teardown
    def __repr__(self) -> str:
        where = self.url or "in memory"
        return f"PairViewer({self.master.name!r} -> {self.slave.name!r}, {where})"


@dataclass(frozen=True)
class Frame:
    """What one frame shows: ``transforms`` (meshcat path -> 4x4 in its parent node's frame;
    a matrix may carry a scale), the master's t and the slave's t (3,) (spread, size, curl)."""

    transforms: dict[str, FloatArray]
    t_master: FloatArray
    t_slave: FloatArray


@dataclass
class UpdateStats:
    """Running count of :meth:`PairViewer.update` calls: time [s] and transforms sent."""

    calls: int = 0
    seconds: float = 0.0
    transforms: int = 0
    max_seconds: float = 0.0

    def add(self, seconds: float, sent: int) -> None:
        self.calls += 1
        self.seconds += seconds
        self.transforms += sent
        self.max_seconds = max(self.max_seconds, seconds)

    @property
    def mean_seconds(self) -> float:
        """Mean time of one update [s]."""
        return self.seconds / self.calls if self.calls else 0.0


def time_updates(
    viewer: PairViewer,
    q_master: ArrayLike,
    q_slave: ArrayLike,
    q_arm: ArrayLike | None = None,
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Call :meth:`PairViewer.update` once per frame of (T, n) arrays, as fast as possible;
    returns each call's duration (T,) [s] and the transforms it sent (T,). For benchmarks."""
    qm = np.atleast_2d(np.asarray(q_master, dtype=float))
    qs = np.atleast_2d(np.asarray(q_slave, dtype=float))
    qa = None if q_arm is None else np.atleast_2d(np.asarray(q_arm, dtype=float))
    seconds = np.empty(len(qm))
    sent = np.empty(len(qm), dtype=np.int64)
    for k in range(len(qm)):
        start = time.perf_counter()
        sent[k] = viewer.update(qm[k], qs[k], None if qa is None else qa[k])
        seconds[k] = time.perf_counter() - start
    return seconds, sent
