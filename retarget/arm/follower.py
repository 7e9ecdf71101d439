"""Arm following: a registered hand mounted on an arm (the UR5), its palm following a stream of
wrist poses with mink.

The combined model (:class:`ArmHandModel`) is one URDF text: the arm's processed URDF with the
hand's processed URDF grafted onto the arm's flange (``tool0`` for the UR5) by a fixed joint
whose origin is the hand descriptor's ``[mount]`` (flange -> hand root link). Hand link and
joint names that clash with the arm's get the prefix ``HAND_`` (``sdh8_base_link``). Pinocchio
and the MuJoCo twin for mink are both built from that text, so both see the same frames.

:class:`ArmFollower` solves, once per call of :meth:`ArmFollower.step`, the differential IK
problem (mink, solver ``daqp``): a FrameTask on the hand's palm frame (position and
orientation), a low-cost PostureTask toward the arm's home pose, configuration limits and
velocity limits, the hand's own joints held fixed (a DOF-freezing equality constraint; they are
set from a glove mapping, not by the IK). With ``obstacles`` (planes and boxes,
:mod:`retarget.arm.obstacles`) and, by default with them, ``self_collision``, a collision
limit keeps the arm's and the hand's links off the obstacles and the arm's links off each
other and off the hand (:class:`~retarget.mappings.ik_tasks.SelfCollisionLimit` on the
pairs of :func:`~retarget.arm.obstacles.arm_contacts`): pairs within ``detection`` [m]
may approach by half their remaining gap beyond ``clearance`` [m] per step; a target that
would bring them closer gives the closest pose that keeps them apart, and each step
reports it (:attr:`FollowResult.blocked`, :attr:`FollowResult.clearance_m`).

Frames: every pose is a 4x4 homogeneous transform in metres. ``T_base_palm`` is the palm frame
in the arm's base (URDF root, ``world`` for the UR5) frame; ``T_tracker`` the tracked wrist in
the tracker's frame. Calibration (see :class:`FrameCalibration`):

* offset (default): at the first step (or :meth:`ArmFollower.calibrate`) the follower captures
  ``T_base_palm0`` (the robot's palm where it is) and ``T_tracker0``; later targets are
  ``T_base_palm0 @ scaled(inv(T_tracker0) @ T_tracker)``: the palm moves, in its own frame,
  as the tracked body moved in its own starting frame, translations times ``scale``;
* fixed: an explicit ``T_base_tracker`` (the tracker frame in the robot base frame) and
  ``T_wrist_palm`` (the palm frame relative to the tracked body): targets are
  ``T_base_tracker @ scaled(T_tracker) @ T_wrist_palm``, the translation scaled about the
  tracker frame's origin.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mink
import mujoco
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from retarget.arm.obstacles import Obstacle, arm_contacts
from retarget.errors import ArmError, InputError, choice_list
from retarget.io.files import read_json
from retarget.mappings.ik_tasks import Coupling, SelfCollisionLimit
from retarget.model.descriptor import Mount
from retarget.model.kinematics import Kinematics
from retarget.model.registry import load_hand
from retarget.model.twin import mujoco_model
from retarget.transforms import inverse_transform, quat_to_matrix, rotation_angle, transform

if TYPE_CHECKING:
    import mujoco
    import pinocchio

    from retarget.model.hand import Hand
    from retarget.model.registry import RegistryArg

FloatArray = NDArray[np.float64]

#: Flange frame of each supported arm (the link the hand is mounted on).
FLANGE_FRAMES: dict[str, str] = {"ur5": "tool0"}
#: Mount used for a hand whose descriptor has no ``[mount]``: same axes as the flange, the hand
#: root 5 mm out along the flange's +z.
DEFAULT_MOUNT = Mount(xyz=(0.0, 0.0, 0.005), rpy=(0.0, 0.0, 0.0))
#: Joint speed [rad/s] for arm joints whose URDF gives none (UR5 joints: about pi rad/s).
DEFAULT_JOINT_SPEED = math.pi
SOLVER = "daqp"
#: pairs within this distance [m] are watched by the collision limit (one step of the UR5 at
#: its speed limits moves the hand about 25 mm at 100 Hz)
DETECTION_M = 0.05
#: the collision limit keeps watched surfaces this far apart [m]
CLEARANCE_M = 0.01


def _load(hand: str | Hand, registry: RegistryArg) -> Hand:
    if isinstance(hand, str):
        return load_hand(hand, registry)
    return hand


# --------------------------------------------------------------------------- combined model
class ArmHandModel:
    """An arm with a hand (or nothing) mounted on its flange: one URDF, Pinocchio and MuJoCo.

    ``names`` maps each hand link/joint name to its name in the combined model (the same
    unless it clashed with an arm name). ``palm_frame`` is the hand's palm frame in the
    combined model (the arm's flange when there is no hand). Configurations are given as the
    arm's ``q_arm`` (arm joint order) and the hand's actuated ``q_hand`` (hand joint order).
    """

    def __init__(self, arm: Hand, hand: Hand | None = None, mount: Mount | None = None) -> None:
        if arm.kind != "arm":
            raise ArmError(
                f"{arm.name!r} is a {arm.kind}, not an arm; arms: {choice_list(FLANGE_FRAMES)}"
            )
        if hand is not None and hand.kind != "hand":
            raise ArmError(f"{hand.name!r} is an {hand.kind}, not a hand; mount a hand on the arm")
        self.arm = arm
        self.hand = hand
        self.flange = FLANGE_FRAMES.get(arm.name, arm.palm_frame or "")
        if not arm.model.existFrame(self.flange):
            raise ArmError(f"arm {arm.name!r}: no flange frame {self.flange!r} to mount a hand on")
        if mount is None and hand is not None:
            mount = hand.descriptor.mount if hand.descriptor.mount != Mount() else DEFAULT_MOUNT
        self.mount = mount if mount is not None else Mount()
        self.names: dict[str, str] = {}
        self.package_dirs: tuple[Path, ...] = tuple(arm.source.package_dirs)
        self.xml = self._graft()
        self.arm_joint_names: tuple[str, ...] = tuple(arm.joint_names)
        self.hand_joint_names: tuple[str, ...] = tuple(hand.joint_names) if hand else ()
        if hand is not None:
            assert hand.palm_frame is not None
            self.palm_frame = self.names[hand.palm_frame]
        else:
            self.palm_frame = self.flange

    @property
    def label(self) -> str:
        """``arm+hand`` (or the arm's name alone)."""
        return f"{self.arm.name}+{self.hand.name}" if self.hand else self.arm.name

    def _graft(self) -> str:
        robot = ET.fromstring(self.arm.source.xml)
        robot.set("name", self.label)
        if self.hand is None:
            return ET.tostring(robot, encoding="unicode")
        hand_robot = ET.fromstring(self.hand.source.xml)
        taken = {e.get("name", "") for e in robot if e.tag in ("link", "joint", "material")}
        taken |= {"universe", "world"}
        prefix = f"{self.hand.name}_"

        def fresh(name: str) -> str:
            new = name
            while new in taken:
                new = prefix + new
            taken.add(new)
            return new

        materials: dict[str, str] = {}
        for element in hand_robot:
            if element.tag in ("link", "joint"):
                name = element.get("name", "")
                self.names[name] = fresh(name)
            elif element.tag == "material":
                name = element.get("name", "")
                materials[name] = fresh(name)
        for element in list(hand_robot):
            if element.tag == "material":
                element.set("name", materials[element.get("name", "")])
            elif element.tag in ("link", "joint"):
                element.set("name", self.names[element.get("name", "")])
                for material in element.iter("material"):
                    if material.get("name") in materials:
                        material.set("name", materials[material.get("name", "")])
                for tag in ("parent", "child"):
                    ref = element.find(tag)
                    if ref is not None:
                        ref.set("link", self.names.get(ref.get("link", ""), ref.get("link", "")))
                mimic = element.find("mimic")
                if mimic is not None:
                    mimic.set(
                        "joint", self.names.get(mimic.get("joint", ""), mimic.get("joint", ""))
                    )
            else:
                continue
            robot.append(element)
        self.package_dirs = tuple(
            dict.fromkeys((*self.package_dirs, *self.hand.source.package_dirs))
        )
        joint = ET.SubElement(
            robot, "joint", {"name": fresh(f"{self.flange}_to_{self.hand.name}"), "type": "fixed"}
        )
        ET.SubElement(joint, "parent", {"link": self.flange})
        ET.SubElement(joint, "child", {"link": self.names[self.hand.source.root_link]})
        ET.SubElement(
            joint,
            "origin",
            {
                "xyz": " ".join(repr(float(v)) for v in self.mount.xyz),
                "rpy": " ".join(repr(float(v)) for v in self.mount.rpy),
            },
        )
        return ET.tostring(robot, encoding="unicode")

    # ----------------------------------------------------------------- models
    @cached_property
    def model(self) -> pinocchio.Model:
        """The Pinocchio model of the combined URDF (mimic joints as independent joints)."""
        try:
            return pin.buildModelFromXML(self.xml)
        except (RuntimeError, ValueError) as exc:
            raise ArmError(f"{self.label}: Pinocchio cannot load the combined URDF: {exc}") from exc

    @cached_property
    def mj_model(self) -> mujoco.MjModel:
        """The MuJoCo twin of the combined URDF (compiled once per process)."""
        return mujoco_model(self.xml, self.package_dirs, self.label)

    @cached_property
    def _pin_index(self) -> tuple[NDArray[np.int_], NDArray[np.int_]]:
        model = self.model
        arm = [model.idx_qs[model.getJointId(j)] for j in self.arm_joint_names]
        hand_full = self.hand.full_joint_names if self.hand else ()
        full = [model.idx_qs[model.getJointId(self.names[j])] for j in hand_full]
        return np.array(arm, dtype=int), np.array(full, dtype=int)

    def mj_qpos_index(
        self, model: mujoco.MjModel | None = None
    ) -> tuple[NDArray[np.int_], NDArray[np.int_]]:
        """MuJoCo qpos addresses of the arm joints and of the hand's full joint set."""
        m = model if model is not None else self.mj_model

        def adr(name: str) -> int:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise ArmError(f"{self.label}: the MuJoCo twin has no joint {name!r}")
            return int(m.jnt_qposadr[jid])

        hand_full = self.hand.full_joint_names if self.hand else ()
        return (
            np.array([adr(j) for j in self.arm_joint_names], dtype=int),
            np.array([adr(self.names[j]) for j in hand_full], dtype=int),
        )

    def hand_full(self, q_hand: ArrayLike | None) -> FloatArray:
        """The hand's full configuration (mimic joints filled in), (n_full,); origin if None."""
        if self.hand is None:
            return np.zeros(0)
        q = self.hand.origin if q_hand is None else self.hand.check_frames(q_hand, "hand joints")
        return np.asarray(self.hand.full_configuration(q), dtype=float)

    def configuration(self, q_arm: ArrayLike, q_hand: ArrayLike | None = None) -> FloatArray:
        """Pinocchio configuration (nq,) of the combined model."""
        arm_idx, hand_idx = self._pin_index
        q = np.zeros(self.model.nq)
        q[arm_idx] = self.arm.check_frames(q_arm, "arm joints")
        q[hand_idx] = self.hand_full(q_hand)
        return q

    @cached_property
    def kinematics(self) -> Kinematics:
        """Pinocchio forward kinematics of the combined model (this model's own ``Data``)."""
        return Kinematics(self.model, self.label)

    def palm_placement(self, q_arm: ArrayLike, q_hand: ArrayLike | None = None) -> FloatArray:
        """Pinocchio FK: ``T_base_palm`` (4, 4) [m] of the palm frame in the arm's base frame."""
        kin = self.kinematics
        return kin.frame_placements(
            self.configuration(q_arm, q_hand), [kin.frame_id(self.palm_frame)]
        )[0]


# --------------------------------------------------------------------------- calibration
@dataclass(frozen=True)
class FrameCalibration:
    """An explicit operator-to-robot frame calibration: ``T_base_tracker`` (the tracker frame
    in the robot base frame) and ``T_wrist_palm`` (the palm frame relative to the tracked body),
    both 4x4 [m]. Targets are ``T_base_tracker @ scaled(T_tracker) @ T_wrist_palm``."""

    T_base_tracker: FloatArray
    T_wrist_palm: FloatArray

    def __post_init__(self) -> None:
        for name in ("T_base_tracker", "T_wrist_palm"):
            value = np.array(getattr(self, name), dtype=float)
            rigid = value.shape == (4, 4) and bool(np.isfinite(value).all())
            if rigid:
                R = value[:3, :3]
                rigid = (
                    np.allclose(R.T @ R, np.eye(3), atol=1e-6)
                    and np.linalg.det(R) > 0
                    and np.allclose(value[3], [0.0, 0.0, 0.0, 1.0])
                )
            if not rigid:
                raise ArmError(
                    f"frame calibration: {name} must be a finite rigid 4x4 transform (rotation "
                    f"and translation [m]), got {value.tolist()}"
                )
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def identity(cls) -> FrameCalibration:
        """Tracker frame = robot base frame, palm = tracked body."""
        return cls(np.eye(4), np.eye(4))


def _json_transform(value: Any, where: str, source: str) -> FloatArray:
    accepted = '{"xyz": [x, y, z], "quat_xyzw": [qx, qy, qz, qw]} (metres, order x, y, z, w)'
    if not isinstance(value, dict) or set(value) - {"xyz", "quat_xyzw"}:
        raise ArmError(f"{source}: {where!r} must be {accepted}, got {value!r}")
    try:
        xyz = np.asarray(value.get("xyz", [0.0, 0.0, 0.0]), dtype=float)
        quat = np.asarray(value.get("quat_xyzw", [0.0, 0.0, 0.0, 1.0]), dtype=float)
    except (TypeError, ValueError):
        raise ArmError(f"{source}: {where!r} must be {accepted}, got {value!r}") from None
    if (
        xyz.shape != (3,)
        or quat.shape != (4,)
        or not (np.isfinite(xyz).all() and np.isfinite(quat).all())
    ):
        raise ArmError(f"{source}: {where!r} must be {accepted} with finite numbers, got {value!r}")
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > 1e-2:
        raise ArmError(
            f"{source}: {where!r}: quaternion {quat.tolist()} has norm {norm:.6g}; give a unit "
            "quaternion in the order x, y, z, w"
        )
    return transform(xyz, quat_to_matrix(quat / norm))


def load_frame_calibration(path: str | Path) -> FrameCalibration:
    """Read a frame calibration JSON file::

        {"T_base_tracker": {"xyz": [x, y, z], "quat_xyzw": [qx, qy, qz, qw]},
         "T_wrist_palm":   {"xyz": [...], "quat_xyzw": [...]}}   # optional, identity

    Positions in metres, quaternions in the order x, y, z, w.
    """
    path = Path(path)
    source = str(path)
    data = read_json(path, ArmError, "frame calibration file")
    keys = ("T_base_tracker", "T_wrist_palm")
    if not isinstance(data, dict) or "T_base_tracker" not in data or set(data) - set(keys):
        raise ArmError(
            f"{source}: a frame calibration is a JSON object with 'T_base_tracker' and optionally "
            f"'T_wrist_palm'; got keys {sorted(data) if isinstance(data, dict) else type(data).__name__}"
        )
    return FrameCalibration(
        T_base_tracker=_json_transform(data["T_base_tracker"], "T_base_tracker", source),
        T_wrist_palm=_json_transform(data.get("T_wrist_palm", {}), "T_wrist_palm", source),
    )


# --------------------------------------------------------------------------- following
@dataclass(frozen=True)
class FollowResult:
    """One step of arm following.

    ``q_arm``: arm joint angles after the step (n_arm,) [rad], within the joint limits.
    ``position_error_m``, ``angle_error_rad``: distance and rotation angle between the palm
    frame and its target after the step. ``limit_hits``: arm joints at a position limit (within
    1e-4 rad) or moving at their velocity limit in this step. ``solved``: False when the QP
    solver found no solution (the arm then holds its configuration). With collision
    avoidance: ``blocked`` True when an obstacle or the arm's own links held the step back
    (the pose is the closest safe one, not the target's); ``clearance_m`` the smallest
    distance [m] between watched surfaces after the step (inf: none within the detection
    distance; None: no collision avoidance).
    """

    q_arm: FloatArray
    position_error_m: float
    angle_error_rad: float
    limit_hits: int
    solved: bool = True
    blocked: bool = False
    clearance_m: float | None = None


class ArmFollower:
    """Make the palm of a hand mounted on an arm follow tracked wrist poses (mink IK).

    ``arm``, ``hand``: registry names or loaded hands (``hand=None``: the bare arm, palm =
    flange). ``dt``: control period [s] (one IK step per :meth:`step`; velocity limits allow
    ``v_max * dt`` per step). ``scale``: factor on tracker translations. ``calibration``: an
    explicit :class:`FrameCalibration`; None captures the offset at the first step.
    ``obstacles``: planes and boxes to keep the arm and the hand off
    (:class:`~retarget.arm.obstacles.Obstacle`); ``self_collision``: keep the arm's links off
    each other and off the hand (None: with obstacles); ``clearance``, ``detection`` [m]:
    the collision limit's (see the module docstring).
    ``position_cost`` [1/m], ``orientation_cost`` [1/rad], ``posture_cost`` [1/rad]: task
    weights; ``lm_damping``: the FrameTask's Levenberg-Marquardt damping (keeps the motion
    toward unreachable targets tame). ``velocity_limits``: arm joint speeds [rad/s] (default:
    the URDF's, or pi). ``iterations``: IK steps per call (1 in a control loop).

    Typical loop::

        follower = ArmFollower("ur5", "sdh8", dt=0.01)
        follower.reset()
        for T_tracker, q_hand in stream:
            result = follower.step(T_tracker, q_hand)
    """

    def __init__(
        self,
        arm: str | Hand = "ur5",
        hand: str | Hand | None = None,
        dt: float = 0.01,
        *,
        scale: float = 1.0,
        calibration: FrameCalibration | None = None,
        mount: Mount | None = None,
        position_cost: float = 1.0,
        orientation_cost: float = 1.0,
        posture_cost: float = 1e-3,
        lm_damping: float = 1.0,
        velocity_limits: ArrayLike | None = None,
        iterations: int = 1,
        registry: RegistryArg = None,
        obstacles: Sequence[Obstacle] = (),
        self_collision: bool | None = None,
        clearance: float = CLEARANCE_M,
        detection: float = DETECTION_M,
    ) -> None:
        if not (dt > 0 and math.isfinite(dt)):
            raise InputError(f"arm following: dt must be a positive number of seconds, got {dt!r}")
        if not (scale > 0 and math.isfinite(scale)):
            raise InputError(f"arm following: scale must be a positive number, got {scale!r}")
        if iterations < 1:
            raise InputError(f"arm following: iterations must be >= 1, got {iterations!r}")
        arm_hand = _load(arm, registry)
        mounted = _load(hand, registry) if hand is not None else None
        self.model = ArmHandModel(arm_hand, mounted, mount)
        self.arm = arm_hand
        self.hand = mounted
        self.dt = float(dt)
        self.scale = float(scale)
        self.iterations = int(iterations)
        self.calibration = calibration
        mj = self.model.mj_model
        self._arm_qpos, self._hand_qpos = self.model.mj_qpos_index(mj)

        # hand values are clipped into the twin's joint ranges before they are written, so the
        # configuration limit and the frozen hand DOFs can never contradict each other
        hand_joints = [
            mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, self.model.names[j])
            for j in (mounted.full_joint_names if mounted else ())
        ]
        limited = np.array([bool(mj.jnt_limited[j]) for j in hand_joints], dtype=bool)
        ranges = np.array([mj.jnt_range[j] for j in hand_joints]).reshape(-1, 2)
        full_names = list(mounted.full_joint_names) if mounted else []
        self._hand_actuated = np.array(
            [full_names.index(j) for j in (mounted.joint_names if mounted else ())], dtype=int
        )
        self._hand_low = np.where(limited, ranges[:, 0], -np.inf)
        self._hand_high = np.where(limited, ranges[:, 1], np.inf)

        self._arm_dof = np.array(
            [
                mj.jnt_dofadr[mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, j)]
                for j in self.model.arm_joint_names
            ],
            dtype=int,
        )
        self._palm_body = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, self.model.palm_frame)
        if self._palm_body < 0:
            raise ArmError(
                f"{self.model.label}: the MuJoCo twin has no body {self.model.palm_frame!r}"
            )
        speeds = np.array(self.arm.velocity_limits, dtype=float)
        if velocity_limits is not None:
            speeds = np.asarray(velocity_limits, dtype=float)
            if speeds.shape != (self.arm.n,) or not np.all(speeds > 0):
                raise InputError(
                    f"arm following: velocity_limits must be {self.arm.n} positive speeds [rad/s] "
                    f"for {', '.join(self.arm.joint_names)}, got {speeds.tolist()}"
                )
        speeds = np.where(np.isfinite(speeds) & (speeds > 0), speeds, DEFAULT_JOINT_SPEED)
        self.velocity_limits = speeds
        self.velocity_limits.setflags(write=False)
        self.lower = np.array(self.arm.lower)
        self.upper = np.array(self.arm.upper)

        self.configuration = mink.Configuration(mj)
        self.frame_task = mink.FrameTask(
            self.model.palm_frame,
            "body",
            position_cost=position_cost,
            orientation_cost=orientation_cost,
            lm_damping=lm_damping,
        )
        self.posture_task = mink.PostureTask(mj, cost=posture_cost)
        self.tasks = [self.frame_task, self.posture_task]
        self.limits = [
            mink.ConfigurationLimit(mj),
            mink.VelocityLimit(mj, dict(zip(self.model.arm_joint_names, speeds.tolist()))),
        ]
        frozen = sorted(set(range(mj.nv)) - set(self._arm_dof.tolist()))
        self.constraints = [mink.DofFreezingTask(mj, frozen)] if frozen else []
        self.obstacles: tuple[Obstacle, ...] = tuple(obstacles)
        avoid_self = bool(self.obstacles) if self_collision is None else bool(self_collision)
        #: whether the arm's links are kept off each other and off the hand
        self.self_collision = avoid_self
        if not (0 <= clearance < detection and math.isfinite(detection)):
            raise InputError(
                f"arm following: need 0 <= clearance < detection [m], got {clearance!r}, "
                f"{detection!r}"
            )
        #: the collision limit (None without obstacles and self-collision avoidance)
        self.collision: SelfCollisionLimit | None = None
        if self.obstacles or avoid_self:
            home = np.array(mj.qpos0, dtype=float)
            home[self._arm_qpos] = self.arm.origin
            home[self._hand_qpos] = np.clip(
                self.model.hand_full(None), self._hand_low, self._hand_high
            )
            contacts = arm_contacts(self.model, self.obstacles, detection, avoid_self, home)
            self.collision = SelfCollisionLimit(
                contacts, Coupling(mj), gain=0.5, clearance=clearance, reuse=0.0
            )
            self.limits.append(self.collision)
        # preallocated per-step buffers
        self._qpos = np.zeros(mj.nq)
        self._target = np.eye(4)
        self._relative = np.eye(4)
        self._wxyz_xyz = np.zeros(7)
        self._v_bound = self.velocity_limits * 0.999
        self.T_base_palm0: FloatArray | None = None
        self.T_tracker0_inv: FloatArray | None = None
        #: per arm joint, how many steps it hit a limit since :meth:`reset`
        self.limit_hit_counts = np.zeros(self.arm.n, dtype=int)
        self.reset()

    # ----------------------------------------------------------------- state
    @property
    def q_arm(self) -> FloatArray:
        """The arm's current joint angles (n_arm,) [rad] (a copy)."""
        return np.array(self.configuration.data.qpos[self._arm_qpos])

    @property
    def q_hand(self) -> FloatArray:
        """The hand's current actuated joint values (a copy; empty without a hand)."""
        if self.hand is None:
            return np.zeros(0)
        full = self.configuration.data.qpos[self._hand_qpos]
        return np.array(full[self._hand_actuated])

    def palm_pose(self) -> FloatArray:
        """``T_base_palm`` (4, 4) [m] at the current configuration (MuJoCo FK)."""
        data = self.configuration.data
        out = np.eye(4)
        out[:3, :3] = data.xmat[self._palm_body].reshape(3, 3)
        out[:3, 3] = data.xpos[self._palm_body]
        return out

    def reset(self, q_arm: ArrayLike | None = None, q_hand: ArrayLike | None = None) -> None:
        """Put the arm at ``q_arm`` (default: its home = descriptor origin) and the hand at
        ``q_hand`` (default: its origin); forget the calibration offset and the limit counts."""
        q = self.arm.origin if q_arm is None else self.arm.check_frames(q_arm, "arm joints")
        if np.ndim(q) != 1:
            raise InputError(
                f"arm following: q_arm must be one frame ({self.arm.n},), got {np.shape(q)}"
            )
        outside = (q < self.lower - 1e-9) | (q > self.upper + 1e-9)
        if outside.any():
            j = int(np.argmax(outside))
            raise InputError(
                f"arm following: q_arm[{self.arm.joint_names[j]!r}] = {q[j]:.6g} is outside the "
                f"joint limits [{self.lower[j]:.6g}, {self.upper[j]:.6g}] rad"
            )
        self._qpos[:] = self.configuration.data.qpos
        self._qpos[self._arm_qpos] = q
        self._qpos[self._hand_qpos] = np.clip(
            self.model.hand_full(q_hand), self._hand_low, self._hand_high
        )
        self.configuration.update(self._qpos)
        posture = self._qpos.copy()
        posture[self._arm_qpos] = self.arm.origin
        self.posture_task.set_target(posture)
        self.T_base_palm0 = None
        self.T_tracker0_inv = None
        self.limit_hit_counts[:] = 0

    def hold(self, q_arm: ArrayLike, q_hand: ArrayLike | None = None) -> None:
        """Put the IK state back at ``q_arm`` (and the hand at ``q_hand``), keeping the
        calibration offset and the limit counts: after a step that could not be followed
        (a non-finite result), the next step starts from where the arm really is and the
        palm still follows the same tracker motion."""
        offsets = (self.T_base_palm0, self.T_tracker0_inv)
        counts = self.limit_hit_counts.copy()
        self.reset(q_arm=q_arm, q_hand=q_hand)
        self.T_base_palm0, self.T_tracker0_inv = offsets
        self.limit_hit_counts[:] = counts

    def calibrate(self, T_tracker0: ArrayLike) -> None:
        """Capture the offset: the current palm pose and the tracker pose ``T_tracker0`` (4, 4)
        correspond; later targets move the palm as the tracker moves from there."""
        T0 = self._check_pose(T_tracker0)
        self.T_base_palm0 = self.palm_pose()
        self.T_tracker0_inv = inverse_transform(T0)

    def set_hand(self, q_hand: ArrayLike) -> None:
        """Set the hand's joints (actuated, hand order); they stay fixed in the arm IK."""
        if self.hand is None:
            raise InputError(
                "arm following: no hand is mounted, so there are no hand joints to set"
            )
        self.configuration.data.qpos[self._hand_qpos] = np.clip(
            self.model.hand_full(q_hand), self._hand_low, self._hand_high
        )

    def _check_pose(self, T: ArrayLike) -> FloatArray:
        arr = np.asarray(T, dtype=float)
        if arr.shape != (4, 4) or not np.isfinite(arr).all():
            raise InputError(
                f"arm following: a tracker pose must be a finite 4x4 transform, got shape {arr.shape}"
            )
        return arr

    def target(self, T_tracker: ArrayLike) -> FloatArray:
        """The palm target ``T_base_palm*`` (4, 4) for a tracker pose (after calibration)."""
        T = self._check_pose(T_tracker)
        if self.calibration is not None:
            np.copyto(self._relative, T)
            self._relative[:3, 3] *= self.scale
            return self.calibration.T_base_tracker @ self._relative @ self.calibration.T_wrist_palm
        if self.T_base_palm0 is None or self.T_tracker0_inv is None:
            self.calibrate(T)
        assert self.T_base_palm0 is not None and self.T_tracker0_inv is not None
        np.matmul(self.T_tracker0_inv, T, out=self._relative)
        self._relative[:3, 3] *= self.scale
        return self.T_base_palm0 @ self._relative

    def step(
        self, T_tracker: ArrayLike, q_hand: ArrayLike | None = None, dt: float | None = None
    ) -> FollowResult:
        """One control step: move the palm toward the target for ``T_tracker`` (4, 4), the
        tracked wrist in the tracker frame [m]. ``q_hand`` (optional) sets the hand's joints
        first; ``dt`` overrides the control period for this step [s]."""
        step_dt = self.dt if dt is None else float(dt)
        if not step_dt > 0:
            raise InputError(f"arm following: dt must be > 0 s, got {dt!r}")
        if q_hand is not None:
            self.set_hand(q_hand)
            self.configuration.update()
        target = self.target(T_tracker)
        mujoco.mju_mat2Quat(self._wxyz_xyz[:4], target[:3, :3].reshape(9))
        self._wxyz_xyz[4:] = target[:3, 3]
        self.frame_task.set_target(mink.SE3(wxyz_xyz=self._wxyz_xyz.copy()))
        config = self.configuration
        before = config.data.qpos[self._arm_qpos].copy()
        solved = True
        for _ in range(self.iterations):
            try:
                velocity = mink.solve_ik(
                    config,
                    self.tasks,
                    step_dt,
                    SOLVER,
                    limits=self.limits,
                    constraints=self.constraints,
                )
            except mink.NoSolutionFound:
                solved = False
                break
            config.integrate_inplace(velocity, step_dt)
        blocked, clearance = False, None
        if self.collision is not None:
            blocked, clearance = self._collision_report(config.data.qpos)
        q = config.data.qpos[self._arm_qpos]
        clipped = np.clip(q, self.lower, self.upper)
        if not np.array_equal(clipped, q):
            config.data.qpos[self._arm_qpos] = clipped
            config.update()
        speed = np.abs(clipped - before) / (step_dt * self.iterations)
        hits = (
            (clipped <= self.lower + 1e-4)
            | (clipped >= self.upper - 1e-4)
            | (speed >= self._v_bound)
        )
        self.limit_hit_counts += hits
        data = config.data
        position_error = float(np.linalg.norm(data.xpos[self._palm_body] - target[:3, 3]))
        R = data.xmat[self._palm_body].reshape(3, 3)
        angle_error = rotation_angle(target[:3, :3].T @ R)
        return FollowResult(
            q_arm=clipped.copy(),
            position_error_m=position_error,
            angle_error_rad=angle_error,
            limit_hits=int(np.count_nonzero(hits)),
            solved=solved,
            blocked=blocked,
            clearance_m=clearance,
        )

    def _collision_report(self, qpos: FloatArray) -> tuple[bool, float]:
        """(a watched pair held the last step back, the smallest watched distance after the
        step [m], inf when none is within the detection distance), from the limit's rows of
        the last step carried forward by the step."""
        limit = self.collision
        assert limit is not None
        if not limit.distances.size:
            return False, math.inf
        A, lower = limit.last
        step = qpos - limit.last_qpos
        slack = A @ step - lower
        after = limit.distances + A @ step
        return bool(np.any(slack < 1e-7)), float(after.min())
