"""``retarget view`` (live meshcat view of a master-slave pair) and ``retarget render`` (the same
scene as one self-contained HTML file)."""

from __future__ import annotations

import argparse
import textwrap
import time
import webbrowser
from typing import Any

import numpy as np

from retarget.cli.common import add_command
from retarget.errors import InputError
from retarget.mappings import METHODS
from retarget.viewer.bimanual import render_bimanual_html
from retarget.viewer.html import check_output, render_html, write_html
from retarget.viewer.server import MeshcatServer, check_port
from retarget.viewer.session import prepare, prepare_bimanual

_PAIR_HELP = (
    "Both hands stand side by side, the master (orange) on the left, the slave (blue) on the "
    "right, labelled; between them a unit cube whose axes are spread, size and curl shows the "
    "master's subspace pose t (the three numbers the mapping passes on: a wire ball) and the "
    "slave's (a small solid ball), with both t written as numbers below it. The cube spans "
    "the slave's reachable range along each axis, ticked at its ends and middle. With "
    "--input-kind keypoints the tracked keypoints stand beside the master as a skeleton.\n\n"
    "Without --input the bundled demo recording (human, 50 Hz) is played; a master other than "
    "the human is driven by it mapped human -> master with the subspace method. With --arm ur5 the "
    "slave hangs from the UR5's flange and the arm follows the wrist poses (--poses, default "
    "the bundled ones that go with the demo recording).\n\n"
    "Bimanual: --left MASTER:SLAVE --right MASTER:SLAVE (instead of --from/--to) show both "
    "pairs of a two-hand session side by side, each with its labels, cube and t numbers; "
    "--left-input / --right-input give each master's recording (default: the demo)."
)


def wrap(text: str, width: int = 88) -> str:
    """``text``'s paragraphs (blank-line separated) filled to ``width`` columns."""
    return "\n\n".join(textwrap.fill(p, width) for p in text.split("\n\n"))


def _add_pair_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--from", dest="master", metavar="MASTER", help="master hand")
    p.add_argument("--to", dest="slave", metavar="SLAVE", help="slave hand")
    p.add_argument(
        "--left",
        metavar="MASTER:SLAVE",
        help="bimanual: the left pair (with --right; instead of --from/--to), e.g. "
        "human_left:allegro_left",
    )
    p.add_argument("--right", metavar="MASTER:SLAVE", help="bimanual: the right pair")
    p.add_argument(
        "--left-input",
        metavar="REC",
        help="bimanual: the left master's recording (default: the demo)",
    )
    p.add_argument(
        "--right-input",
        metavar="REC",
        help="bimanual: the right master's recording (default: the demo)",
    )
    p.add_argument("--method", default="subspace", help=f"one of: {', '.join(METHODS)}")
    p.add_argument(
        "--input",
        metavar="REC",
        help="recording of the master (.csv/.npz, or a ROS 2 bag .mcap; default: the demo)",
    )
    p.add_argument(
        "--topic",
        metavar="TOPIC",
        help="the bag's JointState topic of the master (default: its only JointState topic)",
    )
    p.add_argument(
        "--input-kind",
        choices=("joints", "keypoints"),
        default="joints",
        help="joints: a recording of MASTER joint values (default); keypoints: an .npz of "
        "tracked keypoints (T, k, 3) [m]: the master (human) is fitted to them, and they are "
        "drawn as a skeleton beside it",
    )
    p.add_argument(
        "--keypoint-layout",
        metavar="LAYOUT",
        help="keypoints: mediapipe (21, default), openxr (26) or mano (21)",
    )
    p.add_argument("--side", choices=("left", "right"), help="keypoints: the tracked hand's side")
    p.add_argument("--calibration", metavar="FILE", help="operator calibration (JSON)")
    p.add_argument("--arm", metavar="ARM", help="an arm (ur5) that carries the slave")
    p.add_argument(
        "--poses",
        metavar="FILE",
        help="wrist poses the arm follows (.csv: time,x,y,z,qx,qy,qz,qw; needs --arm)",
    )


def register(subparsers: Any) -> None:
    """Add ``view`` and ``render``."""
    p = add_command(
        subparsers,
        "view",
        "show a master-slave pair moving in the meshcat viewer (browser)",
        description=wrap(
            "Show a master hand driving a slave hand in the meshcat viewer, live in a browser.\n\n"
            + _PAIR_HELP
            + "\n\nThe recording plays at its own timing (its time column; 50 Hz without one; "
            "--speed scales it), looping, until Ctrl-C, --duration or --loops. The viewer URL is printed; the "
            "server listens on 127.0.0.1 unless --host says otherwise."
        ),
    )
    _add_pair_options(p)
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address the viewer's web server binds to (default 127.0.0.1; 0.0.0.0 = all)",
    )
    p.add_argument(
        "--port", type=int, help="the viewer's web port (default: the first free one from 7000)"
    )
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--loops", type=int, metavar="N", help="stop after playing N times")
    p.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="FACTOR",
        help="playback speed: 2 plays twice as fast as recorded, 0.5 at half speed (default 1)",
    )
    p.add_argument("--open", action="store_true", help="open the viewer URL in a web browser")
    p.add_argument(
        "--show-contacts",
        action="store_true",
        help="colour the slave's links that overlap another of its links (red)",
    )
    p.set_defaults(run=run_view)

    p = add_command(
        subparsers,
        "render",
        "write a master-slave pair's animation as one self-contained HTML file",
        description=wrap(
            "Write the scene of 'retarget view' with an animation of the recording as one "
            "self-contained HTML file (meshcat's static export: no server, no Python needed; "
            "open it in a browser). The animation plays at the recording's timing, looping; "
            "meshcat's controls (top right) pause, seek and change its speed.\n\n" + _PAIR_HELP
        ),
    )
    _add_pair_options(p)
    p.add_argument("--output", required=True, metavar="FILE.html", help="the HTML file to write")
    p.add_argument(
        "--show-contacts",
        action="store_true",
        help="colour the slave's links that overlap another of its links (red), per frame",
    )
    p.set_defaults(run=run_render)


def _bimanual(args: argparse.Namespace) -> bool:
    """True for --left/--right (checked against the one-pair options)."""
    if args.left is None and args.right is None:
        for flag, value in (("--left-input", args.left_input), ("--right-input", args.right_input)):
            if value is not None:
                raise InputError(
                    f"{flag} gives a bimanual pair's recording; add --left and --right"
                )
        if args.master is None or args.slave is None:
            raise InputError(
                "give the pair: --from MASTER --to SLAVE, or both pairs of a bimanual session: "
                "--left MASTER:SLAVE --right MASTER:SLAVE"
            )
        return False
    if args.left is None or args.right is None:
        raise InputError("a bimanual view needs both --left MASTER:SLAVE and --right MASTER:SLAVE")
    for flag, value in (
        ("--from", args.master),
        ("--to", args.slave),
        ("--input", args.input),
        ("--calibration", args.calibration),
        ("--keypoint-layout", args.keypoint_layout),
        ("--side", args.side),
        ("--topic", args.topic),
    ):
        if value is not None:
            raise InputError(
                f"{flag} is for one pair; with --left/--right use --left-input/--right-input"
            )
    if args.input_kind != "joints":
        raise InputError("--input-kind keypoints is for one pair (--from human ...)")
    return True


def _check_args(args: argparse.Namespace) -> None:
    if args.poses and not args.arm:
        raise InputError("--poses gives the wrist poses an arm follows; add --arm ur5")
    if getattr(args, "duration", None) is not None and not args.duration > 0:
        raise InputError(f"--duration must be a positive number of seconds, got {args.duration}")
    if getattr(args, "loops", None) is not None and args.loops < 1:
        raise InputError(f"--loops must be 1 or more, got {args.loops}")
    speed = getattr(args, "speed", 1.0)
    if not (np.isfinite(speed) and speed > 0):
        raise InputError(
            f"--speed must be a positive playback factor (1 = as recorded), got {speed}"
        )
    check_port(getattr(args, "port", None))


def _prepare(args: argparse.Namespace) -> Any:
    return prepare(
        args.master,
        args.slave,
        method=args.method,
        recording=args.input,
        calibration=args.calibration,
        arm=args.arm,
        wrist_poses=args.poses,
        registry=args.registry,
        input_kind=args.input_kind,
        keypoint_layout=args.keypoint_layout,
        side=args.side,
        topic=args.topic,
    )


def describe(frames: Any) -> str:
    """One line: pair, method, frames, duration, source."""
    arm = f" on {frames.arm.name}" if frames.arm is not None else ""
    return (
        f"{frames.master.name} -> {frames.slave.name}{arm} ({frames.mapping.method}): "
        f"{len(frames)} frames, {frames.time[-1] - frames.time[0]:.2f} s from {frames.source}"
    )


def play_live(
    frames: Any,
    host: str,
    port: int | None,
    duration: float | None,
    loops: int | None,
    open_browser: bool = False,
    speed: float = 1.0,
    show_contacts: bool = False,
) -> int:
    """Serve ``frames`` and play them ``speed`` times as fast as recorded until ``duration``
    [s, wall clock] / ``loops`` / Ctrl-C; print the URL and a summary."""
    with MeshcatServer(host=host, port=port) as server:
        viewer = frames.viewer(window=server.window(), show_contacts=show_contacts)
        print(f"viewer: {server.web_url}")
        if host not in ("127.0.0.1", "localhost", "::1"):
            print(
                f"note: the viewer listens on {host}, port {server.port}: other machines open "
                f"http://<this machine's address>:{server.port}/static/"
            )
        for role, names in viewer.skipped.items():
            print(f"note: {role}: {len(names)} visual(s) meshcat cannot draw: {', '.join(names)}")
        if open_browser:
            webbrowser.open(server.web_url, new=2)
        stop = (
            f"stops after {duration:g} s"
            if duration is not None
            else (f"stops after {loops} loop(s)" if loops is not None else "Ctrl-C to stop")
        )
        pace = "the recording's timing" if speed == 1 else f"{speed:g}x the recording's speed"
        print(f"playing at {pace}, looping ({stop})", flush=True)
        start = time.monotonic()
        before = viewer.stats.calls
        shown = 0
        try:
            shown = viewer.play(
                frames.q_master,
                frames.q_slave,
                np.asarray(frames.time, dtype=float) / speed,
                q_arm=frames.q_arm,
                loops=loops,
                duration=duration,
                keypoints=frames.keypoints,
            )
        except KeyboardInterrupt:
            print("stopped")
            shown = viewer.stats.calls - before
        elapsed = time.monotonic() - start
        stats = viewer.stats
        print(
            f"showed {shown} frames in {elapsed:.2f} s; update mean "
            f"{stats.mean_seconds * 1e3:.3f} ms, max {stats.max_seconds * 1e3:.3f} ms, "
            f"{stats.transforms} transforms sent"
        )
    return 0


def _prepare_bimanual(args: argparse.Namespace) -> Any:
    return prepare_bimanual(
        args.left,
        args.right,
        method=args.method,
        left_input=args.left_input,
        right_input=args.right_input,
        arm=args.arm,
        wrist_poses=args.poses,
        registry=args.registry,
    )


def describe_bimanual(frames: Any) -> str:
    """One line per side: pair, method, frames, duration, source."""
    return "\n".join(f"{side}: {describe(f)}" for side, f in frames.sides().items())


def play_live_bimanual(
    frames: Any,
    host: str,
    port: int | None,
    duration: float | None,
    loops: int | None,
    open_browser: bool = False,
    speed: float = 1.0,
    show_contacts: bool = False,
) -> int:
    """Serve both pairs and play them (see :func:`play_live`)."""
    with MeshcatServer(host=host, port=port) as server:
        viewer = frames.viewer(window=server.window(), show_contacts=show_contacts)
        print(f"viewer: {server.web_url}", flush=True)
        if open_browser:
            webbrowser.open(server.web_url, new=2)
        stop = (
            f"stops after {duration:g} s"
            if duration is not None
            else (f"stops after {loops} loop(s)" if loops is not None else "Ctrl-C to stop")
        )
        print(f"playing both pairs, looping ({stop})", flush=True)
        start = time.monotonic()
        left = viewer.pairs["left"].stats  # one update per frame shown, on each side
        before = left.calls
        shown = 0
        try:
            shown = viewer.play(
                frames.side_frames("left"),
                frames.side_frames("right"),
                np.asarray(frames.time, dtype=float) / speed,
                loops=loops,
                duration=duration,
            )
        except KeyboardInterrupt:
            print("stopped")
            shown = left.calls - before
        print(f"showed {shown} frames in {time.monotonic() - start:.2f} s")
    return 0


def run_view(args: argparse.Namespace) -> int:
    """Check the input, start the server, play."""
    _check_args(args)
    bimanual = _bimanual(args)
    frames: Any = _prepare_bimanual(args) if bimanual else _prepare(args)
    print(describe_bimanual(frames) if bimanual else describe(frames))
    play = play_live_bimanual if bimanual else play_live
    return play(
        frames,
        args.host,
        args.port,
        args.duration,
        args.loops,
        args.open,
        speed=args.speed,
        show_contacts=args.show_contacts,
    )


def render_file(frames: Any, output: str, show_contacts: bool = False) -> tuple[str, int]:
    """Write ``frames`` as a self-contained HTML animation to ``output`` (atomically), the
    slave's links in contact coloured per frame with ``show_contacts``; returns (path,
    bytes)."""
    check_output(output)
    viewer = frames.viewer(show_contacts=show_contacts)
    page = render_html(
        viewer,
        frames.q_master,
        frames.q_slave,
        frames.time,
        frames.q_arm,
        keypoints=frames.keypoints,
    )
    path = write_html(output, page)
    return str(path), len(page.encode("utf-8"))


def render_bimanual_file(frames: Any, output: str, show_contacts: bool = False) -> tuple[str, int]:
    """Write both pairs' animation as one HTML file (see :func:`render_file`)."""
    check_output(output)
    viewer = frames.viewer(show_contacts=show_contacts)
    page = render_bimanual_html(
        viewer, frames.side_frames("left"), frames.side_frames("right"), frames.time
    )
    path = write_html(output, page)
    return str(path), len(page.encode("utf-8"))


def run_render(args: argparse.Namespace) -> int:
    """Check the input, render, write atomically."""
    _check_args(args)
    check_output(args.output)
    if _bimanual(args):
        both = _prepare_bimanual(args)
        path, size = render_bimanual_file(both, args.output, show_contacts=args.show_contacts)
        print(describe_bimanual(both))
        print(f"wrote {path} ({size / 1e6:.1f} MB; open it in a browser, no server needed)")
        return 0
    frames = _prepare(args)
    path, size = render_file(frames, args.output, show_contacts=args.show_contacts)
    print(describe(frames))
    print(f"wrote {path} ({size / 1e6:.1f} MB; open it in a browser, no server needed)")
    return 0
