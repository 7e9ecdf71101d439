"""The mink pieces of the fingertip IK: one stacked task for all fingertips, a joint
regularisation task, a joint box limit and a configuration that keeps coupled joints exact.

mink's generic path builds one :class:`mink.FrameTask` per fingertip (a 6-D SE(3) error, its
log Jacobian, a vstack per task), checks every limit through ``mj_differentiatePos`` and
holds mimic joints with MuJoCo equality constraints (``mj_makeConstraint`` on every update).
For position-only fingertip targets on a hand whose joints are all hinges or slides
(``qpos`` and the tangent space coincide), the same quadratic program is assembled here from
preallocated arrays:

- :class:`FingertipTask`: the k fingertip positions stacked in one 3k-row task, error
  ``e = p(q) - p_target`` in the MuJoCo world frame [m], Jacobian from ``mujoco.mj_jacBody``
  (translational rows only), an optional Huber weighting of each fingertip (least squares
  within ``huber_delta`` of its target, linear beyond, so one unreachable fingertip does not
  drag the others: iteratively reweighted least squares).
- :class:`JointRegularizationTask`: ``cost * (q - q_ref)`` over the independent joints, where
  ``q_ref`` blends the hand's origin (posture cost) and the previous frame's solution
  (smoothing cost), its weight faded by the fingertip distances (:meth:`~JointRegularizationTask.fade`).
- :class:`JointBoxLimit`: ``lower <= q + dq <= upper`` (and ``|dq| <= max_step``) as constant
  rows ``G`` and a right-hand side ``h`` updated in place; a mimic follower's range becomes
  rows on its leader.
- :class:`SelfCollisionLimit`: self-collision avoidance between the hand's collision geoms
  (:mod:`retarget.model.contact`: links joined by a joint or touching at the origin pose
  skipped), mink's ``CollisionAvoidanceLimit`` form ``-(d dist/dq) dq <= gain (dist -
  clearance)`` for every pair closer than a detection distance, with MuJoCo's collision
  detection (``mj_collision``, one call for all pairs) and the rows folded by the coupling.
- :class:`CoupledConfiguration`: a :class:`mink.Configuration` (used through its public API)
  and the :class:`Coupling` applied to it on every update: mimic followers set from their
  leaders (``q_f = gain * q_l + offset``), frozen joints (those that move the palm itself) held
  at fixed values, everything clipped to the joint limits. It is built on the twin's
  kinematic model (:attr:`retarget.model.twin.MujocoTwin.ik_model`, no equality constraints:
  the coupling is exact instead), so mink's ``update`` runs only ``mj_kinematics`` +
  ``mj_comPos``.

Coupled joints are eliminated rather than constrained: the tasks' Jacobians are taken with
respect to the independent joints (a follower's column is folded into its leader's with the
chain rule, frozen and follower columns are zero), so ``mink.solve_ik`` needs no equality
constraints and a follower's own step is overwritten by the exact coupling in ``update``.

:class:`DirectQP` assembles exactly the QP ``mink.solve_ik`` builds from these pieces
(``H = W^T W + (damping + mu) I``, ``c = -W^T e``, ``G dq <= h``) into preallocated arrays and
solves it with MuJoCo's ``mju_boxQP`` when the joint box is its only constraint, else with
daqp (simple bounds for the joint box), skipping the per-call list stacking and the qpsolvers
problem and solution objects: the same step (the QP is strictly convex: one optimum) at a
fraction of the cost.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from ctypes import c_int

import daqp
import mink
import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.errors import MappingError
from retarget.model.contact import ContactQuery

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int_]
_NO_BOUND = 1e20  # a side of a constraint that never binds


class Coupling:
    """Which joints of a MuJoCo model are independent, mimic followers, or frozen.

    All indices are ``qpos`` = DOF addresses (hinge and slide joints only). ``followers[i]``
    follows ``leaders[i]`` as ``q_f = gains[i] * q_l + offsets[i]``; ``frozen`` joints are
    held at ``frozen_values``. ``fold`` (nv, nv) maps a Jacobian with respect to every joint to
    one with respect to the independent joints: ``J_independent = J @ fold``.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        followers: ArrayLike = (),
        leaders: ArrayLike = (),
        gains: ArrayLike = (),
        offsets: ArrayLike = (),
        frozen: ArrayLike = (),
        frozen_values: ArrayLike = (),
    ) -> None:
        types = set(int(t) for t in model.jnt_type)
        allowed = {int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)}
        if model.nq != model.nv or not types <= allowed:
            raise MappingError(
                "fingertip IK: the MuJoCo model must have hinge and slide joints only "
                f"(nq == nv), got nq={model.nq}, nv={model.nv}, joint types {sorted(types)}"
            )
        nv = int(model.nv)
        self.nv = nv
        self.followers: IntArray = np.asarray(followers, dtype=int).reshape(-1)
        self.leaders: IntArray = np.asarray(leaders, dtype=int).reshape(-1)
        self.gains: FloatArray = np.asarray(gains, dtype=float).reshape(-1)
        self.offsets: FloatArray = np.asarray(offsets, dtype=float).reshape(-1)
        self.frozen: IntArray = np.asarray(frozen, dtype=int).reshape(-1)
        self.frozen_values: FloatArray = np.asarray(frozen_values, dtype=float).reshape(-1)
        if (
            not (self.followers.size == self.leaders.size == self.gains.size == self.offsets.size)
            or self.frozen.size != self.frozen_values.size
        ):
            raise MappingError("fingertip IK: coupling arrays of different lengths")
        dependent = set(self.followers.tolist()) | set(self.frozen.tolist())
        if dependent & set(self.leaders.tolist()):
            raise MappingError("fingertip IK: a mimic leader is itself coupled or frozen")
        self.independent: IntArray = np.array(
            [i for i in range(nv) if i not in dependent], dtype=int
        )
        fold = np.eye(nv)
        fold[self.frozen, self.frozen] = 0.0
        fold[self.followers, self.followers] = 0.0
        fold[self.followers, self.leaders] += self.gains
        self.fold: FloatArray = fold
        self.lower: FloatArray = np.array(model.jnt_range[:, 0], dtype=float)
        self.upper: FloatArray = np.array(model.jnt_range[:, 1], dtype=float)
        unlimited = ~np.asarray(model.jnt_limited, dtype=bool)
        self.lower[unlimited] = -np.inf
        self.upper[unlimited] = np.inf
        # jnt i has qpos address jnt_qposadr[i]: reorder the ranges by address
        address = np.asarray(model.jnt_qposadr, dtype=int)
        self.lower[address] = self.lower.copy()
        self.upper[address] = self.upper.copy()
        # A follower whose own limits exclude the middle of what its mimic law gives over the
        # leader's range (PR2's r_gripper_r_parallel_root_joint: multiplier -1, limits
        # [0, 0.548]) has limits that contradict the coupling; it takes the law's image of
        # the leader's range instead, so it never holds the leader back.
        for f, leader, gain, offset in zip(self.followers, self.leaders, self.gains, self.offsets):
            ends = gain * np.array([self.lower[leader], self.upper[leader]]) + offset
            middle = float(np.mean(ends))
            if np.isfinite(middle) and not self.lower[f] <= middle <= self.upper[f]:
                self.lower[f], self.upper[f] = float(ends.min()), float(ends.max())

    def apply(self, qpos: FloatArray) -> None:
        """In place: clip to the limits, then set followers and frozen joints."""
        np.minimum(qpos, self.upper, out=qpos)
        np.maximum(qpos, self.lower, out=qpos)
        if self.followers.size:
            qpos[self.followers] = np.clip(
                qpos[self.leaders] * self.gains + self.offsets,
                self.lower[self.followers],
                self.upper[self.followers],
            )
        if self.frozen.size:
            qpos[self.frozen] = self.frozen_values


class CoupledConfiguration:
    """A :class:`mink.Configuration` whose ``qpos`` keeps the :class:`Coupling` exact.

    :attr:`mink` is the mink configuration itself (hand it to ``mink.solve_ik`` and to tasks);
    :meth:`update` and :meth:`integrate` write ``qpos``, clip it to the limits, apply the
    coupling and run mink's forward kinematics, so the configuration is always within limits.
    ``model`` should have no equality constraints (the coupling replaces them).
    """

    def __init__(self, model: mujoco.MjModel, coupling: Coupling, q: ArrayLike) -> None:
        self.coupling = coupling
        qpos = np.array(q, dtype=float)
        coupling.apply(qpos)
        self.mink = mink.Configuration(model, qpos)
        # mink's update is mj_kinematics + mj_comPos (+ mj_makeConstraint with equality
        # constraints, which this model has none of): called directly on the hot path
        self._direct = int(model.neq) == 0
        self._model, self._data = model, self.mink.data
        self._qpos = self.mink.data.qpos

    @property
    def model(self) -> mujoco.MjModel:
        """The MuJoCo model."""
        return self.mink.model

    @property
    def data(self) -> mujoco.MjData:
        """The MuJoCo data (``qpos`` and the kinematics at it)."""
        return self.mink.data

    def update(self, q: ArrayLike | None = None) -> None:
        """Set ``qpos`` (optional), make it consistent, and run forward kinematics."""
        qpos = self.mink.data.qpos
        if q is not None:
            qpos[:] = q
        self.coupling.apply(qpos)
        self.mink.update()

    def integrate(self, velocity: FloatArray) -> None:
        """``qpos += velocity`` (hinge and slide joints, one unit of time), then :meth:`update`."""
        qpos = self._qpos
        qpos += velocity
        self.coupling.apply(qpos)
        if self._direct:
            mujoco.mj_kinematics(self._model, self._data)
            mujoco.mj_comPos(self._model, self._data)
        else:
            self.mink.update()


class FingertipTask(mink.Task):
    """Positions of k bodies (the fingertips) toward targets, stacked in one 3k-row task.

    Error ``e = p(q) - p_target`` [m], world frame, rows ``3i:3i+3`` for body ``i``;
    Jacobian ``de/dq`` (3k, nv) with respect to the independent joints (``coupling.fold``).
    ``cost`` [cost]/[m] weights every row; with ``huber_delta`` [m] a fingertip farther than
    that from its target is weighted by ``sqrt(huber_delta / distance)`` (the Gauss-Newton
    weights of a Huber loss on the distance); ``lm_damping`` as in mink (the weighted error's
    squared norm times it, added to the QP's diagonal).
    """

    def __init__(
        self,
        bodies: ArrayLike,
        coupling: Coupling,
        cost: float = 1.0,
        lm_damping: float = 0.0,
        huber_delta: float | None = None,
    ) -> None:
        ids = np.asarray(bodies, dtype=int).reshape(-1)
        k = int(ids.size)
        super().__init__(cost=np.full(3 * k, float(cost)), gain=1.0, lm_damping=lm_damping)
        if huber_delta is not None and not huber_delta > 0:
            raise MappingError(f"huber_delta must be > 0 [m] or None, got {huber_delta!r}")
        self.k = k
        self.bodies: IntArray = ids
        self._body_list = [int(b) for b in self.bodies]
        self.coupling = coupling
        self.huber_delta = huber_delta
        nv = coupling.nv
        self.targets: FloatArray = np.zeros((k, 3))
        self.distances: FloatArray = np.zeros(k)
        self._error = np.zeros(3 * k)
        self._error3 = self._error.reshape(k, 3)
        #: the last computed error (3k,) and Jacobian (3k, nv) (buffers, overwritten)
        self.error: FloatArray = self._error
        self._square = np.zeros((k, 3))
        self._raw = np.zeros((3 * k, nv))
        self._raw_rows = [self._raw[3 * i : 3 * i + 3] for i in range(k)]
        self._folded = not np.array_equal(coupling.fold, np.eye(nv))
        #: the last Jacobian (3k, nv) and weighted Jacobian (buffers, overwritten)
        self.jacobian: FloatArray = np.zeros((3 * k, nv)) if self._folded else self._raw
        self._jacobian = self.jacobian
        self.weighted_jacobian: FloatArray = np.zeros((3 * k, nv))
        self._weighted_jacobian = self.weighted_jacobian
        self._weighted_error = np.zeros(3 * k)
        self._factor = np.ones(k)
        self._row_scale = np.ones(k)
        self._row_scale2 = self._row_scale[:, None]
        self._row_scale3 = self._row_scale[:, None, None]
        self._jacobian3 = self._jacobian.reshape(k, 3, nv)
        self._weighted_jacobian3 = self._weighted_jacobian.reshape(k, 3, nv)
        self._weighted_error3 = self._weighted_error.reshape(k, 3)
        self._bound: tuple[object, FloatArray] | None = None  # (data, data.xpos view)

    def set_targets(self, targets: ArrayLike) -> None:
        """Target positions (k, 3) [m] in the MuJoCo world frame."""
        self.targets[:] = targets

    def _xpos(self, configuration: mink.Configuration) -> FloatArray:
        data = configuration.data
        bound = self._bound
        if bound is None or bound[0] is not data:
            bound = self._bound = (data, data.xpos)
        return bound[1]

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """``p(q) - p_target`` (3k,) [m]; also updates :attr:`distances` (k,) [m]. The
        returned array is the task's buffer (overwritten by the next call)."""
        e3, d, square = self._error3, self.distances, self._square
        np.subtract(self._xpos(configuration).take(self.bodies, axis=0), self.targets, out=e3)
        np.multiply(e3, e3, out=square)
        np.add.reduce(square, axis=1, out=d)
        np.sqrt(d, out=d)
        return self._error

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """``de/dq`` (3k, nv) with respect to the independent joints (translational rows of
        ``mj_jacBody``, world frame, folded by the coupling). The task's buffer."""
        model, data = configuration.model, configuration.data
        for row, body in zip(self._raw_rows, self._body_list):
            mujoco.mj_jacBody(model, data, row, None, body)
        if self._folded:
            np.matmul(self._raw, self.coupling.fold, out=self._jacobian)
        return self._jacobian

    def row_factors(self) -> FloatArray:
        """Per-fingertip weights (k,) at the current :attr:`distances` (before ``cost``): 1,
        or ``sqrt(huber_delta / distance)`` for fingertips beyond ``huber_delta``."""
        f = self._factor
        if self.huber_delta is None:
            return f
        np.maximum(self.distances, self.huber_delta, out=f)
        np.divide(self.huber_delta, f, out=f)
        np.sqrt(f, out=f)
        return f

    def compute_qp_residual(
        self, configuration: mink.Configuration, error_ready: bool = False
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """(weighted Jacobian (3k, nv), weighted error (3k,), LM term) for mink's QP: rows of
        fingertip i times ``cost * factor_i``, error times ``-gain`` too (the task's buffers).
        ``error_ready``: :meth:`compute_error` already ran at ``configuration`` (not again)."""
        if not error_ready:
            self.compute_error(configuration)
        self.compute_jacobian(configuration)
        we = self._weighted_error
        if self.huber_delta is None and self.gain == 1.0 and float(self.cost[0]) == 1.0:
            # unit weights: the Jacobian as it is, the error negated
            np.negative(self._error, out=we)
            mu = self.lm_damping * float(np.dot(we, we)) if self.lm_damping else 0.0
            return self._jacobian, we, mu
        w = self._row_scale
        np.multiply(self.row_factors(), float(self.cost[0]), out=w)
        np.multiply(self._jacobian3, self._row_scale3, out=self._weighted_jacobian3)
        np.multiply(self._error3, self._row_scale2, out=self._weighted_error3)
        if self.gain != 1.0:
            we *= self.gain
        np.negative(we, out=we)
        mu = self.lm_damping * float(we @ we) if self.lm_damping else 0.0
        return self._weighted_jacobian, we, mu

    def compute_qp_objective(self, configuration: mink.Configuration) -> mink.Objective:
        """(H, c) of this task alone (mink uses :meth:`compute_qp_residual`)."""
        wj, we, mu = self.compute_qp_residual(configuration)
        H = wj.T @ wj
        H.flat[:: H.shape[0] + 1] += mu
        return mink.Objective(H, -(we @ wj))


class JointRegularizationTask(mink.Task):
    """``cost * (q - q_ref)`` over the independent joints: a pull toward a reference posture.

    :meth:`set_reference` blends the hand's posture target (weight ``posture_cost``) and the
    previous frame's solution (``smoothing_cost``): ``posture^2 |q - q0|^2 + smoothing^2
    |q - q_prev|^2`` equals ``(posture^2 + smoothing^2) |q - q_ref|^2`` plus a constant.
    Costs in [cost]/[rad] (or /[m] for slide joints).
    """

    def __init__(
        self,
        coupling: Coupling,
        posture: ArrayLike,
        posture_cost: float = 1e-4,
        smoothing_cost: float = 0.0,
        fade_distance: float | None = None,
    ) -> None:
        if posture_cost < 0 or smoothing_cost < 0:
            raise MappingError(
                f"posture_cost and smoothing_cost must be >= 0, got {posture_cost!r}, "
                f"{smoothing_cost!r}"
            )
        index = coupling.independent
        total = float(np.hypot(posture_cost, smoothing_cost))
        super().__init__(cost=np.full(index.size, total), gain=1.0, lm_damping=0.0)
        self.coupling = coupling
        self.index = index
        self.posture: FloatArray = np.array(posture, dtype=float)[index]
        self.posture_cost = float(posture_cost)
        self.smoothing_cost = float(smoothing_cost)
        self._share = smoothing_cost**2 / total**2 if total > 0 else 0.0
        self.reference: FloatArray = self.posture.copy()
        self._all = bool(np.array_equal(index, np.arange(coupling.nv)))
        self._posture_part = (1.0 - self._share) * self.posture
        self._jacobian = np.zeros((index.size, coupling.nv))
        self._jacobian[np.arange(index.size), index] = 1.0
        self._error = np.zeros(index.size)
        self._weighted_jacobian = self._jacobian * total
        self._total = total
        self._active = self.posture_cost  # the cost in use (posture alone until a previous)
        self.fade_distance = fade_distance
        #: factor in [0, 1] on the squared costs (set by :meth:`fade`)
        self.scale = 1.0
        self._weighted_error = np.zeros(index.size)

    @property
    def weight(self) -> float:
        """The current squared cost per joint (the QP's diagonal term): ``cost^2 * scale``,
        cost = ``hypot(posture_cost, smoothing_cost)`` with a previous frame, else
        ``posture_cost``."""
        return self._active * self._active * self.scale if self.index.size else 0.0

    def fade(self, distances: Sequence[float]) -> None:
        """Set :attr:`scale` from the fingertip distances [m]: ``min(1, max / fade_distance)``
        (1 without a ``fade_distance``), so the pull vanishes as reachable targets are met."""
        if self.fade_distance is not None:
            ratio = max(distances) / self.fade_distance
            self.scale = ratio if ratio <= 1.0 else 1.0 / ratio

    def set_reference(self, previous: ArrayLike | None) -> None:
        """Reference = the posture, blended with ``previous`` (qpos (nv,)) by the costs; with
        no ``previous`` the posture alone at its own cost."""
        if previous is None or self._share == 0.0:
            self.reference[:] = self.posture
            self._active = self.posture_cost
            return
        self._active = self._total
        prev = np.asarray(previous, dtype=float)
        np.multiply(prev if self._all else prev[self.index], self._share, out=self.reference)
        self.reference += self._posture_part

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """``q - q_ref`` over the independent joints (the task's buffer)."""
        qpos = configuration.data.qpos
        np.subtract(qpos if self._all else qpos[self.index], self.reference, out=self._error)
        return self._error

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """Constant selection rows (independent joints, nv)."""
        return self._jacobian

    def compute_qp_residual(
        self, configuration: mink.Configuration
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """(weighted Jacobian, weighted error, 0) with the costs times ``sqrt(scale)``."""
        cost = self._active * math.sqrt(self.scale)
        np.multiply(self._jacobian, cost, out=self._weighted_jacobian)
        np.multiply(self.compute_error(configuration), -cost, out=self._weighted_error)
        return self._weighted_jacobian, self._weighted_error, 0.0


class JointBoxLimit(mink.Limit):
    """``lower <= q + dq <= upper`` for every limited joint, as ``G dq <= h``.

    Rows for the independent joints and, for each mimic follower, rows on its leader
    (``lower_f <= q_f + gain * dq_l <= upper_f``). ``G`` is constant; ``h`` is updated in
    place. ``gain`` in (0, 1] scales how far one step may go toward a limit (mink's
    ConfigurationLimit uses 0.95); ``max_step`` [rad or m] bounds every joint's step (a trust
    region), None for none. :meth:`bounds` gives the same constraints as simple bounds on
    ``dq`` plus two-sided follower rows ``A`` (what :class:`DirectQP` passes to daqp).
    """

    def __init__(
        self, coupling: Coupling, gain: float = 1.0, max_step: float | None = None
    ) -> None:
        if not 0.0 < gain <= 1.0:
            raise MappingError(f"limit gain must be in (0, 1], got {gain!r}")
        if max_step is not None and not max_step > 0:
            raise MappingError(f"max_step must be > 0 [rad or m] or None, got {max_step!r}")
        c = coupling
        self.coupling = c
        big = 1e20  # an unlimited side: a bound that never binds
        rows, joints = [], []
        for j in c.independent:
            rows.append(np.eye(c.nv)[j])
            joints.append(int(j))
        follower_rows = [np.eye(c.nv)[leader] * g for leader, g in zip(c.leaders, c.gains)]
        rows += follower_rows
        joints += [int(f) for f in c.followers]
        self.joints: IntArray = np.array(joints, dtype=int)
        m = len(rows)
        self.G: FloatArray = (
            np.vstack([np.array(rows), -np.array(rows)]) if m else np.zeros((0, c.nv))
        )
        self._upper = np.minimum(c.upper[self.joints], big)
        self._lower = np.maximum(c.lower[self.joints], -big)
        self.h: FloatArray = np.zeros(2 * m)
        self.gain = float(gain)
        self.max_step = None if max_step is None else float(max_step)
        self.m = m
        # direct path: simple bounds on every dq (dead joints unbounded: their H row is the
        # damping alone, so their step is zero), then one two-sided row per follower
        nv = c.nv
        self._joint_upper = np.full(nv, big)
        self._joint_lower = np.full(nv, -big)
        self._joint_upper[c.independent] = np.minimum(c.upper[c.independent], big)
        self._joint_lower[c.independent] = np.maximum(c.lower[c.independent], -big)
        self.A: FloatArray = np.array(follower_rows) if follower_rows else np.zeros((0, nv))
        self._follower_upper = np.minimum(c.upper[c.followers], big)
        self._follower_lower = np.maximum(c.lower[c.followers], -big)
        self._bu = np.zeros(nv + c.followers.size)
        self._bl = np.zeros(nv + c.followers.size)
        self._bu_joints = self._bu[:nv]
        self._bl_joints = self._bl[:nv]

    def compute_qp_inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> mink.Constraint:
        """``G dq <= h`` at the current configuration (``dt`` unused: positions)."""
        del dt
        if self.m == 0:
            return mink.Constraint()
        q = configuration.data.qpos[self.joints]
        h, m = self.h, self.m
        np.subtract(self._upper, q, out=h[:m])
        np.subtract(q, self._lower, out=h[m:])
        np.maximum(h, 0.0, out=h)
        if self.gain != 1.0:
            h *= self.gain
        if self.max_step is not None:
            np.minimum(h, self.max_step, out=h)
        return mink.Constraint(G=self.G, h=h)

    def bounds(self, configuration: mink.Configuration) -> tuple[FloatArray, FloatArray]:
        """(upper, lower) for daqp: ``lower[:nv] <= dq <= upper[:nv]`` and
        ``lower[nv:] <= A dq <= upper[nv:]``; the arrays are the limit's buffers."""
        qpos = configuration.data.qpos  # within the limits (CoupledConfiguration clips)
        bu, bl, nv = self._bu, self._bl, self.coupling.nv
        np.subtract(self._joint_upper, qpos, out=bu[:nv])
        np.subtract(self._joint_lower, qpos, out=bl[:nv])
        if nv < bu.size:
            f = self.coupling.followers
            np.subtract(self._follower_upper, qpos[f], out=bu[nv:])
            np.subtract(self._follower_lower, qpos[f], out=bl[nv:])
        if self.gain != 1.0:
            bu *= self.gain
            bl *= self.gain
        if self.max_step is not None:
            np.minimum(self._bu_joints, self.max_step, out=self._bu_joints)
            np.maximum(self._bl_joints, -self.max_step, out=self._bl_joints)
        return bu, bl


class SelfCollisionLimit(mink.Limit):
    """Self-collision avoidance as ``G dq <= h`` (mink's ``CollisionAvoidanceLimit`` form).

    For every measured link pair (``contacts``: a
    :class:`~retarget.model.contact.ContactQuery`, e.g. a hand's
    :class:`~retarget.model.contact.HandContacts`, whose margin is the detection distance
    [m]) closer than the detection distance, one row: with its signed surface distance
    ``d`` and distance Jacobian ``n . (J(p2) - J(p1))`` (folded by the coupling),
    ``-(dd/dq) dq <= gain * max(d - clearance, 0)`` per step ``dq`` (mink's
    ``CollisionAvoidanceLimit`` divides this bound by ``dt``, which makes it a hundred times
    looser at ``dt = 0.01`` s; here it does not depend on ``dt``): a pair approaches by at most
    ``gain`` of its remaining gap beyond ``clearance`` [m] per step, and one already closer
    does not come closer (the zero step always satisfies the limit, so the QP keeps a
    solution; frames warm-start from a clear pose). Pairs farther apart give no row (:meth:`compute_qp_inequalities` is then
    inactive). :meth:`rows` gives the same constraints as ``lower <= A dq`` for daqp.

    Collision detection is the costly part (``mj_collision`` and the Jacobians), so it
    runs again only once some independent joint has moved more than ``reuse`` [rad or m]
    from where it last ran (0.15: one and a half IK trust-region steps; not a multiple of
    it, so rounding never decides whether to detect); until then the detected
    pairs' distances are carried forward by their Jacobians (``d + A dq``). A pair farther
    than the detection distance at the last detection is not watched meanwhile: the
    clearance and the slow approach (``gain``) leave room for that, and the contact
    measures check the result. ``reuse=0`` detects at every step.
    """

    def __init__(
        self,
        contacts: ContactQuery,
        coupling: Coupling,
        gain: float = 0.5,
        clearance: float = 1e-3,
        reuse: float = 0.15,
    ) -> None:
        if not 0.0 < gain <= 1.0:
            raise MappingError(f"collision limit gain must be in (0, 1], got {gain!r}")
        if not clearance >= 0 or not reuse >= 0:
            raise MappingError(
                f"collision clearance and reuse must be >= 0, got {clearance!r}, {reuse!r}"
            )
        self.contacts = contacts
        contacts.prepare_rows()  # the compiled rows loaded now, not at the first frame
        self.coupling = coupling
        self.gain = float(gain)
        self.clearance = float(clearance)
        self.reuse = float(reuse)
        self._folded = not np.array_equal(coupling.fold, np.eye(coupling.nv))
        #: signed distances [m] of the rows of the last call (k,)
        self.distances: FloatArray = np.zeros(0)
        #: collision detections run (each call without a reuse)
        self.detections = 0
        self._at: FloatArray | None = None  # qpos of the last detection
        #: (A, lower) of the last call and the qpos it was made at
        self.last: tuple[FloatArray, FloatArray] = (np.zeros((0, coupling.nv)), np.zeros(0))
        self.last_qpos: FloatArray = np.zeros(coupling.nv)
        self._dist = np.zeros(0)
        self._A = np.zeros((0, coupling.nv))
        self._moved = np.zeros(coupling.nv)

    def invalidate(self) -> None:
        """Detect again at the next call (after a jump of the configuration)."""
        self._at = None

    def settle(self, configuration: mink.Configuration, moved: float = 0.05) -> float:
        """The smallest signed distance [m] of the watched pairs at the end of a frame (inf:
        none within the detection distance): detected afresh when some joint has moved
        more than ``moved`` [rad or m] since the last detection (the rows are then those
        of the next frame's first step), else carried forward by the Jacobians."""
        at = self._at
        if at is None or float(np.abs(configuration.data.qpos - at).max()) > moved:
            self._at = None
        self.rows(configuration)
        return float(self.distances.min()) if self.distances.size else math.inf

    def settle_carried(self, configuration: mink.Configuration, carried: FloatArray) -> float:
        """:meth:`settle` where no detection is due (no joint moved more than ``moved``
        since the last) and the watched pairs' distances carried to ``configuration``
        (``d + A (q - at)``, as :meth:`rows` computes them) are ``carried`` [m]: the same
        state and result without computing them again."""
        dist = carried.copy() if self._dist.size else self._dist
        self._keep(self._A, dist, configuration.data.qpos)
        return float(dist.min()) if dist.size else math.inf

    def rows(self, configuration: mink.Configuration) -> tuple[FloatArray, FloatArray]:
        """(A (k, nv), lower (k,)) at the current configuration: ``A dq >= lower`` is the
        limit (one unit of time)."""
        qpos = configuration.data.qpos
        at = self._at
        moved = self._moved
        if at is not None:
            np.subtract(qpos, at, out=moved)
        if at is not None and max(map(abs, moved.tolist())) <= self.reuse:
            A = self._A
            dist = self._dist + A @ moved if self._dist.size else self._dist
        else:
            contacts = self.contacts
            contacts.update_qpos(qpos, jacobians=True)
            dist, raw = contacts.rows()
            A = raw @ self.coupling.fold if self._folded and dist.size else raw
            self._at, self._dist, self._A = qpos.copy(), dist, A
            self.detections += 1
        return self._keep(A, dist, qpos)

    def _keep(
        self, A: FloatArray, dist: FloatArray, qpos: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Keep the rows ``A`` and distances ``dist`` at ``qpos`` as the limit's state
        (:attr:`distances`, :attr:`last`, :attr:`last_qpos`); returns ``(A, lower)``."""
        self.distances = dist
        self.last_qpos[:] = qpos
        if not dist.size:
            self.last = (A, dist)
            return A, dist
        # a pair closer than the clearance may not come closer (mink's form: the zero step
        # stays feasible, so the QP always has a solution): -max(gain (d - clearance), 0)
        bound = np.subtract(dist, self.clearance)
        bound *= -self.gain
        np.minimum(bound, 0.0, out=bound)
        self.last = (A, bound)
        return A, bound

    def compute_qp_inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> mink.Constraint:
        """``G dq <= h`` (``G = -A``, ``h = -lower``, ``dt`` unused: the bound is per step);
        inactive with no pair near."""
        del dt
        A, lower = self.rows(configuration)
        if not lower.size:
            return mink.Constraint()
        return mink.Constraint(G=-A, h=-lower)


class DirectQP:
    """The QP ``mink.solve_ik`` builds for ``[task, regularization]`` and ``limit`` (same
    ``H = W^T W + (damping + mu) I``, same ``c``, same constraints), assembled into
    preallocated arrays and solved by daqp (the solver mink would call through qpsolvers)
    without the per-call list stacking and problem objects. ``step`` returns ``dq`` (nv,),
    or None when daqp finds no solution.
    """

    def __init__(
        self,
        task: FingertipTask,
        regularization: JointRegularizationTask,
        limit: JointBoxLimit,
        damping: float,
        collision: SelfCollisionLimit | None = None,
    ) -> None:
        self.task, self.regularization, self.limit = task, regularization, limit
        self.collision = collision
        nv = task.coupling.nv
        self.H: FloatArray = np.zeros((nv, nv))
        self._diagonal = self.H.reshape(-1)[:: nv + 1]
        self.c: FloatArray = np.zeros(nv)
        self._damping = float(damping)
        index = regularization.index
        self._reg_index = index
        self._reg_gradient = np.zeros(index.size)
        self._reg_all = bool(np.array_equal(index, np.arange(nv)))
        self._wjT = task.weighted_jacobian.T
        self._jT = task.jacobian.T
        self._sense = np.zeros(nv + limit.A.shape[0], dtype=c_int)
        # buffers of the box limit's rows plus collision rows (grown on demand)
        self._A_all = np.array(limit.A, dtype=float).reshape(-1, nv)
        self._upper_all = np.zeros(nv + limit.A.shape[0])
        self._lower_all = np.zeros(nv + limit.A.shape[0])
        self._sense_all = np.zeros(nv + limit.A.shape[0], dtype=c_int)
        # box-only steps (no follower or collision rows): MuJoCo's box QP on these buffers
        self._box_only = limit.A.shape[0] == 0
        self._x = np.zeros(nv)
        self._box_scratch = np.zeros(nv * (nv + 7))
        self._box_index = np.zeros(nv, dtype=np.int32)
        #: steps solved by mju_boxQP and by daqp (counters)
        self.box_steps = 0
        self.daqp_steps = 0
        # the lean path (:meth:`_lean_step`): unit fingertip weights, no coupling to fold, the
        # regularization over every joint, a plain joint box with a trust region
        self._lean = (
            task.huber_delta is None
            and task.gain == 1.0
            and bool(np.all(task.cost == 1.0))
            and not task._folded
            and self._reg_all
            and self._box_only
            and limit.gain == 1.0
            and limit.max_step is not None
        )
        self._upper_n = np.zeros(nv)
        self._lower_n = np.zeros(nv)

    def _lean_step(
        self, configuration: mink.Configuration, distances: list[float]
    ) -> FloatArray | None:
        """:meth:`step` with the task's error and ``distances`` [m] current, for the common
        case (see ``_lean`` in ``__init__``): the same H, c and bounds in fewer array calls
        (the LM term from the distances, ``|e|^2 = sum d_i^2``). Mappings take
        ``FingertipIK._iterate_lean`` (or its compiled form) for this case; this per-step
        form is the reference they are tested against, bit for bit."""
        task, reg, limit = self.task, self.regularization, self.limit
        J = task.compute_jacobian(configuration)
        reg.fade(distances)
        weight = reg.weight
        lm = task.lm_damping
        mu = lm * sum(d * d for d in distances) if lm else 0.0
        H, c, jT = self.H, self.c, self._jT
        np.matmul(jT, J, out=H)
        self._diagonal += self._damping + mu + weight
        np.matmul(jT, task.error, out=c)  # J^T e: c = J^T e + weight (q - q_ref)
        qpos = configuration.data.qpos
        g = self._reg_gradient
        if weight:
            np.subtract(qpos, reg.reference, out=g)
            g *= weight
            c += g
        upper, lower, step = self._upper_n, self._lower_n, limit.max_step
        assert step is not None  # a lean step has a trust region
        np.subtract(limit._joint_upper, qpos, out=upper)
        np.minimum(upper, step, out=upper)
        np.subtract(limit._joint_lower, qpos, out=lower)
        np.maximum(lower, -step, out=lower)
        if self.collision is not None:
            rows, low = self.collision.rows(configuration)
            if low.size:
                A, bu, bl, sense = self._with_rows(rows, low, upper, lower)
                return self._daqp(A, bu, bl, sense)
        x = self._x
        x.fill(0.0)
        if mujoco.mju_boxQP(x, self._box_scratch, self._box_index, H, c, lower, upper) >= 0:
            self.box_steps += 1
            return x
        return self._daqp(limit.A, upper, lower, self._sense)

    def _daqp(
        self, A: FloatArray, upper: FloatArray, lower: FloatArray, sense: NDArray[np.intc]
    ) -> FloatArray | None:
        """daqp on the current H, c and these constraints; None without a solution."""
        self.daqp_steps += 1
        solution, _, exitflag, _ = daqp.solve(self.H, self.c, A, upper, lower, sense)
        if exitflag <= 0:
            return None
        return np.asarray(solution)

    def _with_rows(
        self, rows: FloatArray, low: FloatArray, upper: FloatArray, lower: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.intc]]:
        """The box limit's constraints with the collision rows ``low <= rows dq`` appended,
        in buffers reused between steps (grown as needed)."""
        fixed, k = self.limit.A.shape[0], low.size
        need = fixed + k
        if self._A_all.shape[0] < need:
            size = max(need, 2 * self._A_all.shape[0])
            self._A_all = np.zeros((size, self._A_all.shape[1]))
            self._A_all[:fixed] = self.limit.A
            self._upper_all = np.full(upper.size - fixed + size, _NO_BOUND)
            self._lower_all = np.zeros(upper.size - fixed + size)
            self._sense_all = np.zeros(upper.size - fixed + size, dtype=c_int)
        m = upper.size
        A = self._A_all[:need]
        A[fixed:] = rows
        bu, bl = self._upper_all[: m + k], self._lower_all[: m + k]
        bu[:m] = upper
        bu[m:] = _NO_BOUND
        bl[:m] = lower
        bl[m:] = low
        return A, bu, bl, self._sense_all[: m + k]

    def step(
        self,
        configuration: mink.Configuration,
        error_ready: bool = False,
        distances: list[float] | None = None,
    ) -> FloatArray | None:
        """One QP step at ``configuration`` (the task's targets and the regularization's
        reference as set); the task's :attr:`~FingertipTask.distances` are those at
        ``configuration`` afterwards (``error_ready``: they already are, not computed again;
        ``distances``: they already are, and here they are as a list).

        A step whose only constraints are the joint box (no mimic follower rows, no collision
        rows near) is solved by MuJoCo's ``mju_boxQP`` (projected Newton on the free joints,
        Cholesky; the unique optimum of this strictly convex QP, equal to daqp's within about
        1e-10 and about 9x cheaper to call); any other by daqp. Returns ``dq`` (nv,), a
        buffer overwritten by the next step, or None when no solution is found."""
        task = self.task
        if self._lean and distances is not None:
            return self._lean_step(configuration, distances)
        wj, we, mu = task.compute_qp_residual(configuration, error_ready or distances is not None)
        H, c, reg = self.H, self.c, self.regularization
        reg.fade(task.distances.tolist())
        wjT = self._jT if wj is self.task.jacobian else self._wjT
        np.matmul(wjT, wj, out=H)
        np.matmul(wjT, we, out=c)  # c = -W^T e_w, negated below
        weight = reg.weight
        if not weight:
            self._diagonal += self._damping + mu
            np.negative(c, out=c)
        elif self._reg_all:
            self._diagonal += self._damping + mu + weight
            g = self._reg_gradient
            np.multiply(reg.compute_error(configuration), weight, out=g)
            np.subtract(g, c, out=c)
        else:
            self._diagonal += self._damping + mu
            self._diagonal[self._reg_index] += weight
            np.negative(c, out=c)
            g = self._reg_gradient
            np.multiply(reg.compute_error(configuration), weight, out=g)
            c[self._reg_index] += g
        upper, lower = self.limit.bounds(configuration)
        A, sense = self.limit.A, self._sense
        box = self._box_only
        if self.collision is not None:
            rows, low = self.collision.rows(configuration)
            if low.size:
                A, upper, lower, sense = self._with_rows(rows, low, upper, lower)
                box = False
        if box:
            x = self._x
            x.fill(0.0)
            if mujoco.mju_boxQP(x, self._box_scratch, self._box_index, H, c, lower, upper) >= 0:
                self.box_steps += 1
                return x
        return self._daqp(A, upper, lower, sense)
