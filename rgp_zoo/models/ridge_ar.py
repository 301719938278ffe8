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
spectral radius is recorded). The candidates are taken in order of CV score (ties as the plain argmin would break
them) and each is refitted on all training sequences; the first whose
:func:`companion_matrix` has spectral radius :math:`\rho \le 1 +`
:data:`STABILITY_TOLERANCE` (``1e-3``) is the model. The CV alone cannot see an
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
\,U^\top Y_c` (the primal Gram when there are more windows than regressors), and
the simulations of all (held-out sequence, :math:`\lambda`) candidates run as one
batched ``lax.scan`` (lags padded with zero weights to a few shared layouts, so a
grid compiles a few simulations). The chosen lags and penalties and the whole CV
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

import math
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from rgp_zoo.core.config import IDENTITY_WHEN_SET, TrainConfig
from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.errors import WindowError
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.windows import first_target_index, lag_stack, narx_windows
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

__all__ = [
    "MIN_LOO_SEQUENCES",
    "STABILITY_TOLERANCE",
    "RidgeAR",
    "RidgeARConfig",
    "companion_matrix",
    "ridge_path",
    "spectral_radius",
]

#: fewer training sequences than this: a validation split instead of leave-one-out
MIN_LOO_SEQUENCES = 3
#: floor of the residual noise variance (a noise-free training set, e.g. the sine,
#: leaves none: the predictive still needs a proper density)
_MIN_NOISE_VAR = 1e-12
#: models with at most this many weights (P·D) share one CV simulation layout
_SMALL_MODEL = 4096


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


# ------------------------------------------------------------------ closed form


@dataclass(frozen=True)
class _Basis:
    """What ridge needs for any penalty: ``W(λ) = M diag(1/(e+λ)) B``.

    Attributes:
        x_mean: ``x̄ (P,)``.
        y_mean: ``ȳ (D,)``.
        e: eigenvalues ``(r,)`` of the decomposed Gram matrix (``>= 0``).
        m: ``(P, r)``.
        b: ``(r, D)``.
    """

    x_mean: np.ndarray
    y_mean: np.ndarray
    e: np.ndarray
    m: np.ndarray
    b: np.ndarray

    def weights(self, lambdas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``W (K, P, D)``, ``b (K, D)``, ``ν (K, D)`` for penalties ``(K, D)``."""
        inv = 1.0 / (self.e[None, :, None] + lambdas[:, None, :])  # (K, r, D)
        w = np.matmul(self.m[None], inv * self.b[None])  # (K, P, D), BLAS
        bias = self.y_mean[None, :] - np.matmul(self.x_mean, w)
        dof = 1.0 + np.sum(self.e[None, :, None] * inv, axis=1)
        return w, bias, dof


def _ridge_basis(x: np.ndarray, y: np.ndarray, *, primal: bool = False) -> _Basis:
    """One eigendecomposition that gives the centred ridge solution for any λ.

    With ``X_c = X − x̄`` and ``Y_c = Y − ȳ``, decompose the smaller Gram matrix:
    for ``n <= P`` the kernel ``X_c X_cᵀ = U diag(e) Uᵀ`` (dual form, ``W(λ) =
    X_cᵀ U diag(1/(e+λ)) Uᵀ Y_c``), otherwise (or with ``primal``) ``X_cᵀ X_c =
    V diag(e) Vᵀ`` (``W(λ) = V diag(1/(e+λ)) Vᵀ X_cᵀ Y_c``). Neither divides by a
    singular value, so rank-deficient designs (constant channels, collinear lags)
    are exact for every ``λ > 0``.
    """
    x_mean, y_mean = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - x_mean, y - y_mean
    if xc.shape[0] <= xc.shape[1] and not primal:
        e, u = np.linalg.eigh(xc @ xc.T)
        m, b = xc.T @ u, u.T @ yc
    else:
        e, m = np.linalg.eigh(xc.T @ xc)
        b = m.T @ (xc.T @ yc)
    return _Basis(x_mean, y_mean, np.maximum(e, 0.0), m, b)


def _as_penalties(lambdas: np.ndarray, d: int) -> np.ndarray:
    lam = np.asarray(lambdas, dtype=float)
    return np.broadcast_to(lam[:, None], (lam.shape[0], d)) if lam.ndim == 1 else lam


def ridge_path(
    x: np.ndarray, y: np.ndarray, lambdas: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ridge weights with an unpenalised bias for every penalty, from one eigh.

    Centring removes the bias from the penalty: ``W(λ) = (X_cᵀX_c + λI)⁻¹X_cᵀY_c``
    (computed as in :func:`_ridge_basis`) and ``b(λ) = ȳ − x̄ᵀW(λ)`` minimise
    ``‖Y − XW − 1bᵀ‖² + λ‖W‖²`` (column ``d`` with its own ``λ_d`` when
    ``lambdas`` is ``(K, D)``).

    Args:
        x: regressors ``(n, P)`` (no bias column).
        y: targets ``(n, D)``.
        lambdas: penalties ``(K,)`` shared by the outputs, or ``(K, D)``; > 0.

    Returns:
        ``W (K, P, D)``, ``b (K, D)`` and the effective degrees of freedom
        ``ν (K, D) = 1 + Σ e/(e + λ)`` (trace of the hat matrix, bias included).
    """
    return _ridge_basis(x, y).weights(_as_penalties(lambdas, y.shape[1]))


# ------------------------------------------------------------------ stability

#: a chosen model's companion matrix may have spectral radius up to 1 + this: a
#: sine (or a walking cycle) needs roots on the unit circle, which a fit puts a
#: hair either side; a mode of radius 1.001 grows at most e-fold in 1000 steps
STABILITY_TOLERANCE = 1e-3
#: companion matrices up to this size get a dense eigendecomposition; larger ones
#: (20 lags of 62 channels: 1240) the few largest eigenvalues by Arnoldi
_DENSE_EIG = 256


def companion_matrix(w: np.ndarray, lag_y: int, d_y: int) -> np.ndarray:
    r"""The companion matrix of the autoregressive part of a linear AR/ARX model.

    The outputs follow ``y_t = Σ_l A_lᵀ y_{t−l} + (control and bias terms)`` with
    ``A_l = w[(l−1)·D_y : l·D_y]``; in the state ``s_t = [y_t, y_{t−1}, …,
    y_{t−L_y+1}]`` that is ``s_t = C s_{t−1} + …`` with

    .. math::

        C = \begin{bmatrix} A_1^\top & A_2^\top & \cdots & A_{L_y}^\top\\
        I & & & 0\\ & \ddots & & \vdots\\ & & I & 0\end{bmatrix}.

    The free simulation is bounded for bounded controls iff every eigenvalue of
    ``C`` lies inside the unit circle.

    Args:
        w: weights ``(P, D_y)`` with the output lags first, most recent first, as
            :func:`~rgp_zoo.data.windows.narx_windows` lays them out (the control
            rows and a bias row after them, if any, are ignored).
        lag_y: ``L_y >= 1``.
        d_y: ``D_y``.

    Returns:
        ``C (L_y·D_y, L_y·D_y)``.
    """
    n = lag_y * d_y
    c = np.zeros((n, n), dtype=np.result_type(w, np.float64))
    c[:d_y] = np.asarray(w)[:n].T
    c[d_y:, : n - d_y] = np.eye(n - d_y)
    return c


def spectral_radius(w: np.ndarray, lag_y: int, d_y: int) -> float:
    """Largest eigenvalue modulus of :func:`companion_matrix` ``(w, lag_y, d_y)``.

    Dense (``numpy.linalg.eigvals``) up to :data:`_DENSE_EIG` states; above, the
    six largest-modulus eigenvalues by implicitly restarted Arnoldi (ARPACK,
    ``scipy.sparse.linalg.eigs``) on the companion map ``s ↦ [Wᵀs, s_{:−D}]``,
    ``O(L_y D_y²)`` per product instead of ``O((L_y D_y)³)`` (a 1240-state
    eigendecomposition is seconds, the Arnoldi a fraction of one), with a fixed
    start vector (deterministic) and the dense solve if it does not converge.

    Args:
        w: weights ``(P, D_y)`` as for :func:`companion_matrix`.
        lag_y: ``L_y >= 1``.
        d_y: ``D_y``.

    Returns:
        ``max |eig(C)|``.
    """
    n = lag_y * d_y
    if n <= _DENSE_EIG:
        return float(np.max(np.abs(np.linalg.eigvals(companion_matrix(w, lag_y, d_y)))))
    from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigs

    a = np.asarray(w, dtype=np.float64)[:n]  # (n, D)

    def step(s: np.ndarray) -> np.ndarray:
        s = s.reshape(n)
        return np.concatenate([a.T @ s, s[: n - d_y]])

    v0 = np.random.default_rng(0).standard_normal(n)
    try:
        vals = eigs(
            LinearOperator((n, n), matvec=step, dtype=np.float64),
            k=6,
            which="LM",
            ncv=min(n - 1, 64),
            tol=1e-10,
            v0=v0,
            maxiter=50 * n,
            return_eigenvectors=False,
        )
    except ArpackNoConvergence:
        vals = np.linalg.eigvals(companion_matrix(w, lag_y, d_y))
    return float(np.max(np.abs(vals)))


#: candidates simulated together by :func:`_mean_rollouts` (their weights, ~0.6 MB
#: each for 20 lags of 62 channels, stay in cache for all steps; faster than
#: streaming every candidate's weights through each step: ``docs/performance.md``,
#: *Measurements behind the code*)
_CHUNK = 4


def _simulate(
    w: jax.Array, b: jax.Array, y_init: jax.Array, u_windows: jax.Array
) -> jax.Array:
    """Noise-free simulation of B candidates, each with its own history.

    Args:
        w: weights ``(B, P, D)`` (``P = L_y·D + Q``).
        b: biases ``(B, D)``.
        y_init: output histories ``(B, L_y, D)``, most recent first.
        u_windows: control windows ``(B, H, Q)`` (``Q = L_u·D_u``, may be 0).

    Returns:
        Mean paths ``(B, H, D)``.
    """
    n = w.shape[0]

    def step(hist: jax.Array, u_win: jax.Array) -> tuple[jax.Array, jax.Array]:
        x = jnp.concatenate([hist.reshape(n, -1), u_win], axis=1)  # (B, P)
        y = jnp.einsum("bp,bpd->bd", x, w) + b
        return jnp.concatenate([y[:, None], hist[:, :-1]], axis=1), y

    _, ys = jax.lax.scan(step, y_init, jnp.swapaxes(u_windows, 0, 1))
    return jnp.swapaxes(ys, 0, 1)


@jax.jit
def _mean_rollouts(
    w: jax.Array, b: jax.Array, y_init: jax.Array, u_windows: jax.Array
) -> jax.Array:
    """:func:`_simulate` in chunks of :data:`_CHUNK` candidates (B a multiple)."""
    n = w.shape[0] // _CHUNK

    def chunks(z: jax.Array) -> jax.Array:
        return z.reshape(n, _CHUNK, *z.shape[1:])

    out = jax.lax.map(
        lambda args: _simulate(*args), tuple(map(chunks, (w, b, y_init, u_windows)))
    )
    return out.reshape(-1, *out.shape[2:])


@dataclass(frozen=True)
class _HeldOut:
    """One CV simulation: ``sequence`` simulated from step ``start`` for ``horizon``."""

    sequence: Sequence
    start: int
    horizon: int


@dataclass(frozen=True)
class _Fold:
    """Sequences to fit on and the simulations that score the fit."""

    train: tuple[Sequence, ...]
    held_out: tuple[_HeldOut, ...]


def _cv_folds(train: SequenceBatch, config: RidgeARConfig) -> tuple[list[_Fold], bool]:
    """Leave-one-sequence-out folds, or one validation split for ``N < 3``.

    Returns:
        The folds and whether it is the validation split.

    Raises:
        ~rgp_zoo.models.base.IncompatibleDataError: a sequence too short to seed
            and score.
    """
    seed = config.cv_seed_length

    def horizon(steps: int) -> int:
        return steps if config.cv_horizon is None else min(steps, config.cv_horizon)

    seqs = list(train)
    if len(seqs) >= MIN_LOO_SEQUENCES:
        for s in seqs:
            if s.T <= seed:
                raise IncompatibleDataError(
                    f"ridge_ar's leave-one-out CV seeds each held-out sequence with "
                    f"cv_seed_length={seed} frames; sequence {s.name!r} has only "
                    f"T={s.T}"
                )
        folds = [
            _Fold(
                tuple(seqs[:i] + seqs[i + 1 :]),
                (_HeldOut(s, seed, horizon(s.T - seed)),),
            )
            for i, s in enumerate(seqs)
        ]
        return folds, False
    fits, held = [], []
    for s in seqs:
        n_val = max(1, round(config.validation_fraction * s.T))
        start = s.T - n_val
        if start < seed + 1:
            raise IncompatibleDataError(
                f"ridge_ar's validation split holds back the last {n_val} of "
                f"sequence {s.name!r}'s T={s.T} steps, leaving {start} before it: "
                f"fewer than cv_seed_length + 1 = {seed + 1} to seed and fit"
            )
        fits.append(s.slice(0, start))
        held.append(_HeldOut(s, start, horizon(n_val)))
    return [_Fold(tuple(fits), tuple(held))], True


def _windows(seqs: tuple[Sequence, ...], lag_y: int, lag_u: int):  # noqa: ANN202
    """Stacked :func:`narx_windows`, skipping sequences too short for the lags."""
    parts = [
        narx_windows(s, lag_y, lag_u)
        for s in seqs
        if first_target_index(lag_y, lag_u) < s.T
    ]
    if not parts:
        raise WindowError(
            f"no training sequence is long enough for lags L_y={lag_y}, L_u={lag_u}"
        )
    xs, ys = zip(*parts, strict=True)
    return (
        np.concatenate(xs).astype(np.float64),
        np.concatenate(ys).astype(np.float64),
    )


def _simulation_inputs(h: _HeldOut, lag_y: int, lag_u: int, h_max: int):  # noqa: ANN202
    """History ``(L_y, D)``, control windows ``(h_max, Q)`` (zero-padded), truth."""
    s = h.sequence
    y_init = s.y[h.start - lag_y : h.start][::-1]
    if lag_u > 0:
        t_index = np.arange(h.start, h.start + h.horizon)
        u_win = lag_stack(np.asarray(s.u), lag_u, 0, t_index)
    else:
        u_win = np.zeros((h.horizon, 0))
    u_win = np.pad(u_win, ((0, h_max - h.horizon), (0, 0)))
    return y_init, u_win, s.y[h.start : h.start + h.horizon]


def _pad_lags(
    w: np.ndarray, lags: tuple[int, int], padded: tuple[int, int], dims: tuple[int, int]
) -> np.ndarray:
    """Weights ``(…, P, D)`` of lags ``(L_y, L_u)`` laid out for larger lags.

    Zero rows for the extra lags: the same model, in a shape shared by the grid.
    """
    (ly, lu), (ly_pad, lu_pad), (d_y, d_u) = lags, padded, dims
    if (ly, lu) == (ly_pad, lu_pad):
        return w
    lead, d = w.shape[:-2], w.shape[-1]
    return np.concatenate(
        [
            w[..., : ly * d_y, :],
            np.zeros((*lead, (ly_pad - ly) * d_y, d)),
            w[..., ly * d_y :, :],
            np.zeros((*lead, (lu_pad - lu) * d_u, d)),
        ],
        axis=-2,
    )


def _simulated_lags(
    lags: tuple[int, int], largest: tuple[int, int], dims: tuple[int, int]
) -> tuple[int, int]:
    """The lags a candidate's CV simulation is laid out for (:func:`_pad_lags`).

    Each distinct layout compiles its own simulation (~0.3 s). A small model
    (at most :data:`_SMALL_MODEL` weights at the largest lags) is simulated at the
    largest lags, one layout for the whole grid; a larger one at the next multiple
    of 4 of each lag (capped by the largest), so that a grid of 20 lags of 62
    channels compiles 5 simulations instead of 20 for ~14 % more arithmetic.
    """
    (d_y, d_u) = dims
    if (largest[0] * d_y + largest[1] * d_u) * d_y <= _SMALL_MODEL:
        return largest

    def bucket(lag: int, top: int) -> int:
        return max(lag, min(-(-lag // 4) * 4, top))

    return bucket(lags[0], largest[0]), bucket(lags[1], largest[1])


def _cv_errors(
    folds: list[_Fold],
    candidates: list[tuple[np.ndarray, np.ndarray]],
    lag_y: int,
    lag_u: int,
) -> np.ndarray:
    """Free-simulation MSE per output ``(J, K, D)`` of every held-out simulation.

    Args:
        folds: the CV folds.
        candidates: per fold, K models' weights ``(K, P, D)`` and biases ``(K, D)``
            (fitted on the fold's training part), laid out for these lags.
        lag_y: the output lags of the weights' layout.
        lag_u: the control lags of the weights' layout.

    Returns:
        Squared error averaged over each simulation's steps; ``+inf`` where the
        output's simulated values are not all finite.
    """
    k = candidates[0][0].shape[0]
    h_max = max(h.horizon for f in folds for h in f.held_out)
    ws, bs, inits, us, truths = [], [], [], [], []
    for fold, (w, b) in zip(folds, candidates, strict=True):
        for h in fold.held_out:
            y_init, u_win, truth = _simulation_inputs(h, lag_y, lag_u, h_max)
            ws.append(w)
            bs.append(b)
            inits.append(np.broadcast_to(y_init, (k, *y_init.shape)))
            us.append(np.broadcast_to(u_win, (k, *u_win.shape)))
            truths.append(truth)
    arrays = [np.concatenate(z) for z in (ws, bs, inits, us)]
    n = arrays[0].shape[0]
    pad = -n % _CHUNK  # repeat the last candidate to fill the last chunk
    arrays = [np.concatenate([z, np.repeat(z[-1:], pad, axis=0)]) for z in arrays]
    paths = np.asarray(_mean_rollouts(*(jnp.asarray(z) for z in arrays)))
    paths = paths[:n].reshape(len(truths), k, h_max, -1)
    errors = np.empty((len(truths), k, paths.shape[-1]))
    with np.errstate(all="ignore"):
        for j, truth in enumerate(truths):
            err = np.mean((paths[j, :, : truth.shape[0]] - truth[None]) ** 2, axis=1)
            errors[j] = np.where(np.isfinite(err), err, np.inf)
    return errors


def _ranked_candidates(score: np.ndarray, po_score: np.ndarray | None) -> np.ndarray:
    """Candidate indices by CV score, best first (the order the guard tries them).

    Index ``i < G·K`` is the shared-penalty candidate ``divmod(i, K)`` of ``score
    (G, K)``; ``G·K + g`` the per-output combination of lag ``g`` (``po_score
    (G,)``). The sort is stable, so ties keep that order: the first candidate is
    the shared argmin unless a per-output score is strictly lower, the choice
    without the guard.
    """
    keys = score.ravel()
    if po_score is not None:
        keys = np.concatenate([keys, po_score])
    return np.argsort(keys, kind="stable")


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
        folds, validation_split = _cv_folds(train, config)
        d, d_u = train.D_y, train.D_u
        grid = self.candidate_lags(train, config)
        largest = (max(ly for ly, _ in grid), max(lu for _, lu in grid))
        lambdas = config.lambdas
        shared = _as_penalties(lambdas, d)
        table, po_lambda, po_candidates = [], [], [[] for _ in folds]
        for ly, lu in grid:
            bases = [_ridge_basis(*_windows(f.train, ly, lu)) for f in folds]
            sim = _simulated_lags((ly, lu), largest, (d, d_u))
            candidates = [
                (_pad_lags(w, (ly, lu), sim, (d, d_u)), b)
                for w, b, _ in (basis.weights(shared) for basis in bases)
            ]
            err = _cv_errors(folds, candidates, *sim)  # (J, K, D)
            table.append(err.mean(axis=2))
            if config.per_output_lambda:
                # each output's best penalty with the others at the same one; the
                # coupled simulation of that combination is what is scored
                lam_d = lambdas[np.argmin(err.mean(axis=0), axis=0)]  # (D,)
                po_lambda.append(lam_d)
                for i, basis in enumerate(bases):
                    w, b, _ = basis.weights(lam_d[None])
                    po_candidates[i].append(
                        (_pad_lags(w, (ly, lu), largest, (d, d_u)), b)
                    )
        table = np.stack(table)  # (G, J, K)
        score = table.mean(axis=1)  # (G, K); +inf where a held-out one diverged
        po_score = None
        if config.per_output_lambda:
            # one simulation batch for every lag's combination (padded lags)
            stacked = [
                (np.concatenate([w for w, _ in c]), np.concatenate([b for _, b in c]))
                for c in po_candidates
            ]
            po_table = _cv_errors(folds, stacked, *largest).mean(axis=2)  # (J, G)
            po_score = po_table.mean(axis=0)  # (G,)

        # the stability guard: best CV score first, the first whose refit is stable
        n_shared = score.size
        rejected: list[tuple[int, int, float, float]] = []  # (g, k, ρ, CV score)
        chosen, cache = None, None
        for i in _ranked_candidates(score, po_score):
            g, k = divmod(i, lambdas.size) if i < n_shared else (i - n_shared, -1)
            best = float(score[g, k] if k >= 0 else po_score[g])
            if not math.isfinite(best):
                break
            lag_y, lag_u = grid[g]
            if cache is None or cache[0] != g:
                cache = None  # the previous lag's windows and basis are freed first
                x, y = _windows(tuple(train), lag_y, lag_u)
                basis = _ridge_basis(x, y, primal=True)  # the posterior needs all V
                cache = (g, x, y, basis)
            _, x, y, basis = cache
            lam = shared[k] if k >= 0 else po_lambda[g]
            w, b, dof = basis.weights(np.asarray(lam)[None])
            radius = spectral_radius(w[0], lag_y, d)
            if not config.stability_guard or radius <= 1.0 + STABILITY_TOLERANCE:
                chosen = (g, k, lam, radius)
                break
            rejected.append((g, k, radius, best))
        if chosen is None:
            stable = (
                f" and stable (spectral radius <= 1 + {STABILITY_TOLERANCE:g}) when "
                f"refitted on all training sequences ({len(rejected)} unstable)"
                if config.stability_guard
                else ""
            )
            raise FloatingPointError(
                f"ridge_ar: no (lag, λ) candidate is finite in its CV simulation"
                f"{stable}; lags {grid}, λ in [{lambdas[0]:g}, {lambdas[-1]:g}]"
            )
        g, k, lam, radius = chosen
        per_output_chosen = k < 0
        lag_y, lag_u = grid[g]

        mu = np.concatenate([w[0], b[0][None]], axis=0)  # (P+1, D)
        resid = y - x @ w[0] - b[0]
        n = x.shape[0]
        noise_var = np.maximum(
            np.sum(resid**2, axis=0) / np.maximum(n - dof[0], 1.0), _MIN_NOISE_VAR
        )
        extras = {
            "w_mean": mu,
            "noise_var": noise_var,
            "dof": dof[0],
            "posterior_basis": basis.m,
            "posterior_eig": basis.e,
            "x_mean": basis.x_mean,
            "y_mean": basis.y_mean,
            "n_windows": np.asarray(n),
            "lag_y": np.asarray(lag_y),
            "lag_u": np.asarray(lag_u),
            "lambda": np.array(lam, dtype=float),
            "d_y": np.asarray(d),
            "d_u": np.asarray(d_u if lag_u > 0 else 0),
            "cv_lag_y": np.asarray([ly for ly, _ in grid]),
            "cv_lag_u": np.asarray([lu for _, lu in grid]),
            "cv_lambda": lambdas,
            "cv_score": score,
            "cv_sequence_score": table,
            "cv_validation_split": np.asarray(int(validation_split)),
            "spectral_radius": np.asarray(radius),
            "unstable_lag_y": np.asarray([grid[r[0]][0] for r in rejected], dtype=int),
            "unstable_lag_u": np.asarray([grid[r[0]][1] for r in rejected], dtype=int),
            "unstable_per_output": np.asarray([r[1] < 0 for r in rejected], dtype=int),
            "unstable_lambda": np.asarray(
                [shared[r[1]] if r[1] >= 0 else po_lambda[r[0]] for r in rejected],
                dtype=float,
            ).reshape(-1, d),
            "unstable_radius": np.asarray([r[2] for r in rejected], dtype=float),
            "unstable_cv_score": np.asarray([r[3] for r in rejected], dtype=float),
        }
        if config.per_output_lambda:
            extras["cv_lambda_per_output"] = np.stack(po_lambda)
            extras["cv_score_per_output"] = po_score
            extras["cv_per_output_chosen"] = np.asarray(int(per_output_chosen))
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
