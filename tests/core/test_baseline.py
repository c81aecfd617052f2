"""The person's running baseline: causal, starts at the prior, adapts within a few movements, resets."""

import itertools

import numpy as np
import pytest

from carefulness_ros.core.baseline import (
    Baseline,
    BaselineConfig,
    MovementBaseline,
    baselines_of,
    movement_statistics,
    prior_of,
)
from carefulness_ros.core.errors import ConfigError

S = 1_000_000_000
PRIOR = Baseline(samples=15.0, path=600.0, peak=80.0)


def movement(samples: int, peak: float) -> np.ndarray:
    return (peak * np.sin(np.linspace(0.05, np.pi - 0.05, samples))).astype(np.float32)


def test_statistics_of_a_movement():
    v = np.array([1.0, 3.0, 2.0], np.float32)
    assert movement_statistics(v).tolist() == [3.0, 6.0, 3.0]
    assert movement_statistics(np.array([np.nan, 0.0], np.float32)).min() > 0  # logs stay finite


def test_starts_at_the_prior_and_moves_to_the_person():
    stage = MovementBaseline(PRIOR, BaselineConfig(window=9, quantile=0.5, prior_weight=2.0))
    first = stage.at(0)
    assert (first.samples, first.path, first.peak, first.observed) == (15.0, 600.0, 80.0, 0)
    slow = movement(30, 40.0)  # a person twice as slow and far as the prior
    estimates = []
    for k in range(9):
        stage.observe(k * 3 * S, k * 3 * S + 2 * S, slow)
        estimates.append(stage.at((k * 3 + 2) * S + S // 2).samples)
    assert estimates[0] == pytest.approx(np.exp((2 * np.log(15) + np.log(30)) / 3))
    assert all(a < b for a, b in itertools.pairwise(estimates))  # closer with every movement
    assert estimates[-1] == pytest.approx(np.exp((2 * np.log(15) + 9 * np.log(30)) / 11))


def test_is_causal_a_movement_that_ends_later_is_not_used():
    stage = MovementBaseline(PRIOR, BaselineConfig(prior_weight=0.0))
    stage.observe(0, 5 * S, movement(20, 50.0))
    assert stage.at(4 * S).observed == 0  # it had not ended when this one started
    assert stage.at(6 * S).observed == 1


def test_low_quantile_weighs_the_short_movements():
    config = BaselineConfig(window=3, quantile=0.0, prior_weight=0.0)
    stage = MovementBaseline(PRIOR, config)
    for k, n in enumerate((10, 40, 20)):
        stage.observe(k * 10 * S, k * 10 * S + S, movement(n, 50.0))
    assert stage.at(40 * S).samples == pytest.approx(10.0)
    stage.observe(40 * S, 41 * S, movement(30, 50.0))  # the window keeps the last three: 40, 20, 30
    assert stage.at(50 * S).samples == pytest.approx(20.0)


def test_a_long_gap_or_a_backwards_stamp_starts_over():
    stage = MovementBaseline(PRIOR, BaselineConfig(reset_gap_s=30.0))
    stage.observe(0, S, movement(30, 40.0))
    assert stage.at(20 * S).observed == 1
    assert stage.at(40 * S).observed == 0 and stage.resets == 1
    stage.observe(40 * S, 41 * S, movement(30, 40.0))
    assert stage.at(10 * S).observed == 0 and stage.resets == 2  # a bag replayed from its start
    stage.observe(10 * S, 11 * S, movement(30, 40.0))
    stage.reset()
    assert stage.at(12 * S).observed == 0


def test_baselines_of_a_stream_match_the_stage_fed_live():
    rng = np.random.default_rng(0)
    stream = [(k * 4 * S, k * 4 * S + int(rng.uniform(1, 3) * S), movement(int(rng.integers(12, 40)), 60.0))
              for k in range(12)]
    offline = baselines_of(stream, PRIOR)
    stage = MovementBaseline(PRIOR)
    for (start, end, speeds), expected in zip(stream, offline, strict=True):
        assert stage.at(start) == expected
        stage.observe(start, end, speeds)


def test_prior_and_config_are_checked():
    with pytest.raises(ValueError, match="positive"):
        Baseline.from_record({"samples": 0, "path": 1, "peak": 1})
    with pytest.raises(ConfigError, match="quantile"):
        BaselineConfig(quantile=1.5)
    prior = prior_of([movement(10, 20.0), movement(30, 60.0)], BaselineConfig(quantile=0.5))
    assert prior.samples == pytest.approx(np.sqrt(10 * 30))
    assert Baseline.from_record(prior.to_record()).peak == pytest.approx(prior.peak, rel=1e-6)
