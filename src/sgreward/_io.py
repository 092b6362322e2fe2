"""File helpers shared by the command lines: output folders, atomic file sets, sensor logs.

Results are first written under temporary names in their final folder and renamed into
place only when every file is complete, so an error, Ctrl-C or SIGTERM leaves no partial
result. A temporary name carries the writing process's id
(``.NAME.<pid>.<random>.tmp``); a later run removes those whose process is gone (killed
with SIGKILL, say), and an output folder that a failed run created is removed again if
it stayed empty. Sensor logs are opened in one way for every reader (:func:`open_log`).
"""

from __future__ import annotations

import contextlib
import csv
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from sgreward.errors import ConfigError, SensorInputError

__all__ = [
    "TempFiles",
    "check_writable",
    "log_header",
    "open_log",
    "output_folder",
    "remove_stale_temp_files",
    "write_atomic",
]

_TEMP = re.compile(r"^\..+\.(\d+)\.[^.]+\.tmp$")


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # exists (another user's), or the platform cannot tell: keep the file
    return True


def remove_stale_temp_files(out: Path) -> int:
    """Delete temporary files of this package's naming whose writer is no longer running.

    Returns:
        How many files were removed.
    """
    removed = 0
    if not out.is_dir():
        return 0
    for path in out.iterdir():
        match = _TEMP.match(path.name)
        if match and not _alive(int(match.group(1))):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed += 1
    return removed


class TempFiles:
    """Files written under temporary names in their final directory, renamed on commit.

    Files are renamed in the order they were created, so the last one created (e.g. a
    summary) appears last. Creating the set removes stale temporary files left in ``out``
    by runs that were killed (:func:`remove_stale_temp_files`).
    """

    def __init__(self, out: Path):
        self.out = out
        self.pending: list[tuple[Path, Path]] = []
        remove_stale_temp_files(out)

    def new(self, name: str) -> tuple[Path, IO[str]]:
        fd, tmp = tempfile.mkstemp(dir=self.out, prefix=f".{name}.{os.getpid()}.", suffix=".tmp")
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


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` under a temporary name in its folder, then rename it.

    A reader sees the old file or the whole new one, never a part; a failure removes the
    temporary file (one left by a killed writer is removed by a later
    :func:`remove_stale_temp_files`).
    """
    prefix = f".{path.name}.{os.getpid()}."
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=prefix, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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


@contextlib.contextmanager
def output_folder(out: Path) -> Iterator[Path]:
    """``out``, created and checked writable; removed again if the run fails and left it empty.

    Every folder this creates (``out`` and missing parents) that is still empty when the
    ``with`` block raises is removed, so an early error leaves no empty ``--out`` behind.

    Raises:
        ConfigError: If ``out`` cannot be created or written.
    """
    created: list[Path] = []
    probe = out.absolute()
    while not probe.exists() and probe != probe.parent:
        created.append(probe)
        probe = probe.parent
    try:
        check_writable(out)
        yield out
    except BaseException:
        for folder in created:  # deepest first
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty
        raise


def open_log(path: str | os.PathLike[str]) -> IO[str]:
    """Open a CSV sensor log for reading (UTF-8, a BOM skipped).

    Raises:
        SensorInputError: If the file cannot be opened, naming it.
    """
    # Bytes that are not UTF-8 decode to surrogate escapes instead of failing a whole
    # decode chunk, so each is reported (or skipped) on its own line (LogReplay._undecodable).
    try:
        return open(path, newline="", encoding="utf-8-sig", errors="surrogateescape")
    except OSError as exc:
        raise SensorInputError(f"{path}: cannot read the log: {exc.strerror}") from None


def log_header(path: str | os.PathLike[str]) -> list[str]:
    """The column names of a log's header row, as the replay reads them ([] if empty).

    Raises:
        SensorInputError: If the file cannot be read.
    """
    with open_log(path) as fh:
        return [h.strip() for h in next(csv.reader(fh), [])]
