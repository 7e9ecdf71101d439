"""LeRobot datasets from recorded sessions (the optional extra ``lerobot``).

:func:`write_lerobot` writes one episode per session through ``lerobot``'s own
``LeRobotDataset.create`` / ``add_frame`` / ``save_episode`` (no video, nothing uploaded: the
hub is never contacted). Frames are the loop's ticks (the commands of
:func:`retarget.io.bags.read_session`); features, all float32:

==========================  ===================================================================
``action``                  the slave's joint command (arm joints first with an arm) [rad, m]
``observation.state``       the command of the tick before (the first tick: its own)
``observation.master``      the operator's latest frame at that tick (master joints)
``observation.subspace``    its subspace coordinates t: spread, size, curl
``observation.wrist``       the latest wrist pose: x, y, z [m], qx, qy, qz, qw (with an arm)
``observation.time``        the tick's wall time since the episode's first frame [s]
==========================  ===================================================================

Ticks before the first operator frame are left out. LeRobot's own ``timestamp`` is
``frame_index / fps`` (it requires a steady clock); ``fps`` is the loop's rate (its
statistics), else the median interval of the stamps. The loop statistics of every episode go
to ``meta/retarget_sessions.json`` beside LeRobot's own metadata.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from retarget.errors import OutputError, RecordingError, quote
from retarget.io.bags import BagSession
from retarget.io.limits import label_of, path_exists

FloatArray = NDArray[np.float64]
EXTRA = "lerobot"


@dataclass(frozen=True)
class Episode:
    """One episode's frames: ``time`` (T,) [s], ``action`` (T, n), ``state`` (T, n),
    ``master`` (T, m), optional ``subspace`` (T, 3) and ``wrist`` (T, 7), the joint names and
    the session's ``stats`` (or None)."""

    source: str
    time: FloatArray
    action: FloatArray
    state: FloatArray
    master: FloatArray
    action_names: tuple[str, ...]
    master_names: tuple[str, ...]
    subspace: FloatArray | None = None
    wrist: FloatArray | None = None
    stats: dict[str, Any] | None = None
    rate: float | None = None

    def __len__(self) -> int:
        return int(self.time.shape[0])


def _latest(times: FloatArray, at: FloatArray) -> NDArray[np.intp]:
    """For each time in ``at``, the index of the latest of ``times`` at or before it (-1:
    none yet)."""
    return np.searchsorted(times, at, side="right") - 1


def episode_from_session(session: BagSession) -> Episode:
    """The frames of a recorded session (see the module docstring)."""
    label = label_of(session.path)
    commands = session.commands
    if session.master is None:
        raise RecordingError(
            f"{label}: no operator frames (/retarget/input/joint_states); an episode needs the "
            "master's joints beside the commands"
        )
    assert commands.time is not None and session.master.time is not None  # bags have stamps
    index = _latest(session.master.time, commands.time)
    keep = index >= 0
    if not keep.any():
        raise RecordingError(f"{label}: no command comes after the first operator frame")
    action = commands.q[keep]
    state = np.vstack([action[:1], action[:-1]])
    subspace = wrist = None
    if session.subspace is not None:
        at = _latest(session.subspace[0], commands.time[keep])
        subspace = session.subspace[1][np.maximum(at, 0)]
    if session.wrist is not None:
        at = _latest(session.wrist[0], commands.time[keep])
        wrist = np.where((at >= 0)[:, None], session.wrist[1][np.maximum(at, 0)], np.nan)
        if np.isnan(wrist).any():  # before the first pose: the first pose
            wrist[np.isnan(wrist[:, 0])] = session.wrist[1][0]
    stats = session.stats
    rate = stats.get("rate_hz") if stats else None
    return Episode(
        source=str(session.path),
        time=commands.time[keep],
        action=action,
        state=state,
        master=session.master.q[index[keep]],
        action_names=commands.joint_names,
        master_names=session.master.joint_names,
        subspace=subspace,
        wrist=wrist,
        stats=stats,
        rate=float(rate) if isinstance(rate, (int, float)) and rate > 0 else None,
    )


def episode_fps(episode: Episode) -> int:
    """The episode's frame rate [Hz]: the loop's rate, else the median stamp interval."""
    if episode.rate:
        return max(1, round(episode.rate))
    if len(episode) < 2:
        return 1
    step = float(np.median(np.diff(episode.time)))
    return max(1, round(1.0 / step)) if step > 0 else 1


def _features(episode: Episode) -> dict[str, dict[str, Any]]:
    def feature(names: Sequence[str]) -> dict[str, Any]:
        return {"dtype": "float32", "shape": (len(names),), "names": list(names)}

    features = {
        "action": feature(episode.action_names),
        "observation.state": feature(episode.action_names),
        "observation.master": feature(episode.master_names),
        "observation.time": feature(["seconds"]),
    }
    if episode.subspace is not None:
        features["observation.subspace"] = feature(["spread", "size", "curl"])
    if episode.wrist is not None:
        features["observation.wrist"] = feature(["x", "y", "z", "qx", "qy", "qz", "qw"])
    return features


def _lerobot_dataset() -> Any:
    """lerobot's LeRobotDataset class (the optional extra), with the hub kept offline."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")  # an export never downloads or uploads
    try:
        # deferred: lerobot (torch, datasets) is the optional extra 'lerobot', seconds to import
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except ImportError as exc:
        raise OutputError(
            f"writing a LeRobot dataset needs the optional extra {EXTRA!r}: python -m pip "
            f"install 'retarget[{EXTRA}]' (lerobot; {type(exc).__name__}: {exc})"
        ) from None
    return LeRobotDataset


def write_lerobot(
    output: str | Path,
    episodes: Sequence[Episode],
    repo_id: str = "local/retarget",
    task: str = "",
    fps: int | None = None,
) -> Path:
    """Write ``episodes`` as a LeRobot dataset in the new folder ``output``; every episode needs
    the same joints (and the same optional features). ``task``: each frame's task text
    (default: the joint sets' sizes); ``fps``: the dataset's rate (default: the first
    episode's). A failure leaves no folder behind."""
    output = Path(output)
    label = label_of(output)
    if not episodes:
        raise RecordingError("a LeRobot dataset needs at least one episode")
    if path_exists(output) or output.is_symlink():
        raise OutputError(f"{label}: exists; a LeRobot dataset is written into a new folder")
    if not output.parent.is_dir():
        raise OutputError(f"{label}: the folder {label_of(output.parent)} does not exist")
    features = _features(episodes[0])
    for episode in episodes[1:]:
        if _features(episode) != features:
            raise RecordingError(
                f"{label_of(episode.source)}: its joints or features differ from "
                f"{label_of(episodes[0].source)}'s; one dataset holds episodes of one setup"
            )
    rate = fps or episode_fps(episodes[0])
    text = task or (
        f"teleoperation: {len(episodes[0].master_names)} master joints -> "
        f"{len(episodes[0].action_names)} commanded joints"
    )
    dataset_class = _lerobot_dataset()
    try:
        dataset = dataset_class.create(
            repo_id, fps=rate, features=features, root=output, use_videos=False
        )
        for episode in episodes:
            t0 = float(episode.time[0])
            for k in range(len(episode)):
                frame: dict[str, Any] = {
                    "action": episode.action[k].astype(np.float32),
                    "observation.state": episode.state[k].astype(np.float32),
                    "observation.master": episode.master[k].astype(np.float32),
                    "observation.time": np.array([episode.time[k] - t0], dtype=np.float32),
                    "task": text,
                }
                if episode.subspace is not None:
                    frame["observation.subspace"] = episode.subspace[k].astype(np.float32)
                if episode.wrist is not None:
                    frame["observation.wrist"] = episode.wrist[k].astype(np.float32)
                dataset.add_frame(frame)
            dataset.save_episode()
        finalize = getattr(dataset, "finalize", None)
        if callable(finalize):
            finalize()
        sessions = [
            {"episode": k, "source": e.source, "frames": len(e), "stats": e.stats}
            for k, e in enumerate(episodes)
        ]
        (output / "meta").mkdir(exist_ok=True)
        (output / "meta" / "retarget_sessions.json").write_text(
            json.dumps(sessions, indent=2) + "\n", encoding="utf-8"
        )
    except BaseException as exc:
        shutil.rmtree(output, ignore_errors=True)
        if isinstance(exc, (RecordingError, OutputError, KeyboardInterrupt)):
            raise
        if isinstance(exc, Exception):
            raise OutputError(
                f"{label}: lerobot refused the dataset: {quote(str(exc), 200)}"
            ) from None
        raise
    return output
