"""The compiled contact rows (retarget/model/_contact_kernel.py, numba) are the Python rows
bit for bit on every registered hand with collision geometry, with and without a pair
filter, and the Python code runs where compiled code cannot."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import retarget
from retarget.model import native
from retarget.model.contact import ContactQuery, HandContacts, contact_geometry
from retarget.model.registry import hand_names

pytestmark = pytest.mark.skipif(not native.register(), reason="numba ('fast') not installed")

GEOMETRY = [
    name for name in hand_names() if contact_geometry(retarget.load_hand(name)).has_geometry
]


def _configurations(model: mujoco.MjModel, count: int, seed: int) -> np.ndarray:
    """Seeded uniform qpos (count, nq) within the joint ranges."""
    rng = np.random.default_rng(seed)
    low, high = model.jnt_range[:, 0], model.jnt_range[:, 1]
    return low + rng.random((count, model.nq)) * (high - low)


def _python_rows(query: ContactQuery) -> tuple[np.ndarray, np.ndarray]:
    """The rows by the Python code at the query's current configuration."""
    return query.rows(query.contacts(closest=True))


def test_every_hand_with_geometry_is_covered() -> None:
    assert {"allegro", "dex3", "sake_gripper", "pr2_gripper"} <= set(GEOMETRY)


@pytest.mark.parametrize("name", GEOMETRY)
def test_compiled_rows_are_the_python_rows_bit_for_bit(name: str) -> None:
    contacts = HandContacts(retarget.load_hand(name), margin=0.005)
    pairs = 0
    for qpos in _configurations(contacts.model, 150, seed=4):
        contacts.update_qpos(qpos, jacobians=True)
        dist, rows = contacts.rows()
        assert contacts._compiled is not None  # the compiled path ran
        expected = _python_rows(contacts)
        np.testing.assert_array_equal(dist, expected[0])
        np.testing.assert_array_equal(rows, expected[1])
        pairs += dist.size
    if name in ("allegro", "dex3", "sake_gripper"):
        assert pairs > 50  # the configurations bring links within the margin


def test_a_pair_filter_is_applied_as_the_python_code_applies_it() -> None:
    hand = retarget.load_hand("allegro")
    base = HandContacts(hand, margin=0.005)
    allowed = np.ones((base.model.ngeom, base.model.ngeom), dtype=bool)
    allowed[:, ::2] = False  # every pair whose second geom is even: left out
    query = ContactQuery(base.model, 0.005, allowed)
    kept = 0
    for qpos in _configurations(base.model, 100, seed=9):
        query.update_qpos(qpos, jacobians=True)
        dist, rows = query.rows()
        expected = _python_rows(query)
        np.testing.assert_array_equal(dist, expected[0])
        np.testing.assert_array_equal(rows, expected[1])
        base.update_qpos(qpos, jacobians=True)
        kept += dist.size
        assert dist.size <= base.rows()[0].size
    assert kept > 0


def test_without_compiled_code_the_python_rows_run(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RETARGET_NO_COMPILED", "1")
    contacts = HandContacts(retarget.load_hand("allegro"), margin=0.005)
    contacts.update_qpos(_configurations(contacts.model, 1, seed=2)[0], jacobians=True)
    dist, rows = contacts.rows()
    assert contacts._compiled is None
    assert rows.shape == (dist.size, contacts.model.nv)


def test_the_views_the_binding_gives_are_compiled_when_prepared() -> None:
    """prepare_rows loads the function for strided (several contacts) and contiguous (one
    contact) views: no frame later makes numba compile another."""
    contacts = HandContacts(retarget.load_hand("allegro"), margin=0.005)
    contacts.prepare_rows()
    assert contacts._compiled is not None
    kernel = contacts._compiled[0]
    prepared = len(kernel.signatures)  # type: ignore[attr-defined]
    seen = set()
    for qpos in _configurations(contacts.model, 300, seed=1):
        contacts.update_qpos(qpos, jacobians=True)
        contacts.rows()
        seen.add(min(int(contacts.data.ncon), 2))
    assert seen == {0, 1, 2}  # no contact, one, several
    assert len(kernel.signatures) == prepared  # type: ignore[attr-defined]


def test_a_function_numba_cannot_compile_means_the_python_rows(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def broken(*args: object) -> int:
        raise RuntimeError("numba TypingError stand-in")

    monkeypatch.setattr(native, "compiled", lambda module, name: broken)
    contacts = HandContacts(retarget.load_hand("allegro"), margin=0.005)
    contacts.update_qpos(_configurations(contacts.model, 1, seed=3)[0], jacobians=True)
    dist, rows = contacts.rows()
    assert contacts._compiled is None
    expected = _python_rows(contacts)
    np.testing.assert_array_equal(dist, expected[0])
    np.testing.assert_array_equal(rows, expected[1])
