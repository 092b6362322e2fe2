"""ROS 2 bags (sqlite3 or MCAP storage) as sensor logs: ``sgreward evaluate BAG``.

A bag is read with `rosbags <https://gitlab.com/ternaris/rosbags>`_ (pure Python, no ROS
install; the ``[ros]`` extra): a rosbag2 folder (``metadata.yaml`` and its ``.db3`` or
``.mcap`` files) or a single ``.mcap`` file. Each sensor of the config names where its
readings are: a ``topic`` and a ``field``, a path into the message (``linear_acceleration.z``,
``effort[3]``, ``data``; a topic whose messages hold one number needs no field)::

    [[sensor]]
    name = "accel_z"
    topic = "/imu/data"
    field = "linear_acceleration.z"

**Inputs.** Every message of the *clock* topic (the first sensor's, or ``clock_topic``)
makes one input: its own sensors' fields, and for sensors on other topics their latest
value at or before it (sample and hold). Inputs before every sensor has a value are not
made (counted: ``waiting``); at equal times, the other topics' values are held first.
Messages are taken in the order of their header stamps
(``header.stamp``) when every sensor topic has a header with a non-zero stamp, merged
across topics through a reorder window (``reorder_window`` seconds of stamps); otherwise
all topics go by the bag's receive time, and the summary says which (``time``).

**Actions** are cut by a fixed number of inputs (``inputs_per_action``), a fixed duration
(``action_duration`` seconds from the first input), or the messages of a label topic
(``action_topic``, its ``action_field``, by default ``data``, e.g. ``std_msgs/msg/String``:
a new action wherever the label changes; inputs before the first label are not used).

**Bad data.** An unknown topic, or a field the message type does not have or that is not
a number, is refused before any message is read (:class:`~sgreward.errors.SensorInputError`
naming the topic, the field and what the type offers). Per message: a sequence index past
the end, a non-finite value, or a stamp before the previous one on its topic (or too late
for the reorder window) raise the same error with the message's number, or with
``skip_bad=True`` skip the message and count it (``skipped``, and by reason in the
summary).

The bag is streamed: memory does not grow with its length (rosbags reads the sqlite3
rows and MCAP chunks one at a time; a row holds floats; the reorder window holds the
messages of ``reorder_window`` seconds). :func:`inspect_bag` lists topics, types, counts
and numeric fields (``sgreward inspect BAG``).

``first_line`` and ``last_line`` of an :class:`~sgreward.replay.log.ActionRecord` from a
bag number the inputs as the lines of the equivalent CSV log would (1 is the header, the
first input is 2), so a bag and the CSV of the same readings give identical
``actions.csv``; ``t_start`` and ``t_end`` are the inputs' times in seconds.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import os
import re
from collections.abc import Generator, Iterator, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from sgreward.config import SGRConfig
from sgreward.engines import SGRGenerator
from sgreward.errors import ConfigError, SensorInputError
from sgreward.replay.log import (
    CHUNK_ROWS,
    LogReplay,
    _BadRow,
    _Row,
    _SensorNames,
)

__all__ = [
    "BagSensor",
    "TopicInfo",
    "bag_sensors",
    "evaluate_bag",
    "inspect_bag",
    "is_bag",
    "open_bag",
    "parse_field",
    "read_bag_blocks",
]

#: Base types read as numbers (``bool`` as 0/1: its message type says it is one).
NUMERIC_TYPES = frozenset(
    {"bool", "byte", "char", "octet", "float32", "float64"}
    | {f"{s}int{b}" for s in ("", "u") for b in (8, 16, 32, 64)}
)
_FIELD = re.compile(r"[A-Za-z_]\w*(?:\[\d+\])*(?:\.[A-Za-z_]\w*(?:\[\d+\])*)*", re.ASCII)
_PART = re.compile(r"([A-Za-z_]\w*)|\[(\d+)\]", re.ASCII)
#: Default seconds of stamps held to merge topics in stamp order.
REORDER_WINDOW = 1.0
_MAX_DEPTH = 8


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


def parse_field(text: str) -> tuple[str | int, ...]:
    """A message field path: ``"linear_acceleration.z"`` -> ``("linear_acceleration", "z")``.

    ``effort[3]`` indexes an array; ``""`` is the message itself.

    Raises:
        ConfigError: If the path is malformed.
    """
    if text == "":
        return ()
    if not isinstance(text, str) or not _FIELD.fullmatch(text):
        raise ConfigError(
            f"field {text!r} is not a message field path (names joined by '.', array "
            "elements as [i]: e.g. linear_acceleration.z, effort[3])",
            field="field",
        )
    return tuple(name if name else int(index) for name, index in _PART.findall(text))


def _show(parts: Sequence[str | int]) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


@dataclass(frozen=True)
class BagSensor:
    """Where a sensor's readings are in a bag.

    Attributes:
        name: The sensor (as in the config).
        topic: The topic.
        field: The field path in the topic's messages (``""``: the only number it holds).
    """

    name: str
    topic: str
    field: str = ""


def bag_sensors(config: SGRConfig) -> list[BagSensor]:
    """The :class:`BagSensor` of every sensor of a config (its ``topic`` and ``field``).

    Raises:
        ConfigError: If a sensor has no ``topic``.
    """
    out = []
    missing = []
    for spec in config.sensors:
        if spec.topic is None:
            missing.append(spec.name)
            continue
        out.append(BagSensor(spec.name, spec.topic, spec.field or ""))
    if missing:
        raise ConfigError(
            f"reading a bag needs each sensor's topic: sensors {missing} have none (add "
            'topic = "/..." and field = "..." to their [[sensor]] tables; sgreward inspect '
            "BAG lists the topics and fields)",
            field="topic",
        )
    return out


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


# ---------------------------------------------------------------------- types and fields
def _fields_of(store: Any, msgtype: str) -> list[tuple[str, Any]]:
    fields: list[tuple[str, Any]] = store.fielddefs[msgtype][1]
    return fields


def _resolve(store: Any, msgtype: str, parts: tuple[str | int, ...]) -> str | None:
    """Check a field path against the message type: None if numeric, else what is wrong."""
    from rosbags.interfaces import Nodetype

    node: Any = (Nodetype.NAME, msgtype)
    for depth, part in enumerate(parts):
        where = _show(parts[:depth]) or "the message"
        kind, detail = node
        if isinstance(part, int):
            if kind not in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                return f"{where} is not an array, [{part}] cannot index it"
            node, length = detail
            if kind == Nodetype.ARRAY and part >= length:
                return f"{where} holds {length} elements, index {part} is past its end"
            continue
        if kind == Nodetype.NAME:
            fields = dict(_fields_of(store, detail))
            if part not in fields:
                return f"{detail} has no field {part!r} (its fields: {', '.join(fields)})"
            node = fields[part]
        elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            return f"{where} is an array: index it, e.g. {_show(parts[:depth])}[0]"
        else:
            return f"{where} is a {detail[0]}, it has no field {part!r}"
    kind, detail = node
    whole = _show(parts) or "the message"
    if kind == Nodetype.BASE:
        if detail[0] in NUMERIC_TYPES:
            return None
        return f"{whole} is a {detail[0]}, not a number"
    if kind == Nodetype.NAME:
        numeric = numeric_fields(store, detail)
        return f"{whole} is a message ({detail}), not a number: give one of its numeric fields " + (
            ", ".join(_show((*parts, *n)) for n in numeric[:12]) or "(it has none)"
        )
    return f"{whole} is an array: give one element, e.g. {whole}[0]"


def numeric_fields(
    store: Any, msgtype: str, sample: Any = None, depth: int = 0
) -> list[tuple[str | int, ...]]:
    """The numeric leaf paths of a message type; a sample message sizes its sequences."""
    from rosbags.interfaces import Nodetype

    out: list[tuple[str | int, ...]] = []
    if depth > _MAX_DEPTH:
        return out
    for name, (kind, detail) in _fields_of(store, msgtype):
        value = getattr(sample, name, None) if sample is not None else None
        if kind == Nodetype.BASE:
            if detail[0] in NUMERIC_TYPES:
                out.append((name,))
        elif kind == Nodetype.NAME:
            out += [(name, *sub) for sub in numeric_fields(store, detail, value, depth + 1)]
        else:
            (inner, inner_detail), length = detail
            if kind == Nodetype.SEQUENCE:
                length = len(value) if value is not None else 0
            if inner == Nodetype.BASE and inner_detail[0] in NUMERIC_TYPES:
                out += [(name, i) for i in range(length)]
    return out


def _read(msg: Any, parts: tuple[str | int, ...]) -> Any:
    value = msg
    for depth, part in enumerate(parts):
        if isinstance(part, int):
            if part >= len(value):
                raise IndexError(
                    f"{_show(parts[:depth])} holds {len(value)} elements in this message, "
                    f"index {part} is past its end"
                )
            value = value[part]
        else:
            value = getattr(value, part)
    return value


def _number(value: Any) -> float:
    if isinstance(value, bool | np.bool_):
        return float(value)
    if isinstance(value, int | float | np.integer | np.floating):
        return float(value)
    raise TypeError(f"is a {type(value).__name__}, not a number")


def _stamp(store: Any, msgtype: str) -> bool:
    """Whether messages of the type carry ``header.stamp`` (std_msgs/msg/Header)."""
    fields = dict(_fields_of(store, msgtype))
    header = fields.get("header")
    return header is not None and header[1] == "std_msgs/msg/Header"


# ---------------------------------------------------------------------- inspection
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


# ---------------------------------------------------------------------- the replay
@dataclass(order=True)
class _Pending:
    stamp: int
    clock: bool  # at equal stamps, the other topics' values are held before a clock input
    seq: int
    topic: str = dataclasses.field(compare=False)
    number: int = dataclasses.field(compare=False)
    values: list[float] | str = dataclasses.field(compare=False)  # readings, or a label


class BagReplay(LogReplay):
    """The actions of a bag, evaluated one by one as it is streamed (:func:`evaluate_bag`).

    Besides :class:`~sgreward.replay.log.LogReplay`'s counters: ``messages`` (read, per
    topic in ``topic_messages``), ``waiting`` (clock messages before every sensor had a
    value), ``skipped_reasons``, and ``time_source``.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        generator: SGRGenerator,
        sensors: Sequence[BagSensor],
        inputs_per_action: int | None = None,
        action_duration: float | None = None,
        action_topic: str | None = None,
        action_field: str = "data",
        skip_bad: bool = False,
        clock_topic: str | None = None,
        reorder_window: float = REORDER_WINDOW,
        chunk_rows: int = CHUNK_ROWS,
    ):
        given = [x is not None for x in (inputs_per_action, action_duration, action_topic)]
        if sum(given) != 1:
            raise ConfigError(
                "evaluate_bag: give exactly one of inputs_per_action, action_duration "
                "(seconds) or action_topic (a topic of action labels)",
                field="inputs_per_action",
            )
        if inputs_per_action is not None and (
            isinstance(inputs_per_action, bool)
            or not isinstance(inputs_per_action, int)
            or inputs_per_action < 1
        ):
            raise ConfigError(
                f"evaluate_bag: inputs_per_action must be an integer >= 1, got "
                f"{inputs_per_action!r}",
                field="inputs_per_action",
            )
        if action_duration is not None and not (
            isinstance(action_duration, int | float)
            and math.isfinite(action_duration)
            and action_duration > 0
        ):
            raise ConfigError(
                f"evaluate_bag: action_duration must be a number of seconds > 0, got "
                f"{action_duration!r}",
                field="action_duration",
            )
        if not (math.isfinite(reorder_window) and reorder_window >= 0):
            raise ConfigError(f"evaluate_bag: reorder_window must be >= 0, got {reorder_window!r}")
        names = tuple(generator.sensor_names)
        by_name = {s.name: s for s in sensors}
        missing = [n for n in names if n not in by_name]
        if missing:
            raise ConfigError(f"evaluate_bag: no topic given for sensors {missing}", field="topic")
        self.bag_sensors = [by_name[n] for n in names]
        self._parts = [parse_field(s.field) for s in self.bag_sensors]
        self.path = Path(path)
        self.generator = generator
        self.sensor_names = names
        self.inputs_per_action = inputs_per_action
        self.action_duration = None if action_duration is None else float(action_duration)
        self.action_topic = action_topic
        self.action_field = action_field
        self.action_column = action_topic  # an "action" column of labels, as for a CSV
        self.time_column = "time"
        self.skip_bad = bool(skip_bad)
        self.chunk_rows = chunk_rows
        self.clock_topic = clock_topic or self.bag_sensors[0].topic
        self.reorder_window = float(reorder_window)
        self.rows = 0
        self.skipped = 0
        self.skipped_examples: list[str] = []
        self.skipped_reasons: dict[str, int] = {}
        self.actions = 0
        self.header = names
        self.messages = 0
        self.topic_messages: dict[str, int] = {}
        self.waiting = 0
        self.before_first_label = 0
        self.time_source = ""
        self._init_warmup()
        self._it = self._run()

    relative_time = True

    def source_summary(self) -> dict[str, Any]:
        """The bag's part of ``summary.json``: time source, messages, waiting, skips."""
        out: dict[str, Any] = {
            "bag": True,
            "time": self.time_source,
            "clock_topic": self.clock_topic,
            "messages": self.messages,
            "topic_messages": dict(self.topic_messages),
            "waiting": self.waiting,
            "skipped_reasons": dict(self.skipped_reasons),
            "sources": {s.name: {"topic": s.topic, "field": s.field} for s in self.bag_sensors},
        }
        if self.action_duration is not None:
            out["action_duration"] = self.action_duration
        if self.action_topic is not None:
            out["action_topic"] = self.action_topic
            out["before_first_label"] = self.before_first_label
        return out

    def _skip(self, reason: str, message: str, column: str | None) -> None:
        self._bad(_BadRow(message, column))
        self.skipped_reasons[reason] = self.skipped_reasons.get(reason, 0) + 1

    def _check_types(self, bag: _Bag) -> tuple[dict[str, str], bool]:
        topics = bag.topics()
        known = ", ".join(sorted(topics)) or "none"
        needed = [(s.topic, f"sensor {s.name!r}") for s in self.bag_sensors]
        needed.append((self.clock_topic, "the clock topic"))
        if self.action_topic is not None:
            needed.append((self.action_topic, "the action topic"))
        for topic, who in needed:
            if topic not in topics:
                raise SensorInputError(
                    f"{self.path}: topic {topic!r} ({who}) is not in the bag; its topics: {known}"
                )
        if self.action_topic is not None and self.action_topic in {
            s.topic for s in self.bag_sensors
        }:
            raise ConfigError(
                f"evaluate_bag: the action topic {self.action_topic!r} also carries sensors; "
                "labels come from a topic of their own",
                field="action_topic",
            )
        if self.clock_topic not in {s.topic for s in self.bag_sensors}:
            raise ConfigError(
                f"evaluate_bag: the clock topic {self.clock_topic!r} carries no sensor",
                field="clock_topic",
            )
        types = {t: topics[t][0] for t, _ in needed}
        for k, (s, parts) in enumerate(zip(self.bag_sensors, self._parts, strict=True)):
            msgtype = types[s.topic]
            if not parts:  # no field: the message's only number
                numeric = numeric_fields(bag.typestore, msgtype)
                if len(numeric) != 1:
                    raise SensorInputError(
                        f"{self.path}: topic {s.topic!r} ({msgtype}), sensor {s.name!r}: give "
                        "its field; numeric fields: "
                        + (", ".join(_show(f) for f in numeric[:20]) or "none")
                    )
                self._parts[k] = numeric[0]
                continue
            problem = _resolve(bag.typestore, msgtype, parts)
            if problem is not None:
                raise SensorInputError(
                    f"{self.path}: topic {s.topic!r} field {s.field!r} (sensor {s.name!r}): "
                    f"{problem}",
                    sensor=s.name,
                )
        if self.action_topic is not None:
            self._label_parts = parse_field(self.action_field)
            problem = self._label_problem(bag, types[self.action_topic])
            if problem is not None:
                raise SensorInputError(
                    f"{self.path}: topic {self.action_topic!r} field {self.action_field!r} "
                    f"(the action labels): {problem}"
                )
        sensor_topics = {s.topic for s in self.bag_sensors}
        stamped = all(_stamp(bag.typestore, types[t]) for t in sensor_topics)
        return types, stamped

    def _label_problem(self, bag: _Bag, msgtype: str) -> str | None:
        """A label may be a number or a string (anything else is refused)."""
        problem = _resolve(bag.typestore, msgtype, self._label_parts)
        if problem is None or problem.endswith(
            (" is a string, not a number", " is a wstring, not a number")
        ):
            return None
        return problem

    def _rows(self) -> Generator[_Row, None, None]:
        with open_bag(self.path) as bag:
            types, stamped = self._check_types(bag)
            # sensors per topic: (column, field parts)
            per_topic: dict[str, list[tuple[int, tuple[str | int, ...]]]] = {}
            for j, (s, parts) in enumerate(zip(self.bag_sensors, self._parts, strict=True)):
                per_topic.setdefault(s.topic, []).append((j, parts))
            topics = list(per_topic)
            if self.action_topic is not None and self.action_topic not in per_topic:
                topics.append(self.action_topic)
            held: list[float | None] = [None] * len(self.sensor_names)
            label: str | None = None
            last_stamp: dict[str, int] = {}
            use_stamps = stamped
            heap: list[_Pending] = []
            released = -(2**63)
            window = int(self.reorder_window * 1e9)
            newest = -(2**63)
            seq = 0
            if stamped:
                self.time_source = "header stamps"
            else:
                bare = sorted(t for t in per_topic if not _stamp(bag.typestore, types[t]))
                self.time_source = f"receive time (no header on {', '.join(bare)})"
            for conn, received, raw in bag.messages(topics):
                topic = conn.topic
                self.messages += 1
                number = self.topic_messages.get(topic, 0) + 1
                self.topic_messages[topic] = number
                where = f"{self.path}: topic {topic!r}, message {number}"
                try:
                    msg = bag.deserialize(raw, conn.msgtype)
                except Exception as exc:
                    self._skip("undecodable", f"{where}: cannot decode it: {exc}", None)
                    continue
                stamp = received
                if use_stamps and topic in per_topic:
                    st = msg.header.stamp
                    stamp = int(st.sec) * 1_000_000_000 + int(st.nanosec)
                    if stamp == 0 and self.messages == 1:
                        use_stamps = False  # unset stamps: the receive time for all
                        self.time_source = "receive time (the header stamps are unset, 0)"
                        stamp = received
                    elif stamp == 0:
                        self._skip("zero stamp", f"{where}: header stamp is 0 (unset)", None)
                        continue
                elif use_stamps:  # the label topic without a header: its receive time
                    stamp = received
                values: list[float] | str
                if topic == self.action_topic:
                    try:
                        value = _read(msg, self._label_parts)
                    except (IndexError, AttributeError) as exc:
                        self._skip(
                            "missing field", f"{where} field {self.action_field!r}: {exc}", None
                        )
                        continue
                    values = str(value).strip()
                    if not values:
                        self._skip("empty label", f"{where}: empty action label", None)
                        continue
                else:
                    values = []
                    bad = False
                    for j, parts in per_topic[topic]:
                        field = self.bag_sensors[j].field
                        try:
                            v = _number(_read(msg, parts))
                        except (IndexError, AttributeError, TypeError) as exc:
                            self._skip(
                                "missing field"
                                if not isinstance(exc, TypeError)
                                else "not a number",
                                f"{where} field {field!r}: {exc}",
                                self.sensor_names[j],
                            )
                            bad = True
                            break
                        if not math.isfinite(v):
                            self._skip(
                                "not finite",
                                f"{where} field {field!r}: {v!r} is not a finite number",
                                self.sensor_names[j],
                            )
                            bad = True
                            break
                        values.append(v)
                    if bad:
                        continue
                previous = last_stamp.get(topic)
                if previous is not None and stamp < previous:
                    self._skip(
                        "out of order",
                        f"{where}: stamp {stamp / 1e9!r} s is before the previous one on the "
                        f"topic, {previous / 1e9!r} s (out of order)",
                        None,
                    )
                    continue
                if stamp < released:
                    self._skip(
                        "out of order",
                        f"{where}: stamp {stamp / 1e9!r} s comes after inputs up to "
                        f"{released / 1e9!r} s were made (later than the reorder window of "
                        f"{self.reorder_window:g} s)",
                        None,
                    )
                    continue
                last_stamp[topic] = stamp
                pending = _Pending(stamp, topic == self.clock_topic, seq, topic, number, values)
                heapq.heappush(heap, pending)
                seq += 1
                newest = max(newest, stamp)
                while heap and (not use_stamps or heap[0].stamp <= newest - window):
                    item = heapq.heappop(heap)
                    released = item.stamp
                    row = self._apply(item, per_topic, held, label)
                    if isinstance(item.values, str):
                        label = item.values
                    if row is not None:
                        yield row
            while heap:
                item = heapq.heappop(heap)
                row = self._apply(item, per_topic, held, label)
                if isinstance(item.values, str):
                    label = item.values
                if row is not None:
                    yield row

    def _apply(
        self,
        item: _Pending,
        per_topic: dict[str, list[tuple[int, tuple[str | int, ...]]]],
        held: list[float | None],
        label: str | None,
    ) -> _Row | None:
        if isinstance(item.values, str):
            return None
        for (j, _), v in zip(per_topic[item.topic], item.values, strict=True):
            held[j] = v
        if item.topic != self.clock_topic:
            return None
        if any(v is None for v in held):
            self.waiting += 1
            return None
        if self.action_topic is not None and label is None:
            self.before_first_label += 1
            return None
        self.rows += 1
        values = [float(v) for v in held if v is not None]
        return values, self.rows + 1, item.stamp / 1e9, label

    def _actions(self) -> Generator[tuple[str, Any], None, None]:
        if self.action_duration is None:
            yield from super()._actions()
            return
        count = 0
        t0: float | None = None
        current = 0
        for values, line, t, label in self._rows():
            assert t is not None
            if t0 is None:
                t0 = t
            window = math.floor((t - t0) / self.action_duration)
            if count and window != current:
                yield "end", None
                count = 0
            current = window
            yield "row", (values, line, t, label)
            count += 1
        if count:
            yield "end", None


def evaluate_bag(
    path: str | os.PathLike[str],
    generator: SGRGenerator,
    sensors: Sequence[BagSensor],
    inputs_per_action: int | None = None,
    action_duration: float | None = None,
    action_topic: str | None = None,
    action_field: str = "data",
    skip_bad: bool = False,
    clock_topic: str | None = None,
    reorder_window: float = REORDER_WINDOW,
) -> BagReplay:
    """Stream a bag through a generator, one action at a time (see the module docstring).

    Args:
        path: A rosbag2 folder or an ``.mcap`` file.
        generator: Evaluates the actions; its state carries over between them.
        sensors: Where each of the generator's sensors is (:func:`bag_sensors` of a config).
        inputs_per_action: Inputs per action; or
        action_duration: seconds per action; or
        action_topic: a topic of action labels (its ``action_field``).
        action_field: The label's field in the action topic's messages.
        skip_bad: Skip bad messages (counted) instead of raising.
        clock_topic: The topic whose messages make inputs (default: the first sensor's).
        reorder_window: Seconds of header stamps held to merge topics in stamp order.

    Returns:
        A :class:`BagReplay` (an iterator of :class:`~sgreward.replay.log.ActionRecord`).
    """
    return BagReplay(
        path,
        generator,
        sensors,
        inputs_per_action,
        action_duration,
        action_topic,
        action_field,
        skip_bad,
        clock_topic,
        reorder_window,
    )


def read_bag_blocks(
    path: str | os.PathLike[str],
    sensors: Sequence[BagSensor],
    inputs_per_action: int | None = None,
    action_duration: float | None = None,
    action_topic: str | None = None,
    action_field: str = "data",
    skip_bad: bool = False,
    clock_topic: str | None = None,
) -> BagReplay:
    """A bag's actions as raw blocks (``reader.blocks()``), read as :func:`evaluate_bag` reads."""
    names = _SensorNames(tuple(s.name for s in sensors))
    return BagReplay(
        path,
        names,  # type: ignore[arg-type]
        sensors,
        inputs_per_action,
        action_duration,
        action_topic,
        action_field,
        skip_bad,
        clock_topic,
    )
