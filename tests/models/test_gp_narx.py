"""GP-NARX known answers, determinism, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from jitted import elbo_loss

from rgp_zoo.data import WindowError, toy
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.models import ConfigError, IncompatibleDataError, get_architecture
from rgp_zoo.models.gp_narx import Config


def test_continues_the_thesis_sine(narx_sine):
    fitted, test = narx_sine
    seq = test[0]
    pred = fitted.predict(seq, seed_length=20, num_paths=100, seed=1)
    assert pred.samples.shape == (100, 200, 1)
    np.testing.assert_array_equal(pred.samples[:, :20], np.broadcast_to(seq.y[:20], (100, 20, 1)))
    mse = np.mean((pred.mean[20:] - seq.y[20:]) ** 2)  # 180 steps, seed excluded
    assert mse <= 0.01, mse


def test_noisy_sine_intervals_are_calibrated(narx_noisy_sine):
    fitted, test = narx_noisy_sine
    seq = test[0]
    pred = fitted.predict(seq, seed_length=20, num_paths=200, seed=2)
    lo, hi = np.quantile(pred.forecast_samples, [0.05, 0.95], axis=0)
    truth = seq.y[20:]
    coverage = np.mean((truth >= lo) & (truth <= hi))
    assert 0.80 <= coverage <= 0.99, coverage


def test_same_seed_same_numbers():
    arch = get_architecture("gp_narx")
    train, test = toy.toy_control(0, n_train=1, n_test=1, length=60)
    cfg = Config(lag_y=2, lag_u=2, gp=SparseGPConfig(num_inducing=8))
    tc = TrainConfig(stages=(Stage(steps=30, learning_rate=0.02),), batch_size=16)
    a = fit_model(arch, train, cfg, tc, seed=3)
    b = fit_model(arch, train, cfg, tc, seed=3)
    np.testing.assert_array_equal(a.elbo_trace, b.elbo_trace)
    pa = a.predict(test[0], seed_length=5, num_paths=7, seed=4)
    pb = b.predict(test[0], seed_length=5, num_paths=7, seed=4)
    np.testing.assert_array_equal(pa.samples, pb.samples)
    c = fit_model(arch, train, cfg, tc, seed=5)
    assert not np.array_equal(a.elbo_trace, c.elbo_trace)


def test_minibatch_elbo_is_scaled_to_the_full_data():
    """The minibatch loss is an unbiased estimate of the full-batch loss."""
    import jax
    from numpyro.infer import TraceMeanField_ELBO

    arch = get_architecture("gp_narx")
    train, _ = toy.toy_control(1, n_train=1, n_test=1, length=80)
    cfg = Config(lag_y=2, lag_u=1, gp=SparseGPConfig(num_inducing=6, estimator="analytic"))
    data = arch.training_data(train, cfg)
    n = 4 * (data["X"].shape[0] // 4)
    data = {k: v[:n] for k, v in data.items()}
    fitted = fit_model(arch, train, cfg, TrainConfig(stages=(Stage(steps=5, learning_rate=0.01),)))
    params = {k: np.asarray(v) for k, v in fitted.params.items()}
    loss = TraceMeanField_ELBO()
    key = jax.random.PRNGKey(0)
    full = elbo_loss(loss, key, params, arch.model, arch.guide, data, config=cfg,
                     n_total=n)
    # average over a partition of the windows into 4 minibatches
    parts = np.array_split(np.arange(n), 4)
    kl_free = [elbo_loss(loss, key, params, arch.model, arch.guide,
                         {k: v[p] for k, v in data.items()}, config=cfg, n_total=n)
               for p in parts]
    # each minibatch loss = KL + (n/B)·ELL_B; with equal B the mean equals the full
    # loss exactly (the analytic estimator has no Monte Carlo noise)
    np.testing.assert_allclose(np.mean(kl_free), float(full), rtol=1e-10)


@pytest.mark.slow  # known answer: a 300-step fit, compiled for this test alone
def test_controls_drive_the_rollout():
    arch = get_architecture("gp_narx")
    train, test = toy.toy_control(0, n_train=2, n_test=1, length=100)
    cfg = Config(lag_y=2, lag_u=2, gp=SparseGPConfig(num_inducing=15))
    fitted = fit_model(arch, train, cfg, TrainConfig(stages=(Stage(steps=300, learning_rate=0.03),)))
    seq = test[0]
    pred = fitted.predict(seq, seed_length=10, num_paths=50, seed=0)
    mse_model = np.mean((pred.mean[10:] - seq.y[10:]) ** 2)
    mse_mean = np.mean((seq.y[10:] - seq.y[:10].mean(0)) ** 2)
    assert mse_model < 0.5 * mse_mean, (mse_model, mse_mean)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"lag_y": 0}, "lag_y >= 1"),
        ({"init_noise": 0.0}, "init_noise must be a positive"),
        ({"init_noise": -1.0}, "init_noise must be a positive"),
        ({"lag_u": -1}, "lag_u must be >= 0"),
    ],
)
def test_bad_config(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Config(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"init_variance": 0.0}, "init_variance must be a positive"),
        ({"init_lengthscale": -2.0}, "init_lengthscale must be positive"),
        ({"init_lengthscale": 0.0}, "init_lengthscale must be positive"),
        ({"kernel": "rbff"}, "unknown kernel 'rbff'"),
        ({"q_family": "diag"}, "unknown q_family"),
        ({"num_inducing": 0}, "num_inducing must be >= 1"),
    ],
)
def test_bad_gp_config(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        SparseGPConfig(**kwargs)


def test_lag_longer_than_sequence():
    arch = get_architecture("gp_narx")
    train, _ = toy.sine(0, length=10)
    with pytest.raises(WindowError, match="too short for lags L_y=20"):
        fit_model(arch, train, Config(lag_y=20), TrainConfig(stages=(Stage(steps=1, learning_rate=0.1),)))


def test_control_lag_without_controls():
    arch = get_architecture("gp_narx")
    train, _ = toy.sine(0)
    with pytest.raises(IncompatibleDataError, match="needs a control input"):
        fit_model(arch, train, Config(lag_y=2, lag_u=1),
                 TrainConfig(stages=(Stage(steps=1, learning_rate=0.1),)))


def test_seed_window_longer_than_sequence(narx_sine):
    fitted, test = narx_sine
    with pytest.raises(WindowError, match="longer than sequence 'sine_test'"):
        fitted.predict(test[0], seed_length=500)
    with pytest.raises(WindowError, match="shorter than the model's history"):
        fitted.predict(test[0], seed_length=5)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"likelihood": "laplace"}, "likelihood must be one of"),
        ({"likelihood": "student_t", "init_df": 2.0}, "init_df must be > 2"),
    ],
)
def test_bad_likelihood_config(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Config(**kwargs)


def test_gaussian_default_keeps_the_result_hashes():
    from rgp_zoo.models.config_io import config_identity

    assert "likelihood" not in config_identity(Config())
    assert "init_df" not in config_identity(Config())
    ident = config_identity(Config(likelihood="student_t"))
    assert ident["likelihood"] == "student_t"


@pytest.fixture(scope="module")
def student_t_sine():
    arch = get_architecture("gp_narx")
    train, test = toy.sine(0)
    cfg = Config(lag_y=20, likelihood="student_t",
                 gp=SparseGPConfig(num_inducing=20, estimator="analytic"))
    # the Gaussian sine fixture's schedule (tests/conftest.py SINE_TRAIN)
    train_config = TrainConfig(stages=(Stage(steps=600, learning_rate=0.03),))
    return fit_model(arch, train, cfg, train_config, seed=0), test


def test_student_t_continues_the_thesis_sine(student_t_sine):
    fitted, test = student_t_sine
    assert set(fitted.params) >= {"noise", "df"}
    assert np.all(np.asarray(fitted.params["df"]) > 0)  # ν − 2
    seq = test[0]
    pred = fitted.predict(seq, seed_length=20, num_paths=100, seed=1)
    mse = np.mean((pred.mean[20:] - seq.y[20:]) ** 2)
    assert mse <= 0.01, mse


def test_student_t_rollout_draws_student_t_noise(student_t_sine):
    """One step ahead, the paths spread as f's variance plus σ² ν / (ν − 2), with
    the heavy tails of ν = 5 (excess kurtosis 6; a Gaussian's is 0)."""
    from dataclasses import replace

    from scipy import stats

    fitted, test = student_t_sine
    params = dict(fitted.params, noise=np.full(1, 0.01), df=np.full(1, 3.0))
    noisy = replace(fitted, params=params)
    pred = noisy.predict(test[0], seed_length=20, horizon=1, num_paths=20000, seed=3)
    step = pred.samples[:, 20, 0]
    expected_var = 0.01 * 5.0 / 3.0  # f's own variance is ~1e-6 after the fit
    assert np.var(step) == pytest.approx(expected_var, rel=0.1)
    assert stats.kurtosis(step) > 2.0
