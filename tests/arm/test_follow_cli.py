"""``retarget follow`` end to end on temporary files, and its bad-input errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import retarget
from retarget.arm.follower import ArmFollower
from retarget.cli.main import main
from retarget.io.bundled import demo_recording_path, demo_wrist_poses_path
from retarget.io.poses import COLUMNS, read_pose_stream, write_pose_stream
from retarget.io.recording import read_recording
from retarget.transforms import inverse_transform, matrix_to_quat

DEMO_POSES = demo_wrist_poses_path()
DEMO_GLOVE = demo_recording_path()


@pytest.fixture(scope="module")
def short_poses(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first 3 s of the demo wrist poses (the reach begins at 1 s)."""
    stream = read_pose_stream(DEMO_POSES)
    keep = stream.time <= 3.0
    path = tmp_path_factory.mktemp("poses") / "short.csv"
    write_pose_stream(
        path,
        type(stream)(stream.time[keep], stream.position[keep], stream.quat_xyzw[keep]),
    )
    return path


def test_follow_without_glove_writes_arm_joints_and_the_hand_at_its_origin(
    short_poses: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "arm.csv"
    errors = tmp_path / "errors.csv"
    code = main(
        [
            *["follow", "--hand", "sdh8", "--input", str(short_poses), "--output", str(out)],
            "--errors",
            str(errors),
        ]
    )
    printed = capsys.readouterr().out
    assert code == 0
    ur5, sdh8 = retarget.load_hand("ur5"), retarget.load_hand("sdh8")
    recording = read_recording(out)
    assert recording.joint_names == ur5.joint_names + sdh8.joint_names
    n = len(read_pose_stream(short_poses))
    assert recording.q.shape == (n, 6 + sdh8.n) and recording.time is not None
    np.testing.assert_array_equal(recording.q[:, 6:], np.tile(sdh8.origin, (n, 1)))
    recording = type(recording)(
        q=recording.q[:, :6], joint_names=ur5.joint_names, time=recording.time
    )
    assert np.all(recording.q >= ur5.lower) and np.all(recording.q <= ur5.upper)
    assert "followed 151 poses with ur5+sdh8 (dt 0.02 s" in printed
    assert "position error [mm]: mean" in printed and "angle error [deg]: mean" in printed
    assert "limit hits: none" in printed
    rows = errors.read_text().splitlines()
    assert rows[0] == "time,position_error_m,angle_error_rad,limit_hits,solved"
    assert len(rows) == n + 1
    worst = max(float(r.split(",")[1]) for r in rows[1:])
    assert worst < 1e-3
    # the arm moved: the reach starts at 1 s
    assert np.abs(recording.q[-1] - ur5.origin).max() > 1e-3


def test_follow_with_glove_writes_arm_and_hand_joints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "arm_hand.npz"
    code = main(
        [
            *["follow", "--arm", "ur5", "--hand", "sdh8", "--input", str(DEMO_POSES)],
            "--output",
            str(out),
            "--glove",
            str(DEMO_GLOVE),
            "--method",
            "subspace",
        ]
    )
    printed = capsys.readouterr().out
    assert code == 0, printed
    recording = read_recording(out)
    ur5, sdh8 = retarget.load_hand("ur5"), retarget.load_hand("sdh8")
    assert recording.joint_names == ur5.joint_names + sdh8.joint_names
    assert recording.q.shape == (len(read_pose_stream(DEMO_POSES)), 14)
    expected_hand = retarget.mapping("human", "sdh8")(
        read_recording(DEMO_GLOVE).for_hand(retarget.load_hand("human"))
    )
    np.testing.assert_allclose(recording.q[:, 6:], expected_hand)
    assert "followed 679 poses with ur5+sdh8" in printed


def test_follow_with_glove_without_time_column(tmp_path: Path) -> None:
    glove = read_recording(DEMO_GLOVE)
    human = retarget.load_hand("human")
    path = tmp_path / "glove.csv"
    path.write_text(
        ",".join(human.joint_names)
        + "\n"
        + "\n".join(",".join(repr(float(v)) for v in row) for row in glove.for_hand(human)[:10])
        + "\n"
    )
    stream = read_pose_stream(DEMO_POSES)
    poses = tmp_path / "poses.csv"
    write_pose_stream(
        poses, type(stream)(stream.time[:10], stream.position[:10], stream.quat_xyzw[:10])
    )
    out = tmp_path / "out.csv"
    args = ["follow", "--hand", "allegro", "--input", str(poses), "--output", str(out)]
    assert main([*args, "--glove", str(path)]) == 0
    assert read_recording(out).q.shape == (10, 6 + 16)
    long_poses = tmp_path / "long.csv"
    write_pose_stream(long_poses, stream)
    out.unlink()
    args[4] = str(long_poses)
    assert main([*args, "--glove", str(path)]) == 2
    assert not out.exists()


def test_follow_with_fixed_calibration_file(
    short_poses: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A fixed T_base_tracker chosen so the first pose lands on the home palm: the same
    tracking as the captured offset."""
    follower = ArmFollower("ur5", "dex3")
    first = read_pose_stream(short_poses).matrices()[0]
    T_base_tracker = follower.palm_pose() @ inverse_transform(first)

    calibration = tmp_path / "frames.json"
    calibration.write_text(
        json.dumps(
            {
                "T_base_tracker": {
                    "xyz": T_base_tracker[:3, 3].tolist(),
                    "quat_xyzw": matrix_to_quat(T_base_tracker[:3, :3]).tolist(),
                }
            }
        )
    )
    out = tmp_path / "arm.csv"
    errors = tmp_path / "errors.csv"
    code = main(
        [
            *["follow", "--hand", "dex3", "--input", str(short_poses), "--output", str(out)],
            "--calibration",
            str(calibration),
            "--errors",
            str(errors),
        ]
    )
    assert code == 0
    assert "fixed calibration" in capsys.readouterr().out
    worst = max(float(r.split(",")[1]) for r in errors.read_text().splitlines()[1:])
    assert worst < 1e-3


def test_scale_reports_large_errors_and_limit_hits_when_unreachable(
    short_poses: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "arm.csv"
    code = main(
        [
            *["follow", "--hand", "sdh8", "--input", str(short_poses), "--output", str(out)],
            "--scale",
            "40",
        ]
    )
    printed = capsys.readouterr().out
    assert code == 0
    assert "limit hits: " in printed and "limit hits: none" not in printed
    ur5 = retarget.load_hand("ur5")
    q = read_recording(out).q[:, :6]  # the arm joints (the hand follows at its origin)
    assert np.all(np.isfinite(q)) and np.all(q >= ur5.lower) and np.all(q <= ur5.upper)


HEADER = ",".join(COLUMNS)
GOOD = "0.0,0.4,0.1,1.0,0,0,0,1"


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("time,x,y,z,qx,qy,qz\n0,0,0,0,0,0,0\n", "missing column\\(s\\) qw"),
        (f"{HEADER},extra\n{GOOD},1\n", "unknown column\\(s\\) 'extra'"),
        (f"{HEADER}\n{GOOD}\n0.02,nan,0.1,1.0,0,0,0,1\n", "line 3, column 'x'.*not finite"),
        (f"{HEADER}\n{GOOD}\n0.02,0.4,0.1,1.0,0,0,0,0\n", "line 3: quaternion .* is zero"),
        (f"{HEADER}\n{GOOD}\n0.02,0.4,0.1,1.0,0,0,0,2\n", "line 3: quaternion .*norm 2"),
        (f"{HEADER}\n{GOOD}\n0.02,0.4,abc,1.0,0,0,0,1\n", "line 3, column 'y': 'abc' is not"),
        (f"{HEADER}\n0.5,0.4,0.1,1.0,0,0,0,1\n0.2,0.4,0.1,1.0,0,0,0,1\n", "time goes backwards"),
        (f"{HEADER}\n{GOOD}\n0.02,0.4,0.1\n", "line 3 has 3 values, the header has 8"),
        ("", "empty file"),
        (f"{HEADER}\n", "no pose rows"),
    ],
)
def test_bad_pose_files_exit_2_without_output(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, match: str
) -> None:
    poses = tmp_path / "poses.csv"
    poses.write_text(content)
    out = tmp_path / "out.csv"
    code = main(["follow", "--hand", "sdh8", "--input", str(poses), "--output", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("retarget follow: error: ")
    import re

    assert re.search(match, err), err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [poses]


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--output", "OUT.txt"], "unknown output format '.txt'"),
        (["--hand", "none", "--glove", str(DEMO_GLOVE)], "--glove needs a hand"),
        (["--scale", "0"], "--scale must be a positive number"),
        (["--dt", "-1"], "--dt must be a positive number"),
        (["--hand", "sdh9"], "sdh9"),
        (["--arm", "sdh8"], "'sdh8' is a hand, not an arm"),
        (["--glove", str(DEMO_GLOVE), "--method", "nope"], "unknown method 'nope'"),
        (["--calibration", "missing.json"], "calibration file not found"),
        (["--input", "missing.csv"], "file not found"),
    ],
)
def test_bad_options_exit_2(
    short_poses: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    extra: list[str],
    match: str,
) -> None:
    out = tmp_path / "out.csv"
    args = ["follow", "--hand", "sdh8", "--input", str(short_poses), "--output", str(out)]
    for i in range(0, len(extra), 2):
        flag, value = extra[i], extra[i + 1]
        value = (
            str(tmp_path / value) if value in ("OUT.txt", "missing.json", "missing.csv") else value
        )
        if flag in args:
            args[args.index(flag) + 1] = value
        else:
            args += [flag, value]
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2
    assert match in err, err
    assert list(tmp_path.iterdir()) == []
