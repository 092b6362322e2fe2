"""Evaluation engines: one API, two implementations.

* ``"fast"``: :class:`~sgreward.RewardGenerator`, compiled per-sensor passes
  (:mod:`sgreward.core.sensor`) and a compiled transcription of libsvm's SVR solver
  (:mod:`sgreward.core._svr_solver`); the experiment trains its SGR designs in one compiled loop
  (:mod:`sgreward.experiment.compiled`);
* ``"reference"``: :class:`~sgreward.engines._reference.ReferenceGenerator`, the literal
  per-input loop with one scikit-learn call per prediction (the oracle the tests hold the
  fast engine to, and the benchmarks' baseline).

Both satisfy :class:`SGRGenerator`, a runtime-checkable protocol: the wrappers, the replay
and the experiment check ``isinstance(generator, SGRGenerator)``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from sgreward._validation import check_choice
from sgreward.core.generator import ActionEvaluation, RewardGenerator

if TYPE_CHECKING:
    from sgreward.config import SGRConfig

__all__ = ["ENGINES", "SGRGenerator", "make_generator"]


#: Evaluation engines: the compiled, vectorized library and the plain reference loop.
ENGINES = ("fast", "reference")


@runtime_checkable
class SGRGenerator(Protocol):
    """What both engines offer: the batch and streaming APIs, copies and resets."""

    @property
    def sensor_names(self) -> tuple[str, ...]:
        """Names of the sensors, in column order."""
        ...

    def begin_action(self) -> None:
        """Start an action."""
        ...

    def observe(self, readings: Any) -> None:
        """Feed one input per sensor."""
        ...

    def end_action(self) -> ActionEvaluation:
        """Close the action and integrate."""
        ...

    def check_block(self, block: Any) -> Any:
        """Validate a block (n_inputs, n_sensors) without changing anything."""
        ...

    def evaluate_action(self, block: Any) -> ActionEvaluation:
        """Evaluate a whole action's block (n_inputs, n_sensors)."""
        ...

    def copy(self) -> SGRGenerator:
        """An independent deep copy."""
        ...

    def begin_episode(self) -> None:
        """Start an episode (thresholds restart if ``delta_scope = "episode"``)."""
        ...

    def reset(self) -> None:
        """Forget everything learned."""
        ...


def make_generator(
    config: SGRConfig, integration: str | None = None, engine: str = "fast"
) -> SGRGenerator:
    """A generator for ``config`` on the chosen engine.

    Args:
        config: A validated config.
        integration: Override of the config's integration method.
        engine: ``"fast"`` (:class:`RewardGenerator`, compiled per-sensor passes) or
            ``"reference"`` (:class:`sgreward.engines._reference.ReferenceGenerator`, the literal
            per-input loop with one scikit-learn call per prediction); same API, same
            numbers to 1e-9.

    Raises:
        ConfigError: On an unknown engine or integration.
    """
    if check_choice("make_generator", "engine", engine, ENGINES) == "fast":
        return RewardGenerator.from_config(config, integration)
    from sgreward.engines._reference import ReferenceGenerator

    return ReferenceGenerator.from_config(config, integration)
