"""``retarget bench``: the quick mode runs and writes the tables and JSON with the expected rows;
a missing peer is reported in its row. Behaviour only: no timing is ever asserted."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from retarget.bench import peers, quality
from retarget.bench.inputs import CYBERGLOVE_TO_HUMAN, keypoint_vectors, read_cyberglove
from retarget.bench.report import JSON_NAME, MARKDOWN_NAME
from retarget.bench.run import run_benchmarks
from retarget.errors import RecordingError
from retarget.mappings import METHODS

SPEED_ROWS = (
    "subspace human->sdh8, one frame, m(q)",
    "subspace human->allegro, one frame, m(q)",
    "subspace human->allegro, batch of",
    "fingertip human->sdh8, one frame (mink)",
    "fingertip human->allegro, one frame (mink)",
    "arm following step, ur5+sdh8 (mink)",
    "`retarget list` wall time",
    "import + load pair human->allegro",
    "peak RSS, `retarget demo",
    "peak RSS, process holding fingertip human->allegro",
)
PEER_METHODS = ("dex-retargeting", "dexi-rs", "retarget fingertip", "retarget subspace")


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    """One quick run (peers skipped), shared by the tests below."""
    out = tmp_path_factory.mktemp("bench")
    return run_benchmarks(quick=True, output_dir=out, skip_peers=True), out


def test_quick_mode_writes_markdown_and_json(quick: tuple[dict[str, Any], Path]) -> None:
    result, out = quick
    data = json.loads((out / JSON_NAME).read_text())
    assert data == result
    machine = data["machine"]
    for key in ("cpu", "cores", "python", "date_utc", "blas_note"):
        assert machine[key] not in (None, "")
    for package in ("numpy", "pin", "mink", "mujoco"):
        assert machine["packages"][package]
    text = (out / MARKDOWN_NAME).read_text()
    for heading in ("## Targets", "## Speed", "## Side by side", "## Quality"):
        assert heading in text


def test_quick_mode_has_every_speed_row(quick: tuple[dict[str, Any], Path]) -> None:
    result, out = quick
    names = [r["name"] for r in result["speed"]]
    text = (out / MARKDOWN_NAME).read_text()
    for expected in SPEED_ROWS:
        matching = [n for n in names if n.startswith(expected)]
        assert matching, expected
        assert all(n in text for n in matching)
    for row in result["speed"]:
        assert row["status"] == "ok" or row["status"].startswith(("not available", "failed"))
        if row["status"] == "ok":
            assert row["median_us"] is not None or row["value"] is not None


def test_quick_mode_rows_for_peers_and_quality(quick: tuple[dict[str, Any], Path]) -> None:
    result, _ = quick
    inputs = {r["input"] for r in result["peers"]}
    assert any(i.startswith("demo recording") for i in inputs)
    for label in inputs:
        methods = [r["method"] for r in result["peers"] if r["input"] == label]
        assert [m.split(" 0.")[0].split(" (")[0] for m in methods] == list(PEER_METHODS)
    skipped = [r for r in result["peers"] if r["method"].startswith(("dex-retargeting", "dexi-rs"))]
    assert all(r["status"] == "skipped (--skip-peers)" for r in skipped)
    demo = [r for r in result["quality"] if r["recording"].startswith("demo")]
    pairs = {(r["slave"], r["method"]) for r in demo}
    assert pairs == {(s, m) for s in ("sdh8", "allegro") for m in METHODS}
    subspace = next(r for r in demo if r["slave"] == "allegro" and r["method"] == "subspace")
    assert subspace["status"] == "ok"
    assert subspace["lipschitz"] <= subspace["lipschitz_bound"] + 1e-9
    assert -1 <= subspace["aperture_rho"] <= 1
    assert {t["target"].split(" ")[0] for t in result["targets"]} >= {"subspace", "batch"}


def test_missing_peer_is_reported_in_its_row(monkeypatch: pytest.MonkeyPatch) -> None:
    # None in sys.modules makes the import raise ImportError, as if not installed
    for name in ("dexi_rs", "dex_retargeting", "dex_retargeting.retargeting_config"):
        monkeypatch.setitem(sys.modules, name, None)
    vectors = np.tile(
        [[0.05, 0.07, 0.09], [0.02, 0.02, 0.17], [0.02, 0.0, 0.18], [0.02, -0.02, 0.17]], (3, 1, 1)
    )
    rows, config = peers.peer_rows([("three frames", vectors, None)], repeats=1)
    by_method = {r.method.split(" ")[0]: r for r in rows}
    for peer in ("dex-retargeting", "dexi-rs"):
        assert by_method[peer].status.startswith("not installed: ModuleNotFoundError")
        assert by_method[peer].median_us is None
    assert config["config_source"].startswith("built-in copy")
    from retarget.bench.report import table

    text = table(["method", "status"], [[r.method, r.status] for r in rows])
    assert "dexi-rs 0.4.1 (vector) | not installed" in text


def test_cli_quick_run_and_bad_output_dir(tmp_path: Path) -> None:
    exe = [sys.executable, "-m", "retarget.cli.main", "bench", "--quick", "--skip-peers"]
    out = tmp_path / "results"
    done = subprocess.run(
        [*exe, "--output-dir", str(out)], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr
    assert (out / MARKDOWN_NAME).is_file() and (out / JSON_NAME).is_file()
    assert "subspace one frame" in done.stdout
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    bad = subprocess.run(
        [*exe, "--output-dir", str(blocker)], capture_output=True, text=True, check=False
    )
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines() == [
        f"retarget bench: error: --output-dir {blocker}: exists and is not a folder; give a folder path"
    ]


def test_spearman_with_numpy() -> None:
    assert quality.spearman(np.arange(6.0), np.arange(6.0) ** 3) == pytest.approx(1.0)
    assert quality.spearman(np.arange(6.0), -np.arange(6.0)) == pytest.approx(-1.0)
    np.testing.assert_allclose(quality.rank(np.array([3.0, 1.0, 3.0, 2.0])), [3.5, 1, 3.5, 2])
    assert np.isnan(quality.spearman(np.ones(4), np.arange(4.0)))


def test_keypoint_hand_frame_convention() -> None:
    # a flat right hand: wrist at 0, middle MCP straight ahead (+Y), index MCP toward -X
    kp = np.zeros((1, 21, 3))
    kp[0, 9] = [0.0, 0.1, 0.0]
    kp[0, 5] = [-0.02, 0.09, 0.0]
    kp[0, 8] = [-0.02, 0.18, 0.0]  # index tip
    v = keypoint_vectors(kp, ["index"])[0, 0]
    assert v[2] > 0.15 and v[1] > 0  # toward the fingers (+z) and the thumb side (+y)


def test_cyberglove_mapping_covers_every_human_joint(tmp_path: Path) -> None:
    from retarget.api import load_hand

    assert set(CYBERGLOVE_TO_HUMAN) == set(load_hand("human").joint_names)
    bad = tmp_path / "glove.txt"
    bad.write_text("2014 11 28 8 42 28.0 1 0.1 0.2\n")
    with pytest.raises(RecordingError, match=r"expected 30 columns per line .* got 9"):
        read_cyberglove(bad)
