"""Every "docs/design.md §n" reference in the repository names a section that docs/design.md has."""

from __future__ import annotations

import re

from conftest import REPO


def test_design_references_point_to_existing_sections():
    text = (REPO / "docs" / "design.md").read_text(encoding="utf-8")
    sections = {int(m) for m in re.findall(r"^## (\d+)\. ", text, flags=re.MULTILINE)}
    assert sections == set(range(1, len(sections) + 1)) and len(sections) >= 10
    cited: dict[int, list[str]] = {}
    files = [p for p in REPO.rglob("*") if p.suffix in (".py", ".md") and ".venv" not in p.parts]
    for path in files:
        body = path.read_text(encoding="utf-8", errors="replace")
        assert "DESIGN " + "§" not in body, f"{path.relative_to(REPO)} cites the old DESIGN document"
        for ref in re.finditer(r"docs/design\.md (§\d+(?:, §\d+)*)", body):
            for n in re.findall(r"§(\d+)", ref.group(1)):
                cited.setdefault(int(n), []).append(str(path.relative_to(REPO)))
    assert len(cited) >= 7  # most sections are cited from the code
    missing = {n: where for n, where in cited.items() if n not in sections}
    assert missing == {}
