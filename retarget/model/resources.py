"""Where the packaged data lives: descriptors (robots/), URDFs (urdf/), bundled recordings.

In an installed package these are the sub-packages ``retarget.robots``, ``retarget.urdf`` and
``retarget.data``; in a source checkout that was not installed they are the repository's
top-level ``robots/`` and ``urdf/`` folders.

It also owns the package forms of model files: :func:`portable_reference` turns a URDF path
into the reference a descriptor stores (``retarget:FILE``, ``example-robot-data:PATH``,
``package://NAME/PATH``), and :func:`package_dirs` gives the folders a URDF's
``package://NAME/...`` mesh URIs resolve against without ``ROS_PACKAGE_PATH``.

Containment: a reference never resolves outside the folder it belongs to.

- ``retarget:FILE`` must lie inside the project's ``urdf/`` folder, ``example-robot-data:PATH``
  inside example-robot-data's ``robots/`` folder, ``package://NAME/PATH`` (as a descriptor's
  model or as a mesh) inside the folder of the package ``NAME``;
- a mesh given as a relative path, an absolute path or ``file://PATH`` must lie below one of
  the model's :func:`package_dirs`: the URDF's own folder, its ROS package (the nearest folder
  above it that holds a ``package.xml``), and the folders that hold the packages its
  ``package://`` URIs name.

"Inside" is checked twice: on the path with ``..`` taken lexically (a path may not climb out)
and on the real path (a symbolic link may not lead out, except into a package folder of the
same name, as a ROS 2 symlink install makes). :func:`mesh_problem` says why a
mesh is refused; :func:`resolve_package_uri` never returns a refused file.

:class:`NativeOutput` captures what the C and C++ libraries (urdfdom, Pinocchio, MuJoCo) print
on the process's standard error while a model is built, so the caller can fold it into its one
error line. Nothing here touches the file system at import.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import re
import sys
import tempfile
import threading
import warnings
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import IO

from retarget.errors import DescriptorError
from retarget.io.bundled import package_dir

_REPO_ROOT = Path(__file__).resolve().parents[2]

#: prefixes of the reference forms a descriptor's ``urdf`` field accepts (besides a path)
RETARGET_SCHEME = "retarget:"
EXAMPLE_ROBOT_DATA_SCHEME = "example-robot-data:"
PACKAGE_SCHEME = "package://"
_PACKAGE_URI = re.compile(r"package://+([^/\s\"'<>]+)/")
#: what a package name may be: a ROS package, a Python distribution folder, example-robot-data
_PACKAGE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*")
#: the containment rule of mesh references, as error messages state it
MESH_RULE = (
    "accepted: package://NAME/PATH inside the package NAME, or a relative or absolute path "
    "below the URDF's folder, its ROS package (the folder with the package.xml) or a folder "
    "that holds the packages it names"
)


#: the limits of a model file, URDF or MJCF, checked before Pinocchio or MuJoCo reads it (see
#: :mod:`retarget.model.urdf_tree`): file size [bytes]; links and joints (the largest
#: example-robot-data robot has 130 links; MuJoCo and Pinocchio take seconds from a few
#: thousand); links on a path from the root (MuJoCo's compile time grows with its square);
#: |x| of lengths [m], angles [rad], axes, joint limits, mimic factors; |x| of masses [kg],
#: inertias [kg m^2], efforts, velocities, damping, friction
MAX_MODEL_BYTES = 16 * 1024 * 1024
MAX_LINKS = 1000
MAX_JOINTS = 1000
MAX_TREE_DEPTH = 64
MAX_GEOMETRY = 1e4
MAX_PHYSICAL = 1e9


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


def _is_dir(path: Path) -> bool:
    """``path.is_dir()``, False for a path the system cannot take (too long, a NUL)."""
    try:
        return path.is_dir()
    except (OSError, ValueError):
        return False


def _is_file(path: Path) -> bool:
    """``path.is_file()``, False for a path the system cannot take (too long, a NUL)."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def _resolved(path: Path) -> Path:
    """``path.resolve()``, or ``path`` itself where symbolic links loop."""
    try:
        return path.resolve()
    except (OSError, RuntimeError):
        return path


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
    if not is_package_name(name):
        return ()
    found: list[Path] = []
    share = _example_robot_data_or_none()
    if share is not None:
        if name == share.name:
            found.append(share)
        if _is_dir(share / "robots" / name):
            found.append(share / "robots" / name)
    if name.isidentifier():
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        for location in (spec.submodule_search_locations or []) if spec is not None else []:
            if _is_dir(Path(location)):
                found.append(Path(location))
    for entry in _env_folders("ROS_PACKAGE_PATH"):
        if entry.name == name and _is_dir(entry):
            found.append(entry)
        if _is_dir(entry / name):
            found.append(entry / name)
    for prefix in _env_folders("AMENT_PREFIX_PATH"):
        if _is_dir(prefix / "share" / name):
            found.append(prefix / "share" / name)
    return tuple(dict.fromkeys(found))


def is_package_name(name: str) -> bool:
    """True for a name a package folder may have (letters, digits, ``_``, ``.``, ``-``, not
    starting with a dot): never ``..``, a path or an empty name."""
    return _PACKAGE_NAME.fullmatch(name) is not None


def inside(path: Path, folder: Path) -> bool:
    """True if ``path`` lies in ``folder`` (or is it), both with ``..`` taken lexically and
    with symbolic links followed (the file may not exist yet).

    The real path is compared only when a link lies between ``folder`` and ``path`` (or a
    ``..`` could follow one), so the common case costs one ``lstat`` per component below
    ``folder``.
    """
    try:
        lexical, top = Path(os.path.abspath(path)), os.path.abspath(folder)
        if not lexical.is_relative_to(top):
            return False
        if ".." not in Path(path).parts:
            current = top
            for part in lexical.relative_to(top).parts:
                current = os.path.join(current, part)
                if os.path.islink(current):
                    break
            else:
                return True
        return Path(os.path.realpath(path)).is_relative_to(os.path.realpath(folder))
    except (OSError, ValueError):  # a path the system cannot take (NUL, too long, loops)
        return False


def _lexically(path: Path, folder: Path) -> bool:
    """``path`` in ``folder`` with ``..`` taken lexically (symbolic links not followed)."""
    try:
        return Path(os.path.abspath(path)).is_relative_to(os.path.abspath(folder))
    except (OSError, ValueError):
        return False


def contained(path: Path, folder: Path) -> bool:
    """:func:`inside`, or a file reached through a symbolic link into a package folder of the
    same name elsewhere (a folder named like ``folder`` holding a ``package.xml``: a ROS 2
    ``colcon build --symlink-install`` links the installed files to the sources)."""
    if inside(path, folder):
        return True
    try:
        real = Path(os.path.realpath(path))
    except (OSError, ValueError):
        return False
    package = own_package(real)
    return package is not None and package.name == folder.name and inside(real, package)


def climbs_out(rest: str) -> bool:
    """True if a ``/``-separated relative path leaves its folder (``..`` past the top)."""
    depth = 0
    for part in rest.split("/"):
        if part == "..":
            depth -= 1
            if depth < 0:
                return True
        elif part not in ("", "."):
            depth += 1
    return False


def package_file(name: str, rest: str) -> Path | None:
    """The file ``rest`` (a relative ``/``-separated path) of the installed package ``name``
    (the first of :func:`package_locations` that holds it), or None; never a file outside the
    package folder (``..`` past its top, or a symbolic link out of it)."""
    relative = rest.lstrip("/")
    if not relative or climbs_out(relative) or "\0" in relative:
        return None
    for location in package_locations(name):
        candidate = location / relative
        if _is_file(candidate) and contained(candidate, location):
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
    of first appearance (names no package can have, such as ``..``, are left out)."""
    return tuple(n for n in dict.fromkeys(_PACKAGE_URI.findall(xml)) if is_package_name(n))


def own_package(urdf: Path) -> Path | None:
    """The ROS package a model file belongs to: the nearest folder above it holding a
    ``package.xml``, or None."""
    for folder in urdf.expanduser().absolute().parents:
        if _is_file(folder / "package.xml"):
            return folder
    return None


def package_dirs(urdf: Path, xml: str) -> tuple[Path, ...]:
    """The folders the mesh URIs of a URDF resolve against, without environment variables.

    ``package://NAME/rest`` is looked up as ``DIR/NAME/rest`` for each folder ``DIR`` returned
    (the convention of Pinocchio's ``package_dirs``, of :func:`resolve_package_uri` for MuJoCo,
    and so of meshcat, which draws the files Pinocchio found); a relative mesh path as
    ``DIR/path``. The folders, first match first: the URDF's own folder (relative paths); its
    ROS package (:func:`own_package`), if any; for every ``NAME`` used in ``xml``, each
    ancestor of the URDF file (as given and with symlinks resolved) holding a package folder
    ``NAME``: one with a ``package.xml``, the URDF's own package (the folder ``NAME`` the URDF
    lies in) or a sibling of it (the layout of a workspace; never at the file-system root) --
    then the parent of each of :func:`package_locations` ``(NAME)`` (example-robot-data's
    ``share/`` for ``package://example-robot-data/robots/...``, its ``robots/`` for
    ``package://<x>_description/...``, installed Python packages, and ``ROS_PACKAGE_PATH`` /
    ``AMENT_PREFIX_PATH`` when set).

    These folders are also the bounds of the model's plain mesh paths (see the module
    docstring). This is the one place package folders are computed;
    :func:`retarget.model.urdf_tree.process_urdf` stores the result as
    ``UrdfSource.package_dirs``.
    """
    folder = urdf.expanduser().absolute().parent
    dirs = [folder]
    own = own_package(urdf)
    if own is not None:
        dirs.append(own)
    names = mesh_packages(xml)
    if names:
        starts = dict.fromkeys((folder, _resolved(folder)))
        ancestors = [a for start in starts for a in (start, *start.parents)]
        inner = set(ancestors)  # the URDF's folder and every folder above it
        workspaces = {a for a in ancestors for n in names if a / n in inner}
        if own is not None:
            workspaces.add(own.parent)
        workspaces -= {Path(a.anchor) for a in ancestors}
        for name in names:
            for a in ancestors:
                package = a / name
                if _is_dir(package) and (
                    a in workspaces or package in inner or _is_file(package / "package.xml")
                ):
                    dirs.append(a)
            dirs += [location.parent for location in package_locations(name)]
    return tuple(dict.fromkeys(dirs))


def _mesh_candidates(
    uri: str, package_dirs: Sequence[Path], bound: bool = True
) -> tuple[list[tuple[Path, Path]], str]:
    """The files a mesh URI may mean, each with the folder it must stay in, first match
    first; or no candidate and the reason it is refused. ``bound=False`` takes an absolute
    path as it is (the lookup), ``True`` bounds it by ``package_dirs`` too (the rule)."""
    if "\0" in uri:
        return [], "it holds a NUL character"
    parts = split_package_uri(uri)
    if parts is not None:
        name, rest = parts
        if not is_package_name(name):
            return [], f"{name!r} is not a package name"
        rest = rest.lstrip("/")
        if climbs_out(rest):
            return [], f"its path climbs out of the package {name!r}"
        return [(folder / name / rest, folder / name) for folder in package_dirs], ""
    if uri.startswith(PACKAGE_SCHEME):
        return [], "it names no package"
    path = Path(uri.removeprefix("file://"))
    if not str(path) or str(path) == ".":
        return [], "it names no file"
    if path.is_absolute() and not bound:
        return [(path, Path(path.anchor))], ""
    candidates = [path] if path.is_absolute() else [folder / path for folder in package_dirs]
    found: list[tuple[Path, Path]] = []
    for candidate in candidates:
        root = next((folder for folder in package_dirs if _lexically(candidate, folder)), None)
        if root is not None:
            found.append((candidate, root))
    if not found:
        return [], "it lies outside the model's folders"
    return found, ""


def mesh_problem(uri: str, package_dirs: Sequence[Path]) -> str | None:
    """Why a mesh URI of a model is refused (see the module docstring), or None when it stays
    inside its package or the model's folders (whether or not the file exists).

    A file found first through a symbolic link that leads out of its folder is refused too.
    :func:`retarget.model.urdf_tree.process_urdf` refuses a model with such a mesh.
    """
    found, problem = _mesh_candidates(uri, package_dirs)
    if problem:
        return problem
    for candidate, root in found:
        if _is_file(candidate):
            if contained(candidate, root):
                return None
            real = os.path.realpath(candidate)
            return f"it leads out of {root} (through a symbolic link) to {real}"
    return None


def resolve_package_uri(uri: str, package_dirs: Sequence[Path]) -> str | None:
    """A real file path for a mesh URI of a URDF, or None if no such file exists.

    ``package://NAME/rest`` is ``DIR/NAME/rest`` for the first package folder ``DIR`` holding
    it (see :func:`package_dirs`), never a file outside ``DIR/NAME``; a relative path is
    ``DIR/path`` inside one of the folders; ``file://PATH`` and absolute paths are taken as
    they are (the models :func:`retarget.model.urdf_tree.process_urdf` returns hold none
    outside their folders: :func:`mesh_problem`).
    """
    found, _ = _mesh_candidates(uri, package_dirs, bound=False)
    for candidate, root in found:
        if _is_file(candidate):
            return str(candidate) if contained(candidate, root) else None
    return None


#: at most this many bytes of a C library's output are read back, and this many characters
#: of it go into an error line
_NATIVE_READ = 1 << 16
_NATIVE_SHOWN = 300
_NATIVE_LOCK = threading.RLock()
#: urdfdom's "at line 148 in /project/urdfdom/.../joint.cpp" lines after each message
_SOURCE_LINE = re.compile(r"^at line \d+ in \S+$")


def native_summary(text: str, limit: int = _NATIVE_SHOWN) -> str:
    """What a C or C++ library printed, as one short clause: message lines joined by ``; ``
    (``Error:`` / ``WARNING:`` prefixes and urdfdom's source locations left out, repeats
    dropped), cut to ``limit`` characters."""
    seen: list[str] = []
    for raw in text.splitlines():
        line = " ".join(raw.split())
        for prefix in ("Error:", "ERROR:", "WARNING:", "Warning:"):
            line = line.removeprefix(prefix).strip()
        if line and not _SOURCE_LINE.match(line) and line not in seen:
            seen.append(line)
    summary = "; ".join(seen)
    return summary if len(summary) <= limit else summary[: limit - 3].rstrip() + "..."


class NativeOutput:
    """Capture, for the span of a ``with`` block, what native code (urdfdom, Pinocchio, MuJoCo)
    writes to the process's standard error, at the file-descriptor level.

    File descriptor 2 is pointed at a temporary file on entry and restored on exit (also when
    the block raises); Python warnings raised in the block (MuJoCo's bindings turn some of
    MuJoCo's warnings into ``UserWarning``) are taken too. The text is in :attr:`text` after
    the block, and :meth:`summary` shortens it for an error line. Blocks of all threads take
    one lock, so two captures never interleave; anything else the process writes to fd 2
    meanwhile lands in the capture too.
    When the block succeeds and ``note`` is given, what was captured is printed afterwards as
    one line ``note: NOTE: ...`` on ``sys.stderr`` (a library's warning is shown, shortened,
    instead of its raw lines); with ``note=None`` it is dropped. Where fd 2 cannot be
    duplicated (it is closed), nothing is captured.
    """

    def __init__(self, note: str | None = None) -> None:
        self.note = note
        self.text = ""
        self._saved: int | None = None
        self._file: IO[bytes] | None = None
        self._warnings: warnings.catch_warnings[list[warnings.WarningMessage]] | None = None
        self._caught: list[warnings.WarningMessage] = []

    def __enter__(self) -> NativeOutput:
        _NATIVE_LOCK.acquire()
        self._warnings = warnings.catch_warnings(record=True)
        self._caught = self._warnings.__enter__()
        warnings.simplefilter("always")
        try:
            sys.stderr.flush()
            self._file = tempfile.TemporaryFile(prefix="retarget-native-")
            self._saved = os.dup(2)
            os.dup2(self._file.fileno(), 2)
        except (OSError, ValueError, AttributeError):
            self._restore()
        return self

    def _restore(self) -> None:
        if self._warnings is not None:
            self._warnings.__exit__(None, None, None)
            self._warnings = None
        if self._saved is not None:
            os.dup2(self._saved, 2)
            os.close(self._saved)
            self._saved = None
        if self._file is not None:
            try:
                self._file.seek(0)
                self.text = self._file.read(_NATIVE_READ).decode("utf-8", errors="replace")
            finally:
                self._file.close()
                self._file = None
        if self._caught:
            lines = [str(w.message) for w in self._caught]
            self.text = "\n".join([self.text.rstrip("\n"), *lines]).lstrip("\n") + "\n"
            self._caught = []

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        try:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                sys.stderr.flush()
            self._restore()
        finally:
            _NATIVE_LOCK.release()
        if kind is None and self.note is not None and self.summary():
            print(f"note: {self.note}: {self.summary()}", file=sys.stderr)

    def summary(self) -> str:
        """The captured text shortened to one clause (:func:`native_summary`); ``""`` when
        nothing was printed."""
        return native_summary(self.text)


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
