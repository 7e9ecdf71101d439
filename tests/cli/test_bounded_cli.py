"""Issue 13 from the command line: bad files get one short line and exit 2, outputs that are
links or special files are refused unless --force, unfinished recordings are recovered."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from retarget.cli.main import main
from retarget.io.bundled import demo_recording_path
from retarget.io.recorder import journal_path
from retarget.io.recording import read_recording
from retarget.model.resources import robots_dir

DEMO = str(demo_recording_path())
POSES = str(robots_dir() / "human_calibration_poses.csv")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and len(lines[0]) < 800, err[:400]
    return lines[0]


def map_args(output: str | Path, *extra: str, source: str = DEMO) -> list[str]:
    return [
        "map",
        "--from",
        "human",
        "--to",
        "sdh8",
        "--input",
        source,
        "--output",
        str(output),
        *extra,
    ]


# ----------------------------------------------------------------------------- inputs
def test_a_csv_field_over_the_limit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "rec.csv"
    path.write_text(Path(DEMO).read_text().replace("\n", "\n" + "1" * 200_000 + "\n", 2))
    code, _, err = run(capsys, *map_args(tmp_path / "out.csv", source=str(path)))
    assert code == 2 and "a field is longer than 131,072 characters" in one_line(err)
    assert not (tmp_path / "out.csv").exists()


def test_a_damaged_npz(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "rec.npz"
    path.write_bytes(b"PK\x03\x04 not really a zip")
    code, _, err = run(capsys, *map_args(tmp_path / "out.csv", source=str(path)))
    assert code == 2 and "not a readable NPZ file" in one_line(err)


def test_huge_numbers_in_a_registered_descriptor(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (robots_dir() / "sdh8.toml").read_text()
    (tmp_path / "big.toml").write_text(
        text.replace('name = "sdh8"', 'name = "big"', 1).replace(
            "f0_dist = 0.35", "f0_dist = 1" + "0" * 400, 1
        )
    )
    code, _, err = run(capsys, "show", "big", "--registry", str(tmp_path))
    assert code == 2 and "field 'origin.f0_dist'" in one_line(err)


def test_fifty_million_xml_dimensions(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "h.xml"
    path.write_text('<hand Dimensions="50000000"><Curl_Dimension/></hand>')
    start = time.perf_counter()
    code, _, err = run(capsys, "import-xml", str(path), "--registry", str(tmp_path / "reg"))
    assert code == 2 and "at most 1024 joints" in one_line(err)
    assert time.perf_counter() - start < 2


def test_huge_numbers_in_a_calibration(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "cal.json"
    path.write_text('{"format": "retarget-calibration/1", "origin": [' + "9" * 5000 + "]}")
    code, _, err = run(capsys, *map_args(tmp_path / "o.csv", "--calibration", str(path)))
    assert code == 2 and "an integer of 5,000 digits" in one_line(err)


# ----------------------------------------------------------------------------- registry
def test_a_missing_registry_folder_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for argv in (["list"], ["show", "human"], map_args(tmp_path / "o.csv")):
        code, _, err = run(capsys, *argv, "--registry", "/nonexistent")
        assert code == 2
        assert "registry folders that do not exist: /nonexistent" in one_line(err)
    assert not (tmp_path / "o.csv").exists()


def test_add_may_create_its_registry_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    new = tmp_path / "made" / "here"
    code, _, err = run(capsys, "add", "--mirror-of", "sdh8", "--name", "l8", "--registry", str(new))
    assert code == 0, err
    assert (new / "l8.toml").is_file()


# ----------------------------------------------------------------------------- outputs
def test_symlink_outputs_need_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "target.csv"
    target.write_text("keep\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    code, _, err = run(capsys, *map_args(link))
    assert code == 2 and "link.csv: is a symbolic link" in one_line(err) and "--force" in err
    assert target.read_text() == "keep\n"
    code, _, err = run(capsys, *map_args(link, "--force"))
    assert code == 0, err
    assert link.is_symlink() and len(read_recording(target)) > 0


def test_dangling_symlink_outputs_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    link = tmp_path / "out.json"
    link.symlink_to(tmp_path / "gone.json")
    code, _, err = run(capsys, "calibrate", "--poses", POSES, "--output", str(link))
    assert code == 2 and "which does not exist" in one_line(err)
    assert link.is_symlink() and not (tmp_path / "gone.json").exists()
    code, _, err = run(capsys, "calibrate", "--poses", POSES, "--output", str(link), "--force")
    assert code == 0, err
    assert (tmp_path / "gone.json").is_file()


def test_a_fifo_output_needs_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "out.csv"
    os.mkfifo(fifo)
    code, _, err = run(capsys, *map_args(fifo))
    assert code == 2 and "is a FIFO (named pipe), not a regular file" in one_line(err)
    received: list[bytes] = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_bytes()), daemon=True)
    reader.start()
    code, _, err = run(capsys, *map_args(fifo, "--force"))
    reader.join(10)
    assert code == 0, err
    assert fifo.is_fifo() and received and received[0].startswith(b"time,f0_prox")


# ----------------------------------------------------------------------------- recovery
def _unfinished(tmp_path: Path) -> Path:
    path = tmp_path / "run.npz"
    lines = Path(DEMO).read_text().splitlines()
    journal_path(path).write_text("\n".join(lines[:40]) + "\n" + lines[40][:9])
    return path


def test_map_reads_an_unfinished_npz_and_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _unfinished(tmp_path)
    code, out, err = run(capsys, *map_args(tmp_path / "o.csv", source=str(path)))
    assert code == 0, err
    notes = [line for line in out.splitlines() if line.startswith("note:")]
    assert len(notes) == 1 and "was not finished" in notes[0] and "retarget recover" in notes[0]
    assert len(read_recording(tmp_path / "o.csv")) == 39


def test_recover_finalises_an_npz(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _unfinished(tmp_path)
    code, out, err = run(capsys, "recover", str(path))
    assert code == 0, err
    assert out.startswith("recovered ") and "39 frames from its journal" in out
    assert "dropped a cut-off last line (9 bytes)" in out
    assert path.is_file() and not journal_path(path).exists()
    np.testing.assert_array_equal(read_recording(path).q, read_recording(DEMO).q[:39])
    code, out, _ = run(capsys, "recover", str(path))
    assert code == 0 and "nothing to recover" in out
    code, _, err = run(capsys, "recover", str(tmp_path / "none.npz"))
    assert code == 2 and "file not found (and no journal none.npz.journal.csv)" in one_line(err)


def test_recover_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["recover", "--help"])
    assert exc.value.code == 0 and "journal" in capsys.readouterr().out
