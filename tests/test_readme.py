"""The README stays true: the sections error messages cite exist, and it names the bundled
sample files and the examples."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from retarget.io.bundled import bundled_files

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
HEADINGS = {m.group(1).strip() for m in re.finditer(r"^#{2,4} (.+)$", README, re.MULTILINE)}
CITED = re.compile(r"README, '([^']+)'")


def _cited() -> list[tuple[str, str]]:
    out = []
    for path in sorted((ROOT / "retarget").rglob("*.py")):
        for match in CITED.finditer(path.read_text(encoding="utf-8")):
            out.append((str(path.relative_to(ROOT)), match.group(1)))
    return out


def test_messages_cite_sections() -> None:
    assert _cited(), "no message cites a README section (the pattern changed?)"


@pytest.mark.parametrize(("where", "section"), _cited())
def test_every_cited_section_exists(where: str, section: str) -> None:
    assert section in HEADINGS, (
        f"{where} cites README section {section!r}; sections: {sorted(HEADINGS)}"
    )


def test_the_readme_names_the_sample_files_and_the_examples() -> None:
    assert "retarget files" in README
    for item in bundled_files():
        if not item.name.startswith("layout-"):
            assert item.path.name in README, item.path.name
    for example in sorted((ROOT / "examples").glob("*.py")):
        assert f"examples/{example.name}" in README, example.name
