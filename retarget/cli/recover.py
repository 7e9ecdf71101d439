"""``retarget recover``: finish a recording that a crash or ``kill -9`` left unfinished."""

from __future__ import annotations

import argparse
from typing import Any

from retarget.cli.common import add_command
from retarget.io.bags import is_bag, recover_bag
from retarget.io.recorder import recover_recording


def register(subparsers: Any) -> None:
    """Add ``recover``."""
    p = add_command(
        subparsers,
        "recover",
        "finish a recording a crash left unfinished (FILE.npz from its journal)",
        description=(
            "Finish a recording of the live loop that a crash or kill -9 left unfinished.\n\n"
            "FILE.npz: while recording, the frames go to the journal FILE.npz.journal.csv; "
            "they are written to FILE.npz (a cut-off last line dropped) and the journal is "
            "removed. When FILE.npz exists too, --force replaces it with the journal's frames. "
            "FILE.csv: a cut-off last line is removed. FILE.mcap (a ROS 2 bag): every whole "
            "message is written again with the summary and indexes that the killed recorder "
            "did not write, so that every reader takes it. A complete recording is left as it "
            "is. "
            "Readers (retarget map, replay sources) already read an unfinished FILE.npz from "
            "its journal, with a note."
        ),
    )
    p.add_argument(
        "file", metavar="FILE", help="the recording (.npz, its .journal.csv, .csv or .mcap)"
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an existing FILE.npz with its journal's frames; write through a "
        "symbolic link",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Recover the recording and say what was done."""
    if is_bag(args.file):
        print(recover_bag(args.file, force=args.force).describe())
    else:
        print(recover_recording(args.file, force=args.force).describe())
    return 0
