"""Keypoint layouts (MediaPipe, OpenXR, MANO): the index tables, the conversion both ways,
image landmarks, and the error texts."""

from __future__ import annotations

import numpy as np
import pytest

from retarget.errors import InputError
from retarget.io.bundled import mediapipe_sample_path
from retarget.mappings.keypoint_layouts import (
    DEFAULT_PALM_LENGTH,
    LAYOUTS,
    METACARPAL_FRACTION,
    from_mediapipe,
    image_to_metric,
    layout_named,
    to_mediapipe,
)
from retarget.mappings.keypoints import KEYPOINT_NAMES


@pytest.fixture(scope="module")
def sample() -> np.ndarray:
    return np.load(mediapipe_sample_path())["keypoints"][:20].astype(float)


def test_the_layouts_and_their_sizes() -> None:
    assert {name: layout.size for name, layout in LAYOUTS.items()} == {
        "mediapipe": 21,
        "openxr": 26,
        "mano": 21,
    }
    for layout in LAYOUTS.values():
        assert len(layout.mediapipe_index) == 21
        assert len(set(layout.mediapipe_index)) == 21
        assert layout.units == "m" and layout.frame and layout.side


def test_openxr_joints_map_to_mediapipe_by_name() -> None:
    xr = LAYOUTS["openxr"]
    pairs = dict(zip(KEYPOINT_NAMES, (xr.names[i] for i in xr.mediapipe_index)))
    assert pairs["wrist"] == "wrist"
    assert pairs["thumb_cmc"] == "thumb_metacarpal"
    assert pairs["thumb_mcp"] == "thumb_proximal"
    assert pairs["thumb_ip"] == "thumb_distal"
    assert pairs["index_mcp"] == "index_proximal"
    assert pairs["middle_pip"] == "middle_intermediate"
    assert pairs["ring_dip"] == "ring_distal"
    assert pairs["pinkie_tip"] == "little_tip"
    # XrHandJointEXT numbering: palm 0, wrist 1, thumb tip 5, little tip 25
    assert xr.names[0] == "palm" and xr.names[1] == "wrist"
    assert xr.names[5] == "thumb_tip" and xr.names[25] == "little_tip"
    dropped = set(range(26)) - set(xr.mediapipe_index)
    assert sorted(xr.names[i] for i in dropped) == [
        "index_metacarpal",
        "little_metacarpal",
        "middle_metacarpal",
        "palm",
        "ring_metacarpal",
    ]


def test_mano_joints_map_to_mediapipe_by_name() -> None:
    mano = LAYOUTS["mano"]
    pairs = dict(zip(KEYPOINT_NAMES, (mano.names[i] for i in mano.mediapipe_index)))
    assert pairs["thumb_cmc"] == "thumb1" and pairs["thumb_ip"] == "thumb3"
    assert pairs["thumb_tip"] == "thumb_tip"
    assert pairs["index_mcp"] == "index1" and pairs["index_tip"] == "index_tip"
    assert pairs["ring_mcp"] == "ring1" and pairs["pinkie_mcp"] == "pinky1"
    assert pairs["pinkie_tip"] == "pinky_tip"
    # MANO's own order: index, middle, pinky, ring, thumb, then the tips
    assert mano.names[7] == "pinky1" and mano.names[10] == "ring1" and mano.names[13] == "thumb1"


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_conversion_round_trips(name: str, sample: np.ndarray) -> None:
    points = from_mediapipe(sample, name)
    assert points.shape == (20, LAYOUTS[name].size, 3)
    np.testing.assert_array_equal(to_mediapipe(points, name), sample)
    np.testing.assert_array_equal(to_mediapipe(points[3], name), sample[3])  # one frame


def test_openxr_synthesised_joints(sample: np.ndarray) -> None:
    xr = from_mediapipe(sample, "openxr")
    wrist, index_mcp = sample[:, 0], sample[:, 5]
    np.testing.assert_allclose(xr[:, 6], wrist + METACARPAL_FRACTION * (index_mcp - wrist))
    np.testing.assert_allclose(xr[:, 0], 0.5 * (xr[:, 11] + sample[:, 9]))


def test_layout_errors(sample: np.ndarray) -> None:
    with pytest.raises(InputError, match=r"unknown keypoint layout 'openxrr'.*did you mean"):
        layout_named("openxrr")
    with pytest.raises(InputError, match=r"layouts: mediapipe, openxr, mano"):
        to_mediapipe(sample, "vive")
    with pytest.raises(InputError, match=r"\(openxr layout\): expected 26 keypoints"):
        to_mediapipe(sample, "openxr")
    bad = from_mediapipe(sample, "openxr")
    bad[4, 21, 2] = np.inf
    with pytest.raises(
        InputError,
        match=r"non-finite value \(NaN or Inf\) at frame 4, keypoint 21 \(little_metacarpal\)",
    ):
        to_mediapipe(bad, "openxr")
    with pytest.raises(InputError, match=r"expected 21 keypoints"):
        from_mediapipe(np.zeros((5, 3)), "mano")


def test_image_landmarks_become_metres(sample: np.ndarray) -> None:
    # a fake image projection of the sample: x, y normalised by the image size, z by width
    width, height = 640.0, 480.0
    pixels = sample[:, :, :2] * 2000 + np.array([320.0, 240.0])
    image = np.concatenate([pixels / [width, height], sample[:, :, 2:] * 2000 / width], axis=-1)
    metric = image_to_metric(image, width, height)
    np.testing.assert_allclose(metric[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(metric[:, 9], axis=-1), DEFAULT_PALM_LENGTH)
    # the shape is the sample's, up to each frame's scale
    scale = np.linalg.norm(sample[:, 9] - sample[:, 0], axis=-1) / DEFAULT_PALM_LENGTH
    np.testing.assert_allclose(metric * scale[:, None, None], sample - sample[:, :1], atol=1e-9)
    one = image_to_metric(image[0], width, height, palm_length=0.08)
    assert one.shape == (21, 3)
    assert np.linalg.norm(one[9]) == pytest.approx(0.08)
    with pytest.raises(InputError, match=r"image landmarks: width must be a number > 0"):
        image_to_metric(image, 0, height)
    flat = image.copy()
    flat[2, 9] = flat[2, 0]
    with pytest.raises(InputError, match=r"frame 2: the wrist \(0\) and middle-finger MCP"):
        image_to_metric(flat, width, height)
