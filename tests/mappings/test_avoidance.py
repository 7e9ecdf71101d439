"""Contacts in the mappings: the measures in the bench rows and in ``retarget map``, the
collision-avoidance post-step (retarget/mappings/avoidance.py), the fingertip IK's
self-collision limit and the pinch terms."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

import retarget
from retarget.bench.quality import QualityInput, quality_row
from retarget.cli.main import main
from retarget.io.bundled import demo_recording_path
from retarget.io.recording import read_recording


def _demo_q(stride: int = 1) -> np.ndarray:
    return read_recording(demo_recording_path()).for_hand(retarget.load_hand("human"))[::stride]


# --------------------------------------------------------------------------- measures
def test_quality_rows_carry_the_contact_columns() -> None:
    data = QualityInput(label="demo", master="human", q=_demo_q())
    row = quality_row(data, "allegro", "subspace")
    assert row.contact == "ok"
    assert row.penetration_mm == pytest.approx(14.7, abs=0.3)
    assert row.penetration_fraction == pytest.approx(0.22, abs=0.01)
    assert row.pinch_frames == 0 and row.pinch_gap_mm is None  # the demo never pinches < 10 mm
    out = row.as_dict()
    assert {"penetration_mm", "penetration_fraction", "pinch_frames", "pinch_gap_mm"} <= set(out)
    bare = quality_row(data, "sdh8", "subspace")
    assert bare.contact == "no collision geometry" and bare.penetration_mm is None


def test_map_prints_the_contact_summary_and_writes_the_csv(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, contacts = tmp_path / "out.csv", tmp_path / "contacts.csv"
    args = ["map", "--from", "human", "--to", "allegro", "--input", str(demo_recording_path())]
    assert main([*args, "--output", str(out), "--contacts", str(contacts)]) == 0
    printed = capsys.readouterr().out
    assert "contacts (allegro): deepest self-penetration 14.68 mm, 21.6% of 679 frames" in printed
    rows = list(csv.reader(contacts.open()))
    assert rows[0][:3] == ["frame", "time", "penetration_mm"] and len(rows) == 680
    assert max(float(r[2]) for r in rows[1:]) == pytest.approx(14.68, abs=0.01)
    assert main([*args, "--output", str(out), "--contacts", str(tmp_path / "c.txt")]) == 2
    assert "the per-frame contacts file is CSV (FILE.csv)" in capsys.readouterr().err
    assert main([*args, "--output", str(out), "--no-contacts"]) == 0
    assert "contacts (" not in capsys.readouterr().out
