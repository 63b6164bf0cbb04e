"""Every relative link of the README and docs/ leads to a file that exists, and every
``#anchor`` into a Markdown file to one of its headings: the history moved from the README
into docs/measurements.md once kept its README-relative links, which led nowhere."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", ROOT / "recordings" / "README.md",
         *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s#]+)?(#[^)\s]+)?\)")


def _anchors(page: Path) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces as hyphens."""
    heads = re.findall(r"^#+ (.*)$", page.read_text(encoding="utf-8"), re.M)
    return {re.sub(r"[^a-z0-9 _-]", "", h.strip().lower()).replace(" ", "-") for h in heads}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page):
    broken = []
    for target, anchor in LINK.findall(page.read_text(encoding="utf-8")):
        if target.startswith(("http://", "https://", "mailto:")):
            continue
        dest = (page.parent / target).resolve() if target else page
        if not dest.exists():
            broken.append(target)
        elif anchor and dest.suffix == ".md" and anchor[1:] not in _anchors(dest):
            broken.append(target + anchor)
    assert not broken, broken
