"""The compiled form of ``ContactQuery.rows`` after MuJoCo's collision detection (imported
only by :func:`retarget.model.native.compiled` once numba and the C symbols are there).

It reads the contacts ``mj_collision`` wrote straight from ``mjData``'s contact array (the
array's address and stride from the ``dist`` view the Python binding gives, the other fields
at their offsets in ``mjContact``), keeps the closest contact of each reported geom pair in
the order the pairs first appear, and writes each pair's signed distance and distance row
``n . (J(p2) - J(p1))`` by MuJoCo's ``mj_jac``: every operation in the order of the Python
code in :meth:`retarget.model.contact.ContactQuery.rows`, so the rows are the same bit for bit.
"""

from __future__ import annotations

from typing import Any

from numba import njit, types
from numba.extending import intrinsic

_ptr = types.intp
_jac = types.ExternalFunction(
    "retarget_mj_jac", types.void(_ptr, _ptr, _ptr, _ptr, _ptr, types.int32)
)


def _pointer_to(element: Any) -> Any:
    """An intrinsic turning an integer address into an ``element*``."""
    pointer = types.CPointer(element)

    @intrinsic
    def cast(typingctx, address):  # pragma: no cover
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(pointer))

        return pointer(types.intp), codegen

    return cast


_doubles = _pointer_to(types.float64)  # a double* at an integer address
_ints = _pointer_to(types.int32)  # an int* (32 bits) at an integer address


@njit(cache=True)
def contact_rows(  # pragma: no cover
    model, data, dist, pos_offset, frame_offset, geom_offset, limit, allowed, filtered,
    bodies, jac, point, pairs, best, out_dist, out_rows,
):  # fmt: skip
    """The rows of the contacts in ``dist`` (``data.contact.dist``: ncon values, its stride
    ``sizeof(mjContact)``; ``*_offset``: the fields' byte offsets from ``dist``) closer than
    ``limit`` [m] and, when ``filtered``, of a geom pair ``allowed[a, b]``: the closest
    contact of each pair, pairs in the order they first appear. Writes (k,) distances into
    ``out_dist`` and (k, nv) rows into ``out_rows`` and returns k; -1 when more than
    ``out_dist.size`` pairs are found (the caller then runs the Python code).
    ``bodies``: each geom's body; ``jac`` (2, 3, nv), ``point`` (2, 3), ``pairs`` (m, 2) and
    ``best`` (m,): scratch."""
    n = dist.size
    if n == 0:
        return 0
    base = dist.ctypes.data
    stride = dist.strides[0]
    capacity = out_dist.size
    k = 0
    for i in range(n):
        d = dist[i]
        if d >= limit:
            continue
        geoms = _ints(base + i * stride + geom_offset)  # type: ignore[call-arg, var-annotated, unused-ignore]
        a, b = geoms[0], geoms[1]
        if filtered and not allowed[a, b]:
            continue
        found = -1
        for j in range(k):
            if pairs[j, 0] == a and pairs[j, 1] == b:
                found = j
                break
        if found < 0:
            if k == capacity:
                return -1
            pairs[k, 0], pairs[k, 1] = a, b
            best[k] = i
            k += 1
        elif d < dist[best[found]]:
            best[found] = i
    nv = out_rows.shape[1]
    jac1_address = jac[0].ctypes.data
    jac2_address = jac[1].ctypes.data
    p1_address = point[0].ctypes.data
    p2_address = point[1].ctypes.data
    for r in range(k):
        i = best[r]
        d = dist[i]
        normal = _doubles(base + i * stride + frame_offset)  # type: ignore[call-arg, var-annotated, unused-ignore]
        pos = _doubles(base + i * stride + pos_offset)  # type: ignore[call-arg, var-annotated, unused-ignore]
        h = 0.5 * d
        for c in range(3):
            half = h * normal[c]
            point[0, c] = pos[c] - half
            point[1, c] = pos[c] + half
        _jac(model, data, jac1_address, 0, p1_address, bodies[pairs[r, 0]])  # type: ignore[call-overload, unused-ignore]
        _jac(model, data, jac2_address, 0, p2_address, bodies[pairs[r, 1]])  # type: ignore[call-overload, unused-ignore]
        n0, n1, n2 = normal[0], normal[1], normal[2]
        for v in range(nv):
            out_rows[r, v] = (
                n0 * (jac[1, 0, v] - jac[0, 0, v])
                + n1 * (jac[1, 1, v] - jac[0, 1, v])
                + n2 * (jac[1, 2, v] - jac[0, 2, v])
            )
        out_dist[r] = d
    return k
