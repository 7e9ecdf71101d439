"""Shared test fixtures: every test runs with an empty per-user registry of its own."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest


@pytest.fixture(autouse=True)
def isolated_registry(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> Iterator[Path]:
    """Point the per-user registry at a fresh folder and clear RETARGET_REGISTRY."""
    home = tmp_path_factory.mktemp("xdg")
    monkeypatch.setenv("XDG_DATA_HOME", str(home))
    monkeypatch.delenv("RETARGET_REGISTRY", raising=False)
    yield home / "retarget" / "robots"
