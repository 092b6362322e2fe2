"""Where a sensor's readings are in a bag: topics, field paths, and the message types.

A sensor of a config names a ``topic`` and a ``field``, a path into the topic's messages
(``linear_acceleration.z``, ``effort[3]``; :func:`parse_field`), collected as
:class:`BagSensor` (:func:`bag_sensors`). Before any message is read, each path is checked
against the bag's message definitions (:func:`check_sources`: an unknown topic, a missing
field, an index past a fixed array's end, or a value that is not a number is refused,
naming what the type offers, :func:`numeric_fields`, which visits at most
:data:`MAX_FIELDS_VISITED` fields, however far the type fans out); per message,
:func:`read_field` and :func:`as_number` take the value. The bag itself is
:mod:`sgreward.replay._bag_file`; the replay :mod:`sgreward.replay.bag`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sgreward.config import SGRConfig
from sgreward.errors import ConfigError, SensorInputError

#: Base types read as numbers (``bool`` as 0/1: its message type says it is one).
NUMERIC_TYPES = frozenset(
    {"bool", "byte", "char", "octet", "float32", "float64"}
    | {f"{s}int{b}" for s in ("", "u") for b in (8, 16, 32, 64)}
)
_FIELD = re.compile(r"[A-Za-z_]\w*(?:\[\d+\])*(?:\.[A-Za-z_]\w*(?:\[\d+\])*)*", re.ASCII)
_PART = re.compile(r"([A-Za-z_]\w*)|\[(\d+)\]", re.ASCII)
_MAX_DEPTH = 8
#: Most fields (and sequence elements) one listing of a type's numeric fields visits: a
#: definition of a few hundred bytes can fan out to millions of paths (9 levels of 7
#: sub-messages), so a listing stops there and says so (:func:`field_listing`).
MAX_FIELDS_VISITED = 100_000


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


def show_path(parts: Sequence[str | int]) -> str:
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


def _fields_of(store: Any, msgtype: str) -> list[tuple[str, Any]]:
    fields: list[tuple[str, Any]] = store.fielddefs[msgtype][1]
    return fields


def undefined_types(store: Any, msgtypes: set[str]) -> dict[str, str]:
    """``{message type: a type it uses that the typestore lacks}``, for the types lacking one.

    Each distinct type is visited once, so a fan-out costs nothing here.
    """
    from rosbags.interfaces import Nodetype

    lacking: dict[str, str | None] = {}

    def missing(msgtype: str, stack: tuple[str, ...]) -> str | None:
        if msgtype in lacking:
            return lacking[msgtype]
        if msgtype not in store.fielddefs:
            lacking[msgtype] = msgtype
            return msgtype
        lacking[msgtype] = None  # a type that uses itself is not a missing one
        for _, (kind, detail) in _fields_of(store, msgtype):
            if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                kind, detail = detail[0]
            if kind == Nodetype.NAME and detail not in stack:
                found = missing(detail, (*stack, msgtype))
                if found is not None:
                    lacking[msgtype] = found
                    return found
        return None

    out = {t: missing(t, ()) for t in sorted(msgtypes)}
    return {t: m for t, m in out.items() if m is not None}


def _resolve(store: Any, msgtype: str, parts: tuple[str | int, ...]) -> str | None:
    """Check a field path against the message type: None if numeric, else what is wrong."""
    from rosbags.interfaces import Nodetype

    node: Any = (Nodetype.NAME, msgtype)
    for depth, part in enumerate(parts):
        where = show_path(parts[:depth]) or "the message"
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
            return f"{where} is an array: index it, e.g. {show_path(parts[:depth])}[0]"
        else:
            return f"{where} is a {detail[0]}, it has no field {part!r}"
    kind, detail = node
    whole = show_path(parts) or "the message"
    if kind == Nodetype.BASE:
        if detail[0] in NUMERIC_TYPES:
            return None
        return f"{whole} is a {detail[0]}, not a number"
    if kind == Nodetype.NAME:
        numeric = numeric_fields(store, detail, limit=12)
        return f"{whole} is a message ({detail}), not a number: give one of its numeric fields " + (
            ", ".join(show_path((*parts, *n)) for n in numeric[:12]) or "(it has none)"
        )
    return f"{whole} is an array: give one element, e.g. {whole}[0]"


def numeric_fields(
    store: Any, msgtype: str, sample: Any = None, limit: int | None = None
) -> list[tuple[str | int, ...]]:
    """The numeric leaf paths of a message type; a sample message sizes its sequences.

    At most ``limit`` paths, from at most :data:`MAX_FIELDS_VISITED` fields visited
    (:func:`field_listing` says whether the listing is complete).
    """
    return field_listing(store, msgtype, sample, limit)[0]


def field_listing(
    store: Any, msgtype: str, sample: Any = None, limit: int | None = None
) -> tuple[list[tuple[str | int, ...]], bool]:
    """:func:`numeric_fields`, and whether it is complete (False: a bound stopped it)."""
    out: list[tuple[str | int, ...]] = []
    budget = [MAX_FIELDS_VISITED, -1 if limit is None else limit]
    complete = _walk(store, msgtype, sample, 0, (), out, budget)
    return out, complete


def _walk(
    store: Any,
    msgtype: str,
    sample: Any,
    depth: int,
    prefix: tuple[str | int, ...],
    out: list[tuple[str | int, ...]],
    budget: list[int],
) -> bool:
    """Append the numeric leaves under ``prefix``; False once a bound is reached.

    ``budget`` is ``[fields left to visit, paths left to list (-1: no bound)]``.
    """
    from rosbags.interfaces import Nodetype

    if depth > _MAX_DEPTH or msgtype not in store.fielddefs:
        return True

    def add(path: tuple[str | int, ...]) -> bool:
        out.append(path)
        budget[1] -= 1
        return budget[1] != 0

    for name, (kind, detail) in _fields_of(store, msgtype):
        budget[0] -= 1
        if budget[0] < 0:
            return False
        value = getattr(sample, name, None) if sample is not None else None
        if kind == Nodetype.BASE:
            if detail[0] in NUMERIC_TYPES and not add((*prefix, name)):
                return False
        elif kind == Nodetype.NAME:
            if not _walk(store, detail, value, depth + 1, (*prefix, name), out, budget):
                return False
        else:
            (inner, inner_detail), length = detail
            if kind == Nodetype.SEQUENCE:
                length = len(value) if value is not None else 0
            if inner == Nodetype.BASE and inner_detail[0] in NUMERIC_TYPES:
                for i in range(length):
                    budget[0] -= 1
                    if budget[0] < 0 or not add((*prefix, name, i)):
                        return False
    return True


def read_field(msg: Any, parts: tuple[str | int, ...]) -> Any:
    value = msg
    for depth, part in enumerate(parts):
        if isinstance(part, int):
            if part >= len(value):
                raise IndexError(
                    f"{show_path(parts[:depth])} holds {len(value)} elements in this message, "
                    f"index {part} is past its end"
                )
            value = value[part]
        else:
            value = getattr(value, part)
    return value


def as_number(value: Any) -> float:
    if isinstance(value, bool | np.bool_):
        return float(value)
    if isinstance(value, int | float | np.integer | np.floating):
        return float(value)
    raise TypeError(f"is a {type(value).__name__}, not a number")


def has_stamp(store: Any, msgtype: str) -> bool:
    """Whether messages of the type carry ``header.stamp`` (std_msgs/msg/Header)."""
    fields = dict(_fields_of(store, msgtype))
    header = fields.get("header")
    return header is not None and header[1] == "std_msgs/msg/Header"


def check_sources(
    path: Path,
    topics: dict[str, tuple[str, int]],
    store: Any,
    sensors: Sequence[BagSensor],
    parts: Sequence[tuple[str | int, ...]],
    clock_topic: str,
    action_topic: str | None,
    action_field: str,
) -> tuple[dict[str, str], bool, list[tuple[str | int, ...]], tuple[str | int, ...]]:
    """Check every topic and field against the bag before a message is read.

    Args:
        path: The bag (for the messages).
        topics: ``{topic: (message type, count)}`` of the bag.
        store: The bag's typestore.
        sensors: Where each sensor is.
        parts: Each sensor's parsed field path (``()``: the message's only number).
        clock_topic: The topic whose messages make inputs.
        action_topic: A topic of action labels, if actions are cut by one.
        action_field: The label's field in the action topic's messages.

    Returns:
        The message type per topic used, whether every sensor topic has a header stamp,
        each sensor's field path (an empty one resolved), and the label's field path.

    Raises:
        SensorInputError: On a topic not in the bag, or a field that is not a number of
            its type (not a number or a string, for the label).
        ConfigError: If the action topic carries sensors or the clock topic none.
    """
    known = ", ".join(sorted(topics)) or "none"
    needed = [(s.topic, f"sensor {s.name!r}") for s in sensors]
    needed.append((clock_topic, "the clock topic"))
    if action_topic is not None:
        needed.append((action_topic, "the action topic"))
    for topic, who in needed:
        if topic not in topics:
            raise SensorInputError(
                f"{path}: topic {topic!r} ({who}) is not in the bag; its topics: {known}"
            )
    sensor_topics = {s.topic for s in sensors}
    if action_topic is not None and action_topic in sensor_topics:
        raise ConfigError(
            f"evaluate_bag: the action topic {action_topic!r} also carries sensors; "
            "labels come from a topic of their own",
            field="action_topic",
        )
    if clock_topic not in sensor_topics:
        raise ConfigError(
            f"evaluate_bag: the clock topic {clock_topic!r} carries no sensor",
            field="clock_topic",
        )
    types = {t: topics[t][0] for t, _ in needed}
    for topic, msgtype in types.items():
        lacking = undefined_types(store, {msgtype}).get(msgtype)
        if lacking is not None:
            what = msgtype if lacking == msgtype else f"{msgtype} uses {lacking}, which"
            raise SensorInputError(
                f"{path}: topic {topic!r}: its message type {what} is not defined in the bag "
                "nor a standard ROS 2 type (record the bag with its message definitions)"
            )
    resolved = list(parts)
    for k, (s, sensor_parts) in enumerate(zip(sensors, parts, strict=True)):
        msgtype = types[s.topic]
        if not sensor_parts:  # no field: the message's only number
            numeric = numeric_fields(store, msgtype, limit=21)
            if len(numeric) != 1:
                raise SensorInputError(
                    f"{path}: topic {s.topic!r} ({msgtype}), sensor {s.name!r}: give "
                    "its field; numeric fields: "
                    + (", ".join(show_path(f) for f in numeric[:20]) or "none")
                )
            resolved[k] = numeric[0]
            continue
        problem = _resolve(store, msgtype, sensor_parts)
        if problem is not None:
            raise SensorInputError(
                f"{path}: topic {s.topic!r} field {s.field!r} (sensor {s.name!r}): {problem}",
                sensor=s.name,
            )
    label_parts: tuple[str | int, ...] = ()
    if action_topic is not None:
        label_parts = parse_field(action_field)
        problem = _label_problem(store, types[action_topic], label_parts)
        if problem is not None:
            raise SensorInputError(
                f"{path}: topic {action_topic!r} field {action_field!r} "
                f"(the action labels): {problem}"
            )
    stamped = all(has_stamp(store, types[t]) for t in sensor_topics)
    return types, stamped, resolved, label_parts


def _label_problem(store: Any, msgtype: str, parts: tuple[str | int, ...]) -> str | None:
    """A label may be a number or a string (anything else is refused)."""
    problem = _resolve(store, msgtype, parts)
    if problem is None or problem.endswith(
        (" is a string, not a number", " is a wstring, not a number")
    ):
        return None
    return problem
