"""A ROS 2 bag on disk, opened with rosbags: its connections, message types and messages.

:func:`open_bag` opens a rosbag2 folder (``metadata.yaml`` and its ``.db3`` or ``.mcap``
files) or a single ``.mcap`` file with `rosbags <https://gitlab.com/ternaris/rosbags>`_ (the
``[ros]`` extra), its message definitions registered in a typestore (:func:`_typestore`);
messages are streamed one at a time. :func:`inspect_bag` lists its topics, types, counts
and numeric fields (``sgreward inspect BAG``). What the fields are is
:mod:`sgreward.replay.bag_schema`; the replay :mod:`sgreward.replay.bag`.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from sgreward.errors import ConfigError, SensorInputError
from sgreward.replay.bag_schema import _show, _stamp, numeric_fields


def _rosbags() -> Any:
    try:
        import rosbags.rosbag2
    except ImportError:
        raise ConfigError(
            "reading a ROS 2 bag needs rosbags: pip install 'sgreward[ros]' (or "
            "pip install rosbags)"
        ) from None
    return rosbags


def is_bag(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a rosbag2 folder or an ``.mcap`` file (rather than a CSV log)."""
    p = Path(path)
    return p.is_dir() or p.suffix.lower() in (".mcap", ".db3")


class _Bag(AbstractContextManager["_Bag"]):
    """An open bag: connections, a typestore for its messages, and a message stream."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        self.name = os.fspath(path)
        self._reader: Any = None
        self.typestore: Any = None
        self.connections: list[Any] = []

    def __enter__(self) -> _Bag:
        rb = _rosbags()
        from rosbags.rosbag2.storage_mcap import McapReader

        p = self.path
        if not p.exists():
            raise SensorInputError(f"{self.name}: no such bag (a rosbag2 folder or an .mcap file)")
        try:
            if p.is_dir():
                if not (p / "metadata.yaml").exists():
                    raise SensorInputError(
                        f"{self.name}: not a rosbag2 folder (no metadata.yaml in it)"
                    )
                self._reader = rb.rosbag2.Reader(p)
            elif p.suffix.lower() == ".mcap":
                self._reader = McapReader(p)
            else:
                raise SensorInputError(
                    f"{self.name}: a .db3 file is read with its folder (metadata.yaml "
                    f"beside it): give {p.parent}"
                )
            self._reader.open()
        except SensorInputError:
            raise
        except Exception as exc:  # rosbags' ReaderError and friends
            raise SensorInputError(f"{self.name}: cannot read the bag: {exc}") from None
        self.connections = list(self._reader.connections)
        self.typestore = _typestore(self.connections, self.name)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def topics(self) -> dict[str, tuple[str, int]]:
        """``{topic: (message type, message count)}``."""
        out: dict[str, tuple[str, int]] = {}
        for c in self.connections:
            typ, count = out.get(c.topic, (c.msgtype, 0))
            out[c.topic] = (typ, count + int(c.msgcount or 0))
        return out

    def messages(self, topics: Sequence[str]) -> Iterator[tuple[Any, int, bytes]]:
        """``(connection, receive time ns, raw data)`` of these topics, in bag order."""
        conns = [c for c in self.connections if c.topic in set(topics)]
        if not conns:
            return iter(())
        it: Iterator[tuple[Any, int, bytes]] = self._reader.messages(conns)
        return it

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        return self.typestore.deserialize_cdr(raw, msgtype)


def _typestore(connections: Sequence[Any], name: str) -> Any:
    """A typestore with the bag's own message definitions (a ROS 2 default if it has none)."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    typs: dict[str, Any] = {}
    try:
        for c in connections:
            fmt = c.msgdef.format
            if fmt == MessageDefinitionFormat.MSG:
                typs.update(get_types_from_msg(c.msgdef.data, c.msgtype))
            elif fmt == MessageDefinitionFormat.IDL:
                sep = "=" * 80 + "\n"
                if c.msgdef.data.startswith(f"{sep}IDL: "):
                    for part in c.msgdef.data.split(sep)[1:]:
                        typs.update(get_types_from_idl(part.split("\n", 1)[1]))
                else:
                    typs.update(get_types_from_idl(c.msgdef.data))
    except Exception as exc:
        raise SensorInputError(
            f"{name}: cannot parse the bag's message definitions: {exc}"
        ) from None
    store = get_typestore(Stores.LATEST)
    if typs:
        store.register(typs)
    return store


def open_bag(path: str | os.PathLike[str]) -> _Bag:
    """Open a bag for reading (a context manager); see the module docstring."""
    return _Bag(path)


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag (:func:`inspect_bag`).

    Attributes:
        topic: The topic.
        msgtype: Its message type.
        count: Its number of messages.
        stamped: Whether its messages have a header stamp.
        fields: Its numeric field paths (sequences sized by its first message).
    """

    topic: str
    msgtype: str
    count: int
    stamped: bool
    fields: tuple[str, ...]


def inspect_bag(path: str | os.PathLike[str]) -> list[TopicInfo]:
    """Topics, types, counts and numeric fields of a bag (its first message per topic read)."""
    with open_bag(path) as bag:
        topics = bag.topics()
        first: dict[str, Any] = {}
        for conn, _, raw in bag.messages(list(topics)):
            if conn.topic not in first:
                try:
                    first[conn.topic] = bag.deserialize(raw, conn.msgtype)
                except Exception:
                    first[conn.topic] = None
                if len(first) == len(topics):
                    break
        out = []
        for topic, (msgtype, count) in sorted(topics.items()):
            fields = numeric_fields(bag.typestore, msgtype, first.get(topic))
            out.append(
                TopicInfo(
                    topic,
                    msgtype,
                    count,
                    _stamp(bag.typestore, msgtype),
                    tuple(_show(f) for f in fields),
                )
            )
    return out
