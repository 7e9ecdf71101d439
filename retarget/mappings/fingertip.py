"""Fingertip mapping (the paper's baseline 2): place the slave's fingertips where the master's
are, relative to the palm, scaled, then solve the slave's joints with mink.

Per frame: master fingertip positions in the master's palm frame (from its forward kinematics
of its joint values, any hand, or from tracked keypoints of a human hand,
:mod:`retarget.mappings.keypoints`) -> ``p_slave = scale * R_master_slave @ p_master`` ->
targets in the MuJoCo world frame (``T_world_palm`` composed with the palm-frame target) ->
:class:`FingertipIK`: mink tasks and limits of :mod:`retarget.mappings.ik_tasks` (all
fingertip positions stacked in one task with Huber weights, a posture pull toward the slave's
origin, joint box limits with a per-step trust region, mimic joints and palm-moving joints
eliminated), a few QP steps (daqp) warm-started from the previous frame. Unreachable targets
give the closest reachable pose (in the Huber sense, with the posture as tie-breaker); the
per-frame residual (the largest fingertip distance to its target, metres) is reported in
``MappingResult.residual``.

Which master fingertip drives which slave fingertip, the scale and the rotation for any pair
(a robot or the human as master) come from :mod:`retarget.mappings.fingertip_pairs`: the
slave descriptor's ``[fingertip] map`` for a human master, else by the fingertips' roles (thumb
to thumb, then the fingers in order); scale = the ratio of the two hands' sizes relative to a
human hand; a hand onto itself or its mirror is the exact identity.

Every shipped hand's palm frame follows one convention (origin at the wrist / palm base, +z
toward the middle finger, +y toward the thumb on a right hand and away from it on a left hand,
+x = y x z out of the palm), so ``R_master_slave`` is the identity; a descriptor may override
it with ``[fingertip] rotation_rpy``. When exactly one of the hands is a left hand the y axis
is mirrored (thumb side stays thumb side).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import mink
import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.errors import InputError, MappingError
from retarget.mappings import fingertip_pairs, ik_compiled
from retarget.mappings.avoidance import (
    PINCH_RELEASE,
    ContactPostStep,
    pinch_threshold_mm,
    pinch_weight,
)
from retarget.mappings.base import FloatArray, Mapping, MappingResult, clamp_counts
from retarget.mappings.ik_tasks import (
    CoupledConfiguration,
    Coupling,
    DirectQP,
    FingertipTask,
    JointBoxLimit,
    JointRegularizationTask,
    SelfCollisionLimit,
)
from retarget.mappings.keypoint_layouts import KeypointLayout, to_mediapipe
from retarget.mappings.keypoints import FINGERTIPS, fingertips, frame_fingertips
from retarget.mappings.options import FingertipIKOptions, FingertipOptions, resolve_options
from retarget.model.contact import HandContacts, contact_geometry
from retarget.model.hand import Hand
from retarget.model.kinematics import HandKinematics
from retarget.model.twin import mujoco_twin

DEFAULT_FADE = 0.02  # [m]: fingertip error at which the posture pull is full (no huber_delta)
_LIMIT_SLACK = 1e-6  # [rad or m]: limit overshoot of the QP solution that is not a clamp
#: link pairs closer than this [m] become rows of the self-collision limit
COLLISION_DETECTION_M = 0.005
#: a frame ending with surfaces overlapping by more than this [m] is moved out of collision
RECOVER_M = 2e-4
_NO_STEP = 1e20  # [rad or m]: no trust region
_NO_ROWS = np.zeros(0)  # no collision rows (read only)
#: collision rows the compiled loop takes at most (more: the frame runs in Python)
_COMPILED_ROWS = 64
#: the end of a frame detects afresh once a joint moved this far [rad or m] since the last
#: detection (``SelfCollisionLimit.settle``): two fingers of up to 10 cm turning toward each
#: other by this much close at most 2 x 0.1 m x 0.025 = 5 mm, the detection distance
#: (COLLISION_DETECTION_M), so no pair the last detection did not watch can reach contact.
#: (0.05 let the PR2 gripper's fingertips overlap 1.7 mm on the MediaPipe sample.)
_SETTLE_MOVE = 0.025
_BACKTRACK = (0.5, 0.25)  # fractions of an overshooting step tried before none
#: a step is an overshoot when it raises the sum of squared fingertip distances beyond this
#: factor (smaller rises are the posture and smoothing pulls trading a little tip error)
_RISE = 1.0 + 1e-6
subtract, matmul = np.subtract, np.matmul
#: NumPy's clip ufunc (np.clip's Python wrapper costs about 1 us a call), else np.clip
clip: Any = getattr(getattr(np, "_core", None), "umath", np).__dict__.get("clip", np.clip)


class FingertipIK:
    """Position IK of a hand's fingertips in its palm frame, with mink on the MuJoCo twin.

    ``keys``: the fingertip keys solved for (default: all of the hand's). Targets are palm-frame
    positions [m], one row per key. The solver keeps its configuration between calls (warm
    start); :meth:`reset` returns it to the hand's origin.

    Each step is one quadratic program built from mink tasks and a mink limit
    (:mod:`retarget.mappings.ik_tasks`): a
    :class:`~retarget.mappings.ik_tasks.FingertipTask` stacking every fingertip's
    position error and Jacobian, a
    :class:`~retarget.mappings.ik_tasks.JointRegularizationTask` toward the origin (and
    optionally the previous frame's solution), and a
    :class:`~retarget.mappings.ik_tasks.JointBoxLimit`; mimic followers and frozen joints
    are eliminated (:class:`~retarget.mappings.ik_tasks.CoupledConfiguration`, a
    ``mink.Configuration`` on the twin's kinematic model with the coupling applied). With
    ``qp="direct"`` (default, solver daqp) the QP ``mink.solve_ik`` would build is assembled
    into preallocated arrays and handed to daqp directly
    (:class:`~retarget.mappings.ik_tasks.DirectQP`, the same step); ``qp="mink"`` (or any
    other ``solver``) calls ``mink.solve_ik`` with the qpsolvers backend ``solver``.

    Options: ``max_iterations`` QP steps per frame (``start_iterations`` for the first frame
    after a reset, which starts from the origin), stopping early once every fingertip is
    within ``tolerance`` [m] of its target, a step moves no joint by more than
    ``step_tolerance`` [rad or m], or a step lowers the sum of the fingertip distances by less
    than ``1 - stall_ratio`` of it ``stall_steps`` times in a row (no progress: an unreachable
    target's closest pose is near; ``stall_ratio=1`` turns this off);
    ``max_step`` [rad or m]: no joint moves more than that in one step (a trust region that
    keeps linearisation steps honest near singular poses, and bounds the jump between frames
    to ``max_step * max_iterations``; None for none);
    ``position_cost`` [cost]/[m] of the fingertip rows; ``huber_delta`` [m]: fingertips
    farther than that from their targets are weighted as by a Huber loss (linear in the
    distance beyond it, as in dex-retargeting: an unreachable fingertip drags the others less;
    None, the default, for plain least squares: on the benchmark recordings both give the same
    mean fingertip distance within 0.1 %); ``posture_cost`` [cost]/[rad] of the pull toward the origin, a tie-breaker
    between poses that fit about equally (the same target gives the same pose whatever came
    before): its squared cost is scaled by ``r / d`` for the largest fingertip distance ``r``
    below ``d`` = ``huber_delta`` or 20 mm (reachable targets are met exactly) and by ``d / r``
    above it (so far-off targets still dominate it); ``smoothing_cost``
    [cost]/[rad] of a pull toward the previous frame's solution (steadier streams; 0 for
    none; the first frame after a reset has no previous frame);
    ``damping`` the Levenberg-Marquardt damping of the QP, ``lm_damping`` the fingertip task's
    error-scaled damping (steadies the steps toward unreachable targets); ``solver`` the
    qpsolvers backend, ``qp`` ``"direct"`` or ``"mink"``.
    Joint limits give the problem local minima (a thumb driven into a limit from the wrong
    side): with ``restarts`` > 0 a frame still more than ``restart_threshold`` [m] off after
    its steps is solved again from up to that many other starts (the mid-range pose, then
    seeded random poses within the limits) and the best result kept. Off by default: a stream
    warm-starts from the previous frame, and restarts would make it jump between solutions.
    Joints that move the palm itself (the human wrist) cannot change palm-relative positions
    and are frozen at the origin. ``avoid_collisions`` (None: where the hand has collision
    geometry) adds a :class:`~retarget.mappings.ik_tasks.SelfCollisionLimit` to every step:
    link pairs closer than :data:`COLLISION_DETECTION_M` may approach by half their gap
    per step and never come closer than 1 mm (both QP paths take it).
    """

    def __init__(
        self,
        hand: Hand,
        keys: Sequence[str] | None = None,
        options: FingertipIKOptions | None = None,
        **keywords: Any,
    ) -> None:
        opts = resolve_options(FingertipIKOptions, options, keywords, "fingertip IK")
        self.options = opts
        max_iterations, start_iterations = opts.max_iterations, opts.start_iterations
        tolerance, step_tolerance = opts.tolerance, opts.step_tolerance
        position_cost, huber_delta = opts.position_cost, opts.huber_delta
        posture_cost, smoothing_cost = opts.posture_cost, opts.smoothing_cost
        damping, lm_damping, solver, qp = opts.damping, opts.lm_damping, opts.solver, opts.qp
        max_step, stall_ratio, stall_steps = opts.max_step, opts.stall_ratio, opts.stall_steps
        restarts, restart_threshold = opts.restarts, opts.restart_threshold
        self.hand = hand
        kin = HandKinematics(hand)
        self.keys: tuple[str, ...] = tuple(keys) if keys is not None else kin.tip_keys
        if not self.keys:
            raise MappingError(
                f"hand {hand.name!r} has no fingertip frames to solve for; name them in its "
                "descriptor's [frames.fingertips]"
            )
        for key in self.keys:
            kin.tip_index(key)  # InputError naming the hand's fingertips for an unknown key
        frames = [hand.fingertip_frames[k] for k in self.keys]
        self.twin = twin = mujoco_twin(hand)
        model = twin.ik_model
        self.max_iterations = int(max_iterations)
        self.start_iterations = max(int(start_iterations), self.max_iterations)
        self.tolerance = float(tolerance)
        self.step_tolerance = float(step_tolerance)
        self.damping = float(damping)
        self.solver = solver
        if qp == "direct" and solver != "daqp":
            qp = "mink"  # another qpsolvers backend: through mink.solve_ik
        self.qp = qp
        self.stall_ratio = float(stall_ratio)
        self.stall_steps = int(stall_steps)
        self.restarts = int(restarts)
        self.restart_threshold = float(restart_threshold)
        rng = np.random.default_rng(0)
        self._starts = [
            np.asarray(hand.mid_range),
            *rng.uniform(hand.lower, hand.upper, size=(max(self.restarts - 1, 0), hand.n)),
        ]
        self._origin_qpos = twin.qpos(hand.origin)
        palm_dofs = set(twin.ancestor_dofs(kin.palm_frame))
        frozen = np.array(
            [
                int(model.jnt_qposadr[j])
                for j in range(model.njnt)
                if int(model.jnt_dofadr[j]) in palm_dofs
            ],
            dtype=int,
        )
        self._frozen_qpos = frozen
        self.coupling = coupling = Coupling(
            model,
            followers=twin.mimic_qpos,
            leaders=twin.actuated_qpos[twin.mimic_leader],
            gains=twin.mimic_gain,
            offsets=twin.mimic_offset,
            frozen=frozen,
            frozen_values=self._origin_qpos[frozen],
        )
        self.configuration = CoupledConfiguration(model, coupling, self._origin_qpos)
        self._mink_configuration = self.configuration.mink
        self._tip_bodies = np.array([twin.body(f) for f in frames], dtype=int)
        self.task = FingertipTask(
            self._tip_bodies,
            coupling,
            cost=position_cost,
            lm_damping=lm_damping,
            huber_delta=huber_delta,
        )
        self.regularization = JointRegularizationTask(
            coupling,
            self._origin_qpos,
            posture_cost=posture_cost,
            smoothing_cost=smoothing_cost,
            fade_distance=huber_delta if huber_delta is not None else DEFAULT_FADE,
        )
        self._tasks = [self.task, self.regularization]
        self.limits: list[mink.Limit] = [JointBoxLimit(coupling, max_step=max_step)]
        #: the self-collision limit (None: off, or the hand has no collision geometry)
        self.collision: SelfCollisionLimit | None = None
        if opts.avoid_collisions is not False:
            contacts = HandContacts(hand, margin=COLLISION_DETECTION_M)
            if contacts.has_geometry:
                self.collision = SelfCollisionLimit(contacts, coupling)
                self.limits.append(self.collision)
        box = self.limits[0]
        assert isinstance(box, JointBoxLimit)
        self._direct = DirectQP(
            self.task, self.regularization, box, self.damping, collision=self.collision
        )
        data = self.configuration.data
        palm = twin.body(kin.palm_frame)
        self._R_world_palm = data.xmat[palm].reshape(3, 3).copy()
        self._R_palm_world = self._R_world_palm.T.copy()
        self._p_world_palm = data.xpos[palm].copy()
        self._targets = self.task.targets
        self._fresh = True  # no previous frame to smooth toward
        self._smoothing = smoothing_cost > 0
        self._actuated = twin.actuated_qpos
        self.iterations = 0
        #: steps that raised the fingertip error and were shortened or undone (:meth:`_backtrack`)
        self.backtracked = 0
        # the lean loop (:meth:`_iterate_lean`): ``DirectQP`` lean (no follower or frozen
        # joint either: they fold the Jacobian), no collision limit
        self._lean = self._direct._lean and self.collision is None
        #: the lean loop with the self-collision limit's rows (the Python loop, daqp on the
        #: steps with rows): as :attr:`_lean` but with the limit
        self._lean_limited = self._direct._lean and self.collision is not None
        lean_any = self._lean or self._lean_limited
        self._lean_state = self._lean_buffers(model, data, box) if lean_any else ()
        #: the lean loop compiled (:mod:`retarget.mappings.ik_compiled`: numba installed), or None
        self._compiled = self._compiled_buffers(model, data, box) if lean_any else None
        self._data_qpos = data.qpos
        #: actuated joints are the twin's qpos as they are, within the hand's limits
        self._plain = bool(
            np.array_equal(self._actuated, np.arange(model.nq))
            and np.array_equal(coupling.lower, hand.lower)
            and np.array_equal(coupling.upper, hand.upper)
        )
        #: actuated joints are the twin's qpos in another order (the Allegro's thumb comes
        #: last in its twin), within the hand's limits: ``qpos.take(actuated)`` is q as it is
        self._permuted = bool(
            np.array_equal(np.sort(self._actuated), np.arange(model.nq))
            and np.array_equal(coupling.lower[self._actuated], hand.lower)
            and np.array_equal(coupling.upper[self._actuated], hand.upper)
        )
        #: frames moved out of collision after their steps (see :meth:`_recover`)
        self.recovered = 0
        self._recovery: ContactPostStep | None = None
        #: the limit's distances carried to the end of the last compiled frame (``settle``
        #: without a detection due), for :meth:`_recover`; None: none
        self._carried: FloatArray | None = None

    def _lean_buffers(
        self, model: mujoco.MjModel, data: mujoco.MjData, box: JointBoxLimit
    ) -> tuple[Any, ...]:
        """Everything :meth:`_iterate_lean` works on, in its order (one tuple to unpack)."""
        task, direct, nv = self.task, self._direct, self.coupling.nv
        rows3 = 3 * task.k
        # [J; I] and [e; g]: c = J^T e + g in one product; J and e are views of them, the
        # Jacobian rows written by mj_jacBody in place, the error by the lean loop
        jac_aug = np.zeros((rows3 + nv, nv))
        jac_aug[rows3:] = np.eye(nv)
        J = jac_aug[:rows3]
        rows = [J[3 * i : 3 * i + 3] for i in range(task.k)]
        e_aug = np.zeros(rows3 + nv)
        e3 = e_aug[:rows3].reshape(task.k, 3)
        bounds = np.zeros((2, nv))
        joint_bounds = np.vstack([box._joint_upper, box._joint_lower])
        step = box.max_step if box.max_step is not None else _NO_STEP
        step_lo, step_hi = np.full((2, nv), -step), np.full((2, nv), step)
        return (
            task, direct, self.regularization, model, data, data.qpos, data.xpos,
            self._tip_bodies, self._targets, e3, e_aug, e_aug[rows3:], task.distances, rows,
            task._body_list, J, direct.H, J.T, jac_aug.T, direct.c, direct._diagonal,
            direct._x, bounds, joint_bounds, step_lo, step_hi, self.coupling.lower,
            self.coupling.upper, direct._box_scratch, direct._box_index, bounds[0], bounds[1],
            np.zeros(nv),
        )  # fmt: skip

    def _compiled_buffers(
        self, model: mujoco.MjModel, data: mujoco.MjData, box: JointBoxLimit
    ) -> tuple[Any, ...] | None:
        """Everything :meth:`_iterate_compiled` hands the compiled loop (None: no numba)."""
        kernel = ik_compiled.lean_loop()
        if kernel is None:
            return None
        # deferred: the kernel module compiles with numba (optional), loaded only when used
        from retarget.mappings._ik_compiled_kernel import COMPENSATED, layout

        task, reg, nv = self.task, self.regularization, self.coupling.nv
        places = layout(nv, task.k)
        last, shape = list(places.values())[-1]
        work = np.zeros(last + int(np.prod(shape)))

        def view(name: str) -> FloatArray:
            offset, shape = places[name]
            return work[offset : offset + int(np.prod(shape))].reshape(shape)

        view("jac_aug")[3 * task.k :] = np.eye(nv)
        view("joint_bounds")[:] = np.vstack([box._joint_upper, box._joint_lower])
        step = box.max_step if box.max_step is not None else _NO_STEP
        view("step_lo")[:] = -step
        view("step_hi")[:] = step
        view("q_lo")[:] = self.coupling.lower
        view("q_hi")[:] = self.coupling.upper
        floats = np.zeros(17)
        ints = np.zeros(8, dtype=np.int64)
        self._compiled_options = self._compiled_key()
        self._set_compiled_options(floats, ints, self._compiled_options)
        index = np.zeros(nv, dtype=np.int32)
        bodies = np.ascontiguousarray(self._tip_bodies, dtype=np.int64)
        state = (
            kernel, int(model._address), int(data._address), data.qpos,
            int(data.qpos.ctypes.data), int(data.xpos.ctypes.data), int(model.nbody),
            self._targets, reg.reference, task.distances, work, index, bodies, floats, ints,
            COMPENSATED, view("start"), view("at"),
        )  # fmt: skip
        if self.collision is not None:
            floats[12] = self.collision.reuse
            floats[14] = self.collision.gain
            floats[15] = self.collision.clearance
        # the self-collision limit's rows (up to _COMPILED_ROWS) and daqp's C structs
        capacity = _COMPILED_ROWS
        self._compiled_rows = (
            np.zeros((capacity, nv)), np.zeros(capacity), np.zeros((capacity, nv)),
            np.zeros(nv + capacity), np.zeros(nv + capacity), np.zeros(nv + capacity, np.intc),
            np.zeros(nv), np.zeros(nv + capacity), np.zeros(16, np.int64),
            np.zeros(32, np.int64),
        )  # fmt: skip
        #: daqp's structs are known (:func:`~retarget.mappings.ik_compiled.daqp_structs_known`):
        #: steps with collision rows run compiled too
        self._daqp_direct = ik_compiled.daqp_structs_known()
        self._compiled_arguments: dict[int, tuple[Any, ...]] = {}
        #: the limit's detection whose rows the buffers hold (its distances array), or None
        self._compiled_detection: FloatArray | None = None
        # a call of no steps (the distances to the targets only): numba loads (or compiles)
        # the loop now rather than at a live loop's first frame (about 0.1 s from its cache)
        try:
            kernel(*state[1:3], *state[4:15], 0, COMPENSATED, *self._compiled_rows)
        except Exception:  # numba cannot compile the loop here (a numba it was not tested on)
            return None  # the Python loop runs: the same results, slower
        return state

    def _compiled_key(self) -> tuple[Any, ...]:
        """The options the lean loop reads on every call (compared before each compiled call)."""
        return (
            self._direct._damping, self.task.lm_damping, self.regularization.fade_distance,
            self.tolerance, self.step_tolerance, self.stall_ratio, self.stall_steps,
        )  # fmt: skip

    def _set_compiled_options(
        self, floats: FloatArray, ints: NDArray[np.int64], key: tuple[Any, ...]
    ) -> None:
        """Write :meth:`_compiled_key`'s options into the compiled loop's parameters."""
        damping, lm, fade, tolerance, step_tolerance, stall_ratio, stall_steps = key
        floats[:10] = (
            damping, lm, math.nan if fade is None else fade, 0.0, tolerance, step_tolerance,
            1 - stall_ratio, _RISE, *_BACKTRACK,
        )  # fmt: skip
        ints[4] = stall_steps
        self._compiled_options = key

    def _iterate_compiled(self, limit: int, limited: bool = False) -> tuple[float, int] | None:
        """:meth:`_iterate_lean` by the compiled loop (the same steps); None when a step
        needs the Python loop (the configuration is back at the frame's start: run it).

        ``limited``: with the self-collision limit. A frame not on its targets then asks
        for the limit's rows at its start (``SelfCollisionLimit.rows``, called here as the
        Python loop's first step calls it: a detection if one is due) and carries them
        forward step by step as ``rows`` does, solving steps with rows by daqp's C solver
        (with a daqp whose structs are known, else such a frame runs in Python). A step
        where the limit would detect again (some joint farther than its reuse distance from
        the last detection) hands the frame back."""
        (
            kernel, model, data, qpos, qpos_address, xpos_address, nbody, targets, reference, d,
            work, index, bodies, floats, ints, compensated, start, _watched,
        ) = self._compiled  # type: ignore[misc]  # fmt: skip
        rows = self._compiled_rows
        floats[13] = 1.0 if limited else 0.0
        collision = self.collision
        ints[6] = 0
        if limited and collision is not None and collision._at is not None:
            # the buffers take the limit's current detection: the kernel carries its rows
            # forward itself (SelfCollisionLimit.rows' reuse) and asks for a call only where
            # rows() would detect again
            if not self._fill_rows(collision):
                return None  # nothing moved: the Python loop solves the frame
            ints[6] = 1
        reg = self.regularization
        key = self._compiled_key()
        if key != self._compiled_options:  # options changed since (the Python loop reads them)
            self._set_compiled_options(floats, ints, key)
        floats[3] = reg._active * reg._active
        floats[10] = reg.scale
        arguments = self._compiled_arguments.get(limit)
        if arguments is None:  # the same objects every call: built once per step limit
            arguments = self._compiled_arguments[limit] = (
                model, data, qpos_address, xpos_address, nbody, targets, reference, d, work,
                index, bodies, floats, ints, limit, compensated, *rows,
            )  # fmt: skip
        kernel(*arguments)
        status = int(ints[0])
        if status == ik_compiled.NEED_ROWS:
            assert collision is not None
            # the Python loop's first step makes this call at this configuration; should the
            # frame go to it after all, its own call there reuses this one's detection
            collision.rows(self._mink_configuration)
            if not self._fill_rows(collision):
                return None  # nothing moved: the Python loop solves the frame
            ints[6] = 1
            kernel(*arguments)
            status = int(ints[0])
        if status != ik_compiled.DONE:
            qpos[:] = start
            mujoco.mj_kinematics(self._mink_configuration.model, self._mink_configuration.data)
            mujoco.mj_comPos(self._mink_configuration.model, self._mink_configuration.data)
            return None
        iterations, backtracked, box_steps = int(ints[1]), int(ints[2]), int(ints[3])
        out = floats.tolist()
        reg.scale = out[10]
        self.backtracked += backtracked
        self._direct.box_steps += box_steps
        self._direct.daqp_steps += int(ints[7])
        if limited and out[16] <= _SETTLE_MOVE:  # settle's rows, carried by the kernel
            nv = self.coupling.nv
            self._carried = rows[3][nv : nv + int(ints[5])]
        return out[11], iterations

    def _fill_rows(self, collision: SelfCollisionLimit) -> bool:
        """The compiled loop's buffers hold the limit's current detection (its rows, their
        distances, where it ran; copied once per detection); False when the compiled loop
        cannot take them (more than :data:`_COMPILED_ROWS`, or rows with a daqp whose
        structs are not known)."""
        dist = collision._dist
        if dist is self._compiled_detection:
            return True
        count = int(dist.size)
        rows = self._compiled_rows
        if count > rows[0].shape[0] or (count and not self._daqp_direct):
            return False
        if count:
            rows[0][:count] = collision._A
            rows[1][:count] = dist
        at = collision._at
        assert at is not None  # a detection ran
        self._compiled[-1][:] = at  # type: ignore[index]
        self._compiled[14][5] = count  # type: ignore[index]
        self._compiled_detection = dist
        return True

    @property
    def transform_palm_to_world(self) -> FloatArray:
        """The palm frame in the MuJoCo world frame (fixed: palm-moving joints are frozen)."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self._R_world_palm, self._p_world_palm
        return T

    def reset(self, q: ArrayLike | None = None) -> None:
        """Restart from the hand's origin (or from actuated joint values ``q``, clipped to the
        limits, mimic followers from their leaders, palm-moving joints at the origin)."""
        qpos = self._origin_qpos.copy()
        if q is not None:
            self.twin.qpos(
                np.clip(np.asarray(q, dtype=float), self.hand.lower, self.hand.upper), qpos
            )
        self.configuration.update(qpos)
        if self.collision is not None:
            self.collision.invalidate()
        self._carried = None
        self._fresh = True

    def q(self) -> FloatArray:
        """The current actuated joint values (n,)."""
        return self.twin.q(self.configuration.data.qpos)

    def current_tips(self) -> FloatArray:
        """The fingertips (rows in :attr:`keys` order) at the current configuration, in the
        palm frame [m], (k, 3)."""
        world = self.configuration.data.xpos[self._tip_bodies]
        return np.asarray((world - self._p_world_palm) @ self._R_world_palm)

    def tip_distance(self, targets_palm: FloatArray) -> float:
        """The largest distance [m] of the fingertips at the current configuration (the
        twin's forward kinematics, as the IK's own residual) to palm-frame targets (k, 3)."""
        gap = self.current_tips()
        gap -= targets_palm
        return float(np.sqrt(np.einsum("ij,ij->i", gap, gap)).max())

    def tip_errors(self) -> FloatArray:
        """Distance of every fingertip to its current target [m], (k,)."""
        self.task.compute_error(self._mink_configuration)
        return self.task.distances.copy()

    def solve(self, targets_palm: ArrayLike) -> tuple[FloatArray, float]:
        """Solve one frame: ``targets_palm`` (k, 3) [m] in the palm frame, rows in :attr:`keys`
        order. Returns (actuated q (n,), residual [m] = the largest fingertip error)."""
        targets = np.asarray(targets_palm, dtype=float)
        if targets.shape != (len(self.keys), 3) or not np.isfinite(targets).all():
            raise InputError(
                f"{self.hand.name} fingertip targets: expected finite values of shape "
                f"({len(self.keys)}, 3) for {', '.join(self.keys)}, got shape {targets.shape}"
            )
        return self.solve_checked(targets)

    def solve_checked(self, targets: FloatArray) -> tuple[FloatArray, float]:
        """:meth:`solve` without the input check (``targets`` finite, (k, 3), float)."""
        np.matmul(targets, self._R_palm_world, out=self._targets)
        self._targets += self._p_world_palm
        return self._solve_targets()

    def solve_mapped(self, points: FloatArray, gain_world: FloatArray) -> tuple[FloatArray, float]:
        """:meth:`solve_checked` of the palm-frame targets ``points @ gain_T`` (``points``
        (k, 3) finite floats), the two products taken as one: ``gain_world`` is
        ``gain_T @ R_palm_world`` (3, 3)."""
        np.matmul(points, gain_world, out=self._targets)
        self._targets += self._p_world_palm
        return self._solve_targets()

    def solve_lean(self, points: FloatArray, gain_world: FloatArray) -> float:
        """:meth:`solve_mapped` for the lean case with no restarts (``_lean`` and no
        ``restarts``, the caller checks): targets ``points @ gain_world`` in the world frame
        (``gain_world`` = ``gain_T @ R_palm_world``), the steps, no copies; returns the
        residual [m], the joints are the configuration's ``qpos`` (the twin's order)."""
        targets = self._targets
        np.matmul(points, gain_world, out=targets)
        targets += self._p_world_palm
        if self._fresh:
            self.regularization.set_reference(None)
            self._fresh = False
            error, self.iterations = self._iterate_lean(self.start_iterations)
        else:
            if self._smoothing:
                self.regularization.set_reference(self._data_qpos)
            error, self.iterations = self._iterate_lean(self.max_iterations)
        return error

    def _solve_targets(self) -> tuple[FloatArray, float]:
        """Solve toward the world-frame targets already in the task."""
        data = self.configuration.data
        fresh = self._fresh
        if self._smoothing or fresh:
            self.regularization.set_reference(None if fresh else data.qpos)
        self._fresh = False
        error, iterations = self._iterate(self.start_iterations if fresh else self.max_iterations)
        if error > self.restart_threshold and self.restarts:
            best_qpos, best_error = data.qpos.copy(), error
            for start in self._starts[: self.restarts]:
                self.reset(start)
                self._fresh = False
                error, more = self._iterate(self.start_iterations)
                iterations += more
                if error < best_error:
                    best_qpos, best_error = data.qpos.copy(), error
                if best_error <= self.restart_threshold:
                    break
            self.configuration.update(best_qpos)
            self._carried = None  # the pose is not the last run's end
            error = best_error
        self.iterations = iterations
        if self.collision is not None:
            error = self._recover(error)
        if self._plain:
            return data.qpos.copy(), error
        return data.qpos[self._actuated], error

    def _recover(self, error: float) -> float:
        """End of a frame with the self-collision limit: the limit keeps pairs from coming
        closer, but a step's linearisation (or a pair the limit did not watch yet) can leave
        an overlap; then the frame's pose is moved the least joint distance out of collision
        (:class:`~retarget.mappings.avoidance.ContactPostStep`). Returns the frame's largest
        fingertip error [m]."""
        assert self.collision is not None
        configuration = self._mink_configuration
        carried, self._carried = self._carried, None
        if carried is not None:  # a compiled frame: no detection due, its rows carried
            closest = self.collision.settle_carried(configuration, carried)
        else:
            closest = self.collision.settle(configuration, _SETTLE_MOVE)
        if closest >= -RECOVER_M:
            return error
        if self._recovery is None:
            self._recovery = ContactPostStep(self.hand, avoid=True)
        self._recovery.reset()
        data = configuration.data
        q = self._recovery.apply(data.qpos[self._actuated])
        self.configuration.update(self.twin.qpos(q, out=data.qpos.copy()))
        self.collision.invalidate()
        self.recovered += 1
        self.task.compute_error(configuration)
        return float(self.task.distances.max())

    def _step(self) -> FloatArray | None:
        """One QP step at the current configuration, or None when the QP has no solution;
        the fingertip task's distances are those before the step."""
        configuration = self._mink_configuration
        self.task.compute_error(configuration)
        self.regularization.fade(self.task.distances.tolist())
        try:
            return mink.solve_ik(
                configuration,
                self._tasks,
                1.0,
                self.solver,
                damping=self.damping,
                limits=self.limits,
            )
        except mink.NoSolutionFound:
            return None

    def _iterate(self, limit: int) -> tuple[float, int]:
        """Up to ``limit`` QP steps from the current configuration toward the current targets;
        returns (largest fingertip error [m], steps taken)."""
        if self.qp != "direct":
            return self._iterate_mink(limit)
        if self._lean or self._lean_limited:
            return self._iterate_lean(limit)
        # the direct path: one error evaluation per configuration (the step reuses the one
        # the previous step's check made), no QP built when the frame starts on its targets
        task, configuration = self.task, self._mink_configuration
        distances, tolerance = task.distances, self.tolerance
        step_qp, integrate = self._direct.step, self.configuration.integrate
        task.compute_error(configuration)
        now = distances.tolist()
        error, total = max(now), sum(now)
        if error <= tolerance:
            return error, 0
        iterations = stalled = 0
        stall = 1 - self.stall_ratio
        while iterations < limit:
            velocity = step_qp(configuration, True, now)
            if velocity is None:
                break
            step = max(float(velocity.max()), -float(velocity.min()))
            if not math.isfinite(step):
                break
            before = sum(v * v for v in now)
            saved = configuration.data.qpos.copy()
            integrate(velocity)
            iterations += 1
            task.compute_error(configuration)
            now = distances.tolist()
            if sum(v * v for v in now) > before * _RISE:
                accepted = self._backtrack(saved, velocity, before)
                now = distances.tolist()
                if accepted is None:
                    error = max(now)
                    break
            error, previous, total = max(now), total, sum(now)
            if error <= tolerance or step < self.step_tolerance:
                break
            stalled = stalled + 1 if abs(previous - total) < stall * previous else 0
            if stalled >= self.stall_steps:
                break
        return error, iterations

    def _iterate_lean(self, limit: int) -> tuple[float, int]:
        """:meth:`_iterate` for the common case (``DirectQP`` lean: unit fingertip weights,
        no coupling; with or without the self-collision limit): the same steps with the
        error, the QP assembly and
        the configuration update inlined on preallocated buffers (each NumPy call costs about
        0.3-1 us, as much as the arithmetic of this small problem): fingertip distances in
        Python floats from the error rows, the joint box's two bounds in one clip (the
        configuration is within its limits, so ``clip(limit - q, -max_step, max_step)`` is
        the trust-region box on both sides), the regularisation's gradient in the rows of an
        augmented error so ``c`` is one product. With the self-collision limit
        (:attr:`_lean_limited`) every step takes the limit's rows as ``DirectQP._lean_step``
        does (daqp on a step with pairs near, ``c = J^T e`` then ``+ g`` in its rounding): the
        steps of the per-step path bit for bit. With numba the compiled form of this loop
        runs instead, with or without the limit (:meth:`_iterate_compiled`, the same steps
        bit for bit); this loop takes the frames it hands back."""
        collision = self.collision
        if self._compiled is not None:
            done = self._iterate_compiled(limit, collision is not None)
            if done is not None:
                return done
        (
            task, direct, reg, model, data, qpos, xpos, bodies, targets, e3, e_aug, g, d,
            rows, body_list, J, H, jT, jT_aug, c, diagonal, x, bounds, joint_bounds, step_lo,
            step_hi, q_lo, q_hi, scratch, index, upper, lower, saved,
        ) = self._lean_state  # fmt: skip
        configuration = self._mink_configuration
        no_rows, e_tips = _NO_ROWS, e_aug[: J.shape[0]]
        base, lm, fade = direct._damping, task.lm_damping, reg.fade_distance
        active = reg._active * reg._active
        reference = reg.reference
        tolerance, step_tolerance = self.tolerance, self.step_tolerance
        stall, stall_steps = 1 - self.stall_ratio, self.stall_steps
        jac, box, sqrt = mujoco.mj_jacBody, mujoco.mju_boxQP, math.sqrt
        # |v|_2^2 below small: every |v_i| < tolerance; at or above large: some |v_i| >= it
        # (margins of 1e-9 for the rounding of the dot product)
        small = step_tolerance * step_tolerance * (1 - 1e-9)
        large = step_tolerance * step_tolerance * x.size * (1 + 1e-9)

        subtract(xpos.take(bodies, axis=0), targets, out=e3)
        now = [sqrt(a * a + b * b + z * z) for a, b, z in e3.tolist()]
        error, total = max(now), sum(now)
        if error <= tolerance:
            d[:] = now
            return error, 0
        iterations = stalled = 0
        while iterations < limit:
            for row, body in zip(rows, body_list):
                jac(model, data, row, None, body)
            if fade is not None:  # JointRegularizationTask.fade
                ratio = error / fade
                reg.scale = ratio if ratio <= 1.0 else 1.0 / ratio
            weight = active * reg.scale
            before = sum(v * v for v in now)
            mu = lm * before if lm else 0.0
            matmul(jT, J, out=H)
            diagonal += base + mu + weight
            if weight:  # c = J^T e + weight (q - q_ref): one product over [J; I] and [e; g]
                subtract(qpos, reference, out=g)
                g *= weight
                if collision is None:
                    matmul(jT_aug, e_aug, out=c)
                else:  # DirectQP._lean_step's rounding: J^T e, then + g
                    matmul(jT, e_tips, out=c)
                    c += g
            else:
                matmul(jT, e_aug[: J.shape[0]], out=c)
            subtract(joint_bounds, qpos, out=bounds)  # [upper - q; lower - q]
            clip(bounds, step_lo, step_hi, out=bounds)
            low = no_rows
            if collision is not None:  # DirectQP._lean_step's collision rows
                pairs, low = collision.rows(configuration)
            if low.size:  # pairs near: the box and the limit's rows, by daqp
                solved = direct._daqp(*direct._with_rows(pairs, low, upper, lower))
                if solved is None:
                    break
                velocity = solved
            else:
                x.fill(0.0)
                if box(x, scratch, index, H, c, lower, upper) >= 0:
                    direct.box_steps += 1
                    velocity = x
                else:
                    solved = direct._daqp(direct.limit.A, upper, lower, direct._sense)
                    if solved is None:
                        break
                    velocity = solved
            # the step's largest joint move: |v|_2 bounds it within [|v|_2 / sqrt(nv), |v|_2],
            # which settles the step-tolerance test without the maximum nearly always
            square = float(velocity.dot(velocity))
            if square < small:
                step = 0.0  # below the step tolerance: stop after this step
            elif square >= large and math.isfinite(square):
                step = step_tolerance  # only "not below the tolerance" matters
            else:
                step = max(map(abs, velocity.tolist()))
                if not math.isfinite(step):
                    break
            saved[:] = qpos
            qpos += velocity  # CoupledConfiguration.integrate (no coupling)
            clip(qpos, q_lo, q_hi, out=qpos)
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            iterations += 1
            subtract(xpos.take(bodies, axis=0), targets, out=e3)
            squares = [a * a + b * b + z * z for a, b, z in e3.tolist()]
            if sum(squares) > before * _RISE:  # an overshoot: half or a quarter of it, else none
                self.backtracked += 1  # (:meth:`_backtrack`, inlined)
                for fraction in _BACKTRACK:
                    np.multiply(velocity, fraction, out=qpos)
                    qpos += saved
                    clip(qpos, q_lo, q_hi, out=qpos)
                    mujoco.mj_kinematics(model, data)
                    mujoco.mj_comPos(model, data)
                    subtract(xpos.take(bodies, axis=0), targets, out=e3)
                    squares = [a * a + b * b + z * z for a, b, z in e3.tolist()]
                    if sum(squares) <= before:
                        break
                else:
                    qpos[:] = saved
                    mujoco.mj_kinematics(model, data)
                    mujoco.mj_comPos(model, data)
                    subtract(xpos.take(bodies, axis=0), targets, out=e3)
                    now = [sqrt(a * a + b * b + z * z) for a, b, z in e3.tolist()]
                    error = max(now)
                    break
            now = [sqrt(v) for v in squares]
            error, previous, total = max(now), total, sum(now)
            if error <= tolerance or step < step_tolerance:
                break
            stalled = stalled + 1 if abs(previous - total) < stall * previous else 0
            if stalled >= stall_steps:
                break
        d[:] = now
        return error, iterations

    def _backtrack(self, saved: FloatArray, velocity: FloatArray, before: float) -> float | None:
        """After a step that raised the sum of squared fingertip distances above
        :data:`_RISE` times ``before`` [m^2] (a Gauss-Newton overshoot: taken again from the pose it reaches, it leads back,
        and a stream of frames on a target it cannot reach alternates between the two poses,
        0.1 rad apart at every frame): half, then a quarter of the step from ``saved`` (the
        qpos before it); the first that does not raise the sum is kept and its fraction
        returned. If neither does, the configuration goes back to ``saved`` and None is
        returned (the frame stops there). The task's error and distances are those of the
        configuration left."""
        configuration = self.configuration
        self.backtracked += 1
        for fraction in _BACKTRACK:
            configuration.update(saved + fraction * velocity)
            self.task.compute_error(self._mink_configuration)
            if float(np.dot(self.task.distances, self.task.distances)) <= before:
                return fraction
        configuration.update(saved)
        self.task.compute_error(self._mink_configuration)
        return None

    def _iterate_mink(self, limit: int) -> tuple[float, int]:
        """:meth:`_iterate` through ``mink.solve_ik``."""
        coupled, configuration = self.configuration, self._mink_configuration
        distances = self.task.distances
        error = math.inf
        iterations = stalled = 0
        while iterations < limit:
            velocity = self._step()
            if iterations == 0:
                start = distances.tolist()  # the errors at the start of the frame
                error, total = max(start), sum(start)
                if error <= self.tolerance:
                    break  # already there: the step is not taken
            if velocity is None:
                break
            step = float(np.abs(velocity).max())
            if not math.isfinite(step):
                break
            before = sum(v * v for v in distances.tolist())
            saved = configuration.data.qpos.copy()
            coupled.integrate(velocity)
            iterations += 1
            self.task.compute_error(configuration)
            now = distances.tolist()
            if sum(v * v for v in now) > before * _RISE:
                accepted = self._backtrack(saved, velocity, before)
                now = distances.tolist()
                if accepted is None:
                    error = max(now)
                    break
            error, previous, total = max(now), total, sum(now)
            if error <= self.tolerance or step < self.step_tolerance:
                break
            # no progress either way (an overshooting step that raises it is not a stall)
            stalled = (
                stalled + 1 if abs(previous - total) < (1 - self.stall_ratio) * previous else 0
            )
            if stalled >= self.stall_steps:
                break
        return error, iterations

    def solve_many(self, targets_palm: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Solve frames (T, k, 3) in order, each warm-started from the previous one.
        Returns (q (T, n), residual (T,) [m])."""
        targets = np.asarray(targets_palm, dtype=float)
        if targets.ndim != 3:
            raise InputError(
                f"{self.hand.name} fingertip targets: expected shape (T, {len(self.keys)}, 3), "
                f"got {targets.shape}"
            )
        q = np.empty((targets.shape[0], self.hand.n))
        residual = np.empty(targets.shape[0])
        for t in range(targets.shape[0]):
            q[t], residual[t] = self.solve(targets[t])
        return q, residual


class FingertipMapping(Mapping):
    """Fingertip mapping master -> slave, any two hands (see the module docstring).

    Options (:class:`~retarget.mappings.options.FingertipOptions`): ``scale`` (default
    :func:`~retarget.mappings.fingertip_pairs.pair_scale`: the slave's ``[fingertip] scale``
    for a human master), ``rotation_rpy`` (master palm frame -> slave palm frame, default from
    the descriptors, identity by convention), ``fingers`` (master fingertip key -> slave
    fingertip key, default
    :func:`~retarget.mappings.fingertip_pairs.correspondence`), and the IK options
    (:class:`~retarget.mappings.options.FingertipIKOptions`: ``max_iterations``, ...).

    :meth:`map` takes master joint values, :meth:`map_keypoints` tracked keypoints (a human
    master), :meth:`map_tips` master fingertip positions; all warm-start from the previous
    frame. A hand onto itself or its mirror (:attr:`identity` not None) maps joint values
    exactly: the master's own joints put every fingertip on its target.
    """

    method = "fingertip"

    def __init__(
        self, master: Hand, slave: Hand, options: FingertipOptions | None = None, **keywords: Any
    ) -> None:
        super().__init__(master, slave)
        self.options = opts = resolve_options(FingertipOptions, options, keywords, self.method)
        correspondence = fingertip_pairs.correspondence(master, slave, opts.fingers)
        #: master fingertip keys (rows of :meth:`map_tips`) and the slave keys they drive
        self.fingers: tuple[str, ...] = tuple(correspondence)
        self.tips: tuple[str, ...] = tuple(correspondence.values())
        scale = opts.scale
        if scale is None:
            scale = fingertip_pairs.pair_scale(master, slave)
        self.scale = float(scale)
        rotation = fingertip_pairs.pair_rotation(master, slave, opts.rotation_rpy)
        if not np.all(np.isfinite(rotation)):
            raise MappingError(
                f"fingertip rotation_rpy must be 3 finite angles [rad], got {opts.rotation_rpy!r}"
            )
        self.R_human_robot = rotation
        self._gain = self.scale * rotation
        self._gain_T = self._gain.T.copy()
        #: slave joint i = master joint ``identity[i]`` for a hand to itself or its mirror
        #: (exact: see :mod:`retarget.mappings.fingertip_pairs`), else None
        self.identity = fingertip_pairs.identity_order(master, slave, correspondence, self._gain)
        self._master_kin = HandKinematics(master)
        self._slave_kin = HandKinematics(slave)
        self.ik = FingertipIK(slave, self.tips, opts.ik_options())
        # the master's fingertips of one frame from its MuJoCo twin (its own data)
        twin = mujoco_twin(master)
        self._master_twin, self._master_model = twin, twin.model
        self._master_data = mujoco.MjData(twin.model)
        self._master_bodies = np.array(
            [twin.body(master.fingertip_frames[f]) for f in self.fingers]
        )
        self._master_palm = twin.body(self._master_kin.palm_frame)
        self._master_shape = (master.n,)
        self._master_plain = bool(
            np.array_equal(twin.actuated_qpos, np.arange(twin.model.nq))
            and not twin.mimic_qpos.size
        )
        self._one_shape = (len(self.fingers), 3)
        self._batch_shape = (1, len(self.fingers), 3)
        human = all(f in FINGERTIPS for f in self.fingers)
        human = human and fingertip_pairs.hand_size(master) == 1.0
        #: keypoint rows of :attr:`fingers` (None: the master is not the human model)
        self._keypoint_rows = (
            np.array([FINGERTIPS[f] for f in self.fingers], dtype=int) if human else None
        )
        self._pinch = self._pinch_rows(opts.pinch)
        self.pinch_mm = pinch_threshold_mm(slave)
        if self.pinch_mm <= 0:
            self._pinch = None
        self._pinch_others = [int(i) for i in self._pinch[1]] if self._pinch else []
        #: one frame by :meth:`FingertipIK.solve_lean` (no pinch, a lean IK, actuated joints
        #: = the twin's qpos within the hand's limits, no restarts)
        self._lean_one = (
            self._pinch is None and self.ik._lean and self.ik._permuted and not self.ik.restarts
        )
        self._lean_order = None if self.ik._plain else self.ik._actuated
        self._gain_world = self._gain_T @ self.ik._R_palm_world

    def _pinch_rows(self, pinch: bool | None) -> tuple[int, NDArray[np.int_]] | None:
        """(thumb row, the other rows) of :attr:`fingers` for the pinch, or None (off). By
        default on where the slave can oppose and the IK avoids self-collision (the tips
        close to contact, not through each other)."""
        if pinch is False or "thumb" not in self.fingers or len(self.fingers) < 2:
            return None
        if pinch is None:
            geometry = contact_geometry(self.slave)
            if self.ik.collision is None or not geometry.can_oppose:
                return None
        thumb = self.fingers.index("thumb")
        others = np.array([i for i in range(len(self.fingers)) if i != thumb], dtype=int)
        return thumb, others

    @property
    def pinches(self) -> bool:
        """True when the master's pinches close the slave's tips (option ``pinch``)."""
        return self._pinch is not None

    def _tip_errors(self, q: FloatArray, targets: FloatArray) -> FloatArray:
        """The largest fingertip distance [m] per frame of slave poses (T, n) to targets
        (T, k, 3) in the palm frame."""
        reached = self._slave_kin.tip_positions(
            np.clip(q, self.slave.lower, self.slave.upper), self.tips
        )
        return np.asarray(np.linalg.norm(reached - targets, axis=-1).max(axis=-1))

    def pinch_weights(self, human_tips: FloatArray) -> tuple[FloatArray, NDArray[np.int_]]:
        """(pinch weight (T,) in [0, 1], the row of the finger the thumb pinches (T,)) for
        master fingertips (T, k, 3): the weight is 1 where the master's thumb tip is within
        ``pinch_mm`` of its nearest finger tip, 0 beyond ``1.5 * pinch_mm``, linear between
        (all zero without the pinch)."""
        frames = human_tips.shape[0]
        if self._pinch is None:
            return np.zeros(frames), np.zeros(frames, dtype=int)
        thumb, others = self._pinch
        gaps = np.linalg.norm(human_tips[:, others] - human_tips[:, thumb : thumb + 1], axis=2)
        nearest = np.argmin(gaps, axis=1)
        weight = pinch_weight(gaps[np.arange(frames), nearest] * 1e3, self.pinch_mm)
        return weight, others[nearest]

    def _frame_pinch(self, tips: FloatArray) -> tuple[float, int]:
        """:meth:`pinch_weights` of one frame (k, 3) in Python floats: (weight, row)."""
        assert self._pinch is not None
        thumb, others = self._pinch
        rows = tips.tolist()
        tx, ty, tz = rows[thumb]
        best, nearest = math.inf, int(others[0])
        for i in self._pinch_others:
            x, y, z = rows[i]
            gap = math.sqrt((x - tx) * (x - tx) + (y - ty) * (y - ty) + (z - tz) * (z - tz))
            if gap < best:
                best, nearest = gap, i
        close = self.pinch_mm
        release = PINCH_RELEASE * close
        weight = (release - best * 1e3) / (release - close)
        return min(max(weight, 0.0), 1.0), nearest

    def pinched_target(self, targets: FloatArray, weight: float, finger: int) -> FloatArray:
        """One frame's targets (k, 3) with the thumb's and ``finger``'s drawn, by ``weight``,
        toward the midpoint of where the two robot tips are now (the IK's current pose): a
        full pinch puts both targets there, so the tips close onto each other (whatever the
        hand can reach of the human's targets) until the self-collision limit holds them at
        contact."""
        assert self._pinch is not None
        thumb = self._pinch[0]
        current = self.ik.current_tips()
        middle = 0.5 * (current[thumb] + current[finger])
        out = targets.copy()
        out[thumb] += weight * (middle - out[thumb])
        out[finger] += weight * (middle - out[finger])
        return out

    def _frame_tips(self, q: FloatArray) -> FloatArray | None:
        """The master's fingertips (k, 3) [m, palm frame] of one frame ``q`` (n,) float64 by
        the master's MuJoCo twin (``mj_kinematics``: the same placements as Pinocchio's, to
        rounding), or None when ``q`` is not finite (:meth:`human_tips` then names it)."""
        if not math.isfinite(q.dot(q)):
            return None
        data = self._master_data
        if self._master_plain:
            data.qpos[:] = q
        else:
            self._master_twin.qpos(q, out=data.qpos)
        mujoco.mj_kinematics(self._master_model, data)
        palm = self._master_palm
        tips = data.xpos.take(self._master_bodies, axis=0)
        tips -= data.xpos[palm]
        return np.asarray(tips @ data.xmat[palm].reshape(3, 3))

    def human_tips(self, q_master: ArrayLike) -> FloatArray:
        """The master's fingertips (order :attr:`fingers`) in its palm frame [m], (k, 3) or
        (T, k, 3), from its forward kinematics (any master hand, robot or human)."""
        return self._master_kin.tip_positions(self.master.check_frames(q_master), self.fingers)

    def targets(self, human_tips: ArrayLike) -> FloatArray:
        """Robot palm-frame targets ``scale * R_human_robot @ p`` [m], same shape as the input."""
        return np.asarray(human_tips, dtype=float) @ self._gain.T

    def map_tips(self, human_tips: ArrayLike) -> MappingResult:
        """Map master fingertip positions (k, 3) or (T, k, 3) [m, the master's palm (hand)
        frame, rows in :attr:`fingers` order]; residual per frame in metres."""
        tips = human_tips
        if type(tips) is np.ndarray and tips.dtype == np.float64:
            flat = tips.ravel()
            if math.isfinite(flat.dot(flat)):  # every value finite (huge ones: checked below)
                if tips.shape == self._one_shape:
                    return self._map_one(tips)
                if tips.shape == self._batch_shape:  # one frame of a batch: the live loop's
                    return self._map_one(tips[0], batch=True)
        tips = np.asarray(human_tips, dtype=float)
        k = len(self.fingers)
        if tips.ndim not in (2, 3) or tips.shape[-2:] != (k, 3):
            raise InputError(
                f"master fingertips: expected ({k}, 3) or (T, {k}, 3) for "
                f"{', '.join(self.fingers)}, got shape {tips.shape}"
            )
        if not np.isfinite(tips).all():
            raise InputError("master fingertips: non-finite value (NaN or Inf)")
        lower, upper = self.slave.lower, self.slave.upper
        if tips.ndim == 2:
            return self._map_one(tips)
        goals = self.targets(tips)
        weights, fingers = self.pinch_weights(tips)
        if not weights.any():
            q, residual = self.ik.solve_many(goals)
        else:  # frame by frame: a pinch closes onto where the robot's tips are
            q = np.empty((goals.shape[0], self.slave.n))
            residual = np.empty(goals.shape[0])
            for t in range(goals.shape[0]):
                goal = goals[t]
                if weights[t] > 0:
                    goal = self.pinched_target(goal, float(weights[t]), int(fingers[t]))
                q[t], residual[t] = self.ik.solve_checked(np.ascontiguousarray(goal))
            moved = np.flatnonzero(weights > 0)  # the residual is to the unpinched targets
            residual[moved] = self._tip_errors(q[moved], goals[moved])
        # the QP keeps joints within limits up to its own tolerance: only count real clamps
        slight = ((q < lower) & (q >= lower - _LIMIT_SLACK)) | (
            (q > upper) & (q <= upper + _LIMIT_SLACK)
        )
        q[slight] = np.clip(q, lower, upper)[slight]
        q, clamped, frames = clamp_counts(q, lower, upper)
        return MappingResult(q=q, clamped=clamped, clamped_frames=frames, residual=residual)

    def _map_one(self, tips: FloatArray, batch: bool = False) -> MappingResult:
        """One frame of finite master fingertips (k, 3) [m]; ``batch``: the result as a
        recording of one frame (q (1, n))."""
        if self._lean_one:
            ik = self.ik
            res = ik.solve_lean(tips, self._gain_world)
            order = self._lean_order
            q1 = ik._data_qpos.copy() if order is None else ik._data_qpos.take(order)
            return MappingResult(
                q=q1[None] if batch else q1, clamped=0, clamped_frames=0, residual=np.array([res])
            )
        ik = self.ik
        if self._pinch is None:
            q1, res = ik.solve_mapped(tips, self._gain_world)
            if not ik._permuted:  # the twin's joint ranges are not the hand's limits
                q1 = np.minimum(np.maximum(q1, self.slave.lower), self.slave.upper)
        else:
            goal = tips @ self._gain_T
            pinched = goal
            weight, finger = self._frame_pinch(tips)
            if weight > 0:
                pinched = self.pinched_target(goal, weight, finger)
            q1, res = ik.solve_checked(pinched)
            if not ik._permuted:
                q1 = np.minimum(np.maximum(q1, self.slave.lower), self.slave.upper)
            if pinched is not goal:  # the residual is to the unpinched targets
                if ik._permuted:  # q1 is the IK's pose, within the hand's limits
                    res = ik.tip_distance(goal)
                else:
                    res = float(self._tip_errors(q1[None], goal[None])[0])
        if batch:
            q1 = q1[None]
        return MappingResult(q=q1, clamped=0, clamped_frames=0, residual=np.array([res]))

    def map(self, q_master: ArrayLike) -> MappingResult:
        """Map master joint values (n_master,) or (T, n_master), or 21 MediaPipe keypoints per
        frame, (21, 3) or (T, 21, 3) [m] (see :meth:`map_keypoints`). A hand onto itself or
        its mirror (:attr:`identity`) returns the master's joint values, the exact solution
        (every fingertip on its target, residual 0)."""
        if (
            self.identity is None
            and type(q_master) is np.ndarray
            and q_master.shape == self._master_shape
            and q_master.dtype == np.float64
        ):  # one frame, as the live loop sends it
            tips = self._frame_tips(q_master)
            if tips is not None:
                return self._map_one(tips)
        arr = np.asarray(q_master)
        if arr.ndim in (2, 3) and arr.shape[-2:] == (21, 3) and self.master.n != 21:
            return self.map_keypoints(arr)
        if self.identity is not None:
            q = self.master.check_frames(q_master)[..., self.identity]
            q, clamped, frames = clamp_counts(q, self.slave.lower, self.slave.upper)
            residual = np.zeros(q.shape[0] if q.ndim == 2 else 1)
            return MappingResult(q=q, clamped=clamped, clamped_frames=frames, residual=residual)
        return self.map_tips(self.human_tips(q_master))

    def map_keypoints(
        self,
        keypoints: ArrayLike,
        layout: str | KeypointLayout = "mediapipe",
        side: str | None = None,
    ) -> MappingResult:
        """Map tracked keypoints per frame, (k, 3) or (T, k, 3) [m] in ``layout``
        (:mod:`retarget.mappings.keypoint_layouts`), directly through their fingertips (no
        joint fit); the hand frame is built from the keypoints with the master hand's side
        (``side``, when given, must be it)."""
        own = self.check_keypoint_side(side)
        self._check_keypoint_master()
        rows = self._keypoint_rows
        if (
            rows is not None
            and layout == "mediapipe"
            and type(keypoints) is np.ndarray
            and keypoints.dtype == np.float64
            and keypoints.shape[-2:] == (21, 3)
            and keypoints.ndim in (2, 3)
            and keypoints.size == 63
        ):  # one frame, as a live loop sends them: the hand frame from Python floats
            tips = frame_fingertips(keypoints.reshape(21, 3), rows, own)
            if tips is not None:  # finite (k, 3): map_tips' checks hold
                return self._map_one(tips, batch=keypoints.ndim == 3)
        points = to_mediapipe(keypoints, layout)
        return self.map_tips(fingertips(points, self.fingers, side=own))

    def _check_keypoint_master(self) -> None:
        if self._keypoint_rows is None:
            raise MappingError(
                f"keypoints are the fingertips of a human hand; the master {self.master.name!r} "
                "is not the human model; map keypoints from human or human_left"
            )

    def keypoint_tips(self, keypoints: ArrayLike, side: str) -> FloatArray:
        """The master fingertips (rows :attr:`fingers`) of MediaPipe-order keypoints (21, 3)
        or (T, 21, 3) [m] of a ``side`` hand, in the hand frame: what :meth:`map_tips`
        takes (:class:`MappingError` when the master is not the human model)."""
        self._check_keypoint_master()
        return fingertips(keypoints, self.fingers, side=side)

    def reset(self) -> None:
        """Start the next frame from the slave's origin again."""
        super().reset()
        self.ik.reset()
