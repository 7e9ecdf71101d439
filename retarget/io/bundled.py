"""The data files that ship inside the package: the demo recording, its wrist poses, a
MediaPipe keypoint sample, the device layouts (sources and licences in ``retarget/data/README.md``).

In an installed package they live in the sub-package ``retarget.data``; in a source checkout
that was not installed, in ``retarget/data/``. Nothing here touches the file system at import.
"""

from __future__ import annotations

import importlib.resources
import importlib.util
from dataclasses import dataclass
from pathlib import Path

DEMO_RECORDING = "demo_human.csv"
DEMO_WRIST_POSES = "demo_wrist_poses.csv"
MEDIAPIPE_SAMPLE = "mediapipe_right_hand_621.npz"


def package_dir(package: str, fallback: Path) -> Path:
    """The folder of an importable (data) package, or ``fallback`` when it is not installed."""
    try:
        spec = importlib.util.find_spec(package)
    except ModuleNotFoundError:
        spec = None
    if spec is not None and spec.submodule_search_locations:
        for location in spec.submodule_search_locations:
            path = Path(location)
            if path.is_dir():
                return path
    try:
        path = Path(str(importlib.resources.files(package)))
        if path.is_dir():
            return path
    except (ModuleNotFoundError, TypeError):
        pass
    return fallback


def data_dir() -> Path:
    """The folder of bundled data files (``retarget.data``)."""
    return package_dir("retarget.data", Path(__file__).resolve().parent.parent / "data")


def demo_recording_path() -> Path:
    """The bundled demo recording: the human hand at 50 Hz (CSV, radians), see
    :mod:`retarget.model.demo_poses`."""
    return data_dir() / DEMO_RECORDING


def demo_wrist_poses_path() -> Path:
    """The bundled wrist poses on the demo recording's clock (CSV: time, x, y, z [m], qx, qy,
    qz, qw)."""
    return data_dir() / DEMO_WRIST_POSES


def mediapipe_sample_path() -> Path:
    """The bundled MediaPipe sample: 621 frames of a right hand's 21 world landmarks [m]
    (``.npz`` with ``keypoints`` (621, 21, 3)), from dex-retargeting's example data (MIT, see
    the data folder's README)."""
    return data_dir() / MEDIAPIPE_SAMPLE


XML_EXAMPLE = "xml_hand_example.xml"
HUMAN_CALIBRATION_POSES = "human_calibration_poses.csv"


@dataclass(frozen=True)
class BundledFile:
    """One sample file that ships with the package: a short ``name``, its ``path`` and what
    it is (with the command that uses it)."""

    name: str
    path: Path
    what: str


def robots_data_dir() -> Path:
    """The folder of the packaged hand descriptors (``retarget.robots``)."""
    return package_dir("retarget.robots", Path(__file__).resolve().parents[2] / "robots")


def bundled_files() -> list[BundledFile]:
    """The sample files a user can try the commands on, in the order ``retarget files``
    lists them."""
    data = data_dir()
    files = [
        BundledFile("demo", demo_recording_path(),
                    "human joint angles at 50 Hz, the five calibration poses and grasps "
                    "(retarget map --input, demo)"),
        BundledFile("wrist-poses", demo_wrist_poses_path(),
                    "wrist poses on the demo's clock (retarget follow --poses)"),
        BundledFile("calibration-poses", robots_data_dir() / HUMAN_CALIBRATION_POSES,
                    "the five calibration poses of the human model (retarget calibrate --poses)"),
        BundledFile("mediapipe", mediapipe_sample_path(),
                    "621 frames of MediaPipe world landmarks (retarget map --input-kind keypoints)"),
        BundledFile("xml-example", data / XML_EXAMPLE,
                    "a hand in the paper authors' XML format (retarget import-xml --degrees)"),
    ]  # fmt: skip
    layouts = data / "layouts"
    for layout in sorted(layouts.glob("*.toml")) if layouts.is_dir() else []:
        files.append(
            BundledFile(f"layout-{layout.stem}", layout,
                        f"device layout {layout.stem!r} (retarget teleop --layout {layout.stem})")
        )  # fmt: skip
    return files
