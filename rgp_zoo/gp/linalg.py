"""Numerics shared by every GP layer: jittered Cholesky and triangular solves.

This is the only place that adds jitter or factorises a kernel matrix.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.linalg import solve_triangular

__all__ = [
    "CholeskyError",
    "add_jitter",
    "cholesky",
    "inverse_cholesky",
    "solve_lower",
    "solve_upper",
]


class CholeskyError(np.linalg.LinAlgError):
    """A kernel matrix stayed non-positive-definite after escalating jitter."""


def add_jitter(K: jax.Array, jitter: float) -> jax.Array:
    """``K + jitter · mean(diag K) · I`` on the last two axes (relative jitter)."""
    n = K.shape[-1]
    scale = jnp.mean(jnp.diagonal(K, axis1=-2, axis2=-1), axis=-1)[..., None, None]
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


def solve_lower(L: jax.Array, B: jax.Array) -> jax.Array:
    """``L⁻¹ B`` for lower-triangular ``L (..., n, n)`` and ``B (..., n, k)``."""
    return solve_triangular(L, B, lower=True)


def solve_upper(L: jax.Array, B: jax.Array) -> jax.Array:
    """``L⁻ᵀ B`` for lower-triangular ``L`` (i.e. a solve with the upper ``Lᵀ``)."""
    return solve_triangular(jnp.swapaxes(L, -1, -2), B, lower=False)


def _tril_half_diag(X: jax.Array) -> jax.Array:
    """Φ(X): the lower triangle of ``X (n, n)`` with its diagonal halved."""
    return jnp.tril(X) - 0.5 * jnp.diag(jnp.diagonal(X))


@jax.custom_vjp
def _inverse_factor(K: jax.Array) -> jax.Array:
    L = jnp.linalg.cholesky(K)
    return solve_triangular(L, jnp.eye(K.shape[-1], dtype=K.dtype), lower=True)


def _inverse_factor_fwd(K: jax.Array) -> tuple[jax.Array, jax.Array]:
    Li = _inverse_factor(K)
    return Li, Li


def _inverse_factor_bwd(Li: jax.Array, C: jax.Array) -> tuple[jax.Array]:
    # dLi = −Φ(Li dK Liᵀ) Li, so K̄ = −Liᵀ Φ(C Liᵀ) Li (symmetrised, as K is)
    Kbar = -Li.T @ _tril_half_diag(C @ Li.T) @ Li
    return (0.5 * (Kbar + Kbar.T),)


_inverse_factor.defvjp(_inverse_factor_fwd, _inverse_factor_bwd)


def inverse_cholesky(K: jax.Array, jitter: float = 1e-6) -> jax.Array:
    """``L⁻¹ (n, n)`` for the jittered Cholesky factor ``L`` of one ``K (n, n)``.

    Two LAPACK calls forward (the factorisation, one triangular solve against the
    identity) and none backward: the reverse pass is three matrix products,
    ``K̄ = −L⁻ᵀ Φ(C L⁻ᵀ) L⁻¹`` for the cotangent ``C`` of ``L⁻¹``, where Φ keeps
    the lower triangle with the diagonal halved. ``L⁻¹ K_zx`` is then a matrix
    product that ``vmap`` batches without batched LAPACK calls (which can hang
    jaxlib 0.10 on CPU). Jitter as in :func:`cholesky` (traced: used once).
    """
    if isinstance(K, jax.core.Tracer):
        return _inverse_factor(add_jitter(K, jitter))
    eye = jnp.eye(K.shape[-1], dtype=K.dtype)
    return solve_triangular(cholesky(K, jitter), eye, lower=True)  # escalates
