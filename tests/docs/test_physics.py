"""docs/physics.md: every section the code cites exists, and nothing cites the old notes."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "physics.md"
CITING = ("controller", "server", "tests", "bench", "frontend")
CITATION = re.compile(r"docs/physics\.md((?:[ ,\-]*§\d+(?:\.\d+)?)+)")
SECTION = re.compile(r"§(\d+(?:\.\d+)?)")


def _sections() -> set[str]:
    """Chapters ("## 11. Title") and sections ("### §11.2 Title") of the document."""
    found = set()
    for line in DOC.read_text(encoding="utf-8").splitlines():
        chapter = re.match(r"## (\d+)\. ", line)
        if chapter:
            found.add(chapter.group(1))
        section = re.match(r"### §(\d+\.\d+) ", line)
        if section:
            found.add(section.group(1))
    return found


def _sources() -> list[Path]:
    files = [REPO / "README.md"]
    for top in CITING:
        for path in sorted((REPO / top).rglob("*")):
            if path.suffix in {".py", ".md", ".js", ".html"} and "node_modules" not in path.parts:
                files.append(path)
    return files


def test_every_cited_section_exists() -> None:
    sections = _sections()
    cited: dict[str, list[str]] = {}
    for path in _sources():
        for match in CITATION.finditer(path.read_text(encoding="utf-8", errors="replace")):
            for number in SECTION.findall(match.group(1)):
                cited.setdefault(number, []).append(str(path.relative_to(REPO)))
    assert cited, "no citation of docs/physics.md found"
    missing = {n: where for n, where in cited.items() if n not in sections}
    assert not missing, f"cited sections missing from docs/physics.md: {missing}"


def test_sections_are_numbered_in_order() -> None:
    numbers = [
        tuple(int(p) for p in m.group(1).split("."))
        for m in re.finditer(r"^### §(\d+\.\d+) ", DOC.read_text(encoding="utf-8"), re.M)
    ]
    assert numbers == sorted(numbers) and len(numbers) == len(set(numbers))


def test_no_citation_of_the_unpublished_notes() -> None:
    """The code once cited "NOTES n", a file outside the repository."""
    pattern = re.compile(r"\bNOTES(?: \d+|'s| conventions| \"Defaults\")")
    offenders = [
        str(path.relative_to(REPO))
        for path in _sources()
        if path.suffix == ".py" and pattern.search(path.read_text(encoding="utf-8"))
    ]
    assert not offenders, offenders
