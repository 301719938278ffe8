"""Baselines: zero-velocity, Bayesian linear AR, GRU (known answers, determinism)."""

from dataclasses import replace

import numpy as np
import pytest
from linear_systems import linear_control
from scipy import stats

from rgp_zoo.data.errors import WindowError
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.toy import sine, toy_control
from rgp_zoo.data.windows import narx_dataset, narx_windows
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.metrics import score_prediction
from rgp_zoo.models.base import ConfigError, IncompatibleDataError
from rgp_zoo.models.gru import GRUBaseline, GRUConfig, flatten_params, unflatten_params
from rgp_zoo.models.linear_ar import LinearAR, LinearARConfig
from rgp_zoo.models.zero_velocity import ZeroVelocity, ZeroVelocityConfig

TRAIN = TrainConfig()


@pytest.fixture(autouse=True, scope="module")
def _x64():
    import jax

    previous = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    yield
    jax.config.update("jax_enable_x64", previous)


def _ar2(seed, t, phi=(1.5, -0.7), noise=0.1):
    rng = np.random.default_rng(seed)
    y = np.zeros(t)
    for i in range(2, t):
        y[i] = phi[0] * y[i - 1] + phi[1] * y[i - 2] + noise * rng.standard_normal()
    return Sequence(y[:, None], name=f"ar2_{seed}")




# ------------------------------------------------------------ zero-velocity


def test_zero_velocity_repeats_last_seed_frame():
    _, test = toy_control(0)
    arch = ZeroVelocity()
    fitted = arch.fit(test, ZeroVelocityConfig(), TRAIN)
    seq = test[0]
    pred = arch.predict(fitted, seq, seed_length=20, num_paths=100, seed=3)
    assert pred.deterministic and not arch.probabilistic
    assert pred.samples.shape == (1, seq.T, 2)
    np.testing.assert_array_equal(pred.samples[0, :20], seq.y[:20])
    np.testing.assert_array_equal(pred.samples[0, 20:], np.tile(seq.y[19], (180, 1)))
    scores = score_prediction(pred, seq.y)
    assert np.isnan(scores.nlpd) and np.isnan(scores.calibration_error)
    assert scores.crps == pytest.approx(np.mean(np.abs(seq.y[20:] - seq.y[19])))
    # no controls used: the horizon may run past the sequence
    assert arch.predict(fitted, seq, seed_length=20, horizon=500).T == 520


def test_zero_velocity_window_errors():
    _, test = sine(0)
    arch = ZeroVelocity()
    fitted = arch.fit(test, ZeroVelocityConfig(), TRAIN)
    with pytest.raises(WindowError, match=r"seed window of 201 frames is longer"):
        arch.predict(fitted, test[0], seed_length=201)
    with pytest.raises(WindowError, match=r"no step is left"):
        arch.predict(fitted, test[0], seed_length=200)
    with pytest.raises(WindowError, match=r"at least 1 true frames"):
        arch.predict(fitted, test[0], seed_length=0)


# ------------------------------------------------------------ linear AR


def test_linear_ar_recovers_ar2_and_matches_least_squares():
    seq = _ar2(0, 2000)
    batch = SequenceBatch([seq])
    arch = LinearAR()
    cfg = LinearARConfig(lag_y=2, alpha=1e-10, include_bias=False, a0=1e-8, b0=1e-8)
    fitted = arch.fit(batch, cfg)
    x, y = narx_dataset(batch, 2, 0)
    w_ls, rss, *_ = np.linalg.lstsq(x, y, rcond=None)
    # vanishing prior: posterior mean = least squares (float64, conditioning ~1e3)
    np.testing.assert_allclose(fitted.extras["w_mean"], w_ls, rtol=1e-7)
    # coefficients within 4 standard errors of the truth (se from the OLS formula)
    n, p = x.shape
    se = np.sqrt(rss[0] / (n - p) * np.diag(np.linalg.inv(x.T @ x)))
    assert np.all(np.abs(fitted.extras["w_mean"][:, 0] - [1.5, -0.7]) < 4 * se)
    assert np.all(se < 0.03)
    assert fitted.extras["lag_u"] == 0  # resolved: no controls in the data

    # one-step predictive: Student-t, df = 2 a_n → N, scale² → RSS/N (1 + xᵀ(XᵀX)⁻¹x)
    loc, scale, df = arch.one_step_predictive(fitted, x[:50])
    lever = 1 + np.einsum("np,pq,nq->n", x[:50], np.linalg.inv(x.T @ x), x[:50])
    np.testing.assert_allclose(loc, x[:50] @ w_ls, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(
        scale[:, 0], np.sqrt(rss[0] / n * lever), rtol=1e-6
    )
    assert df == pytest.approx(n, rel=1e-6)


def test_linear_ar_fixed_noise_predictive_and_evidence():
    batch = SequenceBatch([linear_control(1, 30)])
    arch = LinearAR()
    cfg = LinearARConfig(lag_y=2, lag_u=2, alpha=0.5, noise="fixed", noise_std=0.2)
    fitted = arch.fit(batch, cfg)
    x, y = narx_dataset(batch, 2, 2)
    xb = np.concatenate([x, np.ones((len(x), 1))], axis=1)
    # ridge posterior mean and Gaussian predictive variance σ²(1 + xᵀΛ⁻¹x)
    lam = xb.T @ xb + 0.5 * np.eye(xb.shape[1])
    mu = np.linalg.solve(lam, xb.T @ y)
    loc, scale, df = arch.one_step_predictive(fitted, x)
    np.testing.assert_allclose(loc, xb @ mu, rtol=1e-10, atol=1e-12)
    lever = 1 + np.einsum("np,pq,nq->n", xb, np.linalg.inv(lam), xb)
    want = np.sqrt(0.04 * lever)[:, None] * [1, 1]
    np.testing.assert_allclose(scale, want, rtol=1e-10)
    assert df == np.inf
    # exact log evidence: y_d ~ N(0, σ²(I + X Xᵀ/α)) independently per output
    cov = 0.04 * (np.eye(len(xb)) + xb @ xb.T / 0.5)
    log_ev = sum(stats.multivariate_normal(cov=cov).logpdf(y[:, d]) for d in range(2))
    assert fitted.elbo_trace[0] == pytest.approx(log_ev / y.size, rel=1e-9)


def test_linear_ar_nig_log_evidence_is_multivariate_t():
    batch = SequenceBatch([linear_control(2, 30)])
    cfg = LinearARConfig(lag_y=1, alpha=2.0, a0=3.0, b0=0.5)
    fitted = LinearAR().fit(batch, cfg)
    x, y = narx_dataset(batch, 1, 1)  # lag_u resolved to 1: data has controls
    xb = np.concatenate([x, np.ones((len(x), 1))], axis=1)
    shape = (0.5 / 3.0) * (np.eye(len(xb)) + xb @ xb.T / 2.0)
    dist = stats.multivariate_t(loc=np.zeros(len(xb)), shape=shape, df=6.0)
    log_ev = sum(dist.logpdf(y[:, d]) for d in range(2))
    assert fitted.elbo_trace[0] == pytest.approx(log_ev / y.size, rel=1e-9)
    assert int(fitted.extras["lag_u"]) == 1


def test_linear_ar_sampler_matches_closed_form_one_step():
    # first simulated step of each path ~ Student-t one-step predictive
    seq = linear_control(3, 80)
    batch = SequenceBatch([seq])
    arch = LinearAR()
    fitted = arch.fit(batch, LinearARConfig(lag_y=1, lag_u=1, a0=2.0, b0=0.02))
    s, n_paths = 40, 20000
    pred = arch.predict(fitted, seq, seed_length=s, horizon=1, num_paths=n_paths)
    first = pred.samples[:, s]  # (S, D)
    x, _ = narx_windows(seq, 1, 1)
    loc, scale, df = arch.one_step_predictive(fitted, x[s - 1 : s])  # target t = s
    var = scale[0] ** 2 * df / (df - 2)
    # Monte Carlo tolerance: 4 se of the mean; 4 se of the variance, with the
    # Student-t kurtosis in the variance's se
    kurt_excess = 6 / (df - 4)
    se_mean = np.sqrt(var / n_paths)
    se_var = var * np.sqrt((2 + kurt_excess) / n_paths)
    assert np.all(np.abs(first.mean(0) - loc[0]) < 4 * se_mean)
    assert np.all(np.abs(first.var(0, ddof=1) - var) < 4 * se_var)


def test_linear_ar_coverage_on_noisy_linear_system():
    train = SequenceBatch([linear_control(10 + i, 300) for i in range(3)])
    arch = LinearAR()
    fitted = arch.fit(train, LinearARConfig(lag_y=1, lag_u=1))
    cover = []
    for i in range(30):
        seq = linear_control(100 + i, 60)
        pred = arch.predict(fitted, seq, seed_length=20, num_paths=200, seed=i)
        cover.append(score_prediction(pred, seq.y).coverage)
    c90 = np.mean([c[0.9] for c in cover])
    c50 = np.mean([c[0.5] for c in cover])
    # 30 sequences × 40 steps × 2 outputs = 2400 entries, correlated along time
    # (error autocorrelation ≈ 0.8 ⇒ ~10x fewer effective samples): binomial sd at
    # 90 % ≈ sqrt(0.09/240) ≈ 0.02, so ± 0.05 is 2.5 sd; the model is well
    # specified, so a miss means the sampler or the posterior is wrong.
    assert abs(c90 - 0.9) < 0.05, c90
    assert abs(c50 - 0.5) < 0.07, c50


def test_linear_ar_controls_drive_rollout_and_determinism():
    train = SequenceBatch([linear_control(20, 200)])
    arch = LinearAR()
    fitted = arch.fit(train, LinearARConfig(lag_y=2))
    seq = linear_control(21, 60)
    a = arch.predict(fitted, seq, seed_length=20, num_paths=10, seed=5)
    b = arch.predict(fitted, seq, seed_length=20, num_paths=10, seed=5)
    c = arch.predict(fitted, seq, seed_length=20, num_paths=10, seed=6)
    np.testing.assert_array_equal(a.samples, b.samples)
    assert not np.allclose(a.samples[:, 20:], c.samples[:, 20:])
    seed_frames = np.broadcast_to(seq.y[:20], (10, 20, 2))
    np.testing.assert_array_equal(a.samples[:, :20], seed_frames)
    # a different future control changes the forecast from that step on (u_t
    # drives y_t; same seed, same draws before it)
    u2 = seq.u.copy()
    u2[30:] += 1.0
    d = arch.predict(fitted, seq.with_arrays(seq.y, u2), seed_length=20,
                     num_paths=10, seed=5)
    np.testing.assert_array_equal(d.samples[:, :30], a.samples[:, :30])
    assert not np.allclose(d.samples[:, 30], a.samples[:, 30])
    with pytest.raises(WindowError, match=r"exceed sequence .* controls drive"):
        arch.predict(fitted, seq, seed_length=20, horizon=41)
    with pytest.raises(WindowError, match=r"at least 2 true frames"):
        arch.predict(fitted, seq, seed_length=1)
    with pytest.raises(WindowError, match=r"longer than sequence"):
        arch.predict(fitted, seq, seed_length=61)
    with pytest.raises(IncompatibleDataError, match=r"D_u=1 controls"):
        arch.predict(fitted, Sequence(seq.y), seed_length=20)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"lag_y": 0}, r"lag_y must be >= 1"),
        ({"lag_u": -1}, r"lag_u must be >= 0"),
        ({"alpha": 0.0}, r"alpha must be a finite number > 0"),
        ({"noise": "ml2"}, r"noise must be 'nig' or 'fixed'"),
        ({"noise": "fixed"}, r"needs noise_std"),
        ({"noise": "fixed", "noise_std": -1.0}, r"noise_std must be"),
        ({"noise_std": 0.1}, r"only used with noise='fixed'"),
        ({"b0": float("nan")}, r"b0 must be a finite number"),
        ({"alpha": "evidense"}, r"alpha must be a finite number > 0 or 'evidence'"),
        ({"noise_std": "evidence"}, r"only used with noise='fixed'"),
        ({"noise": "fixed", "noise_std": "ml"}, r"noise_std must be .* 'evidence'"),
        ({"penalise_bias": False, "include_bias": False}, r"needs include_bias=True"),
        ({"penalise_bias": 0}, r"penalise_bias must be a bool"),
    ],
)
def test_linear_ar_config_errors(kw, match):
    with pytest.raises(ConfigError, match=match):
        LinearARConfig(**kw)


def test_linear_ar_lag_u_without_controls():
    train, _ = sine(0)
    with pytest.raises(IncompatibleDataError, match=r"lag_u=2 > 0"):
        LinearAR().fit(train, LinearARConfig(lag_u=2))


# ------------------------------------------------- linear AR: flat bias, evidence


def _offset_batch(n_seq=3, t=60, offset=5.0):
    """The ARX system shifted by a constant: a penalised bias would be shrunk."""
    return SequenceBatch(
        linear_control(30 + i, t).with_arrays(
            linear_control(30 + i, t).y + offset, linear_control(30 + i, t).u
        )
        for i in range(n_seq)
    )


def _flat_bias_posterior(x, y, alpha):
    xb = np.concatenate([x, np.ones((len(x), 1))], axis=1)
    penalty = alpha * np.diag(np.r_[np.ones(x.shape[1]), 0.0])
    return xb, xb.T @ xb + penalty, np.linalg.solve(xb.T @ xb + penalty, xb.T @ y)


def test_linear_ar_unpenalised_bias_is_centred_ridge():
    batch = _offset_batch()
    cfg = LinearARConfig(lag_y=2, lag_u=1, alpha=3.0, penalise_bias=False)
    fitted = LinearAR().fit(batch, cfg)
    x, y = narx_dataset(batch, 2, 1)
    _, _, mu = _flat_bias_posterior(x, y, 3.0)
    np.testing.assert_allclose(fitted.extras["w_mean"], mu, rtol=1e-9)
    # = ridge on centred data, intercept ȳ − x̄ᵀw
    xc, yc = x - x.mean(0), y - y.mean(0)
    w = np.linalg.solve(xc.T @ xc + 3.0 * np.eye(x.shape[1]), xc.T @ yc)
    np.testing.assert_allclose(mu[:-1], w, rtol=1e-9)
    np.testing.assert_allclose(mu[-1], y.mean(0) - x.mean(0) @ w, rtol=1e-9)
    # integrating the flat bias out costs one observation
    assert float(fitted.extras["a_n"]) == pytest.approx(1e-3 + (len(y) - 1) / 2)
    # the old default still penalises the bias (results stay reproducible)
    old = LinearAR().fit(batch, LinearARConfig(lag_y=2, lag_u=1, alpha=3.0))
    xb = np.concatenate([x, np.ones((len(x), 1))], axis=1)
    mu_old = np.linalg.solve(xb.T @ xb + 3.0 * np.eye(xb.shape[1]), xb.T @ y)
    np.testing.assert_allclose(old.extras["w_mean"], mu_old, rtol=1e-9)
    assert float(old.extras["alpha"]) == 3.0


def test_linear_ar_flat_bias_evidence_is_the_vague_prior_limit():
    # a bias prior N(0, σ²/α_b): log evidence − ½ log(α_b / 2πσ²) → the flat-prior
    # evidence as α_b → 0 (the correction is O(α_b); 1e-7 leaves ~1e-7 relative)
    batch = _offset_batch(n_seq=1, t=30, offset=2.0)
    cfg = LinearARConfig(
        lag_y=1, lag_u=1, alpha=0.5, penalise_bias=False, noise="fixed", noise_std=0.2
    )
    fitted = LinearAR().fit(batch, cfg)
    x, y = narx_dataset(batch, 1, 1)
    a_b, var = 1e-7, 0.04
    cov = var * (np.eye(len(x)) + x @ x.T / 0.5 + np.ones((len(x), len(x))) / a_b)
    log_ev = sum(
        stats.multivariate_normal(cov=cov).logpdf(y[:, d])
        - 0.5 * np.log(a_b / (2 * np.pi * var))
        for d in range(2)
    )
    assert fitted.elbo_trace[0] == pytest.approx(log_ev / y.size, rel=1e-6)


def _mackay_alpha(x, y, *, flat_bias, noise_var=None, a0=1e-3, b0=1e-3):
    """MacKay's (1992) fixed point for one α shared by the outputs.

    ``α ← D γ / Σ_d ‖μ_d‖² / s_d`` with ``γ = Σ e_i/(e_i + α)`` (``e`` the penalised
    Gram's eigenvalues) and ``s_d`` the noise variance: fixed, ``b_n,d / a_n``
    (inverse-gamma noise integrated out) or ``quad_d / N_eff`` (profiled).
    """
    xb = np.concatenate([x, np.ones((len(x), 1))], axis=1)
    n, d = y.shape
    n_eff = n - 1 if flat_bias else n
    z = x - x.mean(0) if flat_bias else xb
    e = np.linalg.eigvalsh(z.T @ z)
    p_w = z.shape[1]
    alpha = 1.0
    for _ in range(500):
        penalty = alpha * np.diag(np.r_[np.ones(x.shape[1]), 0.0 if flat_bias else 1.0])
        mu = np.linalg.solve(xb.T @ xb + penalty, xb.T @ y)
        w = mu[:p_w]
        quad = np.sum((y - xb @ mu) ** 2, 0) + alpha * np.sum(w**2, 0)
        if noise_var == "profile":
            s = quad / n_eff
        elif noise_var is None:
            s = (b0 + 0.5 * quad) / (a0 + 0.5 * n_eff)
        else:
            s = np.full(d, noise_var)
        gamma = np.sum(e / (e + alpha))
        new = d * gamma / np.sum(np.sum(w**2, 0) / s)
        if abs(new - alpha) < 1e-13 * alpha:
            break
        alpha = new
    return alpha


@pytest.mark.parametrize("flat_bias", [False, True])
def test_linear_ar_evidence_alpha_maximises_the_evidence(flat_bias):
    batch = SequenceBatch([linear_control(40 + i, 40) for i in range(2)])
    cfg = LinearARConfig(
        lag_y=4, lag_u=3, alpha="evidence", penalise_bias=not flat_bias
    )
    fitted = LinearAR().fit(batch, cfg)
    alpha = float(fitted.extras["alpha"])
    # a fine grid of fixed-α fits, ±1.5 decades around the optimum
    grid = alpha * np.logspace(-1.5, 1.5, 301)
    ev = [
        LinearAR().fit(batch, replace(cfg, alpha=float(a))).elbo_trace[0] for a in grid
    ]
    assert fitted.elbo_trace[0] >= max(ev) - 1e-12
    assert abs(np.log10(grid[int(np.argmax(ev))] / alpha)) <= 0.01  # a grid step
    # and it is MacKay's fixed point (inverse-gamma noise integrated out)
    x, y = narx_dataset(batch, 4, 3)
    want = _mackay_alpha(x, y, flat_bias=flat_bias)
    assert alpha == pytest.approx(want, rel=1e-5)


def test_linear_ar_evidence_with_fixed_and_profiled_noise():
    batch = _offset_batch(n_seq=2, t=50)
    x, y = narx_dataset(batch, 3, 2)
    base = dict(lag_y=3, lag_u=2, penalise_bias=False, noise="fixed")
    fixed = LinearAR().fit(
        batch, LinearARConfig(alpha="evidence", noise_std=0.1, **base)
    )
    assert float(fixed.extras["alpha"]) == pytest.approx(
        _mackay_alpha(x, y, flat_bias=True, noise_var=0.01), rel=1e-5
    )
    prof = LinearAR().fit(
        batch, LinearARConfig(alpha="evidence", noise_std="evidence", **base)
    )
    alpha = float(prof.extras["alpha"])
    assert alpha == pytest.approx(
        _mackay_alpha(x, y, flat_bias=True, noise_var="profile"), rel=1e-5
    )
    # each output's noise variance is its evidence maximiser, quad_d / (N − 1)
    xb, _, mu = _flat_bias_posterior(x, y, alpha)
    quad = np.sum((y - xb @ mu) ** 2, 0) + alpha * np.sum(mu[:-1] ** 2, 0)
    np.testing.assert_allclose(prof.extras["noise_var"], quad / (len(y) - 1), rtol=1e-8)
    for factor in (0.9, 1.1):  # any other (shared) noise level has less evidence
        std = float(np.sqrt(prof.extras["noise_var"].mean() * factor))
        other = LinearAR().fit(
            batch, LinearARConfig(alpha=alpha, noise_std=std, **base)
        )
        assert other.elbo_trace[0] < prof.elbo_trace[0]


# ------------------------------------------------------------ GRU

_GRU_TRAIN = TrainConfig(
    stages=(Stage(steps=300, learning_rate=0.01), Stage(steps=200, learning_rate=3e-3)),
    batch_size=32,
)


@pytest.fixture(scope="module")
def sine_gru():
    train, test = sine(0)
    arch = GRUBaseline()
    fitted = fit_model(arch, train, GRUConfig(hidden_size=16), _GRU_TRAIN, seed=0)
    return arch, fitted, test[0]


@pytest.mark.timeout(60)
def test_gru_continues_sine_better_than_zero_velocity(sine_gru):
    arch, fitted, seq = sine_gru
    pred = arch.predict(fitted, seq, seed_length=20, num_paths=50, seed=0)
    assert pred.samples.shape == (50, 200, 1) and not pred.deterministic
    gru = score_prediction(pred, seq.y)
    zv_arch = ZeroVelocity()
    zv = zv_arch.predict(
        zv_arch.fit(SequenceBatch([seq]), ZeroVelocityConfig(), TRAIN), seq,
        seed_length=20,
    )
    zero = score_prediction(zv, seq.y)
    # measured: GRU mse ≤ 0.003 over seeds 0–2; zero-velocity ≈ 0.77. 0.05 leaves
    # an order of magnitude of slack for platform differences.
    assert gru.mse < 0.05
    assert gru.mse < zero.mse / 10
    assert np.all(np.isfinite(fitted.extras["train_loglik_trace"]))
    assert fitted.elbo_trace.size == 0 and np.isnan(fitted.final_elbo_per_obs)


def test_gru_params_flat_and_round_trip(sine_gru):
    _, fitted, _ = sine_gru
    assert all(isinstance(v, np.ndarray) for v in fitted.params.values())
    assert "cell/hn/kernel" in fitted.params and "head/kernel" in fitted.params
    assert fitted.params["cell/hn/kernel"].shape == (16, 16)
    tree = unflatten_params(fitted.params)
    assert tree["cell"]["ir"]["kernel"].shape == (1, 16)
    back = flatten_params(tree)
    assert back.keys() == fitted.params.keys()
    for k in back:
        np.testing.assert_array_equal(back[k], fitted.params[k])
    # a checkpoint can save them as npz and get the same predictions back
    # (round trip of the arrays only; the checkpoint module owns the format)


def test_gru_window_errors(sine_gru):
    arch, fitted, seq = sine_gru
    with pytest.raises(WindowError, match=r"seed window of 250 frames is longer"):
        arch.predict(fitted, seq, seed_length=250)
    short = SequenceBatch([Sequence(np.zeros((5, 1)))])
    with pytest.raises(WindowError, match=r"do not reach past burn_in=5"):
        fit_model(arch, short, GRUConfig(hidden_size=4), _GRU_TRAIN)
    # the trainer trains it (rgp_zoo.infer.loss); the model has no fit of its own
    with pytest.raises(NotImplementedError, match=r"rgp_zoo.infer.fit_model"):
        arch.fit(short, GRUConfig(hidden_size=4), _GRU_TRAIN)


@pytest.mark.timeout(60)
def test_gru_with_controls_is_deterministic():
    train, test = toy_control(0, n_train=2, n_test=1, length=80)
    arch = GRUBaseline()
    cfg = GRUConfig(hidden_size=8, subsequence_length=20, burn_in=2)
    tc = TrainConfig(stages=(Stage(steps=30, learning_rate=0.01),), batch_size=8)
    f1 = fit_model(arch, train, cfg, tc, seed=4)
    f2 = fit_model(arch, train, cfg, tc, seed=4)
    assert f1.params.keys() == f2.params.keys()
    for k in f1.params:
        np.testing.assert_array_equal(f1.params[k], f2.params[k])
    np.testing.assert_array_equal(
        f1.extras["train_loglik_trace"], f2.extras["train_loglik_trace"]
    )
    seq = test[0]
    p1 = arch.predict(f1, seq, seed_length=20, num_paths=8, seed=1)
    p2 = arch.predict(f2, seq, seed_length=20, num_paths=8, seed=1)
    np.testing.assert_array_equal(p1.samples, p2.samples)
    assert p1.samples.shape == (8, 80, 2)
    # future controls drive the rollout
    u2 = seq.u.copy()
    u2[40:] += 1.0
    p3 = arch.predict(f1, seq.with_arrays(seq.y, u2), seed_length=20, num_paths=8,
                      seed=1)
    np.testing.assert_array_equal(p3.samples[:, :40], p1.samples[:, :40])
    assert not np.allclose(p3.samples[:, 40:], p1.samples[:, 40:])
    with pytest.raises(WindowError, match=r"controls drive"):
        arch.predict(f1, seq, seed_length=20, horizon=61)
    with pytest.raises(IncompatibleDataError, match=r"D_u=1 controls"):
        arch.predict(f1, Sequence(seq.y), seed_length=20)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"hidden_size": 0}, r"hidden_size must be >= 1"),
        ({"hidden_size": 2.5}, r"hidden_size must be an integer"),
        ({"subsequence_length": 1}, r"subsequence_length must be >= 2"),
        ({"burn_in": 50}, r"burn_in=50 must be < subsequence_length=50"),
        ({"min_std": 0.0}, r"min_std must be a finite number > 0"),
    ],
)
def test_gru_config_errors(kw, match):
    with pytest.raises(ConfigError, match=match):
        GRUConfig(**kw)
