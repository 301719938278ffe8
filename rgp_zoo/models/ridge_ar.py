r"""Ridge AR/ARX with its lags and penalty chosen by free-simulation cross-validation.

The strongest simple baseline a competent user would run before any GP (STYLE §5):
a linear autoregression on the GP-NARX lagged inputs (:mod:`rgp_zoo.data.windows`,
the same regressors as :class:`~rgp_zoo.models.linear_ar.LinearAR`),

.. math::

    y_t = W^\top x_t + b + \varepsilon_t,\qquad
    x_t = [\bar y_{t-1}, \bar u_t],\qquad
    \varepsilon_{t,d}\sim\mathcal N(0, \sigma_d^2),

fitted by ridge regression with the bias **unpenalised**,
:math:`\min_{W,b}\sum_t\lVert y_t - W^\top x_t - b\rVert^2 + \lambda\lVert W
\rVert_F^2`, which is the ridge solution on centred data:
:math:`W = (X_c^\top X_c + \lambda I)^{-1}X_c^\top Y_c`,
:math:`b = \bar y - W^\top\bar x`.

**Selection.** The output lag :math:`L_y` (``lag_y_grid``), the control lag
:math:`L_u` (``lag_u_grid`` when the data has controls; otherwise ``lag_u``, or 1
as in ``LinearAR``) and :math:`\lambda` (a log grid, ``lambda_min`` …
``lambda_max``) minimise the **free-simulation** MSE the benchmark scores, not the
one-step error:

* with ``N >= 3`` training sequences, leave-one-sequence-out: fit on ``N − 1``,
  seed the held-out sequence with its first ``cv_seed_length`` frames and simulate
  the mean path (no noise) over the rest (at most ``cv_horizon`` steps); the score
  of a candidate is the MSE averaged over the ``N`` held-out sequences;
* with ``N < 3`` (one or two sequences make a poor leave-one-out), one validation
  split: fit on the first 75 % of each training sequence (``validation_fraction``
  = 0.25 held back), seed each with the ``cv_seed_length`` frames before its
  validation part and simulate over that part.

Scores are in the units the model is trained in (normalised, under the protocol);
a simulation that diverges (non-finite values) scores ``+inf``. The lags are capped
by ``cv_seed_length`` (a lag longer than the benchmark's seed window could not be
seeded), which should equal the preset's ``[protocol] seed_length``. With
``per_output_lambda`` each output may also take its own penalty: per lag, output
``d`` takes the grid value with the lowest CV error of that output (all outputs
at one shared value), and the coupled simulation of that combination is scored
beside the shared-penalty candidates; the lowest score wins either way.

**Stability guard** (a competent user's check of a fitted linear AR; opt-in,
``stability_guard=True``: without it the best CV score wins and only its
spectral radius is recorded). The candidates are taken in order of CV score
(ties as the plain argmin would break them) and each is refitted on all training
sequences; the first whose
:func:`~rgp_zoo.models.ridge_algebra.companion_matrix` has spectral radius
:math:`\rho \le 1 +` :data:`~rgp_zoo.models.ridge_algebra.STABILITY_TOLERANCE`
(``1e-3``) is the model. The CV alone cannot see an
unstable mode that grows slowly: it scores held-out simulations over the training
sequences' lengths (or only a validation tail of 25 % with ``N < 3``), so a mode of
radius 1.02 costs it little over 100 steps and explodes over the test's horizon
(``ridge_ar_mocap`` on ``cmu_jump``: a test MSE of 3e141 unguarded). The tolerance
admits roots a hair outside the circle, where a fit puts the undamped oscillation
of a sine (:math:`\rho = 1 - 5\cdot 10^{-8}` on ``sine``) or a walking cycle
(a mode of radius 1.001 grows at most e-fold in 1000 steps). Where the best-scoring
candidate is stable the guard changes nothing (one eigenvalue problem). The chosen
model's radius and every rejected candidate (lags, penalties, radius, CV score) are
stored in ``FittedModel.extras``; when no finite candidate is stable the fit fails.

Per lag the windows are built once; per fold one eigendecomposition of the centred
Gram matrix, :math:`X_cX_c^\top = U\,\mathrm{diag}(e)\,U^\top`, gives every
:math:`\lambda` at once, :math:`W(\lambda) = X_c^\top U\,\mathrm{diag}(1/(e+\lambda))
\,U^\top Y_c` (the primal Gram when there are more windows than regressors;
:mod:`rgp_zoo.models.ridge_algebra`), and the simulations of all (held-out
sequence, :math:`\lambda`) candidates run as one batched ``lax.scan``
(:mod:`rgp_zoo.models.ridge_cv`). The chosen lags and penalties and the whole CV
table are stored in ``FittedModel.extras``; the final model is refitted on all
training sequences with the chosen values.

**Predictive** (Bayesian ridge): ridge is the posterior mean under
:math:`w_d\mid\sigma_d^2\sim\mathcal N(0, \sigma_d^2\lambda_d^{-1}I)` with a flat
prior on the bias, so :math:`(w_d, b_d)\mid\sigma_d^2 \sim \mathcal N(\mu_d,
\sigma_d^2\Lambda_d^{-1})` with :math:`\Lambda_d = \tilde X^\top\tilde X +
\lambda_d\,\mathrm{diag}(1,\dots,1,0)`, :math:`\tilde X = [X, 1]`. Because
:math:`X_c^\top 1 = 0` the intercept :math:`c_d = b_d + \bar x^\top w_d` is
independent of :math:`w_d`: :math:`w_d\sim\mathcal N(\mu_d, \sigma_d^2 V
\mathrm{diag}(1/(e+\lambda_d))V^\top)` with :math:`X_c^\top X_c = V\mathrm{diag}(e)
V^\top`, :math:`c_d\sim\mathcal N(\bar y_d, \sigma_d^2/n)`, one eigendecomposition
for every output's penalty. The noise variance is the
degrees-of-freedom-corrected residual variance :math:`\hat\sigma_d^2 =
\mathrm{RSS}_d/(n - \nu_d)`, :math:`\nu_d = 1 + \sum_i e_i/(e_i+\lambda_d)` (the
trace of the hat matrix, the bias included), plugged in. Each sample path draws
its weights once from that posterior (``weight_uncertainty``; otherwise the
posterior mean) and free-simulates with noise :math:`\mathcal N(0,
\hat\sigma_d^2)` (``lax.scan`` over time, vectorised over paths, as ``LinearAR``).

Cost: per lag candidate and fold a Gram eigendecomposition ``O(n P min(n, P))`` and
``O(K P r D)`` for the ``K`` penalties' weights (``r = min(n, P)``); simulations
``O(F K H P D)``; the final fit ``O(n P^2 + P^3)`` per lag the guard tries, and per
candidate it tries ``O(P^2 D)`` for the weights and an eigenvalue problem (dense
``O((L_y D)^3)`` up to 256 states, else Arnoldi at ``O(L_y D^2)`` a product);
prediction ``O(S P^2 D + S H P D)`` (``P`` regressors, ``S`` paths).

References: Hoerl & Kennard (1970) for ridge regression; Ljung (1999), *System
Identification: Theory for the User*, for choosing a model structure by its
simulation error on validation data.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from rgp_zoo.core.config import IDENTITY_WHEN_SET, TrainConfig
from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.models._baseline_checks import (
    _check_int,
    _check_positive,
    _n_obs,
    _with_seed,
)
from rgp_zoo.models.base import (
    Architecture,
    ConfigError,
    FittedModel,
    IncompatibleDataError,
)
from rgp_zoo.models.linear_ar import _linear_rollout, linear_rollout_inputs
from rgp_zoo.models.ridge_algebra import (
    STABILITY_TOLERANCE,
    companion_matrix,
    ridge_path,
    spectral_radius,
)
from rgp_zoo.models.ridge_cv import (
    MIN_LOO_SEQUENCES,
    CVScores,
    cv_folds,
    score_candidates,
)
from rgp_zoo.models.ridge_selection import Selection, select_candidate

__all__ = [
    "MIN_LOO_SEQUENCES",
    "STABILITY_TOLERANCE",
    "RidgeAR",
    "RidgeARConfig",
    "companion_matrix",
    "ridge_path",
    "spectral_radius",
]

#: floor of the residual noise variance (a noise-free training set, e.g. the sine,
#: leaves none: the predictive still needs a proper density)
_MIN_NOISE_VAR = 1e-12




def _check_int_grid(name: str, value: Any, minimum: int) -> None:
    if not isinstance(value, tuple | list) or not value:
        raise ConfigError(
            f"{name} must be a non-empty tuple of integers, got {value!r}"
        )
    for v in value:
        _check_int(f"{name} entry", v, minimum)
    if len(set(value)) != len(value):
        raise ConfigError(f"{name} has repeated entries: {value!r}")


@dataclass(frozen=True, kw_only=True)
class RidgeARConfig:
    """Ridge AR/ARX, lags and penalty chosen by free-simulation CV.

    Attributes:
        lag_y_grid: candidate output lags ``L_y >= 1``, each ``<= cv_seed_length``.
        lag_u: the control lag ``L_u >= 0`` when ``lag_u_grid`` is ``None``;
            ``None`` = 1 when the training data has controls, 0 otherwise (as
            ``LinearAR``; resolved at fit, stored in ``extras["lag_u"]``).
        lag_u_grid: candidate control lags (``>= 0``) chosen by CV together with
            ``L_y`` (system identification); ignored (``L_u = 0``) on data without
            controls. Exclusive with ``lag_u``.
        lambda_min, lambda_max: ends of the log grid of ridge penalties (> 0).
        num_lambdas: grid points (``>= 1``; 1 needs ``lambda_min == lambda_max``).
        cv_seed_length: true frames seeding each CV simulation; use the preset's
            ``[protocol] seed_length``. Every candidate's history
            ``max(L_y, L_u − 1)`` must fit in it.
        cv_horizon: cap on simulated CV steps (``None``: to the end of each held-out
            sequence or validation part).
        validation_fraction: the held-back tail of each training sequence when
            there are fewer than :data:`MIN_LOO_SEQUENCES` of them, in (0, 1).
        per_output_lambda: also try one penalty per output: for each lag, output
            ``d`` takes the grid value minimising its own CV error (all outputs
            at a shared value), and that combination's coupled simulation is
            scored beside the shared-penalty candidates; the lowest CV score wins.
        weight_uncertainty: each sample path draws its weights from the Gaussian
            posterior (else every path uses the posterior mean; noise only).
        stability_guard: take the best-scoring candidate whose refit on all
            training sequences is stable (spectral radius ``<= 1 +``
            :data:`STABILITY_TOLERANCE`) instead of the best-scoring one. Off by
            default, so that the committed results of the presets without it keep
            their meaning; only set, it enters the configuration hash.
    """

    lag_y_grid: tuple[int, ...] = (2, 4, 8, 12, 16, 20)
    lag_u: int | None = None
    lag_u_grid: tuple[int, ...] | None = None
    lambda_min: float = 1e-3
    lambda_max: float = 1e5
    num_lambdas: int = 33
    cv_seed_length: int = 20
    cv_horizon: int | None = None
    validation_fraction: float = 0.25
    per_output_lambda: bool = False
    weight_uncertainty: bool = True
    stability_guard: bool = field(default=False, metadata={IDENTITY_WHEN_SET: True})

    def __post_init__(self) -> None:
        _check_int("RidgeARConfig.cv_seed_length", self.cv_seed_length, 1)
        _check_int_grid("RidgeARConfig.lag_y_grid", self.lag_y_grid, 1)
        too_long = [v for v in self.lag_y_grid if v > self.cv_seed_length]
        if too_long:
            raise ConfigError(
                f"RidgeARConfig.lag_y_grid has lags {too_long} longer than "
                f"cv_seed_length={self.cv_seed_length}: a seed window that short "
                "cannot start their simulation"
            )
        if self.lag_u is not None:
            _check_int("RidgeARConfig.lag_u", self.lag_u, 0)
            if self.lag_u_grid is not None:
                raise ConfigError(
                    "RidgeARConfig: give lag_u (fixed) or lag_u_grid (chosen by CV), "
                    f"not both; got lag_u={self.lag_u}, lag_u_grid={self.lag_u_grid}"
                )
        lag_us = (
            self.lag_u_grid if self.lag_u_grid is not None else (self.lag_u or 0,)
        )
        if self.lag_u_grid is not None:
            _check_int_grid("RidgeARConfig.lag_u_grid", self.lag_u_grid, 0)
        too_long = [v for v in lag_us if v - 1 > self.cv_seed_length]
        if too_long:
            raise ConfigError(
                f"RidgeARConfig control lags {too_long} need more than "
                f"cv_seed_length={self.cv_seed_length} frames of history"
            )
        _check_positive("RidgeARConfig.lambda_min", self.lambda_min)
        _check_positive("RidgeARConfig.lambda_max", self.lambda_max)
        if self.lambda_max < self.lambda_min:
            raise ConfigError(
                f"RidgeARConfig.lambda_max={self.lambda_max} < lambda_min="
                f"{self.lambda_min}"
            )
        _check_int("RidgeARConfig.num_lambdas", self.num_lambdas, 1)
        if self.num_lambdas == 1 and self.lambda_max != self.lambda_min:
            raise ConfigError(
                "RidgeARConfig.num_lambdas=1 needs lambda_min == lambda_max, got "
                f"{self.lambda_min} and {self.lambda_max}"
            )
        if self.cv_horizon is not None:
            _check_int("RidgeARConfig.cv_horizon", self.cv_horizon, 1)
        f = self.validation_fraction
        if isinstance(f, bool) or not isinstance(f, int | float) or not 0 < f < 1:
            raise ConfigError(
                f"RidgeARConfig.validation_fraction must be in (0, 1), got {f!r}"
            )
        for flag in ("per_output_lambda", "weight_uncertainty"):
            if not isinstance(getattr(self, flag), bool):
                raise ConfigError(
                    f"RidgeARConfig.{flag} must be a bool, got {getattr(self, flag)!r}"
                )

    @property
    def lambdas(self) -> np.ndarray:
        """The penalty grid ``(K,)``, log-spaced, ascending."""
        return np.geomspace(self.lambda_min, self.lambda_max, self.num_lambdas)


# ------------------------------------------------------------------ architecture


class RidgeAR(Architecture):
    """Ridge AR/ARX, bias unpenalised, lags and λ by free-simulation CV."""

    name: ClassVar[str] = "ridge_ar"
    description: ClassVar[str] = (
        "ridge AR/ARX, lags and penalty chosen by leave-one-sequence-out "
        "free-simulation CV; Bayesian-ridge predictive"
    )
    Config: ClassVar[type] = RidgeARConfig

    def tiny_config(self, data: SequenceBatch) -> RidgeARConfig:
        """Short lags and a 5-point penalty grid (seed windows of 10 frames)."""
        return RidgeARConfig(lag_y_grid=(1, 2, 4), num_lambdas=5, cv_seed_length=10)

    def check_data(self, data: SequenceBatch, config: RidgeARConfig) -> None:
        """Reject a fixed ``lag_u > 0`` on data without controls."""
        super().check_data(data, config)
        if config.lag_u and not data.has_control:
            raise IncompatibleDataError(
                f"RidgeARConfig.lag_u={config.lag_u} > 0 but the sequences "
                f"{list(data.names)[:3]} have no control input"
            )

    @staticmethod
    def candidate_lags(
        train: SequenceBatch, config: RidgeARConfig
    ) -> list[tuple[int, int]]:
        """The ``(L_y, L_u)`` pairs the CV compares, in table order."""
        if not train.has_control:
            lag_us: tuple[int, ...] = (0,)
        elif config.lag_u_grid is not None:
            lag_us = tuple(config.lag_u_grid)
        else:
            lag_us = (1 if config.lag_u is None else config.lag_u,)
        return [(ly, lu) for ly in config.lag_y_grid for lu in lag_us]

    def fit(
        self,
        train: SequenceBatch,
        config: RidgeARConfig,
        train_config: TrainConfig | None = None,
        *,
        seed: int = 0,
    ) -> FittedModel:
        """Choose lags and λ by CV and the stability guard, refit on ``train``.

        ``train_config`` and ``seed`` are unused (nothing is random). Stores in
        ``extras`` the chosen ``lag_y``, ``lag_u``, ``lambda (D,)`` (one value
        repeated unless ``per_output_lambda`` won), the model — ``w_mean (P+1,
        D)`` (bias last), ``noise_var (D,)``, ``dof (D,)``, and for the posterior
        the centred Gram's eigenvectors ``posterior_basis (P, P)`` and eigenvalues
        ``posterior_eig (P,)``, ``x_mean (P,)``, ``y_mean (D,)``, ``n_windows ()``
        — ``d_y``, ``d_u``, and the CV table: ``cv_lag_y (G,)``, ``cv_lag_u (G,)``,
        ``cv_lambda (K,)``, ``cv_score (G, K)`` (mean over held-out simulations),
        ``cv_sequence_score (G, J, K)`` (per held-out simulation),
        ``cv_validation_split ()`` (1: the ``N < 3`` validation split, 0:
        leave-one-out) and, with ``per_output_lambda``, ``cv_lambda_per_output
        (G, D)``, ``cv_score_per_output (G,)`` and ``cv_per_output_chosen ()``;
        the stability guard's ``spectral_radius ()`` of the chosen model and,
        for the ``R`` better-scoring candidates it rejected (best first),
        ``unstable_lag_y (R,)``, ``unstable_lag_u (R,)``, ``unstable_per_output
        (R,)``, ``unstable_lambda (R, D)``, ``unstable_radius (R,)`` and
        ``unstable_cv_score (R,)``.

        Raises:
            ~rgp_zoo.models.base.IncompatibleDataError: controls asked for but
                absent, or sequences too short for the CV's seed window.
            FloatingPointError: no candidate's CV simulation stayed finite with
                a stable refit (spectral radius within the tolerance).
        """
        start = time.perf_counter()
        self.check_data(train, config)
        folds, validation_split = cv_folds(
            train,
            seed_length=config.cv_seed_length,
            horizon=config.cv_horizon,
            validation_fraction=config.validation_fraction,
        )
        grid = self.candidate_lags(train, config)
        lambdas = config.lambdas
        cv = score_candidates(
            folds,
            grid,
            lambdas,
            (train.D_y, train.D_u),
            per_output=config.per_output_lambda,
        )
        choice = select_candidate(
            train, grid, lambdas, cv, stability_guard=config.stability_guard
        )
        extras = {
            **_posterior_extras(choice),
            **_selection_extras(choice, train, grid, lambdas, cv, validation_split),
        }
        return FittedModel(
            architecture=self.name,
            config=config,
            params={},
            n_obs=_n_obs(train),
            fit_seconds=time.perf_counter() - start,
            extras=extras,
        )

    def predict(
        self,
        fitted: FittedModel,
        sequence: Sequence,
        *,
        seed_length: int = 20,
        horizon: int | None = None,
        num_paths: int = 100,
        seed: int = 0,
    ) -> Prediction:
        """Sample paths: weights drawn once per path, then simulated with noise.

        The posterior draw uses the centred Gram ``X_cᵀX_c = V diag(e) Vᵀ``:
        ``w_d = μ_d + σ_d V (z / √(e + λ_d))``, the intercept ``c_d = ȳ_d + σ_d ξ/√n``
        (flat prior; independent of ``w`` because ``X_cᵀ1 = 0``) and ``b_d = c_d −
        x̄ᵀw_d``. Needs ``seed_length >= max(L_y, L_u − 1)`` of the chosen lags;
        with controls, the sequence's controls must cover ``seed_length +
        horizon``.
        """
        cfg: RidgeARConfig = fitted.config
        ex = fitted.extras
        lag_y, lag_u = int(ex["lag_y"]), int(ex["lag_u"])
        d_y, d_u = int(ex["d_y"]), int(ex["d_u"])
        h, u_windows, y_init = linear_rollout_inputs(
            self.name, sequence, lag_y=lag_y, lag_u=lag_u, d_y=d_y, d_u=d_u,
            seed_length=seed_length, horizon=horizon, num_paths=num_paths,
        )

        mu = jnp.asarray(ex["w_mean"])
        dtype = mu.dtype
        sigma = jnp.sqrt(jnp.asarray(ex["noise_var"], dtype=dtype))  # (D,)
        k_w, k_c, k_eps = jax.random.split(jax.random.PRNGKey(seed), 3)
        if cfg.weight_uncertainty:
            basis = jnp.asarray(ex["posterior_basis"], dtype=dtype)  # (P, P)
            p = basis.shape[0]
            scale = 1.0 / jnp.sqrt(
                jnp.asarray(ex["posterior_eig"], dtype=dtype)[:, None]
                + jnp.asarray(ex["lambda"], dtype=dtype)[None, :]
            )  # (P, D)
            z = jax.random.normal(k_w, (num_paths, p, d_y), dtype=dtype)
            w = mu[None, :-1] + sigma * jnp.einsum("pq,sqd->spd", basis, z * scale)
            xi = jax.random.normal(k_c, (num_paths, d_y), dtype=dtype)
            c = jnp.asarray(ex["y_mean"], dtype=dtype) + sigma * xi / jnp.sqrt(
                float(ex["n_windows"])
            )
            b = c - jnp.einsum("p,spd->sd", jnp.asarray(ex["x_mean"], dtype=dtype), w)
            w = jnp.concatenate([w, b[:, None]], axis=1)  # (S, P+1, D)
        else:
            w = jnp.broadcast_to(mu, (num_paths, *mu.shape))
        eps = jax.random.normal(k_eps, (h, num_paths, d_y), dtype=dtype)
        ys = _linear_rollout(
            w, jnp.broadcast_to(sigma, (num_paths, d_y)),
            jnp.asarray(y_init, dtype=dtype), jnp.asarray(u_windows, dtype=dtype),
            eps, include_bias=True,
        )
        forecast = np.asarray(ys).transpose(1, 0, 2)
        return Prediction(
            samples=_with_seed(sequence, seed_length, forecast),
            seed_length=seed_length,
            sequence_name=sequence.name,
        )


# ------------------------------------------------------------------ fit steps


def _posterior_extras(choice: Selection) -> dict[str, np.ndarray]:
    """The model and its Bayesian-ridge posterior (see :meth:`RidgeAR.fit`)."""
    x, y, w, b, basis = choice.x, choice.y, choice.w, choice.b, choice.basis
    mu = np.concatenate([w, b[None]], axis=0)  # (P+1, D)
    resid = y - x @ w - b
    n = x.shape[0]
    noise_var = np.maximum(
        np.sum(resid**2, axis=0) / np.maximum(n - choice.dof, 1.0), _MIN_NOISE_VAR
    )
    return {
        "w_mean": mu,
        "noise_var": noise_var,
        "dof": choice.dof,
        "posterior_basis": basis.m,
        "posterior_eig": basis.e,
        "x_mean": basis.x_mean,
        "y_mean": basis.y_mean,
        "n_windows": np.asarray(n),
    }


def _selection_extras(
    choice: Selection,
    train: SequenceBatch,
    grid: list[tuple[int, int]],
    lambdas: np.ndarray,
    cv: CVScores,
    validation_split: bool,
) -> dict[str, np.ndarray]:
    """The chosen lags and penalties, the CV table and the guard's record."""
    rejected = choice.rejected
    extras = {
        "lag_y": np.asarray(choice.lag_y),
        "lag_u": np.asarray(choice.lag_u),
        "lambda": np.array(choice.lam, dtype=float),
        "d_y": np.asarray(train.D_y),
        "d_u": np.asarray(train.D_u if choice.lag_u > 0 else 0),
        "cv_lag_y": np.asarray([ly for ly, _ in grid]),
        "cv_lag_u": np.asarray([lu for _, lu in grid]),
        "cv_lambda": lambdas,
        "cv_score": cv.score,
        "cv_sequence_score": cv.sequence_score,
        "cv_validation_split": np.asarray(int(validation_split)),
        "spectral_radius": np.asarray(choice.radius),
        "unstable_lag_y": np.asarray([r.lag_y for r in rejected], dtype=int),
        "unstable_lag_u": np.asarray([r.lag_u for r in rejected], dtype=int),
        "unstable_per_output": np.asarray([r.per_output for r in rejected], dtype=int),
        "unstable_lambda": np.asarray(
            [r.lam for r in rejected], dtype=float
        ).reshape(-1, train.D_y),
        "unstable_radius": np.asarray([r.radius for r in rejected], dtype=float),
        "unstable_cv_score": np.asarray([r.cv_score for r in rejected], dtype=float),
    }
    if cv.lambda_per_output is not None:
        extras["cv_lambda_per_output"] = cv.lambda_per_output
        extras["cv_score_per_output"] = cv.score_per_output
        extras["cv_per_output_chosen"] = np.asarray(int(choice.per_output))
    return extras
