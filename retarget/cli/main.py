"""The ``retarget`` command: one subcommand per module in :mod:`retarget.cli`.

Every :class:`~retarget.errors.RetargetError` becomes one line on stderr and exit code 2; so do
argument errors (argparse's own convention).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from retarget.errors import RetargetError

# (subcommand module, in the order `retarget --help` lists them)
COMMAND_MODULES: tuple[str, ...] = (
    "retarget.cli.hands",
    "retarget.cli.map",
    "retarget.cli.calibrate",
    "retarget.cli.demo",
    "retarget.cli.follow",
    "retarget.cli.teleop",
    "retarget.cli.view",
    "retarget.cli.bench",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="retarget",
        description=(
            "Retarget hand poses between any two registered hands, human or robot, through the "
            "teleoperation subspace (spread, size, curl)."
        ),
    )
    from retarget import __version__

    parser.add_argument("--version", action="version", version=f"retarget {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in COMMAND_MODULES:
        importlib.import_module(module).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code: int = args.run(args)
    except RetargetError as exc:
        print(f"retarget {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `retarget show x | head`: the reader left, nothing to report
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # a file the OS refused that no module turned into a RetargetError
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"retarget {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"retarget {args.command}: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
