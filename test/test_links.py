"""Every reference in the repository resolves inside it: Markdown links and images, and the
documentation files that code, configuration and docs name, exist in the repository; none
points at a file outside it or at the web."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

from conftest import ROOT

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
DOC_PATH = re.compile(
    r"(?<![\w/.])((?:docs|config|test|ric_\w+)/[\w./-]+\.(?:md|png|gif|json|"
    r"yaml|xml|urdf|py))"
)
OUTSIDE = re.compile(r"\.\./shared|DESIGN\.md|STYLE\.md")


def tracked(*patterns: str) -> list[Path]:
    out = subprocess.run(
        ["git", "ls-files", *patterns], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    return [ROOT / p for p in out]


def test_every_markdown_link_resolves_to_a_file_of_the_repository():
    broken = []
    for md in tracked("*.md"):
        for target in LINK.findall(md.read_text()):
            if target.startswith("#"):
                continue
            if re.match(r"[a-z]+://|mailto:", target):
                broken.append((md.relative_to(ROOT), target, "points outside the repository"))
                continue
            path = (md.parent / target.split("#", 1)[0]).resolve()
            if ROOT not in path.parents or not path.exists():
                broken.append((md.relative_to(ROOT), target, "no such file here"))
    assert broken == []


def test_files_that_code_and_docs_name_exist():
    missing = []
    for f in tracked("*.py", "*.md", "*.yaml", "*.toml", "Makefile", ".ci/*"):
        text = f.read_text()
        for name in DOC_PATH.findall(text):
            name = name.rstrip(".")
            if not (ROOT / name).exists() and not any(ch in name for ch in "*{<"):
                missing.append((f.relative_to(ROOT), name))
        if OUTSIDE.search(text) and f.name != "test_links.py":
            missing.append((f.relative_to(ROOT), OUTSIDE.search(text).group(0)))
    assert missing == []
