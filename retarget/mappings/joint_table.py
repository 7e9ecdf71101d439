"""Joint-mapping tables: which master joint drives each slave joint, with sign, scale, offset.

One TOML file per master-slave pair, named ``MASTER__SLAVE.toml`` (two underscores), in a
``joint_maps/`` folder: the packaged ``robots/joint_maps`` or ``joint_maps/`` inside any
registry folder. Layout::

    master = "human"
    slave = "sdh8"
    description = "the paper's Table I"

    [joints]            # slave joint = its source
    f0_prox = { from = "thumb_abduction", sign = -1, scale = 1.0, offset = 0.0873 }
    f0_dist = "thumb_ip"            # short form: from = "thumb_ip", sign 1, scale 1, offset 0

Each slave joint follows ``q_slave = sign * scale * q_master + offset`` (radians, or metres for
prismatic joints; ``sign`` is 1 or -1, ``scale`` > 0, ``offset`` in the slave joint's unit).
Slave joints the table leaves out stay at the slave's origin. Loading checks every name against
both hands and names the file, the field and the valid choices in every error.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from retarget.errors import MappingError, choice_list, close_matches, quote, shorten
from retarget.io.limits import (
    MAX_TEXT_BYTES,
    NUMBER_RANGE,
    label_of,
    number_in_range,
    parse_toml_text,
    read_limited,
)
from retarget.model.registry import registry_folders
from retarget.model.resources import joint_maps_dir, robots_dir

if TYPE_CHECKING:
    from retarget.model.hand import Hand
    from retarget.model.registry import RegistryArg

TOP_KEYS = ("master", "slave", "description", "joints")
ENTRY_KEYS = ("from", "sign", "scale", "offset")
FOLDER = "joint_maps"


@dataclass(frozen=True)
class JointEntry:
    """One slave joint driven by one master joint: ``q_s = sign * scale * q_m + offset``."""

    slave: str
    master: str
    sign: float = 1.0
    scale: float = 1.0
    offset: float = 0.0

    @property
    def gain(self) -> float:
        """``sign * scale``."""
        return self.sign * self.scale


@dataclass(frozen=True)
class JointTable:
    """A validated joint-mapping table for the pair ``master`` -> ``slave``."""

    master: str
    slave: str
    entries: tuple[JointEntry, ...]
    description: str = ""
    source: Path | None = None


def table_filename(master: str, slave: str) -> str:
    """``MASTER__SLAVE.toml``."""
    return f"{master}__{slave}.toml"


def table_folders(registry: RegistryArg = None, hands: Iterable[Hand] = ()) -> list[Path]:
    """Folders searched for tables, first match wins: ``joint_maps/`` under the explicit
    ``registry`` folders, under ``RETARGET_REGISTRY`` and the per-user registry folder, beside
    the two hands' descriptors, then the packaged ``robots/joint_maps``."""
    if registry is None:
        explicit: list[Path] = []
    elif isinstance(registry, (str, Path)):
        explicit = [Path(registry)]
    else:
        explicit = [Path(p) for p in registry]
    folders = [p / FOLDER for p in explicit]
    folders += [p / FOLDER for p in registry_folders(None) if p != robots_dir()]
    for hand in hands:
        if hand.descriptor.source is not None:
            folders.append(hand.descriptor.source.parent / FOLDER)
    folders.append(joint_maps_dir())
    unique: list[Path] = []
    for folder in folders:
        if folder not in unique:
            unique.append(folder)
    return unique


def table_pairs(folders: Sequence[Path]) -> list[str]:
    """Every ``master -> slave`` pair with a table in ``folders``, sorted."""
    pairs = set()
    for folder in folders:
        if folder.is_dir():
            for path in folder.glob("*__*.toml"):
                master, _, slave = path.stem.partition("__")
                pairs.add(f"{master} -> {slave}")
    return sorted(pairs)


def locate_table(master: str, slave: str, folders: Sequence[Path]) -> Path | None:
    """The table file for ``master -> slave`` in ``folders`` (first match), or None."""
    name = table_filename(master, slave)
    for folder in folders:
        if (folder / name).is_file():
            return folder / name
    return None


def find_table(master: str, slave: str, folders: Sequence[Path]) -> Path:
    """The table file for ``master -> slave``; :class:`MappingError` lists the pairs that have one."""
    name = table_filename(master, slave)
    found = locate_table(master, slave, folders)
    if found is not None:
        return found
    pairs = table_pairs(folders)
    raise MappingError(
        f"no joint-mapping table for {master!r} -> {slave!r} (looked for {name} in "
        f"{', '.join(str(f) for f in folders)}); pairs with a table: "
        f"{', '.join(pairs) or '(none)'}; write one (see the README, 'Mapping methods') or pass "
        "table=PATH / --table PATH"
    )


def _fail(path: Path | str, field: str, message: str) -> MappingError:
    where = f"field {shorten(field, 120)!r}: " if field else ""
    return MappingError(f"joint table {label_of(path)}: {where}{message}")


def _hint(word: str, choices: Sequence[str]) -> str:
    """A did-you-mean clause for a short ``word`` (none for an absurdly long one)."""
    return close_matches(word, choices) if len(word) < 100 else ""


_KEY_LINE = re.compile(r"""^\s*(?:"([^"]+)"|'([^']+)'|([A-Za-z0-9_.-]+))\s*=""")


def _duplicate_joint(text: str) -> tuple[str, int, int] | None:
    """A slave joint named twice in the ``[joints]`` section: (name, first line, second line)."""
    section = ""
    seen: dict[str, int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if stripped.startswith("["):
            section = stripped.split("#", 1)[0].strip()
            continue
        if section != "[joints]":
            continue
        match = _KEY_LINE.match(line)
        if match:
            key = next(g for g in match.groups() if g is not None)
            if key in seen:
                return key, seen[key], number
            seen[key] = number
    return None


def _number(path: Path | str, field: str, value: Any) -> float:
    number = number_in_range(value)
    if number is None:
        raise _fail(path, field, f"expected {NUMBER_RANGE}, got {quote(value)}")
    return number


def parse_table(data: Mapping[str, Any], source: Path | str = "<table>") -> JointTable:
    """Validate the structure of a table (as read from TOML); names are checked by
    :func:`check_table` against the hands."""
    for key in data:
        if key not in TOP_KEYS:
            raise _fail(
                source,
                key,
                f"unknown field{_hint(key, TOP_KEYS)}; valid fields: {', '.join(TOP_KEYS)}",
            )
    names = {}
    for key in ("master", "slave"):
        value = data.get(key)
        if not isinstance(value, str) or not value:
            raise _fail(
                source, key, f"expected the {key} hand's name (a string), got {quote(value)}"
            )
        names[key] = value
    joints = data.get("joints")
    if not isinstance(joints, Mapping) or not joints:
        raise _fail(
            source,
            "joints",
            "expected a table of slave joints, e.g. [joints] f1_prox = "
            '{ from = "index_mcp", sign = 1, scale = 1.0, offset = 0.0 }',
        )
    entries = []
    for slave_joint, value in joints.items():
        field = f"joints.{slave_joint}"
        if isinstance(value, str):
            value = {"from": value}
        if not isinstance(value, Mapping):
            raise _fail(
                source,
                field,
                f"expected a master joint name or a table {{ from, sign, scale, offset }}, got "
                f"{quote(value)}",
            )
        for key in value:
            if key not in ENTRY_KEYS:
                raise _fail(
                    source,
                    f"{field}.{key}",
                    f"unknown field{_hint(key, ENTRY_KEYS)}; valid fields: {', '.join(ENTRY_KEYS)}",
                )
        master_joint = value.get("from")
        if not isinstance(master_joint, str) or not master_joint:
            raise _fail(
                source, f"{field}.from", f"expected a master joint name, got {quote(master_joint)}"
            )
        sign = _number(source, f"{field}.sign", value.get("sign", 1))
        if sign not in (1.0, -1.0):
            raise _fail(source, f"{field}.sign", f"must be 1 or -1, got {quote(value.get('sign'))}")
        scale = _number(source, f"{field}.scale", value.get("scale", 1.0))
        if scale <= 0:
            raise _fail(
                source, f"{field}.scale", f"must be > 0 (put the direction in 'sign'), got {scale}"
            )
        offset = _number(source, f"{field}.offset", value.get("offset", 0.0))
        entries.append(JointEntry(slave_joint, master_joint, sign, scale, offset))
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _fail(source, "description", f"expected a string, got {quote(description)}")
    return JointTable(
        master=names["master"],
        slave=names["slave"],
        entries=tuple(entries),
        description=description,
        source=Path(source) if not isinstance(source, Path) else source,
    )


def check_table(table: JointTable, master: Hand, slave: Hand) -> None:
    """Check the table's hands and every joint name against ``master`` and ``slave``."""
    where = table.source or "<table>"
    for key, hand in (("master", master), ("slave", slave)):
        if getattr(table, key) != hand.name:
            raise _fail(
                where,
                key,
                f"the table is for {quote(table.master, 60)} -> {quote(table.slave, 60)}, but "
                "the mapping is "
                f"{master.name!r} -> {slave.name!r}",
            )
    slave_mimic = {m.name: m.leader for m in slave.source.mimic}
    master_mimic = {m.name: m.leader for m in master.source.mimic}
    for entry in table.entries:
        field = f"joints.{entry.slave}"
        if entry.slave in slave_mimic:
            raise _fail(
                where,
                field,
                f"{quote(entry.slave, 80)} is a mimic joint of hand {slave.name!r} (it follows "
                f"{slave_mimic[entry.slave]!r}); map its leader instead",
            )
        if entry.slave not in slave.joint_names:
            raise _fail(
                where,
                field,
                f"unknown slave joint {quote(entry.slave, 80)} of hand {slave.name!r}"
                f"{_hint(entry.slave, slave.joint_names)}; slave joints: "
                f"{choice_list(slave.joint_names)}",
            )
        if entry.master in master_mimic:
            raise _fail(
                where,
                f"{field}.from",
                f"{quote(entry.master, 80)} is a mimic joint of hand {master.name!r} (it follows "
                f"{master_mimic[entry.master]!r}); use its leader",
            )
        if entry.master not in master.joint_names:
            raise _fail(
                where,
                f"{field}.from",
                f"unknown master joint {quote(entry.master, 80)} of hand {master.name!r}"
                f"{_hint(entry.master, master.joint_names)}; master joints: "
                f"{choice_list(master.joint_names)}",
            )


def load_table(path: str | Path) -> JointTable:
    """Read and structurally validate a table file (names are checked by :func:`check_table`);
    bounded: at most 4 MiB, 32 levels deep, every number finite within +-1e12."""
    path = Path(path)
    label = f"joint table {label_of(path)}"
    raw = read_limited(path, MappingError, label, limit=MAX_TEXT_BYTES, kind="joint table (TOML)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MappingError(f"{label}: cannot be read: {exc.reason}") from None
    duplicate = _duplicate_joint(text)
    if duplicate is not None:
        joint, first, second = duplicate
        raise _fail(
            path,
            f"joints.{joint}",
            f"slave joint {quote(joint, 80)} is set twice (lines {first} and {second}); each "
            "slave joint takes one source",
        )
    data = parse_toml_text(text, MappingError, label)
    return parse_table(data, source=path)
