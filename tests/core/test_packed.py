"""The packed state (core/packed.py): views of three buffers, rebuilt alike in the kernels."""

from __future__ import annotations

import pickle

import numpy as np

from sgreward import RewardGenerator, paper_config
from sgreward.core.packed import pack, unpack


def used_generator() -> RewardGenerator:
    gen = RewardGenerator.from_config(paper_config().with_predictor(kind="linear"))
    rng = np.random.default_rng(5)
    for _ in range(30):
        gen.evaluate_action(
            np.column_stack([rng.uniform(1, 3, 20), np.full(20, 20.0), np.zeros(20)])
        )
    return gen


def test_unpack_rebuilds_every_field_as_a_view_of_the_buffers() -> None:
    state = used_generator().state
    views, packed = pack(state)
    rebuilt = unpack(*packed, views.scratch)
    assert type(rebuilt) is type(state)
    for name in state._fields:
        np.testing.assert_array_equal(getattr(rebuilt, name), getattr(state, name), err_msg=name)
        assert getattr(rebuilt, name).dtype == getattr(state, name).dtype, name
        if name != "scratch":
            buffer = packed[["float64", "int64", "bool"].index(str(getattr(state, name).dtype))]
            assert np.shares_memory(getattr(views, name), buffer), name
            assert np.shares_memory(getattr(rebuilt, name), buffer), name


def test_copies_and_pickles_are_packed_states_of_their_own() -> None:
    gen = used_generator()
    block = np.column_stack([np.full(20, 9.0), np.full(20, 60.0), np.zeros(20)])
    for twin in (gen.copy(), pickle.loads(pickle.dumps(gen))):
        assert all(np.shares_memory(twin.state.par, b) is False for b in gen._packed[:3])
        ours, theirs = gen.copy().evaluate_action(block), twin.evaluate_action(block)
        assert ours.reward == theirs.reward
        np.testing.assert_array_equal(ours.evaluations, theirs.evaluations)
        # what the kernels changed is what Python sees
        np.testing.assert_array_equal(twin.state.hist[0, -20:], block[:, 0])
    before = gen.state.hist.copy()
    gen.copy().evaluate_action(block)
    np.testing.assert_array_equal(gen.state.hist, before)
