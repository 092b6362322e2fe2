"""The project's exceptions.

Every error raised for bad user input derives from :class:`SGRError`, and each also derives
from the matching built-in (``ValueError``, ``RuntimeError``) so that generic handlers keep
working. Messages name the sensor, the field, the file or the line, and say how to fix it.
"""

from __future__ import annotations

__all__ = [
    "ActionStateError",
    "ConfigError",
    "InvalidActionError",
    "MapError",
    "NotFittedError",
    "SGRError",
    "SavedStateError",
    "SensorInputError",
    "Terminated",
]


class SGRError(Exception):
    """Base class of every exception raised by sgreward."""


class SensorInputError(SGRError, ValueError):
    """A sensor reading or block is malformed (NaN, inf, wrong shape, unknown sensor).

    The generator that raised it is left exactly as it was before the call.

    Attributes:
        sensor: Name of the offending sensor, if one can be named.
        index: Index of the offending input within the block, if one can be named.
    """

    def __init__(self, message: str, *, sensor: str | None = None, index: int | None = None):
        super().__init__(message)
        self.sensor = sensor
        self.index = index


class ConfigError(SGRError, ValueError):
    """A configuration value, table or file is invalid.

    Attributes:
        file: The config file, when the error comes from one.
        table: The TOML table (``"sensor 'vibration'"``, ``"integration"``...), if known.
        field: The offending field, if known.
        detail: The message without its owner prefix (``"n must be > 0, got -1"``), so
            that a loader can re-prefix it with the file and table.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        table: str | None = None,
        field: str | None = None,
        detail: str | None = None,
    ):
        super().__init__(message)
        self.file = file
        self.table = table
        self.field = field
        self.detail = message if detail is None else detail


class SavedStateError(ConfigError):
    """A saved generator file (:meth:`~sgreward.RewardGenerator.save`) cannot be loaded.

    Raised by :meth:`~sgreward.RewardGenerator.load` for every way a file can be wrong:
    not a regular file, not a zip archive, truncated or corrupted, a member missing,
    unexpected or larger than the config's shapes need, an array of another dtype or
    shape, a value out of its range, or constants that disagree with the config. A
    :class:`ConfigError`, so existing handlers keep working.

    Attributes:
        file: The file, as given.
        member: The offending member of the archive (``"state_hist_len.npy"``), if one.
    """

    def __init__(self, message: str, *, file: str, member: str | None = None, detail: str):
        super().__init__(message, file=file, field=member, detail=detail)
        self.member = member


class MapError(SGRError, ValueError):
    """A grid map file is malformed; the message names the file, line and column."""


class InvalidActionError(SGRError, ValueError):
    """An environment was given an action outside its action space."""


class NotFittedError(SGRError, ValueError, AttributeError):
    """An estimator was asked to predict before it was fitted.

    Both a ``ValueError`` and an ``AttributeError``, as scikit-learn's is.
    """


class ActionStateError(SGRError, RuntimeError):
    """The streaming API was called out of order (e.g. ``observe`` before ``begin_action``)."""


class Terminated(BaseException):
    """SIGTERM arrived; raised in the main thread by the command line's signal handler.

    Like :class:`KeyboardInterrupt` it derives from :class:`BaseException`, so that only
    code that cleans up (``finally``, ``except BaseException: ...; raise``) sees it.
    """
