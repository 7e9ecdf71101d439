"""``retarget list``, ``show``, ``add`` and ``import-xml``: the registry from the command line."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover
    pass

import numpy as np

from retarget.cli.common import add_command, format_table
from retarget.mappings.factory import mapping
from retarget.model.registry import list_hands, load_hand
from retarget.model.subspace import AXES
from retarget.model.xml_import import import_xml


def register(subparsers: Any) -> None:
    """Add the registry subcommands."""
    p = add_command(subparsers, "list", "list the registered hands (name, DOF, source, tags)")
    p.set_defaults(run=run_list)

    p = add_command(subparsers, "show", "show one hand: joints, tags, limits, origin, A, delta")
    p.add_argument("name", help="a registered hand name")
    p.add_argument("--json", action="store_true", help="print one JSON object instead")
    p.add_argument("--calibration", metavar="FILE", help="an operator calibration for this hand")
    p.set_defaults(run=run_show)

    p = add_command(
        subparsers,
        "show-table",
        "show the joint-mapping table a pair uses, and where from",
        description=(
            "The table the joint method uses for MASTER -> SLAVE: a hand-written "
            "MASTER__SLAVE.toml from the registry folders' joint_maps/ (or --table), else one "
            "generated from the joints' roles (the identity for the same joints). Each row: "
            "slave joint = sign * scale * master joint + offset."
        ),
    )
    p.add_argument("master", help="the master hand")
    p.add_argument("slave", help="the slave hand")
    p.add_argument("--table", metavar="PATH", help="a table file instead of the lookup")
    p.set_defaults(run=run_show_table)

    p = add_command(
        subparsers,
        "import-xml",
        "import a hand model in the paper authors' XML format into a descriptor",
    )
    p.add_argument("xml", help="the XML hand-model file")
    p.add_argument(
        "--urdf",
        help="the hand's URDF; without it, a joints-only URDF is generated from the XML's limits",
    )
    p.add_argument("--name", help="the hand's name (default: the XML's Name attribute)")
    p.add_argument(
        "--degrees",
        action="store_true",
        help="the XML's origin and limits are in degrees (converted to radians)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing hand of that name")
    p.set_defaults(run=run_import_xml)


def run_list(args: argparse.Namespace) -> int:
    """Print the table of hands."""
    hands = list_hands(args.registry)
    rows = [[h.name, str(h.dof), h.kind, h.side, _short_source(h.source), h.tags] for h in hands]
    print(format_table(rows, ["name", "dof", "kind", "side", "model [root link]", "tags"]))
    return 0


def _short_source(source: str) -> str:
    """The model's file name (its package form's last part) and root link, at most 30
    characters (``retarget show NAME`` gives the whole reference)."""
    ref, _, root = source.partition(" [")
    name = ref.replace("\\", "/").rsplit("/", 1)[-1].rsplit(":", 1)[-1]
    text = f"{name} [{root}" if root else name
    return text if len(text) <= 30 else text[:29] + "…"


def _show_json(hand: Any) -> dict[str, Any]:
    return {
        "name": hand.name,
        "description": hand.descriptor.description,
        "kind": hand.kind,
        "side": hand.side,
        "urdf": str(hand.source.path),
        "root_link": hand.descriptor.root_link,
        "joint_names": list(hand.joint_names),
        "tags": list(hand.tags),
        "lower": hand.lower.tolist(),
        "upper": hand.upper.tolist(),
        "origin": hand.origin.tolist(),
        "A": hand.projection.tolist(),
        "delta": hand.delta.tolist(),
        "delta_star": hand.subspace.delta_star.tolist(),
        "axes": list(AXES),
        "frames": {"palm": hand.palm_frame, "fingertips": dict(hand.fingertip_frames)},
        "mimic": [
            {"joint": m.name, "leader": m.leader, "multiplier": m.multiplier, "offset": m.offset}
            for m in hand.source.mimic
        ],
        "calibrated": hand.calibration is not None,
    }


def run_show(args: argparse.Namespace) -> int:
    """Print one hand."""
    hand = load_hand(args.name, args.registry, calibration=args.calibration)
    if args.json:
        print(json.dumps(_show_json(hand), indent=2))
        return 0
    print(f"{hand.name}: {hand.descriptor.description}")
    print(
        f"  urdf: {hand.source.path}"
        + (f" [root {hand.descriptor.root_link}]" if hand.descriptor.root_link else "")
    )
    print(
        f"  kind: {hand.kind}, side: {hand.side}, {hand.n} actuated joints"
        + (
            f", mimic: {', '.join(m.name + '<-' + m.leader for m in hand.source.mimic)}"
            if hand.source.mimic
            else ""
        )
    )
    rows = []
    for info, a_row in zip(hand.joints(), hand.projection):
        rows.append(
            [
                info.name,
                info.tag,
                info.kind,
                f"{info.lower:.4f}",
                f"{info.upper:.4f}",
                f"{info.origin:.4f}",
                *(f"{v:+.4f}" for v in a_row),
            ]
        )
    print(format_table(rows, ["joint", "tag", "type", "lower", "upper", "origin", *AXES]))
    print(
        "  delta: "
        + ", ".join(f"{a} {d:.6g}" for a, d in zip(AXES, hand.delta))
        + (
            "  (calibrated)"
            if hand.calibration is not None
            else f"  (from {hand.descriptor.delta.source})"
        )
    )
    print(
        f"  palm frame: {hand.palm_frame}; fingertips: "
        + ", ".join(f"{k}={v}" for k, v in hand.fingertip_frames.items())
    )
    return 0


def run_show_table(args: argparse.Namespace) -> int:
    """Print the joint table of a pair and where it came from."""
    options = {"table_registry": args.registry}
    if args.table is not None:
        options["table"] = args.table
    m = mapping(args.master, args.slave, method="joint", registry=args.registry, **options)
    table = m.table  # type: ignore[attr-defined]
    where = str(table.source) if table.source is not None else "generated (no table file)"
    print(f"{m.master.name} -> {m.slave.name}: {where}")
    if table.description:
        print(f"  {table.description}")
    rows = [
        [e.slave, e.master, f"{e.sign:+g}", f"{e.scale:.4g}", f"{e.offset:+.4f}"]
        for e in table.entries
    ]
    print(format_table(rows, ["slave joint", "master joint", "sign", "scale", "offset"]))
    left = [j for j in m.slave.joint_names if j not in {e.slave for e in table.entries}]
    if left:
        print(f"  held at the slave's origin: {', '.join(left)}")
    return 0


def run_import_xml(args: argparse.Namespace) -> int:
    """Import an XML hand model."""
    notes: list[str] = []
    path = import_xml(
        args.xml,
        urdf=args.urdf,
        name=args.name,
        degrees=args.degrees,
        registry=args.registry,
        force=args.force,
        notes=notes,
    )
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    hand = load_hand(path.stem, [path.parent, *(args.registry or [])])
    explicit = " (A from the file: joints on several axes)" if hand.descriptor.projection else ""
    print(f"imported hand {hand.name!r} ({hand.n} joints; {hand.tags_summary()}){explicit}: {path}")
    print("  delta: " + ", ".join(f"{a} {d:.6g}" for a, d in zip(AXES, np.asarray(hand.delta))))
    return 0
