"""The C functions that numba-compiled code of this package calls, found in the libraries this
process has loaded already: MuJoCo's (``libmujoco``, loaded by the ``mujoco`` package),
NumPy's bundled OpenBLAS and daqp's extension.

numba (the optional ``fast`` extra) compiles a function that calls a C function by name; this
module finds each function's address and gives it to numba's linker under a ``retarget_``
alias (:func:`register`). Only a library this process loaded is used, never another copy on
disk: a stale second file would run, but not bit for bit as the Python code it stands in for.
``RETARGET_NO_COMPILED=1`` turns all compiled code off (:func:`enabled`).
"""

from __future__ import annotations

import ctypes
import glob
import os
from collections.abc import Callable
from importlib import import_module
from typing import Any

_registered: bool | None = None  # None: not tried yet


def library(directory: str, pattern: str) -> ctypes.CDLL | None:
    """The library matching ``pattern`` in ``directory`` that this process has loaded
    already, or None (never loads another copy)."""
    for path in sorted(glob.glob(os.path.join(directory, pattern))):
        try:
            return ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_NOW)
        except OSError:  # not loaded by this process
            continue
    return None


def _symbols() -> dict[str, int] | None:
    """Addresses of the C functions compiled code calls, by alias; None when one is not
    found."""
    # deferred: only compiled code needs the libraries' files
    import daqp
    import mujoco
    import numpy as np

    mujoco_lib = library(os.path.dirname(mujoco.__file__), "libmujoco.so*")
    daqp_lib = library(os.path.dirname(daqp.__file__), os.path.basename(daqp.__file__))
    blas_dir = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
    blas_lib = library(blas_dir, "libscipy_openblas64_*.so")
    if mujoco_lib is None or blas_lib is None or daqp_lib is None:
        return None
    names = {
        "retarget_mj_kinematics": (mujoco_lib, "mj_kinematics"),
        "retarget_mj_comPos": (mujoco_lib, "mj_comPos"),
        "retarget_mj_jacBody": (mujoco_lib, "mj_jacBody"),
        "retarget_mj_jac": (mujoco_lib, "mj_jac"),
        "retarget_mju_boxQP": (mujoco_lib, "mju_boxQP"),
        "retarget_cblas_dsyrk": (blas_lib, "scipy_cblas_dsyrk64_"),
        "retarget_cblas_dgemv": (blas_lib, "scipy_cblas_dgemv64_"),
        # the C solver under daqp.solve (the structs of the daqp versions the fingertip
        # loop knows: retarget.mappings.ik_compiled.DAQP_VERSIONS)
        "retarget_daqp_quadprog": (daqp_lib, "daqp_quadprog"),
    }
    found: dict[str, int] = {}
    for alias, (lib, name) in names.items():
        try:
            function = getattr(lib, name)
        except AttributeError:
            return None
        address = ctypes.cast(function, ctypes.c_void_p).value
        if not address:
            return None
        found[alias] = int(address)
    return found


def enabled() -> bool:
    """False when ``RETARGET_NO_COMPILED`` is set (to anything but empty or 0)."""
    return os.environ.get("RETARGET_NO_COMPILED", "") in ("", "0")


def register() -> bool:
    """Give numba's linker every C function compiled code calls (once per process); False
    when compiled code cannot run: turned off (:func:`enabled`), numba not installed, or a
    library or symbol not found."""
    global _registered
    if not enabled():
        return False
    if _registered is not None:
        return _registered
    _registered = False
    try:
        # deferred: numba is the optional extra 'fast'; without it the Python code runs
        import llvmlite.binding as llvm
        import numba  # noqa: F401
    except ImportError:
        return False
    try:
        symbols = _symbols()
    except OSError:
        return False
    if symbols is None:
        return False
    for alias, address in symbols.items():
        llvm.add_symbol(alias, address)
    _registered = True
    return True


def compiled(module: str, name: str) -> Callable[..., Any] | None:
    """The compiled function ``name`` of the kernel module ``module`` (imported now: numba
    loads it from its cache or compiles it), or None when compiled code cannot run here
    (:func:`register`) or the module cannot be imported or compiled (numba's cache
    unwritable, a numba it was not tested on)."""
    if not register():
        return None
    try:
        kernel = import_module(module)
    except Exception:  # numba cannot cache or compile it here: the Python code runs instead
        return None
    function = getattr(kernel, name, None)
    return function if callable(function) else None
