"""Property-based tests of every file the project reads (issue 13): descriptors, joint tables
and device layouts (TOML), calibration files (JSON), recordings (CSV and NPZ, and their
journals), wrist-pose streams, keypoint files, device text and the authors' XML.

Inputs are shipped or valid documents with a few fields replaced (huge integers, NaN, deep
nesting, long strings, wrong types), damaged bytes (cut, flipped, spliced) and arbitrary bytes.
For any of them the reader gives a valid result (whose invariants are checked) or a
:class:`RetargetError` whose message is one short line; any other exception fails the test.

Seeded (tests/conftest.py): the ``ci`` profile runs 150 inputs per property in the normal suite;
``RETARGET_FUZZ=1 pytest -m fuzz tests/fuzz/test_fuzz_files.py`` runs 20,000 per property.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import math
import re
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar
from xml.sax.saxutils import quoteattr

import numpy as np
import pytest
from hypothesis import event, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from retarget.errors import MAX_MESSAGE_CHARS, RetargetError
from retarget.io.bundled import demo_recording_path
from retarget.io.keypoints import read_keypoints
from retarget.io.limits import MAX_COLUMNS, MAX_NUMBER
from retarget.io.poses import read_pose_stream
from retarget.io.recorder import journal_path, read_recording_tolerant, recover_recording
from retarget.io.recording import read_recording
from retarget.mappings.joint_table import load_table
from retarget.model.calibration import load_calibration
from retarget.model.descriptor import descriptor_to_toml, load_descriptor, parse_descriptor
from retarget.model.resources import joint_maps_dir, robots_dir
from retarget.model.xml_import import import_xml, parse_xml, tags_from_xml
from retarget.teleop.devices.layouts import (
    DeviceLayout,
    JointSource,
    layouts_dir,
    load_layout,
    read_device_text,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

pytestmark = pytest.mark.fuzz
T = TypeVar("T")


# ----------------------------------------------------------------------------- the harness
@pytest.fixture(scope="module")
def scratch() -> Iterator[Path]:
    """One folder per module; each example overwrites its file (examples run one by one)."""
    with tempfile.TemporaryDirectory(prefix="retarget-fuzz-") as folder:
        for poses in robots_dir().glob("*_calibration_poses.csv"):  # descriptors' delta files
            shutil.copy(poses, folder)
        yield Path(folder)


def outcome(call: Callable[[], T]) -> T | None:
    """``call()``, or None when it raised a :class:`RetargetError` of one short line; any other
    exception propagates and fails the property."""
    try:
        result = call()
    except RetargetError as exc:
        text = str(exc)
        assert "\n" not in text and "\r" not in text, text[:300]
        assert len(text) <= MAX_MESSAGE_CHARS + 100, text[:300]
        event(f"refused: {type(exc).__name__}")
        return None
    event("read")
    return result


def put(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


class Raw(str):
    """Text put into a TOML / JSON / CSV document as it is: a number of any size, a fragment."""


# ----------------------------------------------------------------------------- values
HUGE_INTS = [10**400, -(10**400), 10**13, -(10**13), 2**63, -(2**64), 10**12, -(10**12)]
raw_numbers = st.sampled_from(
    [
        Raw("9" * 5000),
        Raw("-" + "1" * 4400),
        Raw("1e400"),
        Raw("-1e309"),
        Raw("1" + "0" * 400),
        Raw("0x7fffffffffffffffffff"),
        Raw("1_000_000_000_000_000"),
    ]
)
numbers: st.SearchStrategy[Any] = st.one_of(
    st.floats(-4, 4),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**6), 10**6),
    st.integers(),
    st.sampled_from([*HUGE_INTS, 1e300, -1e300, 1e13, 5e-324, -0.0]),
    raw_numbers,
)
words = st.sampled_from(
    [
        "",
        "curl",
        "-size",
        "spread",
        "-spread",
        "none",
        "size",
        "palm",
        "limits",
        "poses",
        "explicit",
        "right",
        "left",
        "hand",
        "arm",
        "thumb",
        "index",
        "f0_tip",
        "f1_prox",
        "human",
        "sdh8",
        "deg",
        "rad",
        "a",
        "x" * 300,
        "é\u0000\n\"'\\",
    ]
)
strings = st.one_of(words, st.text(max_size=12))


def nested(opener: str, n: int) -> Raw:
    """``n`` arrays or inline tables inside each other (TOML; JSON for arrays)."""
    if opener == "[":
        return Raw("[" * n + "1" + "]" * n)
    return Raw("{ a = " * n + "1" + " }" * n)


deep = st.builds(nested, st.sampled_from(["[", "{"]), st.integers(20, 1500))
scalars = st.one_of(numbers, st.booleans(), strings)
values = st.recursive(
    st.one_of(scalars, deep),
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(strings, inner, max_size=4)
    ),
    max_leaves=4,
)


# ----------------------------------------------------------------------------- documents
def leaf_paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path (keys and indices) into ``doc``, containers included."""
    paths = [prefix]
    if isinstance(doc, dict):
        for key, value in doc.items():
            paths += leaf_paths(value, (*prefix, key))
    elif isinstance(doc, list):
        for k, value in enumerate(doc):
            paths += leaf_paths(value, (*prefix, k))
    return paths


@st.composite
def mutated(draw: st.DrawFn, base: dict[str, Any]) -> dict[str, Any]:
    """``base`` with up to four changes: a node replaced, removed, or a key added."""
    doc = copy.deepcopy(base)
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 1, 2, 3, 4]))):
        path = draw(st.sampled_from(leaf_paths(doc)))
        action = draw(st.sampled_from(["replace", "replace", "delete", "add"]))
        if not path:
            if action == "add":
                doc[draw(strings)] = draw(values)
            continue
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        key = path[-1]
        if action == "replace":
            parent[key] = draw(values)
        elif action == "delete":
            del parent[key]
        elif isinstance(parent[key], dict):
            parent[key][draw(strings)] = draw(values)
        elif isinstance(parent[key], list):
            parent[key].append(draw(values))
    return doc


def toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def toml_value(value: Any) -> str:
    if isinstance(value, Raw):
        return str(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + " }"


def toml_text(doc: dict[str, Any]) -> str:
    """TOML for ``doc``: scalars and arrays first, then one ``[table]`` per top-level table."""
    lines = [f"{toml_key(k)} = {toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for key, table in doc.items():
        if isinstance(table, dict):
            lines.append(f"[{toml_key(key)}]")
            lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def json_text(value: Any) -> str:
    if isinstance(value, Raw):
        return str(value)
    if isinstance(value, float):
        return json.dumps(value, allow_nan=True)
    if value is None or isinstance(value, (bool, int, str)):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(json_text(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(str(k))}: {json_text(v)}" for k, v in value.items()) + "}"


@st.composite
def damaged(draw: st.DrawFn, data: bytes) -> bytes:
    """``data`` cut, with bytes flipped, or with a junk splice (or unchanged)."""
    kind = draw(st.sampled_from(["same", "same", "cut", "flip", "splice"]))
    if kind == "cut" and data:
        return data[: draw(st.integers(0, len(data) - 1))]
    if kind == "flip" and data:
        out = bytearray(data)
        for _ in range(draw(st.integers(1, 4))):
            k = draw(st.integers(0, len(out) - 1))
            out[k] = draw(st.integers(0, 255))
        return bytes(out)
    if kind == "splice":
        at = draw(st.integers(0, len(data)))
        return data[:at] + draw(st.binary(max_size=40)) + data[at:]
    return data


def documents(
    bases: list[dict[str, Any]], writer: Callable[[dict[str, Any]], str]
) -> st.SearchStrategy[bytes]:
    """A base document mutated and written (then maybe damaged), or arbitrary bytes."""
    written = st.sampled_from(bases).flatmap(mutated).map(lambda d: writer(d).encode())
    return st.one_of(written, written, written.flatmap(damaged), st.binary(max_size=300))


def toml_file(path: Path) -> dict[str, Any]:
    return tomllib.loads(path.read_text(encoding="utf-8"))


DESCRIPTORS = [toml_file(robots_dir() / f"{name}.toml") for name in ("sdh8", "human", "allegro")]
TABLES = [toml_file(joint_maps_dir() / "human__sdh8.toml")]
LAYOUTS = [toml_file(layouts_dir() / "cyberglove22.toml")]


# ----------------------------------------------------------------------------- TOML files
@given(data=documents(DESCRIPTORS, toml_text))
def test_descriptor_toml(scratch: Path, data: bytes) -> None:
    path = put(scratch / "hand.toml", data)
    descriptor = outcome(lambda: load_descriptor(path))
    if descriptor is None or descriptor.mirror_of is not None:
        return
    assert all(math.isfinite(v) and abs(v) <= MAX_NUMBER for v in descriptor.origin.values())
    assert all(v > 0 for v in descriptor.velocity_limits.values())
    # what `retarget add` writes reads back the same
    again = parse_descriptor(tomllib.loads(descriptor_to_toml(descriptor)), source=path)
    assert again == descriptor


@given(data=documents(TABLES, toml_text))
def test_joint_table_toml(scratch: Path, data: bytes) -> None:
    path = put(scratch / "human__sdh8.toml", data)
    table = outcome(lambda: load_table(path))
    if table is None:
        return
    for entry in table.entries:
        assert entry.sign in (1.0, -1.0) and 0 < entry.scale <= MAX_NUMBER
        assert math.isfinite(entry.offset) and abs(entry.offset) <= MAX_NUMBER


@given(data=documents(LAYOUTS, toml_text))
def test_layout_toml(scratch: Path, data: bytes) -> None:
    path = put(scratch / "layout.toml", data)
    layout = outcome(lambda: load_layout(path))
    if layout is None:
        return
    w, b = layout.matrix(layout.joint_names)
    assert w.shape == (len(layout.joints), len(layout.columns)) and np.isfinite(w).all()
    assert np.isfinite(b).all()


TEXT_LAYOUT = DeviceLayout(
    name="fuzz",
    hand="human",
    unit="deg",
    columns=("a", "b"),
    joints=(JointSource("j", ("a", "b"), 0.5),),
    leading=("hour", "minute", "seconds"),
)
device_lines = st.lists(
    st.lists(st.one_of(numbers.map(str), strings), min_size=0, max_size=6).map(" ".join),
    max_size=6,
).map(lambda lines: "\n".join(lines).encode("utf-8", "surrogatepass"))


device_rows = st.lists(
    st.lists(st.floats(-90, 90), min_size=2, max_size=2), min_size=1, max_size=5
).map(
    lambda rows: "".join(
        f"8 42 {k * 0.5:.2f} {a!r} {b!r}\n" for k, (a, b) in enumerate(rows)
    ).encode()
)


@given(
    data=st.one_of(
        device_rows,
        device_rows.flatmap(damaged),
        device_lines,
        device_lines.flatmap(damaged),
        st.binary(max_size=200),
    )
)
def test_device_text(scratch: Path, data: bytes) -> None:
    path = put(scratch / "glove.txt", data)
    recording = outcome(lambda: read_device_text(path, TEXT_LAYOUT))
    if recording is None:
        return
    assert recording.values.shape == (len(recording.time), 2)
    assert np.isfinite(recording.time).all() and np.all(np.diff(recording.time) >= 0)


# ----------------------------------------------------------------------------- JSON files
CALIBRATIONS = [
    {
        "format": "retarget-calibration/1",
        "hand": "human",
        "joint_names": ["thumb_rotate", "thumb_abduction", "index_mcp"],
        "origin": [0.0, 0.1, -0.2],
        "delta": {"spread": 1.0, "size": 0.5, "curl": 0.25},
        "poses_file": "poses.csv",
    }
]


@given(data=documents(CALIBRATIONS, json_text))
def test_calibration_json(scratch: Path, data: bytes) -> None:
    path = put(scratch / "cal.json", data)
    calibration = outcome(lambda: load_calibration(path))
    if calibration is None:
        return
    assert len(calibration.origin) == len(calibration.joint_names)
    assert all(math.isfinite(v) and abs(v) <= MAX_NUMBER for v in calibration.origin)
    assert all(0 <= v <= MAX_NUMBER for v in calibration.delta)


# ----------------------------------------------------------------------------- CSV files
cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-3, 3).map(repr),
    st.integers().map(str),
    st.sampled_from(["", "nan", "inf", "-inf", "1e400", "9" * 5000, " 1 ", "x", "#", "curl_min"]),
    st.sampled_from(["1", "2", "3", "4", "5", "spread_max", "size_min", "9" * 5000]),
    st.text(max_size=8),
)
column_names = st.one_of(st.sampled_from(["time", "pose", "a", "b", "c", "", " a "]), strings)


@st.composite
def csv_bytes(draw: st.DrawFn, names: st.SearchStrategy[str]) -> bytes:
    header = draw(st.lists(names, max_size=6))
    width = len(header)
    rows = draw(
        st.lists(
            st.one_of(
                st.lists(cells, min_size=width, max_size=width),
                st.lists(cells, max_size=7),
            ),
            max_size=6,
        )
    )
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator=draw(st.sampled_from(["\n", "\r\n"])))
    if draw(st.integers(0, 5)) == 0:
        buffer.write("# a comment line\n")
    writer.writerow(header)
    writer.writerows(rows)
    text = buffer.getvalue()
    if draw(st.integers(0, 3)) == 0 and text:
        text = text[: draw(st.integers(0, len(text)))]  # cut mid-line, as a kill would
    if draw(st.integers(0, 9)) == 0:
        text = "\ufeff" + text
    if draw(st.integers(0, 49)) == 0:
        text += "1," + "9" * 131_073 + "\n"  # one field over the csv module's limit
    return text.encode("utf-8", "surrogatepass")


@dataclass(frozen=True)
class JointSet:
    name: str
    joint_names: tuple[str, ...]


HANDS = (JointSet("ab", ("a", "b")), JointSet("abc", ("a", "b", "c")))
DEMO_CSV = demo_recording_path().read_bytes()[:4000]
recording_csv = st.one_of(
    csv_bytes(column_names),
    csv_bytes(column_names).flatmap(damaged),
    st.just(DEMO_CSV).flatmap(damaged),
    st.just(DEMO_CSV).flatmap(damaged),
    st.binary(max_size=300),
)


def check_recording(recording: Any) -> None:
    frames, n = recording.q.shape
    assert frames >= 1 and n == len(recording.joint_names) <= MAX_COLUMNS
    assert len(set(recording.joint_names)) == n
    if recording.time is not None:
        assert recording.time.shape == (frames,) and np.isfinite(recording.time).all()
        assert np.all(np.diff(recording.time) >= 0)
    if recording.labels is not None:
        assert len(recording.labels) == frames
    assert "\n" not in recording.notice
    for hand in HANDS:
        q = outcome(lambda hand=hand: recording.for_hand(hand))
        if q is not None:
            assert q.shape == (frames, len(hand.joint_names)) and np.isfinite(q).all()


@given(data=recording_csv)
def test_recording_csv(scratch: Path, data: bytes) -> None:
    path = put(scratch / "rec.csv", data)
    recording = outcome(lambda: read_recording(path))
    if recording is not None:
        check_recording(recording)
    tolerant = outcome(lambda: read_recording_tolerant(path))
    if tolerant is not None and len(tolerant[0]):
        check_recording(tolerant[0])


@given(data=recording_csv)
def test_recording_journal(scratch: Path, data: bytes) -> None:
    """An unfinished ``.npz`` (only its CSV journal): readers and ``recover`` agree."""
    path = scratch / "run.npz"
    path.unlink(missing_ok=True)
    put(journal_path(path), data)
    recording = outcome(lambda: read_recording(path))
    if recording is not None:
        check_recording(recording)
        assert recording.notice.startswith(str(path)[:40])
    done = outcome(lambda: recover_recording(path))
    if done is not None:
        assert done.changed and path.is_file() and not journal_path(path).exists()
        again = read_recording(path)
        check_recording(again)
        if recording is not None:
            np.testing.assert_array_equal(again.q, recording.q)
    journal_path(path).unlink(missing_ok=True)
    path.unlink(missing_ok=True)


pose_names = st.one_of(st.sampled_from(["time", "x", "y", "z", "qx", "qy", "qz", "qw"]), strings)
pose_rows = st.lists(
    st.lists(st.one_of(st.floats(-2, 2), st.just(0.0), st.just(1.0)), min_size=8, max_size=8),
    min_size=1,
    max_size=5,
).map(
    lambda rows: (
        "time,x,y,z,qx,qy,qz,qw\n"
        + "".join(
            ",".join(repr(v) for v in [k * 0.01, *row[:3], 0.0, 0.0, 0.0, 1.0]) + "\n"
            for k, row in enumerate(rows)
        )
    ).encode()
)


@given(
    data=st.one_of(
        csv_bytes(pose_names),
        pose_rows,
        pose_rows.flatmap(damaged),
        csv_bytes(pose_names).flatmap(damaged),
        st.binary(max_size=300),
    ),
    suffix=st.sampled_from([".csv", ".npz"]),
)
def test_pose_stream(scratch: Path, data: bytes, suffix: str) -> None:
    path = put(scratch / f"poses{suffix}", data)
    stream = outcome(lambda: read_pose_stream(path))
    if stream is None:
        return
    assert len(stream) >= 1 and stream.position.shape == (len(stream), 3)
    assert np.isfinite(stream.position).all() and np.isfinite(stream.time).all()
    np.testing.assert_allclose(np.linalg.norm(stream.quat_xyzw, axis=1), 1.0, atol=1e-9)
    assert np.all(np.diff(stream.time) >= 0)


# ----------------------------------------------------------------------------- NPZ files
dtypes = st.sampled_from(
    [np.float64, np.float32, np.int64, np.int8, np.uint16, np.bool_, np.complex128, "U4", "S4"]
)
any_array = hnp.arrays(dtypes, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4))


@st.composite
def valid_recording(draw: st.DrawFn) -> dict[str, np.ndarray]:
    n = draw(st.integers(1, 4))
    frames = draw(st.integers(1, 5))
    q = draw(hnp.arrays(np.float64, (frames, n), elements=st.floats(allow_nan=True)))
    names = draw(st.lists(st.sampled_from(["a", "b", "c", "d", "é", ""]), min_size=n, max_size=n))
    arrays = {"q": q, "joint_names": np.array(names)}
    if draw(st.booleans()):
        arrays["time"] = np.sort(draw(hnp.arrays(np.float64, (frames,), elements=st.floats())))
    return arrays


@st.composite
def valid_keypoints(draw: st.DrawFn) -> dict[str, np.ndarray]:
    frames = draw(st.integers(1, 3))
    points = draw(hnp.arrays(np.float64, (frames, 21, 3), elements=st.floats(-1, 1)))
    arrays = {"keypoints": points}
    if draw(st.booleans()):
        arrays["time"] = np.arange(frames) * 0.01
    return arrays


@st.composite
def npz_bytes(draw: st.DrawFn, names: list[str], valid: st.SearchStrategy[Any]) -> bytes:
    arrays = draw(
        st.one_of(
            valid,
            valid.flatmap(
                lambda a: st.dictionaries(st.sampled_from(names), any_array, max_size=2).map(
                    lambda extra: {**a, **extra}
                )
            ),
            st.dictionaries(st.sampled_from([*names, "other"]), any_array, max_size=4),
        )
    )
    if draw(st.integers(0, 19)) == 0:
        arrays[draw(st.sampled_from(names))] = np.array([1, "a", None], dtype=object)
    buffer = io.BytesIO()
    save = np.savez_compressed if draw(st.booleans()) else np.savez
    save(buffer, **arrays)  # type: ignore[operator]
    return draw(damaged(buffer.getvalue()))


@given(
    data=st.one_of(
        npz_bytes(["q", "joint_names", "time"], valid_recording()), st.binary(max_size=300)
    )
)
def test_recording_npz(scratch: Path, data: bytes) -> None:
    path = put(scratch / "rec.npz", data)
    recording = outcome(lambda: read_recording(path))
    if recording is not None:
        check_recording(recording)


@given(data=st.one_of(npz_bytes(["keypoints", "time"], valid_keypoints()), st.binary(max_size=300)))
def test_keypoint_npz(scratch: Path, data: bytes) -> None:
    path = put(scratch / "kp.npz", data)
    keypoints = outcome(lambda: read_keypoints(path))
    if keypoints is None:
        return
    assert keypoints.keypoints.ndim == 3 and keypoints.keypoints.shape[1:] == (21, 3)
    assert len(keypoints) >= 1 and np.isfinite(keypoints.keypoints).all()
    if keypoints.time is not None:
        assert keypoints.time.shape == (len(keypoints),) and np.all(np.diff(keypoints.time) >= 0)


# ----------------------------------------------------------------------------- authors' XML
XML_TAGS = [
    "Spread_Dimension",
    "Size_Dimension",
    "Curl_Dimension",
    "Origin",
    "Joint_Maxima",
    "Joint_Minima",
    "Joint_Names",
    "Other",
]
attribute_keys = st.one_of(
    st.integers(0, 5).map(lambda k: f"d{k}"),
    st.sampled_from(["d", "dx", "d-1", "d99999999", "d" + "9" * 5000, "e0", "d01"]),
)
attribute_values = st.one_of(
    st.floats(-2, 2).map(repr),
    st.sampled_from(["0", "1", "-1", "0.5", "1e400", "nan", "-inf", "9" * 5000, "", " 2 "]),
    strings,
)
dimensions = st.one_of(
    st.integers(-2, 6).map(str),
    st.sampled_from(["50000000", "9" * 5000, "x", "", " 3 ", "1e3", "+2", "\u0663", "1025"]),
)


@st.composite
def xml_bytes(draw: st.DrawFn) -> bytes:
    name = draw(st.one_of(st.sampled_from(["hand", "h-1", "", "x" * 200]), st.text(max_size=10)))
    parts = [f"<hand Name={quoteattr(name)} Dimensions={quoteattr(draw(dimensions))}>"]
    for tag in draw(st.lists(st.sampled_from(XML_TAGS), max_size=7)):
        attributes = draw(st.dictionaries(attribute_keys, attribute_values, max_size=5))
        body = " ".join(f"{k}={quoteattr(v)}" for k, v in attributes.items())
        parts.append(f"<{tag}><DimVals {body}/></{tag}>" if draw(st.booleans()) else f"<{tag}/>")
    parts.append("</hand>")
    return "".join(parts).encode("utf-8", "surrogatepass")


@st.composite
def valid_xml_bytes(draw: st.DrawFn) -> bytes:
    """A well-formed model of 1 to 5 joints (each in one dimension, limits for all), with a
    few attribute values replaced."""
    n = draw(st.integers(1, 5))
    tags = draw(st.lists(st.sampled_from(XML_TAGS[:3]), min_size=n, max_size=n))
    signs = draw(st.lists(st.sampled_from(["1", "-1", "0.5"]), min_size=n, max_size=n))
    sections: dict[str, dict[str, str]] = {tag: {} for tag in XML_TAGS[:3]}
    for k, (tag, sign) in enumerate(zip(tags, signs)):
        sections[tag][f"d{k}"] = sign
    sections["Joint_Maxima"] = {f"d{k}": "1.5" for k in range(n)}
    sections["Joint_Minima"] = {f"d{k}": "-0.5" for k in range(n)}
    sections["Origin"] = {f"d{k}": "0.1" for k in range(draw(st.integers(0, n)))}
    if draw(st.booleans()):
        names = draw(st.lists(st.sampled_from(["j", "a", "b", "base", "x y", "é"]), min_size=n))
        sections["Joint_Names"] = {f"d{k}": f"{name}{k}" for k, name in enumerate(names[:n])}
    for _ in range(draw(st.sampled_from([0, 0, 1, 2]))):
        tag = draw(st.sampled_from(sorted(sections)))
        sections[tag][draw(attribute_keys)] = draw(attribute_values)
    body = "".join(
        f"<{tag}><DimVals {' '.join(f'{k}={quoteattr(v)}' for k, v in attrs.items())}/></{tag}>"
        for tag, attrs in sections.items()
    )
    return f'<hand Name="fuzzed" Dimensions="{n}">{body}</hand>'.encode()


@given(
    data=st.one_of(
        valid_xml_bytes(),
        valid_xml_bytes(),
        xml_bytes(),
        xml_bytes().flatmap(damaged),
        st.binary(max_size=200),
    ),
    with_import=st.booleans(),
)
def test_authors_xml(scratch: Path, data: bytes, with_import: bool) -> None:
    path = put(scratch / "hand.xml", data)
    model = outcome(lambda: parse_xml(path))
    if model is None:
        return
    assert 1 <= model.n <= 1024
    for values_ in (model.origin, model.maxima, model.minima, *model.entries.values()):
        assert all(0 <= k < model.n and math.isfinite(v) for k, v in values_.items())
    tags = outcome(lambda: tags_from_xml(model))
    if tags is not None:
        assert len(tags) == model.n
        if with_import:
            written = outcome(
                lambda: import_xml(path, registry=scratch / "registry", name="fuzzed", force=True)
            )
            if written is not None:
                assert written.is_file()


def test_the_properties_cover_every_reader() -> None:
    """One property per reader this module owns (issue 13's list)."""
    names = {name for name in globals() if name.startswith("test_") and name != __name__}
    assert {
        "test_descriptor_toml",
        "test_joint_table_toml",
        "test_layout_toml",
        "test_calibration_json",
        "test_recording_csv",
        "test_recording_journal",
        "test_recording_npz",
        "test_pose_stream",
        "test_keypoint_npz",
        "test_device_text",
        "test_authors_xml",
    } <= names
