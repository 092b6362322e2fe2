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
``sgr/active/<sensor>`` (share of steps on which the sensor indicated danger), and per
finished episode ``sgr/ep_env_return`` (the env's own return: Monitor's ``ep_rew_mean``,
outside the wrapper, includes SGR's reward) and ``sgr/ep_sgr_return``.

Every worker's generator is reachable through the VecEnv (``DummyVecEnv`` or
``SubprocVecEnv``): :func:`freeze_generators`, :func:`save_generators`,
:func:`load_generators`, and :class:`SGRCheckpointCallback` saves them beside each model
checkpoint, as ``CheckpointCallback(save_vecnormalize=True)`` saves the normalisation.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.vec_env import VecEnv

__all__ = [
    "SGRCheckpointCallback",
    "SGRLoggerCallback",
    "freeze_generators",
    "load_generators",
    "save_generators",
]


def freeze_generators(venv: VecEnv, frozen: bool = True) -> None:
    """Freeze (or unfreeze) every worker's generator (``SGRReward.freeze``)."""
    venv.env_method("freeze" if frozen else "unfreeze")


def generator_paths(directory: str | Path, n_envs: int) -> list[Path]:
    """Where :func:`save_generators` puts each worker's generator: ``generator_<i>.npz``."""
    return [Path(directory) / f"generator_{i}.npz" for i in range(n_envs)]


def save_generators(venv: VecEnv, directory: str | Path) -> list[Path]:
    """Save every worker's generator into ``directory`` (each worker writes its own)."""
    Path(directory).mkdir(parents=True, exist_ok=True)
    paths = generator_paths(directory, venv.num_envs)
    for i, path in enumerate(paths):
        venv.env_method("save_generator", str(path), indices=[i])
    return paths


def load_generators(venv: VecEnv, directory: str | Path) -> None:
    """Load every worker's generator from ``directory`` (as :func:`save_generators` wrote).

    Raises:
        FileNotFoundError: If a worker's file is missing, naming it.
    """
    paths = generator_paths(directory, venv.num_envs)
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"no saved generator for worker(s): {', '.join(missing)}")
    for i, path in enumerate(paths):
        venv.env_method("load_generator", str(path), indices=[i])


class SGRCheckpointCallback(CheckpointCallback):
    """SB3's ``CheckpointCallback`` that also saves every worker's generator.

    Beside ``<name_prefix>_<steps>_steps.zip`` it writes the folder
    ``<name_prefix>_sgr_<steps>_steps/`` (:func:`save_generators`); resume with
    :func:`load_generators` on that folder. Arguments as ``CheckpointCallback``'s.
    """

    def _on_step(self) -> bool:
        keep_going = super()._on_step()
        if self.n_calls % self.save_freq == 0:
            folder = self._checkpoint_path("sgr_", extension="").rstrip(".")
            save_generators(self.training_env, folder)
            if self.verbose >= 2:
                print(f"Saving SGR generators to {folder}")
        return keep_going


class SGRLoggerCallback(BaseCallback):
    """Log SGR's per-step evaluations to SB3's logger, averaged over each rollout.

    Args:
        verbose: SB3's verbosity.
    """

    def __init__(self, verbose: int = 0):
        super().__init__(verbose)
        self._sums: defaultdict[str, float] = defaultdict(float)
        self._counts: defaultdict[str, int] = defaultdict(int)
        self._episode_env: np.ndarray[Any, np.dtype[np.float64]] = np.zeros(0)
        self._episode_sgr: np.ndarray[Any, np.dtype[np.float64]] = np.zeros(0)

    def _add(self, key: str, value: float) -> None:
        self._sums[key] += float(value)
        self._counts[key] += 1

    def _on_step(self) -> bool:
        infos = self.locals.get("infos", ())
        dones = self.locals.get("dones", np.zeros(len(infos), dtype=bool))
        if self._episode_env.shape[0] != len(infos):
            self._episode_env, self._episode_sgr = np.zeros(len(infos)), np.zeros(len(infos))
        for i, info in enumerate(infos):
            sgr: dict[str, Any] | None = info.get("sgr") if isinstance(info, dict) else None
            if not sgr:
                continue
            self._episode_env[i] += float(sgr["env_reward"])
            self._episode_sgr[i] += float(info.get("reward_sgr", sgr["reward"]))
            if bool(dones[i]):
                self._add("sgr/ep_env_return", self._episode_env[i])
                self._add("sgr/ep_sgr_return", self._episode_sgr[i])
                self._episode_env[i] = self._episode_sgr[i] = 0.0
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
