"""The stacked engine (sgreward.core.stacked) gives each generator its own numbers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import sgreward
from sgreward import RewardGenerator, paper_config
from sgreward.core import stacked

gym.register_envs(sgreward)


def test_the_stacked_engine_gives_each_generators_own_numbers_bit_for_bit() -> None:
    config = paper_config().with_predictor(kind="linear")
    rng = np.random.default_rng(11)
    alone = [RewardGenerator.from_config(config) for _ in range(4)]
    together = [g.copy() for g in alone]
    engine = stacked.StackedGenerators(together)
    for step in range(40):
        blocks = np.stack(
            [
                np.column_stack([rng.uniform(1, 9, 5), rng.uniform(15, 70, 5), np.zeros(5)])
                for _ in range(4)
            ]
        )
        stepped = rng.random(4) < 0.8
        if step == 20:
            together[2].reset()  # a replaced state is noticed and restacked
            alone[2].reset()
        refused, out, _ = engine.evaluate(blocks, stepped)
        assert refused == -1
        for e in np.flatnonzero(stepped):
            res = alone[e].evaluate_action(blocks[e])
            assert out[e, 0] == res.reward
            np.testing.assert_array_equal(out[e, 1:4], res.evaluations)
    for a, b in zip(alone, together, strict=True):
        np.testing.assert_array_equal(a.state.hist, b.state.hist)
        np.testing.assert_array_equal(a.state.lin, b.state.lin)


def test_blocks_of_another_dtype_or_layout_give_their_float64_values_numbers() -> None:
    """The stack's bound kernel keeps its first call's types; a float32 or a strided block
    after a float64 one is made C-contiguous float64 first (numba refused float32 before)."""
    config = paper_config().with_predictor(kind="linear")
    rng = np.random.default_rng(12)
    engine = stacked.StackedGenerators([RewardGenerator.from_config(config) for _ in range(2)])
    twin = stacked.StackedGenerators([RewardGenerator.from_config(config) for _ in range(2)])
    stepped = np.ones(2, dtype=np.bool_)
    for step in range(20):
        values = np.stack(
            [np.column_stack([rng.uniform(1, 9, 3), rng.uniform(15, 70, 3), np.zeros(3)])] * 2
        ).astype(np.float32)  # exactly representable as float32 and as float64
        wide = np.zeros((2, 3, 6))
        wide[:, :, ::2] = values
        given = values.astype(np.float64) if step == 0 else [values, wide[:, :, ::2]][step % 2]
        _, got, _ = engine.evaluate(given, stepped)
        _, expected, _ = twin.evaluate(values.astype(np.float64), stepped)
        np.testing.assert_array_equal(got, expected)
