"""GP-NARX: the fully observed recurrent GP.

Generative process (per output dimension p = 1 … P, shared inputs):

.. math::

    x_t = [\\bar y_{t-1}, \\bar u_t] \\in \\mathbb R^{L_y D_y + L_u D_u},\\qquad
    f_p \\sim \\mathcal{GP}(0, k_p),\\qquad
    y_{t,p} = f_p(x_t) + \\varepsilon_{t,p},\\quad
    \\varepsilon_{t,p} \\sim \\mathcal N(0, \\sigma_p^2)
    \\;\\text{or}\\; \\sigma_p\\, t_{\\nu_p},

with ``f`` a multi-output sparse GP from :mod:`rgp_zoo.gp.layer` (M inducing
points, shared Z, one GP per output, optionally a shared ARD kernel). Training
pairs are the lagged windows of :mod:`rgp_zoo.data.windows`; minibatches of B
windows are scaled by ``N / B`` so the ELBO is an unbiased estimate of the
full-data bound (Hensman et al. 2013).

**Likelihood.** Gaussian by default (its expected log-likelihood in closed form);
``likelihood = "student_t"`` gives each output a Student-t noise of scale
``σ_p`` and learned degrees of freedom ``ν_p > 2``, its expectation under q(f)
by Gauss-Hermite quadrature (:mod:`rgp_zoo.gp.likelihoods`), and the free
simulations draw that heavier-tailed noise at every step: a model-side change
aimed at the under-covered intervals of long mocap forecasts (issue 24).

Sites: ``f/Z``, ``f/kernel/variance``, ``f/kernel/lengthscale``, ``f/u`` (latent),
``f/q_loc`` + family scale (guide), ``noise`` (σ², ``(P,)``), ``y`` (observed,
``(B, P)``; estimator ``sampled_u``) or the factor ``ell`` (``analytic``; always
for the Student-t likelihood), ``df`` (ν − 2, ``(P,)``; Student-t only).

Cost per step ``O(M·B·D_in + M² B + M³ + P·M·B)`` with shared kernel and Z, plus
``O(P·M³)`` for the analytic estimator's variance terms (summed over the batch
before they meet q(u), see :mod:`rgp_zoo.gp.conditional`).
References: Mattos et al. 2016 (RGP); Wang 2018 (thesis, ch. 3–4).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
from numpyro.distributions import Normal

from rgp_zoo.core.config import IDENTITY_WHEN_SET
from rgp_zoo.core.forecast_mode import run_forecast
from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.windows import narx_dataset
from rgp_zoo.gp.layer import (
    SparseGPConfig,
    default_lengthscale,
    init_inducing_inputs,
    sparse_gp_guide,
    sparse_gp_model,
)
from rgp_zoo.gp.likelihoods import (
    gaussian_expected_log_lik,
    noise_variance,
    student_t_df,
    student_t_expected_log_lik,
)
from rgp_zoo.gp.posterior import sparse_gp_posterior
from rgp_zoo.models.base import (
    ConfigError,
    FittedModel,
    IncompatibleDataError,
    SVIArchitecture,
)
from rgp_zoo.models.rollout import check_seed_window, control_windows, narx_rollout

__all__ = ["LIKELIHOODS", "Config", "GPNARX"]

LIKELIHOODS = ("gaussian", "student_t")


@dataclass(frozen=True, kw_only=True)
class Config:
    """GP-NARX configuration.

    Attributes:
        lag_y: output lags L_y (≥ 1).
        lag_u: control lags L_u (0: no control input).
        gp: the sparse-GP layer. GP-NARX's inputs are observed and its
            likelihood Gaussian, so its default estimator is ``"analytic"``
            (deterministic given the minibatch; at equal steps it reaches a far
            better ELBO than ``"sampled_u"`` for the same step time, see
            ``docs/performance.md``).
        init_noise: initial noise variance σ² per output (> 0, model units);
            with the Student-t likelihood σ² is the squared scale.
        min_noise: lower bound added to σ² (numerical floor, ≥ 0).
        likelihood: ``"gaussian"`` or ``"student_t"`` (learned ν per output).
        init_df: initial degrees of freedom ν (> 2; Student-t only).
    """

    lag_y: int = 20
    lag_u: int = 0
    gp: SparseGPConfig = field(
        default_factory=lambda: SparseGPConfig(estimator="analytic")
    )
    init_noise: float = 0.01
    min_noise: float = 1e-6
    likelihood: str = field(default="gaussian", metadata={IDENTITY_WHEN_SET: True})
    init_df: float = field(default=5.0, metadata={IDENTITY_WHEN_SET: True})

    def __post_init__(self) -> None:
        if self.likelihood not in LIKELIHOODS:
            raise ConfigError(f"GP-NARX likelihood must be one of {LIKELIHOODS}, "
                              f"got {self.likelihood!r}")
        if not (np.isfinite(self.init_df) and self.init_df > 2):
            raise ConfigError(f"init_df must be > 2 (finite noise variance), got "
                              f"{self.init_df}")
        if int(self.lag_y) < 1:
            raise ConfigError(f"GP-NARX needs lag_y >= 1, got {self.lag_y}")
        if int(self.lag_u) < 0:
            raise ConfigError(f"lag_u must be >= 0, got {self.lag_u}")
        if not (np.isfinite(self.init_noise) and self.init_noise > 0):
            raise ConfigError(f"init_noise must be a positive variance, got "
                              f"{self.init_noise}")
        if not (np.isfinite(self.min_noise) and self.min_noise >= 0):
            raise ConfigError(f"min_noise must be >= 0, got {self.min_noise}")
        if isinstance(self.gp, dict):
            object.__setattr__(self, "gp", SparseGPConfig(**self.gp))


class GPNARX(SVIArchitecture):
    """The fully observed RGP (GP-NARX) trained by minibatch SVI."""

    name = "gp_narx"
    description = "GP-NARX: y_t = f([y_{t-1..t-L_y}, u_{t..t-L_u+1}]) + noise, sparse GP f"
    Config = Config

    def tiny_config(self, data: SequenceBatch) -> Config:
        """Two lags, five inducing points."""
        return Config(lag_y=2, lag_u=2 if data.has_control else 0,
                      gp=SparseGPConfig(num_inducing=5, estimator="analytic"))

    def check_data(self, data: SequenceBatch, config: Config) -> None:
        """Controls are required iff ``lag_u > 0``."""
        if config.lag_u > 0 and not data.has_control:
            raise IncompatibleDataError(
                f"gp_narx with lag_u={config.lag_u} needs a control input, but the "
                f"sequences {list(data.names)[:3]} have none"
            )

    def training_data(self, train: SequenceBatch, config: Config) -> dict[str, np.ndarray]:
        """Lagged windows ``X (N, D_in)`` and targets ``Y (N, D_y)``."""
        X, Y = narx_dataset(train, config.lag_y, config.lag_u)
        return {"X": X, "Y": Y}

    def n_obs(self, data: dict[str, np.ndarray], config: Config) -> int:
        """N × D_y scalar targets."""
        return int(data["Y"].size)

    def init_params(
        self, data: dict[str, np.ndarray], config: Config, seed: int
    ) -> dict[str, np.ndarray]:
        """Z from a random subset of windows; ARD lengthscales from the data."""
        gp = config.gp
        X = data["X"]
        d_out = data["Y"].shape[1]
        Z = init_inducing_inputs(X, gp.num_inducing, seed)
        if not gp.share_inducing:
            Z = np.broadcast_to(Z, (d_out,) + Z.shape).copy()
        init = {"f/Z": Z}
        ls = (
            default_lengthscale(X) if gp.init_lengthscale is None
            else np.full(X.shape[1], gp.init_lengthscale)
        )
        if not gp.share_kernel:
            ls = np.broadcast_to(ls, (d_out, X.shape[1])).copy()
        if gp.hyperparameters == "point":
            init["f/kernel/lengthscale"] = ls
        else:
            init["f/kernel/lengthscale_loc"] = np.log(ls)
        return init

    def model(self, batch: dict[str, Any], *, config: Config, n_total: int) -> None:
        """NumPyro model over a minibatch of windows (see module docstring)."""
        X, Y = batch["X"], batch["Y"]
        B, P = Y.shape
        if config.likelihood == "student_t":
            self._student_t_model(X, Y, config=config, n_total=n_total)
            return
        with numpyro.handlers.scope(prefix="f"):
            # Σ_t var_t per output is all the Gaussian likelihood needs (the
            # analytic estimator then costs O(M²B + P·M³), not O(P·M²·B))
            f_mean, f_var_sum = sparse_gp_model(X, d_out=P, config=config.gp,
                                                summed_var=True)
        noise = noise_variance("noise", P, config.init_noise, config.min_noise)
        with numpyro.handlers.scale(scale=n_total / B):
            if config.gp.estimator == "analytic":
                # Σ_{t,p} E_q(f) log N(y|f,σ²) = Σ log N(y|μ,σ²) − Σ_p Σ_t v_tp / 2σ_p²
                ell = gaussian_expected_log_lik(Y.T, f_mean, 0.0, noise[:, None])
                numpyro.factor("ell", jnp.sum(ell) - 0.5 * jnp.sum(f_var_sum / noise))
            else:
                # p(f|u) is Gaussian: E_{f|u} log N(y|f,σ²) = log N(y|μ,σ²) − v/2σ²
                with numpyro.plate("windows", B, dim=-2), numpyro.plate(
                    "outputs", P, dim=-1
                ):
                    numpyro.sample("y", Normal(f_mean.T, jnp.sqrt(noise)), obs=Y)
                numpyro.factor("f_var_correction", -0.5 * jnp.sum(f_var_sum / noise))

    @staticmethod
    def _student_t_model(X: Any, Y: Any, *, config: Config, n_total: int) -> None:
        """Σ_{t,p} E_q(f) log St(y | f, σ_p, ν_p) by quadrature over per-point
        moments (of q(f), or of p(f | u) at the sampled u)."""
        B, P = Y.shape
        with numpyro.handlers.scope(prefix="f"):
            f_mean, f_var = sparse_gp_model(X, d_out=P, config=config.gp)
        scale2 = noise_variance("noise", P, config.init_noise, config.min_noise)
        df = student_t_df("df", P, config.init_df)
        ell = student_t_expected_log_lik(Y.T, f_mean, f_var, jnp.sqrt(scale2)[:, None],
                                         df[:, None])
        with numpyro.handlers.scale(scale=n_total / B):
            numpyro.factor("ell", jnp.sum(ell))

    def guide(self, batch: dict[str, Any], *, config: Config, n_total: int) -> None:
        """q(u) (and q of the hyperparameters when variational)."""
        X, Y = batch["X"], batch["Y"]
        with numpyro.handlers.scope(prefix="f"):
            sparse_gp_guide(d_in=X.shape[-1], d_out=Y.shape[-1], config=config.gp)

    def forecast(
        self, seed_y: jax.Array, u_win: jax.Array, *, config: Config, num_paths: int,
        key: jax.Array,
    ) -> None:
        """The model in forecast mode: free simulation as the site ``y_forecast``.

        Declares the fitted sites as :meth:`model` and :meth:`guide` do (the layer
        ``f``, ``noise``, ``df``); run it with the fit's values bound to them
        (:func:`~rgp_zoo.core.forecast_mode.run_forecast`). Each path draws
        ``u ~ q(u)`` once, then ``f | u`` and the noise per step.

        Args:
            seed_y: the last ``L_y`` true frames ``(L_y, P)``, oldest first.
            u_win: control windows of the forecast steps ``(H, L_u·D_u)``.
            config: the fit's configuration.
            num_paths: S.
            key: PRNG key of the draws.

        Records:
            ``y_forecast (S, H, P)``.
        """
        P = seed_y.shape[-1]
        with numpyro.handlers.scope(prefix="f"):
            post = sparse_gp_posterior(d_in=config.lag_y * P + u_win.shape[-1],
                                       d_out=P, config=config.gp)
        noise = noise_variance("noise", P, config.init_noise, config.min_noise)
        df = (student_t_df("df", P, config.init_df)
              if config.likelihood == "student_t" else None)
        k_alpha, k_roll = jax.random.split(key)
        alpha = post.sample_alpha(k_alpha, num_paths)
        numpyro.deterministic(
            "y_forecast", _simulate(post, alpha, noise, df, seed_y, u_win, k_roll))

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
        """Free simulation (:meth:`forecast`): u ~ q(u) once, then f | u per step.

        Approximation: given a path's ``u``, the values of ``f`` at different steps
        are drawn independently from ``p(f(x_t) | u)`` (their correlation given u is
        ignored, as in the PILCO/PR-SSM sampling literature); the uncertainty about
        f shared across steps is carried by u.
        """
        config: Config = fitted.config
        h = check_seed_window(sequence, seed_length, horizon, config.lag_y)
        if config.lag_u > 0 and not sequence.has_control:
            raise IncompatibleDataError(
                f"sequence {sequence.name!r} has no controls but the model uses "
                f"lag_u={config.lag_u}"
            )
        u_win = control_windows(sequence, config.lag_u, seed_length, h)
        P = sequence.D_y
        seed_y = jnp.asarray(sequence.y[seed_length - config.lag_y : seed_length])
        sim = run_forecast(self.forecast, fitted.params, seed_y, jnp.asarray(u_win),
                           config=config, num_paths=num_paths,
                           key=jax.random.PRNGKey(seed))["y_forecast"]
        seed_part = np.broadcast_to(sequence.y[:seed_length], (num_paths, seed_length, P))
        samples = np.concatenate([seed_part, np.asarray(sim)], axis=1)
        return Prediction(samples=samples, seed_length=seed_length,
                          sequence_name=sequence.name)


@jax.jit
def _simulate(post, alpha, noise, df, seed_y, u_win, key):  # noqa: ANN001, ANN202
    """Paths ``(S, H, P)``; ``df`` None: Gaussian noise of variance ``noise``,
    else Student-t noise of scale ``√noise`` and ``df`` degrees of freedom."""

    def step(x, k, t):  # noqa: ANN001, ANN202
        mean, var = post.f_given_u(x, alpha)
        if df is None:
            eps = jax.random.normal(k, mean.shape, dtype=mean.dtype)
            return mean + jnp.sqrt(var + noise) * eps
        k_f, k_e = jax.random.split(k)
        eps_f = jax.random.normal(k_f, mean.shape, dtype=mean.dtype)
        eps_y = jax.random.t(k_e, df, mean.shape, dtype=mean.dtype)
        return mean + jnp.sqrt(var) * eps_f + jnp.sqrt(noise) * eps_y

    return narx_rollout(step, seed_y, u_win, key, alpha.shape[0])
