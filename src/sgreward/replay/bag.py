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
summary). A bag whose storage fails while it streams (a truncated sqlite3 database, a bad
MCAP chunk) raises the same error naming the file and the message it stopped at, or with
``skip_bad=True`` keeps the actions before the damage and counts the rest as one skip
(reason ``damaged tail``). Every file of the bag must be a regular file, and
``metadata.yaml`` valid (:mod:`sgreward.replay._bag_file`).

The bag is streamed: memory does not grow with its length (rosbags reads the sqlite3
rows and MCAP chunks one at a time; a row holds floats; the reorder window holds the
messages of ``reorder_window`` seconds). :func:`inspect_bag` lists topics, types, counts
and numeric fields (``sgreward inspect BAG``).

``first_line`` and ``last_line`` of an :class:`~sgreward.replay.log.ActionRecord` from a
bag number the inputs as the lines of the equivalent CSV log would (1 is the header, the
first input is 2), so a bag and the CSV of the same readings give identical
``actions.csv``; ``t_start`` and ``t_end`` are the inputs' times in seconds.

This module is the replay (:class:`BagReplay`, :func:`evaluate_bag`); the bag on disk is
:mod:`sgreward.replay._bag_file`, its topics and fields :mod:`sgreward.replay._bag_schema`,
the message stream :mod:`sgreward.replay._bag_stream` (their public names are re-exported
here).
"""

from __future__ import annotations

import os
from collections.abc import Generator, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from sgreward.engines import SGRGenerator
from sgreward.errors import ConfigError, SensorInputError
from sgreward.replay._bag_file import BagDamaged, BagFile, TopicInfo, inspect_bag, is_bag, open_bag
from sgreward.replay._bag_schema import NUMERIC_TYPES as NUMERIC_TYPES
from sgreward.replay._bag_schema import (
    BagSensor,
    bag_sensors,
    check_sources,
    has_stamp,
    parse_field,
)
from sgreward.replay._bag_schema import numeric_fields as numeric_fields
from sgreward.replay._bag_stream import REORDER_WINDOW as REORDER_WINDOW
from sgreward.replay._bag_stream import (
    Pending,
    Reorder,
    SkipMessage,
    check_cuts,
    duration_actions,
    header_stamp,
    label_value,
    sensor_values,
)
from sgreward.replay.actions import CHUNK_ROWS, BadRow, Row, SensorNames
from sgreward.replay.log import LogReplay

__all__ = [
    "BagReading",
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


@dataclass(frozen=True)
class BagReading:
    """How a bag's messages become actions, validated on construction.

    Attributes:
        inputs_per_action: Inputs per action; or
        action_duration: seconds per action; or
        action_topic: a topic of action labels (its ``action_field``). Exactly one of the three.
        action_field: The label's field in the action topic's messages.
        skip_bad: Skip bad messages (counted) instead of raising.
        clock_topic: The topic whose messages make inputs (default: the first sensor's).
        reorder_window: Seconds of header stamps held to merge topics in stamp order.

    Every number is checked against a range its arithmetic can hold, with the range in
    the message (``action_duration`` 1e-9 to 1e9 s, ``reorder_window`` 0 to 3600 s,
    ``inputs_per_action`` 1 to 1e9), so a command line gets the checks with the reading.

    Raises:
        ConfigError: See :func:`~sgreward.replay._bag_stream.check_cuts`.
    """

    inputs_per_action: int | None = None
    action_duration: float | None = None
    action_topic: str | None = None
    action_field: str = "data"
    skip_bad: bool = False
    clock_topic: str | None = None
    reorder_window: float = REORDER_WINDOW

    def __post_init__(self) -> None:
        check_cuts(
            self.inputs_per_action, self.action_duration, self.action_topic, self.reorder_window
        )
        for name in ("action_field", "clock_topic"):
            value = getattr(self, name)
            if not (value is None and name == "clock_topic") and not isinstance(value, str):
                raise ConfigError(f"evaluate_bag: {name} must be text, got {value!r}", field=name)


#: The keyword options of :func:`evaluate_bag` and :func:`read_bag_blocks`.
_OPTIONS = tuple(f.name for f in fields(BagReading))

#: Sensors per topic: ``(sensor index, field path)``.
_PerTopic = dict[str, list[tuple[int, tuple[str | int, ...]]]]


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
        reading: BagReading,
        chunk_rows: int = CHUNK_ROWS,
    ):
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
        self.reading = reading
        self.inputs_per_action = reading.inputs_per_action
        duration = reading.action_duration
        self.action_duration = None if duration is None else float(duration)
        self.action_topic = reading.action_topic
        self.action_field = reading.action_field
        self.action_column = reading.action_topic  # a column of labels, as for a CSV
        self.time_column = "time"
        self.skip_bad = bool(reading.skip_bad)
        self.chunk_rows = chunk_rows
        self.clock_topic = reading.clock_topic or self.bag_sensors[0].topic
        self.reorder_window = float(reading.reorder_window)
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
        self._label_parts: tuple[str | int, ...] = ()
        self._held: list[float | None] = []  # each sensor's latest value (sample and hold)
        self._label: str | None = None  # the latest action label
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
        """A bad message: refused, or skipped and counted by reason."""
        self._bad(BadRow(message, column))
        self.skipped_reasons[reason] = self.skipped_reasons.get(reason, 0) + 1

    def _rows(self) -> Generator[Row, None, None]:
        """The bag's inputs: ``(values, line, time, label)`` per clock message (sample and hold).

        The topics and fields are checked first
        (:func:`~sgreward.replay._bag_schema.check_sources`); then every message is read
        (:meth:`_take`), merged in order (the reorder window,
        :class:`~sgreward.replay._bag_stream._Reorder`) and applied (:meth:`_apply`).
        """
        with open_bag(self.path) as bag:
            types, stamped, self._parts, self._label_parts = check_sources(
                self.path,
                bag.topics(),
                bag.typestore,
                self.bag_sensors,
                self._parts,
                self.clock_topic,
                self.action_topic,
                self.action_field,
            )
            per_topic: _PerTopic = {}
            for j, (s, parts) in enumerate(zip(self.bag_sensors, self._parts, strict=True)):
                per_topic.setdefault(s.topic, []).append((j, parts))
            topics = list(per_topic)
            if self.action_topic is not None and self.action_topic not in per_topic:
                topics.append(self.action_topic)
            self._held = [None] * len(self.sensor_names)
            self._label = None
            order = Reorder(self.reorder_window, stamped)
            if stamped:
                self.time_source = "header stamps"
            else:
                bare = sorted(t for t in per_topic if not has_stamp(bag.typestore, types[t]))
                self.time_source = f"receive time (no header on {', '.join(bare)})"
            try:
                for conn, received, raw in bag.messages(topics):
                    skip: SkipMessage | None = None
                    try:
                        self._take(bag, conn, received, raw, per_topic, order)
                    except SkipMessage as exc:
                        skip = exc
                    if skip is not None:
                        self._skip(skip.reason, str(skip), skip.column)
                        continue
                    for item in order.ready():
                        row = self._apply(item, per_topic)
                        if row is not None:
                            yield row
            except BagDamaged as exc:  # the rest of the bag cannot be read
                if not self.skip_bad:
                    raise SensorInputError(
                        f"{exc} (pass --skip-bad / skip_bad=True to keep the actions before "
                        "the damage)"
                    ) from None
                self._skip("damaged tail", str(exc), None)
            for item in order.drain():
                row = self._apply(item, per_topic)
                if row is not None:
                    yield row

    def _take(
        self,
        bag: BagFile,
        conn: Any,
        received: int,
        raw: bytes,
        per_topic: _PerTopic,
        order: Reorder,
    ) -> None:
        """Read one message (counted) and hold its values in the reorder window.

        Its time is its header stamp when every sensor topic has one (the label topic
        without a header: its receive time), else its receive time; a first message
        stamped 0 switches every topic to the receive time.

        Raises:
            SkipMessage: If it cannot be decoded, has a stamp of 0, lacks a field, holds
                no finite number, or comes out of order.
        """
        topic = conn.topic
        self.messages += 1
        number = self.topic_messages.get(topic, 0) + 1
        self.topic_messages[topic] = number
        where = f"{self.path}: topic {topic!r}, message {number}"
        try:
            msg = bag.deserialize(raw, conn.msgtype)
        except Exception as exc:
            raise SkipMessage("undecodable", f"{where}: cannot decode it: {exc}", None) from None
        stamp = received
        if order.use_stamps and topic in per_topic:
            stamp = header_stamp(msg)
            if stamp == 0 and self.messages == 1:
                order.use_stamps = False  # unset stamps: the receive time for all
                self.time_source = "receive time (the header stamps are unset, 0)"
                stamp = received
            elif stamp == 0:
                raise SkipMessage("zero stamp", f"{where}: header stamp is 0 (unset)", None)
        values: list[float] | str
        if topic == self.action_topic:
            values = label_value(msg, self._label_parts, where, self.action_field)
        else:
            values = sensor_values(
                msg, per_topic[topic], self.bag_sensors, self.sensor_names, where
            )
        order.check(topic, stamp, where)
        order.push(stamp, topic == self.clock_topic, topic, number, values)

    def _apply(self, item: Pending, per_topic: _PerTopic) -> Row | None:
        """A released message: a new label, held values, and for a clock message an input.

        No input is made before every sensor has a value (``waiting``) or, with an
        action topic, before its first label (``before_first_label``).
        """
        if isinstance(item.values, str):
            self._label = item.values
            return None
        held = self._held
        for (j, _), v in zip(per_topic[item.topic], item.values, strict=True):
            held[j] = v
        if item.topic != self.clock_topic:
            return None
        if any(v is None for v in held):
            self.waiting += 1
            return None
        if self.action_topic is not None and self._label is None:
            self.before_first_label += 1
            return None
        self.rows += 1
        values = [float(v) for v in held if v is not None]
        return values, self.rows + 1, item.stamp / 1e9, self._label

    def _actions(self) -> Generator[tuple[str, Any], None, None]:
        """Actions by count or label (as a CSV's), or of ``action_duration`` seconds."""
        if self.action_duration is None:
            yield from super()._actions()
            return
        yield from duration_actions(self._rows(), self.action_duration)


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
    reading: BagReading | None = None,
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
        reading: All of the above in one :class:`BagReading` (then leave them out).

    Returns:
        A :class:`BagReplay` (an iterator of :class:`~sgreward.replay.log.ActionRecord`).
    """
    here = locals()  # the keyword options, named as BagReading's fields
    options = {name: here[name] for name in _OPTIONS}
    return BagReplay(path, generator, sensors, _reading(reading, options, "evaluate_bag"))


def read_bag_blocks(
    path: str | os.PathLike[str],
    sensors: Sequence[BagSensor],
    inputs_per_action: int | None = None,
    action_duration: float | None = None,
    action_topic: str | None = None,
    action_field: str = "data",
    skip_bad: bool = False,
    clock_topic: str | None = None,
    reorder_window: float = REORDER_WINDOW,
    reading: BagReading | None = None,
) -> BagReplay:
    """A bag's actions as raw blocks (``reader.blocks()``), read as :func:`evaluate_bag` reads."""
    here = locals()  # the keyword options, named as BagReading's fields
    options = {name: here[name] for name in _OPTIONS}
    names = SensorNames(tuple(s.name for s in sensors))
    reading = _reading(reading, options, "read_bag_blocks")
    return BagReplay(path, names, sensors, reading)  # type: ignore[arg-type]


def _reading(reading: BagReading | None, options: dict[str, Any], caller: str) -> BagReading:
    """``reading``, or one of the keyword ``options``; a reading and options at once: refused."""
    if reading is None:
        return BagReading(**options)
    defaults = {f.name: f.default for f in fields(BagReading)}
    given = sorted(k for k, v in options.items() if v != defaults[k])
    if given:
        raise ConfigError(f"{caller}: give reading or {given}, not both", field=given[0])
    return reading
