r"""Free simulation of a fitted latent RGP: encode the seed, then run h and y jointly.

The predictive of :meth:`rgp_zoo.models.latent_rgp.LatentRGP.predict`. Each of the
``S`` paths

1. draws its initial latent window :math:`\bar h_0` of every layer from the
   encoder's :math:`q(\bar h_0 \mid \text{last } W_0 \text{ seed frames})` plus
   the recognition skip :math:`A y` (:func:`initial_latent_window`);
2. draws one :math:`u \sim q(u)` per GP layer (:func:`layer_posteriors` gives the
   layers' prediction-time caches and noise variances);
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

from rgp_zoo.data.sequence import Sequence
from rgp_zoo.gp.layer import GPLayerPosterior, layer_posterior
from rgp_zoo.models.latent_config import Config
from rgp_zoo.models.latent_layers import layer_prefix, scoped_name
from rgp_zoo.models.latent_windows import context_features
from rgp_zoo.models.recognition import apply_window_encoder
from rgp_zoo.models.rollout import control_windows

__all__ = ["free_simulation", "initial_latent_window", "layer_posteriors"]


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
    C, H = config.context, config.num_layers
    d_y = int(np.shape(params["g/q_loc"])[0])
    u_all = sequence.u if config.lag_u > 0 else np.zeros((sequence.T, 0))
    u_win = control_windows(sequence, config.lag_u, seed_length, h_steps)
    u_win_g = u_win if config.control_to_emission else u_win[:, :0]
    dtype = jnp.asarray(params["noise_y"]).dtype
    ctx_y = jnp.asarray(sequence.y[None, seed_length - C : seed_length], dtype)
    ctx_u = jnp.asarray(u_all[None, seed_length - C : seed_length], dtype)
    posts, post_g, noise_h, noise_y = layer_posteriors(params, config, d_y, dtype)
    key = jax.random.PRNGKey(seed)
    k_init, k_g, k_roll, *k_f = jax.random.split(key, 3 + H)
    h0 = initial_latent_window(params, config, ctx_y, ctx_u, k_init, num_paths)
    alphas = [p.sample_alpha(k, num_paths) for p, k in zip(posts, k_f, strict=True)]
    alpha_g = post_g.sample_alpha(k_g, num_paths)
    seed_y = jnp.asarray(
        sequence.y[seed_length - config.y_lags : seed_length], dtype
    )
    ys, hs = _simulate(
        tuple(posts),
        tuple(alphas),
        post_g,
        alpha_g,
        noise_h,
        noise_y,
        h0,
        seed_y,
        jnp.asarray(u_win, dtype),
        jnp.asarray(u_win_g, dtype),
        k_roll,
    )
    seed_part = np.broadcast_to(
        sequence.y[:seed_length], (num_paths, seed_length, d_y)
    )
    samples = np.concatenate([seed_part, np.asarray(ys)], axis=1)
    return samples, _latent_paths(h0, hs, seed_length)


def layer_posteriors(
    params: Mapping[str, Any], config: Config, d_y: int, dtype: Any
) -> tuple[list[GPLayerPosterior], GPLayerPosterior, jax.Array, jax.Array]:
    """The GP layers' prediction-time caches and their noise variances.

    Returns:
        The ``H`` transition layers' posteriors, the emission's, the transition
        noise ``(H, D_h)`` and the observation noise ``(D_y,)`` (``min_noise``
        added to both).
    """
    D, H = config.latent_dim, config.num_layers
    posts = [
        layer_posterior(
            params, scoped_name(layer_prefix(i, H), "f"), D, config.transition
        )
        for i in range(H)
    ]
    post_g = layer_posterior(params, "g", d_y, config.emission)
    noise_h = (
        jnp.stack(
            [
                jnp.asarray(params[scoped_name(layer_prefix(i, H), "noise_h")], dtype)
                for i in range(H)
            ]
        )
        + config.min_noise
    )
    noise_y = jnp.asarray(params["noise_y"], dtype) + config.min_noise
    return posts, post_g, noise_h, noise_y


def initial_latent_window(
    params: Mapping[str, Any],
    config: Config,
    ctx_y: jax.Array,
    ctx_u: jax.Array,
    key: jax.Array,
    num_paths: int,
) -> jax.Array:
    """Draws of every layer's initial window ``h̄_0`` from the encoder and the skip.

    Args:
        params: the fit's constrained params.
        config: the fit's configuration.
        ctx_y: the ``C`` context frames before the forecast ``(1, C, D_y)``.
        ctx_u: their controls ``(1, C, D_u)`` (``D_u = 0`` without control).
        key: the draws' PRNG key.
        num_paths: ``S``.

    Returns:
        ``h̄_0 (S, H, L_h, D_h)``, oldest first.
    """
    C, L, D, H = config.context, config.lag_h, config.latent_dim, config.num_layers
    dtype = ctx_y.dtype
    d_y = ctx_y.shape[-1]
    mu0, s0 = apply_window_encoder(
        params,
        "encoder",
        config.encoder,
        context_features(ctx_y, ctx_u, C, config.init_window),
        H * L * D,
    )
    n_ctx = min(L, C)
    y_pre = jnp.concatenate(
        [jnp.zeros((L - n_ctx, d_y), dtype), ctx_y[0, C - n_ctx :]], axis=0
    )
    skips = jnp.stack(
        [
            jnp.asarray(
                params[scoped_name(layer_prefix(i, H), "recognition_skip")], dtype
            )
            for i in range(H)
        ]
    )  # (H, D, D_y)
    loc0 = mu0.reshape(1, H, L, D) + jnp.einsum("lp,hdp->hld", y_pre, skips)[None]
    return loc0 + s0.reshape(1, H, L, D) * jax.random.normal(
        key, (num_paths, H, L, D), dtype
    )  # oldest first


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
