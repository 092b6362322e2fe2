"""The docs' fenced code blocks, as tests/test_docs.py and tests/e2e/test_doc_pages.py read them."""

from __future__ import annotations

import re
from pathlib import Path

from _support import ROOT

#: Every page with code: the docs site's pages and the README.
PAGES = [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md"]

FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```[ \t]*$", re.S | re.M)

#: The marker line before a block that no test runs (keep them few).
NO_TEST = "<!-- no-test -->"

#: The marker line before a ``sh`` block whose ``sgreward`` commands the page test runs.
RUN = "<!-- run -->"


class Block:
    """A fenced code block of a page."""

    def __init__(self, page: Path, lang: str, code: str, line: int, marker: str) -> None:
        self.page, self.lang, self.code, self.line, self.marker = page, lang, code, line, marker

    def __repr__(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def page_blocks(page: Path) -> list[Block]:
    """The page's fenced blocks in order, each with the line before it (its marker)."""
    text = page.read_text(encoding="utf-8")
    out = []
    for m in FENCE.finditer(text):
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1].strip()
        line = text.count("\n", 0, m.start()) + 2
        out.append(Block(page, m.group(1), m.group(2), line, before))
    return out


def python_blocks() -> list[Block]:
    """Every Python block of every page."""
    return [b for page in PAGES for b in page_blocks(page) if b.lang == "python"]
