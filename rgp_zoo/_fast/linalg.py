"""Reverse passes written for CPU: no scatter, no batched LAPACK call, fewer copies.

Each function here dispatches on the switch (:func:`rgp_zoo._fast.enabled`): tuned,
a ``jax.custom_vjp``; plain, the textbook ``jnp`` expression differentiated by JAX.
Both compute the same values; their gradients agree to rounding
(``tests/fast/test_equivalence.py``).

* :func:`diagonal`, :func:`place_strict_lower`: ``jnp.diagonal`` is a gather and
  autodiff transposes it into a scatter-add, as it does the scatter that places a
  vector in a matrix; without XLA's fusion emitters (the ``fast-compile`` profile)
  each scatter is a loop over its elements on CPU (in a profile of the latent RGP's
  step, 26 of 124 ms). Both maps are injective, so their transposes are a product
  with the identity and a gather, which the custom VJPs use.
* :func:`inverse_factor`: ``L⁻¹`` of ``K = L Lᵀ``. Forward: one LAPACK call per
  matrix (jaxlib's batched CPU Cholesky took 12 ms for 29 matrices of 100 × 100
  where 29 single calls take 1.5 ms) and one solve against the identity. Backward:
  no LAPACK call, three batched matrix products, ``K̄ = −L⁻ᵀ Φ(C L⁻ᵀ) L⁻¹`` for the
  cotangent ``C`` of ``L⁻¹`` (Φ keeps the lower triangle with the diagonal
  halved). The reverse pass of a batched Cholesky and triangular solve is what
  hangs jaxlib 0.10 on CPU (:mod:`rgp_zoo._fast.hazards`); this one has none. Then
  ``L⁻¹ K_zx`` is a batched matrix product, not a solve with N right-hand sides (a
  100 × 500 solve takes 3-4x the time of the product on the 2-core machines).
* :func:`quadratic_traces`: ``tr(F_pᵀ H F_p)``, the ``P·M³`` part of a GP-NARX
  step. ``F`` is laid out once as ``(M, P·K)`` so that ``H F`` is one matrix
  product, and the reverse pass reuses it, ``F̄_p = 2 c_p H F_p`` and
  ``H̄ = Σ_p c_p F_p F_pᵀ`` (one more product) for the cotangent ``c (P,)``: two
  ``P·M²·K`` products where autodiff of the einsum took three, plus three strided
  transposes of ``F`` (9.5 of 20 ms at P = 62, M = K = 100 on the 2-core machines).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.linalg import solve_triangular

from rgp_zoo._fast.switch import enabled

__all__ = [
    "diagonal",
    "inverse_factor",
    "place_strict_lower",
    "quadratic_traces",
    "strict_lower",
]


def diagonal(X: jax.Array) -> jax.Array:
    """``diag X (..., n)`` of ``X (..., n, n)``."""
    if enabled():
        return _diagonal(X)
    return jnp.diagonal(X, axis1=-2, axis2=-1)


@jax.custom_vjp
def _diagonal(X: jax.Array) -> jax.Array:
    """:func:`diagonal` whose reverse pass is ``ḡ ⊙ I``."""
    return jnp.diagonal(X, axis1=-2, axis2=-1)


def _diagonal_fwd(X: jax.Array) -> tuple[jax.Array, None]:
    return _diagonal(X), None


def _diagonal_bwd(_: None, g: jax.Array) -> tuple[jax.Array]:
    return (g[..., :, None] * jnp.eye(g.shape[-1], dtype=g.dtype),)


_diagonal.defvjp(_diagonal_fwd, _diagonal_bwd)


def _strict_lower_positions(n: int) -> np.ndarray:
    """Flat positions ``i·n + j`` of the entries ``j < i``, row by row (the order of
    ``numpy.tril_indices(n, -1)`` and of NumPyro's ``vec_to_tril_matrix``)."""
    rows, cols = np.tril_indices(n, -1)
    return rows * n + cols


def place_strict_lower(t: jax.Array, n: int) -> jax.Array:
    """The ``(..., n, n)`` matrix with ``t (..., n(n−1)/2)`` below the diagonal, row
    by row, and zeros elsewhere (tuned: one gather, and a gather in reverse; plain:
    a scatter)."""
    if enabled():
        return _place_strict_lower(t, n)
    rows, cols = np.tril_indices(n, -1)
    return jnp.zeros(t.shape[:-1] + (n, n), t.dtype).at[..., rows, cols].set(t)


@partial(jax.custom_vjp, nondiff_argnums=(1,))
def _place_strict_lower(t: jax.Array, n: int) -> jax.Array:
    pos = _strict_lower_positions(n)
    source = np.full(n * n, pos.size)  # positions off the strict lower triangle
    source[pos] = np.arange(pos.size)  # read the appended zero
    padded = jnp.concatenate([t, jnp.zeros(t.shape[:-1] + (1,), t.dtype)], axis=-1)
    out = jnp.take(padded, source, axis=-1, mode="clip")
    return out.reshape(t.shape[:-1] + (n, n))


def _place_fwd(t: jax.Array, n: int) -> tuple[jax.Array, None]:
    return _place_strict_lower(t, n), None


def _place_bwd(n: int, _: None, g: jax.Array) -> tuple[jax.Array]:
    return (strict_lower(g),)


_place_strict_lower.defvjp(_place_fwd, _place_bwd)


def strict_lower(Y: jax.Array) -> jax.Array:
    """The entries of ``Y (..., n, n)`` below the diagonal, row by row,
    ``(..., n(n−1)/2)``: the inverse of :func:`place_strict_lower` (a gather)."""
    n = Y.shape[-1]
    flat = Y.reshape(Y.shape[:-2] + (n * n,))
    return jnp.take(flat, _strict_lower_positions(n), axis=-1, mode="clip")


def _triangular_inverse(L: jax.Array) -> jax.Array:
    """``L⁻¹`` of lower-triangular ``L (..., n, n)``: one solve against the identity."""
    eye = jnp.broadcast_to(jnp.eye(L.shape[-1], dtype=L.dtype), L.shape)
    return solve_triangular(L, eye, lower=True)


def inverse_factor(K: jax.Array) -> jax.Array:
    """``L⁻¹ (..., n, n)`` for the Cholesky factor ``L`` of ``K (..., n, n)`` (no
    jitter added: :func:`rgp_zoo.gp.linalg.inverse_cholesky` adds it)."""
    if enabled():
        return _inverse_factor(K)
    return _triangular_inverse(jnp.linalg.cholesky(K))


def _tril_half_diag(X: jax.Array) -> jax.Array:
    """Φ(X): the lower triangle of ``X (..., n, n)`` with its diagonal halved."""
    return jnp.tril(X) - 0.5 * X * jnp.eye(X.shape[-1], dtype=X.dtype)


@jax.custom_vjp
def _inverse_factor(K: jax.Array) -> jax.Array:
    flat = K.reshape((-1,) + K.shape[-2:])  # one LAPACK call per matrix
    return jnp.stack([_triangular_inverse(jnp.linalg.cholesky(k))
                      for k in flat]).reshape(K.shape)


def _inverse_factor_fwd(K: jax.Array) -> tuple[jax.Array, jax.Array]:
    Li = _inverse_factor(K)
    return Li, Li


def _inverse_factor_bwd(Li: jax.Array, C: jax.Array) -> tuple[jax.Array]:
    # dL = L Φ(L⁻¹ dK L⁻ᵀ), so d(L⁻¹) = −Φ(L⁻¹ dK L⁻ᵀ) L⁻¹ and, Φ being
    # self-adjoint, K̄ = −L⁻ᵀ Φ(C L⁻ᵀ) L⁻¹ (symmetrised, as K is)
    LiT = jnp.swapaxes(Li, -1, -2)
    Kbar = -LiT @ _tril_half_diag(C @ LiT) @ Li
    return (0.5 * (Kbar + jnp.swapaxes(Kbar, -1, -2)),)


_inverse_factor.defvjp(_inverse_factor_fwd, _inverse_factor_bwd)


def quadratic_traces(H: jax.Array, F: jax.Array) -> jax.Array:
    """``tr(F_pᵀ H F_p) (P,)`` for one symmetric ``H (M, M)`` and ``F (P, M, K)``.

    ``H`` must be symmetric (the tuned reverse pass uses ``Hᵀ = H``).
    """
    if enabled():
        return _quadratic_traces(H, F)
    return jnp.einsum("pmk,mn,pnk->p", F, H, F)


@jax.custom_vjp
def _quadratic_traces(H: jax.Array, F: jax.Array) -> jax.Array:
    return _quadratic_traces_fwd(H, F)[0]


def _quadratic_traces_fwd(H: jax.Array, F: jax.Array) -> tuple[jax.Array, tuple]:
    P, M, K = F.shape
    Ft = jnp.transpose(F, (1, 0, 2)).reshape(M, P * K)  # (M, P K): rows stay contiguous
    HF = H @ Ft
    traces = jnp.sum((Ft * HF).reshape(M, P, K), axis=(0, 2))
    return traces, (Ft, HF)


def _quadratic_traces_bwd(res: tuple, c: jax.Array) -> tuple[jax.Array, jax.Array]:
    Ft, HF = res
    M, PK = Ft.shape
    P = c.shape[0]
    cw = jnp.repeat(c, PK // P)[None, :]  # (1, P K): c_p on F_p's columns
    H_bar = (Ft * cw) @ Ft.T
    F_bar = jnp.transpose((2.0 * cw * HF).reshape(M, P, PK // P), (1, 0, 2))
    return H_bar, F_bar


_quadratic_traces.defvjp(_quadratic_traces_fwd, _quadratic_traces_bwd)
