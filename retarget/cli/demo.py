"""``retarget demo``: the main job: the bundled human recording mapped onto every hand."""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from retarget.cli.common import add_command, format_table
from retarget.mappings import METHODS


def register(subparsers: Any) -> None:
    """Add ``demo``."""
    p = add_command(
        subparsers,
        "demo",
        "map the bundled human recording onto every registered hand and summarise",
        description=(
            "Map the bundled human recording (calibration poses, power grasp, pinch, spread) "
            "onto every registered hand and print a per-hand summary: frames, time per frame, "
            "clamped values, and the range of the slave's subspace coordinates t."
        ),
    )
    p.add_argument("--from", dest="master", default="human", help="master hand (default human)")
    p.add_argument("--method", default="subspace", help=f"one of: {', '.join(METHODS)}")
    p.add_argument("--input", help="a recording of the master instead of the bundled one")
    p.add_argument("--calibration", metavar="FILE", help="operator calibration for the master")
    p.set_defaults(run=run)


def demo_recording_path() -> str:
    """The bundled demo recording (CSV)."""
    from retarget.resources import data_dir

    return str(data_dir() / "demo_human.csv")


def run(args: argparse.Namespace) -> int:
    """Map and print the summary table."""
    from retarget.api import list_hands, load_hand, mapping
    from retarget.recording import read_recording
    from retarget.subspace import AXES

    master = load_hand(args.master, args.registry, calibration=args.calibration)
    recording = read_recording(args.input or demo_recording_path())
    q = recording.for_hand(master)
    t_master = master.subspace.to_subspace(q)
    print(f"{args.master}: {len(recording)} frames from {recording.source}")
    print(
        "master t range: "
        + ", ".join(
            f"{a} [{lo:+.3f}, {hi:+.3f}]"
            for a, lo, hi in zip(AXES, t_master.min(0), t_master.max(0))
        )
    )
    rows = []
    for summary in list_hands(args.registry):
        if summary.kind != "hand" or summary.name == master.name:
            continue
        m = mapping(master, summary.name, method=args.method, registry=args.registry)
        start = time.perf_counter()
        result = m.map(q)
        elapsed = time.perf_counter() - start
        t = m.slave.subspace.to_subspace(result.q)
        used = m.slave.subspace.used_axes
        ranges = ", ".join(
            f"{a[:2]} [{lo:+.2f},{hi:+.2f}]" if u else f"{a[:2]} -"
            for a, lo, hi, u in zip(AXES, t.min(0), t.max(0), used)
        )
        rows.append(
            [
                summary.name,
                str(m.slave.n),
                str(len(result.q)),
                f"{elapsed / len(result.q) * 1e6:.2f}",
                str(result.clamped),
                ranges,
            ]
        )
    print(format_table(rows, ["hand", "dof", "frames", "us/frame", "clamps", "t range"]))
    if np.all([r[4] == "0" for r in rows]):
        print("no joint value needed clamping")
    return 0
