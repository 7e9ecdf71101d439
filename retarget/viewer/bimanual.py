"""Two master-slave pairs in one meshcat scene: a bimanual session's left and right pairs.

World frame as in :mod:`retarget.viewer.pair_viewer` (z up, the default camera toward +x). The
left pair stands at -y (the left of the picture), the right pair at +y, each drawn by its own
:class:`~retarget.viewer.pair_viewer.PairViewer` under its own root
(``/meshcat/retarget/left``, ``/meshcat/retarget/right``) with its own labels, subspace cube
and t numbers, and a title naming the side above it. The camera stands farther back so that
both fit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.errors import ViewerError
from retarget.io.recording import TWO_HANDS
from retarget.progress import progress
from retarget.transforms import translation
from retarget.viewer.html import (
    SceneRecorder,
    Timeline,
    animation_frames,
    hide_numbers,
    legend_html,
)
from retarget.viewer.pair_viewer import ROOT, Layout, PairViewer
from retarget.viewer.playback import play_on_schedule, playback_times
from retarget.viewer.server import MeshcatServer, ServedViewer

if TYPE_CHECKING:
    from retarget.model.hand import Hand

FloatArray = NDArray[np.float64]
SIDES = TWO_HANDS


@dataclass(frozen=True)
class PairSpec:
    """One side of a bimanual scene: its ``master`` and ``slave`` hands, the mapping
    ``method`` shown in the slave's label, and the ``arm`` carrying the slave (or None)."""

    master: Hand
    slave: Hand
    method: str | None = None
    arm: Hand | None = None


@dataclass(frozen=True)
class SideFrame:
    """One side's joint values for one frame: master (n_master,), slave (n_slave,), the
    arm's (n_arm,) with an arm, the master's t (3,) (None: from the master's joints)."""

    q_master: ArrayLike
    q_slave: ArrayLike
    q_arm: ArrayLike | None = None
    t_master: ArrayLike | None = None


def _as_spec(pair: PairSpec | Sequence[Any]) -> PairSpec:
    if isinstance(pair, PairSpec):
        return pair
    items = tuple(pair)
    if len(items) < 2:
        raise ViewerError("a pair is (master, slave[, method[, arm]]) hands")
    return PairSpec(*items)


def _as_frame(frame: SideFrame | Sequence[Any], side: str) -> SideFrame:
    if isinstance(frame, SideFrame):
        return frame
    items = tuple(frame)
    if not 2 <= len(items) <= 4:
        raise ViewerError(
            f"{side} frame: give (q_master, q_slave[, q_arm[, t_master]]), got {len(items)} items"
        )
    return SideFrame(*items)


class BimanualViewer(ServedViewer):
    """The left and the right pair of a bimanual session side by side in one meshcat window;
    call :meth:`update` once per frame with each side's joint values.

    ``left`` / ``right``: a :class:`PairSpec` or a tuple ``(master, slave[, method[, arm]])``.
    ``window``: as for :class:`~retarget.viewer.pair_viewer.PairViewer` (None: in memory,
    e.g. for :func:`render_bimanual_html`). ``show_contacts`` colours each slave's links in
    contact. :attr:`pairs` holds the two :class:`PairViewer` s by side.
    """

    def __init__(
        self,
        left: PairSpec | Sequence[Any],
        right: PairSpec | Sequence[Any],
        window: Any = None,
        show_contacts: bool = False,
        tolerance: float = 1e-9,
    ) -> None:
        specs = {"left": _as_spec(left), "right": _as_spec(right)}
        if window is None:
            window = SceneRecorder()
        self.window = getattr(window, "window", window)
        self.server: MeshcatServer | None = None
        self.tolerance = tolerance
        with_arm = any(spec.arm is not None for spec in specs.values())
        layout = Layout.with_arm() if with_arm else Layout()
        half_width = layout.spacing / 2 + (0.22 if with_arm else 0.17)
        self.camera = (
            (1.55, 0.0, 0.40) if with_arm else (0.98, 0.0, 0.20)
        )  # far enough back for both pairs
        PairViewer.setup_scene(self.window, self.camera)
        self.pairs: dict[str, PairViewer] = {}
        for side, sign in (("left", -1.0), ("right", 1.0)):
            spec = specs[side]
            viewer = PairViewer(
                spec.master,
                spec.slave,
                window=self.window,
                method=spec.method,
                arm=spec.arm,
                layout=layout,
                tolerance=tolerance,
                show_contacts=show_contacts,
                root=f"{ROOT}/{side}",
                offset=(0.0, sign * half_width, 0.0),
                scene_setup=False,
            )
            viewer._text(
                f"{ROOT}/{side}/labels/side",
                f"{side} hand",
                0.16,
                translation((0.0, 0.0, layout.label_height + 0.05)),
            )
            self.pairs[side] = viewer

    @classmethod
    def serve(
        cls,
        left: PairSpec | Sequence[Any],
        right: PairSpec | Sequence[Any],
        host: str = "127.0.0.1",
        port: int | None = None,
        **options: Any,
    ) -> BimanualViewer:
        """Start a meshcat server and a viewer drawing into it (see
        :meth:`PairViewer.serve <retarget.viewer.pair_viewer.PairViewer.serve>`)."""
        return cls._served(host, port, left, right, **options)

    def update(
        self,
        left: SideFrame | Sequence[Any],
        right: SideFrame | Sequence[Any],
    ) -> int:
        """Show one frame: each side a :class:`SideFrame` or ``(q_master, q_slave[, q_arm[,
        t_master]])``. Sends only what changed; returns how many commands were sent."""
        sent = 0
        for side, frame in (("left", left), ("right", right)):
            f = _as_frame(frame, side)
            sent += self.pairs[side].update(f.q_master, f.q_slave, f.q_arm, f.t_master)
        return sent

    def flush(self) -> int:
        """Send the t numbers each pair held back (see :meth:`PairViewer.flush`)."""
        return sum(viewer.flush() for viewer in self.pairs.values())

    def play(
        self,
        left: PairFramesLike,
        right: PairFramesLike,
        times: ArrayLike | None = None,
        loops: int | None = 1,
        duration: float | None = None,
        rate_hz: float = 50.0,
    ) -> int:
        """Play both sides' frames (``(q_master (T, n), q_slave (T, n)[, q_arm (T, n)])`` per
        side, the same T) at ``times`` [s] (default ``rate_hz``), looping ``loops`` times
        (None: until ``duration`` [s] or Ctrl-C); late frames are dropped. Returns the
        number of frames shown."""
        arrays = {
            side: _side_arrays(frames, side) for side, frames in (("left", left), ("right", right))
        }
        count = _common_length(arrays)
        stamps = playback_times(count, times, rate_hz)

        def show(k: int) -> None:
            self.update(*(tuple(None if a is None else a[k] for a in arrays[s]) for s in SIDES))

        shown = play_on_schedule(stamps, loops, duration, show)
        self.flush()
        return shown

    def __repr__(self) -> str:
        names = ", ".join(f"{s}: {v.master.name} -> {v.slave.name}" for s, v in self.pairs.items())
        return f"BimanualViewer({names}, {self.url or 'in memory'})"


PairFramesLike = Sequence[Any]
"""One side's frames: ``(q_master (T, n), q_slave (T, n)[, q_arm (T, n)])``."""


def _side_arrays(frames: PairFramesLike, side: str) -> tuple[FloatArray | None, ...]:
    items = tuple(frames)
    if not 2 <= len(items) <= 3:
        raise ViewerError(
            f"{side} frames: give (q_master (T, n), q_slave (T, n)[, q_arm (T, n)]), "
            f"got {len(items)} items"
        )
    out = tuple(None if a is None else np.atleast_2d(np.asarray(a, dtype=float)) for a in items)
    return out + (None,) * (3 - len(out))


def _common_length(arrays: dict[str, tuple[FloatArray | None, ...]]) -> int:
    lengths = {
        f"{side} {what}": len(a)
        for side, items in arrays.items()
        for what, a in zip(("master", "slave", "arm"), items)
        if a is not None
    }
    if len(set(lengths.values())) != 1:
        raise ViewerError(
            "both sides need one frame each per time: "
            + ", ".join(f"{k} {v}" for k, v in lengths.items())
        )
    return next(iter(lengths.values()))


def render_bimanual_html(
    viewer: BimanualViewer,
    left: PairFramesLike,
    right: PairFramesLike,
    times: ArrayLike | None = None,
    rate_hz: float = 50.0,
    title: str | None = None,
) -> str:
    """The HTML page of both pairs playing their frames (see :meth:`BimanualViewer.play`) at
    ``times`` [s], looping, with each side's t numbers in the legend; ``viewer`` must draw
    into a :class:`~retarget.viewer.html.SceneRecorder`."""
    recorder = viewer.window
    if not isinstance(recorder, SceneRecorder):
        raise ViewerError(
            "render_bimanual_html needs a BimanualViewer drawing into a SceneRecorder"
        )
    arrays = {
        side: _side_arrays(frames, side) for side, frames in (("left", left), ("right", right))
    }
    count = _common_length(arrays)
    keyframes, fps = animation_frames(playback_times(count, times, rate_hz))
    timeline = Timeline(fps)
    contacts: dict[str, list[frozenset[str]]] = {side: [] for side in SIDES}
    for k, keyframe in enumerate(progress(keyframes, "render", unit="frame")):
        transforms: dict[str, FloatArray] = {}
        lines: list[str] = []
        for side in SIDES:
            qm, qs, qa = arrays[side]
            assert qm is not None and qs is not None
            pair = viewer.pairs[side]
            frame = pair.frame(qm[k], qs[k], None if qa is None else qa[k])
            transforms.update(frame.transforms)
            lines += [f"{side:<5}  {line}" for line in pair.numbers(frame.t_master, frame.t_slave)]
            contacts[side].append(pair.contact_links(qs[k]))
        timeline.add(int(keyframe), transforms, lines)
    for side in SIDES:
        pair = viewer.pairs[side]
        ever = frozenset().union(*contacts[side])
        if ever:
            copies = pair.contact_copies(ever)
            links = pair.part_links("slave")
            for keyframe, now in zip(keyframes, contacts[side]):
                shown: dict[str, bool] = {}
                for part, copy in copies.items():
                    shown[part] = links[part] not in now
                    shown[copy] = links[part] in now
                timeline.add(int(keyframe), {}, None, shown)
        hide_numbers(recorder, pair.root)
    legend = "<br>".join(
        f"{side}: {legend_html(viewer.pairs[side], numbers=False)}" for side in SIDES
    )
    legend += '<div id="retarget-numbers"></div>'
    names = " | ".join(f"{v.master.name} -> {v.slave.name}" for v in viewer.pairs.values())
    return timeline.page(recorder, title or f"retarget: {names}", legend, viewer.tolerance)
