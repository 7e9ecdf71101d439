"""Keypoints -> the human model's joint angles: the model's keypoints, the round trip on every
layout and both hands, the bundled MediaPipe sample through every method, and the error
texts (seeded, fast)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import retarget
from retarget.cli.main import main
from retarget.errors import InputError, MappingError
from retarget.io.bundled import mediapipe_sample_path
from retarget.io.recording import read_recording
from retarget.mappings.keypoint_fit import (
    KEYPOINT_FRAMES,
    KeypointFit,
    model_keypoints,
    motion_report,
)
from retarget.mappings.keypoint_layouts import LAYOUTS, from_mediapipe, to_mediapipe
from retarget.mappings.options import GeometricOptions
from retarget.model.kinematics import HandKinematics
from retarget.model.measures import GraspMeasures, tip_spread_size

FRAMES = 200
COARSE = GeometricOptions(grid=5, iterations=40)


def _rank(values: np.ndarray) -> np.ndarray:
    return np.argsort(np.argsort(values, kind="stable"), kind="stable").astype(float)


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(_rank(a), _rank(b))[0, 1])


def _rotations(rng: np.random.Generator, count: int) -> np.ndarray:
    """Seeded random rotations (count, 3, 3) from unit quaternions."""
    quat = rng.normal(size=(count, 4))
    x, y, z, w = (quat / np.linalg.norm(quat, axis=1, keepdims=True)).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def _random_poses(hand: retarget.Hand, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.uniform(hand.lower, hand.upper, size=(count, hand.n))
    q[:, [hand.joint_names.index("wrist_pitch"), hand.joint_names.index("wrist_yaw")]] = 0.0
    return q


def _tracked(hand: retarget.Hand, q: np.ndarray, scale: float, seed: int) -> np.ndarray:
    """The model's keypoints at ``q``, scaled, turned and moved as a tracker would see them."""
    rng = np.random.default_rng(seed)
    local = model_keypoints(hand, q) * scale
    R = _rotations(rng, len(q))
    return np.einsum("tij,tkj->tki", R, local) + rng.normal(scale=0.3, size=(len(q), 1, 3))


@pytest.fixture(scope="module")
def sample() -> np.ndarray:
    return np.load(mediapipe_sample_path())["keypoints"].astype(float)


def test_the_model_keypoints_are_joint_centres_and_tips() -> None:
    hand = retarget.load_hand("human")
    q = _random_poses(hand, 3, seed=0)
    points = model_keypoints(hand, q)
    assert points.shape == (3, 21, 3) and len(KEYPOINT_FRAMES) == 21
    np.testing.assert_allclose(points[:, 0], 0.0, atol=1e-12)  # the wrist: the palm origin
    kin = HandKinematics(hand)
    tips = kin.tip_positions(q, ["thumb", "index", "middle", "ring", "pinkie"])
    np.testing.assert_allclose(points[:, [4, 8, 12, 16, 20]], tips, atol=1e-12)
    # the MCP of a finger is the centre of its abduction joint; the thumb CMC its base joints'
    centres = hand.frame_positions(q, ["palm", "index_abduction", "thumb_abduction"])
    palm = hand.frame_placements(q, ["palm"])[:, 0]
    local = np.einsum("tji,tkj->tki", palm[:, :3, :3], centres - palm[:, None, :3, 3])
    np.testing.assert_allclose(points[:, 5], local[:, 1], atol=1e-12)
    np.testing.assert_allclose(points[:, 1], local[:, 2], atol=1e-12)
    np.testing.assert_allclose(model_keypoints(hand, q[0]), points[0], atol=1e-12)


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
@pytest.mark.parametrize("name", ["human", "human_left"])
def test_round_trip_on_every_layout(name: str, layout: str) -> None:
    """Seeded random poses within the limits -> FK keypoints (turned, moved, 1.1 times the
    model's size, in the layout) -> fitted angles -> FK keypoints: mean error <= 2 mm, max
    <= 5 mm, one frame at a time as in a live loop (independent poses: every frame a jump)."""
    hand = retarget.load_hand(name)
    q = _random_poses(hand, FRAMES, seed=1)
    tracked = from_mediapipe(_tracked(hand, q, 1.1, seed=2), layout)
    fit = KeypointFit(hand)
    fitted = np.array([fit.fit_frame(to_mediapipe(k, layout)) for k in tracked])
    assert fit.scale == pytest.approx(1.1, rel=1e-9)
    error = np.linalg.norm(
        fit.keypoints(fitted) - fit.aligned(to_mediapipe(tracked, layout)), axis=-1
    )
    assert error.mean() <= 2e-3 and error.max() <= 5e-3, (error.mean(), error.max())
    assert np.all(fitted >= hand.lower) and np.all(fitted <= hand.upper)


def test_round_trip_of_a_smooth_stream_and_the_batch_path() -> None:
    """A random walk through the limits: the fit follows it (warm-started), the batch path
    gives the same values as frame by frame, and the left hand's angles equal the right's."""
    hand = retarget.load_hand("human")
    rng = np.random.default_rng(3)
    steps = rng.normal(scale=0.03, size=(FRAMES, hand.n))
    q = np.clip(hand.origin + np.cumsum(steps, axis=0), hand.lower, hand.upper)
    q[:, :2] = 0.0
    tracked = _tracked(hand, q, 0.95, seed=4)
    fit = KeypointFit(hand)
    batch = fit.fit_frames(tracked)
    fit.reset()
    single = np.array([fit.fit_frame(k) for k in tracked])
    np.testing.assert_allclose(batch, single, atol=1e-9)
    error = np.linalg.norm(fit.keypoints(batch) - fit.aligned(tracked), axis=-1)
    assert error.mean() <= 2e-3 and error.max() <= 5e-3, (error.mean(), error.max())
    left = retarget.load_hand("human_left")
    mirrored = tracked * np.array([1.0, -1.0, 1.0])  # a left hand: the mirror image
    np.testing.assert_allclose(KeypointFit(left).fit(mirrored), batch, atol=1e-9)
    wrists = [hand.joint_names.index("wrist_pitch"), hand.joint_names.index("wrist_yaw")]
    assert np.all(batch[:, wrists] == 0.0)


def test_the_bundled_sample(sample: np.ndarray) -> None:
    """The fitted human's aperture ranks like the keypoints' own (>= 0.95); no fitted angle
    jumps more between two frames than the keypoints' largest own motion implies."""
    hand = retarget.load_hand("human")
    fit = KeypointFit(hand)
    q = fit.fit(sample)
    assert q.shape == (621, 23)
    assert np.all(q >= hand.lower) and np.all(q <= hand.upper)
    assert 0.9 < fit.scale < 1.1
    aperture = GraspMeasures(hand).measure(q)[:, 1]
    _, own = tip_spread_size(sample[:, [4, 8, 12, 16, 20]], 0)
    assert spearman(aperture, own) >= 0.95
    report = motion_report(fit, sample, q)
    assert report.ratio < 0.5, report
    assert report.largest_jump < report.largest_implied


@pytest.mark.parametrize("method", ["subspace", "joint", "fingertip", "geometric"])
def test_every_method_maps_the_sample(method: str, sample: np.ndarray) -> None:
    options = {"options": COARSE} if method == "geometric" else {}
    m = retarget.mapping("human", "allegro", method=method, **options)
    result = m.map_keypoints(sample[:120])
    assert result.q.shape == (120, 16) and np.all(np.isfinite(result.q))
    assert np.all(result.q >= m.slave.lower) and np.all(result.q <= m.slave.upper)
    one = m.map_keypoints(sample[120])  # and one frame, warm-started
    assert one.q.shape == (16,)
    if method != "fingertip":
        fit = KeypointFit(m.master)
        np.testing.assert_allclose(
            m.map_keypoints(from_mediapipe(sample[121:130], "openxr"), layout="openxr").q,
            m.map(fit.fit(sample[:130])[121:]).q,
            atol=1e-9,
        )


def test_mapping_reset_forgets_the_fit(sample: np.ndarray) -> None:
    m = retarget.mapping("human", "sdh8")
    first = m.map_keypoints(sample[:50]).q
    m.reset()
    np.testing.assert_allclose(m.map_keypoints(sample[:50]).q, first)
    assert m.keypoint_fit.scale == pytest.approx(
        np.linalg.norm(sample[:50, 9] - sample[:50, 0], axis=-1).mean()
        / m.keypoint_fit.model_palm_length
    )
    m.keypoint_fit = KeypointFit(m.master, scale=1.0)
    assert m.keypoint_fit.scale == 1.0
    with pytest.raises(MappingError, match=r"keypoint_fit must be a KeypointFit of the master"):
        m.keypoint_fit = KeypointFit(retarget.load_hand("human_left"))


def test_errors(sample: np.ndarray) -> None:
    human = retarget.load_hand("human")
    with pytest.raises(
        MappingError, match=r"keypoints are fitted to the human hand model; hand 'sdh8'"
    ):
        retarget.mapping("sdh8", "allegro").map_keypoints(sample[:2])
    with pytest.raises(
        MappingError,
        match=r"keypoints of a left hand drive a left master, and 'human' is a right hand: "
        r"map from 'human_left'",
    ):
        retarget.mapping("human", "sdh8").map_keypoints(sample[:2], side="left")
    with pytest.raises(MappingError, match=r"keypoint side must be 'left' or 'right'"):
        retarget.mapping("human", "sdh8").map_keypoints(sample[:2], side="up")
    with pytest.raises(
        MappingError, match=r"keypoint fit option 'iterations' must be an integer in 1..20"
    ):
        KeypointFit(human, iterations=0)
    with pytest.raises(MappingError, match=r"keypoint fit option 'smoothing' must be"):
        KeypointFit(human, smoothing=-1.0)
    with pytest.raises(MappingError, match=r"has no option 'smoothness'.*did you mean"):
        KeypointFit(human, smoothness=1.0)
    fit = KeypointFit(human)
    flat = sample[:3].copy()
    flat[1, 9] = flat[1, 0]
    with pytest.raises(
        InputError, match=r"frame 1: the wrist \(0\), index MCP \(5\), middle MCP \(9\)"
    ):
        fit.fit(flat)
    with pytest.raises(InputError, match=r"frame 0: the wrist \(0\), index MCP"):
        fit.fit_frame(flat[1])
    bad = sample[:3].copy()
    bad[2, 7, 0] = np.nan
    with pytest.raises(
        InputError, match=r"non-finite value \(NaN or Inf\) at frame 2, keypoint 7 \(index_dip\)"
    ):
        fit.fit(bad)
    with pytest.raises(InputError, match=r"expected 21 keypoints x 3 coordinates"):
        fit.fit_frame(np.zeros((20, 3)))


def _npz(path: Path, **arrays: np.ndarray) -> Path:
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(("method", "layout"), [("subspace", "openxr"), ("joint", "mano")])
def test_cli_maps_keypoints_with_any_method(
    tmp_path: Path,
    sample: np.ndarray,
    method: str,
    layout: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    source = _npz(
        tmp_path / "kp.npz", keypoints=from_mediapipe(sample[:40], layout), time=np.arange(40) / 30
    )
    out = tmp_path / "sdh8.csv"
    argv = ["map", "--from", "human", "--to", "sdh8", "--method", method, "--input-kind"]
    argv += ["keypoints", "--keypoint-layout", layout, "--input", str(source)]
    assert main([*argv, "--output", str(out), "--no-contacts"]) == 0
    text = capsys.readouterr().out
    assert f"keypoints ({layout}) fitted to human: operator scale" in text
    mapped = read_recording(out)
    assert mapped.q.shape == (40, 8) and mapped.time is not None
    expected = retarget.mapping("human", "sdh8", method=method).map_keypoints(sample[:40])
    np.testing.assert_allclose(mapped.q, expected.q, atol=1e-6)


def test_cli_keypoint_errors(
    tmp_path: Path, sample: np.ndarray, capsys: pytest.CaptureFixture[str]
) -> None:
    source = _npz(tmp_path / "kp.npz", keypoints=sample[:5])
    out = tmp_path / "out.csv"
    argv = ["map", "--from", "human", "--to", "sdh8", "--input", str(source), "--output", str(out)]
    assert main([*argv, "--input-kind", "keypoints", "--side", "left"]) == 2
    assert "map from 'human_left' (retarget map --from human_left)" in capsys.readouterr().err
    assert main([*argv, "--input-kind", "keypoints", "--keypoint-layout", "openxr"]) == 2
    assert "expected 26 keypoints x 3 coordinates" in capsys.readouterr().err
    assert main([*argv, "--keypoint-layout", "mano"]) == 2
    assert "--keypoint-layout applies to --input-kind keypoints only" in capsys.readouterr().err
    assert main([*argv[:2], "sdh8", *argv[3:], "--input-kind", "keypoints"]) == 2
    assert "keypoints are fitted to the human hand model" in capsys.readouterr().err
    assert not out.exists()


def test_a_left_hand_drives_a_left_master(sample: np.ndarray) -> None:
    """Keypoints of a left hand (the sample mirrored) through human_left give the slave the
    same values as the right hand's through human; a fingertip mapping checks the side too."""
    left = sample[:30] * np.array([1.0, -1.0, 1.0])
    right_q = retarget.mapping("human", "sdh8").map_keypoints(sample[:30]).q
    left_q = retarget.mapping("human_left", "sdh8").map_keypoints(left, side="left").q
    np.testing.assert_allclose(left_q, right_q, atol=1e-9)
    tips = retarget.mapping("human_left", "allegro_left", method="fingertip")
    assert tips.map_keypoints(left, side="left").q.shape == (30, 16)
    with pytest.raises(MappingError, match=r"'human_left' is a left hand: map from 'human'"):
        tips.map_keypoints(sample[:2], side="right")


def test_collapsed_bones_give_finite_angles(sample: np.ndarray) -> None:
    """A tracker that puts two keypoints on top of each other (a bone of no length) yields
    finite angles within the limits, the same from both paths, without a warning."""
    hand = retarget.load_hand("human")
    frames = sample[:4].copy()
    frames[1, 6] = frames[1, 5]  # index PIP on its MCP
    frames[2, 2] = frames[2, 1]  # thumb MCP on its CMC
    frames[3, 18:] = frames[3, 17]  # the little finger collapsed onto its MCP
    fit = KeypointFit(hand)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        batch = fit.fit_frames(frames)
        fit.reset()
        single = np.array([fit.fit_frame(k) for k in frames])
    np.testing.assert_allclose(batch, single, atol=1e-9)
    assert np.all(np.isfinite(batch))
    assert np.all(batch >= hand.lower) and np.all(batch <= hand.upper)
