"""Shared test fixtures: every test runs with an empty per-user registry of its own.

Hypothesis profiles: ``ci`` (the default: seeded, 150 inputs per property, no deadline, no
example database, so runs are reproducible and fast) and ``fuzz`` (``RETARGET_FUZZ=1``: 20,000
inputs per property, still seeded), for ``pytest -m fuzz``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

_PROFILE = dict(
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
settings.register_profile("ci", max_examples=150, **_PROFILE)  # type: ignore[arg-type]
settings.register_profile("fuzz", max_examples=20_000, **_PROFILE)  # type: ignore[arg-type]
settings.load_profile("fuzz" if os.environ.get("RETARGET_FUZZ") else "ci")


@pytest.fixture(autouse=True, scope="session")
def shared_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """One cache folder (the geometric method's pose tables) for the whole run, never the
    user's: tables are built once per run and shared by the tests."""
    folder = tmp_path_factory.mktemp("cache")
    previous = os.environ.get("XDG_CACHE_HOME")
    os.environ["XDG_CACHE_HOME"] = str(folder)
    yield folder
    if previous is None:
        os.environ.pop("XDG_CACHE_HOME", None)
    else:
        os.environ["XDG_CACHE_HOME"] = previous


@pytest.fixture(autouse=True)
def isolated_registry(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> Iterator[Path]:
    """Point the per-user registry at a fresh folder and clear RETARGET_REGISTRY."""
    home = tmp_path_factory.mktemp("xdg")
    monkeypatch.setenv("XDG_DATA_HOME", str(home))
    monkeypatch.delenv("RETARGET_REGISTRY", raising=False)
    yield home / "retarget" / "robots"
