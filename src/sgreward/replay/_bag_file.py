"""A ROS 2 bag on disk, opened with rosbags: its connections, message types and messages.

:func:`open_bag` opens a rosbag2 folder (``metadata.yaml`` and its ``.db3`` or ``.mcap``
files) or a single ``.mcap`` file with `rosbags <https://gitlab.com/ternaris/rosbags>`_ (the
``[ros]`` extra), its message definitions registered in a typestore (:func:`_typestore`);
messages are streamed one at a time. :func:`inspect_bag` lists its topics, types, counts
and numeric fields (``sgreward inspect BAG``). What the fields are is
:mod:`sgreward.replay._bag_schema`; the replay :mod:`sgreward.replay.bag`.

**A damaged bag** is refused in one line (:class:`~sgreward.errors.SensorInputError`)
naming the file, wherever the damage is found: before rosbags opens anything, every file
of the bag must be a regular file (a FIFO or a link to ``/dev/zero`` is refused unread,
:func:`sgreward._io.check_regular`) and ``metadata.yaml`` at most
:data:`MAX_METADATA_BYTES`, valid YAML (an error names its line and column) with integer
message counts (:func:`_check_metadata`); the bag's message definitions must parse and
agree with the standard ones; and an error of the storage while messages stream (a
truncated sqlite3 database, a bad MCAP chunk) names the message it stopped at
(:class:`BagDamaged`).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path, PurePath
from types import TracebackType
from typing import Any

from sgreward._io import check_regular, read_regular
from sgreward.errors import ConfigError, SensorInputError
from sgreward.replay._bag_schema import (
    field_listing,
    has_stamp,
    show_path,
    undefined_types,
)

#: Largest ``metadata.yaml`` read (a rosbag2 writer's is a few kB per topic).
MAX_METADATA_BYTES = 16 << 20
#: Characters of a reader's own message kept in ours.
_DETAIL = 300


def one_line(exc: BaseException) -> str:
    """An exception's message on one line (whitespace collapsed), at most 300 characters."""
    if isinstance(exc, MemoryError):  # a length field read as a size to allocate
        return "a record's length is damaged (it is larger than memory)"
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= _DETAIL else text[: _DETAIL - 3] + "..."


class BagDamaged(SensorInputError):
    """The bag's storage failed while messages streamed, after ``index`` messages."""

    def __init__(self, message: str, index: int):
        super().__init__(message)
        self.index = index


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


class BagFile(AbstractContextManager["BagFile"]):
    """An open bag: connections, a typestore for its messages, and a message stream."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        self.name = os.fspath(path)
        self._reader: Any = None
        self.typestore: Any = None
        self.connections: list[Any] = []
        self.undefined: dict[str, str] = {}  # message type -> the type it lacks

    def __enter__(self) -> BagFile:
        rb = _rosbags()
        from rosbags.rosbag2.storage_mcap import McapReader

        p = self.path
        if not p.exists():
            raise SensorInputError(f"{self.name}: no such bag (a rosbag2 folder or an .mcap file)")
        if p.is_dir():
            if not (p / "metadata.yaml").exists():
                raise SensorInputError(
                    f"{self.name}: not a rosbag2 folder (no metadata.yaml in it)"
                )
            _check_folder(p)
        elif p.suffix.lower() == ".mcap":
            check_regular(p, "a bag is a rosbag2 folder or an .mcap file")
        else:
            raise SensorInputError(
                f"{self.name}: a .db3 file is read with its folder (metadata.yaml "
                f"beside it): give {p.parent}"
            )
        try:
            self._reader = rb.rosbag2.Reader(p) if p.is_dir() else McapReader(p)
            self._reader.open()
            self.connections = list(self._reader.connections)
        except Exception as exc:  # rosbags' ReaderError, sqlite3's errors and friends
            self._reader = None
            raise SensorInputError(f"{self.name}: cannot read the bag: {one_line(exc)}") from None
        try:
            self.typestore = _typestore(self.connections, self.name)
            self.undefined = undefined_types(self.typestore, {c.msgtype for c in self.connections})
        except BaseException:
            self._close()
            raise
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._close(raising=exc is None)

    def _close(self, raising: bool = False) -> None:
        reader, self._reader = self._reader, None
        if reader is None:
            return
        try:
            reader.close()
        except Exception as exc:
            if raising:
                raise SensorInputError(
                    f"{self.name}: cannot close the bag: {one_line(exc)}"
                ) from None

    def topics(self) -> dict[str, tuple[str, int]]:
        """``{topic: (message type, message count)}``."""
        out: dict[str, tuple[str, int]] = {}
        for c in self.connections:
            typ, count = out.get(c.topic, (c.msgtype, 0))
            n = c.msgcount or 0
            out[c.topic] = (typ, count + (n if isinstance(n, int) and n > 0 else 0))
        return out

    def messages(self, topics: Sequence[str]) -> Iterator[tuple[Any, int, bytes]]:
        """``(connection, receive time ns, raw data)`` of these topics, in bag order.

        Raises:
            BagDamaged: If the storage fails on the way (naming the message it stopped at).
        """
        wanted = set(topics)
        conns = [c for c in self.connections if c.topic in wanted]
        if not conns:
            return
        index = 0
        try:
            it: Iterator[tuple[Any, int, bytes]] = iter(self._reader.messages(conns))
            while True:
                try:
                    item = next(it)
                except StopIteration:
                    return
                index += 1
                yield item
        except Exception as exc:  # sqlite3.DatabaseError, rosbags' ReaderError, struct.error
            raise BagDamaged(
                f"{self.name}: damaged at message {index + 1} of the topics read ({index} "
                f"read before it): {one_line(exc)}",
                index,
            ) from None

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
            f"{name}: cannot parse the bag's message definitions: {one_line(exc)}"
        ) from None
    store = get_typestore(Stores.LATEST)
    if typs:
        try:
            store.register(typs)
        except Exception as exc:  # a standard type defined otherwise (TypesysError)
            raise SensorInputError(
                f"{name}: the bag's message definitions clash with the standard ones: "
                f"{one_line(exc)} (the bag was written with other definitions of that type)"
            ) from None
    return store


def _check_folder(folder: Path) -> None:
    """Every file of a rosbag2 folder regular, ``metadata.yaml`` small and well-formed.

    Raises:
        SensorInputError: Naming the file and, for ``metadata.yaml``, the field or the
            line and column.
    """
    meta = folder / "metadata.yaml"
    hint = "a rosbag2 folder holds regular files only"
    raw = read_regular(meta, MAX_METADATA_BYTES, hint)
    from ruamel.yaml import YAML
    from ruamel.yaml.error import MarkedYAMLError

    try:
        doc = YAML(typ="safe").load(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise SensorInputError(f"{meta}: not UTF-8 text (byte {exc.start})") from None
    except MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        at = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        what = exc.problem or exc.context or type(exc).__name__
        raise SensorInputError(f"{meta}{at}: invalid YAML: {' '.join(what.split())}") from None
    except Exception as exc:  # ruamel's other errors, a RecursionError on deep nesting
        raise SensorInputError(f"{meta}: invalid YAML: {one_line(exc)}") from None
    for relative in _check_metadata(meta, doc):
        data = folder / PurePath(relative).name  # as rosbags finds it
        if data.exists() or data.is_symlink():
            check_regular(data, hint)


def _check_metadata(meta: Path, doc: object) -> list[str]:
    """The data files ``metadata.yaml`` names; its counts checked to be integers.

    Raises:
        SensorInputError: Naming the field that is not what rosbag2 writes.
    """
    top = "rosbag2_bagfile_information"
    info = doc.get(top) if isinstance(doc, Mapping) else None
    if not isinstance(info, Mapping):
        raise SensorInputError(f"{meta}: no {top} table (not a rosbag2 metadata file)")

    def count(value: object, where: str) -> None:
        if type(value) is not int or value < 0:
            raise SensorInputError(f"{meta}: {where} must be an integer >= 0, got {value!r}")

    count(info.get("message_count"), f"{top}.message_count")
    files = info.get("relative_file_paths")
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise SensorInputError(f"{meta}: {top}.relative_file_paths must be a list of file names")
    topics = info.get("topics_with_message_count", [])
    if not isinstance(topics, list):
        raise SensorInputError(f"{meta}: {top}.topics_with_message_count must be a list")
    for k, entry in enumerate(topics):
        where = f"{top}.topics_with_message_count[{k}]"
        if not isinstance(entry, Mapping) or not isinstance(entry.get("topic_metadata"), Mapping):
            raise SensorInputError(f"{meta}: {where} must be a table with topic_metadata")
        count(entry.get("message_count"), f"{where}.message_count")
        for key in ("name", "type"):
            if not isinstance(entry["topic_metadata"].get(key), str):
                raise SensorInputError(f"{meta}: {where}.topic_metadata.{key} must be a string")
    return list(files)


def open_bag(path: str | os.PathLike[str]) -> BagFile:
    """Open a bag for reading (a context manager); see the module docstring."""
    return BagFile(path)


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag (:func:`inspect_bag`).

    Attributes:
        topic: The topic.
        msgtype: Its message type.
        count: Its number of messages.
        stamped: Whether its messages have a header stamp.
        fields: Its numeric field paths (sequences sized by its first message).
        note: Why ``fields`` is empty or incomplete (a type the bag does not define, a
            type whose fields fan out past the listing's bound), else ``""``.
    """

    topic: str
    msgtype: str
    count: int
    stamped: bool
    fields: tuple[str, ...]
    note: str = ""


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
            missing = bag.undefined.get(msgtype)
            if missing is not None:
                note = f"message type {missing} is not defined in the bag"
                out.append(TopicInfo(topic, msgtype, count, False, (), note))
                continue
            fields, complete = field_listing(bag.typestore, msgtype, first.get(topic))
            note = "" if complete else "listing stopped: the type's fields fan out too far"
            stamped = has_stamp(bag.typestore, msgtype)
            shown = tuple(show_path(f) for f in fields)
            out.append(TopicInfo(topic, msgtype, count, stamped, shown, note))
    return out
