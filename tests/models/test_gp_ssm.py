"""GP-SSM (PR-SSM): the kink transition, a linear system, ELBO terms, bad input."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jitted import elbo_loss
from numpyro import handlers
from numpyro.infer import TraceMeanField_ELBO

from rgp_zoo.data import Sequence, SequenceBatch, WindowError, toy
from rgp_zoo.data.toy import _smooth_random_control
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.gp.posterior import layer_posterior
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.models import ConfigError, IncompatibleDataError, get_architecture
from rgp_zoo.models.gp_ssm import Config
from rgp_zoo.models.recognition import EncoderConfig

ARCH = get_architecture("gp_ssm")


def kink(x: np.ndarray) -> np.ndarray:
    """The "kink" transition of the GP-SSM literature (Ialongo et al. 2019)."""
    return 0.8 + (x + 0.2) * (1.0 - 5.0 / (1.0 + np.exp(-2.0 * x)))


@pytest.mark.slow  # known answer: a 600-step fit, compiled for this test alone
def test_recovers_the_kink_transition():
    rng = np.random.default_rng(0)
    x = np.zeros(200)
    x[0] = rng.normal()
    for t in range(199):
        x[t + 1] = kink(x[t]) + 0.01 * rng.standard_normal()
    y = x + 0.05 * rng.standard_normal(200)
    # PR-SSM draws trajectories from the transition, blind to later observations;
    # the kink's slopes reach -4, so draws decorrelate from the data within a few
    # steps: short subsequences (3 steps, every start) keep the bound informative.
    # An encoder window of 1 frame: with 2+ frames the encoder learns to move x_0
    # so that x_1 fits y_1 under the current f, which stalls learning f.
    cfg = Config(
        latent_dim=1,
        subsequence_length=3,
        subsequence_stride=1,
        gp=SparseGPConfig(num_inducing=20),
        encoder=EncoderConfig(hidden=(16,), window=1),
    )
    fitted = fit_model(
        ARCH, SequenceBatch([Sequence(y[:, None])]),
        cfg,
        TrainConfig(stages=(Stage(steps=600, learning_rate=0.02),), batch_size=64),
        seed=0,
    )
    post = layer_posterior(fitted.params, "f", 1, cfg.gp)
    alpha = post.alpha(post.q.loc)[None]  # posterior mean of f
    grid = np.linspace(np.quantile(x, 0.02), np.quantile(x, 0.98), 100)
    f, _ = post.f_given_u(
        jnp.asarray(grid[:, None]), jnp.broadcast_to(alpha, (100,) + alpha.shape[1:])
    )
    learned = grid + np.asarray(f)[:, 0]  # x_{t+1} = x_t + f(x_t)
    mse = np.mean((learned - kink(grid)) ** 2)
    # measured 0.014 / 0.033 / 0.008 (fit seeds 0 / 1 / 2) against a variance of the
    # kink over the visited range of 0.99; the bound is 10 % of that variance
    assert mse < 0.1, mse


@pytest.mark.slow  # known answer: an 800-step fit, compiled for this test alone
def test_free_simulation_tracks_a_linear_system():
    rng = np.random.default_rng(0)

    def simulate(T):
        u = _smooth_random_control(rng, T)
        x = np.zeros(T)
        x[0] = rng.normal(0.0, 0.5)
        for t in range(T - 1):
            x[t + 1] = 0.9 * x[t] + 0.5 * u[t] + 0.02 * rng.standard_normal()
        return Sequence((x + 0.05 * rng.standard_normal(T))[:, None], u[:, None]), x

    train = SequenceBatch([simulate(200)[0] for _ in range(2)])
    test, x_true = simulate(150)
    cfg = Config(
        latent_dim=1,
        use_control=True,
        subsequence_length=20,
        subsequence_stride=2,
        gp=SparseGPConfig(num_inducing=15),
        encoder=EncoderConfig(hidden=(16,), window=5),
    )
    fitted = fit_model(
        ARCH, train,
        cfg,
        TrainConfig(stages=(Stage(steps=800, learning_rate=0.01),), batch_size=16),
        seed=0,
    )
    pred = fitted.predict(test, seed_length=20, num_paths=50, seed=1)
    assert pred.samples.shape == (50, 150, 1)
    assert pred.latent_samples.shape == (50, 150, 1)
    assert np.all(np.isnan(pred.latent_samples[:, :15]))  # before the encoder window
    # 130 free-simulated steps driven by the controls: measured MSE of the mean path
    # to the true state 0.006 against var(y) = 3.9; bound 5 % of var(y)
    mse = np.mean((pred.mean[20:, 0] - x_true[20:]) ** 2)
    assert mse < 0.05 * test.y[20:].var(), mse
    lo, hi = np.quantile(pred.forecast_samples[..., 0], [0.05, 0.95], axis=0)
    coverage = np.mean((test.y[20:, 0] >= lo) & (test.y[20:, 0] <= hi))
    assert coverage > 0.7, coverage  # measured 0.94 for the 90 % band


def test_elbo_terms_have_readable_names():
    train, _ = toy.toy_control(0, n_train=1, n_test=1, length=40)
    cfg = ARCH.tiny_config(train)
    data = {k: jnp.asarray(v) for k, v in ARCH.training_data(train, cfg).items()}
    kw = {"config": cfg, "n_total": data["mask"].shape[0]}
    g = handlers.trace(handlers.seed(ARCH.guide, 0)).get_trace(data, **kw)
    m = handlers.trace(handlers.replay(handlers.seed(ARCH.model, 0), g)).get_trace(
        data, **kw
    )
    params = {
        k: s["value"] for tr in (m, g) for k, s in tr.items() if s["type"] == "param"
    }
    terms = elbo_loss(
        TraceMeanField_ELBO(sum_sites=False), jax.random.PRNGKey(0), params,
        ARCH.model, ARCH.guide, data, **kw
    )
    assert set(terms) == {"y", "f/u", "x0", "x_noise"}
    assert float(terms["x_noise"]) == 0.0  # q(ε) = p(ε): the trajectory is the prior's


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"latent_dim": 0}, r"latent_dim \(D_x\) must be >= 1"),
        ({"subsequence_length": 1}, "subsequence_length must be >= 2"),
        (
            {"subsequence_length": 5, "encoder": {"window": 6}},
            "longer than subsequence_length=5",
        ),
        (
            {"subsequence_length": 20, "subsequence_stride": 0},
            "subsequence_stride must be in",
        ),
        ({"gp": {"estimator": "analytic"}}, "gp.estimator must be 'sampled_u'"),
        (
            {"gp": {"hyperparameters": "variational"}},
            "point kernel hyperparameters only",
        ),
        ({"encoder": {"hidden": (0,)}}, "hidden layer widths must be > 0"),
        ({"prior_scale": 0.0}, "prior_scale must be > 0"),
    ],
)
def test_bad_config(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Config(**kwargs)


def test_bad_data():
    train, test = toy.toy_control(0, n_train=1, n_test=1, length=40)
    with pytest.raises(IncompatibleDataError, match="needs latent_dim >= D_y"):
        ARCH.training_data(train, Config(latent_dim=1))
    sine, _ = toy.sine(0)
    with pytest.raises(IncompatibleDataError, match="use_control=True needs a control"):
        ARCH.training_data(sine, Config(latent_dim=1, use_control=True))
    short, _ = toy.sine(0, length=4)
    with pytest.raises(
        WindowError, match="shorter than the gp_ssm encoder window W=10"
    ):
        ARCH.training_data(short, Config(latent_dim=1))
    cfg = ARCH.tiny_config(train)
    fitted = fit_model(
        ARCH, train, cfg, TrainConfig(stages=(Stage(steps=2, learning_rate=0.01),))
    )
    seq = test[0]
    wide = Sequence(seq.y, np.concatenate([seq.u, seq.u], axis=1), name="wide")
    with pytest.raises(
        IncompatibleDataError,
        match="D_u=2 controls but the model was trained with D_u=1",
    ):
        fitted.predict(wide, seed_length=5, horizon=5)
    with pytest.raises(WindowError, match="shorter than the model's history"):
        fitted.predict(seq, seed_length=2, horizon=5)
