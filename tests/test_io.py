"""sgreward._io: atomic files name the file they could not write."""

from __future__ import annotations

import errno
import os

import pytest


def test_a_full_disk_in_write_atomic_names_the_file(tmp_path, monkeypatch):
    from sgreward import _io

    def full(_fh: object, _data: bytes) -> None:
        raise OSError(errno.EDQUOT, os.strerror(errno.EDQUOT))

    monkeypatch.setattr(_io, "_write_all", full)
    with pytest.raises(OSError, match=r"cannot write .*sweep\.json: .*quota") as info:
        _io.write_atomic(tmp_path / "sweep.json", b"{}")
    assert info.value.strerror.count("\n") == 0
    assert list(tmp_path.iterdir()) == []  # the temporary file was removed
