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
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Literal, SupportsFloat

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec

from sgreward.config import SGRConfig, load_config, paper_config
from sgreward.core.generator import ActionEvaluation
from sgreward.engines import SGRGenerator, make_generator
from sgreward.errors import ConfigError, SensorInputError

__all__ = ["REWARD_MODES", "Mode", "SGRReward", "SensorFn", "env_name", "make_sgr_env", "sgr_info"]

SensorFn = Callable[[Any, dict[str, Any]], Any]
"""``sensors(obs, info) -> block``: extracts a step's sensor block, ``(n_inputs, n_sensors)``."""

Mode = Literal["add", "replace"]
REWARD_MODES: tuple[Mode, ...] = ("add", "replace")
"""How the wrapped reward is made: ``"add"``: ``r = r_env + M*`` (Eqs. 30-31);
``"replace"``: ``r = M*``. (Formerly ``MODES``, a deprecated alias: sweeps have modes too.)"""


def __getattr__(name: str) -> Any:
    if name == "MODES":
        import warnings

        warnings.warn(
            f"{__name__}.MODES is deprecated; use REWARD_MODES", DeprecationWarning, stacklevel=2
        )
        return REWARD_MODES
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def check_mode(owner: str, mode: object) -> Mode:
    """Validate a reward mode.

    Raises:
        ConfigError: If ``mode`` is not ``"add"`` or ``"replace"``.
    """
    if mode == "add":
        return "add"
    if mode == "replace":
        return "replace"
    raise ConfigError(
        f"{owner}: mode must be 'add' (r_env + M*) or 'replace' (M*), got {mode!r}", field="mode"
    )


def check_generator(owner: str, generator: object) -> SGRGenerator:
    """Check that ``generator`` offers the SGR generator API (a common slip: a config).

    Accepts any :class:`~sgreward.SGRGenerator` (``isinstance``): a
    :class:`~sgreward.RewardGenerator` or a
    :class:`~sgreward.engines.reference.ReferenceGenerator` (see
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


def combine_reward(mode: Mode, env_reward: float, sgr_reward: float) -> float:
    """The wrapped reward: ``r_env + M*`` for ``"add"`` (Eqs. 30-31), ``M*`` for ``"replace"``."""
    return env_reward + sgr_reward if mode == "add" else sgr_reward


def env_name(env: Any) -> str:
    """A short name for error messages: the registered id and the class, when known."""
    cls = type(getattr(env, "unwrapped", env)).__name__
    spec = getattr(env, "spec", None)
    env_id = getattr(spec, "id", None)
    return f"{env_id} ({cls})" if env_id else cls


def sgr_info(result: ActionEvaluation, env_reward: float) -> dict[str, Any]:
    """The ``info["sgr"]`` entry for one evaluated step.

    Returns:
        ``{"reward": M*, "evaluations": {name: M_E}, "active": {name: bool},
        "env_reward": r_env, "n_inputs": n}``: ``M*`` of Eq. 17 (or 14), ``M_E`` of
        Eq. 12 per sensor.
    """
    names = result.sensor_names
    return {
        "reward": float(result.reward),
        "evaluations": result.as_dict(),
        "active": {n: bool(a) for n, a in zip(names, result.active, strict=True)},
        "env_reward": float(env_reward),
        "n_inputs": int(result.n_inputs),
    }


class SGRReward(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Self-generated reward for any environment that exposes its sensor readings.

    Each step runs ``generator.evaluate_action(block)`` on the step's sensor block and
    returns ``r_{t+1} = r_env + M*`` (``mode="add"``: Eq. 31 with the logarithmic
    integration, Eq. 30 with the weighted average, ``r_env`` playing ``r_EX`` of Eq. 29)
    or ``M*`` alone (``mode="replace"``). ``info["sgr"]`` holds ``"reward"`` (``M*``),
    ``"evaluations"`` (``{name: M_E}``, Eq. 12), ``"active"`` (``{name: bool}``),
    ``"env_reward"`` and ``"n_inputs"``; the last :class:`~sgreward.ActionEvaluation` is
    kept in :attr:`last_result`.

    The generator's learned state (thresholds, histories, predictors) persists across
    episodes by default, as a robot keeps learning what is normal. Episodes are then not
    reproducible from the env seed alone; pass ``reset_generator=True`` for that.

    The wrapper pickles when its env, generator and ``sensors`` callable do (a module-level
    function or a :func:`functools.partial` of one, not a lambda).

    Args:
        env: The environment. By default each step's ``info["sensors"]`` must hold the
            block of sensor inputs of that step, shape ``(n_inputs, n_sensors)`` in the
            generator's sensor order (or a ``{name: (n_inputs,)}`` mapping).
        generator: The SGR generator (one per environment: it carries state), a
            :class:`~sgreward.RewardGenerator` or any :class:`~sgreward.SGRGenerator`.
        sensors: Optional ``sensors(obs, info) -> block`` to extract the block instead.
        mode: ``"add"`` returns ``r_env + M*``; ``"replace"`` returns ``M*``.
        reset_generator: Forget the generator's learned state at every ``reset``.

    Raises:
        ConfigError: On an unknown mode.
        TypeError: If ``generator`` is not an SGR generator (:class:`~sgreward.SGRGenerator`).
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        generator: SGRGenerator,
        sensors: SensorFn | None = None,
        mode: Mode = "add",
        reset_generator: bool = False,
    ):
        owner = f"SGRReward on {env_name(env)}"
        self.mode: Mode = check_mode(owner, mode)
        self.generator = check_generator(owner, generator)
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
        )
        gym.Wrapper.__init__(self, env)
        self.sensors = sensors
        self.reset_generator = bool(reset_generator)
        self.last_result: ActionEvaluation | None = None
        self._step = 0
        self._episode = 0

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
        kwargs = {**ours.kwargs, "generator": ours.kwargs["generator"].copy()}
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
        self.last_result = None
        return self.env.reset(seed=seed, options=options)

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
        """Step the environment and replace or augment its reward with SGR's (Eqs. 30-31).

        Raises:
            SensorInputError: If the step's block is missing or malformed; the message
                names the env, the step and the episode, and the generator is unchanged.
        """
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        self._step += 1
        block = self._block(obs, info)
        try:
            result = self.generator.evaluate_action(block)
        except SensorInputError as exc:
            raise SensorInputError(
                f"{self._where()}: {exc}", sensor=exc.sensor, index=exc.index
            ) from exc
        self.last_result = result
        r_env = float(env_reward)
        reward = combine_reward(self.mode, r_env, result.reward)
        info = dict(info)
        info["sgr"] = sgr_info(result, r_env)
        return obs, reward, terminated, truncated, info


def make_sgr_env(
    env_id: str,
    config: SGRConfig | str | Path | None = None,
    *,
    integration: str | None = None,
    mode: Mode = "add",
    reset_generator: bool = False,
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
        mode: See :class:`SGRReward`.
        reset_generator: See :class:`SGRReward`.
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
        gym.make(env_id, **env_kwargs), generator, mode=mode, reset_generator=reset_generator
    )
