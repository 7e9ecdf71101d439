"""Bad models get one clear error (retarget/model/urdf_tree.py ``process_urdf``): a
DescriptorError naming the hand, the field, what was wrong and what is accepted, raised before
anything is built -- so ``retarget add`` writes nothing."""

from __future__ import annotations

from pathlib import Path

import pytest

import retarget
from retarget.cli.main import main
from retarget.errors import DescriptorError
from retarget.model.descriptor import HandDescriptor, parse_descriptor
from retarget.model.hand import Hand
from retarget.model.resources import example_robot_data_dir
from retarget.model.urdf_tree import process_urdf

LIMIT = '<axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/>'


def _joint(name: str, parent: str, child: str, kind: str = "revolute", extra: str = "") -> str:
    body = LIMIT if kind != "fixed" else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f"{body}{extra}</joint>"
    )


def _robot(links: str, *joints: str) -> str:
    names = "".join(f'<link name="{n}"/>' for n in links.split())
    return f'<robot name="bad">{names}{"".join(joints)}</robot>'


#: palm -> index_1 -> index_2 (mimics index_1), palm -> thumb, all below an arm link
HAND = _robot(
    "arm palm index_1 index_2 thumb",
    _joint("wrist", "arm", "palm", "fixed"),
    _joint("index_q1", "palm", "index_1"),
    _joint("index_q2", "index_1", "index_2", extra='<mimic joint="index_q1"/>'),
    _joint("thumb_q", "palm", "thumb"),
)


def _descriptor(tmp_path: Path, text: str, **fields: object) -> HandDescriptor:
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(text)
    data: dict[str, object] = {"name": "bad_hand", "urdf": str(urdf), "joints": {}}
    data.update(fields)
    return parse_descriptor(data, source=tmp_path / "bad_hand.toml")


def _psyonic(tmp_path: Path) -> HandDescriptor:
    return parse_descriptor(
        {
            "name": "psyonic",
            "urdf": "example-robot-data:alex_description/urdf/alex_psyonic_hands.urdf",
            "root_link": "RightPsyonicAbilityBaseLink",
            "joints": {},
        },
        source=tmp_path / "psyonic.toml",
    )


def test_the_good_hand_loads(tmp_path: Path) -> None:
    source = process_urdf(_descriptor(tmp_path, HAND, root_link="palm"))
    assert source.actuated_joints == ("index_q1", "thumb_q")


def test_psyonic_mimic_leader_without_its_side_prefix(tmp_path: Path) -> None:
    message = (
        r"hand 'psyonic': field 'urdf': .*alex_psyonic_hands\.urdf: joint 'Right_index_q2' "
        r"mimics 'index_q1', which is not a joint of the sub-tree below root_link "
        r"'RightPsyonicAbilityBaseLink' \(did you mean 'Right_index_q1'.*a mimic joint must "
        r"follow a moving joint"
    )
    with pytest.raises(DescriptorError, match=message):
        process_urdf(_psyonic(tmp_path))
    with pytest.raises(DescriptorError, match=message):  # no more ValueError from hand.py
        Hand(_psyonic(tmp_path))


def test_psyonic_through_add_writes_nothing(tmp_path: Path) -> None:
    registry = tmp_path / "reg"
    urdf = example_robot_data_dir() / "robots" / "alex_description/urdf/alex_psyonic_hands.urdf"
    with pytest.raises(DescriptorError, match=r"'Right_index_q2' mimics 'index_q1'"):
        retarget.add_robot(
            urdf,
            "psyonic",
            {"Right_index_q1": "curl"},
            root_link="RightPsyonicAbilityBaseLink",
            registry=registry,
        )
    assert not registry.exists() or not list(registry.glob("*.toml"))


def test_psyonic_through_the_cli_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    registry = tmp_path / "reg"
    urdf = example_robot_data_dir() / "robots" / "alex_description/urdf/alex_psyonic_hands.urdf"
    code = main(
        [
            "add",
            str(urdf),
            "--name",
            "psyonic",
            "--root",
            "RightPsyonicAbilityBaseLink",
            "--tag",
            "Right_index_q1=curl",
            "--registry",
            str(registry),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "joint 'Right_index_q2' mimics 'index_q1'" in err and "'Right_index_q1'" in err
    assert not registry.exists() or not list(registry.glob("*.toml"))


def test_a_mimic_leader_that_is_not_in_the_urdf(tmp_path: Path) -> None:
    text = HAND.replace('<mimic joint="index_q1"/>', '<mimic joint="idx_q1"/>')
    with pytest.raises(
        DescriptorError,
        match=r"hand 'bad_hand': field 'urdf': .*joint 'index_q2' mimics 'idx_q1', which is not "
        r"a joint of the URDF \(did you mean 'index_q1'",
    ):
        process_urdf(_descriptor(tmp_path, text))


def test_a_mimic_leader_outside_the_sub_tree(tmp_path: Path) -> None:
    with pytest.raises(
        DescriptorError,
        match=r"joint 'index_q2' mimics 'index_q1', which lies outside the sub-tree below "
        r"root_link 'index_1' \(pick a root link above both joints\)",
    ):
        process_urdf(_descriptor(tmp_path, HAND, root_link="index_1"))


def test_a_mimic_leader_that_is_itself_a_mimic_joint(tmp_path: Path) -> None:
    text = HAND.replace(
        _joint("thumb_q", "palm", "thumb"),
        _joint("thumb_q", "palm", "thumb", extra='<mimic joint="index_q2"/>'),
    )
    with pytest.raises(
        DescriptorError,
        match=r"joint 'thumb_q' mimics 'index_q2', which itself mimics 'index_q1'; chained mimic "
        r"joints are not supported: make 'thumb_q' follow 'index_q1' directly",
    ):
        process_urdf(_descriptor(tmp_path, text, root_link="palm"))


def test_a_mimic_leader_that_is_not_a_moving_joint(tmp_path: Path) -> None:
    text = HAND.replace('<mimic joint="index_q1"/>', '<mimic joint="wrist"/>')
    with pytest.raises(
        DescriptorError, match=r"joint 'index_q2' mimics 'wrist', a fixed joint, not a moving one"
    ):
        process_urdf(_descriptor(tmp_path, text))
    itself = HAND.replace('<mimic joint="index_q1"/>', '<mimic joint="index_q2"/>')
    with pytest.raises(DescriptorError, match=r"joint 'index_q2' mimics itself"):
        process_urdf(_descriptor(tmp_path, itself))


def test_a_mimic_multiplier_that_is_not_a_number(tmp_path: Path) -> None:
    text = HAND.replace('<mimic joint="index_q1"/>', '<mimic joint="index_q1" multiplier="x"/>')
    with pytest.raises(
        DescriptorError, match=r"joint 'index_q2' <mimic>: multiplier='x' is not a finite number"
    ):
        process_urdf(_descriptor(tmp_path, text))


def test_a_root_link_that_is_not_in_the_model(tmp_path: Path) -> None:
    with pytest.raises(
        DescriptorError,
        match=r"hand 'bad_hand': field 'root_link': link 'plam' is not in the URDF \(did you "
        r"mean 'palm'.*\); accepted: a link of the URDF: arm, index_1",
    ):
        process_urdf(_descriptor(tmp_path, HAND, root_link="plam"))


def test_a_root_link_with_nothing_below_it(tmp_path: Path) -> None:
    with pytest.raises(
        DescriptorError,
        match=r"hand 'bad_hand': field 'root_link': .*the root link 'thumb' has no child links: "
        r"there is nothing below it \(its parent link: 'palm'\); accepted: the hand's base link",
    ):
        process_urdf(_descriptor(tmp_path, HAND, root_link="thumb"))
    lonely = _robot("palm")
    with pytest.raises(
        DescriptorError, match=r"field 'urdf': .*the root link 'palm' has no child links"
    ):
        process_urdf(_descriptor(tmp_path, lonely))


def test_a_tree_without_a_moving_joint(tmp_path: Path) -> None:
    rigid = _robot("palm a b", _joint("f1", "palm", "a", "fixed"), _joint("f2", "a", "b", "fixed"))
    with pytest.raises(
        DescriptorError,
        match=r"hand 'bad_hand': field 'urdf': .*no actuated joint below 'palm'.*accepted: a "
        r"tree with at least one revolute, continuous or prismatic joint",
    ):
        process_urdf(_descriptor(tmp_path, rigid))
    with pytest.raises(DescriptorError, match=r"field 'root_link': .*no actuated joint below 'a'"):
        process_urdf(_descriptor(tmp_path, rigid, root_link="a"))


def test_several_root_links_ask_for_root_link(tmp_path: Path) -> None:
    two = _robot(
        "left_palm left_f right_palm right_f",
        _joint("l", "left_palm", "left_f"),
        _joint("r", "right_palm", "right_f"),
    )
    with pytest.raises(
        DescriptorError,
        match=r"hand 'bad_hand': field 'urdf': .* has 2 root links .*: left_palm, right_palm; a "
        r"URDF must be one tree: give root_link",
    ):
        process_urdf(_descriptor(tmp_path, two))
    assert process_urdf(_descriptor(tmp_path, two, root_link="right_palm")).actuated_joints == (
        "r",
    )


def test_a_cyclic_urdf_with_a_root_link_ends_with_the_cycle_error(tmp_path: Path) -> None:
    cyclic = _robot(
        "palm a b",
        _joint("pa", "palm", "a"),
        _joint("ab", "a", "b"),
        _joint("ba", "b", "a"),
    )
    with pytest.raises(DescriptorError, match=r"the links form a cycle or a link has two parents"):
        process_urdf(_descriptor(tmp_path, cyclic, root_link="palm"))
    with pytest.raises(DescriptorError, match=r"the links form a cycle or a link has two parents"):
        process_urdf(_descriptor(tmp_path, cyclic, root_link="a"))


def test_a_cycle_without_a_root(tmp_path: Path) -> None:
    ring = _robot("a b", _joint("ab", "a", "b"), _joint("ba", "b", "a"))
    with pytest.raises(
        DescriptorError, match=r"joint 'ba' leads back to link 'a': the links form a cycle"
    ):
        process_urdf(_descriptor(tmp_path, ring))
    island = _robot("palm f a b", _joint("pf", "palm", "f"), _joint("ab", "a", "b"))
    island = island.replace("</robot>", _joint("ba", "b", "a") + "</robot>")
    with pytest.raises(
        DescriptorError, match=r"links a, b cannot be reached from the root link 'palm'"
    ):
        process_urdf(_descriptor(tmp_path, island))


def test_a_joint_that_names_a_missing_link(tmp_path: Path) -> None:
    text = HAND.replace('<child link="thumb"/>', '<child link="thumbb"/>')
    with pytest.raises(
        DescriptorError,
        match=r"field 'urdf': .*joint 'thumb_q' has child link 'thumbb', which is not a <link> "
        r"of the URDF \(did you mean 'thumb'",
    ):
        process_urdf(_descriptor(tmp_path, text, root_link="palm"))


def test_add_writes_nothing_for_a_bad_model(tmp_path: Path) -> None:
    urdf = tmp_path / "two.urdf"
    urdf.write_text(_robot("a fa b fb", _joint("ja", "a", "fa"), _joint("jb", "b", "fb")))
    registry = tmp_path / "reg"
    with pytest.raises(DescriptorError, match=r"has 2 root links"):
        retarget.add_robot(urdf, "two", {"ja": "curl", "jb": "curl"}, registry=registry)
    assert not registry.exists() or not list(registry.glob("*.toml"))
