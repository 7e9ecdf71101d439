"""Arm following: the UR5 + hand combined model and the mink ArmFollower (retarget/arm.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import retarget
from retarget.arm.follower import (
    DEFAULT_MOUNT,
    ArmFollower,
    ArmHandModel,
    FrameCalibration,
    load_frame_calibration,
)
from retarget.errors import ArmError, InputError
from retarget.model.descriptor import Mount
from retarget.model.registry import find_descriptor, hand_names
from retarget.transforms import inverse_transform, rotation_angle, rpy_matrix, transform

HANDS = [name for name in hand_names() if find_descriptor(name).kind == "hand"]


@pytest.fixture(scope="module")
def ur5() -> retarget.model.hand.Hand:
    return retarget.load_hand("ur5")


def random_arm_q(
    rng: np.random.Generator, ur5: retarget.model.hand.Hand, spread: float
) -> np.ndarray:
    """A configuration near the UR5 home pose (reachable targets away from singularities)."""
    return np.clip(ur5.origin + rng.uniform(-spread, spread, ur5.n), ur5.lower, ur5.upper)


@pytest.mark.parametrize("hand_name", HANDS)
def test_combined_model_palm_agrees_between_pinocchio_and_mujoco(
    hand_name: str, ur5: retarget.model.hand.Hand
) -> None:
    hand = retarget.load_hand(hand_name)
    model = ArmHandModel(ur5, hand)
    follower = ArmFollower(ur5, hand)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q_arm = rng.uniform(ur5.lower, ur5.upper)
        q_hand = rng.uniform(hand.lower, hand.upper)
        follower.reset(q_arm, q_hand)
        T_pin = model.palm_placement(q_arm, q_hand)
        T_mj = follower.palm_pose()
        assert np.abs(T_pin[:3, 3] - T_mj[:3, 3]).max() < 1e-6
        assert rotation_angle(T_pin[:3, :3].T @ T_mj[:3, :3]) < 1e-6


@pytest.mark.parametrize("hand_name", HANDS)
def test_mount_puts_the_palm_on_the_flange_axis(
    hand_name: str, ur5: retarget.model.hand.Hand
) -> None:
    """With every shipped (or default) mount the palm frame's axes are the flange's and the
    palm base sits just outside the flange: the hand frame convention holds on the arm."""
    hand = retarget.load_hand(hand_name)
    model = ArmHandModel(ur5, hand)
    expected = hand.descriptor.mount if hand.descriptor.mount != Mount() else DEFAULT_MOUNT
    assert model.mount == expected
    import pinocchio as pin

    data = model.model.createData()
    pin.framesForwardKinematics(model.model, data, model.configuration(ur5.origin, hand.origin))
    T_base_flange = np.array(data.oMf[model.model.getFrameId("tool0")].homogeneous)
    T_flange_palm = inverse_transform(T_base_flange) @ model.palm_placement(ur5.origin, hand.origin)
    assert rotation_angle(T_flange_palm[:3, :3]) < 1e-8
    assert 0.0 <= T_flange_palm[2, 3] <= 0.2
    assert np.abs(T_flange_palm[:2, 3]).max() < 1e-9


def test_clashing_hand_names_get_the_hand_prefix(ur5: retarget.model.hand.Hand) -> None:
    model = ArmHandModel(ur5, retarget.load_hand("sdh8"))
    assert model.names["base_link"] == "sdh8_base_link"
    assert model.names["palm"] == "palm"
    assert model.palm_frame == "palm"
    assert model.model.existFrame("sdh8_base_link") and model.model.existFrame("base_link")
    assert model.model.nq == ur5.n + 8


def test_bare_arm_follows_with_tool0_as_palm(ur5: retarget.model.hand.Hand) -> None:
    follower = ArmFollower("ur5", None, dt=0.01)
    assert follower.model.palm_frame == "tool0"
    assert follower.q_hand.size == 0


@pytest.mark.parametrize("hand_name", HANDS)
def test_follower_converges_to_reachable_poses(
    hand_name: str, ur5: retarget.model.hand.Hand
) -> None:
    """Targets = FK of seeded configurations near home; 400 steps of 10 ms reach each within
    1 mm and 1 degree, and the arm stays within its limits."""
    follower = ArmFollower("ur5", hand_name, dt=0.01, calibration=FrameCalibration.identity())
    rng = np.random.default_rng(11)
    for _ in range(2):
        follower.reset()
        goal = follower.model.palm_placement(random_arm_q(rng, ur5, 0.5))
        for _ in range(400):
            result = follower.step(goal)
        assert result.solved
        assert result.position_error_m < 1e-3
        assert math.degrees(result.angle_error_rad) < 1.0
        assert np.all(result.q_arm >= ur5.lower) and np.all(result.q_arm <= ur5.upper)


def test_unreachable_target_gives_closest_pose_within_limits(ur5: retarget.model.hand.Hand) -> None:
    follower = ArmFollower("ur5", "sdh8", dt=0.01, calibration=FrameCalibration.identity())
    goal = follower.palm_pose()
    goal[:3, 3] += np.array([3.0, 0.0, 0.0])
    hits = 0
    previous = follower.q_arm
    for _ in range(300):
        result = follower.step(goal)
        hits += result.limit_hits
        # the velocity limit holds in every step
        assert np.all(np.abs(result.q_arm - previous) <= follower.velocity_limits * 0.01 + 1e-9)
        previous = result.q_arm
        assert np.all(np.isfinite(result.q_arm))
        assert np.all(result.q_arm >= ur5.lower) and np.all(result.q_arm <= ur5.upper)
    assert result.position_error_m > 2.0
    assert np.isfinite(result.position_error_m) and np.isfinite(result.angle_error_rad)
    assert hits > 0 and follower.limit_hit_counts.sum() == hits


def test_offset_calibration_moves_the_palm_as_the_tracker_moved() -> None:
    follower = ArmFollower("ur5", "sdh8", dt=0.01, scale=2.0)
    T0 = transform((0.3, -0.2, 1.1), rpy_matrix((0.4, -0.3, 1.2)))
    palm0 = follower.palm_pose()
    first = follower.step(T0)
    assert first.position_error_m < 1e-9 and first.angle_error_rad < 1e-9
    motion = transform((0.04, -0.02, 0.03), rpy_matrix((0.0, 0.2, -0.1)))
    for _ in range(300):
        result = follower.step(T0 @ motion)
    expected = palm0 @ transform(2.0 * motion[:3, 3], motion[:3, :3])
    reached = follower.palm_pose()
    assert np.linalg.norm(reached[:3, 3] - expected[:3, 3]) < 1e-3
    assert rotation_angle(expected[:3, :3].T @ reached[:3, :3]) < math.radians(1.0)
    assert result.position_error_m < 1e-3
    follower.reset()
    assert follower.T_base_palm0 is None


def test_fixed_calibration_maps_tracker_frame_to_base(tmp_path: Path) -> None:
    path = tmp_path / "cal.json"
    path.write_text(
        json.dumps(
            {
                "T_base_tracker": {"xyz": [0.1, 0.2, -0.5], "quat_xyzw": [0.0, 0.0, 0.0, 1.0]},
                "T_wrist_palm": {"xyz": [0.0, 0.0, 0.02]},
            }
        )
    )
    calibration = load_frame_calibration(path)
    follower = ArmFollower("ur5", "sdh8", calibration=calibration, scale=1.0)
    T = transform((0.3, 0.0, 0.9))
    target = follower.target(T)
    np.testing.assert_allclose(target[:3, 3], [0.4, 0.2, 0.42])


def test_frame_calibration_must_be_rigid() -> None:
    with pytest.raises(ArmError, match="T_base_tracker must be a finite rigid 4x4 transform"):
        FrameCalibration(2.0 * np.eye(4), np.eye(4))
    with pytest.raises(ArmError, match="T_wrist_palm must be a finite rigid 4x4"):
        FrameCalibration(np.eye(4), np.eye(3))
    calibration = FrameCalibration.identity()
    assert not calibration.T_base_tracker.flags.writeable


@pytest.mark.parametrize("hand_name", HANDS)
def test_hand_joints_are_held_fixed_by_the_arm_ik(hand_name: str) -> None:
    follower = ArmFollower("ur5", hand_name, dt=0.01, calibration=FrameCalibration.identity())
    hand = follower.hand
    assert hand is not None
    q_hand = np.clip(hand.origin + 0.3, hand.lower, hand.upper)
    goal = follower.palm_pose()
    goal[:3, 3] += [0.05, 0.05, -0.05]
    for _ in range(50):
        follower.step(goal, q_hand)
    np.testing.assert_allclose(follower.q_hand, q_hand, atol=1e-12)
    for q_limit in (hand.lower, hand.upper):
        result = follower.step(goal, q_limit)
        assert result.solved
        np.testing.assert_allclose(follower.q_hand, q_limit, atol=1e-12)


def test_mimic_hand_joints_follow_their_leader() -> None:
    follower = ArmFollower("ur5", "sdh", dt=0.01)
    hand = follower.hand
    assert hand is not None
    q_hand = np.clip(hand.origin + 0.2, hand.lower, hand.upper)
    follower.step(np.eye(4), q_hand)
    full = follower.configuration.data.qpos[follower._hand_qpos]
    np.testing.assert_allclose(full, hand.full_configuration(q_hand), atol=1e-12)


def test_step_timing_is_measured_not_asserted() -> None:
    """A smoke run of a loop: every step returns finite values (timings live in the report)."""
    follower = ArmFollower("ur5", "allegro", dt=0.01)
    for k in range(50):
        T = transform((0.001 * k, 0.0, 0.0))
        result = follower.step(T)
        assert np.isfinite(result.position_error_m)


# ----------------------------------------------------------------------------- errors
def test_an_arm_must_be_an_arm_and_a_hand_a_hand(ur5: retarget.model.hand.Hand) -> None:
    with pytest.raises(ArmError, match="'sdh8' is a hand, not an arm"):
        ArmFollower("sdh8", "allegro")
    with pytest.raises(ArmError, match="'ur5' is an arm, not a hand"):
        ArmHandModel(ur5, ur5)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"dt": 0.0}, "dt must be a positive number of seconds"),
        ({"scale": -1.0}, "scale must be a positive number"),
        ({"iterations": 0}, "iterations must be >= 1"),
        ({"velocity_limits": [1.0, 2.0]}, "velocity_limits must be 6 positive speeds"),
    ],
)
def test_bad_follower_options(options: dict[str, object], match: str) -> None:
    with pytest.raises(InputError, match=match):
        ArmFollower("ur5", "sdh8", **options)  # type: ignore[arg-type]


def test_bad_poses_and_configurations() -> None:
    follower = ArmFollower("ur5", None)
    with pytest.raises(InputError, match="finite 4x4 transform, got shape \\(3, 3\\)"):
        follower.step(np.eye(3))
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(InputError, match="finite 4x4 transform"):
        follower.step(bad)
    q = np.array(follower.arm.origin)
    q[2] = 4.0
    with pytest.raises(InputError, match=r"'elbow_joint'.*outside the joint limits"):
        follower.reset(q)
    with pytest.raises(InputError, match="no hand is mounted"):
        follower.set_hand([0.0])


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("{", "not a JSON frame calibration file"),
        ('{"T_wrist_palm": {}}', "with 'T_base_tracker'"),
        ('{"T_base_tracker": {"xyz": [1, 2]}}', "must be .*finite numbers"),
        ('{"T_base_tracker": {"xyz": [0, 0, 0], "quat_xyzw": [0, 0, 0, 2]}}', "norm 2"),
        ('{"T_base_tracker": {"rpy": [0, 0, 0]}}', "quat_xyzw"),
    ],
)
def test_bad_frame_calibration_files(tmp_path: Path, content: str, match: str) -> None:
    path = tmp_path / "cal.json"
    path.write_text(content)
    with pytest.raises(ArmError, match=match):
        load_frame_calibration(path)
    with pytest.raises(ArmError, match="calibration file not found"):
        load_frame_calibration(tmp_path / "missing.json")
