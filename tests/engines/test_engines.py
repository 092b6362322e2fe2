"""The fast engine against the plain reference: same inputs, same numbers."""

from __future__ import annotations

import numpy as np
import pytest

import sgreward
from _support import random_blocks
from sgreward import (
    ConfigError,
    make_generator,
    paper_config,
)
from sgreward.core._svr_estimator import fit_rbf_svr
from sgreward.core._svr_solver import solve_epsilon_svr
from sgreward.core.predictors import training_pairs
from sgreward.engines import SGRGenerator
from sgreward.engines._reference import ReferenceGenerator
from sgreward.envs import default_map
from sgreward.experiment import ExperimentSettings, run_one

CONFIG = sgreward.paper_config()


def _svr_problems(rng, n):
    """Streams the sensors produce, in range units (noise on one level, a jump, pure noise,
    a 0/1 step) and in raw units (paved vibration 2 +- 0.5, a 2 -> 8 jump, a constant 70
    degrees), where the noise is wider than the tube and most pairs are support vectors."""
    for k in range(n):
        kind = k % 7
        if kind == 0:
            stream = 0.2 + 0.05 * rng.uniform(-1, 1, 100)
        elif kind == 1:
            stream = np.repeat(rng.uniform(0, 1, 2), 50) + 0.05 * rng.uniform(-1, 1, 100)
        elif kind == 2:
            stream = rng.uniform(0, 1, 100)
        elif kind == 3:
            stream = np.repeat([0.0, rng.uniform(0.2, 1)], 50)
        elif kind == 4:
            stream = 2.0 + 0.5 * rng.uniform(-1, 1, 100)
        elif kind == 5:
            stream = np.repeat([2.0, 8.0], 50) + 0.5 * rng.uniform(-1, 1, 100)
        else:
            stream = np.full(100, 70.0)
        yield stream


def test_compiled_svr_fit_equals_sklearn_svr():
    """The transcription of libsvm gives SVR's solution on 700 problems, shrinking included:
    the same support vectors and iterations, coefficients to 1e-12, predictions to 1e-9."""
    from sklearn.svm import SVR

    rng = np.random.default_rng(0)
    most_iterations, most_sv = 0, 0
    for stream in _svr_problems(rng, 700):
        x, y = training_pairs(stream, 5)
        model = SVR(kernel="rbf", C=1.0, epsilon=0.1, gamma="scale").fit(x, y)
        sv, coef, intercept, gamma = fit_rbf_svr(stream, 5, 1.0, 0.1, "scale")
        assert gamma == model._gamma  # bit for bit, like numpy's var
        np.testing.assert_array_equal(sv, model.support_vectors_)
        np.testing.assert_allclose(coef, model.dual_coef_[0], rtol=0, atol=1e-12)
        assert intercept == pytest.approx(model.intercept_[0], abs=1e-12)
        iterations = solve_epsilon_svr(x, y, 1.0, 0.1, gamma)[2]
        assert iterations == model.n_iter_
        most_iterations = max(most_iterations, iterations)
        most_sv = max(most_sv, sv.shape[0])
        if sv.shape[0]:
            d2 = ((x[:, None, :] - sv[None, :, :]) ** 2).sum(-1)
            ours = np.exp(-gamma * d2) @ coef + intercept
            np.testing.assert_allclose(ours, model.predict(x), rtol=0, atol=1e-9)
    assert most_iterations > 2 * 95  # some problems ran past libsvm's first shrinking
    assert most_sv >= 80  # and some have most of their 95 pairs as support vectors


@pytest.mark.parametrize("integration", ["logarithmic", "weighted_average"])
def test_engines_agree_on_random_streams(integration):
    fast = make_generator(CONFIG, integration, "fast")
    ref = make_generator(CONFIG, integration, "reference")
    assert isinstance(ref, ReferenceGenerator)
    for block in random_blocks(np.random.default_rng(21), 15):
        a, b = fast.evaluate_action(block), ref.evaluate_action(block)
        assert a.reward == pytest.approx(b.reward, abs=1e-9)
        np.testing.assert_allclose(a.evaluations, b.evaluations, atol=1e-9, rtol=0)
        np.testing.assert_array_equal(a.active, b.active)


def test_reproduction_is_the_same_on_both_engines(monkeypatch):
    calls = []
    original = ReferenceGenerator.evaluate_action

    def counted(self, block):
        calls.append(1)
        return original(self, block)

    monkeypatch.setattr(ReferenceGenerator, "evaluate_action", counted)
    grid = default_map()
    fast = ExperimentSettings(trials=2, max_steps=20, probes=2, seeds=(0,))
    ref = ExperimentSettings(trials=2, max_steps=20, probes=2, seeds=(0,), engine="reference")
    for method in ("PrevSGR", "PropSGR"):
        a = run_one(method, 0, fast, CONFIG, grid)
        b = run_one(method, 0, ref, CONFIG, grid)
        assert a.actions.tolist() == b.actions.tolist(), method
        np.testing.assert_allclose(a.returns, b.returns, atol=1e-7, rtol=0)
        assert a.greedy_path == b.greedy_path
        for key, by_label in a.probes.items():
            for label, probe in by_label.items():
                np.testing.assert_allclose(
                    probe.rewards, b.probes[key][label].rewards, atol=1e-9, rtol=0
                )
    assert len(calls) > 50  # the reference runs really ran on the reference engine


def test_reference_rejects_bad_blocks_before_changing_state():
    ref = make_generator(CONFIG, engine="reference")
    block = random_blocks(np.random.default_rng(2), 1)[0]
    ref.evaluate_action(block)
    before = ref.copy()
    block[4, 1] = np.nan
    with pytest.raises(sgreward.SensorInputError, match="sensor 'temperature' input 4"):
        ref.evaluate_action(block)
    assert [s.history for s in ref.sensors] == [s.history for s in before.sensors]  # type: ignore[attr-defined]


def test_unknown_engine():
    with pytest.raises(ConfigError, match="engine must be one of"):
        make_generator(CONFIG, engine="gpu")


def test_the_engines_satisfy_the_protocol():
    for engine in ("fast", "reference"):
        assert isinstance(make_generator(paper_config(), engine=engine), SGRGenerator)
    assert not isinstance(paper_config(), SGRGenerator)
