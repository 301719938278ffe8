"""Predict-the-mean: the training marginal, sampled i.i.d. after the seed window."""

import numpy as np
import pytest

from rgp_zoo.data.errors import WindowError
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.toy import toy_control
from rgp_zoo.metrics import score_prediction
from rgp_zoo.models import get_architecture
from rgp_zoo.models.base import ConfigError, IncompatibleDataError
from rgp_zoo.models.mean_forecast import MeanForecast, MeanForecastConfig


def _train(seed=0):
    rng = np.random.default_rng(seed)
    return SequenceBatch(
        Sequence(rng.normal([1.0, -2.0, 0.0], [0.5, 2.0, 1.0], (t, 3)), name=f"s{i}")
        for i, t in enumerate((40, 70, 55))
    )


def test_fit_stores_the_pooled_training_statistics():
    train = _train()
    fitted = MeanForecast().fit(train, MeanForecastConfig())
    pooled = np.concatenate([s.y for s in train])
    np.testing.assert_allclose(fitted.extras["mean"], pooled.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(
        fitted.extras["std"], pooled.std(axis=0, ddof=1), rtol=1e-12
    )
    assert get_architecture("mean_forecast").probabilistic


def test_samples_follow_the_training_marginal():
    train = _train(1)
    arch = MeanForecast()
    fitted = arch.fit(train, MeanForecastConfig())
    seq = train[1]
    pred = arch.predict(fitted, seq, seed_length=10, num_paths=2000, seed=3)
    assert pred.samples.shape == (2000, seq.T, 3) and not pred.deterministic
    seed_frames = np.broadcast_to(seq.y[:10], (2000, 10, 3))
    np.testing.assert_array_equal(pred.samples[:, :10], seed_frames)
    draws = pred.forecast_samples.reshape(-1, 3)  # 2000 × 60 i.i.d. draws per channel
    m, s = fitted.extras["mean"], fitted.extras["std"]
    n = draws.shape[0]
    # 4 standard errors of a Gaussian sample mean and standard deviation
    assert np.all(np.abs(draws.mean(axis=0) - m) < 4 * s / np.sqrt(n))
    assert np.all(np.abs(draws.std(axis=0, ddof=1) - s) < 4 * s / np.sqrt(2 * n))
    # i.i.d. in time: neighbouring steps uncorrelated
    f = pred.forecast_samples[:, :, 0]
    lag1 = np.corrcoef(f[:, :-1].ravel(), f[:, 1:].ravel())[0, 1]
    assert abs(lag1) < 4 / np.sqrt(f[:, 1:].size)
    # same seed, same paths; another seed, other paths
    again = arch.predict(fitted, seq, seed_length=10, num_paths=2000, seed=3)
    np.testing.assert_array_equal(pred.samples, again.samples)
    other = arch.predict(fitted, seq, seed_length=10, num_paths=2000, seed=4)
    assert not np.allclose(pred.forecast_samples, other.forecast_samples)


def test_calibrated_on_data_from_the_marginal():
    # test data drawn from the training distribution: the intervals must cover
    train, test = _train(2), _train(3)
    arch = MeanForecast()
    fitted = arch.fit(train, MeanForecastConfig())
    cov = [
        score_prediction(arch.predict(fitted, s, seed_length=5, num_paths=500), s.y)
        .coverage[0.9]
        for s in test
    ]
    # 150 steps × 3 channels, independent: binomial sd at 90 % ≈ 0.014
    assert abs(np.mean(cov) - 0.9) < 0.05


def test_constant_channel_floor_horizon_and_errors():
    y = np.c_[np.linspace(0, 1, 30), np.full(30, 4.0)]
    train = SequenceBatch([Sequence(y, name="c")])
    arch = MeanForecast()
    fitted = arch.fit(train, MeanForecastConfig(min_std=1e-3))
    assert fitted.extras["std"][1] == 1e-3
    # controls are not used: any horizon, and controls are ignored
    _, test = toy_control(0)
    fitted2 = arch.fit(test, MeanForecastConfig())
    long = arch.predict(fitted2, test[0], seed_length=20, horizon=500, num_paths=3)
    assert long.T == 520
    with pytest.raises(WindowError, match=r"longer than sequence"):
        arch.predict(fitted2, test[0], seed_length=201)
    with pytest.raises(IncompatibleDataError, match=r"D_y"):
        arch.predict(fitted, Sequence(np.zeros((40, 3))), seed_length=20, num_paths=3)
    with pytest.raises(ConfigError, match=r"min_std must be > 0"):
        MeanForecastConfig(min_std=0.0)
