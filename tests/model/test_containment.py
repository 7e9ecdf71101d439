"""Containment (issue 13): a model reference never resolves outside the folder it belongs to
(retarget/model/resources.py, retarget/model/urdf_tree.py).

- ``retarget:FILE`` stays in the project's ``urdf/`` folder, ``example-robot-data:PATH`` in its
  ``robots/`` folder, ``package://NAME/PATH`` in the package ``NAME``;
- a mesh ``package://NAME/PATH`` stays in its package; a relative, absolute or ``file://`` mesh
  path below the URDF's folder, its ROS package or a folder holding the packages it names;
- a refused mesh makes ``process_urdf`` (so ``Hand``, ``retarget add``, ``check``, ``show``)
  fail with one line naming the link, the mesh and the rule.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import retarget
from retarget.cli.main import main
from retarget.errors import DescriptorError
from retarget.model.descriptor import HandDescriptor, parse_descriptor
from retarget.model.hand import Hand
from retarget.model.resources import (
    mesh_problem,
    package_dirs,
    package_file,
    resolve_package_uri,
)
from retarget.model.twin import mujoco_xml
from retarget.model.urdf_tree import locate_urdf, process_urdf

HAND = """<robot name="probe">
  <link name="base">
    <visual><geometry><mesh filename="{mesh}"/></geometry></visual>
  </link>
  <link name="finger"/>
  <joint name="j" type="revolute"><parent link="base"/><child link="finger"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""
#: a binary STL header with no triangles: enough for the file-existence checks here
STL = b"probe".ljust(80, b" ") + b"\0\0\0\0"


def _descriptor(tmp_path: Path, urdf: str, **fields: object) -> HandDescriptor:
    data: dict[str, object] = {"name": "probe", "urdf": urdf, "joints": {"j": "curl"}}
    data.update(fields)
    return parse_descriptor(data, source=tmp_path / "probe.toml")


def _model(folder: Path, mesh: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    urdf = folder / "probe.urdf"
    urdf.write_text(HAND.format(mesh=mesh))
    return urdf


# ---- the descriptor's urdf field ------------------------------------------------------------


@pytest.mark.parametrize(
    ("reference", "where"),
    [
        ("retarget:../../../../../../../../etc/passwd", "the project's urdf folder"),
        ("retarget:../pyproject.toml", "the project's urdf folder"),
        ("example-robot-data:../../../../../../etc/passwd", "example-robot-data's robots folder"),
    ],
)
def test_a_scheme_reference_cannot_leave_its_folder(
    reference: str, where: str, tmp_path: Path
) -> None:
    with pytest.raises(
        DescriptorError, match=rf"field 'urdf': '{reference}' points outside {where}"
    ):
        locate_urdf(_descriptor(tmp_path, reference))


def test_retarget_passwd_through_the_cli_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    registry = tmp_path / "reg"
    registry.mkdir()
    (registry / "evil.toml").write_text(
        'name = "evil"\nurdf = "retarget:../../../../../../../../etc/passwd"\n[joints]\n'
    )
    code = main(["show", "evil", "--registry", str(registry)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert "points outside the project's urdf folder" in err


def test_a_package_reference_cannot_climb_out_of_its_package(tmp_path: Path) -> None:
    reference = "package://example-robot-data/../../../../../../etc/passwd"
    with pytest.raises(DescriptorError, match=r"points outside the package 'example-robot-data'"):
        locate_urdf(_descriptor(tmp_path, reference))
    assert package_file("example-robot-data", "../../../../../../etc/passwd") is None
    assert package_file("example-robot-data", "robots/../../../../../../../etc/passwd") is None


def test_a_package_file_reached_through_a_link_out_of_the_package_is_not_found(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    package = tmp_path / "ros" / "leaky_description"
    package.mkdir(parents=True)
    outside = tmp_path / "secret.urdf"
    outside.write_text(HAND.format(mesh="m.stl"))
    (package / "hand.urdf").symlink_to(outside)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ros"))
    assert package_file("leaky_description", "hand.urdf") is None
    with pytest.raises(DescriptorError, match=r"has no file 'hand.urdf'"):
        locate_urdf(_descriptor(tmp_path, "package://leaky_description/hand.urdf"))


# ---- meshes --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("mesh", "reason"),
    [
        ("package://../../x.stl", r"'\.\.' is not a package name"),
        ("package://probe_description/../../x.stl", r"its path climbs out of the package"),
        ("package://probe_description/meshes/../../../x.stl", r"its path climbs out"),
    ],
)
def test_a_package_mesh_that_climbs_out_is_refused_with_one_line(
    mesh: str, reason: str, tmp_path: Path
) -> None:
    (tmp_path / "x.stl").write_bytes(STL)
    urdf = _model(tmp_path / "ws" / "probe_description" / "urdf", mesh)
    message = rf"field 'urdf': .*probe\.urdf: link 'base' <visual> mesh '{mesh}' is refused: "
    with pytest.raises(DescriptorError, match=message + reason + r".*accepted: package://NAME"):
        process_urdf(_descriptor(tmp_path, str(urdf)))
    with pytest.raises(DescriptorError, match=reason):
        Hand(_descriptor(tmp_path, str(urdf)))


def test_package_etc_hostname_finds_no_package(tmp_path: Path) -> None:
    """``package:///etc/hostname`` used to resolve through the file-system root (it holds a
    folder ``etc``): a folder above the URDF counts as a package only when it is one."""
    urdf = _model(tmp_path / "model", "package:///etc/hostname")
    dirs = package_dirs(urdf, urdf.read_text())
    assert Path("/") not in dirs
    assert resolve_package_uri("package:///etc/hostname", dirs) is None
    assert resolve_package_uri("package://etc/hostname", dirs) is None
    source = process_urdf(_descriptor(tmp_path, str(urdf)))  # a missing mesh, not a refused one
    assert "/etc/hostname" not in mujoco_xml(source.xml, source.package_dirs)
    assert "/etc/hostname" not in str(source.package_dirs)


def test_an_absolute_or_file_mesh_outside_the_models_folders_is_refused(tmp_path: Path) -> None:
    outside = tmp_path / "elsewhere" / "x.stl"
    outside.parent.mkdir()
    outside.write_bytes(STL)
    for mesh in (str(outside), f"file://{outside}", "/etc/hostname", "../elsewhere/x.stl"):
        urdf = _model(tmp_path / "model", mesh)
        with pytest.raises(
            DescriptorError, match=r"is refused: it lies outside the model's folders; accepted"
        ):
            process_urdf(_descriptor(tmp_path, str(urdf)))
        assert mesh_problem(mesh, package_dirs(urdf, urdf.read_text())) is not None


def test_an_empty_segment_cannot_make_a_package_path_absolute(tmp_path: Path) -> None:
    urdf = _model(tmp_path / "ws" / "probe_description" / "urdf", "package://probe_description/m")
    dirs = package_dirs(urdf, urdf.read_text())
    assert resolve_package_uri("package://probe_description//etc/hostname", dirs) is None


def test_meshes_below_the_urdf_folder_and_in_its_ros_package_are_accepted(tmp_path: Path) -> None:
    package = tmp_path / "my_description"
    (package / "meshes").mkdir(parents=True)
    (package / "package.xml").write_text("<package><name>my_description</name></package>")
    (package / "meshes" / "palm.stl").write_bytes(STL)
    (package / "urdf" / "local").mkdir(parents=True)
    (package / "urdf" / "local" / "tip.stl").write_bytes(STL)
    for mesh in (
        "../meshes/palm.stl",  # the ROS layout: urdf/ and meshes/ side by side
        str(package / "meshes" / "palm.stl"),
        f"file://{package / 'urdf' / 'local' / 'tip.stl'}",
        "local/tip.stl",
        "package://my_description/meshes/palm.stl",
    ):
        urdf = _model(package / "urdf", mesh)
        source = process_urdf(_descriptor(tmp_path, str(urdf)))
        found = resolve_package_uri(mesh, source.package_dirs)
        assert found is not None and Path(found).is_file(), mesh


def test_a_mesh_reached_through_a_link_out_of_the_model_is_refused(tmp_path: Path) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "x.stl").write_bytes(STL)
    folder = tmp_path / "ws" / "probe_description" / "urdf"
    folder.mkdir(parents=True)
    (folder / "meshes").symlink_to(outside)
    for mesh, reason in (
        ("meshes/x.stl", "through a symbolic link"),
        ("package://probe_description/urdf/meshes/x.stl", "through a symbolic link"),
    ):
        urdf = _model(folder, mesh)
        with pytest.raises(DescriptorError, match=reason):
            process_urdf(_descriptor(tmp_path, str(urdf)))
        assert resolve_package_uri(mesh, package_dirs(urdf, urdf.read_text())) is None


def test_a_ros2_symlink_install_still_finds_its_meshes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """colcon build --symlink-install links each installed file to the package's sources: a
    link into a package folder of the same name is followed."""
    source = tmp_path / "ws" / "src" / "my_description"
    (source / "meshes").mkdir(parents=True)
    (source / "urdf").mkdir()
    (source / "package.xml").write_text("<package><name>my_description</name></package>")
    (source / "meshes" / "palm.stl").write_bytes(STL)
    share = tmp_path / "ws" / "install" / "my_description" / "share" / "my_description"
    (share / "meshes").mkdir(parents=True)
    (share / "urdf").mkdir()
    (share / "package.xml").symlink_to(source / "package.xml")
    (share / "meshes" / "palm.stl").symlink_to(source / "meshes" / "palm.stl")
    for mesh in ("package://my_description/meshes/palm.stl", "../meshes/palm.stl"):
        (source / "urdf" / "hand.urdf").write_text(HAND.format(mesh=mesh))
        (share / "urdf" / "hand.urdf").unlink(missing_ok=True)
        (share / "urdf" / "hand.urdf").symlink_to(source / "urdf" / "hand.urdf")
        monkeypatch.setenv("AMENT_PREFIX_PATH", str(share.parents[1]))
        hand = Hand(_descriptor(tmp_path, "package://my_description/urdf/hand.urdf"))
        found = resolve_package_uri(mesh, hand.source.package_dirs)
        assert found is not None and Path(found).resolve() == source / "meshes" / "palm.stl"


def test_a_refused_mesh_makes_add_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf = _model(tmp_path / "model", "/etc/hostname")
    registry = tmp_path / "reg"
    with pytest.raises(DescriptorError, match=r"mesh '/etc/hostname' is refused"):
        retarget.add_robot(urdf, "probe", {"j": "curl"}, registry=registry)
    code = main(["add", str(urdf), "--name", "probe", "--registry", str(registry)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "mesh '/etc/hostname' is refused" in err
    assert not registry.exists() or not list(registry.glob("*.toml"))


def test_the_shipped_and_registered_hands_pass_the_rule() -> None:
    for name in ("allegro", "dex3", "panda_hand", "pr2_gripper", "sake_gripper", "sdh8"):
        hand = retarget.load_hand(name)
        for uri in set(_meshes(hand.source.xml)):
            assert mesh_problem(uri, hand.source.package_dirs) is None, (name, uri)


def _meshes(xml: str) -> list[str]:
    return [m.get("filename", "") for m in ET.fromstring(xml).iter("mesh")]


def test_package_dirs_never_hold_a_folder_found_only_by_a_bad_name(tmp_path: Path) -> None:
    urdf = _model(tmp_path / "a" / "b", "package://../x.stl")
    assert package_dirs(urdf, urdf.read_text()) == (urdf.parent,)
    assert os.path.isabs(str(package_dirs(urdf, urdf.read_text())[0]))
