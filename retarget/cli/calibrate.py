"""``retarget calibrate``: an operator's origin and delta from recorded or live calibration poses."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from retarget.cli.common import add_command
from retarget.errors import CalibrationError
from retarget.io.files import check_writable, output_target, refuse_overwriting
from retarget.io.limits import label_of
from retarget.model.calibration import POSE_NAMES, calibrate, save_calibration
from retarget.model.registry import load_hand
from retarget.model.subspace import AXES
from retarget.teleop.guided import (
    MAX_COUNTDOWN_S,
    MAX_WINDOW_S,
    calibrate_captures,
    capture_poses,
    default_poses_path,
)
from retarget.teleop.sources.specs import open_source


def register(subparsers: Any) -> None:
    """Add ``calibrate``."""
    p = add_command(
        subparsers,
        "calibrate",
        "compute an operator calibration (origin, delta) from recorded or live poses",
        description=(
            "Compute an operator calibration from calibration poses: "
            + ", ".join(f"{i + 1} = {p}" for i, p in enumerate(POSE_NAMES))
            + ". The origin is the curl_min pose.\n\n"
            "From a file (--poses FILE): a recording CSV with a 'pose' column naming each "
            "row's pose; rows of one pose are averaged.\n\n"
            "Live (--live --source SOURCE): a guided session: for each pose an instruction, a "
            "countdown, then a short window of frames from the source, averaged. Sources as "
            "for 'retarget teleop' (synthetic, replay:FILE, zmq://HOST:PORT, serial:PORT, "
            "keyboard). The averaged poses are saved too (--poses-output, default "
            "NAME.poses.csv beside the output), so the calibration can be recomputed with "
            "--poses."
        ),
    )
    p.add_argument("--hand", default="human", help="the hand being calibrated (default human)")
    p.add_argument("--poses", metavar="FILE", help="the calibration poses (CSV)")
    p.add_argument("--output", required=True, metavar="FILE", help="calibration file (JSON)")
    p.add_argument("--live", action="store_true", help="guided live calibration from --source")
    p.add_argument("--source", help="live source (with --live)")
    p.add_argument("--layout", help="device layout of the source (cyberglove22, graspdb14)")
    p.add_argument("--glove-calibration", metavar="FILE", help="CyberGlove raw-to-angle file")
    p.add_argument("--glove-bits", type=int, default=16, choices=(8, 16), help="serial mode")
    p.add_argument(
        "--glove-stream", action="store_true", help="serial glove streams (S) instead of polls (G)"
    )
    p.add_argument("--countdown", type=int, default=3, help="seconds before each pose window")
    p.add_argument("--window", type=float, default=1.0, help="seconds of frames per pose")
    p.add_argument("--poses-output", metavar="FILE", help="where the captured poses go (CSV)")
    p.add_argument(
        "--wait",
        action="store_true",
        help="wait for Enter before each pose (default: only when stdin is a terminal)",
    )
    p.add_argument("--no-wait", action="store_true", help="never wait for Enter")
    p.add_argument(
        "--force",
        action="store_true",
        help="write an output that is a symbolic link (to its target) or a device / FIFO (into "
        "it); refused otherwise",
    )
    p.set_defaults(run=run)


def _print_result(hand_name: str, where: str, calibration: Any) -> None:
    print(
        f"calibrated {hand_name} from {where}: delta "
        + ", ".join(f"{a} {d:.6g}" for a, d in zip(AXES, calibration.delta))
    )
    zero = [a for a, d in zip(AXES, calibration.delta) if d == 0]
    if zero:
        print(f"note: zero range on {', '.join(zero)}: slaves that use it cannot be driven")


def _forced_target(path: str | Path) -> Path:
    """The file a live calibration writes for ``path`` (a forced link's target)."""
    target, in_place = output_target(path, force=True)
    if in_place:
        raise CalibrationError(
            f"{label_of(path)}: a live calibration writes regular files; give a file path"
        )
    return target


def run(args: argparse.Namespace) -> int:
    """Calibrate (from a file, or live) and write the file."""
    if args.live == bool(args.poses):
        raise CalibrationError(
            "give either --poses FILE (recorded poses) or --live --source SOURCE (guided)"
        )
    if args.live and not args.source:
        raise CalibrationError("--live needs --source SOURCE (e.g. synthetic, zmq://HOST:PORT)")
    if Path(args.output).suffix.lower() != ".json":
        raise CalibrationError(f"{args.output}: a calibration file is JSON; name it *.json")
    replayed = (
        args.source[len("replay:") :] if args.source and args.source.startswith("replay:") else None
    )
    inputs = (args.poses, replayed, args.glove_calibration)
    refuse_overwriting(args.output, *inputs)
    check_writable(args.output, force=args.force)
    poses_output = None
    if args.live:
        if not 0 <= args.countdown <= MAX_COUNTDOWN_S:
            raise CalibrationError(
                f"--countdown {args.countdown}: give 0 to {MAX_COUNTDOWN_S} seconds"
            )
        if not (math.isfinite(args.window) and 0 < args.window <= MAX_WINDOW_S):
            raise CalibrationError(
                f"--window {args.window:g}: give more than 0 and at most {MAX_WINDOW_S:g} seconds"
            )
        poses_output = Path(args.poses_output or default_poses_path(args.output))
        if poses_output.suffix.lower() != ".csv":
            raise CalibrationError(f"{poses_output}: the captured poses are CSV; name it *.csv")
        refuse_overwriting(poses_output, args.output, *inputs)
        check_writable(poses_output, force=args.force)
        # the guided session writes both files itself: hand it the real targets of forced links
        output, poses_output = (_forced_target(p) for p in (args.output, poses_output))
        args.output = str(output)
    hand = load_hand(args.hand, args.registry)
    if not args.live:
        calibration = calibrate(hand, args.poses)
        save_calibration(calibration, args.output, force=args.force)
        _print_result(hand.name, args.poses, calibration)
        print(f"wrote {args.output}")
        return 0

    assert poses_output is not None

    source = open_source(
        args.source,
        hand,
        layout=args.layout,
        glove_calibration=args.glove_calibration,
        bits=args.glove_bits,
        stream=args.glove_stream,
    )
    interactive = args.wait or (sys.stdin.isatty() and not args.no_wait)

    def wait(name: str) -> None:
        input(f"  get into pose {name!r}, then press Enter ")

    captures = capture_poses(
        source,
        hand,
        prompt=lambda line: print(line, flush=True),
        countdown=args.countdown,
        window=args.window,
        wait=wait if interactive else None,
    )
    calibration = calibrate_captures(captures, hand, args.output, poses_output)
    print("captured poses (subspace coordinates with the new calibration):")
    calibrated = hand.with_calibration(calibration)
    for capture in captures:
        t = calibrated.subspace.to_subspace(capture.q)
        print(
            f"  {capture.name:20s} {capture.frames:4d} frames, spread of the window "
            f"{capture.spread:.4f} rad, t = ({t[0]: .3f}, {t[1]: .3f}, {t[2]: .3f})"
        )
    _print_result(hand.name, f"the live source {args.source}", calibration)
    print(f"wrote {args.output} and {poses_output}")
    return 0
