"""Every page of the docs and the README runs as a reader would run it, end to end.

A page's Python blocks run in order in one namespace, in an empty folder, and its ``sh``
blocks marked ``<!-- run -->`` run their ``sgreward`` commands (in this process): the pages
build their own logs, bags and configs, so their numbers are what the code prints.
tests/test_docs.py checks the rest (the blocks paste into a REPL, the API reference).
"""

from __future__ import annotations

import importlib.util
import re
import shlex
from pathlib import Path
from typing import Any

import pytest

from _support import ROOT
from _support.docs import NO_TEST, PAGES, RUN, Block, page_blocks
from sgreward.cli import main

#: Optional dependencies: a page whose blocks import one is skipped where it is missing.
OPTIONAL = ("stable_baselines3", "mujoco", "optuna", "dask")


def _missing_optional(blocks: list[Block]) -> str | None:
    for name in OPTIONAL:
        needed = any(re.search(rf"\b(import|from) {name}\b", b.code) for b in blocks)
        if needed and importlib.util.find_spec(name) is None:
            return name
    return None


PAGES_WITH_CODE = [p for p in PAGES if any(b.lang == "python" for b in page_blocks(p))]


@pytest.mark.parametrize("page", PAGES_WITH_CODE, ids=lambda p: str(p.relative_to(ROOT)))
def test_page_runs(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocks = [b for b in page_blocks(page) if b.marker != NO_TEST]
    missing = _missing_optional([b for b in blocks if b.lang == "python"])
    if missing:
        pytest.skip(f"{page.name} needs the optional {missing}")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict[str, Any] = {"__name__": "__main__"}
    for block in blocks:
        if block.lang == "python":
            exec(compile(block.code, f"{block}", "exec"), namespace)
        elif block.lang == "sh" and block.marker == RUN:
            for line in block.code.strip().splitlines():
                argv = shlex.split(line)
                assert argv[0] == "sgreward", f"{block}: only sgreward commands run"
                assert main(argv[1:]) == 0, f"{block}: {line}"
