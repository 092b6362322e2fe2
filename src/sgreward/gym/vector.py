"""SGR on a Gymnasium vector environment, all sub-environments per call.

:class:`SGRVectorReward` wraps a :class:`gymnasium.vector.VectorEnv` whose sub-environments
put their sensor blocks in ``info["sensors"]``. A vector env batches them into one array
of shape ``(num_envs, n_inputs, n_sensors)`` with the mask ``info["_sensors"]``; the wrapper
evaluates every sub-environment that stepped with its own
:class:`~sgreward.RewardGenerator` (one per sub-environment, since each carries state) and
returns ``r_env + M*`` (Eqs. 30-31) or ``M*`` per sub-environment::

    import gymnasium as gym
    import sgreward.envs
    from sgreward import RewardGenerator, paper_config
    from sgreward.gym.vector import SGRVectorReward

    envs = gym.make_vec("sgreward/PathGrid-v0", num_envs=4, vectorization_mode="sync")
    envs = SGRVectorReward(envs, lambda: RewardGenerator.from_config(paper_config()))

It gives the same per-environment rewards as :class:`sgreward.gym.reward.SGRReward` inside
each sub-environment of a :class:`~gymnasium.vector.SyncVectorEnv` or
:class:`~gymnasium.vector.AsyncVectorEnv` for the same seeds, with the same
``info["sgr"]`` layout (each leaf batched to ``(num_envs,)`` with its ``_`` mask), but
keeps the generators in the main process, where a batched engine can run them together
(:meth:`SGRVectorReward._evaluate_batch` is that seam).

Autoreset (Gymnasium 1.x): in the default ``"NextStep"`` mode, the step after a
sub-environment's episode ended returns its reset observation with reward 0 and no
sensors; SGR is skipped for it (reward 0, ``info["_sgr"]`` False). In ``"SameStep"`` mode
the block of the final step is read from ``info["final_info"]``. In ``"Disabled"`` mode
the caller resets with ``options={"reset_mask": mask}``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from numpy.typing import NDArray

from sgreward._types import BoolArray, FloatArray
from sgreward.core.generator import ActionEvaluation
from sgreward.engines import SGRGenerator
from sgreward.errors import ConfigError, SensorInputError
from sgreward.gym.reward import Mode, check_generator, check_mode, combine_reward, env_name

__all__ = ["GeneratorSource", "SGRVectorReward", "batch_sgr_info"]


GeneratorSource = Sequence[SGRGenerator] | Callable[[], SGRGenerator]
"""One generator per sub-environment, or a factory called ``num_envs`` times."""


def batch_sgr_info(
    results: Sequence[ActionEvaluation | None],
    env_rewards: FloatArray,
    sensor_names: Sequence[str],
) -> dict[str, Any]:
    """Batch per-env evaluations into ``info["sgr"]`` as a vector env batches infos.

    The layout is the one :class:`~gymnasium.vector.SyncVectorEnv` gives to the
    ``info["sgr"]`` of :class:`~sgreward.gym.reward.SGRReward` sub-environments: every leaf
    is an array of shape ``(num_envs,)`` next to a boolean mask under ``"_" + key``.

    Args:
        results: One entry per sub-environment; ``None`` where SGR was skipped.
        env_rewards: The environments' own rewards, shape ``(num_envs,)``.
        sensor_names: The sensors' names, in column order.

    Returns:
        ``{"reward", "evaluations": {name, "_"+name}, "active": {...}, "env_reward",
        "n_inputs"}`` with masks.
    """
    n = len(results)
    mask = np.array([r is not None for r in results], dtype=np.bool_)
    reward = np.zeros(n, dtype=np.float64)
    env_reward = np.zeros(n, dtype=np.float64)
    n_inputs = np.zeros(n, dtype=np.int64)
    evaluations = {name: np.zeros(n, dtype=np.float64) for name in sensor_names}
    active = {name: np.zeros(n, dtype=np.bool_) for name in sensor_names}
    for i, res in enumerate(results):
        if res is None:
            continue
        reward[i] = res.reward
        env_reward[i] = env_rewards[i]
        n_inputs[i] = res.n_inputs
        for j, name in enumerate(sensor_names):
            evaluations[name][i] = res.evaluations[j]
            active[name][i] = bool(res.active[j])

    def masked(values: Mapping[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in values.items():
            out[key] = value
            out[f"_{key}"] = mask.copy()
        return out

    return masked(
        {
            "reward": reward,
            "evaluations": masked(evaluations),
            "active": masked(active),
            "env_reward": env_reward,
            "n_inputs": n_inputs,
        }
    )


class SGRVectorReward(VectorWrapper[Any, Any, Any, Any, Any]):
    """Self-generated reward for every sub-environment of a vector environment.

    Args:
        env: A vector env whose sub-environments put their step's block, shape
            ``(n_inputs, n_sensors)``, in ``info[key]`` (batched by the vector env).
        generators: One generator (:class:`~sgreward.RewardGenerator` or another
            :class:`~sgreward.SGRGenerator`) per sub-environment, or a
            zero-argument factory called ``num_envs`` times. Generators must be distinct
            objects (each carries the learned state of its own sub-environment) and share
            their sensor names.
        mode: ``"add"`` returns ``r_env + M*`` (Eqs. 30-31); ``"replace"`` returns ``M*``.
        reset_generator: Forget a sub-environment's learned state whenever it resets
            (autoreset included).
        key: The info key of the blocks.

    Raises:
        ConfigError: On an unknown mode, a wrong number of generators, a generator shared
            between sub-environments or differing sensor names.
        TypeError: If a generator is not an SGR generator.
    """

    def __init__(
        self,
        env: VectorEnv[Any, Any, Any],
        generators: GeneratorSource,
        mode: Mode = "add",
        reset_generator: bool = False,
        key: str = "sensors",
    ):
        super().__init__(env)
        owner = f"SGRVectorReward on {self._name()}"
        self.mode: Mode = check_mode(owner, mode)
        n = self.num_envs
        if isinstance(generators, SGRGenerator):
            raise ConfigError(
                f"{owner}: pass one generator per sub-environment ({n}) or a factory, e.g. "
                "lambda: RewardGenerator.from_config(config); one generator cannot be shared",
                field="generators",
            )
        gens = [generators() for _ in range(n)] if callable(generators) else list(generators)
        if len(gens) != n:
            raise ConfigError(
                f"{owner}: got {len(gens)} generators for {n} sub-environments",
                field="generators",
            )
        self.generators: list[SGRGenerator] = [check_generator(owner, g) for g in gens]
        if len({id(g) for g in self.generators}) != n:
            raise ConfigError(
                f"{owner}: the same generator object is used by several sub-environments; "
                "give each its own (a factory, or generator.copy())",
                field="generators",
            )
        self.sensor_names = self.generators[0].sensor_names
        for i, g in enumerate(self.generators):
            if g.sensor_names != self.sensor_names:
                raise ConfigError(
                    f"{owner}: generator {i} has sensors {list(g.sensor_names)}, generator 0 "
                    f"has {list(self.sensor_names)}",
                    field="generators",
                )
        self.reset_generator = bool(reset_generator)
        self.key = key
        mode_value = self.env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        self.autoreset_mode = (
            mode_value if isinstance(mode_value, AutoresetMode) else AutoresetMode(mode_value)
        )
        self.last_results: list[ActionEvaluation | None] = [None] * n
        self._autoreset: BoolArray = np.zeros(n, dtype=np.bool_)
        self._episode_steps: NDArray[np.int64] = np.zeros(n, dtype=np.int64)
        self._vector_steps = 0

    def _name(self) -> str:
        base = self.env.unwrapped
        envs = getattr(base, "envs", None)
        inner = env_name(envs[0]) if envs else None
        if inner is None:
            spec = getattr(base, "spec", None)
            inner = getattr(spec, "id", None)
        label = f"{inner}, " if inner else ""
        return f"{type(base).__name__}({label}num_envs={self.env.num_envs})"

    def _where(self, i: int) -> str:
        return (
            f"SGRVectorReward on {self._name()}: sub-env {i}, step {int(self._episode_steps[i])} "
            f"of its episode (vector step {self._vector_steps})"
        )

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the sub-environments (all, or ``options["reset_mask"]``)."""
        obs, info = self.env.reset(seed=seed, options=options)  # type: ignore[arg-type]
        mask = None if options is None else options.get("reset_mask")
        reset = (
            np.ones(self.num_envs, dtype=np.bool_)
            if mask is None
            else np.asarray(mask, dtype=np.bool_)
        )
        for i in np.flatnonzero(reset):
            self._restart(int(i))
        return obs, info

    def _restart(self, i: int) -> None:
        self._autoreset[i] = False
        self._episode_steps[i] = 0
        self.last_results[i] = None
        if self.reset_generator:
            self.generators[i].reset()
        else:
            self.generators[i].begin_episode()

    def _blocks(self, infos: Mapping[str, Any], stepped: BoolArray) -> list[Any | None]:
        """The block of every sub-environment that stepped (``None`` for the others)."""
        blocks: list[Any | None] = [None] * self.num_envs
        sources: list[tuple[Mapping[str, Any], BoolArray]] = []
        if self.autoreset_mode == AutoresetMode.SAME_STEP and "final_info" in infos:
            final_mask = np.asarray(infos.get("_final_info", np.zeros(self.num_envs)), bool)
            sources.append((infos["final_info"], final_mask))
            sources.append((infos, ~final_mask))
        else:
            sources.append((infos, np.ones(self.num_envs, dtype=np.bool_)))
        for source, use in sources:
            batch = source.get(self.key)
            present = np.asarray(
                source.get(f"_{self.key}", np.zeros(self.num_envs, dtype=np.bool_)), bool
            )
            for i in np.flatnonzero(stepped & use):
                if batch is None or not present[i]:
                    keys = sorted(k for k in source if not str(k).startswith("_"))
                    raise SensorInputError(
                        f"{self._where(int(i))}: no info[{self.key!r}] for this sub-env "
                        f"(info keys: {keys}); each sub-env must put its block of shape "
                        f"(n_inputs, {len(self.sensor_names)}) there"
                    )
                if isinstance(batch, Mapping):
                    blocks[i] = {
                        str(k): np.asarray(v)[i]
                        for k, v in batch.items()
                        if not str(k).startswith("_")
                    }
                else:
                    blocks[i] = np.asarray(batch)[i]
                if blocks[i] is None:  # a sub-env put None there: an error, as in SGRReward
                    raise SensorInputError(
                        f"{self._where(int(i))}: info[{self.key!r}] is None for this sub-env; "
                        f"each sub-env must put its block of shape "
                        f"(n_inputs, {len(self.sensor_names)}) there"
                    )
        return blocks

    def _evaluate_batch(
        self, blocks: Sequence[Any | None]
    ) -> tuple[FloatArray, list[ActionEvaluation | None]]:
        """Run every sub-environment's generator on its block (the batched call).

        This is the one place that evaluates blocks, so that a batched engine can replace
        the loop. Every block is validated before any generator is touched, so a malformed
        block leaves all of them unchanged.

        Args:
            blocks: One entry per sub-environment: its step's block, shape
                ``(n_inputs, n_sensors)`` (or a ``{name: (n_inputs,)}`` mapping), or
                ``None`` to skip it.

        Returns:
            ``(M*, results)``: ``M*`` per sub-environment (Eq. 17 or 14; 0.0 where skipped)
            and the :class:`~sgreward.ActionEvaluation` of each (``None`` where skipped).

        Raises:
            SensorInputError: On a malformed block, naming the sub-env and the step.
        """
        rewards = np.zeros(len(blocks), dtype=np.float64)
        results: list[ActionEvaluation | None] = [None] * len(blocks)
        checked: list[Any | None] = [None] * len(blocks)
        for i, block in enumerate(blocks):
            if block is None:
                continue
            try:
                checked[i] = self.generators[i].check_block(block)
            except SensorInputError as exc:
                raise SensorInputError(
                    f"{self._where(i)}: {exc}", sensor=exc.sensor, index=exc.index
                ) from exc
        for i, block in enumerate(checked):
            if block is not None:
                res = self.generators[i].evaluate_action(block)
                rewards[i] = res.reward
                results[i] = res
        return rewards, results

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        """Step all sub-environments and add (or substitute) SGR's reward (Eqs. 30-31).

        Returns:
            The vector env's ``(obs, rewards, terminations, truncations, infos)`` with
            ``rewards`` (float64, ``(num_envs,)``) from SGR and ``infos["sgr"]`` /
            ``infos["_sgr"]`` as :func:`batch_sgr_info` lays them out (absent when no
            sub-environment was evaluated).

        Raises:
            SensorInputError: If a sub-env that stepped has no block or a malformed one.
        """
        obs, env_rewards, terminations, truncations, infos = self.env.step(actions)
        self._vector_steps += 1
        r_env = np.asarray(env_rewards, dtype=np.float64).reshape(self.num_envs)
        stepped = np.ones(self.num_envs, dtype=np.bool_)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            stepped = ~self._autoreset
            for k in np.flatnonzero(self._autoreset):
                self._restart(int(k))
        self._episode_steps[stepped] += 1
        sgr, results = self._evaluate_batch(self._blocks(infos, stepped))
        rewards = r_env.copy() if self.mode == "add" else np.zeros(self.num_envs)
        for i, res in enumerate(results):
            if res is not None:
                rewards[i] = combine_reward(self.mode, float(r_env[i]), float(sgr[i]))
                self.last_results[i] = res
        if any(res is not None for res in results):
            infos = dict(infos)
            infos["sgr"] = batch_sgr_info(results, r_env, self.sensor_names)
            infos["_sgr"] = np.array([res is not None for res in results], dtype=np.bool_)
        done = np.asarray(terminations, dtype=np.bool_) | np.asarray(truncations, dtype=np.bool_)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset = done
        elif self.autoreset_mode == AutoresetMode.SAME_STEP:
            for k in np.flatnonzero(done):
                self._restart(int(k))
        return obs, rewards, terminations, truncations, infos
