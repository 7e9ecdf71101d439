"""The live loop recorded as a LeRobot dataset (``retarget teleop --record-lerobot DIR``).

The loop never waits for lerobot: during the run the session goes into a crash-safe ROS 2
bag beside the dataset folder, ``DIR.session.mcap`` (:func:`staging_path`; the
:class:`~retarget.teleop.sinks.bag.BagRecordingSink` or, for two hands,
:class:`~retarget.teleop.sinks.pair.PairBagSink`: fsynced chunks every 200 ticks or 0.5 s);
when the run ends the sink closes the bag (with the loop statistics), exports it through
lerobot's own ``LeRobotDataset`` (:func:`retarget.io.lerobot.write_lerobot`: ``action`` the
slave's commands, ``observation.state`` the previous command, ``observation.master`` the
operator's joints, ``observation.subspace`` t, ``observation.wrist`` with an arm, one episode;
the statistics in ``meta/retarget_sessions.json``) and deletes the bag. If the run is killed,
or the export fails, the bag stays: ``retarget export DIR.session.mcap --output DIR`` makes
the dataset from it later (``retarget recover`` first after a kill).

:func:`check_lerobot_output` checks everything before the loop starts: the extra is installed
(without importing it: torch takes seconds), ``DIR`` is new and its folder exists, no bag of
an earlier session waits at the staging path.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from retarget.errors import OutputError
from retarget.io.bags import read_pair_session, read_session, stats_path
from retarget.io.lerobot import EXTRA, episode_from_pair, episode_from_session, write_lerobot
from retarget.io.limits import label_of, path_exists
from retarget.teleop.sinks.bag import BagRecordingSink
from retarget.teleop.sinks.base import Command, Sink
from retarget.teleop.sinks.pair import PairBagSink
from retarget.teleop.sinks.pair_base import PairCommand, PairSink

if TYPE_CHECKING:
    from retarget.arm.follower import ArmFollower
    from retarget.teleop.loop import TeleopLoop

#: the suffix of the bag a session is recorded into before its export (``DIR.session.mcap``)
STAGING_SUFFIX = ".session.mcap"


def staging_path(output: str | Path) -> Path:
    """Where the session waits for its export: ``DIR.session.mcap`` beside ``DIR``."""
    output = Path(output)
    return output.with_name(output.name + STAGING_SUFFIX)


def lerobot_installed() -> bool:
    """Whether lerobot (and torch) can be found, without importing them."""
    return all(importlib.util.find_spec(name) is not None for name in ("lerobot", "torch"))


def check_lerobot_output(output: str | Path, option: str = "--record-lerobot") -> Path:
    """Check a dataset output before anything runs: the extra, a new folder in an existing
    one, no earlier session bag at :func:`staging_path` (it would be overwritten)."""
    output = Path(output)
    label = f"{option} {label_of(output)}"
    if not lerobot_installed():
        raise OutputError(
            f"{label}: writing a LeRobot dataset needs the optional extra {EXTRA!r}: python -m "
            f"pip install 'retarget[{EXTRA}]' (lerobot, torch)"
        )
    if path_exists(output) or output.is_symlink():
        raise OutputError(f"{label}: exists; a LeRobot dataset is written into a new folder")
    if not output.parent.is_dir():
        raise OutputError(f"{label}: the folder {label_of(output.parent)} does not exist")
    staging = staging_path(output)
    if path_exists(staging) or staging.is_symlink():
        raise OutputError(
            f"{label}: {label_of(staging)} exists (a session an earlier run left before its "
            f"export?); make its dataset with: retarget export {label_of(staging)} --output "
            f"{label_of(output)}; or remove it"
        )
    return output


def _export_failed(output: Path, staging: Path, exc: Exception) -> OutputError:
    return OutputError(
        f"{exc}; the session is kept in {label_of(staging)}: retarget export "
        f"{label_of(staging)} --output {label_of(output)}"
    )


def _remove_staging(staging: Path) -> None:
    staging.unlink(missing_ok=True)
    stats_path(staging).unlink(missing_ok=True)


def _export_staged(
    staging: Path, output: Path, episode_of: Callable[[], Any], repo_id: str, task: str
) -> int:
    """Export the closed staging bag (read by ``episode_of``) as the dataset ``output``, then
    remove the bag; returns the episode's frame count. A failure keeps the bag and says how
    to finish it (:func:`_export_failed`)."""
    try:
        episode = episode_of()
        write_lerobot(output, [episode], repo_id=repo_id, task=task)
    except Exception as exc:
        raise _export_failed(output, staging, exc) from None
    _remove_staging(staging)
    return len(episode)


class _StagedDataset:
    """What both LeRobot sinks do around their staging bag (``bag``): export it on closing
    (``_episode`` reads it back), drop it when the run failed before it began, pass its
    warnings on."""

    output: Path
    staging: Path
    task: str
    repo_id: str
    bag: Any
    frames: int

    def _episode(self) -> Any:
        raise NotImplementedError

    def close(self, stats: dict[str, Any] | None = None) -> None:
        """Close the bag, export it through lerobot, delete the bag."""
        self.bag.close(stats)
        self.frames = _export_staged(
            self.staging, self.output, self._episode, self.repo_id, self.task
        )

    def discard(self) -> None:
        """The run failed before it began: no bag, no dataset."""
        self.bag.discard()

    def take_warnings(self) -> list[str]:
        return list(self.bag.take_warnings())


class LeRobotSink(_StagedDataset, Sink):
    """One hand's session as a LeRobot dataset in the new folder ``output`` (module
    docstring). ``joint_names`` / ``master_names`` / ``arm_names``: the slave's, master's and
    arm's joints (``action`` names the arm's first); ``arm``: the follower, for the bag's
    ``/tf``; ``task``: each frame's task text (default: the joint sets' sizes)."""

    saves_stats = True

    def __init__(
        self,
        output: str | Path,
        joint_names: Sequence[str],
        master_names: Sequence[str],
        arm_names: Sequence[str] = (),
        master: str = "",
        slave: str = "",
        task: str = "",
        repo_id: str = "local/retarget",
        arm: ArmFollower | None = None,
    ) -> None:
        self.output = check_lerobot_output(output)
        self.staging = staging_path(self.output)
        self.task = task
        self.repo_id = repo_id
        self.bag = BagRecordingSink(
            self.staging,
            joint_names,
            master_names,
            arm_names=arm_names,
            master=master,
            slave=slave,
            arm=arm,
        )
        self.frames = 0

    def send(self, command: Command) -> None:
        self.bag.send(command)

    def _episode(self) -> Any:
        return episode_from_session(read_session(self.staging))


class PairLeRobotSink(_StagedDataset, PairSink):
    """Both hands' session as one LeRobot dataset (each feature left then right, names
    prefixed ``left/`` and ``right/``: :func:`retarget.io.lerobot.episode_from_pair`).
    ``sides``: the two-hand loop's sides."""

    saves_stats = True

    def __init__(
        self,
        output: str | Path,
        sides: Mapping[str, TeleopLoop],
        task: str = "",
        repo_id: str = "local/retarget",
    ) -> None:
        self.output = check_lerobot_output(output)
        self.staging = staging_path(self.output)
        self.task = task
        self.repo_id = repo_id
        self.bag = PairBagSink(self.staging, sides)
        self.frames = 0

    def send(self, pair: PairCommand) -> None:
        self.bag.send(pair)

    def _episode(self) -> Any:
        return episode_from_pair(read_pair_session(self.staging))
