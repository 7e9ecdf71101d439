"""An optional compiled form of the fingertip IK's lean loop (``FingertipIK._iterate_lean``).

The lean loop is about 20 NumPy and MuJoCo calls per QP step on a 16-joint hand; each costs
0.3-1 us of Python overhead, which is most of a step (the arithmetic of this small problem is
a few microseconds). With `numba <https://numba.pydata.org>`_ installed (the ``fast`` extra),
:func:`lean_loop` compiles the same loop to machine code that calls the same C functions
directly: MuJoCo's ``mj_kinematics``, ``mj_comPos``, ``mj_jacBody`` and ``mju_boxQP`` (from the
``libmujoco`` the ``mujoco`` package loads, on the model's and data's own memory) and, for
``H = J^T J`` and ``c = J^T e``, the BLAS routines NumPy itself calls for those products
(``cblas_dsyrk`` and ``cblas_dgemv`` of NumPy's bundled OpenBLAS), every other operation in the
same order as the Python loop: the same steps, bit for bit (tested against the Python loop).
With the self-collision limit the loop carries the limit's rows forward from its last
detection (as ``SelfCollisionLimit.rows`` does) and solves a step with rows by daqp's C
``daqp_quadprog``, the call ``daqp.solve`` makes (the structs of :data:`DAQP_VERSIONS`).

It is an acceleration only: without numba, or where the libraries or symbols are not found,
:func:`lean_loop` returns None and the Python loop runs. A step whose box QP fails (which the
Python loop hands to daqp) makes the compiled loop give up on the frame
(:data:`FALLBACK`); the caller then restores the frame's start and runs the Python loop.
``RETARGET_NO_COMPILED=1`` turns it off. Compiled code is cached next to this module
(numba's ``cache=True``), so only the first process compiles (a few seconds).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from retarget.model import native

#: status of the compiled loop: the frame is done / a step needs what only the Python loop
#: does (run it) / the self-collision limit's rows are wanted first (call again with them)
DONE, FALLBACK, NEED_ROWS = 0, 1, 2

#: daqp versions whose DAQPProblem / DAQPResult layout the compiled loop writes (checked
#: bit for bit against daqp.solve); with another the limit's rows go to the Python loop
DAQP_VERSIONS = ("0.11.",)

_loop: Callable[..., Any] | None = None
_tried = False


def lean_loop() -> Callable[..., Any] | None:
    """The compiled loop (compiled on first use), or None: numba missing, a library or
    symbol not found (:func:`retarget.model.native.register`), the kernel not compiled here,
    or ``RETARGET_NO_COMPILED`` set."""
    global _loop, _tried
    if not native.enabled():
        return None
    if _tried:
        return _loop
    _tried = True
    _loop = native.compiled("retarget.mappings._ik_compiled_kernel", "lean_iterate")
    return _loop


def daqp_structs_known() -> bool:
    """True when the installed daqp is one whose C structs the compiled loop fills in
    (:data:`DAQP_VERSIONS`)."""
    # deferred: only the compiled loop with the collision limit asks
    from importlib.metadata import PackageNotFoundError, version

    try:
        installed = version("daqp")
    except PackageNotFoundError:
        return False
    return installed.startswith(DAQP_VERSIONS)
