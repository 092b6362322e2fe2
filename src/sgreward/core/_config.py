"""What a generator reads of a config, without naming :class:`sgreward.config.SGRConfig`.

The config module sits above core (it imports core's sensors and integrations), so
:meth:`sgreward.core.generator.RewardGenerator.from_config` takes any object with these
members; :class:`~sgreward.config.SGRConfig` is one. Read-only properties, since the config
is a frozen dataclass.
"""

from __future__ import annotations

from typing import Protocol

from sgreward.core.integration import Integration
from sgreward.core.sensor import SensorSpec

__all__ = ["GeneratorConfig"]


class GeneratorConfig(Protocol):
    """The members of a config that build a generator (Eqs. 3 and 12, the sensors)."""

    @property
    def sensors(self) -> tuple[SensorSpec, ...]:
        """The sensors, in column order."""
        ...

    @property
    def gamma_e(self) -> float:
        """Discount rate of Eq. 12."""
        ...

    @property
    def delta_update(self) -> str:
        """When Eq. 3 updates the thresholds."""
        ...

    @property
    def delta_scope(self) -> str:
        """When the thresholds restart from ``delta0``."""
        ...

    def integration_method(self, name: str | None = None) -> Integration:
        """The configured integration ``name`` (default: the config's own choice)."""
        ...
