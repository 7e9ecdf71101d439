"""Arm following with obstacles (retarget/arm/obstacles.py, ArmFollower(obstacles=...)): the
command-line and scene-file forms, no contact with a table plane and the arm's own links
over the bundled wrist poses, the closest safe pose in front of a raised table, reported."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from retarget.arm.follower import ArmFollower
from retarget.arm.obstacles import (
    Obstacle,
    arm_contacts,
    load_scene,
    obstacles_from,
    parse_obstacle,
)
from retarget.cli.main import main
from retarget.errors import ArmError, InputError, TeleopError
from retarget.io.bundled import data_dir
from retarget.io.poses import read_pose_stream
from retarget.teleop import SessionOptions, build_session

POSES = data_dir() / "demo_wrist_poses.csv"
#: a table in front of the UR5 whose top (z = 0.12 m) the demo's reach goes below
TABLE = "box:0.6,0.1,0.07,0.6,0.8,0.1"


def _poses(stride: int = 3) -> np.ndarray:
    return read_pose_stream(POSES).matrices()[::stride]


def _follow(follower: ArmFollower, poses: np.ndarray) -> tuple[list, float]:
    """Step through ``poses``; (results, the deepest overlap of any robot link with an
    obstacle or another link over the run, measured without margin: inf when none)."""
    follower.reset()
    probe = arm_contacts(
        follower.model, follower.obstacles, 0.0, True, follower.configuration.data.qpos.copy()
    )
    results, deepest = [], np.inf
    for T in poses:
        results.append(follower.step(T))
        probe.update_qpos(follower.configuration.data.qpos)
        found = probe.contacts()
        if len(found):
            deepest = min(deepest, float(found.dist.min()))
    return results, deepest


def test_command_line_forms() -> None:
    table = parse_obstacle("plane:z=0")
    assert table.kind == "plane" and table.normal == (0.0, 0.0, 1.0) and table.position == (0, 0, 0)
    wall = parse_obstacle("plane:-x=0.8")
    assert wall.normal == (-1.0, 0.0, 0.0) and wall.position == (0.8, 0.0, 0.0)
    assert wall.describe() == "plane x <= 0.8 m"
    box = parse_obstacle("box:0.5,0,0.1,0.2,0.3,0.4")
    assert box.kind == "box" and box.size == (0.2, 0.3, 0.4) and box.position == (0.5, 0.0, 0.1)
    for bad in ("plane:w=0", "plane:z=nan", "sphere:1", "box:1,2,3"):
        with pytest.raises(ArmError, match=r"expected plane:AXIS=VALUE, plane:-AXIS=VALUE"):
            parse_obstacle(bad)
    with pytest.raises(ArmError, match=r"a box's edge lengths must be > 0 \[m\]"):
        parse_obstacle("box:0,0,0,1,0,1")


def test_scene_file(tmp_path: Path) -> None:
    scene = tmp_path / "scene.toml"
    scene.write_text(
        '[[plane]]\nname = "table"\nnormal = [0, 0, 2]\n\n'
        '[[box]]\nname = "bin"\ncenter = [0.5, -0.3, 0.1]\nsize = [0.2, 0.3, 0.2]\n'
        "rpy = [0, 0, 0.3]\n"
    )
    plane, box = load_scene(scene)
    assert plane == Obstacle("plane", (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), name="table")
    assert box.name == "bin" and box.rpy == (0.0, 0.0, 0.3) and box.size == (0.2, 0.3, 0.2)
    both = obstacles_from(["plane:-y=1"], scene)
    assert [o.kind for o in both] == ["plane", "plane", "box"]
    cases = {
        "[[box]]\ncenter = [0, 0, 0]\nsize = [1, 0, 1]\n": r"box 1.size: edge lengths must be > 0",
        "[[box]]\ncenter = [0, 0, 0]\n": r"box 1: needs center = \[x, y, z\] and size",
        "[[plane]]\nnormal = [0, 0, 0]\n": r"plane 1.normal: must not be zero",
        "[[plane]]\nnormal = [0, 0, 1]\ncolour = 1\n": r"plane 1: unknown field 'colour'",
        "[[cylinder]]\n": r"top level: unknown field 'cylinder'",
        "[[plane]]\nnormal = [0, 1]\n": r"plane 1.normal: expected a list of 3 numbers",
        "[box]\n": r"'box' must be an array of tables",
    }
    for text, match in cases.items():
        scene.write_text(text)
        with pytest.raises(ArmError, match=match):
            load_scene(scene)
    with pytest.raises(ArmError, match=r"scene file not found"):
        load_scene(tmp_path / "missing.toml")


def test_table_plane_and_own_links_over_the_demo_poses() -> None:
    """The bundled reach-and-lift with a table plane at z = 0 and self-collision: no contact,
    nothing held back, and the same path as without avoidance."""
    poses = _poses()
    plain = ArmFollower("ur5", "allegro", dt=0.06)
    free, _ = _follow(plain, poses)
    follower = ArmFollower("ur5", "allegro", dt=0.06, obstacles=[parse_obstacle("plane:z=0")])
    assert follower.self_collision and follower.collision is not None
    results, deepest = _follow(follower, poses)
    assert deepest == np.inf  # no surface pair closer than 0
    assert not any(r.blocked for r in results)
    assert min(r.clearance_m for r in results) > 0.005
    np.testing.assert_allclose([r.q_arm for r in results], [r.q_arm for r in free], atol=1e-6)
    assert free[0].clearance_m is None and not free[0].blocked


def test_a_raised_table_gives_the_closest_safe_pose_and_says_so() -> None:
    poses = _poses()
    follower = ArmFollower("ur5", "allegro", dt=0.06, obstacles=[parse_obstacle(TABLE)])
    results, deepest = _follow(follower, poses)
    blocked = [r for r in results if r.blocked]
    assert len(blocked) > 20
    assert deepest == np.inf  # held off the table
    assert min(r.clearance_m for r in results) > 0.009  # at the 10 mm clearance
    # the palm did not reach targets below the table: the error says how far it stayed
    assert max(r.position_error_m for r in blocked) > 0.03
    for r in results:
        assert np.all(np.isfinite(r.q_arm)) and r.solved
        assert np.all(r.q_arm >= follower.lower) and np.all(r.q_arm <= follower.upper)


def test_a_hand_without_collision_geometry_still_keeps_the_arm_off() -> None:
    follower = ArmFollower("ur5", "sdh8", dt=0.06, obstacles=[parse_obstacle("plane:z=0")])
    results, deepest = _follow(follower, _poses(6))
    assert deepest == np.inf and all(r.clearance_m is not None for r in results)


def test_option_checks() -> None:
    with pytest.raises(InputError, match=r"need 0 <= clearance < detection \[m\]"):
        ArmFollower("ur5", "sdh8", obstacles=[parse_obstacle("plane:z=0")], clearance=0.1)
    follower = ArmFollower("ur5", "sdh8", self_collision=True)
    assert follower.collision is not None and follower.obstacles == ()


def test_follow_cli_reports_the_avoidance(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, errors = tmp_path / "arm.csv", tmp_path / "errors.csv"
    args = ["follow", "--hand", "allegro", "--input", str(POSES), "--output", str(out)]
    assert (
        main([*args, "--obstacle", "plane:z=0", "--obstacle", TABLE, "--errors", str(errors)]) == 0
    )
    printed = capsys.readouterr().out
    assert "collision avoidance (obstacles: plane z >= 0 m, box 0.6 x 0.8 x 0.1 m at" in printed
    assert (
        "and the arm's own links)" in printed
        and "steps held back at the closest safe pose" in printed
    )
    header = errors.read_text().splitlines()[0]
    assert header.endswith(",blocked,clearance_m")
    assert main([*args, "--obstacle", "cone:1"]) == 2
    assert "--obstacle 'cone:1': expected plane:AXIS=VALUE" in capsys.readouterr().err


def test_teleop_arm_takes_the_obstacles() -> None:
    session = build_session(
        SessionOptions(
            slave="allegro",
            source="synthetic",
            arm="ur5",
            pose_source="synthetic",
            obstacles=("plane:z=0",),
            duration=0.2,
        )
    )
    assert session.arm is not None and session.arm.collision is not None
    assert session.arm.obstacles == (parse_obstacle("plane:z=0"),)
    stats = session.run(max_steps=10)
    assert stats is not None
    with pytest.raises(TeleopError, match=r"--obstacle, --scene and --self-collision need --arm"):
        SessionOptions(slave="allegro", obstacles=("plane:z=0",))
