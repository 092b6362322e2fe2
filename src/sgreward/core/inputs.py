"""The rules of sensor input: what both engines accept, and how they read it.

:class:`ReadingRules` is the one path through which every engine accepts sensor input,
raising :class:`~sgreward.errors.SensorInputError` naming the sensor and the input;
:func:`real_array` reads numbers without silent coercion. The compiled kernels read the
same rules as a table (:meth:`ReadingRules.table`, :mod:`sgreward.core.action`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sgreward._types import BoolArray, FloatArray, IntArray
from sgreward._validation import FLOAT_MAX
from sgreward.errors import SensorInputError

_FLOAT64 = np.dtype(np.float64)  # native float64; numpy keeps one such dtype object

__all__ = ["ReadingRules", "real_array"]


class _RangedSensor(Protocol):
    @property
    def name(self) -> str: ...
    @property
    def min(self) -> float: ...
    @property
    def max(self) -> float: ...
    @property
    def out_of_range(self) -> str: ...
    @property
    def clip_bounds(self) -> tuple[float, float]: ...


@dataclass(frozen=True)
class ReadingRules:
    """What both engines accept as sensor input, and how they read it (one shared path).

    Accepted: real numbers (integer or floating dtypes, Python ints and floats), finite,
    in a block ``(n_inputs, n_sensors)``, a reading ``(n_sensors,)`` (one input, also
    where a block is asked for) or a mapping ``{name: values}``. Refused with
    :class:`~sgreward.errors.SensorInputError`, before any state changes: NaN or inf,
    booleans, complex numbers, dates, strings and bytes, masked arrays, unknown or missing
    sensors, wrong shapes, no inputs. A reading outside a sensor's ``[min, max]`` is
    counted, and clipped to the range (``out_of_range = "clip"``), refused (``"error"``)
    or kept, saturating only far beyond it (``"keep"``,
    :attr:`~sgreward.core.sensor.SensorSpec.clip_bounds`).

    Attributes:
        names: Sensor names, in column order.
        lo: Each sensor's ``min``, shape ``(n_sensors,)``.
        hi: Each sensor's ``max``, shape ``(n_sensors,)``.
        strict: Whether each sensor refuses out-of-range readings, shape ``(n_sensors,)``.
        low: Where each sensor's readings saturate, from below, shape ``(n_sensors,)``.
        high: The same from above, shape ``(n_sensors,)``.
    """

    names: tuple[str, ...]
    lo: FloatArray
    hi: FloatArray
    strict: BoolArray
    low: FloatArray
    high: FloatArray

    @classmethod
    def from_specs(cls, specs: Sequence[_RangedSensor]) -> ReadingRules:
        """Rules for sensors with ``name``, ``min``, ``max`` and ``out_of_range``."""
        return cls(
            tuple(s.name for s in specs),
            np.array([s.min for s in specs], dtype=np.float64),
            np.array([s.max for s in specs], dtype=np.float64),
            np.array([s.out_of_range == "error" for s in specs], dtype=np.bool_),
            np.array([s.clip_bounds[0] for s in specs], dtype=np.float64),
            np.array([s.clip_bounds[1] for s in specs], dtype=np.float64),
        )

    def check(self, readings: object, single: bool) -> tuple[FloatArray, IntArray]:
        """Validate readings; returns the block ``(n_inputs, n_sensors)`` and range counts.

        Args:
            readings: A block, a single reading, or a mapping of either by sensor name.
            single: One input per sensor (``observe``) rather than a block.

        Returns:
            ``(block, clipped)``: float64 block within every sensor's ``clip_bounds``, and
            how many inputs of each sensor were outside its ``[min, max]``, shape
            ``(n_sensors,)``.

        Raises:
            SensorInputError: Naming the sensor and the input where one can be named.
        """
        block = self._as_block(readings, single)
        what = "reading" if single else "block"
        if block.shape[0] == 0:
            raise SensorInputError(f"{what} holds no inputs; an action needs at least one")
        bad = ~np.isfinite(block)
        if bad.any():
            index, column = (int(i) for i in np.argwhere(bad)[0])
            raise self._error(
                column,
                None if single else index,
                f"is {float(block[index, column])}; readings must be finite numbers (drop or "
                "impute missing samples before passing them)",
            )
        outside = (block < self.lo) | (block > self.hi)
        clipped = outside.sum(axis=0).astype(np.int64)
        if clipped.any():
            refused = outside & self.strict
            if refused.any():
                index, column = (int(i) for i in np.argwhere(refused)[0])
                raise self._error(
                    column,
                    None if single else index,
                    f"is {float(block[index, column])!r}, outside its range "
                    f"[{float(self.lo[column])!r}, {float(self.hi[column])!r}] (out_of_range "
                    "= 'error'; set out_of_range = 'clip' to saturate such readings, or "
                    "'keep' to pass them on)",
                )
            block = np.clip(block, self.low, self.high)
        return block, clipped

    def as_block(self, readings: object, single: bool) -> FloatArray:
        """The inputs as a C-contiguous float64 ``(n_inputs, n_sensors)`` block, unchecked.

        Such an array is passed on as it is (the compiled kernels read and check it, and
        refuse what :meth:`check` would); anything else is checked here (and raises).
        """
        n = len(self.names)
        if type(readings) is np.ndarray and readings.dtype is _FLOAT64:
            if readings.shape == (n,) and readings.flags.c_contiguous:  # not obs[::2]
                return readings[None]
            if not single and readings.ndim == 2 and readings.shape[1] == n and readings.size:
                return np.ascontiguousarray(readings)
        return np.ascontiguousarray(self.check(readings, single=single)[0])

    def refusal(self, readings: object, single: bool) -> SensorInputError:
        """Raise :meth:`check`'s error for readings a compiled kernel refused.

        Returns (if ``check`` accepts them, a bug) an error saying so.
        """
        self.check(readings, single=single)
        return SensorInputError("a reading was refused, but ReadingRules accepts it (a bug)")

    def table(self) -> FloatArray:
        """The rules as the compiled kernels read them (:mod:`sgreward.core.action`).

        Returns:
            ``(n_sensors, 5)``: ``min, max, strict (1.0 or 0.0), low, high`` per sensor.
        """
        strict = self.strict.astype(np.float64)
        return np.ascontiguousarray(
            np.column_stack([self.lo, self.hi, strict, self.low, self.high])
        )

    def _error(self, column: int, index: int | None, detail: str) -> SensorInputError:
        name = self.names[column]
        where = "" if index is None else f" input {index}"
        return SensorInputError(f"sensor {name!r}{where} {detail}", sensor=name, index=index)

    def _as_block(self, readings: object, single: bool) -> FloatArray:
        what = "reading" if single else "block"
        n = len(self.names)
        if isinstance(readings, Mapping):
            unknown = [k for k in readings if k not in self.names]
            if unknown:
                raise SensorInputError(
                    f"unknown sensor {unknown[0]!r}; this generator's sensors are "
                    f"{list(self.names)}",
                    sensor=str(unknown[0]),
                )
            missing = [name for name in self.names if name not in readings]
            if missing:
                raise SensorInputError(
                    f"{what} has no value for sensor {missing[0]!r}", sensor=missing[0]
                )
            columns = []
            for name in self.names:
                label = f"sensor {name!r}"
                array = real_array(readings[name], label, name)
                if single and array.ndim != 0:
                    raise SensorInputError(
                        f"{label} must be one number, got shape {array.shape}", sensor=name
                    )
                if not single and array.ndim > 1:  # 0-d: one input
                    raise SensorInputError(
                        f"{label} must be 1-D, got shape {array.shape}", sensor=name
                    )
                columns.append(array.reshape(-1))
            lengths = {c.shape[0] for c in columns}
            if len(lengths) > 1:
                sizes = ", ".join(
                    f"{name}={c.shape[0]}" for name, c in zip(self.names, columns, strict=True)
                )
                raise SensorInputError(f"{what} columns differ in length: {sizes}")
            return np.stack(columns, axis=-1)
        array = real_array(readings, "readings", None, self.names, 0 if single else 1)
        if single:
            if array.ndim != 1 or array.shape[0] != n:
                raise SensorInputError(
                    f"reading has shape {array.shape}, expected ({n},) for sensors "
                    f"{list(self.names)}"
                )
            return array.reshape(1, n)
        if array.ndim == 1 and array.shape[0] == n:  # one reading: one input
            return array.reshape(1, n)
        if array.ndim != 2 or array.shape[1] != n:
            raise SensorInputError(
                f"block has shape {array.shape}, expected (n_inputs, {n}) for sensors "
                f"{list(self.names)}"
            )
        return array


_HINTS = {
    "b": "booleans; pass numbers (e.g. 1.0 and 0.0)",
    "c": "complex numbers; pass the real part explicitly if that is what you mean",
    "M": "dates; pass numbers",
    "m": "time spans; pass numbers",
    "U": "text; convert it with float() first",
    "S": "bytes; convert them with float() first",
    "O": "objects (None, a number too large for float64, or mixed types)",
    "None": "None; drop or impute missing samples first",
    "big": "a number too large for float64",
}


def _non_real(item: object) -> str | None:
    """Why ``item`` (an element of nested sequences) cannot be a reading, else None."""
    if isinstance(item, bool | np.bool_):
        return _HINTS["b"]
    if isinstance(item, str | bytes | bytearray):
        return _HINTS["U" if isinstance(item, str) else "S"]
    if item is None:
        return _HINTS["None"]
    if isinstance(item, complex):
        return _HINTS["c"]
    if isinstance(item, int) and not -FLOAT_MAX <= item <= FLOAT_MAX:
        return _HINTS["big"]
    if isinstance(item, np.ma.MaskedArray):
        return "a masked array; drop or fill the masked samples first"
    if isinstance(item, np.ndarray | np.generic) and item.dtype.kind not in "iuf":
        return _HINTS.get(item.dtype.kind, f"dtype {item.dtype}")
    return None


def _array_like(item: object) -> bool:
    """Whether numpy reads ``item`` as numbers rather than as one object."""
    if isinstance(item, int | float | np.generic | np.ndarray) or hasattr(item, "__array__"):
        return True
    try:
        memoryview(item)  # type: ignore[arg-type]
    except TypeError:
        return hasattr(item, "__array_interface__")
    return True


def _first_non_real(values: object) -> tuple[tuple[int, ...], str] | None:
    """The position and reason of the first element that is not a real number, if any.

    Walks nested lists, tuples and object arrays (depth first, in order; no recursion);
    another array or scalar inside them is judged by its dtype, and for an array of
    another dtype the position is that of its first element.
    """
    stack: list[tuple[tuple[int, ...], object]] = [((), values)]
    while stack:
        path, item = stack.pop()
        if isinstance(item, list | tuple) or (
            isinstance(item, np.ndarray) and item.dtype.kind == "O" and item.ndim
        ):
            stack.extend(((*path, i), item[i]) for i in range(len(item) - 1, -1, -1))
            continue
        reason = _non_real(item)
        if reason is None and path and not _array_like(item):
            reason = _HINTS["O"]
        if reason is not None:
            return path + (0,) * int(np.ndim(item) if isinstance(item, np.ndarray) else 0), reason
    return None


def real_array(
    values: object, label: str, sensor: str | None, columns: Sequence[str] = (), axis: int = 0
) -> FloatArray:
    """``values`` as a new float64 array, if they are real numbers; no silent coercion.

    Any layout is accepted (read-only, strided, Fortran-ordered, byte-swapped): the
    result is always a fresh writable, C-contiguous, native float64 array, with the same
    values as a contiguous copy. A ``longdouble`` beyond float64's range becomes ``inf``
    (which the callers refuse or saturate), without a warning.

    Args:
        values: A number, an array or nested sequences of numbers.
        label: What the values are, for the message (``"readings"``).
        sensor: The sensor they belong to, if one.
        columns: Sensor names by position along ``axis``: the error names the sensor
            (and, for ``axis`` 1, the input) of the first element refused.
        axis: The axis of ``values`` that runs over ``columns``.

    Raises:
        SensorInputError: For strings, bytes, booleans (also numpy and 0-d ones, and
            inside sequences), None, complex numbers, dates, objects and masked arrays,
            saying what to pass instead.
    """
    if isinstance(values, str | bytes | bytearray):
        raise SensorInputError(
            f"{label} must be numbers, got {type(values).__name__} {values!r:.40}; "
            "convert text with float() first",
            sensor=sensor,
        )
    found = _first_non_real(values)
    array: np.ndarray | None = None
    if found is None:
        try:
            array = np.asarray(values)
        except (TypeError, ValueError) as exc:
            raise SensorInputError(f"{label} are not numbers: {exc}", sensor=sensor) from None
        if array.dtype.kind not in "iuf":  # the first element, or none for a sequence
            start = () if isinstance(values, list | tuple) else (0,) * array.ndim
            found = start, _HINTS.get(array.dtype.kind, f"dtype {array.dtype}")
    if found is not None or array is None:
        path, reason = found or ((), "")
        where, index = label, None
        if len(path) > axis and path[axis] < len(columns):
            sensor = columns[path[axis]]
            index = path[0] if axis == 1 else None
            where = f"sensor {sensor!r}" + ("" if index is None else f" input {index}")
        raise SensorInputError(
            f"{where} must be real numbers, got {reason}", sensor=sensor, index=index
        )
    with np.errstate(over="ignore"):  # e.g. float128 beyond float64: inf, refused later
        return np.array(array, dtype=np.float64, order="C", copy=True)
