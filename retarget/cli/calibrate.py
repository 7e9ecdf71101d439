"""``retarget calibrate``: an operator's origin and delta from recorded calibration poses."""

from __future__ import annotations

import argparse
from typing import Any

from retarget.calibration import POSE_NAMES
from retarget.cli.common import add_command


def register(subparsers: Any) -> None:
    """Add ``calibrate``."""
    p = add_command(
        subparsers,
        "calibrate",
        "compute an operator calibration (origin, delta) from recorded poses",
        description=(
            "Compute an operator calibration from recorded calibration poses.\n\n"
            "The poses file is a recording CSV with a 'pose' column naming each row's pose: "
            + ", ".join(f"{i + 1} = {p}" for i, p in enumerate(POSE_NAMES))
            + ". Rows of one pose are averaged; the origin is the curl_min pose."
        ),
    )
    p.add_argument("--hand", default="human", help="the hand being calibrated (default human)")
    p.add_argument("--poses", required=True, metavar="FILE", help="the calibration poses (CSV)")
    p.add_argument("--output", required=True, metavar="FILE", help="calibration file (JSON)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Calibrate and write the file."""
    from retarget.api import load_hand
    from retarget.calibration import calibrate, save_calibration
    from retarget.subspace import AXES

    hand = load_hand(args.hand, args.registry)
    calibration = calibrate(hand, args.poses)
    save_calibration(calibration, args.output)
    print(
        f"calibrated {hand.name} from {args.poses}: delta "
        + ", ".join(f"{a} {d:.6g}" for a, d in zip(AXES, calibration.delta))
    )
    zero = [a for a, d in zip(AXES, calibration.delta) if d == 0]
    if zero:
        print(f"note: zero range on {', '.join(zero)}: slaves that use it cannot be driven")
    print(f"wrote {args.output}")
    return 0
