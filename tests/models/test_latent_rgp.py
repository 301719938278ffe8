"""Latent RGP: known answers, padding invariance, readable ELBO terms, bad input."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpyro import handlers
from numpyro.infer import TraceMeanField_ELBO

from rgp_zoo.data import Sequence, SequenceBatch, WindowError, toy
from rgp_zoo.data.toy import _smooth_random_control
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.gp.posterior import layer_posterior
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.infer.fit import DivergenceError
from rgp_zoo.models import ConfigError, IncompatibleDataError, get_architecture
from rgp_zoo.models.latent_rgp import Config, lag_windows
from rgp_zoo.models.recognition import (
    EncoderConfig,
    RecognitionConfig,
    nest_module_params,
)

ARCH = get_architecture("latent_rgp")
SMALL = {"hidden": (16,)}
TERMS_H1 = {"ell_y", "ell_h", "h_init", "h", "f/u", "g/u"}


def _analytic(m: int, **kw) -> SparseGPConfig:
    return SparseGPConfig(num_inducing=m, estimator="analytic", **kw)


def _elbo_terms(data, cfg, params, key=0, n_total=None):
    """Per-site ELBO terms (jitted: one compilation beats eager op-by-op dispatch)."""
    data = {k: jnp.asarray(v) for k, v in data.items()}
    n = data["mask"].shape[0] if n_total is None else n_total
    terms = jax.jit(
        lambda p, d: TraceMeanField_ELBO(sum_sites=False).loss(
            jax.random.PRNGKey(key), p, ARCH.model, ARCH.guide, d, config=cfg, n_total=n
        )
    )(params, data)
    return {k: float(v) for k, v in terms.items()}


def _init_params(data, cfg, seed=0):
    """Constrained params of a seeded guide + model trace (as SVI.init draws them)."""
    data = {k: jnp.asarray(v) for k, v in data.items()}
    kw = {"config": cfg, "n_total": data["mask"].shape[0]}
    g = handlers.trace(handlers.seed(ARCH.guide, seed)).get_trace(data, **kw)
    m = handlers.trace(
        handlers.replay(
            handlers.seed(
                handlers.substitute(
                    ARCH.model,
                    data={k: s["value"] for k, s in g.items() if s["type"] == "param"},
                ),
                seed,
            ),
            g,
        )
    ).get_trace(data, **kw)
    return {
        k: s["value"] for tr in (m, g) for k, s in tr.items() if s["type"] == "param"
    }


# ----------------------------------------------------------------------------------
# known answers
# ----------------------------------------------------------------------------------

# Fig. 4.2a with 10 latent and 10 output lags, overlapping subsequences so the
# initial-window encoder sees every phase. 800 Adam steps continue the sine to
# MSE ≈ 1e-4 (measured, fit seeds 0 and 1); the known-answer bound is 0.01.
SINE_CONFIG = Config(
    lag_h=10,
    lag_y=10,
    observation_history=True,
    subsequence_length=20,
    subsequence_stride=1,
    transition=_analytic(15),
    emission=_analytic(15),
    recognition=RecognitionConfig(kind="window", **SMALL),
    encoder=EncoderConfig(**SMALL),
    init_noise_h=1e-3,
    init_noise_y=1e-3,
)
SINE_TRAIN = TrainConfig(
    stages=(
        Stage(steps=400, learning_rate=0.02),
        Stage(steps=400, learning_rate=0.005),
    ),
    batch_size=16,
)


@pytest.fixture(scope="module")
def latent_sine():
    train, test = toy.sine(0)
    return fit_model(ARCH, train, SINE_CONFIG, SINE_TRAIN, seed=0), test


def test_continues_the_thesis_sine(latent_sine):
    fitted, test = latent_sine
    seq = test[0]
    pred = fitted.predict(seq, seed_length=20, num_paths=100, seed=1)
    assert pred.samples.shape == (100, 200, 1)
    assert pred.latent_samples.shape == (100, 200, 1)
    np.testing.assert_array_equal(
        pred.samples[:, :20], np.broadcast_to(seq.y[:20], (100, 20, 1))
    )
    assert np.all(
        np.isfinite(pred.latent_samples[:, 10:])
    )  # h̄_0 covers the last 10 seed steps
    mse = np.mean((pred.mean[20:] - seq.y[20:]) ** 2)  # 180 steps, seed excluded
    assert mse <= 0.01, mse


# A linear-Gaussian state-space model h_t = a h_{t-1} + b u_t + w, y_t = c h_t + v.
A_TRUE, B_TRUE, C_TRUE, Q_TRUE, R_TRUE = 0.9, 0.5, 1.0, 0.1**2, 0.1**2


def _linear_system(rng: np.random.Generator, T: int) -> Sequence:
    u = _smooth_random_control(rng, T)
    h = np.zeros(T)
    prev = rng.normal(0.0, 0.5)
    for t in range(T):
        prev = A_TRUE * prev + B_TRUE * u[t] + np.sqrt(Q_TRUE) * rng.standard_normal()
        h[t] = prev
    y = C_TRUE * h + np.sqrt(R_TRUE) * rng.standard_normal(T)
    return Sequence(y[:, None], u[:, None], name="lgssm")


def _kalman_one_step(y, u, a, b, c, q, r):
    """One-step predictive means and variances of y_t given y_{<t} (prior N(0, 1))."""
    m, P = 0.0, 1.0
    means, variances = [], []
    for t in range(len(y)):
        m, P = a * m + b * u[t], a * a * P + q
        S = c * c * P + r
        means.append(c * m)
        variances.append(S)
        K = P * c / S
        m, P = m + K * (y[t] - c * m), (1.0 - K * c) * P
    return np.array(means), np.array(variances)


def _linear_weights(fitted, prefix, config):
    """The posterior-mean map of a linear-kernel layer, ``w (D_in,)`` (one output)."""
    post = layer_posterior(fitted.params, prefix, 1, config)
    alpha = post.alpha(post.q.loc)[None]  # α = L_z⁻ᵀ E[v]
    D = post.Z.shape[-1]
    mean, _ = post.f_given_u(
        jnp.eye(D), jnp.broadcast_to(alpha, (D,) + alpha.shape[1:])
    )
    return np.asarray(mean)[:, 0]


@pytest.mark.slow
def test_linear_gaussian_system_one_step_predictive():
    """Fig. 4.2b with linear kernels is a linear-Gaussian SSM: its Kalman one-step
    predictive must match the true system's."""
    rng = np.random.default_rng(0)
    train = SequenceBatch([_linear_system(rng, 200) for _ in range(3)])
    test = _linear_system(rng, 300)
    # M = input dimension: a linear kernel has rank D, so Z spans it exactly
    cfg = Config(
        latent_dim=1,
        lag_h=1,
        lag_u=1,
        observation_history=False,
        transition=_analytic(2, kernel="linear"),
        emission=_analytic(1, kernel="linear"),
        recognition=RecognitionConfig(kind="window", window=10, hidden=(32,)),
        encoder=EncoderConfig(hidden=(32,), window=1),
    )
    fitted = fit_model(
        ARCH, train, cfg, TrainConfig(stages=(Stage(steps=1500, learning_rate=0.01),))
    )
    a, b = _linear_weights(fitted, "f", cfg.transition)
    (c,) = _linear_weights(fitted, "g", cfg.emission)
    q, r = float(fitted.params["noise_h"][0]), float(fitted.params["noise_y"][0])
    y, u = test.y[:, 0], test.u[:, 0]
    m_true, v_true = _kalman_one_step(y, u, A_TRUE, B_TRUE, C_TRUE, Q_TRUE, R_TRUE)
    m_fit, v_fit = _kalman_one_step(y, u, a, b, c, q, r)
    burn = 10
    # identified up to the scale of h: a and b·c are invariant (measured 0.899, 0.509)
    assert abs(a - A_TRUE) < 0.05, a
    assert abs(b * c - B_TRUE * C_TRUE) < 0.05, b * c
    # predictive means: measured RMS gap 0.006 = 0.4 % of sd(y); bound 5 %
    rms = np.sqrt(np.mean((m_fit - m_true)[burn:] ** 2))
    assert rms < 0.05 * y.std(), (rms, y.std())
    # predictive sd: measured 1.12× the truth (the variational q(h) over-estimates
    # process noise a little); bound ±25 %
    ratio = np.mean(np.sqrt(v_fit[burn:] / v_true[burn:]))
    assert 0.75 < ratio < 1.25, ratio


# ----------------------------------------------------------------------------------
# the ELBO: padding, term names, divergence
# ----------------------------------------------------------------------------------


def _padding_case(kind: str):
    train, _ = toy.toy_control(0, n_train=1, n_test=1, length=80)
    cfg = Config(
        latent_dim=2,
        lag_h=2,
        lag_y=2,
        lag_u=2,
        subsequence_length=30,
        transition=_analytic(4),
        emission=SparseGPConfig(num_inducing=4),
        recognition=RecognitionConfig(kind=kind, window=4, gru_size=5, hidden=(6,)),
        encoder=EncoderConfig(hidden=(6,)),
    )
    data = {k: v[:2] for k, v in ARCH.training_data(train, cfg).items()}  # 2 full tiles
    return data, _pad(data, 12), cfg


def _pad(data: dict[str, np.ndarray], steps: int) -> dict[str, np.ndarray]:
    """Append ``steps`` masked steps holding arbitrary values to every subsequence."""
    n = data["mask"].shape[0]
    return {
        "y": np.concatenate(
            [data["y"], np.full((n, steps) + data["y"].shape[2:], 7.0)], 1
        ),
        "u": np.concatenate(
            [data["u"], np.full((n, steps) + data["u"].shape[2:], -3.0)], 1
        ),
        "mask": np.concatenate([data["mask"], np.zeros((n, steps))], axis=1),
    }


def _assert_same_terms(a: dict[str, float], b: dict[str, float]) -> None:
    assert set(a) == set(b) == TERMS_H1
    for name in a:  # the padded steps contribute nothing
        np.testing.assert_allclose(
            b[name], a[name], rtol=1e-10, atol=1e-10, err_msg=name
        )


@pytest.mark.parametrize("lags, start, T", [(1, 0, 7), (4, 3, 9), (5, 6, 4)])
def test_lag_windows_gather_and_one_hot_forms_with_their_gradients(lags, start, T):
    x = np.random.default_rng(lags).standard_normal((3, start + T + 2, 2))
    w = jnp.asarray(np.random.default_rng(7).standard_normal((3, T, lags * 2)))
    # the layout: step s, lag k holds frame start + s - k (most recent first)
    ref = np.concatenate([x[:, start - k : start - k + T] for k in range(lags)], -1)
    x = jnp.asarray(x)
    for one_hot in (False, True):
        np.testing.assert_array_equal(lag_windows(x, lags, start, T, one_hot=one_hot), ref)

    def loss(x, how):
        if how == "reference":
            win = jnp.concatenate([x[:, start - k : start - k + T] for k in range(lags)], -1)
        else:
            win = lag_windows(x, lags, start, T, one_hot=how == "one_hot")
        return jnp.sum(jnp.sin(win) * w)

    expected = jax.grad(loss)(x, "reference")
    for how in ("gather", "one_hot"):
        np.testing.assert_allclose(jax.grad(loss)(x, how), expected, rtol=1e-15, atol=1e-15)
    for one_hot in (False, True):
        assert lag_windows(x, 0, start, T, one_hot=one_hot).shape == (3, T, 0)


def test_padding_a_subsequence_leaves_the_elbo_unchanged(latent_sine):
    fitted, _ = latent_sine
    train, _ = toy.sine(0)
    data = {k: v[[3, 50]] for k, v in ARCH.training_data(train, SINE_CONFIG).items()}
    params = nest_module_params(fitted.params)
    a = _elbo_terms(data, SINE_CONFIG, params, key=3, n_total=180)
    b = _elbo_terms(_pad(data, 12), SINE_CONFIG, params, key=3, n_total=180)
    _assert_same_terms(a, b)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["control", "window", "gru"])
def test_padding_invariance_of_every_recognition_kind(kind):
    data, padded, cfg = _padding_case(kind)
    params = _init_params(data, cfg)
    _assert_same_terms(
        _elbo_terms(data, cfg, params, key=3), _elbo_terms(padded, cfg, params, key=3)
    )


@pytest.mark.slow
def test_stacked_layers_have_scoped_term_names():
    data, _, _ = _padding_case("window")
    stacked = Config(
        num_layers=2,
        latent_dim=1,
        lag_h=2,
        lag_y=2,
        lag_u=2,
        subsequence_length=30,
        transition=_analytic(4),
        emission=_analytic(4),
        recognition=RecognitionConfig(hidden=(6,)),
        encoder=EncoderConfig(hidden=(6,)),
    )
    terms = _elbo_terms(data, stacked, _init_params(data, stacked))
    assert set(terms) == {"ell_y", "g/u"} | {
        f"layer{i}/{t}" for i in (1, 2) for t in ("ell_h", "h_init", "h", "f/u")
    }


def test_diverging_run_names_the_expected_log_likelihood():
    train, _ = toy.sine(0, length=60)
    y = train[0].y.copy()
    y[40] = 1e200  # a scored frame whose squared error overflows: ELL = -inf
    bad = SequenceBatch([Sequence(y)])
    cfg = Config(
        lag_h=2,
        observation_history=False,
        subsequence_length=30,
        transition=_analytic(4),
        emission=_analytic(4),
        recognition=RecognitionConfig(kind="control", hidden=(4,)),
        encoder=EncoderConfig(hidden=(4,)),
    )
    with pytest.raises(
        DivergenceError, match=r"non-finite ELBO terms: \['ell_y'\]"
    ) as err:
        fit_model(ARCH, bad, cfg, TrainConfig(stages=(Stage(steps=2, learning_rate=0.01),)))
    assert err.value.bad_terms == ["ell_y"]


@pytest.mark.slow
def test_stacked_layers_fit_and_predict():
    train, test = toy.toy_control(0, n_train=1, n_test=1, length=60)
    cfg = Config(
        num_layers=2,
        latent_dim=2,
        lag_h=2,
        lag_y=2,
        lag_u=2,
        subsequence_length=20,
        transition=SparseGPConfig(num_inducing=4),
        emission=SparseGPConfig(num_inducing=4),
        recognition=RecognitionConfig(hidden=(4,)),
        encoder=EncoderConfig(hidden=(4,)),
    )
    fitted = fit_model(
        ARCH, train, cfg, TrainConfig(stages=(Stage(steps=5, learning_rate=0.01),))
    )
    assert "layer2/recognition$params/out/kernel" in fitted.params
    pred = fitted.predict(test[0], seed_length=5, horizon=10, num_paths=3, seed=0)
    assert pred.samples.shape == (3, 15, 2)
    assert pred.latent_samples.shape == (3, 15, 4)  # two layers of D_h = 2
    assert np.all(np.isfinite(pred.samples))
    # a control dimension that disagrees with the fitted model
    seq = test[0]
    two_controls = Sequence(seq.y, np.concatenate([seq.u, seq.u], axis=1), name="wide")
    with pytest.raises(
        IncompatibleDataError,
        match="has D_u=2 controls but the model was trained with D_u=1",
    ):
        fitted.predict(two_controls, seed_length=5, horizon=5)


# ----------------------------------------------------------------------------------
# the control in the observation layer (control_to_emission)
# ----------------------------------------------------------------------------------


def _direct_control_system(rng: np.random.Generator, T: int, name: str) -> Sequence:
    """``y_{t,k} = sin(2.5 u_{t,k}) + ε`` with i.i.d. ``u ~ U(−1, 1)^2``: y depends on
    the current control only, the hidden dynamics are irrelevant."""
    u = rng.uniform(-1.0, 1.0, (T, 2))
    y = np.sin(2.5 * u) + 0.05 * rng.standard_normal((T, 2))
    return Sequence(y, u, name=name)


def _direct_control_config(control_to_emission: bool) -> Config:
    return Config(
        latent_dim=1,
        lag_h=2,
        lag_y=2,
        lag_u=1,
        control_to_emission=control_to_emission,
        subsequence_length=25,
        transition=_analytic(10),
        emission=_analytic(10),
        recognition=RecognitionConfig(kind="window", **SMALL),
        encoder=EncoderConfig(**SMALL),
        init_noise_h=1e-3,
        init_noise_y=1e-2,
    )


@pytest.mark.slow
def test_control_to_emission_fits_a_direct_control_map():
    """Two controls reach y through a D_h = 1 latent bottleneck unless g reads ū_t.

    Free-simulation MSE of the 10-path mean on a held-out sequence (var y ≈ 0.61),
    200 Adam steps: measured 0.016 with the option and 0.33 without (seed 0); the
    bounds leave 6× slack on the first and demand a 5× gap.
    """
    rng = np.random.default_rng(0)
    train = SequenceBatch([_direct_control_system(rng, 80, f"s{i}") for i in range(3)])
    test = _direct_control_system(rng, 80, "test")
    tc = TrainConfig(stages=(Stage(steps=200, learning_rate=0.02),))
    mse = {}
    for on in (True, False):
        fitted = fit_model(ARCH, train, _direct_control_config(on), tc, seed=0)
        pred = fitted.predict(test, seed_length=5, num_paths=10, seed=1)
        mse[on] = float(np.mean((pred.mean[5:] - test.y[5:]) ** 2))
    assert mse[True] < 0.1, mse
    assert mse[True] < 0.2 * mse[False], mse


@pytest.mark.parametrize("observation_history", [True, False])
def test_control_to_emission_shapes_and_predict(observation_history):
    train, test = toy.toy_control(0, n_train=1, n_test=1, length=40)
    D_y, D_u = train.D_y, train.D_u
    cfg = Config(
        latent_dim=2,
        lag_h=2,
        lag_y=3,
        lag_u=2,
        observation_history=observation_history,
        control_to_emission=True,
        subsequence_length=15,
        transition=_analytic(4),
        emission=_analytic(4),
        recognition=RecognitionConfig(kind="window", hidden=(4,)),
        encoder=EncoderConfig(hidden=(4,)),
    )
    tc = TrainConfig(stages=(Stage(steps=3, learning_rate=0.01),))
    fitted = fit_model(ARCH, train, cfg, tc, seed=0)
    d_g = 2 * 2 + cfg.y_lags * D_y + 2 * D_u  # [h̄_t, ȳ_{t−1}, ū_t]
    assert fitted.params["g/Z"].shape[-1] == d_g
    assert fitted.params["f/Z"].shape[-1] == 2 * 2 + 2 * D_u  # f is unchanged
    pred = fitted.predict(test[0], seed_length=5, horizon=8, num_paths=3, seed=0)
    assert pred.samples.shape == (3, 13, D_y)
    assert pred.latent_samples.shape == (3, 13, 2)
    assert np.all(np.isfinite(pred.samples))
    again = fitted.predict(test[0], seed_length=5, horizon=8, num_paths=3, seed=0)
    np.testing.assert_array_equal(pred.samples, again.samples)


def test_control_to_emission_without_controls():
    train, _ = toy.sine(0)
    cfg = Config(lag_h=2, lag_y=2, lag_u=1, control_to_emission=True)
    with pytest.raises(
        IncompatibleDataError, match=r"control_to_emission=True\) needs a control"
    ):
        ARCH.training_data(train, cfg)


# ----------------------------------------------------------------------------------
# bad input
# ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"latent_dim": 0}, r"latent_dim \(D_h\) must be >= 1"),
        ({"num_layers": 0}, "num_layers must be >= 1"),
        ({"lag_h": 0}, "lag_h must be >= 1"),
        ({"lag_y": 0}, "observation_history=True .* needs lag_y >= 1"),
        ({"lag_u": -1}, "lag_u must be >= 0"),
        ({"subsequence_length": 0}, "subsequence_length must be >= 1"),
        (
            {"subsequence_length": 10, "subsequence_stride": 11},
            "subsequence_stride must be in",
        ),
        (
            {"subsequence_length": None, "subsequence_stride": 2},
            "needs a subsequence_length",
        ),
        ({"init_noise_h": 0.0}, "init_noise_h must be a positive"),
        (
            {"control_to_emission": True},
            "control_to_emission=True .* needs lag_u >= 1, got lag_u=0",
        ),
        ({"recognition": {"hidden": (200, 0)}}, r"hidden layer widths must be > 0"),
        ({"recognition": {"hidden": (-5,)}}, r"hidden layer widths must be > 0"),
        ({"recognition": {"window": 0}}, "RecognitionConfig.window must be > 0"),
        ({"recognition": {"gru_size": 0}}, "gru_size must be > 0"),
        ({"recognition": {"kind": "rnn"}}, "unknown recognition kind 'rnn'"),
        (
            {"encoder": {"hidden": (0,)}},
            r"EncoderConfig.hidden layer widths must be > 0",
        ),
        ({"encoder": {"window": 0}}, "EncoderConfig.window must be > 0"),
    ],
)
def test_bad_config(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Config(**kwargs)


def test_lags_that_leave_no_training_window():
    train, _ = toy.sine(0, length=20)
    with pytest.raises(
        WindowError, match="too short for the latent RGP's context of C=20"
    ):
        ARCH.training_data(train, Config(lag_h=20, lag_y=20))


def test_control_lag_without_controls():
    train, _ = toy.sine(0)
    with pytest.raises(IncompatibleDataError, match="needs a control input"):
        ARCH.training_data(train, Config(lag_h=2, lag_y=2, lag_u=1))


def test_prediction_input_that_disagrees_with_the_model(latent_sine):
    fitted, test = latent_sine
    seq = test[0]
    with pytest.raises(
        IncompatibleDataError, match="D_y=2 but the model was trained on D_y=1"
    ):
        fitted.predict(Sequence(np.concatenate([seq.y, seq.y], axis=1), name="wide"))
    with pytest.raises(
        WindowError, match="shorter than the model's history of 10 frames"
    ):
        fitted.predict(seq, seed_length=9)
