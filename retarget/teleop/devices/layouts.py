"""Device layouts: a declared mapping from a device's columns onto a hand model's joints.

A layout is a TOML file (the shipped ones are in ``retarget/teleop/layouts/``)::

    name = "cyberglove22"
    hand = "human"                 # the hand whose joints it produces
    unit = "deg"                   # unit of the device columns: "deg" or "rad"
    leading = ["year", ...]        # optional: columns before the data in text recordings
    columns = ["thumb_rotate", ...]  # the device's data columns, in stream order
    [joints]                       # every joint of the hand, exactly once
    index_mcp = { column = "index_mpj" }
    pinkie_abduction = { columns = ["ring_middle_abduction", "pinkie_ring_abduction"] }
    thumb_rotate = { column = "T-TMCJ", scale = -0.58, offset = -0.1 }
    middle_abduction = { value = 0.0 }

Each joint is ``scale * sum(columns)`` (the sum in radians after converting from ``unit``)
``+ offset`` [rad], or the constant ``value`` [rad]. ``scale`` defaults to 1 (its sign is the
sign convention), ``offset`` to 0. Sums express relative sensors (a CyberGlove abduction
sensor measures the angle between two neighbouring fingers). The whole layout is one affine
map ``q = x @ W.T + b``, applied to one frame (m,) or many (T, m).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.errors import (
    DeviceDataError,
    LayoutError,
    close_matches,
    plain_list,
    quote,
    shorten,
)
from retarget.io.bundled import data_dir
from retarget.io.limits import (
    MAX_COLUMNS,
    MAX_DATA_BYTES,
    MAX_NUMBER,
    MAX_TEXT_BYTES,
    NUMBER_RANGE,
    label_of,
    number_in_range,
    parse_toml_text,
    path_is_file,
    read_limited,
)

if TYPE_CHECKING:
    from retarget.model.hand import Hand

FloatArray = NDArray[np.float64]
UNITS = {"deg": math.pi / 180.0, "rad": 1.0}
_TOP_KEYS = ("name", "description", "hand", "unit", "leading", "columns", "joints")
_JOINT_KEYS = ("column", "columns", "scale", "offset", "value")


def layouts_dir() -> Path:
    """The folder of the shipped layouts."""
    return data_dir() / "layouts"


def layout_names() -> list[str]:
    """The names of the shipped layouts."""
    return sorted(p.stem for p in layouts_dir().glob("*.toml"))


@dataclass(frozen=True)
class JointSource:
    """How one joint is computed: ``scale * sum(columns) + offset`` [rad], or a constant
    (``columns`` empty, the value in ``offset``)."""

    joint: str
    columns: tuple[str, ...]
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class DeviceLayout:
    """A device's columns mapped onto the joints of ``hand``; see the module docstring."""

    name: str
    hand: str
    unit: str
    columns: tuple[str, ...]
    joints: tuple[JointSource, ...]
    leading: tuple[str, ...] = ()
    description: str = ""
    source: str = "<memory>"

    def __post_init__(self) -> None:
        if self.unit not in UNITS:
            raise LayoutError(
                f"{label_of(self.source)}: field 'unit': {quote(self.unit, 60)} is not a unit; "
                f"units: {', '.join(UNITS)}"
            )
        source = label_of(self.source)
        if len(set(self.columns)) != len(self.columns) or not self.columns:
            raise LayoutError(f"{source}: field 'columns' must name at least one column, each once")
        for what, count in (("columns", len(self.columns)), ("joints", len(self.joints))):
            if count > MAX_COLUMNS:
                raise LayoutError(
                    f"{source}: field {what!r} has {count:,} entries; at most {MAX_COLUMNS:,}"
                )
        known = set(self.columns)
        seen: set[str] = set()
        for spec in self.joints:
            where = f"{source}: field {shorten('joints.' + spec.joint, 120)!r}"
            if spec.joint in seen:
                raise LayoutError(f"{source}: joint {quote(spec.joint, 80)} is given twice")
            seen.add(spec.joint)
            for column in spec.columns:
                if column not in known:
                    hint = close_matches(column, self.columns) if len(column) < 100 else ""
                    raise LayoutError(
                        f"{where}: unknown column {quote(column, 80)}{hint}; columns: "
                        f"{shorten(plain_list(self.columns, 40), 600)}"
                    )
            if number_in_range(spec.scale) is None or number_in_range(spec.offset) is None:
                raise LayoutError(f"{where}: scale and offset must be {NUMBER_RANGE}")

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints this layout produces, in declaration order."""
        return tuple(s.joint for s in self.joints)

    def matrix(self, joint_names: Sequence[str]) -> tuple[FloatArray, FloatArray]:
        """``(W, b)`` with ``q = x @ W.T + b`` in the order ``joint_names`` (every joint of the
        layout, each once). ``x`` holds the device columns in :attr:`columns` order, in
        :attr:`unit`; ``q`` is in radians."""
        by_joint = {s.joint: s for s in self.joints}
        missing = [j for j in joint_names if j not in by_joint]
        extra = [j for j in by_joint if j not in joint_names]
        if missing or extra:
            parts = []
            if missing:
                parts.append(f"joints missing from the layout: {plain_list(missing, 40)}")
            if extra:
                parts.append(f"joints the hand does not have: {plain_list(extra, 40)}")
            raise LayoutError(
                f"{label_of(self.source)}: layout {quote(self.name, 60)} does not fit the hand's "
                f"joints: {shorten('; '.join(parts), 600)}; give every joint of "
                f"{quote(self.hand, 60)} exactly once (a constant with {{ value = ... }})"
            )
        factor = UNITS[self.unit]
        index = {column: k for k, column in enumerate(self.columns)}
        w = np.zeros((len(joint_names), len(self.columns)))
        b = np.zeros(len(joint_names))
        for row, joint in enumerate(joint_names):
            spec = by_joint[joint]
            for column in spec.columns:
                w[row, index[column]] += spec.scale * factor
            b[row] = spec.offset
        return w, b

    def mapper(self, hand: Hand) -> LayoutMapper:
        """The affine map from device columns to ``hand``'s joint vector."""
        w, b = self.matrix(hand.joint_names)
        return LayoutMapper(self, w, b)


@dataclass(frozen=True)
class LayoutMapper:
    """A layout bound to a hand: :meth:`__call__` maps device values to joint values [rad]."""

    layout: DeviceLayout
    weights: FloatArray
    offset: FloatArray

    def __call__(self, values: ArrayLike) -> FloatArray:
        """Device values (m,) or (T, m) in the layout's unit -> joint values (n,) or (T, n)."""
        x = np.asarray(values, dtype=float)
        m = len(self.layout.columns)
        if x.ndim not in (1, 2) or x.shape[-1] != m:
            raise DeviceDataError(
                f"layout {self.layout.name!r}: expected {m} device values per frame, got "
                f"shape {x.shape}"
            )
        out: FloatArray = x @ self.weights.T + self.offset
        return out


def _layout_number(raw: dict[str, Any], key: str, default: float, where: str) -> float:
    value = raw.get(key, default)
    number = number_in_range(value)
    if number is None:
        raise LayoutError(f"{where}: {key!r} must be {NUMBER_RANGE}, got {quote(value, 60)}")
    return number


def _joint_source(joint: str, raw: Any, source: str) -> JointSource:
    where = f"{source}: field {shorten('joints.' + joint, 120)!r}"
    if not isinstance(raw, dict):
        raise LayoutError(
            f'{where}: expected a table like {{ column = "NAME" }}, {{ columns = [...] }} '
            "or {{ value = 0.0 }}"
        )
    unknown = [k for k in raw if k not in _JOINT_KEYS]
    if unknown:
        hint = close_matches(unknown[0], _JOINT_KEYS) if len(unknown[0]) < 100 else ""
        raise LayoutError(
            f"{where}: unknown key {quote(unknown[0], 60)}{hint}; keys: {', '.join(_JOINT_KEYS)}"
        )
    kinds = [k for k in ("column", "columns", "value") if k in raw]
    if len(kinds) != 1:
        raise LayoutError(f"{where}: give exactly one of 'column', 'columns' or 'value'")
    if "value" in raw:
        if "scale" in raw or "offset" in raw:
            raise LayoutError(f"{where}: a constant 'value' takes no scale or offset")
        return JointSource(joint, (), 1.0, _layout_number(raw, "value", 0.0, where))
    if "column" in raw:
        columns: tuple[Any, ...] = (raw["column"],)
    elif isinstance(raw["columns"], list):
        columns = tuple(raw["columns"])
    else:
        columns = ()
    if not columns or not all(isinstance(c, str) for c in columns):
        raise LayoutError(f"{where}: columns must be one or more column names")
    return JointSource(
        joint,
        columns,
        _layout_number(raw, "scale", 1.0, where),
        _layout_number(raw, "offset", 0.0, where),
    )


def _text_field(data: dict[str, Any], key: str, default: str | None, source: str) -> str:
    value = data.get(key, default)
    if not isinstance(value, str):
        raise LayoutError(f"{source}: field {key!r} must be a string, got {quote(value, 60)}")
    return value


def parse_layout(data: dict[str, Any], source: str) -> DeviceLayout:
    """A layout from parsed TOML ``data``; ``source`` names the file in error messages."""
    label = label_of(source)
    unknown = [k for k in data if k not in _TOP_KEYS]
    if unknown:
        hint = close_matches(unknown[0], _TOP_KEYS) if len(unknown[0]) < 100 else ""
        raise LayoutError(
            f"{label}: unknown field {quote(unknown[0], 60)}{hint}; fields: {', '.join(_TOP_KEYS)}"
        )
    for key in ("name", "hand", "columns", "joints"):
        if key not in data:
            raise LayoutError(f"{label}: field {key!r} is required")
    columns = data["columns"]
    leading = data.get("leading", [])
    for key, value in (("columns", columns), ("leading", leading)):
        if not isinstance(value, list) or not all(isinstance(c, str) for c in value):
            raise LayoutError(f"{label}: field {key!r} must be a list of column names")
    if not isinstance(data["joints"], dict):
        raise LayoutError(f"{label}: field 'joints' must be a table of joint = {{ ... }}")
    if len(data["joints"]) > MAX_COLUMNS or len(columns) + len(leading) > MAX_COLUMNS:
        raise LayoutError(
            f"{label}: more than {MAX_COLUMNS:,} joints or columns; a layout may have at most "
            f"{MAX_COLUMNS:,} of each"
        )
    joints = tuple(_joint_source(j, raw, label) for j, raw in data["joints"].items())
    return DeviceLayout(
        name=_text_field(data, "name", None, label),
        hand=_text_field(data, "hand", None, label),
        unit=_text_field(data, "unit", "rad", label),
        columns=tuple(columns),
        joints=joints,
        leading=tuple(leading),
        description=_text_field(data, "description", "", label),
        source=source,
    )


def load_layout(name_or_path: str | Path) -> DeviceLayout:
    """A shipped layout by name (:func:`layout_names`) or a layout TOML file by path (bounded:
    at most 4 MiB, 32 levels deep, every number finite within +-1e12)."""
    text = str(name_or_path)
    path = Path(text)
    if not (text.endswith(".toml") or path_is_file(path)):
        path = layouts_dir() / f"{text}.toml"
        if not path_is_file(path):
            names = layout_names()
            hint = close_matches(text, names) if len(text) < 100 else ""
            raise LayoutError(
                f"unknown layout {quote(text, 80)}{hint}; layouts: "
                f"{', '.join(names)} (or a path to a layout .toml file)"
            )
    label = label_of(path)
    raw = read_limited(
        path,
        LayoutError,
        label,
        limit=MAX_TEXT_BYTES,
        kind="layout (TOML)",
        missing=f"layout file not found: {label}",
    )
    try:
        content = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise LayoutError(f"{label}: not a valid TOML layout: {exc.reason}") from None
    data = parse_toml_text(content, LayoutError, label, bad="not a valid TOML layout")
    return parse_layout(data, str(path))


@dataclass(frozen=True)
class DeviceRecording:
    """Device values (T, m) in the layout's unit and their times (T,) [s] (relative to the
    first frame when the file has time fields, else frame index / ``rate``)."""

    values: FloatArray
    time: FloatArray
    source: str


def _clock_seconds(rows: FloatArray, leading: Sequence[str]) -> FloatArray | None:
    if not {"hour", "minute", "seconds"} <= set(leading):
        return None
    h, m, s = (rows[:, list(leading).index(k)] for k in ("hour", "minute", "seconds"))
    day = rows[:, list(leading).index("day")] if "day" in leading else 0.0
    with np.errstate(invalid="ignore", over="ignore"):  # non-finite times are refused next
        t = ((day * 24 + h) * 60 + m) * 60 + s
        return np.asarray(t - t[0], dtype=float)


def read_device_text(path: str | Path, layout: DeviceLayout, rate: float = 60.0) -> DeviceRecording:
    """Read a whitespace-separated device recording: ``layout.leading`` columns, then
    ``layout.columns``. Times come from hour/minute/seconds leading fields when present
    (relative to the first line), else from ``rate`` [Hz]. Bounded like every reader
    (:mod:`retarget.io.limits`: 512 MiB)."""
    path = Path(path)
    label = label_of(path)
    width = len(layout.leading) + len(layout.columns)
    rows: list[list[float]] = []
    raw = read_limited(path, DeviceDataError, label, limit=MAX_DATA_BYTES, kind="device text file")
    try:
        lines = raw.decode("utf-8").splitlines()
    except UnicodeDecodeError:
        raise DeviceDataError(f"{label}: not a text file") from None
    del raw
    for number, line in enumerate(lines, start=1):
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        if len(fields) != width:
            raise DeviceDataError(
                f"{label}: line {number} has {len(fields)} fields; layout "
                f"{quote(layout.name, 60)} expects {width} ({len(layout.leading)} leading + "
                f"{len(layout.columns)} data)"
            )
        try:
            rows.append([float(f) for f in fields])
        except ValueError:
            raise DeviceDataError(f"{label}: line {number}: a field is not a number") from None
    if not rows:
        raise DeviceDataError(f"{label}: no data lines")
    data = np.array(rows)
    time = _clock_seconds(data, layout.leading)
    if time is None:
        time = np.arange(len(data)) / rate
    if not np.all(np.isfinite(time)) or np.any(np.abs(time) > MAX_NUMBER):
        raise DeviceDataError(f"{label}: the time fields are not finite numbers")
    if np.any(np.diff(time) < 0):
        raise DeviceDataError(f"{label}: time goes backwards")
    return DeviceRecording(values=data[:, len(layout.leading) :], time=time, source=str(path))
