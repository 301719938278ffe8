r"""Free simulation of a fitted latent RGP: encode the seed, then run h and y jointly.

The predictive of :meth:`rgp_zoo.models.latent_rgp.LatentRGP.predict`. Each of the
``S`` paths

1. draws its initial latent window :math:`\bar h_0` of every layer from the
   encoder's :math:`q(\bar h_0 \mid \text{last } W_0 \text{ seed frames})` plus
   the recognition skip :math:`A y`;
2. draws one :math:`u \sim q(u)` per GP layer (the layers' prediction-time
   caches are declared by :func:`forecast`, the model in forecast mode);
3. steps through the horizon in one ``lax.scan``: per layer
   :math:`h^{(l)}_t = f^{(l)} \mid u + \varepsilon`, then
   :math:`y_t = g \mid u + \varepsilon` (as GP-NARX, the correlation of f across
   steps given u is not carried).

Cost per step ``O(S M (D_in + P))`` per layer (``M`` inducing points).
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
from numpyro import handlers

from rgp_zoo.core.forecast_mode import run_forecast
from rgp_zoo.data.sequence import Sequence
from rgp_zoo.gp.likelihoods import noise_variance
from rgp_zoo.gp.posterior import sparse_gp_posterior
from rgp_zoo.models.latent_config import Config
from rgp_zoo.models.latent_layers import layer_scope
from rgp_zoo.models.latent_windows import context_features
from rgp_zoo.models.recognition import window_encoder
from rgp_zoo.models.rollout import control_windows

__all__ = ["forecast", "free_simulation"]


def free_simulation(
    params: Mapping[str, Any],
    config: Config,
    sequence: Sequence,
    *,
    seed_length: int,
    h_steps: int,
    num_paths: int,
    seed: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Sample paths of ``y`` and ``h`` after the first ``seed_length`` frames.

    Args:
        params: the fit's constrained params.
        config: the fit's configuration.
        sequence: the sequence to continue (checked against the model by the
            caller: ``D_y``, ``D_u``, a seed of at least ``C`` frames).
        seed_length: true frames before the forecast (``>= C``).
        h_steps: steps to simulate (controls must cover them).
        num_paths: ``S``.
        seed: the PRNG seed.

    Returns:
        ``samples (S, seed_length + h_steps, D_y)`` (the seed frames, then the
        forecast) and ``latent (S, seed_length + h_steps, H·D_h)``: the simulated
        latent paths (layers concatenated), the encoded ``h̄_0`` on the seed steps
        it covers, NaN before.
    """
    C = config.context
    d_y = int(np.shape(params["g/q_loc"])[0])
    u_all = sequence.u if config.lag_u > 0 else np.zeros((sequence.T, 0))
    u_win = control_windows(sequence, config.lag_u, seed_length, h_steps)
    u_win_g = u_win if config.control_to_emission else u_win[:, :0]
    dtype = jnp.asarray(params["noise_y"]).dtype
    out = run_forecast(
        forecast,
        params,
        jnp.asarray(sequence.y[None, seed_length - C : seed_length], dtype),
        jnp.asarray(u_all[None, seed_length - C : seed_length], dtype),
        jnp.asarray(sequence.y[seed_length - config.y_lags : seed_length], dtype),
        jnp.asarray(u_win, dtype),
        jnp.asarray(u_win_g, dtype),
        config=config,
        num_paths=num_paths,
        key=jax.random.PRNGKey(seed),
    )
    seed_part = np.broadcast_to(
        sequence.y[:seed_length], (num_paths, seed_length, d_y)
    )
    samples = np.concatenate([seed_part, np.asarray(out["y_forecast"])], axis=1)
    return samples, _latent_paths(out["h0"], out["h_forecast"], seed_length)


def forecast(
    ctx_y: jax.Array,
    ctx_u: jax.Array,
    seed_y: jax.Array,
    u_win: jax.Array,
    u_win_g: jax.Array,
    *,
    config: Config,
    num_paths: int,
    key: jax.Array,
) -> None:
    """The latent RGP in forecast mode (steps 1-3 of the module docstring).

    Declares the fitted sites as the model and guide do (the ``encoder``, each
    layer's ``recognition_skip``, ``f`` and ``noise_h``, then ``g`` and
    ``noise_y``); run it with the fit's values bound to them
    (:func:`~rgp_zoo.core.forecast_mode.run_forecast`).

    Args:
        ctx_y: the ``C`` context frames before the forecast ``(1, C, D_y)``.
        ctx_u: their controls ``(1, C, D_u)`` (``D_u = 0`` without control).
        seed_y: the last ``L_y`` true frames ``(L_y, D_y)``, oldest first.
        u_win: control windows of the forecast steps ``(H_steps, L_u·D_u)`` (the
            first layer's).
        u_win_g: the emission's (``u_win`` with ``control_to_emission``, else
            ``(H_steps, 0)``).
        config: the fit's configuration.
        num_paths: S.
        key: PRNG key of the draws.

    Records:
        ``h0 (S, H, L_h, D_h)`` (the initial windows, oldest first),
        ``y_forecast (S, H_steps, D_y)`` and ``h_forecast (S, H_steps, H·D_h)``.
    """
    C, L, D, H = config.context, config.lag_h, config.latent_dim, config.num_layers
    dtype, d_y = ctx_y.dtype, ctx_y.shape[-1]
    mu0, s0 = window_encoder(
        "encoder", config.encoder,
        context_features(ctx_y, ctx_u, C, config.init_window), H * L * D,
    )
    posts, skips, noise_h = [], [], []
    for i in range(H):
        with layer_scope(i, H):
            skips.append(numpyro.param("recognition_skip", jnp.zeros((D, d_y), dtype)))
            with handlers.scope(prefix="f"):
                d_exo = u_win.shape[-1] if i == 0 else L * D
                posts.append(sparse_gp_posterior(d_in=L * D + d_exo, d_out=D,
                                                 config=config.transition))
            noise_h.append(noise_variance("noise_h", D, config.init_noise_h,
                                          config.min_noise))
    with handlers.scope(prefix="g"):
        post_g = sparse_gp_posterior(
            d_in=L * D + config.y_lags * d_y + config.emission_u_lags * ctx_u.shape[-1],
            d_out=d_y, config=config.emission,
        )
    noise_y = noise_variance("noise_y", d_y, config.init_noise_y, config.min_noise)
    k_init, k_g, k_roll, *k_f = jax.random.split(key, 3 + H)
    # the initial windows: the encoder's q(h̄_0) plus the recognition skip A y
    n_ctx = min(L, C)
    y_pre = jnp.concatenate(
        [jnp.zeros((L - n_ctx, d_y), dtype), ctx_y[0, C - n_ctx :]], axis=0
    )
    loc0 = mu0.reshape(1, H, L, D) + jnp.einsum(
        "lp,hdp->hld", y_pre, jnp.stack(skips))[None]
    h0 = loc0 + s0.reshape(1, H, L, D) * jax.random.normal(
        k_init, (num_paths, H, L, D), dtype
    )
    alphas = [p.sample_alpha(k, num_paths) for p, k in zip(posts, k_f, strict=True)]
    alpha_g = post_g.sample_alpha(k_g, num_paths)
    ys, hs = _simulate(tuple(posts), tuple(alphas), post_g, alpha_g,
                       jnp.stack(noise_h), noise_y, h0, seed_y, u_win, u_win_g, k_roll)
    numpyro.deterministic("h0", h0)
    numpyro.deterministic("y_forecast", ys)
    numpyro.deterministic("h_forecast", hs)


def _latent_paths(h0: jax.Array, hs: jax.Array, seed_length: int) -> np.ndarray:
    """The latent paths ``(S, seed_length + H_steps, H·D_h)`` of a prediction.

    ``h̄_0 (S, H, L_h, D_h)`` on the last seed steps it covers (NaN before), then
    the simulated ``hs (S, H_steps, H·D_h)``.
    """
    S, H, L, D = h0.shape
    latent = np.full((S, seed_length + hs.shape[1], H * D), np.nan)
    latent[:, seed_length:] = np.asarray(hs)
    n0 = min(L, seed_length)
    pre = np.asarray(h0)[:, :, L - n0 :]  # (S, H, n0, D)
    latent[:, seed_length - n0 : seed_length] = np.moveaxis(pre, 1, 2).reshape(
        S, n0, H * D
    )
    return latent


@partial(jax.jit)
def _simulate(
    posts,
    alphas,
    post_g,
    alpha_g,
    noise_h,
    noise_y,
    h0,
    seed_y,
    u_win,
    u_win_g,
    key,
):
    """Joint free simulation of the latent layers and y (:func:`free_simulation`).

    ``u_win (H_steps, L_u·D_u)`` drives the first latent layer and ``u_win_g`` (the
    same windows with ``control_to_emission``, else ``(H_steps, 0)``) the emission.

    Returns:
        ``y (S, H_steps, D_y)`` and ``h (S, H_steps, H·D_h)``.
    """
    S, H, L, D = h0.shape
    Ly, Dy = seed_y.shape
    hwins = tuple(h0[:, i, ::-1].reshape(S, L * D) for i in range(H))
    ywin = jnp.broadcast_to(seed_y[::-1].reshape(1, Ly * Dy), (S, Ly * Dy))
    keys = jax.random.split(key, u_win.shape[0])

    def step(carry, inputs):  # noqa: ANN001, ANN202
        hwins, ywin = carry
        u_t, ug_t, k = inputs
        ks = jax.random.split(k, H + 1)
        exo = jnp.broadcast_to(u_t, (S, u_t.shape[-1]))
        new, hs = [], []
        for i in range(H):
            x = jnp.concatenate([hwins[i], exo], -1)
            mean, var = posts[i].f_given_u(x, alphas[i])
            eps = jax.random.normal(ks[i], mean.shape, mean.dtype)
            h_t = mean + jnp.sqrt(var + noise_h[i]) * eps
            window = jnp.concatenate([h_t, hwins[i][:, : (L - 1) * D]], -1)
            new.append(window)
            hs.append(h_t)
            exo = window
        ug = jnp.broadcast_to(ug_t, (S, ug_t.shape[-1]))
        mean, var = post_g.f_given_u(jnp.concatenate([exo, ywin, ug], -1), alpha_g)
        y_t = mean + jnp.sqrt(var + noise_y) * jax.random.normal(
            ks[H], mean.shape, mean.dtype
        )
        if Ly:
            ywin = jnp.concatenate([y_t, ywin[:, : (Ly - 1) * Dy]], -1)
        return (tuple(new), ywin), (y_t, jnp.concatenate(hs, -1))

    _, (ys, hs) = jax.lax.scan(step, (hwins, ywin), (u_win, u_win_g, keys))
    return jnp.swapaxes(ys, 0, 1), jnp.swapaxes(hs, 0, 1)
