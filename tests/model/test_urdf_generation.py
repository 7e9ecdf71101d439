"""The committed urdf/ (the URDFs, sdh8.xml, README.md) is exactly what scripts/make_urdfs.py
writes, byte for byte.

Tests run against the installed package, so the script and the committed files are found next
to this file in the checkout (``tests/model/`` -> the repository root), not in the package.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "make_urdfs.py"
URDF_DIR = ROOT / "urdf"

pytestmark = pytest.mark.skipif(
    not SCRIPT.is_file(),
    reason=f"{SCRIPT} is not here (a source distribution without scripts/): nothing to compare",
)


def run_generator(*args: str) -> subprocess.CompletedProcess[str]:
    """The generator in a fresh interpreter (it needs only numpy; no network, no retarget)."""
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("generated_urdf")
    result = run_generator("--output-dir", str(out))
    assert result.returncode == 0, result.stderr
    return out


def test_the_generator_writes_the_four_hands_the_sdh8_mjcf_and_the_readme(generated: Path) -> None:
    assert sorted(p.name for p in generated.iterdir()) == [
        "README.md",
        "human_left.urdf",
        "human_right.urdf",
        "sdh.urdf",
        "sdh8.urdf",
        "sdh8.xml",
    ]


def test_every_generated_file_equals_the_committed_one(generated: Path) -> None:
    for path in sorted(generated.iterdir()):
        committed = URDF_DIR / path.name
        assert committed.is_file(), f"urdf/{path.name} is generated but not committed"
        assert path.read_bytes() == committed.read_bytes(), (
            f"urdf/{path.name} is not what scripts/make_urdfs.py writes: "
            "change the script, not the file, and regenerate with python scripts/make_urdfs.py"
        )


def test_every_committed_model_is_produced_by_the_generator(generated: Path) -> None:
    committed = {p.name for pattern in ("*.urdf", "*.xml") for p in URDF_DIR.glob(pattern)}
    produced = {p.name for pattern in ("*.urdf", "*.xml") for p in generated.glob(pattern)}
    assert committed == produced, (
        f"committed but not generated: {sorted(committed - produced)}; "
        f"generated but not committed: {sorted(produced - committed)}"
    )


def test_check_mode_passes_on_the_committed_files() -> None:
    result = run_generator("--check")
    assert result.returncode == 0, result.stderr
    assert "up to date" in result.stdout


def test_check_mode_names_a_changed_a_missing_and_a_stray_file(tmp_path: Path) -> None:
    for path in URDF_DIR.iterdir():
        if path.suffix in (".urdf", ".xml", ".md"):
            shutil.copy(path, tmp_path / path.name)
    (tmp_path / "sdh8.urdf").write_bytes((tmp_path / "sdh8.urdf").read_bytes() + b"\n")
    (tmp_path / "sdh.urdf").unlink()
    (tmp_path / "stray.urdf").write_text("<robot/>\n")
    result = run_generator("--check", "--output-dir", str(tmp_path))
    assert result.returncode == 1
    assert f"differs from the generator's output: {tmp_path / 'sdh8.urdf'}" in result.stderr
    assert f"missing: {tmp_path / 'sdh.urdf'}" in result.stderr
    assert f"not written by scripts/make_urdfs.py: {tmp_path / 'stray.urdf'}" in result.stderr
    assert "human_right.urdf" not in result.stderr
    assert "sdh8.xml" not in result.stderr
    # --check writes nothing
    assert not (tmp_path / "sdh.urdf").exists()


def test_check_mode_names_a_changed_missing_or_stray_mjcf(tmp_path: Path) -> None:
    for path in URDF_DIR.iterdir():
        if path.suffix in (".urdf", ".xml", ".md"):
            shutil.copy(path, tmp_path / path.name)
    (tmp_path / "stray.xml").write_text("<mujoco/>\n")
    mjcf = tmp_path / "sdh8.xml"
    mjcf.write_text(mjcf.read_text().replace('range="0 1.570796"', 'range="0 1.5"'))
    result = run_generator("--check", "--output-dir", str(tmp_path))
    assert result.returncode == 1
    assert f"differs from the generator's output: {mjcf}" in result.stderr
    assert f"not written by scripts/make_urdfs.py: {tmp_path / 'stray.xml'}" in result.stderr
    mjcf.unlink()
    result = run_generator("--check", "--output-dir", str(tmp_path))
    assert f"missing: {mjcf}" in result.stderr


def test_the_generated_mjcf_compiles_in_mujoco(generated: Path) -> None:
    """sdh8.xml is a valid MJCF of the sdh8: its joints in the paper's order, no collisions
    (the generator itself needs only numpy; MuJoCo checks what it wrote)."""
    model = mujoco.MjModel.from_xml_path(str(generated / "sdh8.xml"))
    names = [model.joint(j).name for j in range(model.njnt)]
    assert names == [
        "f0_prox",
        "f0_dist",
        "f1_ad",
        "f1_prox",
        "f1_dist",
        "f2_ad",
        "f2_prox",
        "f2_dist",
    ]
    assert not model.geom_contype.any() and not model.geom_conaffinity.any()
    assert [model.site(s).name for s in range(model.nsite)] == ["f0_tip", "f1_tip", "f2_tip"]
