"""Add a robot by URDF plus tags, then map to it: from Python and from the CLI."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import retarget
from retarget.cli.main import main
from retarget.errors import RegistryError
from retarget.io.bundled import demo_recording_path

GRIPPER = """<robot name="claw">
  <link name="base"/>
  <link name="palm"/>
  <joint name="base_palm" type="fixed"><parent link="base"/><child link="palm"/></joint>
  <link name="left"/><link name="right"/><link name="left_tip"/><link name="right_tip"/>
  <joint name="spread_joint" type="revolute"><parent link="palm"/><child link="left"/>
    <origin xyz="0 0.02 0.05"/><axis xyz="1 0 0"/><limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="close_joint" type="revolute"><parent link="palm"/><child link="right"/>
    <origin xyz="0 -0.02 0.05"/><axis xyz="1 0 0"/><limit lower="0" upper="1.2" effort="1" velocity="1"/></joint>
  <joint name="lt" type="fixed"><parent link="left"/><child link="left_tip"/><origin xyz="0 0 0.06"/></joint>
  <joint name="rt" type="fixed"><parent link="right"/><child link="right_tip"/><origin xyz="0 0 0.06"/></joint>
</robot>
"""

DEMO = str(demo_recording_path())


@pytest.fixture()
def claw_urdf(tmp_path: Path) -> Path:
    path = tmp_path / "claw.urdf"
    path.write_text(GRIPPER)
    return path


def test_add_from_python_then_map(tmp_path: Path, claw_urdf: Path) -> None:
    registry = tmp_path / "reg"
    path = retarget.add_robot(
        claw_urdf,
        "claw",
        {"spread_joint": "spread", "close_joint": "-size"},
        palm="palm",
        fingertips={"thumb": "left_tip", "index": "right_tip"},
        registry=registry,
    )
    assert path == registry / "claw.toml"
    m = retarget.mapping("human", "claw", registry=registry)
    out = m(np.zeros((3, 23)) + m.master.origin)
    assert out.shape == (3, 2) and np.all(np.isfinite(out))
    with pytest.raises(RegistryError, match=r"hand 'claw' is already registered .*pass --force"):
        retarget.add_robot(
            claw_urdf, "claw", {"spread_joint": "spread", "close_joint": "size"}, registry=registry
        )
    retarget.add_robot(
        claw_urdf,
        "claw",
        {"spread_joint": "spread", "close_joint": "size"},
        registry=registry,
        force=True,
    )


def test_add_from_the_cli_then_every_command_knows_it(
    tmp_path: Path, claw_urdf: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    registry = str(tmp_path / "reg")
    code = main(
        [
            "add",
            str(claw_urdf),
            "--name",
            "claw",
            "--tag",
            "spread_joint=spread",
            "--tag",
            "close_joint=-size",
            "--palm",
            "palm",
            "--tip",
            "thumb=left_tip",
            "--registry",
            registry,
        ]
    )
    assert code == 0, capsys.readouterr().err
    assert main(["list", "--registry", registry]) == 0
    assert "\nclaw " in capsys.readouterr().out
    out = tmp_path / "claw.csv"
    assert (
        main(
            [
                "map",
                "--from",
                "human",
                "--to",
                "claw",
                "--input",
                DEMO,
                "--output",
                str(out),
                "--registry",
                registry,
            ]
        )
        == 0
    )
    q = retarget.io.recording.read_recording(out).q  # type: ignore[attr-defined]
    assert q.shape == (679, 2)
    # the closing joint moves: human closes -> claw closes
    assert np.ptp(q[:, 1]) > 0.1


def test_environment_variable_registry(
    tmp_path: Path, claw_urdf: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    first, second = tmp_path / "a", tmp_path / "b"
    monkeypatch.setenv("RETARGET_REGISTRY", os.pathsep.join([str(first), str(second)]))
    retarget.add_robot(claw_urdf, "claw", {"spread_joint": "spread", "close_joint": "-size"})
    assert (first / "claw.toml").is_file()
    assert "claw" in [h.name for h in retarget.list_hands()]


def test_default_user_registry(claw_urdf: Path, isolated_registry: Path) -> None:
    retarget.add_robot(claw_urdf, "claw", {"spread_joint": "spread", "close_joint": "-size"})
    assert (isolated_registry / "claw.toml").is_file()


def test_add_rejects_bad_tags_and_untagged_joints(
    tmp_path: Path, claw_urdf: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    registry = tmp_path / "reg"
    with pytest.raises(
        RegistryError, match=r"--tag close_joint=closing: unknown tag 'closing'.*valid tags: spread"
    ):
        retarget.add_robot(
            claw_urdf,
            "claw",
            {"spread_joint": "spread", "close_joint": "closing"},
            registry=registry,
        )
    assert not (registry / "claw.toml").exists()
    # joints left untagged are tagged by the analysis; the given tag is kept
    retarget.add_robot(claw_urdf, "claw", {"spread_joint": "curl"}, registry=registry)
    hand = retarget.load_hand("claw", registry)
    assert dict(zip(hand.joint_names, hand.tags))["spread_joint"] == "curl"
    code = main(
        [
            "add",
            str(claw_urdf),
            "--name",
            "claw",
            "--tag",
            "spread_joint",
            "--registry",
            str(registry),
        ]
    )
    assert code == 2
    assert "expected KEY=VALUE" in capsys.readouterr().err
