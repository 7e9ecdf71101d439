"""The compiled fingertip loop falls back to the Python loop, never fails a mapping: a kernel
that cannot be imported or compiled here (numba's cache unwritable, an incompatible numba)
and a library the process has not loaded are each 'no compiled loop'."""

from __future__ import annotations

import sys

import pytest

from retarget.mappings import ik_compiled
from retarget.model import native


@pytest.fixture
def fresh(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(ik_compiled, "_tried", False)
    monkeypatch.setattr(ik_compiled, "_loop", None)
    monkeypatch.delenv("RETARGET_NO_COMPILED", raising=False)


def test_a_kernel_that_cannot_be_imported_means_the_python_loop(
    fresh: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("numba")
    import retarget.mappings

    # an import of the kernel fails as numba's would (its cache unwritable, say), also when
    # an earlier test imported it already
    monkeypatch.setitem(sys.modules, "retarget.mappings._ik_compiled_kernel", None)
    monkeypatch.delattr(retarget.mappings, "_ik_compiled_kernel", raising=False)
    assert ik_compiled.lean_loop() is None


def test_a_library_this_process_has_not_loaded_is_not_loaded_for_it(tmp_path) -> None:  # type: ignore[no-untyped-def]
    (tmp_path / "libscipy_openblas64_stale.so").write_bytes(b"not a library")
    assert native.library(str(tmp_path), "libscipy_openblas64_*.so") is None


def test_a_loop_numba_cannot_compile_means_the_python_loop(
    fresh: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("numba")
    import numpy as np

    import retarget

    def broken(*args: object) -> None:
        raise RuntimeError("numba TypingError stand-in")

    monkeypatch.setattr(ik_compiled, "lean_loop", lambda: broken)
    m = retarget.mapping("human", "sdh8", "fingertip")
    assert m.ik._compiled is None  # type: ignore[attr-defined]
    q = retarget.load_hand("human").origin
    assert np.isfinite(m(q)).all()
