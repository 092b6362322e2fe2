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
from sgreward.config import SGRConfig
from sgreward.core.generator import ActionEvaluation
from sgreward.core.stacked import StackedGenerators
from sgreward.engines import SGRGenerator, make_generator
from sgreward.errors import ConfigError, SensorInputError
from sgreward.gym.reward import (
    Mode,
    SensorFn,
    check_generator,
    check_mode,
    check_weight,
    env_name,
)

__all__ = ["GeneratorSource", "SGRVectorReward", "batch_info", "batch_sgr_info"]


GeneratorSource = Sequence[SGRGenerator] | Callable[[], SGRGenerator] | SGRConfig
"""One generator per sub-environment, a factory called ``num_envs`` times, or a config."""


def batch_info(
    sgr: FloatArray,
    evaluations: FloatArray,
    active: BoolArray,
    env_rewards: FloatArray,
    n_inputs: NDArray[np.int64],
    mask: BoolArray,
    sensor_names: Sequence[str],
) -> dict[str, Any]:
    """``info["sgr"]`` for a vector step, as a vector env batches infos.

    The layout is the one :class:`~gymnasium.vector.SyncVectorEnv` gives to the
    ``info["sgr"]`` of :class:`~sgreward.gym.reward.SGRReward` sub-environments: every leaf
    is an array of shape ``(num_envs,)`` next to a boolean mask under ``"_" + key``.

    Args:
        sgr: ``M*`` per env, ``(num_envs,)``.
        evaluations: ``M_E``, ``(num_envs, n_sensors)``.
        active: Active flags, ``(num_envs, n_sensors)``.
        env_rewards: The environments' own rewards, ``(num_envs,)``.
        n_inputs: Inputs per sensor, ``(num_envs,)``.
        mask: Which envs were evaluated (the others' entries are 0).
        sensor_names: The sensors' names, in column order.
    """

    def masked(values: Mapping[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in values.items():
            out[key] = value
            out[f"_{key}"] = mask.copy()
        return out

    if np.count_nonzero(mask) == mask.shape[0]:  # every env stepped: copies, no masking
        reward, env_reward, inputs = sgr.copy(), env_rewards.copy(), n_inputs.copy()
        by_sensor, flags = evaluations.T.copy(), active.T.copy()
    else:  # the other envs' entries are 0
        reward, env_reward = np.where(mask, sgr, 0.0), np.where(mask, env_rewards, 0.0)
        inputs = np.where(mask, n_inputs, 0)
        by_sensor = (evaluations * mask.astype(np.float64)[:, None]).T.copy()
        flags = (active & mask[:, None]).T.copy()
    names = list(sensor_names)
    return masked(
        {
            "reward": reward,
            "evaluations": masked({n: by_sensor[j] for j, n in enumerate(names)}),
            "active": masked({n: flags[j] for j, n in enumerate(names)}),
            "env_reward": env_reward,
            "n_inputs": inputs,
        }
    )


def result_arrays(
    results: Sequence[ActionEvaluation | None], width: int
) -> tuple[FloatArray, FloatArray, BoolArray, NDArray[np.int64]]:
    """``(M*, M_E, active, n_inputs)`` of per-env results, zeros where one is ``None``."""
    n = len(results)
    sgr, ev = np.zeros(n), np.zeros((n, width))
    act, n_in = np.zeros((n, width), dtype=np.bool_), np.zeros(n, dtype=np.int64)
    for i, res in enumerate(results):
        if res is not None:
            sgr[i], ev[i], act[i], n_in[i] = res.reward, res.evaluations, res.active, res.n_inputs
    return sgr, ev, act, n_in


def batch_sgr_info(
    results: Sequence[ActionEvaluation | None],
    env_rewards: FloatArray,
    sensor_names: Sequence[str],
) -> dict[str, Any]:
    """:func:`batch_info` from per-env results (``None`` where SGR was skipped)."""
    mask = np.array([r is not None for r in results], dtype=np.bool_)
    sgr, ev, act, n_in = result_arrays(results, len(sensor_names))
    return batch_info(sgr, ev, act, np.asarray(env_rewards, float), n_in, mask, sensor_names)


class SGRVectorReward(VectorWrapper[Any, Any, Any, Any, Any]):
    """Self-generated reward for every sub-environment of a vector environment.

    Args:
        env: A vector env whose sub-environments put their step's block, shape
            ``(n_inputs, n_sensors)``, in ``info[key]`` (batched by the vector env).
        generators: One generator (:class:`~sgreward.RewardGenerator` or another
            :class:`~sgreward.SGRGenerator`) per sub-environment, a zero-argument factory
            called ``num_envs`` times, or a config (one generator each). Generators must be
            distinct objects (each carries the learned state of its own sub-environment)
            and share their sensor names. :class:`~sgreward.RewardGenerator` objects are
            evaluated together in one compiled call per vector step
            (:class:`~sgreward.core.stacked.StackedGenerators`).
        sensors: Optional ``sensors(obs, infos) -> blocks`` on the batched ``obs`` and
            ``infos``: ``(num_envs, n_inputs, n_sensors)``, or ``(num_envs, n_sensors)``
            (one input each), instead of ``infos[key]``.
        mode: One of :data:`~sgreward.gym.reward.REWARD_MODES`.
        reset_generator: Forget a sub-environment's learned state whenever it resets
            (autoreset included).
        key: The info key of the blocks.
        weight: ``w``, the scale of ``M*`` (see :class:`~sgreward.gym.SGRReward`).

    Raises:
        ConfigError: On an unknown mode, a wrong number of generators, a generator shared
            between sub-environments or differing sensor names.
        TypeError: If a generator is not an SGR generator.
    """

    def __init__(
        self,
        env: VectorEnv[Any, Any, Any],
        generators: GeneratorSource,
        sensors: SensorFn | None = None,
        mode: Mode = "add",
        reset_generator: bool = False,
        key: str = "sensors",
        weight: float = 1.0,
    ):
        super().__init__(env)
        owner = f"SGRVectorReward on {self._name()}"
        self.mode: Mode = check_mode(owner, mode)
        self.weight = check_weight(owner, weight)
        if sensors is not None and not callable(sensors):
            raise TypeError(f"{owner}: sensors must be None or a callable (obs, infos) -> blocks")
        self.sensors = sensors
        n = self.num_envs
        if isinstance(generators, SGRConfig):
            config = generators
            generators = [make_generator(config) for _ in range(n)]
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
        self._stack = (
            StackedGenerators(self.generators)  # type: ignore[arg-type]
            if StackedGenerators.supports(self.generators)
            else None
        )
        mode_value = self.env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        self.autoreset_mode = (
            mode_value if isinstance(mode_value, AutoresetMode) else AutoresetMode(mode_value)
        )
        self._last: list[ActionEvaluation | None] = [None] * n
        self._last_batch: tuple[FloatArray, NDArray[np.int64], BoolArray, int] | None = None
        self._autoreset: BoolArray = np.zeros(n, dtype=np.bool_)
        self._episode_steps: NDArray[np.int64] = np.zeros(n, dtype=np.int64)
        self._vector_steps = 0

    @property
    def last_results(self) -> list[ActionEvaluation | None]:
        """Each sub-environment's last :class:`~sgreward.ActionEvaluation`.

        ``None`` before its first step of an episode.
        """
        self._settle()
        return self._last

    def _settle(self) -> None:
        """Turn the last batched step's arrays into per-env results (on demand only)."""
        if self._last_batch is None:
            return
        out, clipped, mask, n_in = self._last_batch
        self._last_batch = None
        width = len(self.sensor_names)
        for i in np.flatnonzero(mask):
            self._last[i] = ActionEvaluation(
                float(out[i, 0]), out[i, 1 : 1 + width].copy(), out[i, 1 + width :] > 0.5,
                self.sensor_names, n_in, clipped[i].copy(),
            )  # fmt: skip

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
        if self._last_batch is not None:  # its last result is forgotten, not built
            self._last_batch[2][i] = False
        self._last[i] = None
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

    def _user_blocks(self, obs: Any, infos: Mapping[str, Any]) -> Any:
        """The blocks the ``sensors`` callable makes of the batched ``obs`` and ``infos``."""
        assert self.sensors is not None
        try:
            blocks = self.sensors(obs, dict(infos))
        except Exception as exc:  # the user's function: say where it failed
            raise SensorInputError(
                f"SGRVectorReward on {self._name()}: vector step {self._vector_steps}: "
                f"sensors(obs, infos) raised {type(exc).__name__}: {exc}"
            ) from exc
        array = np.asarray(blocks) if isinstance(blocks, np.ndarray | list | tuple) else blocks
        if isinstance(array, np.ndarray) and array.ndim == 2:
            array = array[:, None, :]  # one input per env
        return array

    def _fast_blocks(self, obs: Any, infos: Mapping[str, Any], stepped: BoolArray) -> Any:
        """The step's blocks as one float64 ``(num_envs, n_inputs, n_sensors)`` array.

        ``None`` where they are not one such array: the per-env path reads them.
        """
        if self.sensors is not None:
            batch = self._user_blocks(obs, infos)
        elif self.autoreset_mode == AutoresetMode.SAME_STEP and "final_info" in infos:
            return None
        else:
            batch = infos.get(self.key)
            present = infos.get(f"_{self.key}")
            if present is None or not np.asarray(present, bool)[stepped].all():
                return None
            if isinstance(batch, np.ndarray) and batch.ndim == 2:
                batch = batch[:, None, :]
        width = len(self.sensor_names)
        ok = isinstance(batch, np.ndarray) and batch.dtype == np.float64 and batch.ndim == 3
        if not ok or batch.shape[0] != self.num_envs or batch.shape[2] != width:
            return None
        return batch if batch.shape[1] else None

    def _evaluate_stacked(
        self, batch: FloatArray, stepped: BoolArray
    ) -> tuple[FloatArray, FloatArray, BoolArray, NDArray[np.int64]]:
        """All stepped envs in one compiled call: ``(M*, M_E, active, n_inputs)``."""
        assert self._stack is not None
        refused, out, clipped = self._stack.evaluate(batch, stepped)
        if refused >= 0:  # the generator's own rules word the error
            self._evaluate_batch([batch[i] if i == refused else None for i in range(self.num_envs)])
            raise SensorInputError(f"{self._where(refused)}: a reading was refused (a bug)")
        width = len(self.sensor_names)
        sgr = out[:, 0].copy()
        uncompiled = np.flatnonzero(stepped & np.isnan(sgr)) if self._stack.uncompiled else ()
        for i in uncompiled:  # an integration without a kernel
            gen = self.generators[i]
            sgr[i] = float(gen.integration(out[i, 1 : 1 + width], out[i, 1 + width :] > 0.5))  # type: ignore[attr-defined]
            out[i, 0] = sgr[i]
        self._last_batch = (out, clipped, stepped.copy(), int(batch.shape[1]))
        n_in = np.full(self.num_envs, batch.shape[1], dtype=np.int64)
        return sgr, out[:, 1 : 1 + width], out[:, 1 + width :] > 0.5, n_in

    def _evaluate(
        self, obs: Any, infos: Mapping[str, Any], stepped: BoolArray
    ) -> tuple[FloatArray, FloatArray, BoolArray, NDArray[np.int64]]:
        """``(M*, M_E, active, n_inputs)`` of every env that stepped (zeros elsewhere)."""
        batch = self._fast_blocks(obs, infos, stepped) if self._stack is not None else None
        if batch is not None:
            return self._evaluate_stacked(batch, stepped)
        self._settle()
        if self.sensors is not None:
            blocks_all = self._user_blocks(obs, infos)
            blocks = [blocks_all[i] if stepped[i] else None for i in range(self.num_envs)]
        else:
            blocks = self._blocks(infos, stepped)
        _, results = self._evaluate_batch(blocks)
        for i, res in enumerate(results):
            if res is not None:
                self._last[i] = res
        return result_arrays(results, len(self.sensor_names))

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        """Step all sub-environments and add SGR's reward (Eqs. 30-31), or as the mode says.

        Returns:
            The vector env's ``(obs, rewards, terminations, truncations, infos)`` with
            ``rewards`` (float64, ``(num_envs,)``) from SGR, ``infos["sgr"]`` /
            ``infos["_sgr"]`` as :func:`batch_info` lays them out, and
            ``infos["reward_sgr"]`` (``w M*``), ``infos["reward_env"]`` and, in ``"cost"``
            mode, ``infos["cost"]`` (``-w M*``), each ``(num_envs,)``.

        Raises:
            SensorInputError: If a sub-env that stepped has no block or a malformed one.
        """
        obs, env_rewards, terminations, truncations, infos = self.env.step(actions)
        self._vector_steps += 1
        r_env = np.asarray(env_rewards, dtype=np.float64).reshape(self.num_envs)
        # (numpy's any() and where() take 1-2 us each on 16 entries: count, and skip
        # the masking where every env stepped)
        every = True  # every env stepped (no autoreset step in this one)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            stepped = ~self._autoreset
            if np.count_nonzero(self._autoreset):
                every = False
                for k in np.flatnonzero(self._autoreset):
                    self._restart(int(k))
        else:
            stepped = np.ones(self.num_envs, dtype=np.bool_)
        self._episode_steps += stepped
        sgr, ev, act, n_in = self._evaluate(obs, infos, stepped)
        term = self.weight * sgr if every else np.where(stepped, self.weight * sgr, 0.0)
        if self.mode == "add":
            rewards = r_env + term
        elif self.mode == "replace":
            rewards = term.copy() if every else np.where(stepped, term, 0.0)
        else:
            rewards = r_env.copy()
        if every or np.count_nonzero(stepped):
            infos = dict(infos)
            infos["sgr"] = batch_info(sgr, ev, act, r_env, n_in, stepped, self.sensor_names)
            infos["_sgr"] = stepped.copy()
            infos["reward_sgr"], infos["reward_env"] = term, r_env
            if self.mode == "cost":
                infos["cost"] = -term
        done = np.asarray(terminations, dtype=np.bool_) | np.asarray(truncations, dtype=np.bool_)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset = done
        elif self.autoreset_mode == AutoresetMode.SAME_STEP:
            for k in np.flatnonzero(done):
                self._restart(int(k))
        return obs, rewards, terminations, truncations, infos
