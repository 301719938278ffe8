"""Stationary and linear covariance functions with ARD lengthscales.

Kernels hold values, not parameters (as in tinygp): each is evaluated on arrays of
hyperparameters that were already sampled or learned — ``variance`` (scalar) and
``lengthscale`` (``(D,)``, one per input dimension: ARD).

* ``rbf`` — squared exponential, thesis eq. 3.27:
  ``k(x, x') = σ² exp(−½ Σ_d (x_d − x'_d)² / ℓ_d²)``.
* ``matern52`` — ``σ² (1 + √5 r + 5r²/3) exp(−√5 r)``, ``r² = Σ_d (x_d − x'_d)²/ℓ_d²``.
* ``linear`` — ``σ² Σ_d x_d x'_d / ℓ_d²`` (ARD weights ``σ²/ℓ_d²``).

Cost: ``O(N M D)`` for an ``(N, M)`` block (one matrix product; its gradient one
more, see :func:`_weighted_cross`). Inputs may be given as column blocks
(:class:`InputBlocks`), so that an input gradient is formed only for the blocks
that need one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp

__all__ = ["KERNELS", "InputBlocks", "Kernel", "get_kernel"]


@dataclass(frozen=True)
class InputBlocks:
    """Inputs ``(N, D)`` given as column blocks ``X = [X_1 … X_k]`` (left to right).

    The kernels compute with each block separately (``Σ_b X_b diag(w_b) Z_bᵀ``),
    never with the concatenation. That changes no value, but a gradient with
    respect to one block (latent lags beside observed lags, which are data) is then
    a product of that block's width: from a concatenated ``X`` autodiff forms the
    cotangent of all ``D`` columns and slices it afterwards (XLA does not move the
    slice into the product), one wasted ``N·M·D`` product per step.

    Attributes:
        blocks: ``(N, D_b)`` arrays with the same N and dtype.
    """

    blocks: tuple[jax.Array, ...]

    @property
    def shape(self) -> tuple[int, int]:
        """``(N, D)`` of the concatenation."""
        return (self.blocks[0].shape[0], sum(b.shape[-1] for b in self.blocks))

    @property
    def dtype(self) -> jnp.dtype:
        """The blocks' dtype."""
        return self.blocks[0].dtype

    def columns(self) -> list[tuple[jax.Array, slice]]:
        """Each block with the slice of the concatenated columns it occupies."""
        out, start = [], 0
        for block in self.blocks:
            out.append((block, slice(start, start + block.shape[-1])))
            start += block.shape[-1]
        return out

    def concatenate(self) -> jax.Array:
        """``X (N, D)``."""
        return jnp.concatenate(self.blocks, axis=-1)


def _weighted_sq_norms(X: jax.Array | InputBlocks, w: jax.Array) -> jax.Array:
    """``Σ_d w_d x_nd²`` ``(N,)``."""
    if isinstance(X, InputBlocks):
        return sum(jnp.sum(b * b * w[c], axis=-1) for b, c in X.columns())
    return jnp.sum(X * X * w, axis=-1)


def _weighted_cross(X1: jax.Array, X2: jax.Array, w: jax.Array) -> jax.Array:
    """``Σ_d w_d x1_nd x2_md`` ``(N, M)`` with the weights applied to the smaller set.

    ``(X1/ℓ)(X2/ℓ)ᵀ = X1 diag(w) X2ᵀ`` with ``w = 1/ℓ²``. Scaling only the smaller
    operand (the inducing inputs, in ``K_zx``) leaves the large one untouched, and
    the reverse-mode derivative then needs only one more ``N·M·D`` product (the
    cotangent of the scaled operand, which also gives ``∂/∂w``): the large
    operand's own cotangent is dead code when it is data, and XLA drops it. Scaling
    both, as ``(X1/ℓ)(X2/ℓ)ᵀ``, costs a third product for ``∂/∂ℓ`` through the
    large side.
    """
    if isinstance(X1, InputBlocks):
        return _weighted_cross(X2, X1, w).T
    if isinstance(X2, InputBlocks):  # per block, the weights on the (plain) X1
        return sum((X1[:, c] * w[c]) @ b.T for b, c in X2.columns())
    if X1.shape[0] <= X2.shape[0]:
        return (X1 * w) @ X2.T
    return X1 @ (X2 * w).T


def _scaled_sqdist(X1: jax.Array, X2: jax.Array, lengthscale: jax.Array) -> jax.Array:
    """Squared distances ``(N, M)`` of ``X1/ℓ`` and ``X2/ℓ`` by one matrix product.

    ``r²_nm = Σ_d w_d x1_nd² + Σ_d w_d x2_md² − 2 Σ_d w_d x1_nd x2_md``, ``w = 1/ℓ²``;
    the squared norms are fused elementwise reductions (no scaled copy of X).
    """
    w = 1.0 / (lengthscale * lengthscale)
    d2 = (
        _weighted_sq_norms(X1, w)[:, None]
        + _weighted_sq_norms(X2, w)[None, :]
        - 2.0 * _weighted_cross(X1, X2, w)
    )
    return jnp.maximum(d2, 0.0)


def _rbf(X1, X2, variance, lengthscale):  # noqa: ANN001, ANN202 - see Kernel
    return variance * jnp.exp(-0.5 * _scaled_sqdist(X1, X2, lengthscale))


def _stationary_diag(X, variance, lengthscale):  # noqa: ANN001, ANN202
    return jnp.full(X.shape[:-1], variance, dtype=X.dtype)


def _matern52(X1, X2, variance, lengthscale):  # noqa: ANN001, ANN202
    d2 = _scaled_sqdist(X1, X2, lengthscale)
    # sqrt has an infinite derivative at 0; route exact zeros through a safe branch
    positive = d2 > 1e-30
    r = jnp.where(positive, jnp.sqrt(jnp.where(positive, d2, 1.0)), 0.0)
    s5r = jnp.sqrt(5.0) * r
    return variance * (1.0 + s5r + 5.0 / 3.0 * d2) * jnp.exp(-s5r)


def _linear(X1, X2, variance, lengthscale):  # noqa: ANN001, ANN202
    return variance * _weighted_cross(X1, X2, 1.0 / (lengthscale * lengthscale))


def _linear_diag(X, variance, lengthscale):  # noqa: ANN001, ANN202
    return variance * _weighted_sq_norms(X, 1.0 / (lengthscale * lengthscale))


@dataclass(frozen=True)
class Kernel:
    """A covariance function evaluated on given hyperparameter values.

    Attributes:
        name: registry name.
        matrix: ``(X1 (N, D), X2 (M, D), variance (), lengthscale (D,)) -> (N, M)``;
            either input (not both) may be :class:`InputBlocks`.
        diag: ``(X (N, D), variance, lengthscale) -> (N,)``, the diagonal of
            ``matrix(X, X)`` without forming it (``X`` may be :class:`InputBlocks`).
        stationary: whether ``k(x, x)`` is constant.
    """

    name: str
    matrix: Callable[..., jax.Array]
    diag: Callable[..., jax.Array]
    stationary: bool

    def __call__(
        self, X1: jax.Array, X2: jax.Array, variance: jax.Array, lengthscale: jax.Array
    ) -> jax.Array:
        """Evaluate ``K(X1, X2)``."""
        return self.matrix(X1, X2, variance, lengthscale)


KERNELS: dict[str, Kernel] = {
    "rbf": Kernel("rbf", _rbf, _stationary_diag, True),
    "matern52": Kernel("matern52", _matern52, _stationary_diag, True),
    "linear": Kernel("linear", _linear, _linear_diag, False),
}


def get_kernel(name: str) -> Kernel:
    """Look up a kernel; unknown names raise ``ValueError`` listing valid ones."""
    try:
        return KERNELS[name]
    except KeyError:
        raise ValueError(
            f"unknown kernel {name!r}; valid kernels: {sorted(KERNELS)}"
        ) from None
