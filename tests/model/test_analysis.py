"""The hand analysis against the shipped hands, the palm convention of every registered hand,
and `retarget add` / `retarget check` from the command line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import retarget
from retarget.cli.main import main
from retarget.model.analysis import analyse_source
from retarget.model.check import check_hand
from retarget.model.registry import hand_names
from retarget.model.resources import example_robot_data_dir

HANDS = [n for n in hand_names() if retarget.load_hand(n).kind == "hand"]
#: hands whose tags were written by hand (the others were added by the analysis)
HAND_TAGGED = ("human", "human_left", "allegro", "allegro_left", "sdh", "sdh8", "dex3", "dex3_left")


def _agreement(name: str, shipped_origin: bool) -> tuple[int, int, list[str]]:
    hand = retarget.load_hand(name)
    origin = dict(zip(hand.joint_names, map(float, hand.origin))) if shipped_origin else None
    analysis = analyse_source(hand.source, name, origin=origin)
    wrong = [
        f"{j}: {t} vs {analysis.tags[j]}"
        for j, t in zip(hand.joint_names, hand.tags)
        if analysis.tags[j] != t
    ]
    return hand.n - len(wrong), hand.n, wrong


def test_the_analysis_agrees_with_the_hand_written_tags() -> None:
    own = [_agreement(n, False) for n in HAND_TAGGED]
    agree, total = sum(a for a, _, _ in own), sum(t for _, t, _ in own)
    assert agree / total >= 0.9, [w for _, _, w in own]
    # read at each descriptor's own origin, every tag and every sign agrees
    for name in HAND_TAGGED:
        agree, total, wrong = _agreement(name, True)
        assert agree == total, (name, wrong)


@pytest.mark.parametrize("name", HANDS)
def test_every_registered_hand_checks_clean(name: str) -> None:
    assert check_hand(retarget.load_hand(name)) == []


@pytest.mark.parametrize("name", HANDS)
def test_palm_frame_follows_the_convention(name: str) -> None:
    """Upright: the fingertips lie at +z of the palm frame, the thumb on the side's y."""
    hand = retarget.load_hand(name)
    tips = hand.frame_positions(hand.origin, list(hand.fingertip_frames.values()))
    palm = hand.frame_placements(hand.origin, [hand.palm_frame])[0]
    local = (tips - palm[:3, 3]) @ palm[:3, :3]
    assert np.all(local[:, 2] > 0.02), local
    if "thumb" in hand.fingertip_frames and hand.side != "none":
        thumb = local[list(hand.fingertip_frames).index("thumb")]
        assert (thumb[1] > 0) == (hand.side == "right") or thumb[0] > 0.02, thumb


def _erd(path: str) -> str:
    return str(example_robot_data_dir() / "robots" / path)


def test_add_with_no_tags_from_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    registry = tmp_path / "reg"
    urdf = _erd("pr2_description/urdf/pr2.urdf")
    args = ["add", urdf, "--root", "l_gripper_palm_link", "--name", "pr2_left"]
    assert main([*args, "--registry", str(registry), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert 'urdf = "example-robot-data:pr2_description/urdf/pr2.urdf"' in text
    assert 'l_gripper_l_finger_joint = "size"' in text
    assert not registry.exists()
    assert main([*args, "--registry", str(registry)]) == 0
    out = capsys.readouterr().out
    assert "l_gripper_l_finger_joint  size" in out and "added hand 'pr2_left'" in out
    assert main(["check", "pr2_left", "--registry", str(registry)]) == 0
    m = retarget.mapping("human", "pr2_left", registry=registry)
    q = m(np.tile(m.master.origin, (2, 1)))
    assert q.shape == (2, 1) and np.all(np.isfinite(q))


def test_glob_tags_and_tags_file_override_the_analysis(tmp_path: Path) -> None:
    tags = tmp_path / "tags.toml"
    tags.write_text('[joints]\n"*_prox" = "none"\n')
    registry = tmp_path / "reg"
    code = main(
        ["add", str(retarget.load_hand("sdh").source.path), "--name", "mysdh",
         "--tags-from", str(tags), "--tag", "f0_*=curl", "--registry", str(registry)]
    )  # fmt: skip
    assert code == 0
    hand = retarget.load_hand("mysdh", registry)
    tags_of = dict(zip(hand.joint_names, hand.tags))
    assert tags_of["f1_prox"] == "none" and tags_of["f0_prox"] == "none"
    assert tags_of["f0_dist"] == "curl" and tags_of["knuckle"] in ("spread", "-spread")


def test_a_pattern_matching_no_joint_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    registry = tmp_path / "reg"
    code = main(
        ["add", str(retarget.load_hand("sdh").source.path), "--name", "x",
         "--tag", "finger_*=curl", "--registry", str(registry)]
    )  # fmt: skip
    assert code == 2
    assert "no actuated joint matches 'finger_*'" in capsys.readouterr().err
    assert not registry.exists()


def test_a_mimic_joint_naming_a_missing_joint_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    registry = tmp_path / "reg"
    urdf = _erd("alex_description/urdf/alex_psyonic_hands.urdf")
    code = main(["add", urdf, "--root", "RightPsyonicAbilityBaseLink", "--registry", str(registry)])
    err = capsys.readouterr().err
    assert code == 2
    assert "'Right_index_q2' mimics 'index_q1'" in err and "Right_index_q1" in err
    assert len(err.strip().splitlines()) == 1
    assert not registry.exists()


def test_check_reports_a_flipped_sign_and_a_sideways_palm(tmp_path: Path) -> None:
    text = Path(retarget.load_hand("allegro").descriptor.source or "").read_text()
    text = text.replace('"joint_1.0" = "-size"', '"joint_1.0" = "size"')
    text = text.replace("rpy = [0.0, 0.0, 0.0] }", "rpy = [0.0, 1.5708, 0.0] }", 1)
    (tmp_path / "allegro_bad.toml").write_text(
        text.replace('name = "allegro"', 'name = "allegro_bad"')
    )
    warnings = check_hand(retarget.load_hand("allegro_bad", tmp_path))
    assert any(
        "joints.joint_1.0 = 'size', but + moves the hand the other way" in w for w in warnings
    )
    assert any("frames.palm is off the hand frame convention" in w for w in warnings)


RIGHT_HANDS = [n for n in HANDS if retarget.load_hand(n).side == "right"]


@pytest.mark.parametrize("name", RIGHT_HANDS)
def test_a_mirrored_left_of_every_right_hand(name: str, tmp_path: Path) -> None:
    """``mirror_of``: the reflection of the right hand, a left hand that checks clean, follows
    the convention and maps from the human's left hand."""
    (tmp_path / "mirror.toml").write_text(f'name = "mirror"\nmirror_of = "{name}"\n')
    right, left = retarget.load_hand(name), retarget.load_hand("mirror", tmp_path)
    assert left.side == "left" and left.tags == right.tags and left.joint_names == right.joint_names
    q = right.origin + 0.3 * (right.mid_range - right.origin)
    frames = list(right.fingertip_frames.values())
    reflect = np.diag([1.0, -1.0, 1.0])
    assert np.allclose(left.frame_positions(q, frames), right.frame_positions(q, frames) @ reflect)
    assert check_hand(left) == []
    palm = left.frame_placements(left.origin, [left.palm_frame])[0]
    tips = (left.frame_positions(left.origin, frames) - palm[:3, 3]) @ palm[:3, :3]
    assert np.all(tips[:, 2] > 0.02)
    out = retarget.mapping("human_left", "mirror", registry=tmp_path)(
        np.tile(retarget.load_hand("human_left").origin, (2, 1))
    )
    assert np.allclose(out, left.origin, atol=1e-9)


def test_a_mirror_of_itself_is_refused(tmp_path: Path) -> None:
    (tmp_path / "loop.toml").write_text('name = "loop"\nmirror_of = "loop"\n')
    with pytest.raises(retarget.RegistryError, match="mirror_of = 'loop' leads back to 'loop'"):
        retarget.load_hand("loop", tmp_path)


def test_an_mjcf_hand_adds_maps_and_renders_like_its_urdf(tmp_path: Path) -> None:
    """The Allegro saved as MJCF by MuJoCo itself adds with no tags, gets the URDF hand's tags,
    checks clean, maps from the human by every method and renders."""
    import mujoco

    from retarget.model.twin import mujoco_xml

    allegro = retarget.load_hand("allegro")
    text = Path(allegro.source.path).read_text()
    saved = tmp_path / "allegro.xml"
    mujoco.mj_saveLastXML(str(saved), mujoco.MjModel.from_xml_string(
        mujoco_xml(text, allegro.source.package_dirs)))  # fmt: skip
    registry = tmp_path / "reg"
    assert main(["add", str(saved), "--name", "allegro_mjcf", "--registry", str(registry)]) == 0
    hand = retarget.load_hand("allegro_mjcf", registry)
    assert dict(zip(hand.joint_names, hand.tags)) == dict(zip(allegro.joint_names, allegro.tags))
    assert check_hand(hand) == []
    for method in ("subspace", "fingertip"):
        m = retarget.mapping("human", "allegro_mjcf", method=method, registry=registry)
        out = m(np.tile(m.master.origin, (2, 1)))
        assert out.shape == (2, 16) and np.all(np.isfinite(out))
    html = tmp_path / "a.html"
    code = main(
        ["render", "--from", "human", "--to", "allegro_mjcf", "--output", str(html),
         "--registry", str(registry)]
    )  # fmt: skip
    assert code == 0 and html.stat().st_size > 100_000


def test_add_mirror_of_from_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    registry = str(tmp_path / "reg")
    assert main(["add", "--mirror-of", "sdh8", "--name", "sdh8_left", "--registry", registry]) == 0
    assert "mirror image of 'sdh8'" in capsys.readouterr().out
    assert main(["check", "sdh8_left", "--registry", registry]) == 0
    assert retarget.load_hand("sdh8_left", registry).side == "left"
    code = main(["add", "--mirror-of", "nope", "--name", "x", "--registry", registry])
    assert code == 2 and "unknown hand 'nope'" in capsys.readouterr().err
    assert not (tmp_path / "reg" / "x.toml").exists()


def test_a_one_jaw_gripper_closes_against_its_fixed_jaw() -> None:
    """SO-101: one moving jaw; the palm's own jaw becomes the opposing fingertip, so the
    aperture (and the tag's sign) is measured, and a fixed joint's empty axis is ignored."""
    from retarget.model.descriptor import parse_descriptor
    from retarget.model.urdf_tree import process_urdf

    descriptor = parse_descriptor(
        {
            "name": "jaw",
            "urdf": _erd("so_arm_description/urdf/so101.urdf"),
            "root_link": "gripper_link",
        }
    )
    analysis = analyse_source(process_urdf(descriptor), "jaw")
    assert [f.name for f in analysis.fingers] == ["thumb", "index"]
    assert analysis.fingers[1].joints == () and analysis.fingers[1].tip_link == "gripper_link"
    finding = analysis.finding("gripper")
    assert finding.tag == "size" and finding.aperture_change_mm > 5.0


def test_motor_links_are_not_fingers() -> None:
    from retarget.model.descriptor import parse_descriptor
    from retarget.model.urdf_tree import process_urdf

    descriptor = parse_descriptor(
        {
            "name": "t",
            "urdf": _erd("tiago_description/robots/tiago.urdf"),
            "root_link": "hand_palm_link",
        }
    )
    analysis = analyse_source(process_urdf(descriptor), "t")
    assert [f.name for f in analysis.fingers] == ["thumb", "index", "middle", "ring", "pinkie"]
