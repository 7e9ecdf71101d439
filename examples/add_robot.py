"""Add your own hand from its URDF alone (tags, fingertips, palm frame from the kinematics),
check it, then drive it from the human recording.

Run: python examples/add_robot.py [--steps N]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import retarget
from retarget.cli.common import format_table
from retarget.io.bundled import demo_recording_path
from retarget.io.recording import read_recording
from retarget.model.adding import draft_robot, write_draft
from retarget.model.analysis import TABLE_HEADER
from retarget.model.check import check_hand

# A two-finger gripper (no tags anywhere): the analysis finds the fingers, the thumb and the signs.
URDF = """<robot name="claw">
  <link name="palm"/>
  <link name="left"/><link name="right"/><link name="left_tip"/><link name="right_tip"/>
  <joint name="spread_joint" type="revolute"><parent link="palm"/><child link="left"/>
    <origin xyz="0 0.02 0.05"/><axis xyz="1 0 0"/><limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="close_joint" type="revolute"><parent link="palm"/><child link="right"/>
    <origin xyz="0 -0.02 0.05"/><axis xyz="1 0 0"/><limit lower="0" upper="1.2" effort="1" velocity="1"/></joint>
  <joint name="lt" type="fixed"><parent link="left"/><child link="left_tip"/><origin xyz="0 0 0.06"/></joint>
  <joint name="rt" type="fixed"><parent link="right"/><child link="right_tip"/><origin xyz="0 0 0.06"/></joint>
</robot>
"""


def main(steps: int | None = None, view: bool = False, registry: Path | None = None) -> None:
    """Register the claw in a (temporary) registry folder and map ``steps`` demo frames to it."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = registry or Path(tmp) / "robots"
        urdf = Path(tmp) / "claw.urdf"
        urdf.write_text(URDF)
        draft = draft_robot(urdf, "claw", registry=folder, force=True)
        print(format_table(draft.analysis.table(), TABLE_HEADER))
        path = write_draft(draft)
        print("check:", check_hand(retarget.load_hand("claw", folder)) or "clean")
        print(f"wrote {path}")
        mapping = retarget.mapping("human", "claw", registry=folder)
        q = read_recording(demo_recording_path()).for_hand(mapping.master)[:steps]
        out = mapping(q)
        print(
            f"claw joints over {len(q)} frames: min {out.min(0).round(3)}, max {out.max(0).round(3)}"
        )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=None)
    main(parser.parse_args().steps)
