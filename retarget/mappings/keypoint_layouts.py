"""Keypoint layouts of hand trackers and datasets, and their conversion to the 21 points in
MediaPipe's order that the rest of the project takes (:mod:`retarget.mappings.keypoints`).

Every layout gives positions only (orientations, radii and confidences are not used); the
hand frame is rebuilt from the points themselves, so any rigid frame of the tracker works.
Units must be metres for fingertip mapping (its targets are positions); the keypoint fit
(:mod:`retarget.mappings.keypoint_fit`) reads angles, which do not depend on the scale.

- ``mediapipe``: MediaPipe Hands' 21 landmarks: 0 wrist; 1-4 thumb CMC, MCP, IP, tip; 5-8
  index MCP, PIP, DIP, tip; 9-12 middle; 13-16 ring; 17-20 little finger. *World landmarks*
  are metres in a camera-aligned frame with its origin at the hand's approximate centre
  (right-handed: x right, y down, z away from the camera). *Image landmarks* are normalised
  image coordinates (x / width, y / height, and a depth z relative to the wrist on about the
  scale of x): convert them with :func:`image_to_metric`, which needs the image size and a
  palm length. MediaPipe tells the hand's side in a separate handedness result, which assumes
  a mirrored (selfie) image: on an unmirrored camera image its "Left" is the right hand.
- ``openxr``: the 26 joints of ``XR_EXT_hand_tracking`` (``XrHandJointEXT``): 0 palm,
  1 wrist, 2-5 thumb metacarpal (the CMC joint), proximal (MCP), distal (IP), tip; then per
  finger (index 6-10, middle 11-15, ring 16-20, little 21-25) metacarpal (the carpometacarpal
  joint, near the wrist), proximal (MCP), intermediate (PIP), distal (DIP), tip. Joint
  positions in metres in the application's reference space (right-handed, +y up, -z forward).
  The palm and the four finger metacarpal joints have no MediaPipe counterpart and are
  dropped. The side is the hand tracker's (one tracker per hand).
- ``mano``: MANO's 16 joints with the five fingertips appended: 0 wrist; 1-3 index (MCP, PIP,
  DIP); 4-6 middle; 7-9 little; 10-12 ring; 13-15 thumb (CMC, MCP, IP); 16-20 tips of the
  thumb, index, middle, ring and little finger (the order of smplx and HO-3D; other codes
  append the tips in another order: reorder them first). Metres (MANO's own unit; manopth
  returns millimetres: divide by 1000) in the model's frame; left and right hands are separate
  MANO models, so the side comes with the data set, not the points.

None of these arrays carries the side, so the caller states it (``retarget map --side``,
default the master hand's). :func:`to_mediapipe` converts any layout;
:func:`from_mediapipe` goes the other way (test data, senders), synthesising the points
MediaPipe lacks as documented there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.arrays import check_points
from retarget.errors import InputError, choice_list, close_matches
from retarget.mappings.keypoints import KEYPOINT_NAMES, MIDDLE_MCP, WRIST

FloatArray = NDArray[np.float64]

#: default palm length (wrist to middle-finger MCP) for image landmarks [m]: the human model's
DEFAULT_PALM_LENGTH = 0.0957
#: synthesised OpenXR finger metacarpal joints sit this far from the wrist toward the MCP
METACARPAL_FRACTION = 0.3

_OPENXR_NAMES: tuple[str, ...] = (
    "palm",
    "wrist",
    "thumb_metacarpal",
    "thumb_proximal",
    "thumb_distal",
    "thumb_tip",
    *(
        f"{finger}_{joint}"
        for finger in ("index", "middle", "ring", "little")
        for joint in ("metacarpal", "proximal", "intermediate", "distal", "tip")
    ),
)
_MANO_NAMES: tuple[str, ...] = (
    "wrist",
    "index1",
    "index2",
    "index3",
    "middle1",
    "middle2",
    "middle3",
    "pinky1",
    "pinky2",
    "pinky3",
    "ring1",
    "ring2",
    "ring3",
    "thumb1",
    "thumb2",
    "thumb3",
    "thumb_tip",
    "index_tip",
    "middle_tip",
    "ring_tip",
    "pinky_tip",
)


@dataclass(frozen=True)
class KeypointLayout:
    """One tracker's or data set's point layout (see the module docstring).

    ``names``: the layout's points in its order; ``mediapipe_index`` (21,): for each MediaPipe
    keypoint (:data:`~retarget.mappings.keypoints.KEYPOINT_NAMES` order), the index of the same
    point in this layout; ``frame``, ``units``, ``side``: what the points are given in.
    """

    name: str
    names: tuple[str, ...]
    mediapipe_index: tuple[int, ...]
    frame: str
    units: str
    side: str
    summary: str

    @property
    def size(self) -> int:
        """Points per frame."""
        return len(self.names)

    def check(self, points: ArrayLike, what: str = "keypoints") -> FloatArray:
        """``points`` as finite floats (size, 3) or (T, size, 3), else :class:`InputError`."""
        return check_points(
            points, self.size, f"{what} ({self.name} layout)", self.names, "keypoint"
        )

    def to_mediapipe(self, points: ArrayLike, what: str = "keypoints") -> FloatArray:
        """The 21 MediaPipe-order points (21, 3) or (T, 21, 3) of ``points`` in this layout."""
        arr = self.check(points, what)
        if self.name == "mediapipe":
            return arr
        return arr[..., list(self.mediapipe_index), :]


def _mediapipe_layout() -> KeypointLayout:
    return KeypointLayout(
        name="mediapipe",
        names=KEYPOINT_NAMES,
        mediapipe_index=tuple(range(21)),
        frame="world landmarks: camera-aligned, origin near the hand's centre (x right, y down, "
        "z away from the camera); image landmarks: see image_to_metric",
        units="m",
        side="a separate handedness result (for a mirrored image)",
        summary="MediaPipe Hands, 21 landmarks",
    )


def _openxr_layout() -> KeypointLayout:
    index = [1, 2, 3, 4, 5]
    for base in (6, 11, 16, 21):
        index += [base + 1, base + 2, base + 3, base + 4]
    return KeypointLayout(
        name="openxr",
        names=_OPENXR_NAMES,
        mediapipe_index=tuple(index),
        frame="the application's reference space (right-handed, +y up, -z forward)",
        units="m",
        side="the hand tracker's (one per hand)",
        summary="OpenXR XR_EXT_hand_tracking, 26 joints (palm, wrist, 4 thumb, 5 per finger)",
    )


def _mano_layout() -> KeypointLayout:
    index = [0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20]
    return KeypointLayout(
        name="mano",
        names=_MANO_NAMES,
        mediapipe_index=tuple(index),
        frame="the MANO model's frame",
        units="m",
        side="the MANO model used (separate left and right models)",
        summary="MANO, 16 joints + 5 fingertips (smplx order)",
    )


LAYOUTS: dict[str, KeypointLayout] = {
    layout.name: layout for layout in (_mediapipe_layout(), _openxr_layout(), _mano_layout())
}


def layout_named(name: str | KeypointLayout) -> KeypointLayout:
    """The layout called ``name`` (a layout passes through); :class:`InputError` lists them."""
    if isinstance(name, KeypointLayout):
        return name
    if not isinstance(name, str) or name not in LAYOUTS:
        raise InputError(
            f"unknown keypoint layout {name!r}{close_matches(str(name), LAYOUTS)}; layouts: "
            f"{choice_list(LAYOUTS)}"
        )
    return LAYOUTS[name]


def to_mediapipe(
    points: ArrayLike, layout: str | KeypointLayout = "mediapipe", what: str = "keypoints"
) -> FloatArray:
    """``points`` of ``layout``, (k, 3) or (T, k, 3), as the 21 MediaPipe-order points."""
    return layout_named(layout).to_mediapipe(points, what)


def from_mediapipe(keypoints: ArrayLike, layout: str | KeypointLayout) -> FloatArray:
    """21 MediaPipe-order points (21, 3) or (T, 21, 3) as ``layout``'s points.

    OpenXR's extra joints are synthesised: each finger's metacarpal (carpometacarpal) joint
    :data:`METACARPAL_FRACTION` of the way from the wrist to its MCP, the palm halfway between
    the middle finger's metacarpal joint and its MCP (OpenXR: the centre of the middle
    metacarpal).
    """
    chosen = layout_named(layout)
    kp = check_points(keypoints, 21, "keypoints (mediapipe layout)", KEYPOINT_NAMES, "keypoint")
    if chosen.name == "mediapipe":
        return kp
    out = np.zeros((*kp.shape[:-2], chosen.size, 3))
    out[..., list(chosen.mediapipe_index), :] = kp
    if chosen.name == "openxr":
        wrist = kp[..., WRIST, :]
        for n, mcp in enumerate((5, 9, 13, 17)):
            out[..., 6 + 5 * n, :] = wrist + METACARPAL_FRACTION * (kp[..., mcp, :] - wrist)
        out[..., 0, :] = 0.5 * (out[..., 11, :] + kp[..., MIDDLE_MCP, :])
    return out


def image_to_metric(
    landmarks: ArrayLike,
    width: float,
    height: float,
    palm_length: float = DEFAULT_PALM_LENGTH,
) -> FloatArray:
    """MediaPipe *image* landmarks (21, 3) or (T, 21, 3) (x / width, y / height, z relative to
    the wrist on the scale of x) as metric points [m]: pixels (x * width, y * height,
    z * width), each frame scaled so that its palm (wrist to middle-finger MCP) is
    ``palm_length`` metres long (the image has no scale of its own; a hand nearer the camera
    looks bigger). The frame stays the image's (x right, y down, z away from the camera;
    right-handed), with the wrist moved to the origin."""
    for label, value in (("width", width), ("height", height), ("palm_length", palm_length)):
        if not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
            raise InputError(f"image landmarks: {label} must be a number > 0, got {value!r}")
    kp = check_points(landmarks, 21, "image landmarks", KEYPOINT_NAMES, "landmark")
    pixels = kp * np.array([width, height, width], dtype=float)
    pixels = pixels - pixels[..., WRIST : WRIST + 1, :]
    length = np.linalg.norm(pixels[..., MIDDLE_MCP, :], axis=-1)
    flat = np.atleast_1d(length)
    bad = np.flatnonzero(flat < 1e-9)
    if bad.size:
        raise InputError(
            f"image landmarks: frame {bad[0]}: the wrist (0) and middle-finger MCP (9) "
            "coincide, so the palm length cannot be scaled"
        )
    return np.asarray(pixels * (palm_length / length)[..., None, None])
