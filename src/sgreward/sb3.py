"""Stable-Baselines3 integration (optional extra ``sgreward[sb3]``): SGR in the training logs.

:class:`SGRLoggerCallback` records, for every rollout, the mean self-generated evaluation
``M*`` and each sensor's mean ``M_E`` and active share from the ``info["sgr"]`` that
:class:`sgreward.gym.SGRReward` puts in every step's info, to SB3's logger (so to
TensorBoard when it is installed)::

    from stable_baselines3 import PPO
    from sgreward.sb3 import SGRLoggerCallback

    model = PPO("MlpPolicy", env, tensorboard_log="runs")   # env wrapped in SGRReward
    model.learn(100_000, callback=SGRLoggerCallback())

Keys: ``sgr/reward`` (``M*``), ``sgr/env_reward``, ``sgr/M_E/<sensor>``,
``sgr/active/<sensor>`` (share of steps on which the sensor indicated danger).
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["SGRLoggerCallback"]


class SGRLoggerCallback(BaseCallback):
    """Log SGR's per-step evaluations to SB3's logger, averaged over each rollout.

    Args:
        verbose: SB3's verbosity.
    """

    def __init__(self, verbose: int = 0):
        super().__init__(verbose)
        self._sums: defaultdict[str, float] = defaultdict(float)
        self._counts: defaultdict[str, int] = defaultdict(int)

    def _add(self, key: str, value: float) -> None:
        self._sums[key] += float(value)
        self._counts[key] += 1

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            sgr: dict[str, Any] | None = info.get("sgr") if isinstance(info, dict) else None
            if not sgr:
                continue
            self._add("sgr/reward", sgr["reward"])
            self._add("sgr/env_reward", sgr["env_reward"])
            for name, value in sgr["evaluations"].items():
                if not name.startswith("_"):  # gymnasium vector-info masks
                    self._add(f"sgr/M_E/{name}", value)
            for name, value in sgr["active"].items():
                if not name.startswith("_"):
                    self._add(f"sgr/active/{name}", float(bool(value)))
        return True

    def _on_rollout_end(self) -> None:
        for key, mean in self.means().items():
            self.logger.record(key, mean)
        self._sums.clear()
        self._counts.clear()

    def means(self) -> dict[str, float]:
        """The means accumulated since the last rollout's end, by logger key."""
        return {k: v / max(self._counts[k], 1) for k, v in self._sums.items()}
