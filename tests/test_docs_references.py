"""Every reference the code, the studies and the README make to the project's documents points
into the repository: `docs/<name>.md` files that exist, model sections and architecture headings
they hold."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _tracked() -> list[Path]:
    """The repository's Python, TOML and Markdown files outside docs/ (git's list)."""
    names = subprocess.run(["git", "ls-files", "*.py", "*.toml", "*.md"], cwd=ROOT, check=True,
                           capture_output=True, text=True).stdout.split()
    return [ROOT / n for n in names if not n.startswith("docs/")]


def _texts() -> dict[str, str]:
    return {str(p.relative_to(ROOT)): p.read_text() for p in _tracked()}


def test_no_file_names_a_document_outside_the_repository() -> None:
    outside = {name: sorted(set(re.findall(r"\b(?:SPEC|ARCHITECTURE)\.md\b", text)))
               for name, text in _texts().items()}
    assert not {k: v for k, v in outside.items() if v}


def test_every_docs_reference_names_a_file_and_a_section_it_has() -> None:
    texts = _texts()
    named = {m for text in texts.values() for m in re.findall(r"docs/([a-z_]+\.md)", text)}
    assert named and all((ROOT / "docs" / n).is_file() for n in named), named
    model = (ROOT / "docs" / "model.md").read_text()
    sections = {int(n) for n in re.findall(r"^## (\d+)\. ", model, re.M)}
    cited = {int(n) for text in texts.values()
             for n in re.findall(r"docs/model\.md,? sections? (\d+)", text)}
    assert cited and cited <= sections, cited - sections
    architecture = (ROOT / "docs" / "architecture.md").read_text()
    headings = set(re.findall(r"^## (.+)$", architecture, re.M))
    headings |= set(re.findall(r"^- \*\*(.+?)\*\*", architecture, re.M))
    quoted = {re.sub(r"\s+(?:#\s+)?", " ", q) for text in texts.values()
              for q in re.findall(r'docs/architecture\.md,? "([^"]+)"', text)}
    assert quoted and quoted <= headings, quoted - headings
