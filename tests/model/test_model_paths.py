"""Paths that travel (retarget/model/resources.py): the package form a descriptor stores for a
URDF (``portable_reference``), the ``package://NAME/PATH`` form ``resolve_urdf`` reads back, and
the package folders every mesh URI of a URDF resolves against with no ROS environment
variables -- for Pinocchio (viewer geometry), MuJoCo (the twin) and meshcat."""

from __future__ import annotations

import dataclasses
import struct
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import pinocchio as pin
import pytest

from retarget.errors import DescriptorError
from retarget.model.descriptor import HandDescriptor, parse_descriptor
from retarget.model.hand import Hand
from retarget.model.registry import find_descriptor
from retarget.model.resources import (
    example_robot_data_dir,
    package_dirs,
    portable_reference,
    resolve_package_uri,
    urdf_dir,
)
from retarget.model.twin import mujoco_model, mujoco_xml
from retarget.model.urdf_tree import locate_urdf, process_urdf, resolve_urdf
from retarget.viewer.scene import HandVisual

#: example-robot-data URDFs with meshes in every layout it uses (STL, DAE, OBJ; urdf/ and robots/)
ROBOTS = (
    "pr2_description/urdf/pr2.urdf",
    "baxter_description/urdf/baxter.urdf",
    "alex_description/urdf/alex_sake_hands.urdf",
    "tiago_pro_description/robots/tiago_pro.urdf",
    "allegro_hand_description/urdf/allegro_right_hand.urdf",
)
#: mesh formats Pinocchio's loader reads (DAE through assimp)
LOADABLE = (".stl", ".obj", ".dae")

MINIMAL = """<robot name="{name}">
  <link name="base">
    <visual><geometry><mesh filename="{mesh}"/></geometry></visual>
    <collision><geometry><mesh filename="{mesh}"/></geometry></collision>
  </link>
  <link name="finger"><inertial><mass value="0.01"/>
    <inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j" type="revolute"><parent link="base"/><child link="finger"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


def _tetrahedron_stl() -> bytes:
    """A binary STL tetrahedron, 1 cm edges along the axes [m]: one mesh that Pinocchio,
    MuJoCo (binary STL only) and meshcat all read."""
    corners = [(0.0, 0.0, 0.0), (0.01, 0.0, 0.0), (0.0, 0.01, 0.0), (0.0, 0.0, 0.01)]
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    data = bytearray(b"tetrahedron".ljust(80, b" ")) + struct.pack("<I", len(faces))
    for face in faces:
        data += struct.pack("<3f", 0.0, 0.0, 0.0)
        for k in face:
            data += struct.pack("<3f", *corners[k])
        data += struct.pack("<H", 0)
    return bytes(data)


@pytest.fixture()
def no_ros(monkeypatch: pytest.MonkeyPatch) -> None:
    """No ROS environment: package folders must come from the files themselves."""
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)


def _robots() -> Path:
    return example_robot_data_dir() / "robots"


def _descriptor(urdf: str, tmp_path: Path, **fields: object) -> HandDescriptor:
    data: dict[str, object] = {"name": "probe", "urdf": urdf, "joints": {}}
    data.update(fields)
    return parse_descriptor(data, source=tmp_path / "probe.toml")


def _package(root: Path, name: str) -> Path:
    """A package folder ``root/name`` with ``urdf/hand.urdf`` and ``meshes/palm.stl``."""
    folder = root / name
    (folder / "urdf").mkdir(parents=True)
    (folder / "meshes").mkdir()
    (folder / "meshes" / "palm.stl").write_bytes(_tetrahedron_stl())
    mesh = f"package://{name}/meshes/palm.stl"
    (folder / "urdf" / "hand.urdf").write_text(MINIMAL.format(name=name, mesh=mesh))
    return folder


@pytest.mark.usefixtures("no_ros")
@pytest.mark.parametrize("rel", ROBOTS)
def test_every_mesh_of_example_robot_data_resolves_without_ros(rel: str, tmp_path: Path) -> None:
    path = _robots() / rel
    # the reference `retarget add` used to write: the absolute path inside site-packages
    urdf, dirs = resolve_urdf(_descriptor(str(path), tmp_path))
    assert urdf == path
    meshes = [m.get("filename", "") for m in ET.parse(path).getroot().iter("mesh")]
    assert meshes
    for uri in meshes:
        found = resolve_package_uri(uri, dirs)
        assert found is not None and Path(found).is_file(), f"{rel}: {uri} not found in {dirs}"
        # a format Pinocchio cannot read would be skipped only if it were a .dae that exists
        assert Path(found).suffix.lower() in LOADABLE, f"{rel}: {uri}: unsupported format"
    text = path.read_text(encoding="utf-8")
    model = pin.buildModelFromXML(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        geometry = pin.buildGeomFromUrdfString(
            model, text, pin.GeometryType.VISUAL, package_dirs=[str(d) for d in dirs]
        )
    paths = [Path(obj.meshPath) for obj in geometry.geometryObjects]
    meshes_found = [p for p in paths if p.suffix.lower() in LOADABLE]  # not BOX, SPHERE, ...
    assert meshes_found and all(p.is_file() for p in meshes_found)


@pytest.mark.usefixtures("no_ros")
def test_both_example_robot_data_layouts_are_package_dirs() -> None:
    share = example_robot_data_dir()
    # package://example-robot-data/robots/... needs share/'s parent; package://b1_description/...
    # (b1.urdf) needs the robots/ folder
    uri_dirs = package_dirs(Path("/elsewhere/copy.urdf"), "package://example-robot-data/robots/x")
    assert share.parent in uri_dirs
    b1 = package_dirs(Path("/elsewhere/b1.urdf"), '<mesh filename="package://b1_description/m"/>')
    assert share / "robots" in b1
    assert package_dirs(Path("/elsewhere/plain.urdf"), "<robot/>") == (Path("/elsewhere"),)


@pytest.mark.usefixtures("no_ros")
def test_a_hand_added_by_absolute_path_renders_in_every_backend(tmp_path: Path) -> None:
    allegro = find_descriptor("allegro")
    absolute = str(locate_urdf(allegro))
    hand = Hand(dataclasses.replace(allegro, urdf=absolute))
    visual = HandVisual(hand)  # Pinocchio geometry, as meshcat draws it
    assert not visual.skipped
    meshes = [p.source for p in visual.parts if p.source.lower().endswith(".stl")]
    assert len(meshes) == 21 and all(Path(m).is_file() for m in meshes)
    # MuJoCo: every mesh element kept, with a real path (an unresolved one would be dropped)
    before = list(ET.fromstring(hand.source.xml).iter("mesh"))
    after = list(ET.fromstring(mujoco_xml(hand.source.xml, hand.source.package_dirs)).iter("mesh"))
    assert len(after) == len(before) == 21
    assert all(Path(m.get("filename", "")).is_file() for m in after)
    mujoco_model(hand.source.xml, hand.source.package_dirs, "allegro")


def test_portable_reference_of_the_project_and_example_robot_data_files() -> None:
    human = urdf_dir() / "human_right.urdf"
    assert portable_reference(human) == "retarget:human_right.urdf"
    rel = "allegro_hand_description/urdf/allegro_right_hand.urdf"
    assert portable_reference(_robots() / rel) == f"example-robot-data:{rel}"


def test_every_portable_reference_reads_back_to_the_same_file(tmp_path: Path) -> None:
    for path in (urdf_dir() / "sdh.urdf", *(_robots() / rel for rel in ROBOTS)):
        reference = portable_reference(path)
        assert not Path(reference).is_absolute()
        located = locate_urdf(_descriptor(reference, tmp_path))
        assert located.resolve() == path.resolve()


def test_a_file_outside_any_package_keeps_its_path(tmp_path: Path) -> None:
    path = tmp_path / "loose" / "hand.urdf"
    assert portable_reference(path) == str(path)


@pytest.mark.usefixtures("no_ros")
def test_a_python_distribution_folder_gives_a_package_uri(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    site = tmp_path / "venv" / "site-packages"
    folder = _package(site, "fakehand_description")
    monkeypatch.syspath_prepend(str(site))
    urdf = folder / "urdf" / "hand.urdf"
    reference = portable_reference(urdf)
    assert reference == "package://fakehand_description/urdf/hand.urdf"
    source = process_urdf(_descriptor(reference, tmp_path))
    assert source.path.resolve() == urdf.resolve()
    # a URDF elsewhere that uses the package's meshes finds them through importlib
    copy = tmp_path / "elsewhere" / "copy.urdf"
    copy.parent.mkdir()
    copy.write_text(urdf.read_text())
    found = resolve_package_uri(
        "package://fakehand_description/meshes/palm.stl", package_dirs(copy, copy.read_text())
    )
    assert found is not None and Path(found).resolve() == (folder / "meshes" / "palm.stl")


def test_a_ros_package_gives_a_package_uri_only_where_ros_finds_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    workspace = tmp_path / "ws" / "src"
    folder = _package(workspace, "my_description")
    (folder / "package.xml").write_text("<package><name>my_description</name></package>")
    urdf = folder / "urdf" / "hand.urdf"
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    assert portable_reference(urdf) == str(urdf)  # nothing would find it again
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(workspace))
    assert portable_reference(urdf) == "package://my_description/urdf/hand.urdf"
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    prefix = tmp_path / "install"
    (prefix / "share").mkdir(parents=True)
    (prefix / "share" / "my_description").symlink_to(folder)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    reference = portable_reference(urdf)
    assert reference == "package://my_description/urdf/hand.urdf"
    located = locate_urdf(_descriptor(reference, tmp_path))
    assert located.resolve() == urdf.resolve()


@pytest.mark.usefixtures("no_ros")
def test_meshes_of_the_own_and_of_a_sibling_package_resolve_from_the_urdf_folder(
    tmp_path: Path,
) -> None:
    workspace = tmp_path / "ws"
    own = _package(workspace, "a_description")
    _package(workspace, "b_description")
    urdf = own / "urdf" / "hand.urdf"
    text = MINIMAL.format(name="a", mesh="package://b_description/meshes/palm.stl")
    urdf.write_text(text + "<!-- package://a_description/meshes/palm.stl -->")
    dirs = package_dirs(urdf, urdf.read_text())
    assert dirs[0] == urdf.parent and workspace in dirs
    for uri in (
        "package://a_description/meshes/palm.stl",
        "package://b_description/meshes/palm.stl",
        "package:///b_description/meshes/palm.stl",  # the extra slash of some URDFs
    ):
        assert resolve_package_uri(uri, dirs) is not None, uri
    assert resolve_package_uri("package://c_description/meshes/palm.stl", dirs) is None
    source = process_urdf(_descriptor(str(urdf), tmp_path))
    model = pin.buildModelFromXML(source.xml)
    geometry = pin.buildGeomFromUrdfString(
        model, source.xml, pin.GeometryType.VISUAL, package_dirs=[str(d) for d in dirs]
    )
    assert Path(geometry.geometryObjects[0].meshPath).resolve() == (
        workspace / "b_description" / "meshes" / "palm.stl"
    )
    twin = mujoco_model(source.xml, source.package_dirs, "a")
    assert twin.nmesh == 1


def test_a_package_reference_that_finds_nothing_names_what_was_searched(tmp_path: Path) -> None:
    with pytest.raises(DescriptorError, match=r"field 'urdf'.*no installed package 'nowhere_pkg'"):
        locate_urdf(_descriptor("package://nowhere_pkg/urdf/x.urdf", tmp_path))
    with pytest.raises(
        DescriptorError,
        match=r"package 'example-robot-data' .* has no file 'robots/allegro_hand_description/urdf/"
        r"allegro_rigt_hand.urdf' \(did you mean 'robots/allegro_hand_description/urdf/"
        r"allegro_right_hand.urdf'",
    ):
        locate_urdf(
            _descriptor(
                "package://example-robot-data/robots/allegro_hand_description/urdf/"
                "allegro_rigt_hand.urdf",
                tmp_path,
            )
        )
    with pytest.raises(
        DescriptorError, match=r"file not found: .*\(did you mean 'allegro_hand_description/urdf/"
    ):
        locate_urdf(
            _descriptor("example-robot-data:allegro_hand_description/urdf/allegro.urdf", tmp_path)
        )
