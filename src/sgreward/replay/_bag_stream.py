"""The message stream of a bag replay: values read per message, topics merged in order.

Each message of a sensor topic gives its sensors' values (:func:`sensor_values`), each of
the label topic an action label (:func:`label_value`); a message that cannot give them is
skipped or refused (:class:`SkipMessage`, with the reason counted in the summary).
Messages are merged across topics in the order of their header stamps
(:func:`header_stamp`) through a reorder window of ``reorder_window`` seconds
(:class:`Reorder`: at equal stamps the other topics' values come before a clock input),
or in the bag's receive order. :func:`duration_actions` cuts the inputs into actions of a
fixed duration (:func:`check_cuts` checks how they are cut). The replay that drives them
is :mod:`sgreward.replay.bag`.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from collections.abc import Generator, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from sgreward.errors import ConfigError
from sgreward.replay._bag_schema import BagSensor, as_number, read_field
from sgreward.replay.actions import Row, check_inputs_per_action

#: Default seconds of stamps held to merge topics in stamp order.
REORDER_WINDOW = 1.0
#: The reorder window's range, seconds: the window holds its messages in memory.
REORDER_RANGE = (0.0, 3600.0)
#: An action's duration, seconds: from a nanosecond (a stamp's unit) to about 31 years,
#: so that an input's window number, ``(t - t0) / seconds``, stays an exact integer.
DURATION_RANGE = (1e-9, 1e9)
#: Inputs per action (each action's inputs are held until it is evaluated).
INPUTS_RANGE = (1, 10**9)


@dataclass(order=True)
class Pending:
    """A message's values, waiting in the reorder window (ordered by stamp, then clock)."""

    stamp: int
    clock: bool  # at equal stamps, the other topics' values are held before a clock input
    seq: int
    topic: str = dataclasses.field(compare=False)
    number: int = dataclasses.field(compare=False)
    values: list[float] | str = dataclasses.field(compare=False)  # readings, or a label


class SkipMessage(Exception):
    """A bad message: why (``reason``, counted), its message, and the sensor's column."""

    def __init__(self, reason: str, message: str, column: str | None):
        super().__init__(message)
        self.reason = reason
        self.column = column


def header_stamp(msg: Any) -> int:
    """A message's ``header.stamp`` in nanoseconds."""
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def label_value(msg: Any, parts: tuple[str | int, ...], where: str, field: str) -> str:
    """The action label a message of the label topic holds (stripped, not empty).

    Raises:
        SkipMessage: If the field is missing in this message or the label is empty.
    """
    try:
        value = read_field(msg, parts)
    except (IndexError, AttributeError) as exc:
        raise SkipMessage("missing field", f"{where} field {field!r}: {exc}", None) from None
    label = str(value).strip()
    if not label:
        raise SkipMessage("empty label", f"{where}: empty action label", None)
    return label


def sensor_values(
    msg: Any,
    columns: Sequence[tuple[int, tuple[str | int, ...]]],
    sensors: Sequence[BagSensor],
    names: Sequence[str],
    where: str,
) -> list[float]:
    """The values of the sensors on a message's topic, in the order of ``columns``.

    Args:
        msg: The deserialized message.
        columns: ``(sensor index, field path)`` of each sensor on its topic.
        sensors: Every sensor's :class:`~sgreward.replay._bag_schema.BagSensor`.
        names: Every sensor's name.
        where: The message, for the errors.

    Raises:
        SkipMessage: If a field is missing in this message (a sequence too short), not
            a number, or not finite.
    """
    values = []
    for j, parts in columns:
        field = sensors[j].field
        try:
            v = as_number(read_field(msg, parts))
        except (IndexError, AttributeError, TypeError) as exc:
            raise SkipMessage(
                "missing field" if not isinstance(exc, TypeError) else "not a number",
                f"{where} field {field!r}: {exc}",
                names[j],
            ) from None
        if not math.isfinite(v):
            raise SkipMessage(
                "not finite", f"{where} field {field!r}: {v!r} is not a finite number", names[j]
            )
        values.append(v)
    return values


class Reorder:
    """The topics' messages merged in stamp order through a reorder window.

    A message is held until a stamp ``window`` seconds later has been seen (with
    ``use_stamps`` false, the receive order: released at once); one stamped before the
    previous one on its topic, or before what was already released, is refused.
    """

    def __init__(self, reorder_window: float, use_stamps: bool):
        self.reorder_window = reorder_window
        self.use_stamps = use_stamps
        self.window = int(reorder_window * 1e9)
        self.heap: list[Pending] = []
        self.released = -(2**63)
        self.newest = -(2**63)
        self.seq = 0
        self.last_stamp: dict[str, int] = {}

    def check(self, topic: str, stamp: int, where: str) -> None:
        """Refuse a stamp out of order on its topic, or too late for the window.

        Raises:
            SkipMessage: If so (reason "out of order").
        """
        previous = self.last_stamp.get(topic)
        if previous is not None and stamp < previous:
            raise SkipMessage(
                "out of order",
                f"{where}: stamp {stamp / 1e9!r} s is before the previous one on the "
                f"topic, {previous / 1e9!r} s (out of order)",
                None,
            )
        if stamp < self.released:
            raise SkipMessage(
                "out of order",
                f"{where}: stamp {stamp / 1e9!r} s comes after inputs up to "
                f"{self.released / 1e9!r} s were made (later than the reorder window of "
                f"{self.reorder_window:g} s)",
                None,
            )

    def push(
        self, stamp: int, clock: bool, topic: str, number: int, values: list[float] | str
    ) -> None:
        """Hold a checked message's values."""
        self.last_stamp[topic] = stamp
        heapq.heappush(self.heap, Pending(stamp, clock, self.seq, topic, number, values))
        self.seq += 1
        self.newest = max(self.newest, stamp)

    def ready(self) -> Iterator[Pending]:
        """The held messages the window releases now, in order."""
        while self.heap and (
            not self.use_stamps or self.heap[0].stamp <= self.newest - self.window
        ):
            item = heapq.heappop(self.heap)
            self.released = item.stamp
            yield item

    def drain(self) -> Iterator[Pending]:
        """Every message still held, in order (the bag has ended)."""
        while self.heap:
            yield heapq.heappop(self.heap)


def duration_actions(rows: Iterable[Row], seconds: float) -> Generator[tuple[str, Any], None, None]:
    """Inputs cut into actions of ``seconds`` each, from the first input's time.

    Yields:
        ``("row", row)`` per input and ``("end", None)`` per action, as
        :meth:`sgreward.replay.actions._ActionReplay._actions` does.
    """
    count = 0
    t0: float | None = None
    current = 0
    for values, line, t, label in rows:
        assert t is not None
        if t0 is None:
            t0 = t
        window = math.floor((t - t0) / seconds)
        if count and window != current:
            yield "end", None
            count = 0
        current = window
        yield "row", (values, line, t, label)
        count += 1
    if count:
        yield "end", None


def _seconds(name: str, value: object, bounds: tuple[float, float], why: str) -> None:
    low, high = bounds
    number = value if isinstance(value, int | float) and not isinstance(value, bool) else None
    if number is None or not (math.isfinite(number) and low <= number <= high):
        raise ConfigError(
            f"evaluate_bag: {name} must be >= {low:g} and <= {high:g} seconds ({why}), "
            f"got {value!r}",
            field=name,
        )


def check_cuts(
    inputs_per_action: int | None,
    action_duration: float | None,
    action_topic: str | None,
    reorder_window: float,
) -> None:
    """Check how a bag's inputs are cut into actions, and the reorder window.

    Raises:
        ConfigError: Unless exactly one of ``inputs_per_action`` (an integer in
            :data:`INPUTS_RANGE`), ``action_duration`` (seconds in :data:`DURATION_RANGE`)
            and ``action_topic`` is given, or if ``reorder_window`` is not a number of
            seconds in :data:`REORDER_RANGE`; each message gives the range.
    """
    given = [x is not None for x in (inputs_per_action, action_duration, action_topic)]
    if sum(given) != 1:
        raise ConfigError(
            "evaluate_bag: give exactly one of inputs_per_action, action_duration "
            "(seconds) or action_topic (a topic of action labels)",
            field="inputs_per_action",
        )
    check_inputs_per_action("evaluate_bag", inputs_per_action)
    if inputs_per_action is not None and inputs_per_action > INPUTS_RANGE[1]:
        raise ConfigError(
            f"evaluate_bag: inputs_per_action must be an integer in [1, {INPUTS_RANGE[1]}], "
            f"got {inputs_per_action!r}",
            field="inputs_per_action",
        )
    if action_duration is not None:
        _seconds("action_duration", action_duration, DURATION_RANGE, "a nanosecond to 31 years")
    _seconds("reorder_window", reorder_window, REORDER_RANGE, "its messages are held in memory")
    if action_topic is not None and not isinstance(action_topic, str):
        raise ConfigError(
            f"evaluate_bag: action_topic must be a topic name, got {action_topic!r}",
            field="action_topic",
        )
