"""Models fail with one line of our own (issue 13): what urdfdom, Pinocchio and MuJoCo print
is captured at the file-descriptor level and folded into it (retarget/model/resources.py
``NativeOutput``; retarget/model/hand.py, twin.py, analysis.py, mjcf.py); the SAKE gripper's
repeated geom names no longer make MuJoCo warn; a frame named like both a joint and a link is
one clear error; URDF and MJCF numbers, counts and depths are bounded before Pinocchio or
MuJoCo reads them (retarget/model/urdf_tree.py, mjcf.py)."""

from __future__ import annotations

import os
import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import retarget
from retarget.cli.main import main
from retarget.errors import DescriptorError
from retarget.model.analysis import analyse_source
from retarget.model.descriptor import HandDescriptor, parse_descriptor
from retarget.model.hand import Hand
from retarget.model.mjcf import mjcf_to_urdf
from retarget.model.resources import NativeOutput, native_summary
from retarget.model.twin import mujoco_twin, mujoco_xml
from retarget.model.urdf_tree import process_urdf

LIMIT = '<axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/>'


def _urdf(joint_type: str = "revolute", joint_body: str = LIMIT, links: str = "") -> str:
    return (
        f'<robot name="r"><link name="base"/><link name="finger"/>{links}'
        f'<joint name="j" type="{joint_type}"><parent link="base"/><child link="finger"/>'
        f"{joint_body}</joint></robot>"
    )


def _descriptor(tmp_path: Path, text: str, **fields: object) -> HandDescriptor:
    urdf = tmp_path / "noisy.urdf"
    urdf.write_text(text)
    data: dict[str, object] = {"name": "noisy", "urdf": str(urdf), "joints": {"j": "curl"}}
    data.update(fields)
    return parse_descriptor(data, source=tmp_path / "noisy.toml")


def _registry(tmp_path: Path, text: str) -> Path:
    registry = tmp_path / "reg"
    registry.mkdir()
    (registry / "noisy.urdf").write_text(text)
    (registry / "noisy.toml").write_text(
        'name = "noisy"\nurdf = "noisy.urdf"\n[joints]\nj = "curl"\n'
    )
    return registry


# ---- urdfdom -------------------------------------------------------------------------------

#: urdfdom refuses a revolute joint without <limit> and prints four lines about it
NO_LIMIT = _urdf(joint_body='<axis xyz="1 0 0"/>')


def test_urdfdoms_lines_are_folded_into_our_one_line(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(DescriptorError) as caught:
        Hand(_descriptor(tmp_path, NO_LIMIT))
    message = str(caught.value)
    assert message.startswith("hand 'noisy': field 'urdf': Pinocchio cannot load ")
    assert "Joint [j] is of type REVOLUTE but it does not specify limits" in message
    assert "joint.cpp" not in message
    assert "\n" not in message
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # nothing reached file descriptors 1 and 2


def test_a_bad_urdf_through_the_cli_is_one_line_at_the_descriptor_level(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    registry = _registry(tmp_path, NO_LIMIT)
    code = main(["show", "noisy", "--registry", str(registry)])
    out, err = capfd.readouterr()
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "does not specify limits" in err and "Error:" not in err


def test_an_unparsable_limit_is_ours_before_urdfdom_sees_it(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    body = '<axis xyz="1 0 0"/><limit lower="0" upper="abc" effort="1" velocity="1"/>'
    with pytest.raises(DescriptorError, match=r"joint 'j' <limit>: upper='abc' is not a finite"):
        Hand(_descriptor(tmp_path, _urdf(joint_body=body)))
    assert capfd.readouterr().err == ""


# ---- the capture itself ------------------------------------------------------------------------


def test_native_output_takes_what_is_written_to_fd_2(capfd: pytest.CaptureFixture[str]) -> None:
    capture = NativeOutput()
    with pytest.raises(ValueError), capture:
        os.write(2, b"Error:   Joint [j] is broken\n         at line 9 in /src/joint.cpp\n")
        raise ValueError("boom")
    assert "Joint [j] is broken" in capture.text
    assert capture.summary() == "Joint [j] is broken"
    os.write(2, b"after\n")  # fd 2 is restored, even after the exception
    assert capfd.readouterr().err == "after\n"


def test_a_good_build_shows_a_librarys_warning_as_one_note(
    capfd: pytest.CaptureFixture[str],
) -> None:
    with NativeOutput(note="hand 'x': MuJoCo"):
        os.write(2, b"WARNING: something odd\n\nWARNING: something odd\n\n")
    assert capfd.readouterr().err == "note: hand 'x': MuJoCo: something odd\n"
    with NativeOutput(note="quiet"):
        pass
    assert capfd.readouterr().err == ""


def test_a_long_output_is_shortened() -> None:
    summary = native_summary("\n".join(f"Error: line {k}" for k in range(1000)))
    assert len(summary) <= 300 and summary.endswith("...")


def test_captures_of_two_threads_do_not_mix() -> None:
    texts: dict[int, str] = {}

    def work(k: int) -> None:
        for _ in range(20):
            capture = NativeOutput()
            with capture:
                os.write(2, f"thread {k}\n".encode())
                time.sleep(0.001)
            texts[k] = capture.text
            assert capture.text == f"thread {k}\n"

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert texts == {k: f"thread {k}\n" for k in range(4)}


# ---- MuJoCo ----------------------------------------------------------------------------------


def test_the_sake_gripper_compiles_without_a_word(capfd: pytest.CaptureFixture[str]) -> None:
    hand = retarget.load_hand("sake_gripper")
    mujoco_twin(hand)
    analyse_source(hand.source, "sake_gripper")
    out, err = capfd.readouterr()
    assert "WARNING" not in out + err and err == ""


def test_visual_and_collision_elements_get_unique_names() -> None:
    hand = retarget.load_hand("sake_gripper")
    robot = ET.fromstring(mujoco_xml(hand.source.xml, hand.source.package_dirs))
    names = [e.get("name") for tag in ("visual", "collision") for e in robot.iter(tag)]
    assert names and all(names) and len(set(names)) == len(names)
    original = ET.fromstring(hand.source.xml)
    repeated = [e.get("name") for e in original.iter("visual")]
    assert len(set(repeated)) < len(repeated)  # the URDF itself repeats names


def test_an_mjcf_with_nan_is_one_line_and_mujocos_warning_is_folded(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "nan.xml"
    path.write_text(
        '<mujoco><worldbody><body name="palm"><body name="f" pos="nan 0 0">'
        '<joint name="j" axis="1 0 0" range="0 1"/><geom size="0.01"/></body></body>'
        "</worldbody></mujoco>"
    )
    with pytest.raises(DescriptorError, match=r"MuJoCo's body_pos holds nan; accepted: finite"):
        mjcf_to_urdf(path, "hand 'nan'")
    assert capfd.readouterr().err == ""


# ---- frames named like a joint and a link ---------------------------------------------------

PALM_JOINT = (
    """<robot name="r"><link name="base"/><link name="palm"/><link name="f"/>
<joint name="palm" type="revolute"><parent link="base"/><child link="palm"/>"""
    + LIMIT
    + """
</joint><joint name="j" type="revolute"><parent link="palm"/><child link="f"/>"""
    + LIMIT
    + """
</joint></robot>"""
)


def test_a_palm_frame_named_like_a_joint_and_a_link_is_one_clear_error(tmp_path: Path) -> None:
    descriptor = _descriptor(
        tmp_path, PALM_JOINT, joints={"palm": "curl", "j": "curl"}, frames={"palm": "palm"}
    )
    message = (
        r"hand 'noisy': field 'frames.palm': frame 'palm' is the name of both a joint and a link "
        r"of the URDF, so Pinocchio cannot tell which is meant \(several frames match\); add the "
        r'frame under a new name instead: palm = \{ name = "palm_frame", parent = "palm" \}'
    )
    with pytest.raises(DescriptorError, match=message):
        Hand(descriptor)
    fixed = _descriptor(
        tmp_path,
        PALM_JOINT,
        joints={"palm": "curl", "j": "curl"},
        frames={"palm": {"name": "palm_frame", "parent": "palm"}},
    )
    hand = Hand(fixed)
    assert hand.frame_placements(hand.origin).shape == (1, 4, 4)


def test_an_added_frame_named_like_a_joint_must_be_renamed(tmp_path: Path) -> None:
    descriptor = _descriptor(
        tmp_path,
        PALM_JOINT,
        joints={"palm": "curl", "j": "curl"},
        frames={"palm": {"parent": "base"}},
    )
    with pytest.raises(
        DescriptorError, match=r"the added frame 'palm' has the name of a joint .*rename the added"
    ):
        process_urdf(descriptor)


def test_a_fingertip_named_like_a_joint_and_a_link_names_its_field(tmp_path: Path) -> None:
    descriptor = _descriptor(
        tmp_path,
        PALM_JOINT,
        joints={"palm": "curl", "j": "curl"},
        frames={"fingertips": {"index": "palm"}},
    )
    with pytest.raises(DescriptorError, match=r"field 'frames.fingertips.index': frame 'palm'"):
        Hand(descriptor)


# ---- bounded numbers ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ('<origin xyz="nan 0 0"/>' + LIMIT, r"<origin>: xyz='nan 0 0' is not 3 finite numbers"),
        ('<origin xyz="0 0"/>' + LIMIT, r"<origin>: xyz='0 0' is not 3 finite numbers"),
        ('<origin rpy="inf 0 0"/>' + LIMIT, r"<origin>: rpy='inf 0 0' is not 3 finite"),
        ('<origin xyz="1e999 0 0"/>' + LIMIT, r"<origin>: xyz='1e999 0 0' is not 3 finite"),
        ('<origin xyz="0x10 0 0"/>' + LIMIT, r"<origin>: xyz='0x10 0 0' is not 3 finite"),
        (
            '<origin xyz="1e300 0 0"/>' + LIMIT,
            r"<origin>: xyz='1e300 0 0': 1e\+300 is beyond the limit \|x\| <= 10000",
        ),
        (
            '<axis xyz="0 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/>',
            r"<axis>: xyz='0 0 0' has no direction",
        ),
        (
            '<axis xyz="1 0 0"/><limit lower="1" upper="0" effort="1" velocity="1"/>',
            r"<limit>: lower=1 is above upper=0",
        ),
        (
            '<axis xyz="1 0 0"/><limit lower="-1e16" upper="1e16" effort="1" velocity="1"/>',
            r"<limit>: lower='-1e16': -1e\+16 is beyond the limit",
        ),
        (
            '<axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="-1"/>',
            r"<limit>: velocity='-1' is negative",
        ),
        (LIMIT + '<dynamics damping="1e99"/>', r"<dynamics>: damping='1e99': 1e\+99 is beyond"),
    ],
)
def test_urdf_numbers_are_finite_and_bounded(body: str, match: str, tmp_path: Path) -> None:
    with pytest.raises(DescriptorError, match=r"hand 'noisy': field 'urdf': .*joint 'j' " + match):
        process_urdf(_descriptor(tmp_path, _urdf(joint_body=body)))


@pytest.mark.parametrize(
    ("link", "match"),
    [
        ('<inertial><mass value="-1"/></inertial>', r"<inertial><mass>: value='-1' is negative"),
        (
            '<inertial><inertia ixx="nan" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>',
            r"<inertial><inertia>: ixx='nan' is not a finite number",
        ),
        (
            '<visual><geometry><box size="1 1"/></geometry></visual>',
            r"<visual><box>: size='1 1' is not 3",
        ),
        (
            '<collision><geometry><sphere radius="1e9"/></geometry></collision>',
            r"<collision><sphere>: radius='1e9': 1e\+09 is beyond",
        ),
        (
            '<visual><geometry><mesh filename="m.stl" scale="1 inf 1"/></geometry></visual>',
            r"<visual><mesh>: scale='1 inf 1' is not 3 finite",
        ),
    ],
)
def test_link_numbers_are_finite_and_bounded(link: str, match: str, tmp_path: Path) -> None:
    text = _urdf(links=f'<link name="extra">{link}</link>').replace(
        "</robot>",
        '<joint name="x" type="fixed"><parent link="finger"/><child link="extra"/></joint></robot>',
    )
    with pytest.raises(DescriptorError, match=r"link 'extra' " + match):
        process_urdf(_descriptor(tmp_path, text))


def test_a_mimic_multiplier_of_1e999_is_refused(tmp_path: Path) -> None:
    text = _urdf().replace(
        "</robot>",
        '<link name="g"/><joint name="k" type="revolute"><parent link="finger"/>'
        f'<child link="g"/>{LIMIT}<mimic joint="j" multiplier="1e999"/></joint></robot>',
    )
    with pytest.raises(DescriptorError, match=r"joint 'k' <mimic>: multiplier='1e999' is not a"):
        process_urdf(_descriptor(tmp_path, text))


# ---- bounded sizes ----------------------------------------------------------------------------


def test_100000_links_are_refused_quickly(tmp_path: Path) -> None:
    links = "".join(f'<link name="l{k}"/>' for k in range(100_000))
    start = time.perf_counter()
    with pytest.raises(DescriptorError, match=r"has 100002 <link> elements; at most 1000 are"):
        process_urdf(_descriptor(tmp_path, _urdf(links=links)))
    assert time.perf_counter() - start < 5.0


def test_a_chain_deeper_than_the_limit_is_refused(tmp_path: Path) -> None:
    links = "".join(f'<link name="c{k}"/>' for k in range(100))
    joints = "".join(
        f'<joint name="q{k}" type="revolute"><parent link="{"finger" if k == 0 else f"c{k - 1}"}"/>'
        f'<child link="c{k}"/>{LIMIT}</joint>'
        for k in range(100)
    )
    text = _urdf(links=links).replace("</robot>", joints + "</robot>")
    with pytest.raises(DescriptorError, match=r"passes more than 64 links, the limit"):
        process_urdf(_descriptor(tmp_path, text))


def test_deep_xml_and_huge_files_are_refused(tmp_path: Path) -> None:
    deep = _urdf().replace(
        "</robot>", "<gazebo>" + "<a>" * 100 + "</a>" * 100 + "</gazebo></robot>"
    )
    with pytest.raises(DescriptorError, match=r"XML nested deeper than 64 elements"):
        process_urdf(_descriptor(tmp_path, deep))
    big = _urdf().replace("</robot>", " " * (17 * 2**20) + "</robot>")
    with pytest.raises(DescriptorError, match=r"is larger than 16777216 bytes, the limit"):
        process_urdf(_descriptor(tmp_path, big))


def test_links_and_joints_need_unique_names(tmp_path: Path) -> None:
    with pytest.raises(DescriptorError, match=r"two <link> elements are named 'base'"):
        process_urdf(_descriptor(tmp_path, _urdf(links='<link name="base"/>')))
    with pytest.raises(DescriptorError, match=r"a <link> has no name"):
        process_urdf(_descriptor(tmp_path, _urdf(links="<link/>")))


def test_an_mjcf_beyond_the_limits_is_refused_before_it_compiles(tmp_path: Path) -> None:
    many = tmp_path / "many.xml"
    bodies = "".join(f'<body name="b{k}"><geom size="0.01"/></body>' for k in range(1500))
    many.write_text(f"<mujoco><worldbody>{bodies}</worldbody></mujoco>")
    with pytest.raises(DescriptorError, match=r"1500 bodies; at most 1000 are accepted"):
        mjcf_to_urdf(many, "hand 'many'")
    deep = tmp_path / "deep.xml"
    deep.write_text(
        "<mujoco><worldbody>" + '<body><geom size="0.01"/>' * 100 + "</body>" * 100
        + "</worldbody></mujoco>"
    )  # fmt: skip
    with pytest.raises(DescriptorError, match=r"bodies nested deeper than 64"):
        mjcf_to_urdf(deep, "hand 'deep'")


def test_an_mjcf_mesh_outside_its_folder_is_refused_before_mujoco_reads_it(tmp_path: Path) -> None:
    (tmp_path / "model").mkdir()
    path = tmp_path / "model" / "hand.xml"
    path.write_text(
        '<mujoco><compiler meshdir="../../../../../../../.."/><asset><mesh name="m" file="etc/hostname.stl"/>'
        '</asset><worldbody><body name="palm"><geom type="mesh" mesh="m"/></body></worldbody>'
        "</mujoco>"
    )
    with pytest.raises(DescriptorError, match=r"mesh 'm': file '/etc/hostname.stl' is refused"):
        mjcf_to_urdf(path, "hand 'outside'")


def test_an_mjcf_include_outside_its_folder_is_refused_before_mujoco_reads_it(
    tmp_path: Path,
) -> None:
    (tmp_path / "model").mkdir()
    (tmp_path / "secret.xml").write_text("<mujoco/>")
    path = tmp_path / "model" / "hand.xml"
    path.write_text('<mujoco><include file="../secret.xml"/><worldbody/></mujoco>')
    with pytest.raises(DescriptorError, match=r"<include file='../secret.xml'> is refused"):
        mjcf_to_urdf(path, "hand 'outside'")
