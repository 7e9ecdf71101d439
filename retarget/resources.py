"""Where the packaged data lives: descriptors (robots/), URDFs (urdf/), bundled recordings.

In an installed package these are the sub-packages ``retarget.robots``, ``retarget.urdf`` and
``retarget.data``; in a source checkout that was not installed they are the repository's
top-level ``robots/`` and ``urdf/`` folders. Nothing here touches the file system at import.
"""

from __future__ import annotations

import importlib.resources
import importlib.util
from pathlib import Path

_REPO_ROOT = Path(__file__).resolve().parent.parent


def _package_dir(package: str, fallback: Path) -> Path:
    try:
        spec = importlib.util.find_spec(package)
    except ModuleNotFoundError:
        spec = None
    if spec is not None and spec.submodule_search_locations:
        for location in spec.submodule_search_locations:
            path = Path(location)
            if path.is_dir():
                return path
    try:
        path = Path(str(importlib.resources.files(package)))
        if path.is_dir():
            return path
    except (ModuleNotFoundError, TypeError):
        pass
    return fallback


def robots_dir() -> Path:
    """The packaged descriptor folder (read-only for users: ``retarget add`` never writes here)."""
    return _package_dir("retarget.robots", _REPO_ROOT / "robots")


def joint_maps_dir() -> Path:
    """The packaged folder of joint-mapping tables (one TOML per master-slave pair)."""
    return robots_dir() / "joint_maps"


def urdf_dir() -> Path:
    """The packaged folder of URDFs the project writes itself."""
    return _package_dir("retarget.urdf", _REPO_ROOT / "urdf")


def data_dir() -> Path:
    """The packaged folder of bundled recordings (the demo recording)."""
    return _package_dir("retarget.data", Path(__file__).resolve().parent / "data")


def example_robot_data_dir() -> Path:
    """example-robot-data's ``share/example-robot-data`` folder (its ``package://`` root).

    example-robot-data 6 ships only data under its cmeel prefix, so the folder is found from
    the prefix of the installed ``pinocchio``/cmeel packages or any site-packages entry.
    """
    import sys

    candidates: list[Path] = []
    for entry in sys.path:
        candidates.append(Path(entry) / "cmeel.prefix" / "share" / "example-robot-data")
    candidates.append(Path(sys.prefix) / "share" / "example-robot-data")
    for candidate in candidates:
        if (candidate / "robots").is_dir():
            return candidate
    from retarget.errors import DescriptorError

    raise DescriptorError(
        "example-robot-data is not installed (no share/example-robot-data/robots folder on "
        "sys.path); install it with: pip install example-robot-data"
    )
