"""Compile (or load from numba's on-disk cache) every compiled kernel of the package.

numba compiles a kernel the first time it is called with a new signature and caches the
machine code beside the sources; :func:`warm_up` makes those first calls on a tiny
workload, so that the test suite, a benchmark or a user's first action does not pay for
compiling in the middle of its own work. ``python -m sgreward._warmup`` runs it.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["warm_up"]


def warm_up() -> float:
    """Run every kernel once on a tiny workload; returns the seconds it took."""
    start = time.perf_counter()
    from sgreward.agents.qlearning import QLearningAgent
    from sgreward.config import paper_config
    from sgreward.core.estimators import LinearARPredictor, SVRPredictor
    from sgreward.core.generator import RewardGenerator
    from sgreward.core.indicators import combine, magnitude, no_input, predictability
    from sgreward.core.predictors import sliding_windows
    from sgreward.core.stacked import StackedGenerators
    from sgreward.envs.path_grid import PathGridEnv
    from sgreward.experiment.compiled import train_sgr_compiled

    config = paper_config()
    rng = np.random.default_rng(0)
    block = np.column_stack([2.0 + 0.5 * rng.uniform(-1, 1, 20), np.full(20, 20.0), np.zeros(20)])
    for integration in ("logarithmic", "weighted_average"):
        gen = RewardGenerator.from_config(config, integration)
        for _ in range(7):
            gen.evaluate_action(block)
        gen.evaluate_action(block, trace=True)
        env = PathGridEnv(inputs_per_action=10, max_steps=3)
        env.reset(seed=0)
        agent = QLearningAgent(env.grid.n_rows * env.grid.n_cols, 4, np.random.default_rng(0))
        train_sgr_compiled(env, gen, agent, np.array([0.5]))
    # the linear predictor (the Ant's and an RL step's config): batch, streaming, stacked
    linear = config.with_predictor(kind="linear")
    gen = RewardGenerator.from_config(linear)
    for _ in range(7):
        gen.evaluate_action(block)
    gen.evaluate_reward(block[0])
    gen.begin_action()
    gen.observe(block[0])
    gen.end_action()
    stacked = StackedGenerators([RewardGenerator.from_config(linear) for _ in range(2)])
    stacked.evaluate(np.stack([block[:1], block[1:2]]), np.ones(2, dtype=np.bool_))
    # and the estimators, each kind on its own
    stream = block[:, 0].copy()
    for predictor in (SVRPredictor(window=3), LinearARPredictor(window=3)):
        predictor.fit(stream).predict(sliding_windows(stream, 3))
    magnitude(1.0, 0.5, 10.0, 0.08)
    predictability(1.0, 20.0)
    no_input(1.0, 250.0)
    combine(0.2, 0.7, 0.9)
    return time.perf_counter() - start


if __name__ == "__main__":  # pragma: no cover
    print(f"sgreward: kernels ready in {warm_up():.1f} s")
