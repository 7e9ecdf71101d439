"""``retarget track`` without MediaPipe: where it looks for the tracker's Python (and the one
error line when there is none), what it passes on to the tracker, the checks made before the
tracker starts, ``--setup``'s refusals, and the filter of MediaPipe's log lines."""

from __future__ import annotations

import io
import os
import stat
import sys
from pathlib import Path

import pytest

from retarget.cli import track
from retarget.cli.main import main
from retarget.tracker import SCRIPT

VIDEO = Path(__file__).resolve().parent.parent / "data" / "human_hand_video.mp4"


@pytest.fixture(autouse=True)
def no_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    """No $RETARGET_TRACKER_PYTHON and a home without the default environment."""
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.delenv(track.ENV_VARIABLE, raising=False)
    monkeypatch.setattr(track.importlib.util, "find_spec", lambda name: None)
    return home


def fake_python(path: Path, body: str) -> Path:
    """An executable standing in for the tracker's Python: a shell script."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("#!/bin/sh\n" + body + "\n")
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return path


def recorder(tmp_path: Path, name: str = "python") -> tuple[Path, Path]:
    """A fake Python that writes its arguments, one per line, and exits 0."""
    log = tmp_path / f"{name}.args"
    return fake_python(tmp_path / "bin" / name, f'printf "%s\\n" "$@" > {log}'), log


def test_without_a_tracker_environment_one_line_says_how_to_make_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["track", "--video", str(VIDEO), "--output", str(tmp_path / "k.npz")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert err.startswith("retarget track: error: no tracker environment")
    for needed in (
        "retarget track --setup",
        "--python PATH",
        track.ENV_VARIABLE,
        "mediapipe==0.10.21",
    ):
        assert needed in err
    assert not (tmp_path / "k.npz").exists()


def test_a_python_that_is_not_there_is_named(tmp_path: Path, capsys, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    args = ["track", "--video", str(VIDEO), "--output", str(tmp_path / "k.npz")]
    assert main([*args, "--python", str(tmp_path / "nope")]) == 2
    assert f"--python {tmp_path / 'nope'}: no such Python" in capsys.readouterr().err
    monkeypatch.setenv(track.ENV_VARIABLE, str(tmp_path / "gone"))
    assert main(args) == 2
    assert f"{track.ENV_VARIABLE} {tmp_path / 'gone'}: no such Python" in capsys.readouterr().err


def test_the_tracker_error_of_a_python_without_mediapipe_comes_through(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "k.npz"
    code = main(["track", "--video", str(VIDEO), "--output", str(out), "--python", sys.executable])
    err = capsys.readouterr().err
    assert code == 2 and "cannot import" in err and "retarget track --setup" in err
    assert not out.exists()


def test_the_python_is_found_in_order_and_gets_the_checked_arguments(
    tmp_path: Path, no_environment: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _default, default_log = recorder(no_environment / ".venvs" / "retarget-tracker")
    out = tmp_path / "k.npz"
    argv = ["track", "--video", str(VIDEO), "--output", str(out), "--publish", "--frames", "5"]
    assert main(argv) == 0  # the default environment
    args = default_log.read_text().splitlines()
    assert args[:2] == ["-I", str(SCRIPT)]
    assert args[args.index("--video") + 1] == str(VIDEO)
    assert args[args.index("--output") + 1] == str(out.absolute())
    assert args[args.index("--publish") + 1] == track.DEFAULT_PUBLISH
    assert args[args.index("--frames") + 1] == "5" and "--hand" in args
    variable, variable_log = recorder(tmp_path, "env-python")
    monkeypatch.setenv(track.ENV_VARIABLE, str(variable))
    assert main(argv) == 0 and variable_log.exists()  # the variable before the default
    explicit, explicit_log = recorder(tmp_path, "explicit-python")
    assert main([*argv, "--python", str(explicit)]) == 0 and explicit_log.exists()
    monkeypatch.delenv(track.ENV_VARIABLE)
    monkeypatch.setattr(track.importlib.util, "find_spec", lambda name: object())
    assert track.tracker_python() == (sys.executable, "this Python")  # it has MediaPipe


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--video", "missing.mp4", "--output", "k.npz"], "--video missing.mp4: no such file"),
        (["--video", str(VIDEO)], "give --output FILE.npz, --publish [ADDR], or both"),
        (["--output", "k.npz"], "give --video FILE or --camera N"),
        (["--video", str(VIDEO), "--output", "k.csv"], "the keypoint file is an .npz"),
        (["--video", str(VIDEO), "--publish", "127.0.0.1:5557"], "expected a ZeroMQ address"),
        (["--video", str(VIDEO), "--publish", "--frames", "0"], "--frames must be >= 1"),
        (["--video", str(VIDEO), "--publish", "--min-detection", "2"], "--min-detection must be"),
        (["--video", str(VIDEO), "--publish", "--hand-landmarker", "no.task"], "no.task: no such"),
        (["--video", str(VIDEO), "--output", "/no/such/folder/k.npz"], "does not exist"),
    ],
)
def test_bad_arguments_are_refused_before_the_tracker_starts(
    extra: list[str],
    match: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    python, log = recorder(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["track", *extra, "--python", str(python)]) == 2
    assert match in capsys.readouterr().err
    assert not log.exists()  # never started


def test_publishing_beyond_this_machine_warns(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    python, _ = recorder(tmp_path)
    argv = ["track", "--video", str(VIDEO), "--publish", "tcp://0.0.0.0:5557"]
    assert main([*argv, "--python", str(python)]) == 0
    assert "not a loopback address" in capsys.readouterr().err


def test_a_tracker_that_dies_is_reported(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    python = fake_python(tmp_path / "python", "kill -9 $$")
    argv = ["track", "--video", str(VIDEO), "--publish", "--python", str(python)]
    assert main(argv) == 1
    assert "died of SIGKILL" in capsys.readouterr().err


def test_mediapipe_log_lines_are_filtered_unless_verbose() -> None:
    text = (
        b"INFO: Created TensorFlow Lite XNNPACK delegate for CPU.\n"
        b"WARNING: All log messages before absl::InitializeLog() is called are written to STDERR\n"
        b"W0000 00:00:1797310077.419004   21864 inference_feedback_manager.cc:114] Feedback\n"
        b"tracked 10 frames\r"
        b"E0000 00:00:1797310077.419004   21864 graph.cc:1] a real error\n"
        b"retarget track: error: bad"
    )
    out = io.BytesIO()
    track._forward(io.BufferedReader(io.BytesIO(text)), out, verbose=False)
    assert out.getvalue() == (
        b"tracked 10 frames\rE0000 00:00:1797310077.419004   21864 graph.cc:1] a real error\n"
        b"retarget track: error: bad"
    )
    everything = io.BytesIO()
    track._forward(io.BufferedReader(io.BytesIO(text)), everything, verbose=True)
    assert everything.getvalue() == text


def test_setup_refuses_a_folder_that_is_not_an_environment(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    folder = tmp_path / "stuff"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    assert main(["track", "--setup", str(folder)]) == 2
    assert "exists and is not a virtual environment" in capsys.readouterr().err
    assert sorted(os.listdir(folder)) == ["notes.txt"]


def test_setup_needs_a_python_mediapipe_has_wheels_for(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    new = fake_python(tmp_path / "python3.13", 'echo "3 13"')
    assert main(["track", "--setup", str(tmp_path / "env"), "--python", str(new)]) == 2
    err = capsys.readouterr().err
    assert "is Python 3.13" in err and "3.9 to 3.12" in err
    assert not (tmp_path / "env").exists()
