"""The contact post-step of the subspace, joint and geometric methods: move a mapped pose the
least distance out of self-collision within the joint limits, and close the tips of a pinch.

Given the mapped slave pose ``q0`` (within the limits) the post-step solves, by a few
sequential QP steps (daqp),

    minimise   |q - q0|^2  +  w_pinch (gap(q) - gap*)^2          (joint space, rad or m)
    subject to d_i(q) >= clearance      for every measured link pair i (avoid_collisions)
               lower <= q <= upper

with each distance ``d_i`` and the pinch gap linearised by their MuJoCo distance Jacobians
(:meth:`retarget.model.contact.HandContacts.rows`; pairs farther than :data:`DETECTION_M`
apart are left out). A pose that is already clear (no pair closer than :data:`CLEARANCE_M`
and no pinch) is returned as it is, after one collision query (during a release, below: the
pose it pulls toward). Otherwise the steps start from
the previous frame's result (a warm start: the pose stays on the side of the contact it came
from, so the output is continuous from frame to frame) or, for the first frame after a
reset, from ``q0`` itself. When a contact lets go (a thumb sweeping past the finger it
pushed aside), the pushed joints come back toward the mapped pose by at most
:data:`RELEASE_FRACTION` of their range per frame, not in one jump: each frame pulls toward
the mapped pose plus the last frame's offset, shrunk by that much (the collision constraints
hold there as anywhere). Each step moves no joint more than :data:`TRUST_STEP`; at most
:data:`MAX_ITERATIONS` steps per frame (:data:`ESCAPE_ITERATIONS` while a measured pair still
overlaps). A pose deep in collision may need more separation than one step can give (the QP
is then infeasible): the step asks each pair for half of what the trust region and the limits
allow it, then the deepest pair alone; a QP still without a solution keeps the last pose.

**Pinch** (``pinch``): where the master's thumb tip comes within ``pinch_mm`` (the slave
descriptor's ``[fingertip] pinch_mm``, default :data:`DEFAULT_PINCH_MM`) of another
fingertip, the slave's corresponding tips (``[fingertip] map``, else the same keys) close to
contact: the gap target ``gap*`` blends from the mapped pose's own gap (master at
``1.5 * pinch_mm`` and farther: no pull) to :data:`PINCH_GAP_M` (master at ``pinch_mm`` and
closer), linearly in the master's distance, so the pull fades in and out without a jump. The
master's distance is measured between fingertip frames
(:func:`~retarget.model.contact.tip_pinch_distances`).
"""

from __future__ import annotations

from ctypes import c_int

import daqp
import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.errors import MappingError
from retarget.model.contact import HandContacts, contact_geometry
from retarget.model.descriptor import HUMAN_FINGERS
from retarget.model.hand import Hand
from retarget.model.kinematics import HandKinematics

FloatArray = NDArray[np.float64]

#: surfaces are pushed at least this far apart [m]
CLEARANCE_M = 3e-4
#: link pairs closer than this [m] are constraints of the QP
DETECTION_M = 0.004
#: QP steps per frame at most
MAX_ITERATIONS = 4
#: QP steps per frame at most while the pose still overlaps (escaping a deep penetration,
#: as a first frame mapped deep into collision: a warm start would otherwise keep it there)
ESCAPE_ITERATIONS = 16
#: largest joint step per QP step [rad or m]
TRUST_STEP = 0.1
#: a step smaller than this [rad or m] ends the frame once the pose is clear
STEP_TOLERANCE = 2e-3
#: the same for the steps closing a pinch (the tips end at contact either way)
PINCH_STEP_TOLERANCE = 5e-3
#: a pose this much closer than the clearance [m] still counts as clear
CLEARANCE_SLACK_M = 2e-4
#: a joint the post-step moved out of the mapped pose returns toward it by at most this
#: fraction of its range per frame once the contact no longer needs it (the finger a thumb
#: pushed aside comes back over a few frames rather than in one jump)
RELEASE_FRACTION = 0.04
#: weight of the pinch pull (thumb tip to fingertip, squared metres) against the joint
#: distance (squared radians): 1e4 / m^2
PINCH_WEIGHT = 1e4
#: master thumb-to-fingertip distance [mm] at which the slave's tips are fully closed
DEFAULT_PINCH_MM = 20.0
#: the pull starts at this multiple of the threshold
PINCH_RELEASE = 1.5
_BIG = 1e20


def pinch_threshold_mm(slave: Hand) -> float:
    """The slave's pinch threshold [mm]: its descriptor's ``[fingertip] pinch_mm`` (0: off),
    else :data:`DEFAULT_PINCH_MM`."""
    spec = slave.descriptor.fingertip
    value = spec.pinch_mm if spec is not None else None
    return DEFAULT_PINCH_MM if value is None else float(value)


def pinch_weight(distances_mm: ArrayLike, threshold_mm: float) -> FloatArray:
    """Pinch weight in [0, 1] for master thumb-to-fingertip distances [mm]: 1 at or below
    ``threshold_mm``, 0 at or beyond :data:`PINCH_RELEASE` times it, linear between."""
    d = np.asarray(distances_mm, dtype=float)
    close, release = threshold_mm, PINCH_RELEASE * threshold_mm
    return np.clip((release - d) / (release - close), 0.0, 1.0)


def pinch_pairs(master: Hand, slave: Hand) -> dict[str, str]:
    """Master finger -> slave fingertip key for every pair that can pinch with the thumb: the
    slave descriptor's ``[fingertip] map`` (else fingertips of the same name), limited to
    fingertips whose distal links have collision geometry (empty: no pinch)."""
    geometry = contact_geometry(slave)
    keys = set(geometry.pinch_keys)
    if "thumb" not in master.fingertip_frames or geometry.thumb is None or not keys:
        return {}
    spec = slave.descriptor.fingertip
    table = dict(spec.map) if spec is not None and spec.map else {}
    if not table:
        table = {f: f for f in HUMAN_FINGERS if f in slave.fingertip_frames}
    if table.get("thumb", "thumb") != geometry.thumb:
        return {}
    return {
        finger: key
        for finger, key in table.items()
        if finger != "thumb" and finger in master.fingertip_frames and key in keys
    }


class MasterPinch:
    """The master's pinch: per frame, which slave fingertip should close onto the thumb and
    how much (weight in [0, 1])."""

    def __init__(self, master: Hand, slave: Hand) -> None:
        self.pairs = pinch_pairs(master, slave)
        self.threshold_mm = pinch_threshold_mm(slave)
        self.active = bool(self.pairs) and self.threshold_mm > 0
        self._fingers = list(self.pairs)
        self._keys = [self.pairs[f] for f in self._fingers]
        self._kin = HandKinematics(master) if self.active else None

    def weights(self, distances_mm: ArrayLike) -> FloatArray:
        """:func:`pinch_weight` of master distances [mm] at this slave's threshold."""
        return pinch_weight(distances_mm, self.threshold_mm)

    def from_tips(self, tips: ArrayLike) -> tuple[FloatArray, list[str]]:
        """(weights (T,), slave key per frame) from master fingertips (T, 1 + k, 3) [m], the
        thumb first, then the fingers of :attr:`pairs` in order."""
        arr = np.asarray(tips, dtype=float)
        distances = np.linalg.norm(arr[:, 1:] - arr[:, :1], axis=2) * 1e3
        nearest = np.argmin(distances, axis=1)
        weights = self.weights(distances[np.arange(arr.shape[0]), nearest])
        return weights, [self._keys[i] for i in nearest]

    def from_q(self, q_master: ArrayLike) -> tuple[FloatArray, list[str]]:
        """(weights (T,), slave key per frame) from master joint values (T, n_master)."""
        arr = np.atleast_2d(np.asarray(q_master, dtype=float))
        if not self.active or self._kin is None:
            return np.zeros(arr.shape[0]), [""] * arr.shape[0]
        return self.from_tips(self._kin.tip_positions(arr, ["thumb", *self._fingers]))


class ContactPostStep:
    """The post-step of one mapping (it keeps the previous frame: one per mapping).

    ``avoid``: push measured link pairs apart to :data:`CLEARANCE_M`; ``pinch``: close the
    tips of a master pinch (needs the master); ``release``: a joint the first stage moved
    comes back to the mapped pose by at most :data:`RELEASE_FRACTION` of its range per frame. A slave without collision geometry leaves
    poses as they are (:attr:`active` False). :attr:`iterations` counts the QP steps of the
    last frame, :attr:`moved` the frames changed since the last reset.
    """

    def __init__(
        self,
        slave: Hand,
        master: Hand | None = None,
        avoid: bool = True,
        pinch: bool = False,
        release: bool = True,
    ):
        self.slave = slave
        self.contacts = HandContacts(slave, margin=DETECTION_M)
        self.avoid = bool(avoid) and self.contacts.has_geometry
        if self.avoid or pinch:
            self.contacts.prepare_rows()  # the compiled rows loaded now, not at a first frame
        self.master_pinch = MasterPinch(master, slave) if pinch and master is not None else None
        self.pinch = self.master_pinch is not None and self.master_pinch.active
        self.active = self.avoid or self.pinch
        twin = self.contacts.twin
        nv, n = int(self.contacts.model.nv), slave.n
        if self.contacts.model.nq != nv:  # pragma: no cover - hands have hinge / slide joints
            raise MappingError(f"hand {slave.name!r}: the contact post-step needs nq == nv")
        fold = np.zeros((nv, n))
        fold[twin.actuated_dof, np.arange(n)] = 1.0
        for address, leader, gain in zip(twin.mimic_qpos, twin.mimic_leader, twin.mimic_gain):
            fold[int(address), int(leader)] += float(gain)
        self._fold = fold
        self._lower = np.asarray(slave.lower, dtype=float)
        self._upper = np.asarray(slave.upper, dtype=float)
        self._eye = np.eye(n)
        self._no_rows = np.zeros((0, n))
        self._no_bounds = np.zeros(0)
        self._sense = np.zeros(n + 256, dtype=c_int)
        model = self.contacts.model
        self._tip_bodies = {
            key: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, frame)
            for key, frame in slave.fingertip_frames.items()
        }
        self._tip_jac = np.zeros((2, 3, nv))
        #: per joint, the most the first stage's offset from the mapped pose shrinks per
        #: frame (``release`` False: no limit, the nearest clear pose of every frame)
        self._release = RELEASE_FRACTION * (self._upper - self._lower) if release else None
        self._previous: FloatArray | None = None  # the last pinched pose
        self._free: FloatArray | None = None  # the last pose of the first stage
        #: the first stage's offset from its mapped pose in the last frame (None: none)
        self._offset: FloatArray | None = None
        self.iterations = 0
        self.moved = 0

    def reset(self) -> None:
        """Forget the previous frame (the next frame starts from its own mapped pose)."""
        self._previous = None
        self._free = None
        self._offset = None
        self.moved = 0

    def _clear(self, q0: FloatArray) -> bool:
        """True when ``q0`` has no measured pair closer than the clearance."""
        self.contacts.update(q0)
        return self.contacts.min_distance() >= CLEARANCE_M

    def apply(self, q0: ArrayLike, weight: float = 0.0, key: str = "") -> FloatArray:
        """The post-stepped pose (n,) for the mapped pose ``q0`` (n,); ``weight`` in [0, 1]
        and ``key`` (the slave fingertip) of the master's pinch this frame.

        Two stages, each warm-started from its own result of the previous frame: the pose
        out of collision (``avoid``), then, while the master pinches, the pose nearest to it
        whose thumb-to-fingertip vector is ``(1 - weight)`` times that of the first stage
        (closing to contact: the collision constraints hold in both stages)."""
        q_target = np.minimum(np.maximum(np.asarray(q0, dtype=float), self._lower), self._upper)
        self.iterations = 0
        pinching = self.pinch and weight > 0.0 and bool(key)
        if not self.active:
            return q_target
        reference = self._released(q_target)
        free = reference
        if self.avoid and not self._clear(reference):
            start = self._free if self._free is not None else reference
            # while pinching, the second stage keeps the pairs apart itself: no check here
            free = self._descend(start, reference, None, key, verify=not pinching)
        self._free = free
        if free is q_target:  # clear, nothing to release: the common frame, no array work
            self._offset = None
        else:
            offset = free - q_target
            self._offset = offset if bool(np.any(offset)) else None
        if not pinching:
            self._previous = None
            if free is not q_target and not np.array_equal(free, q_target):
                self.moved += 1
            return free
        contacts = self.contacts
        contacts.update(free)
        xpos = contacts.data.xpos
        goal = (1.0 - weight) * (xpos[self._tip_bodies[key]] - xpos[self._tip_bodies["thumb"]])
        start = self._previous if self._previous is not None else free
        q = self._descend(start, free, goal, key)
        self._previous = q
        if not np.array_equal(q, q_target):
            self.moved += 1
        return q

    def _released(self, q_target: FloatArray) -> FloatArray:
        """The pose the first stage pulls toward this frame: the mapped pose plus the last
        frame's offset from it, each joint's offset shrunk by :data:`RELEASE_FRACTION` of
        its range (the mapped pose itself once the offsets are gone). The collision
        constraints still hold at it (it is checked, and descended from, as the mapped pose
        would be); only how fast a pushed joint comes back is limited."""
        offset = self._offset
        if offset is None or self._release is None:
            return q_target
        shrunk = np.sign(offset) * np.maximum(np.abs(offset) - self._release, 0.0)
        return np.minimum(np.maximum(q_target + shrunk, self._lower), self._upper)

    def _descend(
        self,
        start: FloatArray,
        q_target: FloatArray,
        goal: FloatArray | None,
        key: str,
        verify: bool = True,
    ) -> FloatArray:
        """Sequential QP steps from ``start`` toward the pose nearest ``q_target`` clear of
        collision and, with a ``goal`` (3,) [m], with the thumb-to-``key`` vector pulled
        toward it."""
        contacts = self.contacts
        q = start.copy()
        steps, overlapping = 0, False
        while steps < MAX_ITERATIONS or (steps < ESCAPE_ITERATIONS and overlapping):
            steps += 1
            contacts.update(q, jacobians=True)
            rows, lower = self._no_rows, self._no_bounds
            dist, raw = contacts.rows()
            overlapping = bool(dist.size) and float(dist.min()) < 0.0
            if dist.size:
                rows, lower = raw @ self._fold, CLEARANCE_M - dist
            H, f = self._eye, q - q_target
            if goal is not None:
                e, J = self._tip_pull(key)
                H = self._eye + PINCH_WEIGHT * (J.T @ J)
                f = f + PINCH_WEIGHT * (J.T @ (e - goal))
            step = self._solve(q, H, f, rows, lower)
            if step is None:
                break
            q = np.minimum(np.maximum(q + step, self._lower), self._upper)
            self.iterations += 1
            size = float(np.abs(step).max())
            if size < (STEP_TOLERANCE if goal is None else PINCH_STEP_TOLERANCE):
                break  # a small step from a linearisation that held: done
            if goal is None and size < TRUST_STEP * 0.999:
                if not verify:
                    break  # the linearised optimum
                contacts.update(q)
                if contacts.min_distance() >= CLEARANCE_M - CLEARANCE_SLACK_M:
                    break  # the linearised optimum, and clear after the step: done
        return q

    def _tip_pull(self, key: str) -> tuple[FloatArray, FloatArray]:
        """(thumb tip -> fingertip ``key`` vector (3,) [m], its Jacobian (3, n)) at the
        current configuration (updated with Jacobians)."""
        contacts, jac = self.contacts, self._tip_jac
        thumb, tip = self._tip_bodies["thumb"], self._tip_bodies[key]
        mujoco.mj_jacBody(contacts.model, contacts.data, jac[0], None, thumb)
        mujoco.mj_jacBody(contacts.model, contacts.data, jac[1], None, tip)
        xpos = contacts.data.xpos
        return xpos[tip] - xpos[thumb], (jac[1] - jac[0]) @ self._fold

    def _solve(
        self, q: FloatArray, H: FloatArray, f: FloatArray, rows: FloatArray, lower: FloatArray
    ) -> FloatArray | None:
        """The step ``dq`` minimising ``dq' H dq / 2 + f' dq`` with ``rows dq >= lower``, the
        joint limits and the trust region; None without a solution."""
        n = q.size
        bu = np.empty(n + lower.size)
        bl = np.empty(n + lower.size)
        np.minimum(self._upper - q, TRUST_STEP, out=bu[:n])
        np.maximum(self._lower - q, -TRUST_STEP, out=bl[:n])
        bu[n:] = _BIG
        bl[n:] = lower
        sense = self._sense[: bu.size] if bu.size <= self._sense.size else np.zeros(bu.size, c_int)
        x, _, exitflag, _ = daqp.solve(H, f, rows, bu, bl, sense)
        if exitflag > 0 or not lower.size:
            return np.asarray(x) if exitflag > 0 else None
        # infeasible: a deep overlap needs more separation than one step can give. Ask each
        # pair for half of what the step's box allows it, then the deepest pair alone.
        reach = np.maximum(rows * bu[:n], rows * bl[:n]).sum(axis=1)
        capped = np.minimum(lower, 0.5 * np.maximum(reach, 0.0))
        bl[n:] = capped
        x, _, exitflag, _ = daqp.solve(H, f, rows, bu, bl, sense)
        if exitflag > 0:
            return np.asarray(x)
        deepest = int(np.argmax(lower))
        x, _, exitflag, _ = daqp.solve(
            H,
            f,
            np.ascontiguousarray(rows[deepest : deepest + 1]),
            bu[: n + 1].copy(),
            np.append(bl[:n], capped[deepest]),
            sense[: n + 1],
        )
        return np.asarray(x) if exitflag > 0 else None

    def apply_many(
        self, q0: ArrayLike, weights: ArrayLike | None = None, keys: list[str] | None = None
    ) -> FloatArray:
        """:meth:`apply` on every frame of (T, n) in order (each warm-started from the last)."""
        arr = np.atleast_2d(np.asarray(q0, dtype=float))
        out = np.empty_like(arr)
        w = np.zeros(arr.shape[0]) if weights is None else np.asarray(weights, dtype=float)
        names = keys if keys is not None else [""] * arr.shape[0]
        for t in range(arr.shape[0]):
            out[t] = self.apply(arr[t], float(w[t]), names[t])
        return out

    def map_frames(self, q_master: ArrayLike, q_slave: ArrayLike) -> FloatArray:
        """Post-step mapped frames: ``q_slave`` (n,) or (T, n) for master ``q_master`` (same
        frames); the shape of ``q_slave`` comes back."""
        slave = np.asarray(q_slave, dtype=float)
        if not self.active:
            return slave
        if self.pinch and self.master_pinch is not None:
            weights, keys = self.master_pinch.from_q(q_master)
        else:
            weights, keys = None, None
        out = self.apply_many(slave, weights, keys)
        return out[0] if slave.ndim == 1 else out
