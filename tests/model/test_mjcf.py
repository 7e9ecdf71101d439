"""MJCF models become the URDF text the pipeline loads (``retarget.model.mjcf``).

Three families of checks:

* MJCF that MuJoCo itself writes (``mj_saveLastXML``) from the shipped URDFs and the Allegro
  converts back to the same joints, limits, mimic couplings and link poses;
* a hand-written Menagerie-style hand (``tests/data/mjcf/two_finger_hand/``: default classes,
  ``childclass``, ``meshdir``, ``<include>``, a joint ``pos`` offset, ``ref``, two joints in one
  body, sites, a joint equality and a fixed-tendon equality) matches MuJoCo's own kinematics of
  the original file, and so does the generated ``urdf/sdh8.xml`` the ``sdh8.urdf`` model;
* what URDF cannot express is refused with a message naming it.

Poses are compared in metres (positions) and as rotation matrices (max entry difference).
"""

from __future__ import annotations

import math
import struct
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from retarget.errors import DescriptorError
from retarget.model.mjcf import is_mjcf, mjcf_to_urdf
from retarget.model.resources import example_robot_data_dir
from retarget.model.twin import mujoco_model, mujoco_xml

ROOT = Path(__file__).resolve().parents[2]
URDF_DIR = ROOT / "urdf"
DATA = ROOT / "tests" / "data" / "mjcf"
HAND = DATA / "two_finger_hand" / "two_finger_hand.xml"
STL = DATA / "two_finger_hand" / "meshes" / "palm_shell.stl"
DEG = math.pi / 180.0

Poses = dict[str, np.ndarray]


# ------------------------------------------------------------------------------------ helpers


def moving_joints(urdf: str) -> dict[str, ET.Element]:
    """The revolute and prismatic joints of a URDF text, by name."""
    return {
        j.get("name", ""): j
        for j in ET.fromstring(urdf).iter("joint")
        if j.get("type") in ("revolute", "prismatic", "continuous")
    }


def mimic_tags(urdf: str) -> dict[str, tuple[str, float, float]]:
    """follower -> (leader, multiplier, offset) of every ``<mimic>`` tag."""
    out = {}
    for name, joint in moving_joints(urdf).items():
        tag = joint.find("mimic")
        if tag is not None:
            out[name] = (
                tag.get("joint", ""),
                float(tag.get("multiplier", "1")),
                float(tag.get("offset", "0")),
            )
    return out


def limits(urdf: str) -> dict[str, tuple[float, float]]:
    out = {}
    for name, joint in moving_joints(urdf).items():
        limit = joint.find("limit")
        assert limit is not None, name
        out[name] = (float(limit.get("lower", "nan")), float(limit.get("upper", "nan")))
    return out


def random_values(urdf: str, rng: np.random.Generator) -> dict[str, float]:
    """Joint values (rad or m) drawn within the URDF limits; mimic joints follow their leader."""
    values = {name: float(rng.uniform(lo, hi)) for name, (lo, hi) in limits(urdf).items()}
    for follower, (leader, multiplier, offset) in mimic_tags(urdf).items():
        values[follower] = multiplier * values[leader] + offset
    return values


def pinocchio_poses(urdf: str, values: Mapping[str, float]) -> Poses:
    """4x4 pose of every URDF link in the root link's frame (Pinocchio FK; mimic joints are
    loaded as independent joints and given their leader-derived values)."""
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    q = pin.neutral(model)
    for name, value in values.items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    pin.framesForwardKinematics(model, data, q)
    return {
        frame.name: data.oMf[i].homogeneous
        for i, frame in enumerate(model.frames)
        if frame.type == pin.FrameType.BODY
    }


def compile_mjcf(path: Path) -> mujoco.MjModel:
    """MuJoCo's own compilation of an MJCF file (inertias balanced, as the converter does)."""
    spec = mujoco.MjSpec.from_file(str(path))
    spec.compiler.balanceinertia = True
    return spec.compile()


def set_qpos(model: mujoco.MjModel, data: mujoco.MjData, values: Mapping[str, float]) -> None:
    """qpos0, then the given joint values; an unnamed joint under its URDF name
    ``<body>__joint<k>``."""
    data.qpos[:] = model.qpos0
    for j in range(model.njnt):
        body = int(model.jnt_bodyid[j])
        default = f"{model.body(body).name or f'body{body}'}__joint{j - model.body_jntadr[body]}"
        name = model.joint(j).name or default
        if name in values:
            data.qpos[model.jnt_qposadr[j]] = values[name]


def mujoco_poses(
    model: mujoco.MjModel, values: Mapping[str, float], reference: str | None
) -> Poses:
    """4x4 pose of every body and site (mj_kinematics) relative to body ``reference`` (None:
    the world frame)."""
    data = mujoco.MjData(model)
    set_qpos(model, data, values)
    mujoco.mj_kinematics(model, data)

    def pose(pos: np.ndarray, mat: np.ndarray) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = mat.reshape(3, 3)
        T[:3, 3] = pos
        return T

    # unnamed bodies and sites under the names the URDF gives them (body<id>, <body>__site<k>)
    bodies = [model.body(b).name or f"body{b}" for b in range(model.nbody)]
    poses = {bodies[b]: pose(data.xpos[b], data.xmat[b]) for b in range(model.nbody)}
    count: dict[int, int] = {}
    for s in range(model.nsite):
        body = int(model.site_bodyid[s])
        count[body] = count.get(body, -1) + 1
        name = model.site(s).name or f"{bodies[body]}__site{count[body]}"
        poses[name] = pose(data.site_xpos[s], data.site_xmat[s])
    if reference is not None:
        base = np.linalg.inv(poses[reference])
        poses = {name: base @ T for name, T in poses.items()}
    return poses


def assert_same_poses(
    expected: Poses, actual: Poses, names: Sequence[str], position: float, rotation: float
) -> None:
    for name in names:
        A, B = expected[name], actual[name]
        dp = float(np.abs(A[:3, 3] - B[:3, 3]).max())
        dr = float(np.abs(A[:3, :3] - B[:3, :3]).max())
        assert dp <= position, f"{name}: positions differ by {dp:.3g} m"
        assert dr <= rotation, f"{name}: rotations differ by {dr:.3g}"


def equality_residuals(model: mujoco.MjModel, values: Mapping[str, float]) -> np.ndarray:
    """MuJoCo's violation of every equality constraint (efc_pos of its rows) at ``values``."""
    data = mujoco.MjData(model)
    set_qpos(model, data, values)
    mujoco.mj_forward(model, data)
    rows = data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    return np.array(data.efc_pos[rows])


def stl_vertices(path: Path) -> np.ndarray:
    """The vertices (m) of a binary STL file, one row per triangle corner."""
    raw = path.read_bytes()
    (count,) = struct.unpack_from("<I", raw, 80)
    corners = [struct.unpack_from("<12fH", raw, 84 + 50 * i)[3:12] for i in range(count)]
    return np.array(corners, dtype=float).reshape(-1, 3)


# ----------------------------------------------- (a) MJCF written by MuJoCo from shipped URDFs


def shipped(name: str) -> tuple[Path, list[Path]]:
    if name == "allegro":
        share = example_robot_data_dir()
        path = share / "robots/allegro_hand_description/urdf/allegro_right_hand.urdf"
        return path, [share.parent, share]
    return URDF_DIR / f"{name}.urdf", [URDF_DIR]


@pytest.mark.parametrize("name", ["sdh8", "sdh", "human_right", "allegro"])
def test_mjcf_saved_by_mujoco_from_a_shipped_urdf_converts_back(name: str, tmp_path: Path) -> None:
    path, packages = shipped(name)
    original = path.read_text()
    saved = tmp_path / f"{name}.xml"
    mujoco.mj_saveLastXML(
        str(saved), mujoco.MjModel.from_xml_string(mujoco_xml(original, packages))
    )
    converted = mjcf_to_urdf(saved, f"hand {name!r}")

    # the same moving joints and types; limits as MuJoCo writes them (6 significant digits)
    old, new = moving_joints(original), moving_joints(converted)
    assert sorted(new) == sorted(old)
    for joint, element in old.items():
        kind = "revolute" if element.get("type") == "continuous" else element.get("type")
        assert new[joint].get("type") == kind, joint
    for joint, (lo, hi) in limits(original).items():
        assert limits(converted)[joint] == pytest.approx((lo, hi), rel=1e-5, abs=1e-6), joint
    # mimic joints became MuJoCo equalities in the saved MJCF and come back as mimic tags
    old_mimic, new_mimic = mimic_tags(original), mimic_tags(converted)
    assert sorted(new_mimic) == sorted(old_mimic)
    for follower, (leader, multiplier, offset) in old_mimic.items():
        assert new_mimic[follower][0] == leader
        assert new_mimic[follower][1:] == pytest.approx((multiplier, offset), abs=1e-12)

    rng = np.random.default_rng(20180521)
    back = compile_mjcf(saved)
    root = back.body(1).name
    for _ in range(25):
        values = random_values(original, rng)
        expected = pinocchio_poses(original, values)
        actual = pinocchio_poses(converted, values)
        assert sorted(actual) == sorted(expected)  # every link, and nothing else
        # The saved MJCF holds MuJoCo's 6-significant-digit quaternions (0.999048 -0.0436194
        # for the Allegro's finger bases): that rounding, compounded along a finger, moves
        # frames by up to ~1.3e-6 in rotation and ~2e-7 m against the original URDF...
        assert_same_poses(expected, actual, list(expected), position=1e-6, rotation=3e-6)
        # ... and the conversion adds nothing to it: MuJoCo's own kinematics of the saved file
        assert_same_poses(
            mujoco_poses(back, values, root), actual, list(expected), position=1e-9, rotation=1e-9
        )


# ------------------------------------------------------ (b) a hand-written Menagerie-style hand


@pytest.fixture(scope="module")
def hand_urdf() -> str:
    return mjcf_to_urdf(HAND, "hand 'two_finger_hand'")


def test_hand_joints_axes_limits_and_types(hand_urdf: str) -> None:
    joints = moving_joints(hand_urdf)
    model = pin.buildModelFromXML(hand_urdf)
    assert sorted(model.names[1:]) == sorted(joints)
    expected = {
        # name: (type, axis in the joint frame, lower, upper)  [rad or m]
        "a_abduction": ("revolute", (1, 0, 0), -20 * DEG, 20 * DEG),  # class "abduction"
        "a_flexion": ("revolute", (0, 1, 0), -10 * DEG, 90 * DEG),  # class "hand"
        "a_pip": ("revolute", (0, 1, 0), 0.0, 100 * DEG),  # its own range
        "b_flexion": ("revolute", (0, 1, 0), -10 * DEG, 90 * DEG),  # from the <include>
        "b_pip": ("revolute", (0, 1, 0), -10 * DEG, 90 * DEG),
        "slide": ("prismatic", (0, 0, 1), 0.0, 0.02),
    }
    assert sorted(joints) == sorted(expected)
    for name, (kind, axis, lower, upper) in expected.items():
        joint = joints[name]
        assert joint.get("type") == kind, name
        axis_tag = joint.find("axis")
        assert axis_tag is not None
        assert [float(v) for v in axis_tag.get("xyz", "").split()] == pytest.approx(axis)
        assert limits(hand_urdf)[name] == pytest.approx((lower, upper), abs=1e-15)
        limit_tag = joint.find("limit")
        assert limit_tag is not None
        assert float(limit_tag.get("effort", "nan")) == 2.0  # actuatorfrcrange="-2 2"
        assert float(limit_tag.get("velocity", "nan")) == 0.0  # MJCF has no velocity limit


def test_hand_couplings_become_mimic_tags_that_satisfy_mujocos_equalities(hand_urdf: str) -> None:
    tags = mimic_tags(hand_urdf)
    assert sorted(tags) == ["a_pip", "b_pip"]
    # joint equality: b_pip = 0.05 + 0.8 b_flexion
    assert tags["b_pip"] == ("b_flexion", pytest.approx(0.8), pytest.approx(0.05))
    # fixed tendon a_flexion - a_pip held at its reference length -10 deg (a_pip ref="10")
    assert tags["a_pip"] == ("a_flexion", pytest.approx(1.0), pytest.approx(10 * DEG))
    model = compile_mjcf(HAND)
    rng = np.random.default_rng(3)
    for _ in range(5):
        values = random_values(hand_urdf, rng)
        assert np.abs(equality_residuals(model, values)).max() < 1e-12
        values["b_pip"] += 0.1  # off the coupling: MuJoCo sees the violation
        assert np.abs(equality_residuals(model, values)).max() == pytest.approx(0.1)


def test_hand_poses_match_mujocos_kinematics_of_the_mjcf(hand_urdf: str) -> None:
    model = compile_mjcf(HAND)
    sites = ["palm_centre", "a_tip", "b_tip", "slider_tip"]
    bodies = ["palm", "finger_a", "a_distal", "finger_b", "b_distal", "slider"]
    rng = np.random.default_rng(11)
    for _ in range(25):
        values = random_values(hand_urdf, rng)
        actual = pinocchio_poses(hand_urdf, values)
        # the root's pose in the world and its free joint are dropped: compare in its frame
        expected = mujoco_poses(model, values, "palm")
        assert_same_poses(expected, actual, sites + bodies, position=1e-9, rotation=1e-9)


def test_hand_links_for_two_joints_in_one_body_and_joint_anchors(hand_urdf: str) -> None:
    robot = ET.fromstring(hand_urdf)
    joints = {j.get("name"): j for j in robot.iter("joint")}

    def chain(name: str) -> tuple[str | None, str | None]:
        parent, child = joints[name].find("parent"), joints[name].find("child")
        assert parent is not None and child is not None
        return parent.get("link"), child.get("link")

    # finger_a has two joints: a chain palm -> a_abduction -> a_flexion (anchor 4 mm up)
    assert chain("a_abduction") == ("palm", "finger_a__a_abduction")
    assert chain("a_flexion") == ("finger_a__a_abduction", "finger_a__a_flexion")
    assert chain("finger_a__fixed") == ("finger_a__a_flexion", "finger_a")
    assert chain("b_flexion") == ("palm", "finger_b__b_flexion")  # pos="0 0 -0.003"
    assert chain("b_pip") == ("finger_b", "b_distal")  # anchor at the body origin: no extra link
    assert chain("a_tip__fixed") == ("a_distal", "a_tip")  # a site is a fixed child link
    # the joint frame sits at the anchor, the fixed joint moves back to the body origin
    b_origin = joints["b_flexion"].find("origin")
    back = joints["finger_b__fixed"].find("origin")
    assert b_origin is not None and back is not None
    assert [float(v) for v in b_origin.get("xyz", "").split()] == pytest.approx([-0.02, 0.0, 0.077])
    assert [float(v) for v in back.get("xyz", "").split()] == pytest.approx([0.0, 0.0, 0.003])


def test_hand_geoms_become_visuals_and_collisions(hand_urdf: str) -> None:
    links = {link.get("name"): link for link in ET.fromstring(hand_urdf).iter("link")}

    def shapes(link: str, tag: str) -> list[tuple[str, dict[str, str]]]:
        return [
            (shape.tag, dict(shape.attrib))
            for element in links[link].findall(tag)
            for shape in element.find("geometry") or []
        ]

    # the palm: a visual-only mesh (contype = conaffinity = 0) and a colliding box
    assert shapes("palm", "visual") == [
        ("mesh", {"filename": str(STL.resolve()), "scale": "1.0 1.5 1.0"})
    ]
    assert shapes("palm", "collision") == [("box", {"size": "0.06 0.024 0.08"})]
    # a capsule: a cylinder of its straight part and a sphere at each end, shown and colliding
    capsule = [
        ("cylinder", {"radius": "0.008", "length": "0.045"}),
        ("sphere", {"radius": "0.008"}),
        ("sphere", {"radius": "0.008"}),
    ]
    assert shapes("finger_a", "visual") == capsule
    assert shapes("finger_a", "collision") == capsule
    # a cylinder (full length) and an ellipsoid's bounding box
    assert shapes("slider", "collision") == [
        ("cylinder", {"radius": "0.006", "length": "0.02"}),
        ("box", {"size": "0.01 0.012 0.014"}),
    ]
    # the world's floor plane and the scene's light are not part of the hand
    assert "world" not in links and "floor" not in hand_urdf


def test_hand_mesh_vertices_land_where_mujoco_puts_them(hand_urdf: str) -> None:
    """MuJoCo re-centres the mesh at its inertial frame; the URDF names the file itself: the
    file's vertices, placed by the viewer's loader (Pinocchio's URDF geometry), must lie where
    MuJoCo's compiled vertices are."""
    model = compile_mjcf(HAND)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    geom = next(g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH)
    mesh = int(model.geom_dataid[geom])
    assert np.abs(model.mesh_pos[mesh]).max() > 0.01  # the fixture really is re-centred
    assert abs(model.mesh_quat[mesh][0]) < 0.99  # ... and re-oriented
    local = model.mesh_vert[
        model.mesh_vertadr[mesh] : model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]
    ].astype(float)
    palm = np.eye(4)
    palm[:3, :3], palm[:3, 3] = data.xmat[1].reshape(3, 3), data.xpos[1]
    in_palm = (
        local @ data.geom_xmat[geom].reshape(3, 3).T + data.geom_xpos[geom] - palm[:3, 3]
    ) @ palm[:3, :3]

    pin_model = pin.buildModelFromXML(hand_urdf)
    geometry = pin.buildGeomFromUrdfString(pin_model, hand_urdf, pin.GeometryType.VISUAL)
    (shell,) = [o for o in geometry.geometryObjects if o.meshPath.endswith("palm_shell.stl")]
    assert pin_model.frames[shell.parentFrame].name == "palm"
    scale = np.array([1.0, 1.5, 1.0])
    placed = (stl_vertices(STL) * scale) @ shell.placement.rotation.T + shell.placement.translation
    # every MuJoCo vertex is a placed file vertex and back (MuJoCo stores float32 vertices)
    distance = np.linalg.norm(in_palm[:, None, :] - placed[None, :, :], axis=2)
    assert distance.min(axis=1).max() < 1e-7
    assert distance.min(axis=0).max() < 1e-7


def test_the_twin_compiles_the_converted_hand_with_the_same_frames(hand_urdf: str) -> None:
    twin = mujoco_model(hand_urdf, [], "hand 'two_finger_hand'")
    rng = np.random.default_rng(5)
    values = random_values(hand_urdf, rng)
    names = ["a_tip", "b_tip", "slider_tip", "finger_a", "b_distal"]
    assert_same_poses(
        mujoco_poses(twin, values, "palm"),
        pinocchio_poses(hand_urdf, values),
        names,
        position=1e-9,
        rotation=1e-9,
    )


def test_a_moving_root_hangs_from_a_world_link() -> None:
    path = DATA / "moving_root.xml"
    urdf = mjcf_to_urdf(path, "hand 'moving_root'")
    links = {link.get("name") for link in ET.fromstring(urdf).iter("link")}
    assert links == {
        "world",
        "wrist__rail",
        "wrist__spin",
        "wrist",
        "body2",
        "tip",
        "body2__site0",
    }  # the scene's cube and the world's site are not part of it
    assert limits(urdf)["spin"] == (-math.pi, math.pi)  # an unlimited hinge
    assert sorted(moving_joints(urdf)) == ["body2__joint0", "rail", "spin", "tip_flex"]
    # 2 tip_flex - 2 ref = 0.01 + 3 (-0.5 spin): tip_flex = 0.105 - 0.75 spin
    assert mimic_tags(urdf) == {"tip_flex": ("spin", -0.75, pytest.approx(0.105))}
    model = compile_mjcf(path)
    rng = np.random.default_rng(9)
    for _ in range(10):
        values = random_values(urdf, rng)
        assert np.abs(equality_residuals(model, values)).max() < 1e-12
        expected = mujoco_poses(model, values, None)  # the root link is the world frame
        assert_same_poses(
            expected,
            pinocchio_poses(urdf, values),
            ["wrist", "body2", "tip", "body2__site0"],
            position=1e-9,
            rotation=1e-9,
        )


# --------------------------------------------------------------- the generated urdf/sdh8.xml


def test_sdh8_xml_is_the_sdh8_urdf_model() -> None:
    original = (URDF_DIR / "sdh8.urdf").read_text()
    converted = mjcf_to_urdf(URDF_DIR / "sdh8.xml", "hand 'sdh8'")
    # the paper's joint order survives Pinocchio's name-sorted traversal
    assert list(pin.buildModelFromXML(converted).names) == list(
        pin.buildModelFromXML(original).names
    )
    assert limits(converted) == limits(original)
    assert mimic_tags(converted) == mimic_tags(original) == {}
    rng = np.random.default_rng(8)
    for _ in range(25):
        values = random_values(original, rng)
        expected = pinocchio_poses(original, values)
        actual = pinocchio_poses(converted, values)
        assert sorted(actual) == sorted(expected)
        assert_same_poses(expected, actual, list(expected), position=1e-12, rotation=1e-12)


def test_sdh8_xml_has_the_sdh8_urdf_shapes_and_inertias() -> None:
    def content(urdf: str) -> dict[str, list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]]:
        """link -> (shape, sizes, pose, rgba) of each visual; colours named or inline."""
        robot = ET.fromstring(urdf)
        named = {m.get("name"): m.find("color") for m in robot.findall("material")}
        out = {}
        for link in robot.iter("link"):
            items = []
            for visual in link.findall("visual"):
                origin = visual.find("origin")
                shape = visual.find("geometry/*")
                material = visual.find("material")
                assert origin is not None and shape is not None and material is not None
                color = material.find("color")
                color = named[material.get("name")] if color is None else color
                assert color is not None
                sizes = [
                    float(v) for key in sorted(shape.attrib) for v in shape.attrib[key].split()
                ]
                pose = pin.SE3(
                    pin.rpy.rpyToMatrix(*[float(v) for v in origin.get("rpy", "").split()]),
                    np.array([float(v) for v in origin.get("xyz", "").split()]),
                ).homogeneous
                rgba = np.array([float(v) for v in color.get("rgba", "").split()])
                items.append((shape.tag, np.array(sizes), pose, rgba))
            out[link.get("name", "")] = items
        return out

    def inertias(urdf: str) -> dict[str, pin.Inertia]:
        model = pin.buildModelFromXML(urdf)
        return {model.names[i]: model.inertias[i] for i in range(1, model.njoints)}

    original = (URDF_DIR / "sdh8.urdf").read_text()
    converted = mjcf_to_urdf(URDF_DIR / "sdh8.xml", "hand 'sdh8'")
    old, new = content(original), content(converted)
    assert sorted(new) == sorted(old)
    for link, items in old.items():
        assert len(new[link]) == len(items), link
        for (shape, sizes, pose, rgba), (shape2, sizes2, pose2, rgba2) in zip(items, new[link]):
            assert shape2 == shape, link
            np.testing.assert_allclose(sizes2, sizes, atol=1e-12)
            np.testing.assert_allclose(pose2, pose, atol=1e-12)
            np.testing.assert_allclose(rgba2, rgba, atol=1e-6)
    for joint, inertia in inertias(original).items():
        other = inertias(converted)[joint]
        assert other.mass == pytest.approx(inertia.mass)
        np.testing.assert_allclose(other.lever, inertia.lever, atol=1e-12)
        np.testing.assert_allclose(other.inertia, inertia.inertia, rtol=1e-9, atol=1e-15)


def test_the_generators_euler_convention_is_urdf_roll_pitch_yaw() -> None:
    """sdh8.xml writes orientations as the URDF's printed rpy under eulerseq="XYZ"."""
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><compiler angle="radian" eulerseq="XYZ"/><worldbody>'
        '<body euler="0.1 -0.7 2.3"><geom size="0.01"/></body></worldbody></mujoco>'
    )
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, model.body_quat[1])
    np.testing.assert_allclose(R.reshape(3, 3), pin.rpy.rpyToMatrix(0.1, -0.7, 2.3), atol=1e-15)
    assert 'eulerseq="XYZ"' in (URDF_DIR / "sdh8.xml").read_text()


# ---------------------------------------------------------------------------------- (c) errors


def test_is_mjcf_reads_the_root_element(tmp_path: Path) -> None:
    assert is_mjcf(HAND)
    assert is_mjcf(URDF_DIR / "sdh8.xml")
    assert not is_mjcf(URDF_DIR / "sdh8.urdf")
    assert not is_mjcf(STL)  # not XML
    assert not is_mjcf(tmp_path / "missing.xml")


@pytest.mark.parametrize(
    ("file", "match"),
    [
        (
            "errors/ball_joint.xml",
            r"joint 'knuckle' of body 'finger' is a ball joint; only one-DOF",
        ),
        (
            "errors/nonlinear_coupling.xml",
            r"joint equality 'curl' has polycoef 0 0.5 0.2 0 0: only linear couplings",
        ),
        (
            "errors/unlimited_slide.xml",
            r"slide joint 'jaw_slide' has no range: a URDF prismatic joint needs limits",
        ),
        ("errors/closed_loop.xml", r"connect equality 'bar' is a constraint URDF cannot express"),
        ("errors/site_named_like_a_body.xml", r"site 'tip' would be a second URDF link"),
        ("two_finger_hand/meshes/palm_shell.stl", r"not an MJCF file \(not valid XML"),
        ("missing.xml", r"missing.xml: file not found"),
    ],
)
def test_what_urdf_cannot_express_is_refused(file: str, match: str) -> None:
    with pytest.raises(DescriptorError, match=rf"^hand 'bad': MJCF .*{match}"):
        mjcf_to_urdf(DATA / file, "hand 'bad'")


def test_a_urdf_is_not_mjcf() -> None:
    with pytest.raises(
        DescriptorError, match=r"not an MJCF file: its root element is <robot>, expected <mujoco>"
    ):
        mjcf_to_urdf(URDF_DIR / "sdh8.urdf", "hand 'sdh8'")


def test_mujocos_compiler_errors_are_reported(tmp_path: Path) -> None:
    path = tmp_path / "broken.xml"
    path.write_text(
        '<mujoco><worldbody><body><joint type="hinge" range="1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(DescriptorError, match=r"hand 'broken': MJCF .*MuJoCo cannot compile it"):
        mjcf_to_urdf(path, "hand 'broken'")
