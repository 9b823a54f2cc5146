"""The documentation stands alone: every relative link in README.md and docs/*.md resolves.

A link ``](path)`` or ``](path#anchor)`` must name an existing file of the repository (relative to
the Markdown file that holds it); an anchor into a .md file must be the GitHub-style slug of one
of its headings (lower case, punctuation other than ``-`` and ``_`` removed, spaces to ``-``,
repeated headings suffixed ``-1``, ``-2``, …). No source, documentation or configuration file may
point to material outside the repository.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md")])

# Built from pieces so that this file does not contain the strings it forbids.
FORBIDDEN = ("FORMUL" + "ATION", ".." + "/sha" + "red")
SKIP_DIRS = {"__pycache__", "build", "dist", "runs", "out", "node_modules"}

LINK = re.compile(r"\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^ {0,3}(#{1,6})\s+(.*?)\s*#*\s*$")
FENCE = re.compile(r"^ {0,3}(```|~~~)")


def _outside_fences(text: str):
    """Yield the lines of a Markdown text that are not inside fenced code blocks."""
    fenced = False
    for line in text.splitlines():
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield line


def slug(heading: str) -> str:
    """GitHub's anchor for a heading text (without the duplicate suffix)."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)   # [text](url) → text
    text = text.strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)                      # \w is Unicode-aware
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """All heading anchors of a Markdown file, duplicates numbered as GitHub numbers them."""
    seen: dict[str, int] = {}
    out = set()
    for line in _outside_fences(path.read_text(encoding="utf-8")):
        m = HEADING.match(line)
        if not m:
            continue
        base = slug(m.group(2))
        count = seen.get(base, 0)
        seen[base] = count + 1
        out.add(base if count == 0 else f"{base}-{count}")
    return out


def links(path: Path) -> list[tuple[int, str]]:
    """(line number, target) of every link outside fenced code blocks."""
    found = []
    fenced = False
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if fenced:
            continue
        line = re.sub(r"`[^`]*`", "", line)                       # code spans are not links
        found.extend((number, m.group(1)) for m in LINK.finditer(line))
    return found


def _relative(target: str) -> bool:
    return not re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target)  # http:, https:, mailto:, …


def test_slug_matches_github_rules():
    assert slug("10. The problem the product solves") == "10-the-problem-the-product-solves"
    assert slug("Presets and Bryson's rule") == "presets-and-brysons-rule"
    assert slug("Synthesis (issue 3)") == "synthesis-issue-3"
    assert slug("The robustness-performance trade-off") == "the-robustness-performance-trade-off"


def test_docs_exist():
    assert (ROOT / "docs" / "formulation.md").is_file()
    assert len(DOCS) >= 2


def broken_links(doc: Path, root: Path = ROOT) -> list[str]:
    """'file:line: target (why)' for each relative link of ``doc`` that does not resolve."""
    broken = []
    for number, target in links(doc):
        if not _relative(target):
            continue
        file_part, _, anchor = target.partition("#")
        dest = doc if not file_part else (doc.parent / file_part).resolve()
        where = f"{doc.relative_to(root)}:{number}: {target}"
        if not dest.exists():
            broken.append(f"{where} (no file {file_part})")
            continue
        try:
            dest.relative_to(root)
        except ValueError:
            broken.append(f"{where} (outside the repository)")
            continue
        if anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{where} (no heading with anchor #{anchor} in {dest.name})")
    return broken


def test_checker_finds_broken_links(tmp_path):
    repo = tmp_path / "repo"
    (repo / "docs").mkdir(parents=True)
    (repo / "docs" / "a.md").write_text("# A\n\n## 2. Two words\n\n## Twice\n\n## Twice\n",
                                            encoding="utf-8")
    doc = repo / "README.md"
    doc.write_text("[ok](docs/a.md#2-two-words) [ok](docs/a.md#twice-1) [ok](#top) "
                   "[web](https://example.org/x.md)\n"
                   "```\n[in a fence](nowhere.md)\n```\n"
                   "[no file](docs/b.md) [no anchor](docs/a.md#three) [out](../x.md)\n"
                   "# Top\n", encoding="utf-8")
    (tmp_path / "x.md").write_text("# X\n", encoding="utf-8")
    found = broken_links(doc, root=repo)
    assert [f.split(": ", 1)[1] for f in found] == [
        "docs/b.md (no file docs/b.md)",
        "docs/a.md#three (no heading with anchor #three in a.md)",
        "../x.md (outside the repository)"]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(doc):
    broken = broken_links(doc)
    assert not broken, "broken links:\n" + "\n".join(broken)


def _repo_files():
    """The .py, .md and .toml files of the repository (no hidden, build or run folders)."""
    for folder, dirs, files in os.walk(ROOT):
        dirs[:] = sorted(d for d in dirs if not (d.startswith(".") or d in SKIP_DIRS
                                                 or d.endswith(".egg-info")))
        for name in sorted(files):
            if name.endswith((".py", ".md", ".toml")):
                yield Path(folder) / name


def test_no_reference_outside_the_repository():
    hits = []
    for path in _repo_files():
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            for word in FORBIDDEN:
                if word in line:
                    hits.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert not hits, "references to material outside the repository:\n" + "\n".join(hits)
