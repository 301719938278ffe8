r"""Bayesian linear autoregression (``"linear_ar"``), a closed-form baseline.

Regresses on the GP-NARX lagged inputs
:math:`x_t = [\bar y_{t-1}, \bar u_t, 1]` (:mod:`rgp_zoo.data.windows`; the trailing
1 when ``include_bias``), independently per output ``d``:

.. math::

    y_{t,d} = x_t^\top w_d + \varepsilon_{t,d},\quad
    \varepsilon_{t,d}\sim\mathcal N(0,\sigma_d^2),\quad
    w_d\mid\sigma_d^2 \sim \mathcal N(0, \sigma_d^2\alpha^{-1} I),

with either ``noise="nig"``: :math:`\sigma_d^2\sim\mathrm{IG}(a_0, b_0)` (conjugate
Normal-Inverse-Gamma), or ``noise="fixed"``: :math:`\sigma_d = ` ``noise_std``.
``alpha`` is the ridge penalty relative to the noise, so the posterior mean is ridge
regression in both modes. Closed-form posterior with the shared precision
:math:`\Lambda = X^\top X + \alpha I`:
:math:`\mu = \Lambda^{-1}X^\top Y`, :math:`a_n = a_0 + N/2`,
:math:`b_{n,d} = b_0 + \tfrac12(\lVert Y_d - X\mu_d\rVert^2 + \alpha\lVert\mu_d
\rVert^2)`, :math:`w_d\mid\sigma_d^2 \sim \mathcal N(\mu_d, \sigma_d^2\Lambda^{-1})`.
The one-step predictive is Student-t with :math:`2a_n` degrees of freedom, location
:math:`x^\top\mu_d` and squared scale :math:`(b_{n,d}/a_n)(1 + x^\top\Lambda^{-1}x)`
(Gaussian with variance :math:`\sigma_d^2(1 + x^\top\Lambda^{-1}x)` for fixed noise).
The exact log evidence per observation is stored as the (one-entry) ELBO trace: for a
conjugate model the ELBO at the exact posterior *is* the log evidence.
With ``penalise_bias=False`` the bias has a flat prior (ridge with an unpenalised
intercept): :math:`\Lambda = X^\top X + \alpha\,\mathrm{diag}(1,\dots,1,0)`, the
penalty term of :math:`b_{n,d}` leaves the bias out, and integrating the bias out
costs one observation (:math:`a_n = a_0 + (N-1)/2`; the evidence is relative to the
improper prior, so it ranks ``alpha`` but is not a normalised density).
``alpha="evidence"`` maximises the log evidence summed over outputs over
:math:`\log\alpha` (type-II maximum likelihood; MacKay 1992): with
:math:`Z^\top Z = V\mathrm{diag}(e)V^\top` (``Z`` the penalised design) every term is
a sum over the eigenvalues, so a coarse log grid and a bounded 1-D refinement cost
one eigendecomposition. With ``noise="fixed"``, ``noise_std="evidence"`` profiles
each output's noise variance out: :math:`\sigma_d^2 = (\lVert Y_d - X\mu_d\rVert^2 +
\alpha\lVert\mu_d\rVert^2)/N` (:math:`N-1` with a flat bias). Sample paths:
each path draws :math:`(\sigma^2, W)` once from the posterior and free-simulates
with noise (``lax.scan`` over time, vectorised over paths). Cost:
``O(N P^2 + P^3)`` to fit (``P`` regressors), ``O(S H P D)`` to simulate.

Follows the :class:`~rgp_zoo.models.base.Architecture` contract and returns the
shared :class:`~rgp_zoo.core.prediction.Prediction`, so the same metrics score it
and the GP models.

References: MacKay (1992), *Bayesian interpolation*, for the evidence
maximisation.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import jax
import jax.numpy as jnp
import numpy as np
from scipy.special import gammaln

from rgp_zoo.core.config import IDENTITY_WHEN_SET, TrainConfig
from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.windows import first_target_index, lag_stack, narx_dataset
from rgp_zoo.models._baseline_checks import (
    _check_int,
    _check_output_dim,
    _check_positive,
    _control_or_error,
    _with_seed,
)
from rgp_zoo.models.base import (
    Architecture,
    ConfigError,
    FittedModel,
    IncompatibleDataError,
)
from rgp_zoo.models.rollout import check_seed_window

__all__ = ["EVIDENCE", "LinearAR", "LinearARConfig", "linear_rollout_inputs"]


#: the value of ``LinearARConfig.alpha`` / ``noise_std`` that asks for type-II ML
EVIDENCE = "evidence"
#: where the evidence maximisation looks for alpha: a coarse log grid over
#: [1e-6, 1e8] (4 points per decade), then a bounded 1-D refinement between the
#: best grid point's neighbours
_EVIDENCE_LOG10_GRID = (-6.0, 8.0, 57)  # (first, last, points)
#: noise-variance floor of ``noise_std="evidence"`` (a noise-free output would
#: give σ² = 0 and an infinite evidence)
_MIN_EVIDENCE_VAR = 1e-12


def _check_positive_or_evidence(name: str, value: Any) -> None:
    if isinstance(value, str):
        raise ConfigError(
            f"{name} must be a finite number > 0 or {EVIDENCE!r}, got {value!r}"
        )
    _check_positive(name, value)


@dataclass(frozen=True, kw_only=True)
class LinearARConfig:
    """Bayesian linear autoregression.

    Attributes:
        lag_y: output lags ``L_y >= 1``.
        lag_u: control lags ``L_u >= 0``; ``None`` = 1 when the training data has
            controls, 0 otherwise (resolved at fit, stored in ``extras["lag_u"]``).
        alpha: prior precision of the weights relative to the noise (ridge
            penalty), ``w | σ² ~ N(0, σ²/alpha I)``; > 0, or ``"evidence"``: the
            value maximising the closed-form log evidence summed over outputs
            (type-II maximum likelihood; stored in ``extras["alpha"]``).
        include_bias: append a constant regressor.
        penalise_bias: put the bias under the same prior as the weights (the
            original behaviour); ``False``: a flat prior on the bias (unpenalised,
            as ridge on centred data; needs ``include_bias``). The evidence is then
            relative to that improper prior (defined up to its constant, so it
            still ranks ``alpha`` and ``noise_std``).
        noise: ``"nig"`` (conjugate inverse-gamma prior on each output's noise
            variance, ``a0``, ``b0``) or ``"fixed"`` (``noise_std``).
        a0, b0: inverse-gamma shape and scale (> 0; ``"nig"`` only). The defaults
            are weak (prior mean of σ² undefined, mode ≈ 1e-3).
        noise_std: the fixed noise standard deviation (required for ``"fixed"``,
            must be ``None`` for ``"nig"``); ``"evidence"``: each output's noise
            variance maximising the evidence (jointly with ``alpha`` when that is
            ``"evidence"`` too).
    """

    lag_y: int = 2
    lag_u: int | None = None
    alpha: float | Literal["evidence"] = 1e-2
    include_bias: bool = True
    # added after results were committed: in the identity only when False
    penalise_bias: bool = field(default=True, metadata={IDENTITY_WHEN_SET: True})
    noise: Literal["nig", "fixed"] = "nig"
    a0: float = 1e-3
    b0: float = 1e-3
    noise_std: float | Literal["evidence"] | None = None

    def __post_init__(self) -> None:
        _check_int("LinearARConfig.lag_y", self.lag_y, 1)
        if self.lag_u is not None:
            _check_int("LinearARConfig.lag_u", self.lag_u, 0)
        if self.alpha != EVIDENCE:
            _check_positive_or_evidence("LinearARConfig.alpha", self.alpha)
        _check_positive("LinearARConfig.a0", self.a0)
        _check_positive("LinearARConfig.b0", self.b0)
        for flag in ("include_bias", "penalise_bias"):
            if not isinstance(getattr(self, flag), bool):
                raise ConfigError(
                    f"LinearARConfig.{flag} must be a bool, got {getattr(self, flag)!r}"
                )
        if not self.penalise_bias and not self.include_bias:
            raise ConfigError(
                "LinearARConfig.penalise_bias=False needs include_bias=True (there is "
                "no bias to leave unpenalised)"
            )
        if self.noise == "nig":
            if self.noise_std is not None:
                raise ConfigError(
                    "LinearARConfig.noise_std is only used with noise='fixed'; got "
                    f"noise_std={self.noise_std!r} with noise='nig'"
                )
        elif self.noise == "fixed":
            if self.noise_std is None:
                raise ConfigError(
                    "LinearARConfig noise='fixed' needs noise_std > 0 or 'evidence'"
                )
            if self.noise_std != EVIDENCE:
                _check_positive_or_evidence("LinearARConfig.noise_std", self.noise_std)
        else:
            raise ConfigError(
                f"LinearARConfig.noise must be 'nig' or 'fixed', got {self.noise!r}"
            )


def _add_bias(x: np.ndarray, include_bias: bool) -> np.ndarray:
    if not include_bias:
        return x
    return np.concatenate([x, np.ones((x.shape[0], 1), dtype=x.dtype)], axis=1)


def linear_rollout_inputs(
    name: str,
    sequence: Sequence,
    *,
    lag_y: int,
    lag_u: int,
    d_y: int,
    d_u: int,
    seed_length: int,
    horizon: int | None,
    num_paths: int,
) -> tuple[int, np.ndarray, np.ndarray]:
    """The checked seed window and the inputs of a linear free simulation.

    Returns:
        ``H``, the control windows ``(H, L_u·D_u)`` (width 0 without controls)
        and the output history ``(L_y, D_y)``, most recent first.

    Raises:
        ~rgp_zoo.models.base.IncompatibleDataError: another ``D_y`` or missing
            controls (and ``WindowError`` for a seed window shorter than the
            lags).
    """
    _check_output_dim(name, sequence, d_y)
    u = _control_or_error(name, sequence, d_u)
    h = check_seed_window(
        sequence, seed_length, horizon,
        min_seed=max(first_target_index(lag_y, lag_u), 1), num_paths=num_paths,
        uses_control=lag_u > 0,
    )
    t_index = np.arange(seed_length, seed_length + h)
    u_windows = lag_stack(u, lag_u, 0, t_index) if lag_u > 0 else np.zeros((h, 0))
    return h, u_windows, sequence.y[seed_length - lag_y : seed_length][::-1]


@functools.partial(jax.jit, static_argnames=("include_bias",))
def _linear_rollout(
    w: jax.Array,
    sigma: jax.Array,
    y_init: jax.Array,
    u_windows: jax.Array,
    eps: jax.Array,
    *,
    include_bias: bool,
) -> jax.Array:
    """Free-simulate S linear-AR paths.

    Args:
        w: per-path weights ``(S, P, D)``.
        sigma: per-path noise std ``(S, D)``.
        y_init: output history ``(L_y, D)``, most recent first.
        u_windows: control windows ``(H, L_u·D_u)`` (width 0 without controls).
        eps: standard-normal noise ``(H, S, D)``.
        include_bias: whether ``w`` has a trailing bias row.

    Returns:
        Paths ``(H, S, D)``.
    """
    n_paths = w.shape[0]
    hist0 = jnp.broadcast_to(y_init, (n_paths, *y_init.shape))  # (S, L_y, D)

    def step(hist: jax.Array, inputs: tuple[jax.Array, jax.Array]):
        u_win, e = inputs
        parts = [
            hist.reshape(n_paths, -1),
            jnp.broadcast_to(u_win, (n_paths, u_win.shape[0])),
        ]
        if include_bias:
            parts.append(jnp.ones((n_paths, 1), dtype=hist.dtype))
        x = jnp.concatenate(parts, axis=1)  # (S, P)
        y = jnp.einsum("sp,spd->sd", x, w) + sigma * e
        hist = jnp.concatenate([y[:, None], hist[:, :-1]], axis=1)
        return hist, y

    _, ys = jax.lax.scan(step, hist0, (u_windows, eps))
    return ys


@dataclass(frozen=True)
class _EvidenceTerms:
    """The log evidence of :class:`LinearAR` as a function of ``alpha``, cheaply.

    With ``Z`` the penalised design (``X`` with its bias column, or the centred
    ``X_c`` and ``Y_c`` when the bias is flat) and ``ZᵀZ = V diag(e) Vᵀ``, the terms
    of the evidence that depend on ``alpha`` are

    * ``log|Λ| = Σ_i log(e_i + alpha)`` (+ ``log n`` for a flat bias, constant),
    * ``quad_d = ‖y_d − Xμ_d‖² + alpha‖μ_d‖² = ‖Y_d‖² − Σ_i c_id² / (e_i + alpha)``
      with ``c = Vᵀ Zᵀ Y`` (the ridge identity ``yᵀ(I − Z(ZᵀZ + αI)⁻¹Zᵀ)y``),

    one eigendecomposition for every ``alpha`` (of the smaller Gram matrix: the
    missing ``p_w − r`` eigenvalues are 0).

    Attributes:
        e: eigenvalues ``(r,)``.
        c2: ``c² (r, D)``.
        yy: ``‖Y_d‖² (D,)``.
        p_w: penalised regressors.
        n_eff: observations less the flat bias's one.
    """

    e: np.ndarray
    c2: np.ndarray
    yy: np.ndarray
    p_w: int
    n_eff: int

    @classmethod
    def build(
        cls, x: np.ndarray, y: np.ndarray, config: LinearARConfig
    ) -> _EvidenceTerms:
        """From the design ``x (n, P)`` (bias column included) and ``y (n, D)``."""
        if config.include_bias and not config.penalise_bias:
            z, y = x[:, :-1] - x[:, :-1].mean(axis=0), y - y.mean(axis=0)
            n_eff = x.shape[0] - 1
        else:
            z, n_eff = x, x.shape[0]
        if z.shape[0] < z.shape[1]:
            e, u = np.linalg.eigh(z @ z.T)
            c2 = np.maximum(e, 0.0)[:, None] * (u.T @ y) ** 2
        else:
            e, v = np.linalg.eigh(z.T @ z)
            c2 = (v.T @ (z.T @ y)) ** 2
        return cls(np.maximum(e, 0.0), c2, np.sum(y**2, axis=0), z.shape[1], n_eff)

    def log_evidence(self, log_alpha: float, config: LinearARConfig) -> float:
        """Log evidence summed over outputs, up to a constant in ``alpha``."""
        alpha = math.exp(log_alpha)
        d = self.yy.shape[0]
        quad = np.maximum(self.yy - np.sum(self.c2 / (self.e[:, None] + alpha), 0), 0.0)
        logdet = np.sum(np.log(self.e + alpha)) + (
            self.p_w - self.e.shape[0]
        ) * log_alpha
        prior = 0.5 * d * (self.p_w * log_alpha - logdet)
        if config.noise == "nig":
            a_n = float(config.a0) + 0.5 * self.n_eff
            return float(prior - a_n * np.sum(np.log(float(config.b0) + 0.5 * quad)))
        if config.noise_std == EVIDENCE:  # σ_d² = quad_d / n_eff profiled out
            var = np.maximum(quad / self.n_eff, _MIN_EVIDENCE_VAR)
            return float(prior - 0.5 * self.n_eff * np.sum(np.log(var)))
        return float(prior - 0.5 * np.sum(quad) / float(config.noise_std) ** 2)


def _evidence_alpha(terms: _EvidenceTerms, config: LinearARConfig) -> float:
    """Type-II ML ``alpha``: the best of a coarse log grid, then a bounded refine.

    The log evidence is maximised over ``log alpha`` (a grid of
    :data:`_EVIDENCE_LOG10_GRID`, then :func:`scipy.optimize.minimize_scalar`
    between the best grid point's neighbours; the evidence can be multimodal in
    ``alpha``, which the grid guards against).
    """
    from scipy.optimize import minimize_scalar

    first, last, points = _EVIDENCE_LOG10_GRID
    grid = np.linspace(first, last, points) * math.log(10.0)
    values = np.asarray([terms.log_evidence(t, config) for t in grid])
    i = int(np.nanargmax(values))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, points - 1)]
    res = minimize_scalar(
        lambda t: -terms.log_evidence(t, config), bounds=(lo, hi), method="bounded",
        options={"xatol": 1e-8},
    )
    best = float(res.x) if -res.fun >= values[i] else float(grid[i])
    return math.exp(best)


def _noise_evidence(
    config: LinearARConfig,
    n_eff: int,
    d: int,
    quad: np.ndarray,
    logdet_ratio: float,
    extras: dict[str, np.ndarray],
) -> np.ndarray:
    """The log evidence per output ``(D,)`` under ``config.noise``.

    Adds the noise posterior to ``extras``: ``a_n``, ``b_n`` (``"nig"``) or
    ``noise_var`` (``"fixed"``). ``quad`` is the residual plus penalty sum of
    squares per output, ``logdet_ratio`` is ``P_w log α − log det Λ``.
    """
    if config.noise == "nig":
        a0, b0 = float(config.a0), float(config.b0)
        a_n = a0 + 0.5 * n_eff
        b_n = b0 + 0.5 * quad
        extras["a_n"] = np.asarray(a_n)
        extras["b_n"] = b_n
        log_ev = (
            -0.5 * n_eff * math.log(2 * math.pi) + 0.5 * logdet_ratio
            + a0 * math.log(b0) - a_n * np.log(b_n) + gammaln(a_n) - gammaln(a0)
        )
    else:
        if config.noise_std == EVIDENCE:
            var = np.maximum(quad / n_eff, _MIN_EVIDENCE_VAR)  # (D,)
        else:
            var = np.full(d, float(config.noise_std) ** 2)
        extras["noise_var"] = var
        log_ev = (
            -0.5 * n_eff * np.log(2 * math.pi * var) + 0.5 * logdet_ratio
            - 0.5 * quad / var
        )
    return log_ev


class LinearAR(Architecture):
    """Bayesian linear autoregression on the GP-NARX lagged inputs (closed form)."""

    name: ClassVar[str] = "linear_ar"
    description: ClassVar[str] = (
        "Bayesian linear autoregression on lagged outputs and controls (conjugate)"
    )
    Config: ClassVar[type] = LinearARConfig

    @staticmethod
    def resolved_lags(fitted: FittedModel) -> tuple[int, int]:
        """``(L_y, L_u)`` used by a fitted model (``L_u`` resolved from the data)."""
        return int(fitted.extras["lag_y"]), int(fitted.extras["lag_u"])

    def check_data(self, data: SequenceBatch, config: LinearARConfig) -> None:
        """Reject ``lag_u > 0`` on data without controls."""
        super().check_data(data, config)
        if config.lag_u and not data.has_control:
            raise IncompatibleDataError(
                f"LinearARConfig.lag_u={config.lag_u} > 0 but the sequences "
                f"{list(data.names)[:3]} have no control input"
            )

    def fit(
        self,
        train: SequenceBatch,
        config: LinearARConfig,
        train_config: TrainConfig | None = None,
        *,
        seed: int = 0,
    ) -> FittedModel:
        """Closed-form posterior (``train_config`` and ``seed`` are unused).

        Stores in ``extras``: ``w_mean (P, D)``, ``precision_chol (P, P)`` (lower
        Cholesky factor of Λ), ``alpha ()`` (the value used: the configured one or
        the evidence maximiser), ``a_n ()``, ``b_n (D,)`` (``"nig"``) or
        ``noise_var (D,)`` (``"fixed"``; per output with ``noise_std="evidence"``),
        and the resolved ``lag_y``, ``lag_u``, ``d_y``, ``d_u``. The ELBO trace
        holds the exact log evidence per observation (with ``penalise_bias=False``
        relative to the flat bias prior, see the module docstring).
        """
        start = time.perf_counter()
        self.check_data(train, config)
        lag_u = config.lag_u
        if lag_u is None:
            lag_u = 1 if train.has_control else 0
        x, y = narx_dataset(train, config.lag_y, lag_u)
        x = _add_bias(x.astype(np.float64), config.include_bias)
        y = y.astype(np.float64)
        n, p = x.shape
        d = y.shape[1]
        flat_bias = config.include_bias and not config.penalise_bias
        p_w, n_eff = p - int(flat_bias), n - int(flat_bias)
        penalty = np.eye(p)
        if flat_bias:
            penalty[-1, -1] = 0.0
        if config.alpha == EVIDENCE:
            alpha = _evidence_alpha(_EvidenceTerms.build(x, y, config), config)
        else:
            alpha = float(config.alpha)
        precision = x.T @ x + alpha * penalty
        chol = np.linalg.cholesky(precision)
        mu = np.linalg.solve(precision, x.T @ y)  # (P, D)
        quad = np.sum((y - x @ mu) ** 2, axis=0) + alpha * np.sum(
            mu[:p_w] ** 2, axis=0
        )
        logdet_ratio = p_w * math.log(alpha) - 2.0 * np.sum(np.log(np.diag(chol)))
        extras: dict[str, np.ndarray] = {
            "w_mean": mu,
            "precision_chol": chol,
            "alpha": np.asarray(alpha),
            "lag_y": np.asarray(config.lag_y),
            "lag_u": np.asarray(lag_u),
            "d_y": np.asarray(train.D_y),
            "d_u": np.asarray(train.D_u if lag_u > 0 else 0),
        }
        log_ev = _noise_evidence(config, n_eff, d, quad, logdet_ratio, extras)
        return FittedModel(
            architecture=self.name,
            config=config,
            params={},
            elbo_trace=np.asarray([float(np.sum(log_ev)) / (n * d)]),
            n_obs=n * d,
            fit_seconds=time.perf_counter() - start,
            extras=extras,
        )

    def one_step_predictive(
        self, fitted: FittedModel, x: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Closed-form one-step predictive at lagged inputs ``x``.

        Args:
            fitted: output of :meth:`fit`.
            x: lagged inputs ``(N, L_y·D_y + L_u·D_u)`` as built by
                :func:`~rgp_zoo.data.windows.narx_windows` with
                :meth:`resolved_lags` (no bias column).

        Returns:
            ``loc (N, D)``, ``scale (N, D)`` and degrees of freedom: Student-t with
            ``df = 2 a_n`` (``"nig"``), Gaussian (``df = inf``, scale = std) for
            fixed noise.
        """
        cfg: LinearARConfig = fitted.config
        xb = _add_bias(np.asarray(x, dtype=np.float64), cfg.include_bias)
        mu, chol = fitted.extras["w_mean"], fitted.extras["precision_chol"]
        if xb.shape[1] != mu.shape[0]:
            raise ValueError(
                f"x has {xb.shape[1] - int(cfg.include_bias)} regressors, the model "
                f"expects {mu.shape[0] - int(cfg.include_bias)}"
            )
        v = np.linalg.solve(chol, xb.T)  # L⁻¹ xᵀ, so xᵀΛ⁻¹x = ‖v‖²
        lever = 1.0 + np.sum(v**2, axis=0)  # (N,)
        loc = xb @ mu
        if cfg.noise == "nig":
            a_n, b_n = float(fitted.extras["a_n"]), fitted.extras["b_n"]
            scale = np.sqrt(lever[:, None] * (b_n / a_n)[None, :])
            return loc, scale, 2.0 * a_n
        var = fitted.extras["noise_var"]
        return loc, np.sqrt(lever[:, None] * var[None, :]), math.inf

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
        """Sample paths with weights and noise variance drawn once per path.

        Needs ``seed_length >= max(L_y, L_u − 1)``; with controls, the sequence's
        controls must cover ``seed_length + horizon`` steps.
        """
        cfg: LinearARConfig = fitted.config
        lag_y, lag_u = self.resolved_lags(fitted)
        d_y, d_u = int(fitted.extras["d_y"]), int(fitted.extras["d_u"])
        h, u_windows, y_init = linear_rollout_inputs(
            self.name, sequence, lag_y=lag_y, lag_u=lag_u, d_y=d_y, d_u=d_u,
            seed_length=seed_length, horizon=horizon, num_paths=num_paths,
        )

        mu = jnp.asarray(fitted.extras["w_mean"])
        chol = jnp.asarray(fitted.extras["precision_chol"])
        p = mu.shape[0]
        k_sig, k_w, k_eps = jax.random.split(jax.random.PRNGKey(seed), 3)
        if cfg.noise == "nig":
            a_n = float(fitted.extras["a_n"])
            g = jax.random.gamma(k_sig, a_n, (num_paths, d_y), dtype=mu.dtype)
            var = jnp.asarray(fitted.extras["b_n"], dtype=mu.dtype) / g  # σ² ~ IG
        else:
            var = jnp.broadcast_to(
                jnp.asarray(fitted.extras["noise_var"], dtype=mu.dtype),
                (num_paths, d_y),
            )
        sigma = jnp.sqrt(var)  # (S, D)
        z = jax.random.normal(k_w, (p, num_paths * d_y), dtype=mu.dtype)
        # Λ = L Lᵀ ⇒ L⁻ᵀ z ~ N(0, Λ⁻¹)
        dw = jax.scipy.linalg.solve_triangular(chol.T, z, lower=False)
        dw = dw.reshape(p, num_paths, d_y).transpose(1, 0, 2)  # (S, P, D)
        w = mu[None] + sigma[:, None, :] * dw
        eps = jax.random.normal(k_eps, (h, num_paths, d_y), dtype=mu.dtype)
        ys = _linear_rollout(
            w, sigma, jnp.asarray(y_init, dtype=mu.dtype),
            jnp.asarray(u_windows, dtype=mu.dtype), eps,
            include_bias=cfg.include_bias,
        )
        forecast = np.asarray(ys).transpose(1, 0, 2)
        return Prediction(
            samples=_with_seed(sequence, seed_length, forecast),
            seed_length=seed_length,
            sequence_name=sequence.name,
        )
