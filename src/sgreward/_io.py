"""Output helpers shared by the command lines: a writability check and atomic file sets.

Results are first written under temporary names in their final folder and renamed into
place only when every file is complete, so an error or Ctrl-C leaves no partial result.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import IO

from sgreward.errors import ConfigError

__all__ = ["TempFiles", "check_writable"]


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


class TempFiles:
    """Files written under temporary names in their final directory, renamed on commit.

    Files are renamed in the order they were created, so the last one created (e.g. a
    summary) appears last.
    """

    def __init__(self, out: Path):
        self.out = out
        self.pending: list[tuple[Path, Path]] = []

    def new(self, name: str) -> tuple[Path, IO[str]]:
        fd, tmp = tempfile.mkstemp(dir=self.out, prefix=f".{name}.", suffix=".tmp")
        self.pending.append((Path(tmp), self.out / name))
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; results are ordinary files
        return Path(tmp), os.fdopen(fd, "w", newline="", encoding="utf-8")

    def commit(self) -> None:
        for tmp, final in self.pending:
            os.replace(tmp, final)
        self.pending = []

    def discard(self) -> None:
        for tmp, _ in self.pending:
            tmp.unlink(missing_ok=True)
        self.pending = []


def check_writable(out: Path) -> None:
    """Create ``out`` and prove it writable, before any work starts.

    Raises:
        ConfigError: Naming the folder and the reason (field ``out``).
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".write-test.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(
            f"--out {out}: cannot write results there: {exc.strerror or exc}", field="out"
        ) from None
