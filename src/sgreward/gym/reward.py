"""Gymnasium wrappers that put SGR on any environment exposing sensors.

:class:`SGRReward` takes each step's sensor block (shape ``(n_inputs, n_sensors)``) from
``info["sensors"]`` (or from a callable ``sensors(obs, info)``), runs a
:class:`~sgreward.RewardGenerator` on it and returns ``r_env + M*`` (``mode="add"``, the
paper's Eqs. 30-31 with ``r_env = r_EX``) or ``M*`` alone (``mode="replace"``). The
per-sensor evaluations, the active mask and the environment's own reward go into
``info["sgr"]``::

    import gymnasium as gym
    import sgreward.envs
    from sgreward import RewardGenerator, paper_config
    from sgreward.gym.reward import SGRReward

    env = SGRReward(gym.make("sgreward/PathGrid-v0"),
                    RewardGenerator.from_config(paper_config()))

Inside :class:`gymnasium.vector.SyncVectorEnv` or :class:`~gymnasium.vector.AsyncVectorEnv`
pass env *factories*; :func:`make_sgr_env` is a picklable one (use it through
:func:`functools.partial`). :class:`sgreward.gym.vector.SGRVectorReward` instead evaluates all
sub-environments of a vector env in one call.
"""

from __future__ import annotations

import dataclasses
import warnings
import weakref
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Literal, SupportsFloat, TypedDict, cast

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec

from sgreward._validation import check_choice, check_number
from sgreward.config import SGRConfig, load_config, paper_config
from sgreward.core.generator import ActionEvaluation, RewardGenerator
from sgreward.engines import SGRGenerator, make_generator
from sgreward.errors import ConfigError, SensorInputError

__all__ = [
    "REWARD_MODES",
    "GeneratorLike",
    "Mode",
    "SGRInfo",
    "SGRReward",
    "SensorFn",
    "env_name",
    "make_sgr_env",
    "resolve_generator",
    "sgr_info",
    "step_info",
]

SensorFn = Callable[[Any, dict[str, Any]], Any]
"""``sensors(obs, info) -> block``: extracts a step's sensor block, ``(n_inputs, n_sensors)``."""

Mode = Literal["add", "replace", "cost"]
REWARD_MODES: tuple[Mode, ...] = ("add", "replace", "cost")
"""How the wrapped reward is made, with ``w`` the wrapper's ``weight``: ``"add"``:
``r = r_env + w M*`` (Eqs. 30-31); ``"replace"``: ``r = w M*``; ``"cost"``: ``r = r_env``
and ``info["cost"] = -w M*`` (>= 0, Safety-Gymnasium's convention for constrained RL)."""

GeneratorLike = SGRGenerator | SGRConfig | Callable[[], SGRGenerator]
"""A generator, a config to build one from, or a zero-argument factory of one."""

#: The wrapper that uses each generator (by id), so that no two envs share one.
_OWNERS: dict[int, weakref.ref[SGRReward]] = {}


class SGRInfo(TypedDict):
    """``info["sgr"]`` of a step (:func:`sgr_info`).

    Attributes:
        reward: ``M*`` (Eq. 17 or 14), before the wrapper's weight.
        evaluations: ``M_E`` per sensor (Eq. 12).
        active: Whether each sensor indicated danger in the step.
        env_reward: The environment's own reward.
        n_inputs: Inputs per sensor in the step.
    """

    reward: float
    evaluations: dict[str, float]
    active: dict[str, bool]
    env_reward: float
    n_inputs: int


def check_mode(owner: str, mode: object) -> Mode:
    """Validate a reward mode.

    Raises:
        ConfigError: If ``mode`` is not one of :data:`REWARD_MODES`.
    """
    why = "add: r = r_env + w M*; replace: r = w M*; cost: r = r_env, info['cost'] = -w M*"
    checked = check_choice(owner, "mode", mode, REWARD_MODES, why=why)
    return cast(Mode, checked)


def check_weight(owner: str, weight: object) -> float:
    """Validate the weight ``w`` of ``M*`` in the reward: a number in ``[0, 1e6]``.

    Raises:
        ConfigError: Otherwise.
    """
    return check_number(owner, "weight", weight, ge=0, le=1e6, why="the scale of SGR's term")


def resolve_generator(owner: str, source: object) -> SGRGenerator:
    """The generator ``source`` stands for.

    A generator itself, one built from a config, or a factory's (a zero-argument
    callable returning a generator).

    Raises:
        TypeError: If ``source`` is none of these, saying how to build one.
    """
    if isinstance(source, SGRConfig):
        return make_generator(source)
    if callable(source) and not isinstance(source, SGRGenerator):
        try:
            made = source()
        except TypeError as exc:
            raise TypeError(
                f"{owner}: generator must be a generator, a config or a zero-argument "
                f"factory; calling {source!r} raised {exc}"
            ) from exc
        return check_generator(owner, made)
    return check_generator(owner, source)


def check_generator(owner: str, generator: object) -> SGRGenerator:
    """Check that ``generator`` offers the SGR generator API (a common slip: a config).

    Accepts any :class:`~sgreward.SGRGenerator` (``isinstance``): a
    :class:`~sgreward.RewardGenerator` or a
    :class:`~sgreward.engines._reference.ReferenceGenerator` (see
    :func:`sgreward.make_generator`).

    Raises:
        TypeError: Otherwise, saying how to build one.
    """
    if not isinstance(generator, SGRGenerator) or not isinstance(
        getattr(generator, "sensor_names", None), tuple
    ):
        raise TypeError(
            f"{owner}: generator must be an SGR generator, got {type(generator).__name__}; "
            "build one with RewardGenerator.from_config(config) or make_generator(config)"
        )
    return generator


def combine_reward(mode: Mode, env_reward: float, sgr_term: float) -> float:
    """The wrapped reward from ``sgr_term = w M*``.

    ``r_env + w M*`` for ``"add"`` (Eqs. 30-31), ``w M*`` for ``"replace"``, ``r_env``
    for ``"cost"``.
    """
    if mode == "add":
        return env_reward + sgr_term
    return sgr_term if mode == "replace" else env_reward


def env_name(env: Any) -> str:
    """A short name for error messages: the registered id and the class, when known."""
    cls = type(getattr(env, "unwrapped", env)).__name__
    spec = getattr(env, "spec", None)
    env_id = getattr(spec, "id", None)
    return f"{env_id} ({cls})" if env_id else cls


def sgr_info(result: ActionEvaluation, env_reward: float) -> SGRInfo:
    """The ``info["sgr"]`` entry for one evaluated step (:class:`SGRInfo`)."""
    return step_info(
        result.sensor_names, float(result.reward), result.evaluations, result.active,
        int(result.n_inputs), float(env_reward),
    )  # fmt: skip


def step_info(
    names: tuple[str, ...], reward: float, evaluations: Any, active: Any, n_inputs: int,
    env_reward: float,
) -> SGRInfo:  # fmt: skip
    """:func:`sgr_info` of the parts: ``M_E`` and the flags as ``(n_sensors,)`` arrays."""
    # zip() without strict=: the names and arrays are one generator's, of one length, and
    # any keyword puts CPython's zip on a slower path (0.8 us of an RL step's 14 us, hot)
    return {
        "reward": reward,
        "evaluations": dict(zip(names, evaluations.tolist())),  # noqa: B905
        "active": dict(zip(names, active.tolist())),  # noqa: B905
        "env_reward": env_reward,
        "n_inputs": n_inputs,
    }


class SGRReward(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Self-generated reward for any environment that exposes its sensor readings.

    Each step runs ``generator.evaluate_action(block)`` on the step's sensor block and
    returns ``r_env + w M*`` (``mode="add"``: Eq. 31 with the logarithmic integration,
    Eq. 30 with the weighted average, ``r_env`` playing ``r_EX`` of Eq. 29), ``w M*`` alone
    (``"replace"``), or ``r_env`` with ``info["cost"] = -w M*`` (``"cost"``). The info
    gets ``"reward_sgr"`` (``w M*``) and ``"reward_env"`` beside ``info["sgr"]``
    (:class:`SGRInfo`); the last :class:`~sgreward.ActionEvaluation` is kept in
    :attr:`last_result`.

    One generator per environment: a generator already used by another live
    ``SGRReward`` is copied (with a warning), so envs never share learned state, in a
    ``DummyVecEnv`` as in a ``SubprocVecEnv``. The learned state persists across episodes
    by default, as a robot keeps learning what is normal; ``reset_generator=True`` forgets
    it at every ``reset``.

    The wrapper pickles when its env, generator and ``sensors`` callable do (a module-level
    function or a :func:`functools.partial` of one, not a lambda).

    Args:
        env: The environment. By default each step's ``info["sensors"]`` must hold the
            block of sensor inputs of that step, shape ``(n_inputs, n_sensors)`` in the
            generator's sensor order, a reading ``(n_sensors,)`` (one input), or a
            ``{name: values}`` mapping.
        generator: An SGR generator (a :class:`~sgreward.RewardGenerator` or any
            :class:`~sgreward.SGRGenerator`), a config to build one from, or a
            zero-argument factory of one (:data:`GeneratorLike`).
        sensors: Optional ``sensors(obs, info) -> block`` to extract the block instead.
        mode: One of :data:`REWARD_MODES`.
        reset_generator: Forget the generator's learned state at every ``reset``.
        weight: ``w``, the scale of ``M*`` in the reward, in ``[0, 1e6]``.

    Raises:
        ConfigError: On an unknown mode or a weight out of range.
        TypeError: If ``generator`` is not one of the above.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        generator: GeneratorLike,
        sensors: SensorFn | None = None,
        mode: Mode = "add",
        reset_generator: bool = False,
        weight: float = 1.0,
    ):
        owner = f"SGRReward on {env_name(env)}"
        self.mode: Mode = check_mode(owner, mode)
        self.weight = check_weight(owner, weight)
        gen = resolve_generator(owner, generator)
        if sensors is not None and not callable(sensors):
            raise TypeError(f"{owner}: sensors must be None or a callable (obs, info) -> block")
        # Recorded (deep-copied: the generator as it is now) so that env.spec can remake
        # this wrapper; see the spec property.
        gym.utils.RecordConstructorArgs.__init__(
            self,
            generator=generator,
            sensors=sensors,
            mode=mode,
            reset_generator=reset_generator,
            weight=weight,
        )
        gym.Wrapper.__init__(self, env)
        self.generator = self._own(owner, gen)
        self.sensors = sensors
        self.reset_generator = bool(reset_generator)
        self._last_result: ActionEvaluation | None = None
        self._evaluated = False  # a step evaluated since the reset (last_result: on demand)
        self._step = 0
        self._episode = 0

    def _own(self, owner: str, gen: SGRGenerator) -> SGRGenerator:
        """``gen``, or a copy of it if another live wrapper uses it (one per env)."""
        holder = _OWNERS.get(id(gen))
        other = holder() if holder is not None else None
        if other is not None and other is not self and other.generator is gen:
            warnings.warn(
                f"{owner}: this generator is already used by another SGRReward; this env "
                "gets a copy of it (pass a config or a factory to give each env its own)",
                UserWarning,
                stacklevel=3,
            )
            gen = gen.copy()
        _OWNERS[id(gen)] = weakref.ref(self)
        return gen

    def __setstate__(self, data: dict[str, Any]) -> None:
        self.__dict__.update(data)
        _OWNERS[id(self.generator)] = weakref.ref(self)

    def freeze(self) -> None:
        """Freeze the generator (evaluation mode, :meth:`RewardGenerator.freeze`).

        Reachable through a vector env: ``venv.env_method("freeze")`` (SB3) or
        ``envs.call("freeze")`` (Gymnasium).
        """
        self.generator.freeze()  # type: ignore[attr-defined]

    def unfreeze(self) -> None:
        """Let the generator learn again (:meth:`RewardGenerator.unfreeze`)."""
        self.generator.unfreeze()  # type: ignore[attr-defined]

    def save_generator(self, path: str | Path) -> None:
        """Save the generator's learned state to ``path`` (:meth:`RewardGenerator.save`)."""
        self.generator.save(path)  # type: ignore[attr-defined]

    def load_generator(self, path: str | Path) -> None:
        """Replace the generator with the one saved at ``path``.

        Raises:
            ConfigError: If the file's sensors are not this generator's.
        """
        loaded = RewardGenerator.load(path)
        if loaded.sensor_names != self.generator.sensor_names:
            raise ConfigError(
                f"{self._where()}: {path} holds sensors {list(loaded.sensor_names)}, this "
                f"env's generator has {list(self.generator.sensor_names)}",
                field="sensors",
            )
        self.generator = loaded
        _OWNERS[id(loaded)] = weakref.ref(self)

    @property
    def spec(self) -> EnvSpec | None:  # type: ignore[override]  # gymnasium's is read-only too
        """The env's spec with this wrapper added, so that :func:`gymnasium.make` can remake it.

        The remade wrapper gets its own copy of the generator as it was when this wrapper
        was built (each access to ``spec`` makes a new copy), never this one's live state.
        """
        spec = super().spec
        if spec is None or not spec.additional_wrappers:
            return spec
        ours = spec.additional_wrappers[-1]
        if not ours.kwargs or ours.kwargs.get("generator") is None:
            return spec
        source = ours.kwargs["generator"]
        if not isinstance(source, SGRGenerator):  # a config or a factory: remade as given
            return spec
        kwargs = {**ours.kwargs, "generator": source.copy()}
        wrappers = (*spec.additional_wrappers[:-1], dataclasses.replace(ours, kwargs=kwargs))
        return dataclasses.replace(spec, additional_wrappers=wrappers)

    @property
    def episode_steps(self) -> int:
        """Steps taken in the current episode."""
        return self._step

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the environment (and the generator, if ``reset_generator`` is set)."""
        if self.reset_generator:
            self.generator.reset()
        else:
            self.generator.begin_episode()  # thresholds restart here if their scope says so
        self._step = 0
        self._episode += 1
        self._last_result, self._evaluated = None, False
        return self.env.reset(seed=seed, options=options)

    @property
    def last_result(self) -> ActionEvaluation | None:
        """The last step's :class:`~sgreward.ActionEvaluation` (None before one).

        With a :class:`~sgreward.RewardGenerator` a step computes only the reward
        (:meth:`~sgreward.RewardGenerator.evaluate_reward`); this makes the evaluation of
        the generator's last action when asked.
        """
        if self._last_result is None and self._evaluated:
            self._last_result = self.generator.last_evaluation()  # type: ignore[attr-defined]
        return self._last_result

    def _where(self) -> str:
        return f"SGRReward on {env_name(self.env)}: step {self._step} of episode {self._episode}"

    def _block(self, obs: Any, info: Mapping[str, Any]) -> Any:
        if self.sensors is not None:
            try:
                block = self.sensors(obs, dict(info))
            except Exception as exc:  # the user's function: say where it failed
                raise SensorInputError(
                    f"{self._where()}: sensors(obs, info) raised {type(exc).__name__}: {exc}"
                ) from exc
            if block is None:
                raise SensorInputError(
                    f"{self._where()}: sensors(obs, info) returned None; it must return the "
                    f"step's block, shape (n_inputs, {len(self.generator.sensor_names)})"
                )
            return block
        if info.get("sensors") is None:
            raise SensorInputError(
                f"{self._where()}: no info['sensors'] (info keys: {sorted(info)}, "
                f"info['sensors'] = {info.get('sensors')!r}); make the "
                f"env put its block of shape (n_inputs, {len(self.generator.sensor_names)}) there, "
                "or pass sensors=callable(obs, info)"
            )
        return info["sensors"]

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the environment and add SGR's reward to it (Eqs. 30-31), or as the mode says.

        Raises:
            SensorInputError: If the step's block is missing or malformed; the message
                names the env, the step and the episode, and the generator is unchanged.
        """
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        self._step += 1
        block = self._block(obs, info)
        gen, r_env = self.generator, float(env_reward)
        try:
            if type(gen) is RewardGenerator:  # the reward alone; last_result on demand
                reward, result, st = gen.evaluate_reward(block), None, gen.state
                sgr = step_info(
                    gen.sensor_names, reward, st.m_e, st.active, int(st.inputs[0]), r_env
                )
            else:
                result = gen.evaluate_action(block)
                reward, sgr = result.reward, sgr_info(result, r_env)
        except SensorInputError as exc:
            raise SensorInputError(
                f"{self._where()}: {exc}", sensor=exc.sensor, index=exc.index
            ) from exc
        self._last_result, self._evaluated = result, True
        term = self.weight * reward
        info = dict(info)
        info["sgr"] = sgr
        info["reward_sgr"] = term
        info["reward_env"] = r_env
        if self.mode == "cost":
            info["cost"] = -term
        return obs, combine_reward(self.mode, r_env, term), terminated, truncated, info


def make_sgr_env(
    env_id: str,
    config: SGRConfig | str | Path | None = None,
    *,
    integration: str | None = None,
    sensors: SensorFn | None = None,
    mode: Mode = "add",
    reset_generator: bool = False,
    weight: float = 1.0,
    engine: str = "fast",
    **env_kwargs: Any,
) -> SGRReward:
    """Make a registered environment wrapped in :class:`SGRReward` (a picklable factory).

    Use it through :func:`functools.partial` as an env factory of
    :class:`gymnasium.vector.AsyncVectorEnv`, which builds each sub-environment in its
    own process::

        envs = gym.vector.AsyncVectorEnv([partial(make_sgr_env, "sgreward/PathGrid-v0")] * 4)

    Args:
        env_id: A Gymnasium id; ``"sgreward/..."`` ids are registered on demand.
        config: An :class:`~sgreward.SGRConfig`, a path to a TOML config, or ``None`` for
            the paper's configuration.
        integration: ``"logarithmic"`` or ``"weighted_average"`` to override the config's.
        sensors: ``sensors(obs, info) -> block``, see :class:`SGRReward`.
        mode: See :class:`SGRReward`.
        reset_generator: See :class:`SGRReward`.
        weight: See :class:`SGRReward`.
        engine: ``"fast"`` or ``"reference"``, see :func:`sgreward.make_generator`.
        **env_kwargs: Passed to :func:`gymnasium.make`.

    Returns:
        The wrapped environment, with a fresh generator of its own.
    """
    if env_id.startswith("sgreward/"):
        import sgreward.envs  # noqa: F401  (registers the sgreward/ ids)
    if config is None:
        cfg = paper_config()
    elif isinstance(config, SGRConfig):
        cfg = config
    elif isinstance(config, str | Path):
        cfg = load_config(config)
    else:
        raise TypeError(
            "make_sgr_env: config must be an SGRConfig, a path or None, "
            f"got {type(config).__name__}"
        )
    generator = make_generator(cfg, integration, engine)
    return SGRReward(
        gym.make(env_id, **env_kwargs),
        generator,
        sensors=sensors,
        mode=mode,
        reset_generator=reset_generator,
        weight=weight,
    )
