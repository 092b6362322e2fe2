"""File helpers shared by the command lines: output folders, atomic file sets, input files.

Results are first written under temporary names in their final folder and renamed into
place only when every file is complete, so an error, Ctrl-C or SIGTERM leaves no partial
result. A temporary name carries the writing process's id
(``.NAME.<pid>.<random>.tmp``); a later run removes those whose process is gone (killed
with SIGKILL, say), and an output folder that a failed run created is removed again if
it stayed empty. A write that fails (a full disk, say) raises :class:`OSError` naming the
final file, not the temporary one.

An output folder in use by one run is refused to every other run at once
(:func:`folder_lock`: ``fcntl.flock`` on ``DIR/.sgreward.lock``, which the kernel releases
even when the holder is killed). Input files (a bag's files, a search's study) are read
only where they are regular files (:func:`check_regular`, :func:`read_regular`: sizes
checked before reading), so that a device or a FIFO is refused instead of read forever;
sensor logs are opened the same way by :func:`sgreward.replay._source.open_log`.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import re
import stat
import sys
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from sgreward.errors import ConfigError, SensorInputError

__all__ = [
    "LOCK_NAME",
    "TempFiles",
    "check_regular",
    "check_writable",
    "folder_lock",
    "output_folder",
    "read_regular",
    "refuse_irregular",
    "remove_stale_temp_files",
    "write_atomic",
]

#: The lock file of an output folder in use (removed again when the run ends).
LOCK_NAME = ".sgreward.lock"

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


def _named(exc: OSError, path: Path) -> OSError:
    """``exc`` naming ``path`` (a write error of a temporary file names the final one)."""
    if exc.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)):
        reason = f"{exc.strerror} (the disk or the quota is full)"
    else:
        reason = exc.strerror or str(exc)
    named = OSError(exc.errno, f"cannot write {path}: {reason}")
    named.filename = None
    return named


class _NamedWriter(io.TextIOWrapper):
    """A text file whose write errors name the final file it becomes."""

    def __init__(self, fd: int, final: Path):
        super().__init__(io.BufferedWriter(io.FileIO(fd, "w")), encoding="utf-8", newline="")
        self._final = final

    def write(self, s: str) -> int:
        try:
            return super().write(s)
        except OSError as exc:
            raise _named(exc, self._final) from None

    def flush(self) -> None:
        try:
            super().flush()
        except OSError as exc:
            raise _named(exc, self._final) from None

    def close(self) -> None:
        try:
            super().close()
        except OSError as exc:
            raise _named(exc, self._final) from None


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
        final = self.out / name
        try:
            fd, tmp = tempfile.mkstemp(
                dir=self.out, prefix=f".{name}.{os.getpid()}.", suffix=".tmp"
            )
        except OSError as exc:
            raise _named(exc, final) from None
        self.pending.append((Path(tmp), final))
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; results are ordinary files
        return Path(tmp), _NamedWriter(fd, final)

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
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=prefix, suffix=".tmp")
    except OSError as exc:
        raise _named(exc, path) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            _write_all(fh, data)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise _named(exc, path) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _write_all(fh: IO[bytes], data: bytes) -> None:
    fh.write(data)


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


_HELD: dict[tuple[int, int], int] = {}  # (st_dev, st_ino) of a locked folder -> depth
_HELD_LOCK = threading.Lock()


@contextlib.contextmanager
def folder_lock(out: Path) -> Iterator[None]:
    """Hold ``out`` (an existing folder) for this process; refuse it if another run holds it.

    ``fcntl.flock`` (non-blocking) on ``out/.sgreward.lock``: the kernel releases it when
    the holder exits, also when it is killed, so a stale lock file never blocks a run.
    Re-entrant within a process (the command line holds it, and ``run_sweep`` inside).
    Where ``fcntl`` does not exist (Windows), nothing is locked.

    Raises:
        ConfigError: If another run holds the folder (field ``out``).
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield
        return
    info = os.stat(out)
    ident = (info.st_dev, info.st_ino)
    with _HELD_LOCK:
        if ident in _HELD:
            _HELD[ident] += 1
            nested = True
        else:
            nested = False
    if nested:
        try:
            yield
        finally:
            with _HELD_LOCK:
                _HELD[ident] -= 1
        return
    path = out / LOCK_NAME
    fd = -1
    for _ in range(20):  # the holder may remove the file between our open and our flock
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        except OSError as exc:
            raise ConfigError(
                f"--out {out}: cannot create the lock file {path}: {exc.strerror or exc}",
                field="out",
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            holder = _lock_holder(path)
            raise ConfigError(
                f"--out {out}: in use by another run{holder} (lock {path}); wait for it to "
                "finish or use another --out",
                field="out",
            ) from None
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(path))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # we locked a file its holder had just removed: try the new one
        fd = -1
    if fd < 0:
        raise ConfigError(f"--out {out}: cannot take the lock {path}", field="out")
    with contextlib.suppress(OSError):
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
    with _HELD_LOCK:
        _HELD[ident] = 1
    try:
        yield
    finally:
        with _HELD_LOCK:
            del _HELD[ident]
        with contextlib.suppress(OSError):
            os.unlink(path)  # while still locked: a waiting opener sees another inode
        os.close(fd)


def _lock_holder(path: Path) -> str:
    try:
        pid = int(path.read_text(encoding="ascii").strip() or "0")
    except (OSError, ValueError):
        return ""
    return f" (process {pid})" if pid > 0 else ""


@contextlib.contextmanager
def output_folder(out: Path, replaces: bool = True) -> Iterator[Path]:
    """``out``, created, checked writable and locked; removed if the run fails and left it empty.

    Every folder this creates (``out`` and missing parents) that is still empty when the
    ``with`` block raises is removed, so an early error leaves no empty ``--out`` behind.
    The folder is held for the whole block (:func:`folder_lock`): a second run on it is
    refused at once. With ``replaces``, a folder holding an earlier run's files gets a
    note on stderr that this run replaces them (a sweep resumes instead: False).

    Raises:
        ConfigError: If ``out`` cannot be created or written, or another run holds it.
    """
    out = Path(out)
    created: list[Path] = []
    probe = out.absolute()
    while not probe.exists() and probe != probe.parent:
        created.append(probe)
        probe = probe.parent
    try:
        check_writable(out)
        with folder_lock(out):
            old = [p.name for p in out.iterdir() if not p.name.startswith(".")]
            if old and replaces:  # an earlier run's results: say this one replaces them
                print(
                    f"note: {out} already holds {len(old)} files of an earlier run; "
                    "this run replaces those it writes",
                    file=sys.stderr,
                    flush=True,
                )
            yield out
    except BaseException:
        for folder in created:  # deepest first
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty
        raise


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def refuse_irregular(path: object, info: os.stat_result, hint: str, limit: int = -1) -> None:
    """Refuse what is not a regular file (or is larger than ``limit`` bytes), naming it."""
    if not stat.S_ISREG(info.st_mode):
        raise SensorInputError(f"{path}: not a regular file ({_kind(info.st_mode)}); {hint}")
    if 0 <= limit < info.st_size:
        raise SensorInputError(f"{path}: {info.st_size} bytes, more than {limit}; {hint}")


def check_regular(path: str | os.PathLike[str], hint: str, limit: int = -1) -> int:
    """The size of ``path`` if it is a regular file (followed links), else refused unopened.

    Raises:
        SensorInputError: If it cannot be read, is not a regular file (a FIFO, a device,
            a directory), or holds more than ``limit`` bytes (``limit >= 0``); ``hint``
            says what to give instead.
    """
    try:
        info = os.stat(path)
    except OSError as exc:
        raise SensorInputError(f"{path}: cannot read it: {exc.strerror}; {hint}") from None
    refuse_irregular(path, info, hint, limit)
    return info.st_size


def read_regular(path: str | os.PathLike[str], limit: int, hint: str) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (a FIFO never blocks).

    Raises:
        SensorInputError: As :func:`check_regular`, checked on the opened file.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise SensorInputError(f"{path}: cannot read it: {exc.strerror}; {hint}") from None
    try:
        refuse_irregular(path, os.fstat(fd), hint, limit)
    except BaseException:
        os.close(fd)
        raise
    with open(fd, "rb") as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:  # it grew since the check
        raise SensorInputError(f"{path}: more than {limit} bytes; {hint}")
    return data
