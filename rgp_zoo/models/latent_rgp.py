r"""Latent RGP: a recurrent GP with autoregressive latent states (REVARB-style).

Generative process (thesis Fig. 4.2, Appendix A; Mattos et al. 2016). With latent
layers ``l = 1 … H`` of dimension ``D_h`` and lags ``L_h, L_y, L_u``:

.. math::

    h^{(1)}_t &= f^{(1)}([\bar h^{(1)}_{t-1}, \bar u_t]) + \varepsilon^{(1)}_t,\\
    h^{(l)}_t &= f^{(l)}([\bar h^{(l)}_{t-1}, \bar h^{(l-1)}_t]) + \varepsilon^{(l)}_t
        \quad (l \ge 2),\\
    y_t &= g\big([\bar h^{(H)}_t, \bar y_{t-1}]\big) + \varepsilon^{y}_t
        \ \text{(Fig. 4.2a, ``observation_history=True``)}\quad\text{or}\quad
        y_t = g\big(\bar h^{(H)}_t\big) + \varepsilon^{y}_t \ \text{(Fig. 4.2b)},

and with ``control_to_emission=True`` (the fix the thesis proposes in §4.4 for a
control that is too weak when it enters the latent layer only) g also reads the
control window:

.. math::

    y_t = g\big([\bar h^{(H)}_t, \bar y_{t-1}, \bar u_t]\big) + \varepsilon^{y}_t
        \quad\text{or}\quad
        y_t = g\big([\bar h^{(H)}_t, \bar u_t]\big) + \varepsilon^{y}_t,

``ε ~ N(0, diag σ²)``, ``h̄_t = [h_t, …, h_{t−L_h+1}]``, ``ȳ_{t−1} = [y_{t−1}, …,
y_{t−L_y}]``, ``ū_t = [u_t, …, u_{t−L_u+1}]``; every ``f^{(l)}`` and ``g`` is a
multi-output sparse GP of the shared core (:mod:`rgp_zoo.gp.layer`).

Subsequences. Training data are tiles of ``T_sub`` steps (``subsequence_length``)
of each sequence, the last one zero-padded, each preceded by ``C`` context frames
(``C = max(L_y, L_u − 1, W₀)``, ``W₀`` the encoder window, default ``L_h``). The
``L_h`` latent states before a tile, ``h̄_0``, are latent with prior ``N(0, I)``;
the context frames are conditioned on, not modelled. Prediction uses exactly this
set-up with the tile starting after the seed window.

Variational posterior (the guide). ``q(u_f) q(u_g)`` as in the core, and

.. math::

    q(h) = q(\bar h_0 \mid y_{\text{ctx}})\ \prod_{t=1}^{T_{sub}}
        q(h_t \mid \bar h_{t-1}, e_t, c_t),

an amortised, autoregressive Gaussian (:mod:`rgp_zoo.models.recognition`): a
window encoder for ``h̄_0`` from the context frames, then a step MLP run through
the tile in ``lax.scan`` with reparameterised draws. Both means carry a linear
skip ``A y_t`` from the observations (param ``recognition_skip``, initialised to
the outputs' principal components — REVARB initialises the latent means from
the outputs); the step networks learn the correction. Stacked layers are drawn
bottom-up, layer ``l`` reading the drawn window of layer ``l − 1`` as ``e_t``.

ELBO (Appendix A, eqs. A.3–A.22) for one draw of ``(u, h)`` per particle:

.. math::

    \mathcal L = \sum_t \mathbb E_{p(g|u)}\log p(y_t \mid g_t)
      + \sum_{l,t} \mathbb E_{p(f^{(l)}|u)}
          \log \mathcal N(h^{(l)}_t \mid f^{(l)}_t, σ_l^2)
      + \log p(\bar h_0) - \log q(h) - \sum \mathrm{KL}[q(u)\,\|\,p(u)],

the inner Gaussian expectations in closed form (``E log N(x|f,σ²) = log N(x|μ,σ²)
− v/2σ²``; with ``estimator="analytic"`` over ``q(f)`` instead of ``p(f|u)``).
Given the guide's ``h`` the model is *teacher-forced*: all GP inputs are known, so
every layer is one parallel ``sparse_gp_model`` call over ``B·T_sub`` inputs (no
scan in the model). Per-subsequence terms are scaled by ``N_sub / B``
(times ``stride / T_sub`` for overlapping subsequences).

Sites and the ELBO terms they carry (``TraceMeanField_ELBO(sum_sites=False)``; the
names :class:`~rgp_zoo.infer.fit.DivergenceError` reports):

================  ==========================================================
term              meaning
================  ==========================================================
``ell_y``         expected log-likelihood of y (factor)
``ell_h``         expected log transition density of h (factor, per layer)
``h_init``        ``log p(h̄_0)`` of the initial latent window (factor)
``h``             ``−log q(h)``: Monte Carlo entropy of q(h) (latent site)
``f/u``, ``g/u``  ``−KL[q(u) ‖ p(u)]`` in closed form (latent sites)
================  ==========================================================

With ``H ≥ 2`` layer ``l``'s sites are scoped ``layer{l}/`` (``layer2/h``,
``layer2/f/u`` …); ``g``, ``ell_y``, ``noise_y`` stay unscoped. ``h``'s model site
is an ``ImproperUniform`` (its density is in ``h_init``/``ell_h``) and the guide's
is a ``Delta`` at the recursive draw carrying ``log q(h)``. Why this estimator is
right under :class:`~numpyro.infer.TraceMeanField_ELBO` (which ``fit_svi`` uses):
the only closed-form KLs are those of ``u``, whose prior depends on no latent, and
``q(u)`` is independent of ``h`` in the guide — so the mean-field condition holds
— while ``h`` falls back to ``log p − log q`` at the sample (``KL(Delta, ·)``), the
Monte Carlo term of Appendix A. ``Trace_ELBO`` gives the same estimator with a
Monte Carlo KL of ``u``.

Other sites: ``noise_h`` ``(D_h,)`` per layer, ``noise_y`` ``(D_y,)``, the GP
layers' ``f/…`` and ``g/…`` sites (g's inputs are ``L_h·D_h + L_y·D_y`` wide, plus
``L_u·D_u`` with ``control_to_emission``), and the recognition modules
``encoder$params``, ``recognition$params`` and ``recognition_skip``
``(D_h, D_y)`` (per layer) and, for kind ``gru``, ``obs_encoder$params``.

The parts: the configuration :mod:`~rgp_zoo.models.latent_config` (``Config``, also
importable from here), the lagged windows :mod:`~rgp_zoo.models.latent_windows`,
the layers' site names and initialisation :mod:`~rgp_zoo.models.latent_layers`,
the free simulation :mod:`~rgp_zoo.models.latent_rollout`; this module declares
the model and the guide.

Cost per SVI step: the GP layers ``O(M²·B·T_sub + M³)`` each (shared kernel and
Z), the recognition scan ``O(T_sub)`` sequential MLP passes over ``B`` rows.
References: Mattos et al. 2016 (RGP, REVARB); Wang 2018 (thesis, ch. 4, app. A);
Hensman et al. 2013 (SVGP); Krishnan et al. 2017 (structured inference networks).
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np
import numpyro
from numpyro import handlers
from numpyro.distributions import Delta, ImproperUniform, Normal, constraints

from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.subsequences import subsequences, weighted_observations
from rgp_zoo.gp.layer import SparseGPConfig, sparse_gp_guide, sparse_gp_model
from rgp_zoo.gp.likelihoods import gaussian_expected_log_lik, noise_variance
from rgp_zoo.models.base import FittedModel, IncompatibleDataError, SVIArchitecture
from rgp_zoo.models.latent_config import Config
from rgp_zoo.models.latent_layers import (
    layer_init_params,
    layer_prefix,
    layer_scope,
    pca_skip,
    scoped_name,
)
from rgp_zoo.models.latent_rollout import free_simulation
from rgp_zoo.models.latent_windows import context_features, flat_blocks, lag_windows
from rgp_zoo.models.recognition import (
    EncoderConfig,
    RecognitionConfig,
    gaussian_draw,
    observation_features,
    sample_recurrent,
    step_network,
    window_encoder,
)
from rgp_zoo.models.rollout import check_seed_window

__all__ = ["Config", "LatentRGP", "layer_init_params", "lag_windows"]


class LatentRGP(SVIArchitecture):
    """REVARB-style latent RGP with an amortised recurrent recognition guide."""

    name = "latent_rgp"
    description = (
        "Latent RGP (REVARB): h_t = f([h̄_{t-1}, ū_t]) + ε, "
        "y_t = g([h̄_t, ȳ_{t-1}]) + ε, amortised recurrent q(h)"
    )
    Config = Config

    def tiny_config(self, data: SequenceBatch) -> Config:
        """Two lags, five inducing points, 8-unit recognition nets."""
        small = {"hidden": (8,)}
        return Config(
            latent_dim=1,
            lag_h=2,
            lag_y=2,
            lag_u=2 if data.has_control else 0,
            subsequence_length=20,
            transition=SparseGPConfig(num_inducing=5),
            emission=SparseGPConfig(num_inducing=5),
            recognition=RecognitionConfig(**small, window=3),
            encoder=EncoderConfig(**small),
        )

    def check_data(self, data: SequenceBatch, config: Config) -> None:
        """Controls are required iff ``lag_u > 0``."""
        if config.lag_u > 0 and not data.has_control:
            where = " (control_to_emission=True)" if config.control_to_emission else ""
            raise IncompatibleDataError(
                f"latent_rgp with lag_u={config.lag_u}{where} needs a control input, "
                f"but the sequences {list(data.names)[:3]} have none"
            )

    def training_data(
        self, train: SequenceBatch, config: Config
    ) -> dict[str, np.ndarray]:
        """Context-prefixed, zero-padded subsequences.

        Returns:
            ``y (N_sub, C + T_sub, D_y)``, ``u (N_sub, C + T_sub, L_u>0 ? D_u : 0)``
            and ``mask (N_sub, T_sub)`` (1 on real steps).

        Raises:
            WindowError: a sequence has no step after the ``C`` context frames.
            IncompatibleDataError: ``lag_u > 0`` without controls.
        """
        self.check_data(train, config)
        C = config.context
        return subsequences(
            train,
            length=config.subsequence_length,
            stride=config.subsequence_stride,
            context=C,
            use_control=config.lag_u > 0,
            min_steps=C + 1,
            too_short=f"too short for the latent RGP's context of C={C} frames "
            f"(lag_y={config.y_lags}, lag_u={config.lag_u}, encoder window="
            f"{config.init_window}); it needs at least {C + 1} steps to form one "
            "training window",
        )

    def n_obs(self, data: dict[str, np.ndarray], config: Config) -> int:
        """Real (unpadded) steps × D_y, overlap-weighted (≈ the observations)."""
        return weighted_observations(data, config.overlap_weight)

    def init_params(
        self, data: dict[str, np.ndarray], config: Config, seed: int
    ) -> dict[str, np.ndarray]:
        """Z, lengthscales and the recognition skip from the data.

        Pseudo-inputs are data windows for the observed columns and ``N(0, 1)``
        draws (the scale of h̄_0's prior) for the latent ones; the skip is
        :func:`pca_skip` of the outputs.
        """
        rng = np.random.default_rng(seed)
        y, u, mask = data["y"], data["u"], data["mask"]
        C, L, D = config.context, config.lag_h, config.latent_dim
        idx = np.argwhere(mask > 0)
        idx = idx[rng.permutation(len(idx))[:2000]]
        n = len(idx)
        pos = C + idx[:, 1]

        def window(x: np.ndarray, lags: int, offset: int) -> np.ndarray:
            rows = [x[idx[:, 0], pos - offset - k] for k in range(lags)]
            return np.concatenate(rows, -1) if rows else np.zeros((n, 0), x.dtype)

        out: dict[str, np.ndarray] = {}
        exo = window(u, config.lag_u, 0)
        for layer in range(config.num_layers):
            prefix = scoped_name(layer_prefix(layer, config.num_layers), "f")
            X = np.concatenate([rng.standard_normal((n, L * D)), exo], -1)
            out.update(layer_init_params(prefix, X, D, config.transition, seed + layer))
            exo = rng.standard_normal((n, L * D))
        Xg = np.concatenate(
            [exo, window(y, config.y_lags, 1), window(u, config.emission_u_lags, 0)],
            -1,
        )
        out.update(layer_init_params("g", Xg, y.shape[-1], config.emission, seed + 99))
        skip = pca_skip(y[:, C:][mask > 0], D)
        for layer in range(config.num_layers):
            out[
                scoped_name(layer_prefix(layer, config.num_layers), "recognition_skip")
            ] = skip
        return out

    # ------------------------------------------------------------------ model/guide

    def model(self, batch: dict[str, Any], *, config: Config, n_total: int) -> None:
        """Teacher-forced model given the guide's ``h`` (see module docstring)."""
        y, u, mask = batch["y"], batch["u"], batch["mask"]
        B, T = mask.shape
        C, L, D, H = config.context, config.lag_h, config.latent_dim, config.num_layers
        m = mask.reshape(1, B * T).astype(y.dtype)
        sub = n_total / B * config.overlap_weight
        exo = lag_windows(u, config.lag_u, C, T)
        for layer in range(H):
            with layer_scope(layer, H):
                with handlers.scale(scale=sub):
                    h = numpyro.sample(
                        "h",
                        ImproperUniform(
                            constraints.real, (), event_shape=(B, L + T, D)
                        ),
                    )
                    numpyro.factor(
                        "h_init", jnp.sum(Normal(0.0, 1.0).log_prob(h[:, :L]))
                    )
                X = flat_blocks(lag_windows(h, L, L - 1, T, one_hot=True), exo)
                with handlers.scope(prefix="f"):
                    f_mean, f_var = sparse_gp_model(
                        X, d_out=D, config=config.transition
                    )
                noise_h = noise_variance(
                    "noise_h", D, config.init_noise_h, config.min_noise
                )
                ell_h = gaussian_expected_log_lik(
                    h[:, L:].reshape(B * T, D).T, f_mean, f_var, noise_h[:, None]
                )
                with handlers.scale(scale=sub):
                    numpyro.factor("ell_h", jnp.sum(ell_h * m))
            # h̄_t: input of the next layer / of g
            exo = lag_windows(h, L, L, T, one_hot=True)
        P = y.shape[-1]
        Xg = flat_blocks(
            exo,
            lag_windows(y, config.y_lags, C - 1, T),
            lag_windows(u, config.emission_u_lags, C, T),
        )
        with handlers.scope(prefix="g"):
            g_mean, g_var = sparse_gp_model(Xg, d_out=P, config=config.emission)
        noise_y = noise_variance("noise_y", P, config.init_noise_y, config.min_noise)
        ell_y = gaussian_expected_log_lik(
            y[:, C:].reshape(B * T, P).T, g_mean, g_var, noise_y[:, None]
        )
        with handlers.scale(scale=sub):
            numpyro.factor("ell_y", jnp.sum(ell_y * m))

    def guide(self, batch: dict[str, Any], *, config: Config, n_total: int) -> None:
        """q(u_f) q(u_g) and the amortised recurrent q(h) (see module docstring)."""
        y, u, mask = batch["y"], batch["u"], batch["mask"]
        B, T = mask.shape
        C, L, D, H = config.context, config.lag_h, config.latent_dim, config.num_layers
        rec = config.recognition
        sub = n_total / B * config.overlap_weight
        mu0, s0 = window_encoder(
            "encoder",
            config.encoder,
            context_features(y, u, C, config.init_window),
            H * L * D,
        )
        feat = observation_features("obs_encoder", rec, y[:, C:], u[:, C:], mask)
        exo = lag_windows(u, config.lag_u, C, T)
        P = y.shape[-1]
        y_obs = y[:, C:] * mask[..., None].astype(y.dtype)
        # context frames aligned with the initial window's steps (oldest first)
        n_ctx = min(L, C)
        y_pre = jnp.concatenate(
            [jnp.zeros((B, L - n_ctx, P), y.dtype), y[:, C - n_ctx : C]], axis=1
        )
        for layer in range(H):
            # the initial window's and the recursion's noise, from the seed handler
            k0, k1 = numpyro.prng_key(), numpyro.prng_key()
            with layer_scope(layer, H):
                skip = numpyro.param("recognition_skip", jnp.zeros((D, P), y.dtype))
            block = slice(layer * L * D, (layer + 1) * L * D)
            loc0 = mu0[:, block].reshape(B, L, D) + y_pre @ skip.T
            h0, log_q0 = gaussian_draw(k0, loc0, s0[:, block].reshape(B, L, D))
            log_q0 = jnp.sum(log_q0, axis=-1)
            with layer_scope(layer, H):
                net = step_network(
                    "recognition",
                    rec,
                    L * D + exo.shape[-1] + feat.shape[-1],
                    D,
                    y.dtype,
                    d_window=L * D,
                )
                h_steps, log_q = sample_recurrent(
                    net,
                    k1,
                    h0[:, ::-1].reshape(B, L * D),
                    exo,
                    feat,
                    mask,
                    d_h=D,
                    init_scale=rec.init_scale,
                    min_scale=rec.min_scale,
                    loc_offset=y_obs @ skip.T if rec.kind != "control" else None,
                )
                h = jnp.concatenate([h0, h_steps], axis=1)
                with handlers.scale(scale=sub):
                    numpyro.sample(
                        "h",
                        Delta(
                            h, log_density=jnp.sum(log_q0) + jnp.sum(log_q), event_dim=3
                        ),
                    )
                with handlers.scope(prefix="f"):
                    sparse_gp_guide(
                        d_in=L * D + exo.shape[-1], d_out=D, config=config.transition
                    )
            exo = lag_windows(h, L, L, T, one_hot=True)
        with handlers.scope(prefix="g"):
            sparse_gp_guide(
                d_in=exo.shape[-1]
                + config.y_lags * y.shape[-1]
                + config.emission_u_lags * u.shape[-1],
                d_out=y.shape[-1],
                config=config.emission,
            )

    # --------------------------------------------------------------------- predict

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
        """Encode the seed into ``h̄_0``, then free-simulate h and y jointly.

        Each path draws its initial latent window from the encoder's
        ``q(h̄_0 | last W₀ seed frames)`` and one ``u ~ q(u)`` per GP layer, then per
        step ``f | u``, ``g | u`` and the noises (as GP-NARX, the correlation of f
        across steps given u is not carried; :mod:`rgp_zoo.models.latent_rollout`).
        ``latent_samples`` holds the simulated latent paths ``(S, T, H·D_h)``
        (layers concatenated); seed steps hold the encoded ``h̄_0`` where it falls
        inside the seed, NaN before.
        """
        config: Config = fitted.config
        params = fitted.params
        h_steps = check_seed_window(sequence, seed_length, horizon, config.context)
        L, D, H = config.lag_h, config.latent_dim, config.num_layers
        d_y = int(np.shape(params["g/q_loc"])[0])
        f1 = scoped_name(layer_prefix(0, H), "f")
        d_u = (int(np.shape(params[f"{f1}/Z"])[-1]) - L * D) // max(config.lag_u, 1)
        if sequence.D_y != d_y:
            raise IncompatibleDataError(
                f"sequence {sequence.name!r} has D_y={sequence.D_y} but the model was "
                f"trained on D_y={d_y}"
            )
        if config.lag_u > 0 and sequence.D_u != d_u:
            raise IncompatibleDataError(
                f"sequence {sequence.name!r} has D_u={sequence.D_u} controls but the "
                f"model was trained with D_u={d_u} (lag_u={config.lag_u})"
            )
        samples, latent = free_simulation(
            params,
            config,
            sequence,
            seed_length=seed_length,
            h_steps=h_steps,
            num_paths=num_paths,
            seed=seed,
        )
        return Prediction(
            samples=samples,
            seed_length=seed_length,
            sequence_name=sequence.name,
            latent_samples=latent,
        )
