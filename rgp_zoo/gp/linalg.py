"""Numerics shared by every GP layer: jittered Cholesky, triangular solves, traces.

This is the only place that adds jitter or factorises a kernel matrix. The
functions whose reverse passes are written for CPU (:func:`diagonal`,
:func:`place_strict_lower`, :func:`strict_lower`, :func:`quadratic_traces` and the
factorisation inside :func:`inverse_cholesky`) live in :mod:`rgp_zoo._fast`,
behind its switch, with the plain ``jnp`` expression beside each.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.linalg import solve_triangular

from rgp_zoo._fast import (
    diagonal,
    inverse_factor,
    place_strict_lower,
    quadratic_traces,
    strict_lower,
)

__all__ = [
    "CholeskyError",
    "add_jitter",
    "cholesky",
    "diagonal",
    "inverse_cholesky",
    "place_strict_lower",
    "quadratic_traces",
    "solve_lower",
    "solve_upper",
    "strict_lower",
    "triangular_inverse",
]


class CholeskyError(np.linalg.LinAlgError):
    """A kernel matrix stayed non-positive-definite after escalating jitter."""


def add_jitter(K: jax.Array, jitter: float) -> jax.Array:
    """``K + jitter · mean(diag K) · I`` on the last two axes (relative jitter)."""
    n = K.shape[-1]
    scale = jnp.mean(diagonal(K), axis=-1)[..., None, None]
    return K + (jitter * scale) * jnp.eye(n, dtype=K.dtype)


def cholesky(K: jax.Array, jitter: float = 1e-6, max_tries: int = 6) -> jax.Array:
    """Lower Cholesky factor of ``K (..., n, n)`` with relative jitter.

    Under ``jit``/``grad`` (traced input) the factor uses ``jitter`` once: the
    training loop catches a non-finite result as a divergence. On concrete arrays
    the jitter is escalated ×10 up to ``max_tries`` times, and a matrix that still
    fails raises :class:`CholeskyError` naming its size and the jitters tried.
    """
    L = jnp.linalg.cholesky(add_jitter(K, jitter))
    if isinstance(K, jax.core.Tracer):
        return L
    tried = [jitter]
    while not bool(jnp.all(jnp.isfinite(L))):
        if len(tried) >= max_tries:
            raise CholeskyError(
                f"Cholesky of a {K.shape[-1]}x{K.shape[-1]} matrix (batch shape "
                f"{tuple(K.shape[:-2])}) failed with relative jitter "
                f"{', '.join(f'{j:g}' for j in tried)}; the kernel matrix is not "
                "positive definite (duplicate inputs, extreme lengthscales or NaNs?)"
            )
        tried.append(tried[-1] * 10.0)
        L = jnp.linalg.cholesky(add_jitter(K, tried[-1]))
    return L


def inverse_cholesky(K: jax.Array, jitter: float = 1e-6) -> jax.Array:
    """``L⁻¹ (..., n, n)`` for the jittered Cholesky factor ``L`` of ``K (..., n, n)``.

    ``L⁻¹ K_zx`` is then a matrix product rather than a solve with N right-hand
    sides (:func:`rgp_zoo._fast.inverse_factor` has the reverse pass). Jitter as
    in :func:`cholesky` (traced: used once; concrete: escalated).
    """
    if isinstance(K, jax.core.Tracer):
        return inverse_factor(add_jitter(K, jitter))
    return triangular_inverse(cholesky(K, jitter))


def triangular_inverse(L: jax.Array) -> jax.Array:
    """``L⁻¹ (..., n, n)`` of lower-triangular ``L``: one solve against the identity."""
    return solve_lower(L, jnp.broadcast_to(jnp.eye(L.shape[-1], dtype=L.dtype), L.shape))


def solve_lower(L: jax.Array, B: jax.Array) -> jax.Array:
    """``L⁻¹ B`` for lower-triangular ``L (..., n, n)`` and ``B (..., n, k)``."""
    return solve_triangular(L, B, lower=True)


def solve_upper(L: jax.Array, B: jax.Array) -> jax.Array:
    """``L⁻ᵀ B`` for lower-triangular ``L`` (i.e. a solve with the upper ``Lᵀ``)."""
    return solve_triangular(jnp.swapaxes(L, -1, -2), B, lower=False)
