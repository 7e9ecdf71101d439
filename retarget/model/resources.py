"""Where the packaged data lives: descriptors (robots/), URDFs (urdf/), bundled recordings.

In an installed package these are the sub-packages ``retarget.robots``, ``retarget.urdf`` and
``retarget.data``; in a source checkout that was not installed they are the repository's
top-level ``robots/`` and ``urdf/`` folders.

It also owns the package forms of model files: :func:`portable_reference` turns a URDF path
into the reference a descriptor stores (``retarget:FILE``, ``example-robot-data:PATH``,
``package://NAME/PATH``), and :func:`package_dirs` gives the folders a URDF's
``package://NAME/...`` mesh URIs resolve against without ``ROS_PACKAGE_PATH``. Nothing here
touches the file system at import.
"""

from __future__ import annotations

import importlib.util
import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from retarget.errors import DescriptorError
from retarget.io.bundled import package_dir

_REPO_ROOT = Path(__file__).resolve().parents[2]

#: prefixes of the reference forms a descriptor's ``urdf`` field accepts (besides a path)
RETARGET_SCHEME = "retarget:"
EXAMPLE_ROBOT_DATA_SCHEME = "example-robot-data:"
PACKAGE_SCHEME = "package://"
_PACKAGE_URI = re.compile(r"package://+([^/\s\"'<>]+)/")


def robots_dir() -> Path:
    """The packaged descriptor folder (read-only for users: ``retarget add`` never writes here)."""
    return package_dir("retarget.robots", _REPO_ROOT / "robots")


def joint_maps_dir() -> Path:
    """The packaged folder of joint-mapping tables (one TOML per master-slave pair)."""
    return robots_dir() / "joint_maps"


def urdf_dir() -> Path:
    """The packaged folder of URDFs the project writes itself."""
    return package_dir("retarget.urdf", _REPO_ROOT / "urdf")


def example_robot_data_dir() -> Path:
    """example-robot-data's ``share/example-robot-data`` folder (its ``package://`` root).

    example-robot-data 6 ships only data under its cmeel prefix, so the folder is found from
    the prefix of the installed ``pinocchio``/cmeel packages or any site-packages entry.
    """
    candidates: list[Path] = []
    for entry in sys.path:
        candidates.append(Path(entry) / "cmeel.prefix" / "share" / "example-robot-data")
    candidates.append(Path(sys.prefix) / "share" / "example-robot-data")
    for candidate in candidates:
        if (candidate / "robots").is_dir():
            return candidate
    raise DescriptorError(
        "example-robot-data is not installed (no share/example-robot-data/robots folder on "
        "sys.path); install it with: pip install example-robot-data"
    )


def _example_robot_data_or_none() -> Path | None:
    try:
        return example_robot_data_dir()
    except DescriptorError:
        return None


def _env_folders(variable: str) -> list[Path]:
    """The folders of a path-list environment variable (``os.pathsep``-separated)."""
    return [Path(p) for p in os.environ.get(variable, "").split(os.pathsep) if p]


def package_locations(name: str) -> tuple[Path, ...]:
    """The installed folders of the package ``name`` (each one is named ``name``), first
    match first: example-robot-data (``example-robot-data`` itself, or a ``NAME`` folder in its
    ``robots/``), an importable Python package or distribution folder ``name``
    (:func:`importlib.util.find_spec`, which imports nothing), then ``ROS_PACKAGE_PATH``
    entries (``ENTRY/NAME`` or an entry named ``NAME``) and ``AMENT_PREFIX_PATH`` prefixes
    (``PREFIX/share/NAME``) when these variables are set.
    """
    if name in ("", ".", "..") or "/" in name or os.sep in name:
        return ()
    found: list[Path] = []
    share = _example_robot_data_or_none()
    if share is not None:
        if name == share.name:
            found.append(share)
        if (share / "robots" / name).is_dir():
            found.append(share / "robots" / name)
    if name.isidentifier():
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        for location in (spec.submodule_search_locations or []) if spec is not None else []:
            if Path(location).is_dir():
                found.append(Path(location))
    for entry in _env_folders("ROS_PACKAGE_PATH"):
        if entry.name == name and entry.is_dir():
            found.append(entry)
        if (entry / name).is_dir():
            found.append(entry / name)
    for prefix in _env_folders("AMENT_PREFIX_PATH"):
        if (prefix / "share" / name).is_dir():
            found.append(prefix / "share" / name)
    return tuple(dict.fromkeys(found))


def package_file(name: str, rest: str) -> Path | None:
    """The file ``rest`` (a relative ``/``-separated path) of the installed package ``name``
    (the first of :func:`package_locations` that holds it), or None."""
    relative = rest.lstrip("/")
    if not relative:
        return None
    for location in package_locations(name):
        candidate = location / relative
        if candidate.is_file():
            return candidate
    return None


def split_package_uri(uri: str) -> tuple[str, str] | None:
    """``package://NAME/rest`` -> ``(NAME, rest)`` (extra slashes after ``package:`` are
    tolerated, as in ``package:///NAME/rest``); None for any other text."""
    if not uri.startswith(PACKAGE_SCHEME):
        return None
    name, _, rest = uri.removeprefix(PACKAGE_SCHEME).lstrip("/").partition("/")
    return (name, rest) if name else None


def mesh_packages(xml: str) -> tuple[str, ...]:
    """The package names ``NAME`` of every ``package://NAME/...`` URI in a URDF text, in order
    of first appearance."""
    return tuple(dict.fromkeys(_PACKAGE_URI.findall(xml)))


def package_dirs(urdf: Path, xml: str) -> tuple[Path, ...]:
    """The folders the mesh URIs of a URDF resolve against, without environment variables.

    ``package://NAME/rest`` is looked up as ``DIR/NAME/rest`` for each folder ``DIR`` returned
    (the convention of Pinocchio's ``package_dirs``, of :func:`resolve_package_uri` for MuJoCo,
    and so of meshcat, which draws the files Pinocchio found); a relative mesh path as
    ``DIR/path``. The folders, first match first: the URDF's own folder (relative paths); for
    every ``NAME`` used in ``xml``, each ancestor of the URDF file (as given and with symlinks
    resolved) holding a folder ``NAME`` -- so a package is found from inside itself or from a
    sibling package -- then the parent of each of :func:`package_locations` ``(NAME)``
    (example-robot-data's ``share/`` for ``package://example-robot-data/robots/...``, its
    ``robots/`` for ``package://<x>_description/...``, installed Python packages, and
    ``ROS_PACKAGE_PATH`` / ``AMENT_PREFIX_PATH`` when set).

    This is the one place package folders are computed; :func:`retarget.model.urdf_tree.
    process_urdf` stores the result as ``UrdfSource.package_dirs``.
    """
    folder = urdf.expanduser().absolute().parent
    dirs = [folder]
    names = mesh_packages(xml)
    if names:
        starts = dict.fromkeys((folder, folder.resolve()))
        ancestors = [a for start in starts for a in (start, *start.parents)]
        for name in names:
            dirs += [a for a in ancestors if (a / name).is_dir()]
            dirs += [location.parent for location in package_locations(name)]
    return tuple(dict.fromkeys(dirs))


def resolve_package_uri(uri: str, package_dirs: Sequence[Path]) -> str | None:
    """A real file path for a mesh URI of a URDF, or None if no such file exists.

    ``package://NAME/rest`` is ``DIR/NAME/rest`` for the first package folder ``DIR`` holding
    it (see :func:`package_dirs`); ``file://PATH`` and absolute paths are taken as they are; a
    relative path is ``DIR/path``.
    """
    if uri.startswith("file://"):
        uri = uri.removeprefix("file://")
    parts = split_package_uri(uri)
    if parts is None:
        if uri.startswith(PACKAGE_SCHEME) or not uri:
            return None
        path = Path(uri)
        if path.is_absolute():
            return str(path) if path.is_file() else None
        relative = path
    else:
        relative = Path(parts[0], parts[1])
    for folder in package_dirs:
        if (folder / relative).is_file():
            return str(folder / relative)
    return None


def _site_folders() -> list[Path]:
    """The ``site-packages`` / ``dist-packages`` folders on ``sys.path`` (where installed
    Python distributions live; the current folder and source trees are not among them)."""
    folders = []
    for entry in sys.path:
        path = Path(entry) if entry else None
        if path is not None and path.name in ("site-packages", "dist-packages") and path.is_dir():
            folders.append(path.resolve())
    return list(dict.fromkeys(folders))


def _relative(path: Path, folder: Path) -> str | None:
    try:
        return path.relative_to(folder).as_posix()
    except ValueError:
        return None


def portable_reference(path: Path) -> str:
    """The form of a model file path a descriptor's ``urdf`` field should store: one that
    still works after a reinstall, in another virtual environment or on another machine.

    - ``retarget:FILE`` for a file of the project's ``urdf/`` folder;
    - ``example-robot-data:REL`` for a file under example-robot-data's ``robots/`` folder;
    - ``package://NAME/REL`` for a file inside an installed Python package or distribution
      folder ``NAME`` (a top-level folder of a ``site-packages``), or inside a ROS-style
      package (the nearest ancestor holding a ``package.xml``, found through
      ``ROS_PACKAGE_PATH`` / ``AMENT_PREFIX_PATH``) -- only when :func:`package_file` resolves
      the reference back to this very file;
    - else ``str(path)`` unchanged.

    :func:`retarget.model.urdf_tree.resolve_urdf` reads each form back.
    """
    resolved = path.expanduser().resolve()
    rel = _relative(resolved, urdf_dir().resolve())
    if rel is not None:
        return f"{RETARGET_SCHEME}{rel}"
    share = _example_robot_data_or_none()
    if share is not None:
        rel = _relative(resolved, (share / "robots").resolve())
        if rel is not None:
            return f"{EXAMPLE_ROBOT_DATA_SCHEME}{rel}"
    candidates: list[tuple[str, str]] = []
    for site in _site_folders():
        rel = _relative(resolved, site)
        if rel is not None and "/" in rel:
            name, _, rest = rel.partition("/")
            candidates.append((name, rest))
    for ancestor in resolved.parents:
        if (ancestor / "package.xml").is_file():
            inside = _relative(resolved, ancestor)
            if inside:
                candidates.append((ancestor.name, inside))
            break
    for name, rest in candidates:
        found = package_file(name, rest)
        if found is not None and found.resolve() == resolved:
            return f"{PACKAGE_SCHEME}{name}/{rest}"
    return str(path)
