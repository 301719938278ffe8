r"""GP-SSM: the probabilistic recurrent state-space model (PR-SSM, Doerr et al. 2018).

Generative process, latent state ``x_t ∈ R^{D_x}``, outputs ``y_t ∈ R^{D_y}``
(``D_x ≥ D_y``), optional control ``u_t``:

.. math::

    x_0 \sim \mathcal N(0, s_0^2 I),\qquad
    x_{t+1} = x_t + f([x_t, u_t]) + \varepsilon^x_t,\quad
    \varepsilon^x_t \sim \mathcal N(0, \operatorname{diag}\sigma_x^2),\qquad
    y_t = C x_t + \varepsilon^y_t,\quad C = [I_{D_y}\ 0],

with ``f`` a ``D_x``-output sparse GP of the shared core (:mod:`rgp_zoo.gp.layer`)
and ``C`` fixed, as PR-SSM chose, so the first ``D_y`` states are the outputs'
noise-free values and the rest are free.

Inference as PR-SSM: ``q(x_0, u, x_{1:T}) = q(x_0 | y_{0:W}, u_{0:W})\, q(u)\,
p(x_{1:T} | x_0, u)``. The initial state comes from an amortised window encoder
(:mod:`rgp_zoo.models.recognition`) over the first ``W`` frames of the
subsequence, its mean a correction to ``C⁺ y_0 = [y_0, 0]``; the trajectory is
drawn from the model's *own* transition given the inducing outputs — no
mean-field factorisation over states — so its log-ratio cancels and

.. math::

    \mathcal L = \mathbb E_q\Big[\sum_t \log \mathcal N(y_t \mid C x_t, \sigma_y^2)\Big]
      - \mathrm{KL}[q(u)\,\|\,p(u)] - \mathrm{KL}[q(x_0)\,\|\,p(x_0)].

The draw: one ``u ~ q(u)`` per particle, then per step
``x_{t+1} = x_t + μ_{f|u}(x_t) + (v_{f|u}(x_t) + σ_x²)^{1/2} ε_t`` with ``f`` drawn
from ``p(f(x_t) | u)`` independently per step given u (PR-SSM's approximation;
PR-SSM draws ``f_t`` from the marginal ``q(f_t | x_t)``, here each trajectory
follows one function as in prediction). The noises ``ε`` are the latent site
``x_noise`` with ``q(ε) = p(ε) = N(0, I)``, which makes "the trajectory is drawn
from the prior transition" explicit: its KL is exactly 0.

Subsequences: tiles of ``T_sub`` steps (``subsequence_length``; PR-SSM: 10 per
minibatch, of length 50), the last zero-padded and masked; each tile gets its own
initial state. Per-subsequence terms are scaled by ``N_sub / B``.

Sites and ELBO terms (``TraceMeanField_ELBO(sum_sites=False)``): ``y`` (observed,
the expected log-likelihood), ``f/u`` (``−KL`` of u, closed form), ``x0`` (``−KL``
of the initial state, closed form), ``x_noise`` (0); params ``noise_x``
``(D_x,)``, ``noise_y`` ``(D_y,)``, ``f/Z``, ``f/kernel/*``, ``f/q_*`` and the
encoder ``x0_encoder$params``.

The transition has to be evaluated inside the time recursion, so the model
declares the layer's sites once through ``sparse_gp_model`` (traced at the initial
inputs) and rolls out with the layer's prediction cache
(:func:`~rgp_zoo.gp.posterior.layer_posterior`, ``f_given_u``) — the same code path
as :meth:`GPSSM.predict`.

Cost per SVI step ``O(M³ + T_sub · B · D_x · M)`` with shared kernel and Z, plus
``O(T_sub)`` sequential scan steps. References: Doerr et al. 2018 (PR-SSM);
Frigola et al. 2014; Ialongo et al. 2019 (the "kink" benchmark).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
from numpyro import handlers
from numpyro.distributions import Normal

from rgp_zoo.core.forecast_mode import run_forecast
from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.subsequences import (
    overlap_weight,
    subsequences,
    weighted_observations,
)
from rgp_zoo.gp.layer import SparseGPConfig, q_u, sparse_gp_guide, sparse_gp_model
from rgp_zoo.gp.likelihoods import noise_variance
from rgp_zoo.gp.posterior import (
    GPLayerPosterior,
    layer_posterior,
    sparse_gp_posterior,
)
from rgp_zoo.models.base import (
    ConfigError,
    FittedModel,
    IncompatibleDataError,
    SVIArchitecture,
)
from rgp_zoo.models.latent_layers import layer_init_params
from rgp_zoo.models.recognition import (
    EncoderConfig,
    window_encoder,
)
from rgp_zoo.models.rollout import check_seed_window

__all__ = ["Config", "GPSSM"]


@dataclass(frozen=True, kw_only=True)
class Config:
    """GP-SSM (PR-SSM) configuration.

    Attributes:
        latent_dim: D_x (≥ 1; PR-SSM: 4); must be ≥ D_y of the data.
        use_control: f reads ``[x_t, u_t]`` (needs controls) instead of ``x_t``.
        subsequence_length: T_sub (≥ 2), or ``None`` for whole sequences.
        subsequence_stride: steps between subsequence starts (1 ≤ stride ≤
            T_sub; ``None``: T_sub, a tiling); with overlap each subsequence's
            terms are weighted by ``stride / T_sub`` (PR-SSM draws random starts).
        gp: the transition's sparse-GP config (``estimator="sampled_u"``,
            ``hyperparameters="point"``).
        encoder: the initial-state encoder; its ``window`` W defaults to 10
            (must be ≤ ``subsequence_length``).
        prior_scale: s₀, std of ``p(x_0)`` (> 0).
        init_noise_x: initial process-noise variance (> 0).
        init_noise_y: initial observation-noise variance (> 0).
        min_noise: floor added to both variances (≥ 0).
    """

    latent_dim: int = 4
    use_control: bool = False
    subsequence_length: int | None = 50
    subsequence_stride: int | None = None
    gp: SparseGPConfig = field(default_factory=lambda: SparseGPConfig(num_inducing=20))
    encoder: EncoderConfig = field(default_factory=lambda: EncoderConfig(hidden=(50,)))
    prior_scale: float = 1.0
    init_noise_x: float = 0.01
    init_noise_y: float = 0.01
    min_noise: float = 1e-6

    def __post_init__(self) -> None:
        if isinstance(self.gp, dict):
            object.__setattr__(self, "gp", SparseGPConfig(**self.gp))
        if isinstance(self.encoder, dict):
            object.__setattr__(self, "encoder", EncoderConfig(**self.encoder))
        if int(self.latent_dim) < 1:
            raise ConfigError(f"latent_dim (D_x) must be >= 1, got {self.latent_dim}")
        if self.subsequence_length is not None and int(self.subsequence_length) < 2:
            raise ConfigError(
                "subsequence_length must be >= 2 or None, got "
                f"{self.subsequence_length}"
            )
        if (
            self.subsequence_length is not None
            and self.window > self.subsequence_length
        ):
            raise ConfigError(
                f"the encoder window W={self.window} is longer than "
                f"subsequence_length={self.subsequence_length}"
            )
        if self.subsequence_stride is not None:
            if self.subsequence_length is None:
                raise ConfigError(
                    "subsequence_stride needs a subsequence_length (None means whole "
                    "sequences, which cannot overlap)"
                )
            if not 1 <= int(self.subsequence_stride) <= int(self.subsequence_length):
                raise ConfigError(
                    f"subsequence_stride must be in [1, subsequence_length="
                    f"{self.subsequence_length}], got {self.subsequence_stride}"
                )
        if self.gp.estimator != "sampled_u":
            raise ConfigError(
                "gp_ssm draws f given one sampled u per particle inside the rollout; "
                f"gp.estimator must be 'sampled_u', got {self.gp.estimator!r}"
            )
        if self.gp.hyperparameters != "point":
            raise ConfigError(
                "gp_ssm supports point kernel hyperparameters only, got "
                f"gp.hyperparameters={self.gp.hyperparameters!r}"
            )
        for name in ("prior_scale", "init_noise_x", "init_noise_y"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be > 0, got {value}")
        if not (np.isfinite(self.min_noise) and self.min_noise >= 0):
            raise ConfigError(f"min_noise must be >= 0, got {self.min_noise}")

    @property
    def overlap_weight(self) -> float:
        """``stride / T_sub``, the weight of each subsequence's terms (1: tiling)."""
        return overlap_weight(self.subsequence_length, self.subsequence_stride)

    @property
    def window(self) -> int:
        """W: frames read by the initial-state encoder."""
        return int(self.encoder.window or 10)


def _declare_transition(
    X0: jax.Array, d_out: int, gp: SparseGPConfig, prefix: str = "f"
) -> tuple[GPLayerPosterior, jax.Array]:
    """Declare the transition layer's sites; return its cache and ``u``'s draw.

    The sites are declared under ``scope(prefix)`` in a trace of their own:
    ``sparse_gp_model`` declares ``Z``, the kernel and ``u`` (its moments at ``X0``
    are not needed), ``q_u`` q(u)'s params. The cache is built from the values that
    trace recorded (:func:`~rgp_zoo.gp.posterior.layer_posterior`), so a param
    initialised at random in the model's first trace is the same value in both.
    """

    def declare() -> None:
        with handlers.scope(prefix=prefix):
            sparse_gp_model(X0, d_out=d_out, config=gp)
            q_u(d_out, gp)

    tr = handlers.trace(declare).get_trace()
    params = {k: s["value"] for k, s in tr.items() if s["type"] == "param"}
    (u,) = [s["value"] for s in tr.values() if s["type"] == "sample"]
    return layer_posterior(params, prefix, d_out, gp), u


def _rollout(
    post: GPLayerPosterior,
    alpha: jax.Array,
    noise_x: jax.Array,
    x0: jax.Array,
    u: jax.Array,
    eps: jax.Array,
) -> jax.Array:
    """``x_{t+1} = x_t + μ_{f|u} + (v_{f|u} + σ_x²)^{1/2} ε_t`` for S rows.

    Args:
        post: the transition layer's cache.
        alpha: per-row ``α (S, D_x, M)``.
        noise_x: ``(D_x,)``.
        x0: ``(S, D_x)``.
        u: controls ``(S, K, D_u)`` of the K transitions (``D_u`` may be 0).
        eps: ``(S, K, D_x)`` standard-normal noise.

    Returns:
        ``x (S, K + 1, D_x)``, ``x0`` first.
    """

    def step(x, inputs):  # noqa: ANN001, ANN202
        u_t, e_t = inputs
        mean, var = post.f_given_u(jnp.concatenate([x, u_t], -1), alpha)
        x = x + mean + jnp.sqrt(var + noise_x) * e_t
        return x, x

    _, xs = jax.lax.scan(step, x0, (jnp.swapaxes(u, 0, 1), jnp.swapaxes(eps, 0, 1)))
    return jnp.concatenate([x0[:, None], jnp.swapaxes(xs, 0, 1)], axis=1)


def _encoder_input(y: jax.Array, u: jax.Array, mask: jax.Array, W: int) -> jax.Array:
    """The first ``W`` frames ``[y, u, mask]`` of each row, ``(B, W·(D_y+D_u+1))``."""
    m = mask[:, :W, None].astype(y.dtype)
    x = jnp.concatenate([y[:, :W] * m, u[:, :W] * m, m], axis=-1)
    return x.reshape(x.shape[0], -1)


def _first_frame(y: jax.Array, d_x: int) -> jax.Array:
    """``C⁺ y_0 = [y_0, 0]`` ``(B, D_x)``, the base of the encoder's mean.

    The encoder predicts a correction to it, so at initialisation
    ``E q(x_0) ≈ C⁺ y_0``: the states the emission reads start at the first
    observation.
    """
    y0 = y[:, 0]
    return jnp.concatenate(
        [y0, jnp.zeros((y0.shape[0], d_x - y0.shape[1]), y.dtype)], -1
    )


class GPSSM(SVIArchitecture):
    """PR-SSM: sparse-GP transition, fixed linear emission, sampled trajectories."""

    name = "gp_ssm"
    description = (
        "GP-SSM (PR-SSM): x_{t+1} = x_t + f(x_t, u_t) + ε, y_t = [I 0] x_t + ε; "
        "trajectories sampled from the transition"
    )
    Config = Config

    def tiny_config(self, data: SequenceBatch) -> Config:
        """D_x = D_y + 1, five inducing points, 8-unit encoder, subsequences of 20."""
        return Config(
            latent_dim=data.D_y + 1,
            use_control=data.has_control,
            subsequence_length=20,
            gp=SparseGPConfig(num_inducing=5),
            encoder=EncoderConfig(hidden=(8,), window=3),
        )

    def check_data(self, data: SequenceBatch, config: Config) -> None:
        """``D_x ≥ D_y``; controls are required iff ``use_control``."""
        if config.latent_dim < data.D_y:
            raise IncompatibleDataError(
                f"gp_ssm's emission C = [I 0] needs latent_dim >= D_y, got "
                f"latent_dim={config.latent_dim} for D_y={data.D_y}"
            )
        if config.use_control and not data.has_control:
            raise IncompatibleDataError(
                f"gp_ssm with use_control=True needs a control input, but the "
                f"sequences {list(data.names)[:3]} have none"
            )

    def training_data(
        self, train: SequenceBatch, config: Config
    ) -> dict[str, np.ndarray]:
        """Zero-padded subsequences of every training sequence.

        Returns:
            ``y (N_sub, T_sub, D_y)``, ``u (N_sub, T_sub, D_u or 0)`` and
            ``mask (N_sub, T_sub)``.

        Raises:
            WindowError: a sequence is shorter than the encoder window.
        """
        self.check_data(train, config)
        W = config.window
        return subsequences(
            train,
            length=config.subsequence_length,
            stride=config.subsequence_stride,
            use_control=config.use_control,
            min_steps=max(W, 2),
            too_short=f"shorter than the gp_ssm encoder window W={W} (needs at "
            f"least {max(W, 2)} steps)",
        )

    def n_obs(self, data: dict[str, np.ndarray], config: Config) -> int:
        """Real steps × D_y, overlap-weighted (≈ the observations)."""
        return weighted_observations(data, config.overlap_weight)

    def init_params(
        self, data: dict[str, np.ndarray], config: Config, seed: int
    ) -> dict[str, np.ndarray]:
        """Z and lengthscales from pseudo-states ``[y_t, N(0,1)…, u_t]``."""
        rng = np.random.default_rng(seed)
        y, u, mask = data["y"], data["u"], data["mask"]
        sel = mask > 0
        yy, uu = y[sel], u[sel]
        free = rng.standard_normal((len(yy), config.latent_dim - y.shape[-1]))
        X = np.concatenate([yy, free, uu], axis=-1)
        return layer_init_params("f", X, config.latent_dim, config.gp, seed)

    def model(self, batch: dict[str, Any], *, config: Config, n_total: int) -> None:
        """Initial state, noise, f's sites, the rollout and the observations."""
        y, u, mask = batch["y"], batch["u"], batch["mask"]
        B, T, P = y.shape
        D = config.latent_dim
        sub = n_total / B * config.overlap_weight
        with handlers.scale(scale=sub):
            x0 = numpyro.sample(
                "x0", Normal(jnp.zeros((B, D), y.dtype), config.prior_scale).to_event(2)
            )
            eps = numpyro.sample(
                "x_noise", Normal(jnp.zeros((B, T - 1, D), y.dtype), 1.0).to_event(3)
            )
        post, u_f = _declare_transition(
            jnp.concatenate([x0, u[:, 0]], -1), D, config.gp
        )
        alpha = jnp.broadcast_to(post.alpha(u_f), (B,) + u_f.shape)
        noise_x = noise_variance("noise_x", D, config.init_noise_x, config.min_noise)
        xs = _rollout(post, alpha, noise_x, x0, u[:, :-1], eps)
        noise_y = noise_variance("noise_y", P, config.init_noise_y, config.min_noise)
        with handlers.scale(scale=sub):
            numpyro.sample(
                "y",
                Normal(xs[..., :P], jnp.sqrt(noise_y))
                .mask(mask[..., None] > 0)
                .to_event(3),
                obs=y,
            )

    def guide(self, batch: dict[str, Any], *, config: Config, n_total: int) -> None:
        """Amortised q(x_0), ``q(ε) = p(ε)`` and q(u)."""
        y, u, mask = batch["y"], batch["u"], batch["mask"]
        B, T, _ = y.shape
        D = config.latent_dim
        mu, sigma = window_encoder(
            "x0_encoder", config.encoder, _encoder_input(y, u, mask, config.window), D
        )
        mu = mu + _first_frame(y, D)
        with handlers.scale(scale=n_total / B * config.overlap_weight):
            numpyro.sample("x0", Normal(mu, sigma).to_event(2))
            numpyro.sample(
                "x_noise", Normal(jnp.zeros((B, T - 1, D), y.dtype), 1.0).to_event(3)
            )
        with handlers.scope(prefix="f"):
            sparse_gp_guide(d_in=D + u.shape[-1], d_out=D, config=config.gp)

    def forecast(
        self, y_win: jax.Array, u_win: jax.Array, u_path: jax.Array, *,
        config: Config, num_paths: int, key: jax.Array,
    ) -> None:
        """The model in forecast mode: encode, then simulate S trajectories.

        Declares the fitted sites as :meth:`model` and :meth:`guide` do (the
        encoder ``x0_encoder``, the layer ``f``, ``noise_x``, ``noise_y``); run it
        with the fit's values bound to them
        (:func:`~rgp_zoo.core.forecast_mode.run_forecast`).

        Args:
            y_win: the ``W`` frames the encoder reads ``(1, W, P)``.
            u_win: their controls ``(1, W, D_u)`` (``D_u`` may be 0).
            u_path: the controls of the ``W − 1 + H`` transitions ``(W − 1 + H, D_u)``.
            config: the fit's configuration.
            num_paths: S.
            key: PRNG key of the draws.

        Records:
            ``x_forecast (S, W + H, D_x)`` (the states from the encoded one) and
            ``y_forecast (S, H, P)`` (``C x_t + ε_y`` after the window).
        """
        W, D = config.window, config.latent_dim
        dtype, P = y_win.dtype, y_win.shape[-1]
        h = u_path.shape[0] + 1 - W
        mu, sigma = window_encoder(
            "x0_encoder", config.encoder,
            _encoder_input(y_win, u_win, jnp.ones((1, W), dtype), W), D,
        )
        mu = mu + _first_frame(y_win, D)
        with handlers.scope(prefix="f"):
            post = sparse_gp_posterior(d_in=D + u_path.shape[-1], d_out=D,
                                       config=config.gp)
        noise_x = noise_variance("noise_x", D, config.init_noise_x, config.min_noise)
        noise_y = noise_variance("noise_y", P, config.init_noise_y, config.min_noise)
        k0, k_alpha, k_eps, k_y = jax.random.split(key, 4)
        x0 = mu + sigma * jax.random.normal(k0, (num_paths, D), dtype)
        alpha = post.sample_alpha(k_alpha, num_paths)
        xs = np.asarray(_simulate(post, alpha, noise_x, x0, u_path, k_eps))
        numpyro.deterministic("x_forecast", xs)
        numpyro.deterministic("y_forecast", xs[:, W:, :P] + np.sqrt(np.asarray(
            noise_y)) * np.asarray(jax.random.normal(k_y, (num_paths, h, P), dtype)))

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
        """Encode the seed's end into a state, then simulate S trajectories.

        The last ``W`` seed frames give ``x`` at step ``seed_length − W``; then
        simulate S trajectories (one ``u ~ q(u)`` each) through the rest of the
        seed and the horizon; outputs are ``C x_t + ε_y``. ``latent_samples`` holds
        the simulated states ``(S, T, D_x)`` (NaN before ``seed_length − W``).
        """
        config: Config = fitted.config
        params = fitted.params
        W, D = config.window, config.latent_dim
        h = check_seed_window(sequence, seed_length, horizon, W)
        P = int(np.shape(params["noise_y"])[0])
        d_u = int(np.shape(params["f/Z"])[-1]) - D
        if sequence.D_y != P:
            raise IncompatibleDataError(
                f"sequence {sequence.name!r} has D_y={sequence.D_y} but the model was "
                f"trained on D_y={P}"
            )
        if config.use_control and sequence.D_u != d_u:
            raise IncompatibleDataError(
                f"sequence {sequence.name!r} has D_u={sequence.D_u} controls but the "
                f"model was trained with D_u={d_u}"
            )
        dtype = jnp.asarray(params["noise_y"]).dtype
        start = seed_length - W
        T_sim = W + h
        u_all = (
            np.asarray(sequence.u, dtype)
            if config.use_control
            else np.zeros((sequence.T, 0), dtype)
        )
        u_path = u_all[start : start + T_sim - 1]
        if u_path.shape[0] < T_sim - 1:  # no controls: any length will do
            u_path = np.zeros((T_sim - 1, d_u), dtype)
        y_win = jnp.asarray(sequence.y[None, start:seed_length], dtype)
        S = num_paths
        out = run_forecast(self.forecast, params, y_win,
                           jnp.asarray(u_all[None, start:seed_length]),
                           jnp.asarray(u_path), config=config, num_paths=S,
                           key=jax.random.PRNGKey(seed))
        xs, y_sim = out["x_forecast"], out["y_forecast"]
        seed_part = np.broadcast_to(sequence.y[:seed_length], (S, seed_length, P))
        latent = np.full((S, seed_length + h, D), np.nan)
        latent[:, start:] = xs
        return Prediction(
            samples=np.concatenate([seed_part, y_sim], axis=1),
            seed_length=seed_length,
            sequence_name=sequence.name,
            latent_samples=latent,
        )


@partial(jax.jit)
def _simulate(post, alpha, noise_x, x0, u_path, key):  # noqa: ANN001, ANN202
    S, D = x0.shape
    K = u_path.shape[0]
    eps = jax.random.normal(key, (S, K, D), x0.dtype)
    u = jnp.broadcast_to(u_path, (S,) + u_path.shape)
    return _rollout(post, alpha, noise_x, x0, u, eps)
