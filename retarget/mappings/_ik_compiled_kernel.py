"""The compiled lean loop itself (imported only by :func:`retarget.mappings.ik_compiled.lean_loop`
once numba and the C symbols are known to be there; see that module).

Every operation mirrors ``FingertipIK._iterate_lean`` in order, so the results are the same
bit for bit: fingertip distances ``sqrt(a*a + b*b + z*z)``, Python's ``max`` and ``sum``
(sequential before Python 3.12, Neumaier-compensated from 3.12 on, as CPython's ``sum`` of
floats), ``H = J^T J`` by ``cblas_dsyrk`` and its upper triangle copied down (what NumPy's
matmul does for a matrix times its own transpose), ``c`` by ``cblas_dgemv``, the step's
largest joint move exactly (the Python loop's shortcut through ``|v|^2`` decides the same).
"""

from __future__ import annotations

import math
import sys

import numpy as np
from numba import carray, njit, types
from numba.extending import intrinsic

_ptr = types.intp
_i32, _i64, _f64 = types.int32, types.int64, types.float64
_kinematics = types.ExternalFunction("retarget_mj_kinematics", types.void(_ptr, _ptr))
_com_pos = types.ExternalFunction("retarget_mj_comPos", types.void(_ptr, _ptr))
_jac_body = types.ExternalFunction("retarget_mj_jacBody", types.void(_ptr, _ptr, _ptr, _ptr, _i32))
_box_qp = types.ExternalFunction(
    "retarget_mju_boxQP", _i32(_ptr, _ptr, _ptr, _ptr, _ptr, _i32, _ptr, _ptr)
)
# cblas_dsyrk(order, uplo, trans, n, k, alpha, A, lda, beta, C, ldc), 64-bit integers
_dsyrk = types.ExternalFunction(
    "retarget_cblas_dsyrk",
    types.void(_i32, _i32, _i32, _i64, _i64, _f64, _ptr, _i64, _f64, _ptr, _i64),
)
# cblas_dgemv(order, trans, m, n, alpha, A, lda, x, incx, beta, y, incy)
_dgemv = types.ExternalFunction(
    "retarget_cblas_dgemv",
    types.void(_i32, _i32, _i64, _i64, _f64, _ptr, _i64, _ptr, _i64, _f64, _ptr, _i64),
)
# daqp_quadprog(DAQPResult*, DAQPProblem*, DAQPSettings* = NULL: the defaults)
_daqp_quadprog = types.ExternalFunction("retarget_daqp_quadprog", types.void(_ptr, _ptr, _ptr))
_ROW_MAJOR, _NO_TRANS = np.int32(101), np.int32(111)
_TRANS, _UPPER = np.int32(112), np.int32(121)
_NO_BOUND = 1e20  # the upper side of a collision row (as DirectQP._with_rows)


@intrinsic
def _doubles(typingctx, address):  # pragma: no cover
    """A ``double*`` at an integer address. MuJoCo's ``qpos`` and ``xpos`` are reached this
    way rather than as array arguments: the compiler may take an array argument's memory for
    its own (not changed by a call that is not handed it), and ``mj_kinematics`` changes
    ``xpos`` through the data pointer."""
    pointer = types.CPointer(types.float64)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(pointer))

    return pointer(types.intp), codegen


#: CPython's sum of floats is compensated from 3.12 on
COMPENSATED = sys.version_info >= (3, 12)


@njit(cache=True)
def _sum(values: np.ndarray, n: int, compensated: bool) -> float:  # pragma: no cover
    """CPython's ``sum`` of n floats (starting from the integer 0)."""
    total = 0.0
    if not compensated:
        for i in range(n):
            total = total + values[i]
        return total
    c = 0.0
    for i in range(n):
        x = values[i]
        t = total + x
        if abs(total) >= abs(x):
            c += (total - t) + x
        else:
            c += (x - t) + total
        total = t
    if c != 0.0 and math.isfinite(c):
        total += c
    return total


@njit(cache=True)
def _max(values: np.ndarray, n: int) -> float:  # pragma: no cover
    """Python's ``max`` of n floats (the first of equal ones, NaN as Python orders it)."""
    best = values[0]
    for i in range(1, n):
        if values[i] > best:
            best = values[i]
    return best


@njit(cache=True)
def _errors(xpos, bodies, targets, e3, squares, k):  # pragma: no cover
    """e3 = xpos[bodies] - targets; squares[i] = a*a + b*b + z*z of row i."""
    for i in range(k):
        b = bodies[i]
        a0 = xpos[b, 0] - targets[i, 0]
        a1 = xpos[b, 1] - targets[i, 1]
        a2 = xpos[b, 2] - targets[i, 2]
        e3[i, 0], e3[i, 1], e3[i, 2] = a0, a1, a2
        squares[i] = a0 * a0 + a1 * a1 + a2 * a2


@njit(cache=True)
def _forward(model, data):  # pragma: no cover
    _kinematics(model, data)
    _com_pos(model, data)


def layout(nv: int, k: int) -> dict[str, tuple[int, tuple[int, ...]]]:
    """Offsets and shapes of the buffers in the float workspace of :func:`lean_iterate`."""
    rows = 3 * k + nv
    shapes = {
        "jac_aug": (rows, nv), "e_aug": (rows,), "H": (nv, nv), "c": (nv,), "x": (nv,),
        "bounds": (2, nv), "joint_bounds": (2, nv), "step_lo": (2, nv), "step_hi": (2, nv),
        "q_lo": (nv,), "q_hi": (nv,), "scratch": (nv * (nv + 7),), "saved": (nv,),
        "start": (nv,), "vel": (nv,), "now": (k,), "squares": (k,), "at": (nv,),
    }  # fmt: skip
    out, offset = {}, 0
    for name, shape in shapes.items():
        out[name] = (offset, shape)
        offset += int(np.prod(shape))
    return out


@njit(cache=True)
def _views(work, nv, k):  # pragma: no cover
    """The buffers of ``work`` (the order of :func:`layout`)."""
    rows = 3 * k + nv
    o = 0
    jac_aug = work[o : o + rows * nv].reshape((rows, nv))
    o += rows * nv
    e_aug = work[o : o + rows]
    o += rows
    H = work[o : o + nv * nv].reshape((nv, nv))
    o += nv * nv
    c = work[o : o + nv]
    o += nv
    x = work[o : o + nv]
    o += nv
    bounds = work[o : o + 2 * nv].reshape((2, nv))
    o += 2 * nv
    joint_bounds = work[o : o + 2 * nv].reshape((2, nv))
    o += 2 * nv
    step_lo = work[o : o + 2 * nv].reshape((2, nv))
    o += 2 * nv
    step_hi = work[o : o + 2 * nv].reshape((2, nv))
    o += 2 * nv
    q_lo = work[o : o + nv]
    o += nv
    q_hi = work[o : o + nv]
    o += nv
    scratch = work[o : o + nv * (nv + 7)]
    o += nv * (nv + 7)
    saved = work[o : o + nv]
    o += nv
    start = work[o : o + nv]
    o += nv
    vel = work[o : o + nv]
    o += nv
    now = work[o : o + k]
    o += k
    squares = work[o : o + k]
    o += k
    at = work[o : o + nv]
    return (
        jac_aug, e_aug, H, c, x, bounds, joint_bounds, step_lo, step_hi, q_lo, q_hi, scratch,
        saved, start, vel, now, squares, at,
    )  # fmt: skip


@njit(cache=True)
def lean_iterate(  # pragma: no cover
    model, data, qpos_address, xpos_address, nbody, targets, reference, d, work, index,
    bodies, floats, ints, limit, compensated, rows_a, rows_dist, qp_a, qp_upper, qp_lower,
    qp_sense, qp_x, qp_lam, problem, result,
):  # fmt: skip
    """The lean loop of one frame (``qpos`` and ``xpos``: the addresses of the data's arrays,
    ``nbody`` rows of ``xpos``). ``floats``: [base damping, lm, fade (NaN: none), active
    cost squared, tolerance, step tolerance, stall, rise, backtrack 1, backtrack 2, scale]
    in, and on return [10] the regularisation's scale, [11] the frame's largest error; [12]
    the collision limit's reuse distance and [13] 1 to watch it (``at`` in ``work``: the
    qpos of its last detection): a step starting farther than
    ``reuse`` from ``at`` (where the limit would detect again) hands the frame back;
    ``ints``: [status, iterations, backtracked, box steps] out, [4] stall steps in. On
    :data:`FALLBACK` nothing is committed; ``start`` in ``work`` holds the frame's starting
    qpos (the caller restores it).

    With the limit watched, [5] its rows at the last detection (``rows_a`` (m, nv), their
    distances ``rows_dist``; 0: none near) and [6] 1 once they are set: a frame not on its
    targets without them, or starting where the limit would detect again, first returns
    :data:`NEED_ROWS` (nothing changed) for the caller to run ``SelfCollisionLimit.rows``
    at the start, as the Python loop's first step does. Each step
    then carries the rows forward as ``rows`` does (``d + A (q - at)``, bound
    ``min(-gain (d - clearance), 0)``; floats [14] gain, [15] clearance) and, with rows,
    solves the box and the rows by daqp's C ``daqp_quadprog`` (the ``qp_*`` buffers,
    ``problem`` and ``result`` its structs) as ``DirectQP._with_rows`` and ``daqp.solve``
    would; [7] out: daqp steps. At the end, [16] the largest joint move since the
    detection (NaN: not watched) and, with rows, their distances carried to the frame's end
    in ``qp_upper[nv:nv + m]`` (what ``SelfCollisionLimit.settle`` computes)."""
    base, lm, fade, active = floats[0], floats[1], floats[2], floats[3]
    tolerance, step_tolerance, stall, rise = floats[4], floats[5], floats[6], floats[7]
    scale = floats[10]
    stall_steps = ints[4]
    k = bodies.size
    nv = reference.size
    qpos = carray(_doubles(qpos_address), (nv,))  # type: ignore[call-arg, unused-ignore]
    xpos = carray(_doubles(xpos_address), (nbody, 3))  # type: ignore[call-arg, unused-ignore]
    rows3 = 3 * k
    (
        jac_aug, e_aug, H, c, x, bounds, joint_bounds, step_lo, step_hi, q_lo, q_hi, scratch,
        saved, start, vel, now, squares, at,
    ) = _views(work, nv, k)  # fmt: skip
    watch, reuse = floats[13] != 0.0, floats[12]
    gain, clearance = floats[14], floats[15]
    m = ints[5] if watch else 0
    e3 = e_aug[:rows3].reshape((k, 3))
    g = e_aug[rows3:]
    J = jac_aug[:rows3]
    for i in range(nv):
        start[i] = qpos[i]
    ints[0] = 0
    ints[1] = 0
    ints[2] = 0
    ints[3] = 0
    ints[7] = 0
    _errors(xpos, bodies, targets, e3, squares, k)
    for i in range(k):
        now[i] = math.sqrt(squares[i])
    error = _max(now, k)
    total = _sum(now, k, compensated)
    if error <= tolerance:
        for i in range(k):
            d[i] = now[i]
        floats[11] = error
        return
    if watch and ints[6] == 0:
        ints[0] = 2  # NEED_ROWS
        return
    iterations = 0
    stalled = 0
    backtracked = 0
    box_steps = 0
    daqp_steps = 0
    nq = nv + m  # daqp's constraints: the joint box (simple bounds), then the rows
    problem32 = problem.view(np.int32)
    result32 = result.view(np.int32)
    while iterations < limit:
        if watch:  # SelfCollisionLimit.rows would detect again at this step
            moved = 0.0
            for i in range(nv):
                v = abs(qpos[i] - at[i])
                if v > moved or math.isnan(v):
                    moved = v
            if not moved <= reuse:  # at the start: ask for the rows; later: hand back
                ints[0] = 2 if iterations == 0 else 1
                return
        for i in range(k):
            _jac_body(model, data, J[3 * i :].ctypes.data, 0, np.int32(bodies[i]))
        if not math.isnan(fade):
            ratio = error / fade
            scale = ratio if ratio <= 1.0 else 1.0 / ratio
        weight = active * scale
        for i in range(k):
            squares[i] = now[i] * now[i]
        before = _sum(squares, k, compensated)
        mu = lm * before if lm != 0.0 else 0.0
        _dsyrk(
            _ROW_MAJOR, _UPPER, _TRANS, nv, rows3, 1.0, J.ctypes.data, nv, 0.0, H.ctypes.data, nv
        )
        for i in range(nv):
            for j in range(i + 1, nv):
                H[j, i] = H[i, j]
        add = base + mu + weight
        for i in range(nv):
            H[i, i] += add
        if weight != 0.0:
            for i in range(nv):
                g[i] = (qpos[i] - reference[i]) * weight
            if watch:  # the limit's rounding (DirectQP._lean_step): J^T e, then + g
                _dgemv(
                    _ROW_MAJOR, _TRANS, rows3, nv, 1.0, jac_aug.ctypes.data, nv,
                    e_aug.ctypes.data, 1, 0.0, c.ctypes.data, 1,
                )  # fmt: skip
                for i in range(nv):
                    c[i] = c[i] + g[i]
            else:
                _dgemv(
                    _ROW_MAJOR, _TRANS, rows3 + nv, nv, 1.0, jac_aug.ctypes.data, nv,
                    e_aug.ctypes.data, 1, 0.0, c.ctypes.data, 1,
                )  # fmt: skip
        else:
            _dgemv(
                _ROW_MAJOR, _TRANS, rows3, nv, 1.0, jac_aug.ctypes.data, nv, e_aug.ctypes.data,
                1, 0.0, c.ctypes.data, 1,
            )  # fmt: skip
        for r in range(2):
            for i in range(nv):
                v = joint_bounds[r, i] - qpos[i]
                bounds[r, i] = min(max(v, step_lo[r, i]), step_hi[r, i])
        velocity = x
        if m > 0:  # SelfCollisionLimit.rows (reused) and DirectQP._with_rows, then daqp
            for i in range(nv):
                vel[i] = qpos[i] - at[i]
            _dgemv(
                _ROW_MAJOR, _NO_TRANS, m, nv, 1.0, rows_a.ctypes.data, nv, vel.ctypes.data, 1,
                0.0, qp_lower[nv:].ctypes.data, 1,
            )  # fmt: skip
            for r in range(m):
                bound = (rows_dist[r] + qp_lower[nv + r] - clearance) * -gain
                qp_lower[nv + r] = min(bound, 0.0)
                qp_upper[nv + r] = _NO_BOUND
                for i in range(nv):
                    qp_a[r, i] = rows_a[r, i]
            for i in range(nv):
                qp_upper[i] = bounds[0, i]
                qp_lower[i] = bounds[1, i]
            for i in range(nq):
                qp_sense[i] = 0
            problem32[0] = nv
            problem32[1] = nq
            problem32[2] = nv
            problem[2] = H.ctypes.data
            problem[3] = c.ctypes.data
            problem[4] = qp_a.ctypes.data
            problem[5] = qp_upper.ctypes.data
            problem[6] = qp_lower.ctypes.data
            problem[7] = qp_sense.ctypes.data
            for i in range(8, problem.size):
                problem[i] = 0
            for i in range(result.size):
                result[i] = 0
            result[0] = qp_x.ctypes.data
            result[1] = qp_lam.ctypes.data
            daqp_steps += 1
            _daqp_quadprog(result.ctypes.data, problem.ctypes.data, 0)
            if result32[8] <= 0:  # no solution: the frame stops here (as the Python loop)
                break
            velocity = qp_x
        else:
            for i in range(nv):
                x[i] = 0.0
            solved = _box_qp(
                x.ctypes.data, scratch.ctypes.data, index.ctypes.data, H.ctypes.data,
                c.ctypes.data, np.int32(nv), bounds[1].ctypes.data, bounds[0].ctypes.data,
            )  # fmt: skip
            if solved < 0:
                ints[0] = 1
                return
            box_steps += 1
        step = 0.0
        for i in range(nv):
            v = velocity[i]
            if not math.isfinite(v):
                ints[0] = 1
                return
            step = max(step, abs(v))
        for i in range(nv):
            saved[i] = qpos[i]
            vel[i] = velocity[i]
            qpos[i] = min(max(qpos[i] + velocity[i], q_lo[i]), q_hi[i])
        _forward(model, data)
        iterations += 1
        _errors(xpos, bodies, targets, e3, squares, k)
        stop = False
        if _sum(squares, k, compensated) > before * rise:
            backtracked += 1
            accepted = False
            for b in range(2):
                fraction = floats[8 + b]
                for i in range(nv):
                    qpos[i] = min(max(vel[i] * fraction + saved[i], q_lo[i]), q_hi[i])
                _forward(model, data)
                _errors(xpos, bodies, targets, e3, squares, k)
                if _sum(squares, k, compensated) <= before:
                    accepted = True
                    break
            if not accepted:
                for i in range(nv):
                    qpos[i] = saved[i]
                _forward(model, data)
                _errors(xpos, bodies, targets, e3, squares, k)
                for i in range(k):
                    now[i] = math.sqrt(squares[i])
                error = _max(now, k)
                stop = True
        if stop:
            break
        for i in range(k):
            now[i] = math.sqrt(squares[i])
        previous = total
        error = _max(now, k)
        total = _sum(now, k, compensated)
        if error <= tolerance or step < step_tolerance:
            break
        stalled = stalled + 1 if abs(previous - total) < stall * previous else 0
        if stalled >= stall_steps:
            break
    for i in range(k):
        d[i] = now[i]
    floats[11] = error
    floats[10] = scale
    ints[1] = iterations
    ints[2] = backtracked
    ints[3] = box_steps
    ints[7] = daqp_steps
    floats[16] = math.nan
    if watch:  # SelfCollisionLimit.settle: its joint move since the detection, its rows
        moved = 0.0
        for i in range(nv):
            v = abs(qpos[i] - at[i])
            if v > moved or math.isnan(v):
                moved = v
        floats[16] = moved
        if m > 0:  # carried forward to the frame's end (``rows``): d + A (q - at)
            for i in range(nv):
                vel[i] = qpos[i] - at[i]
            _dgemv(
                _ROW_MAJOR, _NO_TRANS, m, nv, 1.0, rows_a.ctypes.data, nv, vel.ctypes.data, 1,
                0.0, qp_upper[nv:].ctypes.data, 1,
            )  # fmt: skip
            for r in range(m):
                qp_upper[nv + r] = rows_dist[r] + qp_upper[nv + r]
