"""The docs site: the README's length, the API reference's coverage, the results markers.

`make docs` builds the site with ``mkdocs build --strict`` (a broken link or an API name
mkdocstrings cannot find fails it); these tests hold what a build cannot see. Every page's
code runs in tests/e2e/test_doc_pages.py.
"""

from __future__ import annotations

import codeop
import re

import pytest

import sgreward
from _support import ROOT
from _support.docs import NO_TEST, Block, python_blocks

DOCS = ROOT / "docs"
README = ROOT / "README.md"
BEGIN = "<!-- BEGIN results (filled from a measured run by the lead) -->"
END = "<!-- END results -->"


def test_readme_fits_on_a_few_screens() -> None:
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 200


def test_every_public_name_is_in_the_api_reference() -> None:
    api = (DOCS / "api.md").read_text(encoding="utf-8")
    documented = set(re.findall(r"^::: ([\w.]+)$", api, re.M))
    exports: dict[str, str] = sgreward._EXPORTS  # type: ignore[attr-defined]
    missing = []
    for name in sgreward.__all__:
        if name == "__version__":
            continue
        module = exports.get(name, f"sgreward.{name}")
        if module not in documented and f"{module}.{name}" not in documented:
            missing.append(f"{name} ({module})")
        if module in documented and name in exports:
            defined = __import__(module, fromlist=["__all__"])
            assert name in getattr(defined, "__all__", ()), f"{module}.__all__ lacks {name}"
    assert not missing, f"add to docs/api.md: {missing}"


def test_every_page_is_in_the_nav() -> None:
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    pages = {p.name for p in DOCS.glob("*.md")}
    assert pages == set(re.findall(r":\s*([\w-]+\.md)\s*$", nav, re.M))


def test_results_markers_are_paired() -> None:
    for page in (README, DOCS / "reproducing.md"):
        text = page.read_text(encoding="utf-8")
        assert text.count(BEGIN) >= 1, page
        assert text.count(BEGIN) == text.count(END), page
        for block in re.findall(re.escape(BEGIN) + "(.*?)" + re.escape(END), text, re.S):
            assert BEGIN not in block, page


def test_readme_links_into_the_docs_resolve() -> None:
    text = README.read_text(encoding="utf-8")
    links = re.findall(r"\]\((docs/[^)#]+)", text)
    assert len(links) >= 8
    for link in links:
        assert (ROOT / link).exists(), link


def test_the_config_block_of_using_md_shows_the_shipped_defaults() -> None:
    """Every value of docs/using.md's TOML block is paper.toml's (its first sensor's)."""
    import tomllib

    text = (DOCS / "using.md").read_text(encoding="utf-8")
    block = re.search(r"```toml\n(.*?)```", text, re.S)
    assert block is not None
    shown = tomllib.loads(block.group(1))
    shipped = tomllib.loads((ROOT / "src/sgreward/configs/paper.toml").read_text())
    shipped["sensor"] = shipped["sensor"][:1]
    shown["sensor"][0].pop("out_of_range")  # the default, shown for its comment
    assert shown == shipped


def pastes_into_repl(code: str) -> str | None:
    """Feed ``code`` line by line as ``code.InteractiveConsole`` does; the first error, or None.

    Nothing runs: each statement the console would run is only compiled, so this checks
    what pasting does (a compound statement ends at the first blank line).
    """
    buffer: list[str] = []
    for number, line in enumerate([*code.splitlines(), ""], 1):
        buffer.append(line)
        try:
            compiled = codeop.compile_command("\n".join(buffer), "<paste>", "single")
        except (SyntaxError, ValueError, OverflowError) as exc:
            return f"line {number}: {type(exc).__name__}: {exc}"
        if compiled is not None:
            buffer = []
    return None if not buffer else f"incomplete at the end: {buffer!r}"


def test_the_repl_check_catches_a_dedent_without_a_blank_line() -> None:
    assert pastes_into_repl("for i in range(2):\n    x = i\nprint(x)\n") is not None
    assert pastes_into_repl("def f():\n    a = 1\n\n    return a\n") is not None
    assert pastes_into_repl("for i in range(2):\n    x = i\n\nprint(x)\n") is None
    assert pastes_into_repl('s = """a\n\nb"""\nprint(s)\n') is None


@pytest.mark.parametrize("block", python_blocks(), ids=repr)
def test_block_pastes_into_a_repl(block: Block) -> None:
    error = pastes_into_repl(block.code)
    assert error is None, f"{block}: {error}"


def test_the_docs_have_code() -> None:
    blocks = python_blocks()
    assert len(blocks) >= 15
    skipped = [b for b in blocks if b.marker == NO_TEST]
    assert len(skipped) <= 5, f"keep the untested blocks few: {skipped}"
