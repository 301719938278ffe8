"""Ridge AR/ARX with free-simulation CV: closed form, the CV table, known answers."""

from dataclasses import replace

import numpy as np
import pytest
from linear_systems import linear_control

from rgp_zoo.data.errors import WindowError
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.toy import sine
from rgp_zoo.data.windows import narx_dataset, narx_windows
from rgp_zoo.metrics import score_prediction
from rgp_zoo.models import get_architecture
from rgp_zoo.models.base import ConfigError, IncompatibleDataError
from rgp_zoo.models.config_io import config_identity
from rgp_zoo.models.ridge_ar import (
    STABILITY_TOLERANCE,
    RidgeAR,
    RidgeARConfig,
    companion_matrix,
    ridge_path,
    spectral_radius,
)

_PHI = (1.5, -0.7)  # a damped oscillation (poles of modulus 0.84)


def _ar2(rng, t, noise, amplitude=3.0):
    """AR(2) started away from rest, so its deterministic decay carries signal."""
    y = np.zeros(t)
    y[:2] = rng.normal(0.0, amplitude, 2)
    for i in range(2, t):
        y[i] = _PHI[0] * y[i - 1] + _PHI[1] * y[i - 2] + noise * rng.standard_normal()
    return y


def _ar2_batch(seed, n=6, t=40, noise=0.05):
    rng = np.random.default_rng(seed)
    return SequenceBatch(
        Sequence(_ar2(rng, t, noise)[:, None], name=f"ar2_{i}") for i in range(n)
    )


def _direct_ridge(x, y, lam):
    """Ridge with an unpenalised bias by a direct solve of the normal equations."""
    xb = np.concatenate([x, np.ones((len(x), 1))], axis=1)
    penalty = np.diag(np.r_[np.full(x.shape[1], lam), 0.0])
    coef = np.linalg.solve(xb.T @ xb + penalty, xb.T @ y)
    return coef[:-1], coef[-1], xb, penalty


def _simulate(w, b, y, start, lag, horizon):
    """Noise-free free simulation by a Python loop (the reference for the scan)."""
    hist = list(y[start - lag : start][::-1])
    out = []
    for _ in range(horizon):
        nxt = np.concatenate(hist[:lag]) @ w + b
        out.append(nxt)
        hist = [nxt, *hist[:-1]]
    return np.asarray(out)


# ------------------------------------------------------------ closed form


@pytest.mark.parametrize(("n", "p"), [(40, 6), (12, 30)])  # primal and dual Gram
def test_ridge_path_equals_a_direct_solve_with_unpenalised_bias(n, p):
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 1.0, (n, p))  # an offset: a penalised bias would shrink it
    y = x @ rng.normal(size=(p, 2)) + 5.0 + 0.1 * rng.normal(size=(n, 2))
    lams = np.array([1e-3, 0.3, 7.0, 1e4])
    w, b, dof = ridge_path(x, y, lams)
    for k, lam in enumerate(lams):
        w_ref, b_ref, xb, penalty = _direct_ridge(x, y, lam)
        np.testing.assert_allclose(w[k], w_ref, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(b[k], b_ref, rtol=1e-7, atol=1e-9)
        hat = xb @ np.linalg.solve(xb.T @ xb + penalty, xb.T)
        np.testing.assert_allclose(dof[k], np.trace(hat), rtol=1e-7)
    # one penalty per output: column d equals its own shared-penalty solution
    w2, b2, _ = ridge_path(x, y, np.array([[0.3, 1e4]]))
    np.testing.assert_allclose(w2[0, :, 0], w[1, :, 0], rtol=1e-10)
    np.testing.assert_allclose(w2[0, :, 1], w[3, :, 1], rtol=1e-10)
    np.testing.assert_allclose(b2[0], [b[1, 0], b[3, 1]], rtol=1e-10)


def test_final_model_is_the_ridge_fit_with_dof_corrected_noise():
    train = _ar2_batch(1)
    cfg = RidgeARConfig(
        lag_y_grid=(2,), lambda_min=0.5, lambda_max=0.5, num_lambdas=1,
        cv_seed_length=8,
    )
    fitted = RidgeAR().fit(train, cfg)
    x, y = narx_dataset(train, 2, 0)
    w_ref, b_ref, xb, penalty = _direct_ridge(x, y, 0.5)
    mu = fitted.extras["w_mean"]
    np.testing.assert_allclose(mu[:-1], w_ref, rtol=1e-9)
    np.testing.assert_allclose(mu[-1], b_ref, rtol=1e-8, atol=1e-12)
    hat = xb @ np.linalg.solve(xb.T @ xb + penalty, xb.T)
    rss = np.sum((y - xb @ np.r_[w_ref, b_ref[None]]) ** 2, axis=0)
    np.testing.assert_allclose(
        fitted.extras["noise_var"], rss / (len(y) - np.trace(hat)), rtol=1e-8
    )
    assert int(fitted.extras["lag_y"]) == 2 and int(fitted.extras["lag_u"]) == 0
    np.testing.assert_allclose(fitted.extras["lambda"], [0.5])


# ------------------------------------------------------------ cross-validation


def test_cv_table_equals_a_brute_force_leave_one_out_loop():
    train = _ar2_batch(2, n=4, t=30)
    cfg = RidgeARConfig(lag_y_grid=(1, 3), num_lambdas=9, cv_seed_length=6)
    fitted = RidgeAR().fit(train, cfg)
    ex = fitted.extras
    assert int(ex["cv_validation_split"]) == 0
    assert ex["cv_score"].shape == (2, 9) and ex["cv_sequence_score"].shape == (2, 4, 9)
    g, k = 1, 4  # lag 3, the middle penalty
    lag, lam = int(ex["cv_lag_y"][g]), float(ex["cv_lambda"][k])
    seqs = list(train)
    per_seq = []
    for i, held in enumerate(seqs):
        others = SequenceBatch(s for j, s in enumerate(seqs) if j != i)
        w, b, *_ = _direct_ridge(*narx_dataset(others, lag, 0), lam)
        sim = _simulate(w, b, held.y, 6, lag, held.T - 6)
        per_seq.append(np.mean((sim - held.y[6:]) ** 2))
    np.testing.assert_allclose(ex["cv_sequence_score"][g, :, k], per_seq, rtol=1e-8)
    assert ex["cv_score"][g, k] == pytest.approx(np.mean(per_seq), rel=1e-8)
    # the choice is the table's minimum
    gi, ki = np.unravel_index(np.argmin(ex["cv_score"]), ex["cv_score"].shape)
    assert int(ex["lag_y"]) == ex["cv_lag_y"][gi]
    assert float(ex["lambda"][0]) == pytest.approx(ex["cv_lambda"][ki])


def test_fewer_than_three_sequences_use_a_validation_split():
    train = _ar2_batch(3, n=2, t=40)
    cfg = RidgeARConfig(lag_y_grid=(2,), num_lambdas=5, cv_seed_length=6)
    ex = RidgeAR().fit(train, cfg).extras
    assert int(ex["cv_validation_split"]) == 1
    assert ex["cv_sequence_score"].shape == (1, 2, 5)  # one fold, two held-out parts
    k, lam = 2, float(ex["cv_lambda"][2])
    # fit on the first 30 steps (75 %) of each, simulate the last 10 from step 30
    head = SequenceBatch(s.slice(0, 30) for s in train)
    w, b, *_ = _direct_ridge(*narx_dataset(head, 2, 0), lam)
    want = [np.mean((_simulate(w, b, s.y, 30, 2, 10) - s.y[30:]) ** 2) for s in train]
    np.testing.assert_allclose(ex["cv_sequence_score"][0, :, k], want, rtol=1e-8)


def test_cv_finds_the_ar2_dynamics_and_a_small_penalty():
    # Six AR(2) decays from random starts. Free-simulation CV cannot tell lag 2
    # from longer lags whose extra coefficients are ~0 (they simulate alike: over
    # 20 data seeds it picks 2 in 11, 4 or 8 in the rest), so the test checks what
    # it must get right: lag 1 (no oscillation) is rejected by a wide margin, the
    # penalty is small (informative data), and the chosen model forecasts new
    # decays as well as the true AR(2) does (within 5 %).
    train = _ar2_batch(0)
    cfg = RidgeARConfig(lag_y_grid=(1, 2, 4, 8), num_lambdas=17, cv_seed_length=8)
    arch = RidgeAR()
    fitted = arch.fit(train, cfg)
    ex = fitted.extras
    best = ex["cv_score"].min(axis=1)
    # measured 11.1 here, 4.4 at worst over 20 data seeds
    assert best[0] > 3.0 * best[1]
    assert int(ex["lag_y"]) >= 2
    assert float(ex["lambda"][0]) <= 10.0  # vs X'X diagonal ~ 1e3
    # with only (1, 2) to choose from the CV must take 2, with the true weights
    two = arch.fit(train, RidgeARConfig(lag_y_grid=(1, 2), cv_seed_length=8))
    assert int(two.extras["lag_y"]) == 2
    np.testing.assert_allclose(two.extras["w_mean"][:2, 0], _PHI, atol=0.03)
    # out of sample: 30 new decays, free simulation of the posterior mean
    rng = np.random.default_rng(100)
    lag = int(ex["lag_y"])
    mse_fit, mse_true = [], []
    for _ in range(30):
        y = _ar2(rng, 40, 0.05)[:, None]
        mu = ex["w_mean"]
        sim = _simulate(mu[:-1], mu[-1], y, 8, lag, 32)
        true = _simulate(np.array([[_PHI[0]], [_PHI[1]]]), 0.0, y, 8, 2, 32)
        mse_fit.append(np.mean((sim - y[8:]) ** 2))
        mse_true.append(np.mean((true - y[8:]) ** 2))
    assert np.mean(mse_fit) < 1.05 * np.mean(mse_true)


def test_white_noise_gets_a_large_penalty():
    # nothing to predict: the CV should shrink towards the mean forecast
    rng = np.random.default_rng(4)
    train = SequenceBatch(
        Sequence(rng.standard_normal((60, 2)), name=f"n{i}") for i in range(4)
    )
    ex = RidgeAR().fit(train, RidgeARConfig(lag_y_grid=(1, 4), cv_seed_length=8)).extras
    assert float(ex["lambda"][0]) >= 1e2


def test_per_output_penalty_is_recorded_and_used_only_when_it_wins():
    rng = np.random.default_rng(5)
    seqs = []
    for i in range(4):  # channel 0 an AR(2) decay, channel 1 white noise
        y = np.stack([_ar2(rng, 50, 0.05), rng.standard_normal(50)], axis=1)
        seqs.append(Sequence(y, name=f"m{i}"))
    train = SequenceBatch(seqs)
    cfg = RidgeARConfig(lag_y_grid=(2, 4), cv_seed_length=8, per_output_lambda=True)
    ex = RidgeAR().fit(train, cfg).extras
    assert ex["cv_lambda_per_output"].shape == (2, 2)
    assert ex["cv_score_per_output"].shape == (2,)
    chosen = bool(ex["cv_per_output_chosen"])
    assert chosen == (ex["cv_score_per_output"].min() < ex["cv_score"].min())
    if chosen:
        # the noise channel takes a heavier penalty than the dynamic one
        assert ex["lambda"][1] > ex["lambda"][0]
    assert ex["lambda"].shape == (2,)


# ------------------------------------------------------------ stability guard


def test_companion_matrix_of_a_scalar_ar2():
    w = np.array([[1.5], [-0.7], [0.3], [9.0]])  # two AR rows, a control, a bias
    np.testing.assert_array_equal(
        companion_matrix(w, 2, 1), np.array([[1.5, -0.7], [1.0, 0.0]])
    )
    assert spectral_radius(w, 2, 1) == pytest.approx(np.sqrt(0.7), rel=1e-12)


@pytest.mark.parametrize(
    ("lag_y", "d_y", "scale"),
    [(3, 4, 0.3), (5, 62, 0.05), (20, 20, 0.04), (6, 50, 0.1)],  # dense, Arnoldi
)
def test_spectral_radius_equals_numpy_eigvals(lag_y, d_y, scale):
    rng = np.random.default_rng(lag_y * d_y)
    w = rng.normal(0.0, scale, (lag_y * d_y + 3, d_y))  # + control and bias rows
    c = np.zeros((lag_y * d_y, lag_y * d_y))
    for lag in range(lag_y):  # y_t = Σ_l A_lᵀ y_{t-l}, written out block by block
        c[:d_y, lag * d_y : (lag + 1) * d_y] = w[lag * d_y : (lag + 1) * d_y].T
        if lag:
            c[lag * d_y : (lag + 1) * d_y, (lag - 1) * d_y : lag * d_y] = np.eye(d_y)
    np.testing.assert_array_equal(companion_matrix(w, lag_y, d_y), c)
    expected = np.max(np.abs(np.linalg.eigvals(c)))
    # 1e-9: ARPACK's tol=1e-10 on the Ritz values above 256 states, exact below
    assert spectral_radius(w, lag_y, d_y) == pytest.approx(expected, rel=1e-9)


def _growing_batch(seed, n=5, t=40):
    """y_t = 1.03 y_{t-1} + noise: its own best short-horizon AR is unstable."""
    rng = np.random.default_rng(seed)
    seqs = []
    for i in range(n):
        y = np.zeros(t)
        y[0] = rng.normal(1.0, 0.1)
        for j in range(1, t):
            y[j] = 1.03 * y[j - 1] + 0.02 * rng.standard_normal()
        seqs.append(Sequence(y[:, None], name=f"grow_{i}"))
    return SequenceBatch(seqs)


def test_guard_takes_the_best_stable_candidate_when_the_cv_choice_is_unstable():
    train = _growing_batch(0)
    cfg = RidgeARConfig(
        lag_y_grid=(1, 2), num_lambdas=9, cv_seed_length=5, stability_guard=True
    )
    ex = RidgeAR().fit(train, cfg).extras
    # known answer by brute force: every candidate refitted on all sequences,
    # in order of CV score; the first one inside the tolerance is the choice
    lams = cfg.lambdas
    order = np.argsort(ex["cv_score"].ravel(), kind="stable")
    radii = []
    for i in order:
        g, k = divmod(int(i), lams.size)
        lag = int(ex["cv_lag_y"][g])
        x, y = narx_dataset(train, lag, 0)
        w, _, _ = ridge_path(x, y, lams[k : k + 1])
        eig = np.linalg.eigvals(companion_matrix(w[0], lag, 1))
        radii.append((g, k, float(np.max(np.abs(eig)))))
    first_stable = next(r for r in radii if r[2] <= 1.0 + STABILITY_TOLERANCE)
    assert radii[0][2] > 1.02  # the unguarded choice: the growth, ~1.03
    n_rejected = radii.index(first_stable)
    assert n_rejected >= 1
    g, k, radius = first_stable
    assert int(ex["lag_y"]) == int(ex["cv_lag_y"][g])
    assert float(ex["lambda"][0]) == lams[k]
    assert float(ex["spectral_radius"]) == pytest.approx(radius, rel=1e-10)
    assert float(ex["spectral_radius"]) <= 1.0 + STABILITY_TOLERANCE
    np.testing.assert_allclose(
        ex["unstable_radius"], [r[2] for r in radii[:n_rejected]]
    )
    np.testing.assert_array_equal(
        ex["unstable_lag_y"], [int(ex["cv_lag_y"][r[0]]) for r in radii[:n_rejected]]
    )
    assert ex["unstable_lambda"].shape == (n_rejected, 1)
    assert np.all(ex["unstable_cv_score"] <= ex["cv_score"][g, k])


def test_guard_off_keeps_the_best_cv_score_and_records_its_radius():
    train = _growing_batch(0)
    cfg = RidgeARConfig(lag_y_grid=(1, 2), num_lambdas=9, cv_seed_length=5)
    ex = RidgeAR().fit(train, cfg).extras
    g, k = np.unravel_index(np.argmin(ex["cv_score"]), ex["cv_score"].shape)
    assert int(ex["lag_y"]) == int(ex["cv_lag_y"][g])
    assert float(ex["lambda"][0]) == ex["cv_lambda"][k]
    assert float(ex["spectral_radius"]) > 1.02  # the growth is kept, and recorded
    assert ex["unstable_radius"].shape == (0,)
    # off is the default and leaves the configuration's identity as it was
    assert "stability_guard" not in config_identity(cfg)
    assert config_identity(replace(cfg, stability_guard=True))[
        "stability_guard"
    ]


def test_guard_leaves_a_stable_cv_choice_alone():
    cfg = RidgeARConfig(lag_y_grid=(1, 2, 4), stability_guard=True)
    ex = RidgeAR().fit(_ar2_batch(0), cfg).extras
    g, k = np.unravel_index(np.argmin(ex["cv_score"]), ex["cv_score"].shape)
    assert int(ex["lag_y"]) == int(ex["cv_lag_y"][g])
    assert float(ex["lambda"][0]) == ex["cv_lambda"][k]
    assert ex["unstable_radius"].shape == (0,)
    assert ex["unstable_lambda"].shape == (0, 1)
    assert float(ex["spectral_radius"]) < 1.0  # the AR(2) poles have modulus 0.84


# ------------------------------------------------------------ predictions


def test_sine_is_continued_to_tiny_mse():
    train, test = sine(0)  # one sequence: the validation split
    arch = get_architecture("ridge_ar")
    fitted = arch.fit(train, RidgeARConfig())
    pred = arch.predict(fitted, test[0], seed_length=20, num_paths=20, seed=0)
    mse = np.mean((pred.mean[20:] - test[0].y[20:]) ** 2)
    assert mse < 1e-6, mse  # measured 6e-11: a sine is an exact AR(2)


def test_first_step_matches_the_bayesian_ridge_predictive():
    # first simulated step ~ N(x̃ᵀμ, σ²(1 + x̃ᵀΛ⁻¹x̃)), Λ = X̃ᵀX̃ + λ diag(1, …, 1, 0)
    train = _ar2_batch(6, n=4, t=30, noise=0.3)
    cfg = RidgeARConfig(
        lag_y_grid=(3,), lambda_min=20.0, lambda_max=20.0, num_lambdas=1,
        cv_seed_length=6,
    )
    arch = RidgeAR()
    fitted = arch.fit(train, cfg)
    seq = train[0]
    n_paths, s = 40000, 10
    pred = arch.predict(fitted, seq, seed_length=s, horizon=1, num_paths=n_paths)
    first = pred.samples[:, s, 0]
    x, _ = narx_windows(seq, 3, 0)
    xt = np.r_[x[s - 3], 1.0]  # the window whose target is step s
    _, _, xb, penalty = _direct_ridge(*narx_dataset(train, 3, 0), 20.0)
    var_w = xt @ np.linalg.solve(xb.T @ xb + penalty, xt)
    sigma2 = float(fitted.extras["noise_var"][0])
    mean, var = xt @ fitted.extras["w_mean"][:, 0], sigma2 * (1 + var_w)
    # 4 Monte Carlo standard errors of the mean and of the variance (Gaussian)
    assert abs(first.mean() - mean) < 4 * np.sqrt(var / n_paths)
    assert abs(first.var(ddof=1) - var) < 4 * var * np.sqrt(2 / n_paths)
    # without weight uncertainty the spread is the noise alone
    plain = arch.predict(
        arch.fit(train, replace(cfg, weight_uncertainty=False)),
        seq, seed_length=s, horizon=1, num_paths=n_paths,
    ).samples[:, s, 0]
    assert abs(plain.var(ddof=1) - sigma2) < 4 * sigma2 * np.sqrt(2 / n_paths)




def test_arx_with_control_grid_identifies_and_covers():
    train = SequenceBatch([linear_control(10 + i, 150) for i in range(3)])
    arch = RidgeAR()
    cfg = RidgeARConfig(lag_y_grid=(1, 2), lag_u_grid=(0, 1, 2), cv_seed_length=10)
    fitted = arch.fit(train, cfg)
    ex = fitted.extras
    assert ex["cv_lag_u"].tolist() == [0, 1, 2, 0, 1, 2]
    assert int(ex["lag_u"]) >= 1  # the control matters: L_u = 0 cannot use it
    best = ex["cv_score"].min(axis=1)
    assert best[0] > 2 * best.min()  # (L_y, L_u) = (1, 0) is far worse
    cover = []
    for i in range(20):
        seq = linear_control(100 + i, 50)
        pred = arch.predict(fitted, seq, seed_length=10, num_paths=200, seed=i)
        cover.append(score_prediction(pred, seq.y).coverage[0.9])
    # well specified: 20 × 40 steps × 2 outputs, errors correlated in time (as in
    # the LinearAR coverage test: ± 0.06 is about 2.5 sd)
    assert abs(np.mean(cover) - 0.9) < 0.06, np.mean(cover)
    with pytest.raises(IncompatibleDataError, match=r"D_u=1 controls"):
        arch.predict(fitted, Sequence(train[0].y), seed_length=10)


def test_lag_u_default_and_errors():
    arch = RidgeAR()
    train = SequenceBatch([linear_control(i, 60) for i in range(3)])
    fitted = arch.fit(train, RidgeARConfig(lag_y_grid=(2,), cv_seed_length=8))
    assert int(fitted.extras["lag_u"]) == 1  # as LinearAR: 1 when there are controls
    sine_train, _ = sine(0)
    with pytest.raises(IncompatibleDataError, match=r"lag_u=2 > 0"):
        arch.fit(sine_train, RidgeARConfig(lag_u=2))
    # a control grid on data without controls searches output lags only
    ex = arch.fit(sine_train, RidgeARConfig(lag_y_grid=(2,), lag_u_grid=(1, 2))).extras
    assert ex["cv_lag_u"].tolist() == [0]
    with pytest.raises(WindowError, match=r"at least 2 true frames"):
        arch.predict(fitted, train[0], seed_length=1)
    short = SequenceBatch([Sequence(np.zeros((8, 1)), name=f"s{i}") for i in range(3)])
    with pytest.raises(IncompatibleDataError, match=r"only T=8"):
        arch.fit(short, RidgeARConfig(lag_y_grid=(2,), cv_seed_length=8))


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"lag_y_grid": ()}, r"non-empty tuple"),
        ({"lag_y_grid": (0, 2)}, r"lag_y_grid entry must be >= 1"),
        ({"lag_y_grid": (2, 2)}, r"repeated"),
        ({"lag_y_grid": (4, 30)}, r"lags \[30\] longer than cv_seed_length=20"),
        ({"lag_u": 1, "lag_u_grid": (1, 2)}, r"not both"),
        ({"lag_u_grid": (1, 25)}, r"control lags \[25\]"),
        ({"lambda_min": 0.0}, r"lambda_min must be a finite number > 0"),
        ({"lambda_max": 1e-4}, r"lambda_max=0.0001 < lambda_min"),
        ({"num_lambdas": 1}, r"needs lambda_min == lambda_max"),
        ({"cv_horizon": 0}, r"cv_horizon must be >= 1"),
        ({"validation_fraction": 1.0}, r"validation_fraction must be in \(0, 1\)"),
        ({"weight_uncertainty": 1}, r"weight_uncertainty must be a bool"),
    ],
)
def test_config_errors(kw, match):
    with pytest.raises(ConfigError, match=match):
        RidgeARConfig(**kw)


# ------------------------------------------------------------ real data


@pytest.mark.slow  # a CV-tuned fit on the real CMU walks
@pytest.mark.data
def test_ridge_ar_mocap_on_cmu_walk(shared_data):
    """The preset scored as the harness scores it (issue 20's strong baseline).

    Measured (seed 0, 100 paths): honest MSE 0.512, thesis-convention MSE 0.312,
    90 % coverage 0.83; task seeds 1 and 2 gave 0.530 / 0.325 and 0.508 / 0.312.
    The same protocol gives linear_ar_mocap (alpha 100, lag 20) 0.684 / 0.420.
    The honest MSE misses the 0.45 asked for in issue 20: the CV can only score
    held-out training sequences in the units the model is trained in (each
    normalised by its own statistics, i.e. the thesis convention), so it cannot
    see the per-sequence posture offsets the honest units keep.
    """
    from rgp_zoo.bench.presets import load_preset
    from rgp_zoo.bench.protocol import evaluate
    from rgp_zoo.data.registry import load_dataset

    ds = load_dataset("cmu_walk", data_dir=shared_data)
    preset = load_preset("ridge_ar_mocap")
    arch = get_architecture(preset.architecture)
    res = evaluate(
        arch, preset, ds.train, ds.test, train_config=preset.train, seed=0,
        num_paths=100, horizon=None, levels=(0.5, 0.9),
    )
    m = res.metrics
    assert res.per_sequence["names"] == ["35_05", "35_06", "35_07", "35_08"]
    assert m["mse_thesis"] <= 0.33, m["mse_thesis"]
    assert m["mse"] <= 0.56, m["mse"]  # MC spread over task seeds: 0.508-0.530
    assert 0.75 <= m["coverage"][1] <= 0.95, m["coverage"]
