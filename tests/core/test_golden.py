"""Today's engine against the golden stream: the rewards sgreward 0.3.0 gave (tests/data)."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from _support import DATA

sys.path.insert(0, str(DATA))

import golden_stream

GOLDEN = np.load(DATA / "golden_stream.npz")


def replay(kind: str, integration: str = "logarithmic", streaming: bool = False) -> np.ndarray:
    gen = golden_stream.generator(kind, integration)
    rewards, start = [], 0
    inputs, lengths = GOLDEN["inputs"], GOLDEN["lengths"]
    for length in lengths:
        block = inputs[start : start + int(length)]
        start += int(length)
        if streaming:
            gen.begin_action()
            for row in block:
                gen.observe(row)
            rewards.append(gen.end_action().reward)
        else:
            rewards.append(gen.evaluate_action(block).reward)
    return np.array(rewards)


def test_the_recorded_stream_is_the_one_the_script_makes() -> None:
    inputs, lengths = golden_stream.stream()
    np.testing.assert_array_equal(inputs, GOLDEN["inputs"])
    np.testing.assert_array_equal(lengths, GOLDEN["lengths"])


@pytest.mark.parametrize("kind", ["svr", "last"])
@pytest.mark.parametrize("streaming", [False, True])
def test_svr_and_last_value_rewards_are_0_3_0s_bit_for_bit(kind: str, streaming: bool) -> None:
    np.testing.assert_array_equal(replay(kind, streaming=streaming), GOLDEN[f"rewards_{kind}"])


@pytest.mark.parametrize(
    ("integration", "key"),
    [("logarithmic", "rewards_linear"), ("weighted_average", "rewards_linear_weighted")],
)
def test_linear_rewards_are_0_3_0s_to_rounding(integration: str, key: str) -> None:
    """0.4 fits the linear predictor from running sums in scalar code, 0.3.0 by LAPACK.

    The same ridge system, solved another way: the fits agree to about 1e-14, the rewards
    to 1e-12 (measured: see docs/performance.md), and each is deterministic on its own.
    """
    golden = GOLDEN[key]
    ours = replay("linear", integration)
    np.testing.assert_allclose(ours, golden, rtol=0, atol=1e-12)
    assert ((ours == 0) == (golden == 0)).all()  # the same actions rated dangerous
    np.testing.assert_array_equal(replay("linear", integration, streaming=True), ours)


LINEAR_0_4 = np.load(DATA / "golden_linear_0_4.npz")


@pytest.mark.parametrize(
    ("integration", "key"),
    [("logarithmic", "rewards_linear"), ("weighted_average", "rewards_linear_weighted")],
)
def test_linear_rewards_are_the_running_sums_engines_bit_for_bit(integration: str, key: str):
    """The linear rewards of 0.4's running-sums engine, recorded at 6d675a9 (before the
    allocation-free kernels): every later speed-up must give them bit for bit."""
    np.testing.assert_array_equal(replay("linear", integration), LINEAR_0_4[key])
