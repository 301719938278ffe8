"""Lagged windows of latent and observed paths, the latent RGP's GP-layer inputs.

Shared by :mod:`rgp_zoo.models.latent_rgp` (model, guide and the encoder's input):

* :func:`lag_windows`: the windows ``[x_{t}, …, x_{t−L+1}]`` of a batch of paths, as
  one gather or one product with a 0/1 matrix (for the latent paths, which
  gradients flow through);
* :func:`flat_blocks`: a GP layer's inputs from several windows, as
  :class:`~rgp_zoo.gp.kernels.InputBlocks` so that the kernel's reverse pass forms
  the input gradient for the latent columns only;
* :func:`context_features`: the initial-window encoder's input.

Cost: a gather ``O(B T L D)``; the one-hot form ``O(B T L T_all D)``.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from rgp_zoo.gp.kernels import InputBlocks

__all__ = ["context_features", "flat_blocks", "lag_windows"]


@partial(jax.jit, static_argnums=(1, 2, 3), static_argnames=("one_hot",))
def lag_windows(
    x: jax.Array, lags: int, start: int, T: int, *, one_hot: bool = False
) -> jax.Array:
    """Windows ``[x_{start+s}, x_{start+s−1}, …, x_{start+s−lags+1}]`` for ``s < T``.

    Args:
        x: ``(B, T_all, D)``; needs ``start − lags + 1 ≥ 0`` and ``start + T ≤ T_all``.
        lags: window length (0 gives ``(B, T, 0)``).
        start: position of the most recent frame of step 0's window.
        T: number of steps.
        one_hot: build the windows as one product with a constant 0/1 matrix
            ``(T, lags, T_all)`` instead of one gather. The values are the same
            (each entry is one frame times 1 plus zeros); the reverse pass is one
            product instead of a scatter-add. For the latent windows, which
            gradients flow through: it costs ``B·T·lags·T_all·D`` multiply-adds,
            so for small ``D``.

    Both forms are one operation where ``lags`` slices and a concatenation were,
    which compiles a smaller step (``docs/performance.md``, *Measurements behind
    the code*).

    Returns:
        ``(B, T, lags·D)``, most recent first (the layout of
        :mod:`rgp_zoo.data.windows`).
    """
    B, T_all, D = x.shape
    if lags == 0:
        return jnp.zeros((B, T, 0), x.dtype)
    source = start + np.arange(T)[:, None] - np.arange(lags)[None, :]  # (T, lags)
    if not one_hot:
        # rows of the flattened (B·T_all, D) frames, in output order: the gather
        # writes each window contiguously (no transpose after it); in range by
        # construction, so "clip" skips the out-of-bounds masking pass
        rows = np.arange(B)[:, None, None] * T_all + source[None]  # (B, T, lags)
        return jnp.take(x.reshape(B * T_all, D), rows.reshape(-1), axis=0,
                        mode="clip").reshape(B, T, lags * D)
    select = (source[..., None] == np.arange(T_all)).astype(x.dtype)
    return jnp.einsum("skt,btd->bskd", select, x).reshape(B, T, lags * D)


def flat_blocks(*windows: jax.Array) -> jax.Array | InputBlocks:
    """A GP layer's inputs ``(B·T, Σ D_b)`` from windows ``(B, T, D_b)``, as blocks.

    The latent windows need an input gradient, the observed ones do not: as
    :class:`~rgp_zoo.gp.kernels.InputBlocks` the kernel's reverse pass forms it for
    the latent columns only. Empty windows are dropped; one window stays an array.
    """
    flat = [w.reshape(-1, w.shape[-1]) for w in windows if w.shape[-1] > 0]
    return flat[0] if len(flat) == 1 else InputBlocks(tuple(flat))


def context_features(y: jax.Array, u: jax.Array, C: int, W0: int) -> jax.Array:
    """The encoder's input: the last ``W₀`` context frames, most recent first.

    Args:
        y: outputs ``(B, T_all, D_y)`` whose first ``C`` frames are the context.
        u: controls ``(B, T_all, D_u)`` (``D_u`` may be 0).
        C: the context length.
        W0: the encoder window ``W₀ <= C``.

    Returns:
        ``(B, W₀·(D_y + D_u))``: the outputs' window, then the controls'.
    """
    return jnp.concatenate(
        [lag_windows(y, W0, C - 1, 1)[:, 0], lag_windows(u, W0, C - 1, 1)[:, 0]], -1
    )
