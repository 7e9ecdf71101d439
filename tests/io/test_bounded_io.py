"""Issue 13, the file layer: every reader is bounded and total, every output check refuses
links and special files. Each case failed before (a traceback, a hang or a huge line)."""

from __future__ import annotations

import io
import os
import struct
import threading
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from retarget.arm.follower import load_frame_calibration
from retarget.errors import (
    ArmError,
    CalibrationError,
    GloveCalibrationError,
    OutputError,
    PoseFileError,
    RecordingError,
    RetargetError,
)
from retarget.io.files import atomic_path, check_writable, read_json
from retarget.io.keypoints import read_keypoints
from retarget.io.limits import MAX_COLUMNS, MAX_TEXT_BYTES
from retarget.io.poses import read_pose_stream
from retarget.io.recorder import ChunkedRecorder, journal_path, recover_recording
from retarget.io.recording import Recording, read_recording, write_recording
from retarget.model.calibration import load_calibration
from retarget.teleop.devices.cyberglove import load_glove_calibration

POSE_HEADER = "time,x,y,z,qx,qy,qz,qw\n"
POSE_ROW = "0.0,0,0,0,0,0,0,1\n"


def one_short_line(exc: BaseException) -> str:
    text = str(exc)
    assert "\n" not in text and len(text) < 700, text[:300]
    return text


def npz_bytes(**arrays: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)  # type: ignore[arg-type]
    return buffer.getvalue()


def good_npz() -> bytes:
    return npz_bytes(q=np.zeros((3, 2)), joint_names=np.array(["a", "b"]))


# ----------------------------------------------------------------------------- CSV fields
@pytest.mark.parametrize(
    ("reader", "head", "error"),
    [
        (read_recording, "a,b\n1,", RecordingError),
        (read_pose_stream, POSE_HEADER + "0,0,0,0,0,0,0,", PoseFileError),
    ],
)
def test_csv_field_over_131072_characters_is_one_error(
    tmp_path: Path, reader: Callable[[Path], object], head: str, error: type[RetargetError]
) -> None:
    path = tmp_path / "long.csv"
    path.write_text(head + "9" * 200_000 + "\n")
    with pytest.raises(error, match=r"line 2: .*a field is longer than 131,072 characters"):
        reader(path)


def test_long_cells_are_quoted_short(tmp_path: Path) -> None:
    path = tmp_path / "r.csv"
    path.write_text("a,b\n1," + "x" * 100_000 + "\n")
    with pytest.raises(RecordingError, match=r"line 2, column 'b': 'xxx.*100,000 characters") as e:
        read_recording(path)
    one_short_line(e.value)


# ----------------------------------------------------------------------------- headers
def test_header_of_100000_columns_with_a_duplicate_is_refused_at_once(tmp_path: Path) -> None:
    names = [f"j{k}" for k in range(100_000)] + ["j7"]
    path = tmp_path / "wide.csv"
    path.write_text(",".join(names) + "\n" + ",".join("0" for _ in names) + "\n")
    start = time.perf_counter()
    with pytest.raises(RecordingError, match=r"the header has 100,001 columns; at most 1,024"):
        read_recording(path)
    npz = tmp_path / "wide.npz"
    np.savez(npz, q=np.zeros((1, len(names))), joint_names=np.array(names))
    with pytest.raises(RecordingError, match=r"'joint_names' has 100,001 columns; at most 1,024"):
        read_recording(npz)
    assert time.perf_counter() - start < 10


def test_duplicates_in_a_full_header_are_found_in_linear_time(tmp_path: Path) -> None:
    names = [f"j{k}" for k in range(MAX_COLUMNS - 1)] + ["j5"]
    path = tmp_path / "dup.csv"
    path.write_text(",".join(names) + "\n" + ",".join("0" for _ in names) + "\n")
    with pytest.raises(RecordingError, match=r"header names columns twice: j5$"):
        read_recording(path)
    np.savez(tmp_path / "dup.npz", q=np.zeros((1, len(names))), joint_names=np.array(names))
    with pytest.raises(RecordingError, match=r"'joint_names' names joints twice: j5$"):
        read_recording(tmp_path / "dup.npz")


# ----------------------------------------------------------------------------- damaged NPZ
def _patch_method(data: bytes, method: int) -> bytes:
    """Every local and central header of a stored archive set to compression ``method``."""
    out = bytearray(data)
    for signature, offset in ((b"PK\x03\x04", 8), (b"PK\x01\x02", 10)):
        start = 0
        while (start := out.find(signature, start)) >= 0:
            out[start + offset : start + offset + 2] = struct.pack("<H", method)
            start += 4
    return bytes(out)


def _bad_crc(content: bytes | None = None, member: bytes = b"q.npy") -> bytes:
    data = bytearray(good_npz() if content is None else content)
    header = data.find(b"\x93NUMPY", data.find(member))
    data[header + 130] ^= 0xFF  # a byte of q's values
    return bytes(data)


def _bad_deflate() -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer, q=np.arange(4000.0).reshape(2000, 2), joint_names=np.array(["a", "b"])
    )
    data = bytearray(buffer.getvalue())
    start = data.find(b"q.npy") + 40
    data[start : start + 200] = bytes(range(200))
    return bytes(data)


def _declared_huge() -> bytes:
    """A q.npy whose header declares 10**12 values in a few bytes (an allocation bomb)."""
    header = b"{'descr': '<f8', 'fortran_order': False, 'shape': (1000000, 1000000), }"
    header += b" " * (118 - len(header)) + b"\n"
    member = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header + b"\x00" * 16
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("q.npy", member)
        archive.writestr("joint_names.npy", npz_member(np.array(["a"])))
    return buffer.getvalue()


def npz_member(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def _pickled() -> bytes:
    return npz_bytes(q=np.zeros((1, 1)), joint_names=np.array([object()], dtype=object))


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", r"not a readable NPZ file \(BadZipFile"),
        (b"PK\x03\x04" + b"\x00" * 40, r"not a readable NPZ file"),
        (good_npz()[:-30], r"not a readable NPZ file \(BadZipFile"),
        (_bad_crc(), r"not a readable NPZ file \(BadZipFile: Bad CRC-32"),
        (_patch_method(good_npz(), 99), r"not a readable NPZ file \(NotImplementedError"),
        (_bad_deflate(), r"not a readable NPZ file \(error: Error -3"),
        (npz_bytes(q=np.zeros((2, 1)), joint_names=np.array("a")), r"'joint_names' must be a 1-d"),
        (npz_bytes(q=np.zeros((2, 1)), joint_names=np.array([1.5])), r"'joint_names' must be"),
        (npz_bytes(q=np.array([["x"]]), joint_names=np.array(["a"])), r"array 'q' holds <U1"),
        (npz_bytes(q=np.zeros((2, 1), complex), joint_names=np.array(["a"])), r"'q' holds complex"),
        (_declared_huge(), r"array 'q': its header declares shape \(1000000, 1000000\)"),
        (_pickled(), r"holds Python objects; .*pickles are never loaded"),
        (npz_member(np.zeros(3)), r"a \.npy array, not an \.npz archive"),
    ],
)
def test_damaged_npz_recordings_are_one_error(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "bad.npz"
    path.write_bytes(content)
    with pytest.raises(RecordingError, match=message) as caught:
        read_recording(path)
    one_short_line(caught.value)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", r"not a readable NPZ file"),  # was EOFError
        (_bad_crc(npz_bytes(keypoints=np.ones((2, 21, 3))), b"keypoints.npy"), r"Bad CRC-32"),
        (npz_bytes(keypoints=np.array("x")), r"array 'keypoints' holds <U1"),
        (npz_bytes(keypoints=np.zeros((2, 21, 3)), time=np.array([["a"]])), r"'time' holds"),
    ],
)
def test_damaged_keypoint_files_are_one_error(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "kp.npz"
    path.write_bytes(content)
    with pytest.raises(RecordingError, match=message):
        read_keypoints(path)


def test_a_good_npz_still_loads(tmp_path: Path) -> None:
    path = tmp_path / "ok.npz"
    path.write_bytes(good_npz())
    recording = read_recording(path)
    assert recording.joint_names == ("a", "b") and recording.q.shape == (3, 2)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, keypoints=np.ones((2, 21, 3)), time=np.array([0.0, 0.1]))
    (tmp_path / "kp.npz").write_bytes(buffer.getvalue())
    assert read_keypoints(tmp_path / "kp.npz").keypoints.shape == (2, 21, 3)


# ----------------------------------------------------------------------------- JSON files
HUGE = "1" + "0" * 400  # 10**400


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            '{"format": 1, "origin": [' + HUGE + "]}",
            r"field 'origin\[0\]': an integer of 401 digits",
        ),
        ('{"x": ' + "9" * 5000 + "}", r"field 'x': an integer of 5,000 digits"),
        ('{"x": [1e400]}', r"field 'x\[0\]': inf is not a finite number"),
        ('{"x": NaN}', r"field 'x': nan is not a finite number"),
        ('{"x": 1e13}', r"field 'x': 10000000000000.0 is not a finite number within \+-1e12"),
        ("[" * 1000 + "]" * 1000, r"nested deeper than 32 levels"),
        ("[" * 100_000, r"nested deeper than 32 levels"),
        ('{"a": ' * 40 + "1" + "}" * 40, r"nested deeper than 32 levels"),
    ],
)
def test_json_numbers_and_depth_are_bounded(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "c.json"
    path.write_text(text)
    for error, load in (
        (CalibrationError, load_calibration),
        (RetargetError, lambda p: read_json(p, GloveCalibrationError, "glove calibration file")),
    ):
        with pytest.raises(error, match=message) as caught:
            load(path)
        one_short_line(caught.value)


def test_calibration_json_fields_are_typed(tmp_path: Path) -> None:
    path = tmp_path / "c.json"
    base = '{"format": "retarget-calibration/1", "hand": "human", "joint_names": ["a"], '
    path.write_text(base + '"origin": "1", "delta": {"spread": 1, "size": 1, "curl": 1}}')
    with pytest.raises(CalibrationError, match=r"field 'origin': expected a list of numbers"):
        load_calibration(path)
    path.write_text(base + f'"origin": [0], "delta": {{"spread": {HUGE}, "size": 1, "curl": 1}}}}')
    with pytest.raises(CalibrationError, match=r"field 'delta.spread': an integer of 401 digits"):
        load_calibration(path)


def test_glove_and_frame_calibrations_are_bounded(tmp_path: Path) -> None:
    path = tmp_path / "g.json"
    path.write_text('{"sensors": {"a": [[0, 0], [' + HUGE + ", 90]]}}")
    with pytest.raises(GloveCalibrationError, match=r"an integer of 401 digits"):
        load_glove_calibration(path, ["a"])
    path.write_text('{"T_base_tracker": {"xyz": [' + "9" * 5000 + ", 0, 0]}}")
    with pytest.raises(ArmError, match=r"an integer of 5,000 digits"):
        load_frame_calibration(path)


def test_text_files_over_4_mib_are_refused_before_parsing(tmp_path: Path) -> None:
    path = tmp_path / "big.json"
    with path.open("wb") as handle:
        handle.truncate(MAX_TEXT_BYTES + 1)
    with pytest.raises(CalibrationError, match=r"4,194,305 bytes; a calibration file may have"):
        load_calibration(path)


# ----------------------------------------------------------------------------- special inputs
def test_a_fifo_as_input_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    outcome: list[BaseException] = []

    def read() -> None:
        try:
            read_recording(fifo)
        except BaseException as exc:  # handed to the test thread
            outcome.append(exc)

    thread = threading.Thread(target=read, daemon=True)
    thread.start()
    thread.join(5)
    assert not thread.is_alive(), "reading a FIFO blocked"
    assert isinstance(outcome[0], RecordingError)
    assert "is a FIFO (named pipe), not a regular file" in str(outcome[0])


LONG = "x" * 5000


@pytest.mark.parametrize(
    "call",
    [
        lambda: read_recording(LONG + ".csv"),
        lambda: read_recording(LONG + ".npz"),
        lambda: read_recording("/tmp/" + "y" * 300 + "/a.csv"),
        lambda: read_pose_stream(LONG + ".csv"),
        lambda: read_keypoints(LONG + ".npz"),
        lambda: load_calibration(LONG + ".json"),
        lambda: write_recording(LONG + ".csv", Recording(np.zeros((1, 1)), ("a",))),
        lambda: check_writable(LONG + ".csv"),
        lambda: recover_recording(LONG + ".npz"),
    ],
)
def test_too_long_paths_are_one_short_error(call: Callable[[], object]) -> None:
    with pytest.raises(RetargetError) as caught:
        call()
    text = one_short_line(caught.value)
    assert "characters]" in text  # the path, shortened


# ----------------------------------------------------------------------------- outputs
def _recording() -> Recording:
    return Recording(np.zeros((2, 1)), ("a",), np.array([0.0, 0.1]))


def test_symlink_outputs_are_refused_unless_forced(tmp_path: Path) -> None:
    target = tmp_path / "target.csv"
    target.write_text("keep\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    with pytest.raises(OutputError, match=r"link.csv: is a symbolic link \(to .*target.csv\)"):
        write_recording(link, _recording())
    with pytest.raises(OutputError, match=r"is a symbolic link"):
        check_writable(link)
    assert target.read_text() == "keep\n" and link.is_symlink()
    write_recording(link, _recording(), force=True)  # follows the link
    assert link.is_symlink() and read_recording(target).joint_names == ("a",)


def test_dangling_symlink_outputs_are_refused(tmp_path: Path) -> None:
    link = tmp_path / "dangling.csv"
    link.symlink_to(tmp_path / "nowhere.csv")
    with pytest.raises(OutputError, match=r"is a symbolic link \(to .*nowhere.csv, which does not"):
        write_recording(link, _recording())
    assert link.is_symlink() and not (tmp_path / "nowhere.csv").exists()
    write_recording(link, _recording(), force=True)
    assert (tmp_path / "nowhere.csv").is_file()


def test_device_and_fifo_outputs_are_refused_unless_forced(tmp_path: Path) -> None:
    with (
        pytest.raises(OutputError, match=r"/dev/null: is a device node, not a regular file"),
        atomic_path(Path("/dev/null")),
    ):
        pass
    with pytest.raises(OutputError, match=r"is a device node"):
        check_writable("/dev/null")
    check_writable("/dev/null", force=True)
    with atomic_path(Path("/dev/null"), force=True) as tmp:
        tmp.write_text("discarded\n")
    assert Path("/dev/null").is_char_device()
    fifo = tmp_path / "out.csv"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match=r"out.csv: is a FIFO \(named pipe\), not a regular"):
        write_recording(fifo, _recording())
    assert fifo.is_fifo()


def test_the_live_recorder_refuses_links(tmp_path: Path) -> None:
    target = tmp_path / "t.csv"
    target.write_text("keep\n")
    (tmp_path / "run.csv").symlink_to(target)
    with pytest.raises(OutputError, match=r"is a symbolic link"):
        ChunkedRecorder(tmp_path / "run.csv", ("a",))
    assert target.read_text() == "keep\n"


# ----------------------------------------------------------------------------- recovery
def _killed_npz(tmp_path: Path, rows: int = 5, partial: str = "") -> Path:
    path = tmp_path / "run.npz"
    lines = ["time,a,b"] + [f"{k * 0.01!r},{k}.0,0.5" for k in range(rows)]
    journal_path(path).write_text("\n".join(lines) + "\n" + partial)
    return path


def test_readers_recover_an_unfinished_npz_from_its_journal(tmp_path: Path) -> None:
    path = _killed_npz(tmp_path, partial="0.05,5.")
    recording = read_recording(path)
    assert len(recording) == 5 and recording.joint_names == ("a", "b")
    assert "was not finished" in recording.notice and "retarget recover" in recording.notice
    assert "dropped a cut-off last line (7 bytes)" in recording.notice
    assert "\n" not in recording.notice


def test_recover_finalises_the_npz_and_removes_the_journal(tmp_path: Path) -> None:
    path = _killed_npz(tmp_path)
    done = recover_recording(path)
    assert done.changed and done.from_journal and done.frames == 5
    assert path.is_file() and not journal_path(path).exists()
    assert len(read_recording(path)) == 5 and read_recording(path).notice == ""
    assert "complete (5 frames); nothing to recover" in recover_recording(path).describe()


def test_recover_does_not_replace_a_finished_npz_unless_forced(tmp_path: Path) -> None:
    path = _killed_npz(tmp_path, rows=3)
    path.write_bytes(good_npz())
    with pytest.raises(RecordingError, match=r"both the recording and its journal .* exist"):
        recover_recording(path)
    assert recover_recording(journal_path(path), force=True).frames == 3
    assert len(read_recording(path)) == 3


def test_recover_trims_a_cut_off_csv_line(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    path.write_text("time,a\n0.0,1.0\n0.01,2.0\n0.02")
    done = recover_recording(path)
    assert done.changed and done.dropped_bytes == len("0.02")
    assert path.read_text() == "time,a\n0.0,1.0\n0.01,2.0\n"
    with pytest.raises(RecordingError, match=r"journal holds no complete frame"):
        journal_path(tmp_path / "e.npz").write_text("time,a\n")
        recover_recording(tmp_path / "e.npz")


def test_names_with_newlines_never_break_the_line(tmp_path: Path) -> None:
    """Found by the fuzzer: a quoted header name with a newline went into a message raw."""
    path = tmp_path / "r.csv"
    path.write_text('"0\n0","0\n0"\n1,2\n')
    with pytest.raises(RecordingError, match=r"header names columns twice: '0\\n0'") as caught:
        read_recording(path)
    one_short_line(caught.value)
    path.write_text('"a\nb",c\n1,2\n')
    with pytest.raises(
        RecordingError, match=r"missing joints d; unknown joints 'a\\nb';"
    ) as caught:
        read_recording(path).for_hand(_Hand())
    one_short_line(caught.value)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("\neypoints.npy", npz_member(np.zeros((1, 21, 3))))
    (tmp_path / "kp.npz").write_bytes(buffer.getvalue())
    with pytest.raises(RecordingError, match=r"it has '\\neypoints'") as caught:
        read_keypoints(tmp_path / "kp.npz")
    one_short_line(caught.value)


class _Hand:
    name = "h"
    joint_names = ("c", "d")
