"""``retarget map``: map a recording of master joint values onto a slave hand."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from retarget.cli.common import add_command
from retarget.mappings import METHODS


def register(subparsers: Any) -> None:
    """Add ``map``."""
    p = add_command(
        subparsers,
        "map",
        "map a recording from a master hand onto a slave hand",
        description=(
            "Map a recording from a master hand onto a slave hand.\n\n"
            "Recordings are CSV with a header row of joint names (an optional leading 'time' "
            "column is carried through) or .npz (arrays q, joint_names, optional time); "
            "radians (metres for prismatic joints). The output format follows its extension."
        ),
    )
    p.add_argument("--from", dest="master", required=True, metavar="MASTER", help="master hand")
    p.add_argument("--to", dest="slave", required=True, metavar="SLAVE", help="slave hand")
    p.add_argument("--input", required=True, metavar="IN", help="recording (.csv or .npz)")
    p.add_argument("--output", required=True, metavar="OUT", help="output (.csv or .npz)")
    p.add_argument("--method", default="subspace", help=f"one of: {', '.join(METHODS)}")
    p.add_argument("--calibration", metavar="FILE", help="operator calibration (JSON)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Map the recording and write the output atomically."""
    from retarget.api import mapping
    from retarget.errors import RecordingError
    from retarget.recording import FORMATS, Recording, read_recording, write_recording

    output = Path(args.output)
    if output.suffix.lower() not in FORMATS:
        raise RecordingError(
            f"{output}: unknown output format {output.suffix or '(no extension)'!r}; "
            f"accepted: {', '.join(FORMATS)}"
        )
    m = mapping(
        args.master,
        args.slave,
        method=args.method,
        calibration=args.calibration,
        registry=args.registry,
    )
    recording = read_recording(args.input)
    q = recording.for_hand(m.master)
    start = time.perf_counter()
    result = m.map(q)
    elapsed = time.perf_counter() - start
    write_recording(
        output, Recording(q=result.q, joint_names=m.slave.joint_names, time=recording.time)
    )
    frames = len(recording)
    print(
        f"mapped {frames} frames {m.master.name} -> {m.slave.name} ({m.method}) in "
        f"{elapsed * 1e3:.3f} ms ({elapsed / max(frames, 1) * 1e6:.3f} us/frame)"
    )
    print(f"clamped {result.clamped} joint values in {result.clamped_frames} frames")
    if result.residual is not None and result.residual.size:
        print(f"residual: mean {result.residual.mean():.6g}, max {result.residual.max():.6g}")
    print(f"wrote {output}")
    return 0
