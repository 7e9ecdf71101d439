"""``retarget add`` and ``check``: a hand from its URDF or MJCF, worked out from the kinematics,
and a descriptor checked against them."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from retarget.cli.common import add_command, format_table, key_values
from retarget.errors import RegistryError
from retarget.model.adding import add_mirror, draft_robot, write_draft
from retarget.model.analysis import TABLE_HEADER, HandAnalysis, analyse_source
from retarget.model.check import check_hand
from retarget.model.drafting import FrameOverride
from retarget.model.registry import load_hand
from retarget.model.subspace import TAGS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def register(subparsers: Any) -> None:
    """Add the ``add`` and ``check`` subcommands."""
    p = add_command(
        subparsers,
        "add",
        "add a hand from its URDF or MJCF: fingers, tips, palm frame and tags from the kinematics",
        description=(
            "Add a hand from its URDF or MJCF file. Fingers, fingertips (at the tip of the "
            "distal link's geometry), the palm frame (by the hand frame convention), the side, "
            "every joint's tag and sign, and the origin are worked out from the kinematics; the "
            "table behind the tags is printed (and kept as comments in the descriptor). "
            "Anything given by hand overrides the analysis. The descriptor is written into "
            "--registry DIR, else the first RETARGET_REGISTRY folder, else the per-user folder; "
            "never into the installed package.\n\n"
            "examples:\n"
            "  retarget add my_hand.urdf --name my_hand\n"
            "  retarget add robot.urdf --root r_gripper_palm_link --name pr2_gripper --dry-run\n"
            "  retarget add hand.xml --tag 'hand_*_virtual_*=none' --palm palm_link "
            "--palm-rpy 0 0 1.5708\n"
            "  retarget add --mirror-of sdh --name sdh_left"
        ),
    )
    p.add_argument("model", nargs="?", help="the hand's URDF or MJCF (MuJoCo XML) file")
    p.add_argument(
        "--mirror-of",
        metavar="HAND",
        help="instead of a model: add --name as the mirror image of a registered hand (a left "
        "hand from a right one)",
    )
    p.add_argument("--name", help="the new hand's name (default: the file's stem)")
    p.add_argument("--root", metavar="LINK", help="root link of the hand inside a larger robot")
    p.add_argument(
        "--tag",
        action="append",
        default=[],
        metavar="JOINT=TAG",
        help=f"override a joint's tag; JOINT may be a glob pattern; tags: {', '.join(TAGS)}",
    )
    p.add_argument(
        "--tags-from",
        metavar="FILE",
        help="a TOML file of JOINT_OR_PATTERN = TAG lines (top level or in [joints])",
    )
    p.add_argument(
        "--origin",
        action="append",
        default=[],
        metavar="JOINT=VALUE",
        help="origin value (rad or m) of a joint; the others come from the analysis",
    )
    p.add_argument(
        "--palm",
        metavar="FRAME",
        help="the palm frame: an existing frame, or with --palm-xyz / --palm-rpy the parent link",
    )
    p.add_argument("--palm-xyz", nargs=3, type=float, metavar=("X", "Y", "Z"), help="[m]")
    p.add_argument("--palm-rpy", nargs=3, type=float, metavar=("R", "P", "Y"), help="[rad]")
    p.add_argument(
        "--tip",
        action="append",
        default=[],
        metavar="FINGER=FRAME",
        help="a fingertip frame (an existing frame); repeatable",
    )
    p.add_argument(
        "--fingertip-map",
        action="append",
        default=[],
        metavar="HUMAN=TIP",
        help="human finger (thumb, index, middle, ring, pinkie) -> fingertip key; repeatable",
    )
    p.add_argument(
        "--mount-xyz",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="arm flange -> root link [m]",
    )
    p.add_argument("--mount-rpy", nargs=3, type=float, metavar=("R", "P", "Y"), help="[rad]")
    p.add_argument("--side", choices=("right", "left", "none"), help="override the side")
    p.add_argument("--description", default="")
    p.add_argument("--dry-run", action="store_true", help="print the descriptor, write nothing")
    p.add_argument("--force", action="store_true", help="replace an existing hand of that name")
    p.set_defaults(run=run_add)

    p = add_command(
        subparsers,
        "check",
        "check a hand's descriptor against its kinematics (signs, palm frame, tips, meshes)",
    )
    p.add_argument("name", help="a registered hand name")
    p.add_argument("--table", action="store_true", help="also print the analysis table")
    p.set_defaults(run=run_check)


def _tags_file(path: str) -> list[tuple[str, str]]:
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RegistryError(f"--tags-from {path}: file not found") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise RegistryError(f"--tags-from {path}: not a TOML file of JOINT = TAG: {exc}") from None
    table = data.get("joints", data)
    bad = [k for k, v in table.items() if not isinstance(v, str)]
    if bad:
        raise RegistryError(
            f'--tags-from {path}: {bad[0]!r} is not JOINT = "TAG" (expected a string tag)'
        )
    return list(table.items())


def run_add(args: argparse.Namespace) -> int:
    """Work out, print and write a descriptor for a new hand."""
    if args.mirror_of is not None:
        if args.model is not None or not args.name:
            raise RegistryError("--mirror-of HAND takes --name NEW and no model file")
        path = add_mirror(
            args.name,
            args.mirror_of,
            description=args.description,
            registry=args.registry,
            force=args.force,
        )
        print(f"added hand {args.name!r} (mirror image of {args.mirror_of!r}): {path}")
        return 0
    if args.model is None:
        raise RegistryError("give the hand's URDF or MJCF file (or --mirror-of HAND --name NEW)")
    origin: dict[str, float] = {}
    for key, value in key_values(args.origin, "--origin").items():
        try:
            origin[key] = float(value)
        except ValueError:
            raise RegistryError(f"--origin {key}={value}: not a number") from None
        if not np.isfinite(origin[key]):
            raise RegistryError(f"--origin {key}={value}: not a finite number")
    tags = (_tags_file(args.tags_from) if args.tags_from else []) + list(
        key_values(args.tag, "--tag").items()
    )
    palm: FrameOverride | None = None
    if args.palm_xyz is not None or args.palm_rpy is not None:
        if not args.palm:
            raise RegistryError("--palm-xyz / --palm-rpy need --palm LINK (the parent link)")
        palm = FrameOverride(
            args.palm, tuple(args.palm_xyz or (0, 0, 0)), tuple(args.palm_rpy or (0, 0, 0))
        )
    elif args.palm:
        palm = FrameOverride(args.palm)
    draft = draft_robot(
        args.model,
        args.name,
        tags,
        root_link=args.root,
        side=args.side,
        description=args.description,
        origin=origin,
        palm=palm,
        fingertips=key_values(args.tip, "--tip"),
        fingertip_map=key_values(args.fingertip_map, "--fingertip-map"),
        mount_xyz=tuple(args.mount_xyz) if args.mount_xyz else None,
        mount_rpy=tuple(args.mount_rpy) if args.mount_rpy else None,
        registry=args.registry,
        force=args.force,
    )
    if args.dry_run:
        print(draft.text, end="")
    else:
        _print_analysis(draft.analysis)
    for warning in draft.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if not args.dry_run:
        path = write_draft(draft)
        print(f"added hand {draft.descriptor.name!r}: {path}")
    return 0


def _print_analysis(analysis: HandAnalysis) -> None:
    print(
        f"{analysis.label}: palm on {analysis.palm_link!r} (xyz {list(round(v, 4) for v in analysis.palm_xyz)}, "
        f"rpy {list(round(v, 4) for v in analysis.palm_rpy)}), side {analysis.side}; fingers: "
        + ", ".join(f"{f.name} ({f.tip_link})" for f in analysis.fingers)
    )
    print(format_table(analysis.table(), TABLE_HEADER))


def run_check(args: argparse.Namespace) -> int:
    """Check one hand; exit 1 when there is anything to report."""
    hand = load_hand(args.name, args.registry)
    origin = dict(zip(hand.joint_names, (float(v) for v in hand.origin)))
    analysis = analyse_source(hand.source, hand.name, origin=origin)
    if args.table:
        _print_analysis(analysis)
    warnings = check_hand(hand, analysis)
    for warning in warnings:
        print(f"warning: {warning}")
    if not warnings:
        print(
            f"{hand.name}: clean (tag signs, palm frame, fingertips and meshes agree with the kinematics)"
        )
    return 1 if warnings else 0
