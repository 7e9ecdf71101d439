"""``retarget files``: the sample files that ship with the package, with their paths."""

from __future__ import annotations

import argparse
from typing import Any

from retarget.cli.common import add_command, format_table
from retarget.errors import InputError, choice_list
from retarget.io.bundled import bundled_files


def register(subparsers: Any) -> None:
    """Add the ``files`` subcommand."""
    p = add_command(
        subparsers,
        "files",
        "list the bundled sample files (demo recording, poses, keypoints, ...) and their paths",
    )
    p.add_argument("--path", metavar="NAME", help="print only this file's path (for scripts)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Print the table, or one path."""
    files = bundled_files()
    if args.path is not None:
        for item in files:
            if item.name == args.path:
                print(item.path)
                return 0
        raise InputError(
            f"no bundled file {args.path!r}; names: {choice_list([f.name for f in files])}"
        )
    print(format_table([[f.name, str(f.path), f.what] for f in files], ["name", "path", "what"]))
    return 0
