"""Left hands from right ones (retarget/model/mirror.py): the mirrored URDF, as Pinocchio, coal,
MuJoCo and the viewer load it, is the reflection S = diag(1, -1, 1) of the original through
the x-z plane of its root link, at every joint vector."""

from __future__ import annotations

import copy
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from retarget.errors import DescriptorError
from retarget.model.mirror import S, mirror_transform, mirror_urdf, mirror_xyz_rpy
from retarget.model.resources import example_robot_data_dir, urdf_dir
from retarget.model.twin import mujoco_xml
from retarget.transforms import rpy_matrix
from retarget.viewer.scene import meshcat_geometry

TOL = 1e-9  # m and rad, Pinocchio (double precision throughout)
MUJOCO_TOL = 1e-6  # m: MuJoCo keeps mesh vertices in single precision
SAMPLES = 5
FLIP = np.array([1.0, -1.0, 1.0])


def _allegro() -> tuple[Path, tuple[Path, ...]]:
    share = example_robot_data_dir()
    path = share / "robots/allegro_hand_description/urdf/allegro_right_hand.urdf"
    return path, (share.parent, share)  # as resolve_urdf builds them for example-robot-data


def _hand(name: str) -> tuple[str, tuple[Path, ...]]:
    if name == "allegro_right":
        path, dirs = _allegro()
    else:
        path, dirs = urdf_dir() / f"{name}.urdf", (urdf_dir(),)
    return path.read_text(), dirs


HANDS = ["sdh8", "sdh", "human_right", "allegro_right"]


def _configurations(model: pin.Model, seed: int = 7) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    qs = [np.zeros(model.nq)]
    qs += [rng.uniform(model.lowerPositionLimit, model.upperPositionLimit) for _ in range(SAMPLES)]
    return qs


def _frames(model: pin.Model, q: np.ndarray) -> dict[str, np.ndarray]:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return {model.frames[i].name: data.oMf[i].homogeneous.copy() for i in range(model.nframes)}


def _assert_mirrored(original: np.ndarray, mirrored: np.ndarray, tol: float, what: str) -> None:
    expected = mirror_transform(original)
    position = float(np.max(np.abs(mirrored[:3, 3] - expected[:3, 3])))
    rotation = float(np.max(np.abs(mirrored[:3, :3] - expected[:3, :3])))
    assert position <= tol and rotation <= tol, f"{what}: {position:.3g} m, {rotation:.3g}"


def _nearest(points: np.ndarray, reference: np.ndarray) -> float:
    """The largest distance [m] from a point of ``points`` to its nearest ``reference`` point."""
    worst = 0.0
    for start in range(0, len(points), 512):
        chunk = points[start : start + 512]
        d2 = ((chunk[:, None, :] - reference[None, :, :]) ** 2).sum(axis=-1)
        worst = max(worst, float(np.sqrt(d2.min(axis=1)).max()))
    return worst


def _hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    return max(_nearest(a, b), _nearest(b, a))


# ---- the rpy helper -----------------------------------------------------------------------


def test_mirror_xyz_rpy_is_the_reflected_transform() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        xyz = rng.uniform(-0.1, 0.1, 3)
        rpy = rng.uniform(-math.pi, math.pi, 3)
        xyz2, rpy2 = mirror_xyz_rpy(xyz, rpy)
        np.testing.assert_array_equal(xyz2, S @ xyz)
        np.testing.assert_allclose(rpy_matrix(rpy2), S @ rpy_matrix(rpy) @ S, atol=1e-15)
        back = mirror_xyz_rpy(xyz2, rpy2)
        np.testing.assert_array_equal(back[0], xyz)
        np.testing.assert_array_equal(back[1], rpy)
    assert mirror_xyz_rpy((0.01, 0.0, 0.09), (0.0, 0.3, 0.0)) == (
        (0.01, 0.0, 0.09),
        (0.0, 0.3, 0.0),
    )
    assert all(math.copysign(1.0, v) > 0 for v in mirror_xyz_rpy((0, 0, 0), (0, 0, 0))[1])
    with pytest.raises(DescriptorError, match="3 values"):
        mirror_xyz_rpy((0.0, 0.0), (0.0, 0.0, 0.0))


def test_mirror_xyz_rpy_matches_a_mirrored_fixed_frame() -> None:
    """A frame added by offset and then mirrored with the URDF sits where mirror_xyz_rpy says."""
    xyz, rpy = (0.012, 0.034, 0.095), (0.3, -0.7, 1.9)
    text = f"""<robot name="r"><link name="palm"/><link name="tip"/>
      <joint name="tip_fixed" type="fixed"><parent link="palm"/><child link="tip"/>
        <origin xyz="{" ".join(map(repr, xyz))}" rpy="{" ".join(map(repr, rpy))}"/></joint>
    </robot>"""
    xyz2, rpy2 = mirror_xyz_rpy(xyz, rpy)
    origin = ET.fromstring(mirror_urdf(text)).find("joint/origin")
    assert origin is not None
    assert [float(v) for v in origin.get("xyz", "").split()] == list(xyz2)
    assert [float(v) for v in origin.get("rpy", "").split()] == list(rpy2)


# ---- the URDF text ------------------------------------------------------------------------

SYNTHETIC = """<robot name="synthetic">
  <!-- a comment that must survive -->
  <link name="base">
    <visual><origin xyz="0.01 0.02 0.03" rpy="0.1 0.2 0.3"/>
      <geometry><mesh filename="MESH" scale="0.5 2 1.5"/></geometry></visual>
    <collision><origin xyz="0.01 -0.02 0.03" rpy="-0.1 0.2 -0.3"/>
      <geometry><mesh filename="MESH"/></geometry></collision>
    <inertial><origin xyz="0 0.005 0.01" rpy="0.2 0.1 0.4"/><mass value="0.2"/>
      <inertia ixx="2e-4" ixy="1e-5" ixz="-2e-5" iyy="3e-4" iyz="3e-5" izz="4e-4"/></inertial>
  </link>
  <link name="a"><collision><origin xyz="0 0.01 0.02"/><geometry><box size="0.01 0.02 0.03"/>
    </geometry></collision>
    <inertial><mass value="0.1"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/>
    </inertial></link>
  <link name="b"><inertial><mass value="0.1"/>
    <inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="c"><inertial><mass value="0.1"/>
    <inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="d"><inertial><mass value="0.1"/>
    <inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="no_axis" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0.02 0.03 0.04" rpy="0.5 -0.4 0.3"/>
    <limit lower="-1" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="slide" type="prismatic"><parent link="a"/><child link="b"/>
    <origin xyz="0 -0.01 0.05"/><axis xyz="0.6 0.8 0"/>
    <limit lower="0" upper="0.04" effort="1" velocity="1"/></joint>
  <joint name="spin" type="continuous"><parent link="b"/><child link="c"/>
    <origin rpy="0 0 0.7"/><axis xyz="0.48 0.6 0.64"/></joint>
  <joint name="follow" type="revolute"><parent link="c"/><child link="d"/>
    <origin xyz="0.01 0.01 0.01" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
    <mimic joint="no_axis" multiplier="-0.5" offset="0.1"/></joint>
</robot>
"""


def _synthetic() -> str:
    mesh = _allegro()[0].parents[1] / "meshes" / "link_1.0.STL"
    return SYNTHETIC.replace("MESH", str(mesh))


def test_the_text_is_mirrored_element_by_element() -> None:
    robot = ET.fromstring(mirror_urdf(_synthetic()))
    joints = {j.get("name"): j for j in robot.findall("joint")}

    def attr(element: ET.Element | None, path: str, name: str) -> str | None:
        assert element is not None
        found = element.find(path)
        assert found is not None, path
        return found.get(name)

    assert attr(joints["no_axis"], "axis", "xyz") == "-1 0 0"  # URDF's default axis, -S a
    assert attr(joints["no_axis"], "origin", "xyz") == "0.02 -0.03 0.04"
    assert attr(joints["no_axis"], "origin", "rpy") == "-0.5 -0.4 -0.3"
    assert attr(joints["slide"], "axis", "xyz") == "0.6 -0.8 0"  # prismatic: S a
    assert attr(joints["spin"], "axis", "xyz") == "-0.48 0.6 -0.64"  # revolute: -S a
    assert attr(joints["spin"], "origin", "xyz") is None  # an absent attribute stays absent
    assert attr(joints["follow"], "mimic", "multiplier") == "-0.5"
    assert attr(joints["follow"], "origin", "rpy") == "0 0 0"  # no "-0"
    base = robot.find("link[@name='base']")
    assert attr(base, "visual/geometry/mesh", "scale") == "0.5 -2 1.5"
    assert attr(base, "collision/geometry/mesh", "scale") == "1 -1 1"
    assert attr(base, "collision/origin", "rpy") == "0.1 0.2 0.3"
    inertia = robot.find("link[@name='base']/inertial/inertia")
    assert inertia is not None
    assert [inertia.get(k) for k in ("ixy", "ixz", "iyz")] == ["-1e-5", "-2e-5", "-3e-5"]
    assert "a comment that must survive" in mirror_urdf(_synthetic())


@pytest.mark.parametrize("name", ["sdh8", "sdh", "human_right"])
def test_mirroring_twice_gives_the_original_text(name: str) -> None:
    """Every number is negated as text (no rounding), so twice is the identity (these files
    write every joint axis; a missing axis or mesh scale comes back explicit)."""
    text = _hand(name)[0]
    twice = mirror_urdf(mirror_urdf(text))
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    robot = ET.tostring(ET.fromstring(text, parser=parser), encoding="unicode")  # no prologue
    assert ET.canonicalize(twice, with_comments=True) == ET.canonicalize(robot, with_comments=True)


def test_bad_text_is_refused() -> None:
    with pytest.raises(DescriptorError, match="not valid XML"):
        mirror_urdf("<robot")
    with pytest.raises(DescriptorError, match="not <robot>"):
        mirror_urdf("<sdf/>")
    with pytest.raises(DescriptorError, match=r"joint 'j' <origin xyz>: 'y' is not a number"):
        mirror_urdf(
            '<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="fixed">'
            '<parent link="a"/><child link="b"/><origin xyz="0 y 0"/></joint></robot>'
        )
    with pytest.raises(DescriptorError, match="3 numbers"):
        mirror_urdf(
            '<robot name="r"><link name="a"><visual><geometry><mesh filename="m.stl" '
            'scale="1 1"/></geometry></visual></link></robot>'
        )


# ---- Pinocchio: kinematics, inertias, geometry ---------------------------------------------


@pytest.mark.parametrize("name", [*HANDS, "synthetic"])
def test_every_frame_is_the_reflection_of_the_original(name: str) -> None:
    text = _synthetic() if name == "synthetic" else _hand(name)[0]
    model = pin.buildModelFromXML(text)
    mirrored = pin.buildModelFromXML(mirror_urdf(text))
    assert list(mirrored.names) == list(model.names)
    np.testing.assert_array_equal(mirrored.lowerPositionLimit, model.lowerPositionLimit)
    np.testing.assert_array_equal(mirrored.upperPositionLimit, model.upperPositionLimit)
    for q in _configurations(model):
        a, b = _frames(model, q), _frames(mirrored, q)
        assert a.keys() == b.keys()
        for frame, placement in a.items():
            _assert_mirrored(placement, b[frame], TOL, f"{name}: frame {frame!r}")


@pytest.mark.parametrize("name", [*HANDS, "synthetic"])
def test_the_mirror_of_the_mirror_is_the_original(name: str) -> None:
    text = _synthetic() if name == "synthetic" else _hand(name)[0]
    model = pin.buildModelFromXML(text)
    twice = pin.buildModelFromXML(mirror_urdf(mirror_urdf(text)))
    for q in _configurations(model, seed=11):
        a, b = _frames(model, q), _frames(twice, q)
        for frame, placement in a.items():
            assert np.max(np.abs(b[frame] - placement)) <= TOL, f"{name}: frame {frame!r}"


@pytest.mark.parametrize("name", [*HANDS, "synthetic"])
def test_inertias_are_reflected(name: str) -> None:
    text = _synthetic() if name == "synthetic" else _hand(name)[0]
    model = pin.buildModelFromXML(text)
    mirrored = pin.buildModelFromXML(mirror_urdf(text))
    for i, (a, b) in enumerate(zip(model.inertias, mirrored.inertias)):
        what = f"{name}: body of joint {model.names[i]!r}"
        assert b.mass == pytest.approx(a.mass, abs=1e-15), what
        np.testing.assert_allclose(b.lever, S @ a.lever, atol=TOL, err_msg=what)
        np.testing.assert_allclose(b.inertia, S @ a.inertia @ S, atol=1e-15, err_msg=what)


def _geometry(text: str, dirs: tuple[Path, ...], kind: pin.GeometryType, q: np.ndarray) -> tuple:
    model = pin.buildModelFromXML(text)
    geometry = pin.buildGeomFromUrdfString(model, text, kind, package_dirs=[str(d) for d in dirs])
    data, geometry_data = model.createData(), pin.GeometryData(geometry)
    pin.updateGeometryPlacements(model, data, geometry, geometry_data, q)
    return geometry, geometry_data


@pytest.mark.parametrize("kind", [pin.GeometryType.COLLISION, pin.GeometryType.VISUAL])
@pytest.mark.parametrize("name", [*HANDS, "synthetic"])
def test_pinocchio_geometry_is_reflected(name: str, kind: pin.GeometryType) -> None:
    """coal loads a mesh with a negative scale: its vertices (scaled at load time) placed in the
    root link are the reflections of the original's, one by one; primitives keep their shape and
    sit at S T S."""
    text, dirs = (_synthetic(), ()) if name == "synthetic" else _hand(name)
    q = _configurations(pin.buildModelFromXML(text), seed=5)[-1]
    geometry, placements = _geometry(text, dirs, kind, q)
    mirrored, mirrored_placements = _geometry(mirror_urdf(text), dirs, kind, q)
    objects, mirrored_objects = geometry.geometryObjects, mirrored.geometryObjects
    assert [o.name for o in mirrored_objects] == [o.name for o in objects]
    meshes = 0
    for k, (a, b) in enumerate(zip(objects, mirrored_objects)):
        what = f"{name}: {a.name}"
        oMa, oMb = placements.oMg[k].homogeneous, mirrored_placements.oMg[k].homogeneous
        _assert_mirrored(oMa, oMb, TOL, what)
        assert type(b.geometry) is type(a.geometry), what
        if a.meshPath and Path(a.meshPath).suffix:
            meshes += 1
            np.testing.assert_array_equal(b.meshScale, a.meshScale * FLIP, err_msg=what)
            va = np.array(a.geometry.vertices())
            vb = np.array(b.geometry.vertices())
            world_a = va @ oMa[:3, :3].T + oMa[:3, 3]
            world_b = vb @ oMb[:3, :3].T + oMb[:3, 3]
            np.testing.assert_allclose(world_b, world_a * FLIP, atol=TOL, err_msg=what)
        else:
            for field in ("halfSide", "radius", "halfLength"):
                if hasattr(a.geometry, field):
                    np.testing.assert_array_equal(
                        getattr(b.geometry, field), getattr(a.geometry, field), err_msg=what
                    )
    if name == "synthetic" or (name == "allegro_right" and kind == pin.GeometryType.VISUAL):
        assert meshes > 0  # the negative scale was exercised (the Allegro collides with boxes)


@pytest.mark.parametrize("name", ["allegro_right", "synthetic"])
def test_the_viewer_draws_the_reflected_mesh(name: str) -> None:
    """scene.py puts the mesh scale into the part's transform (placement @ diag(scale)), which
    meshcat sends as one matrix; with the mirrored scale that matrix, applied to the file's
    vertices, lands every vertex on the reflection of the original's (det < 0: three.js flips
    the triangle winding of a mirroring transform when it renders)."""
    text, dirs = (_synthetic(), ()) if name == "synthetic" else _hand(name)
    q = _configurations(pin.buildModelFromXML(text), seed=5)[-1]
    kind = pin.GeometryType.VISUAL
    geometry, placements = _geometry(text, dirs, kind, q)
    mirrored, mirrored_placements = _geometry(mirror_urdf(text), dirs, kind, q)
    cache: dict[Path, object] = {}
    drawn = 0
    for k, (a, b) in enumerate(zip(geometry.geometryObjects, mirrored.geometryObjects)):
        converted_a, converted_b = meshcat_geometry(a, cache), meshcat_geometry(b, cache)
        if converted_a is None or converted_b is None or not Path(a.meshPath).suffix:
            continue
        drawn += 1
        shown_a = placements.oMg[k].homogeneous @ converted_a[1]
        shown_b = mirrored_placements.oMg[k].homogeneous @ converted_b[1]
        np.testing.assert_allclose(shown_b, np.diag([*FLIP, 1.0]) @ shown_a, atol=TOL)
        assert np.linalg.det(shown_b[:3, :3]) == pytest.approx(-np.linalg.det(shown_a[:3, :3]))
    assert drawn > 0


# ---- MuJoCo ---------------------------------------------------------------------------------


def _meshes_as_collisions(text: str) -> str:
    """The URDF with every link's collision geometry replaced by copies of its visuals (the
    Allegro collides with boxes and spheres; this makes MuJoCo compile its meshes)."""
    robot = ET.fromstring(text)
    for link in robot.findall("link"):
        for collision in link.findall("collision"):
            link.remove(collision)
        for visual in link.findall("visual"):
            collision = copy.deepcopy(visual)
            collision.tag = "collision"
            for material in collision.findall("material"):
                collision.remove(material)
            link.append(collision)
    return ET.tostring(robot, encoding="unicode")


def _geom_points(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> np.ndarray:
    """Points [m, world] that fix a geom's shape and place: mesh vertices, box corners, the
    ends of a cylinder's or capsule's axis, a sphere's centre."""
    R, p = data.geom_xmat[g].reshape(3, 3), data.geom_xpos[g]
    kind, size = int(model.geom_type[g]), model.geom_size[g]
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = int(model.geom_dataid[g])
        start, count = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
        local = np.asarray(model.mesh_vert[start : start + count], dtype=float)
    elif kind == mujoco.mjtGeom.mjGEOM_BOX:
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        local = signs * size
    elif kind in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
        local = np.array([[0.0, 0.0, -size[1]], [0.0, 0.0, size[1]]])
    else:
        local = np.zeros((1, 3))
    return local @ R.T + p


def _compiled(text: str, dirs: tuple[Path, ...]) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(mujoco_xml(text, dirs))


@pytest.mark.parametrize("name", [*HANDS, "allegro_meshes", "synthetic"])
def test_mujoco_compiles_the_mirror_and_it_is_the_reflection(name: str) -> None:
    dirs: tuple[Path, ...]
    if name == "synthetic":
        text, dirs = _synthetic(), ()
    elif name == "allegro_meshes":
        text, dirs = _hand("allegro_right")
        text = _meshes_as_collisions(text)
    else:
        text, dirs = _hand(name)
    model = _compiled(text, dirs)
    mirrored = _compiled(mirror_urdf(text), dirs)
    assert (mirrored.nbody, mirrored.njnt, mirrored.ngeom, mirrored.nmesh) == (
        model.nbody,
        model.njnt,
        model.ngeom,
        model.nmesh,
    )
    if name in ("allegro_meshes", "synthetic"):
        assert model.nmesh > 0
        assert all(np.all(mirrored.mesh_scale[k] * FLIP > 0) for k in range(mirrored.nmesh))
    rng = np.random.default_rng(13)
    data, mirrored_data = mujoco.MjData(model), mujoco.MjData(mirrored)
    for _ in range(3):
        low, high = model.jnt_range[:, 0], model.jnt_range[:, 1]
        qpos = rng.uniform(low, high)  # every joint of these hands is a limited 1-dof joint
        data.qpos[:], mirrored_data.qpos[:] = qpos, qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_kinematics(mirrored, mirrored_data)
        for body in range(1, model.nbody):
            what = f"{name}: body {model.body(body).name!r}"
            assert mirrored.body(body).name == model.body(body).name
            T_a, T_b = np.eye(4), np.eye(4)
            T_a[:3, :3], T_a[:3, 3] = data.xmat[body].reshape(3, 3), data.xpos[body]
            T_b[:3, :3], T_b[:3, 3] = (
                mirrored_data.xmat[body].reshape(3, 3),
                mirrored_data.xpos[body],
            )
            _assert_mirrored(T_a, T_b, TOL, what)
        for g in range(model.ngeom):
            what = f"{name}: geom {g} of body {model.body(model.geom_bodyid[g]).name!r}"
            assert mirrored.geom_type[g] == model.geom_type[g], what
            np.testing.assert_allclose(mirrored.geom_size[g], model.geom_size[g], atol=1e-12)
            points_a = _geom_points(model, data, g)
            points_b = _geom_points(mirrored, mirrored_data, g)
            assert _hausdorff(points_b, points_a * FLIP) <= MUJOCO_TOL, what


# ---- the shipped left human hand ------------------------------------------------------------


def test_the_mirrored_right_human_hand_is_the_shipped_left_one() -> None:
    """urdf/human_left.urdf is generated as the mirror image of human_right.urdf
    (scripts/make_urdfs.py): mirror_urdf reproduces it number for number, the robot's name
    aside, and the same q gives the same frames (max difference 0 m with Pinocchio)."""
    mirrored = ET.fromstring(mirror_urdf((urdf_dir() / "human_right.urdf").read_text()))
    left = ET.fromstring((urdf_dir() / "human_left.urdf").read_text())
    elements, left_elements = list(mirrored.iter()), list(left.iter())
    assert [e.tag for e in elements] == [e.tag for e in left_elements]
    differences = []
    for a, b in zip(elements, left_elements):
        for key in sorted(set(a.attrib) | set(b.attrib)):
            va, vb = a.get(key, ""), b.get(key, "")
            try:
                same = [float(t) for t in va.split()] == [float(t) for t in vb.split()]
            except ValueError:
                same = va == vb
            if not same:
                differences.append((a.tag, key, va, vb))
    assert differences == [("robot", "name", "human_right", "human_left")]
    model = pin.buildModelFromXML(ET.tostring(mirrored, encoding="unicode"))
    left_model = pin.buildModelFromXML((urdf_dir() / "human_left.urdf").read_text())
    worst = 0.0
    for q in _configurations(model, seed=17):
        ours, theirs = _frames(model, q), _frames(left_model, q)
        worst = max(worst, max(float(np.max(np.abs(ours[f] - theirs[f]))) for f in ours))
    assert worst <= TOL


def test_the_mirrored_right_allegro_differs_from_the_shipped_left_in_three_abductions() -> None:
    """example-robot-data's left Allegro is the mirror of the right one at q = 0 and for 13 of
    its 16 joints at any q; its finger abductions (joint_0.0, joint_4.0, joint_8.0) keep the
    right hand's axis, so +q there turns the other way than the mirror's +q."""
    share = example_robot_data_dir() / "robots/allegro_hand_description/urdf"
    mirrored = pin.buildModelFromXML(mirror_urdf((share / "allegro_right_hand.urdf").read_text()))
    left = pin.buildModelFromXML((share / "allegro_left_hand.urdf").read_text())
    assert list(left.names) == list(mirrored.names)
    opposite = []
    for j in range(mirrored.nq):
        q = np.zeros(mirrored.nq)
        q[j] = 0.3
        a = _frames(mirrored, q)
        if max(float(np.max(np.abs(a[f] - p))) for f, p in _frames(left, q).items()) <= TOL:
            continue
        b = _frames(left, -q)
        assert max(float(np.max(np.abs(a[f] - p))) for f, p in b.items()) <= TOL
        opposite.append(mirrored.names[j + 1])
    assert opposite == ["joint_0.0", "joint_4.0", "joint_8.0"]
