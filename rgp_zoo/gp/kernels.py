"""Covariance functions as composable values with ARD lengthscales (tinygp style).

Kernels hold values, not parameters (as in tinygp): a kernel is an object built
from hyperparameters that were already sampled or learned, and evaluating it on
inputs is a pure function of those values,

.. code-block:: python

    k = RBF(lengthscale=jnp.array([0.5, 2.0]), variance=1.3) + Linear(variance=0.1)
    K = k(X1, X2)      # (N, M)
    d = k.diag(X1)     # (N,), without forming K

Kernels are JAX pytrees (their hyperparameters are the leaves), so they pass
through ``jit`` and ``vmap`` (one kernel per output: ``vmap`` over a kernel whose
leaves have a leading output axis). ``+`` and ``*`` build :class:`Sum` and
:class:`Product`; a number in a sum or product is a :class:`Constant`.

* :class:`RBF` — squared exponential, thesis eq. 3.27:
  ``k(x, x') = σ² exp(−½ Σ_d (x_d − x'_d)² / ℓ_d²)``.
* :class:`Matern52` — ``σ² (1 + √5 r + 5r²/3) exp(−√5 r)``,
  ``r² = Σ_d (x_d − x'_d)²/ℓ_d²``.
* :class:`Linear` — ``σ² Σ_d x_d x'_d / ℓ_d²`` (ARD weights ``σ²/ℓ_d²``).
* :class:`Constant` — ``c``; :class:`Sum` ``k₁ + k₂``; :class:`Product` ``k₁ k₂``
  (elementwise, both on all input dimensions).

``lengthscale`` is ``(D,)``, one per input dimension (ARD), or a scalar shared by
all; ``variance`` is a scalar.

Configurations and presets name kernels by string: :data:`KERNELS` maps ``"rbf"``,
``"matern52"`` and ``"linear"`` to their :class:`KernelFamily`, whose
:meth:`KernelFamily.kernel` builds the value from ``(variance, lengthscale)`` — what
a sparse-GP layer declares as its ``kernel/variance`` and ``kernel/lengthscale``
sites.

Cost: ``O(N M D)`` for an ``(N, M)`` block (one matrix product; its gradient one
more, see :func:`_weighted_cross`). Inputs may be given as column blocks
(:class:`InputBlocks`), so that an input gradient is formed only for the blocks
that need one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import jax
import jax.numpy as jnp

__all__ = [
    "KERNELS",
    "RBF",
    "Constant",
    "InputBlocks",
    "Kernel",
    "KernelFamily",
    "Linear",
    "Matern52",
    "Product",
    "Sum",
    "get_kernel",
]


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
        w = jnp.broadcast_to(w, (X.shape[-1],))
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
        w = jnp.broadcast_to(w, (X2.shape[-1],))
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


class Kernel:
    """A covariance function with its hyperparameter values (base class).

    Subclasses are frozen dataclasses registered as JAX pytrees and implement
    ``__call__`` and ``diag``. ``k1 + k2`` and ``k1 * k2`` are kernels too.

    Attributes:
        stationary: whether ``k(x, x)`` is constant (class attribute).
    """

    stationary: ClassVar[bool] = False

    def __call__(
        self, X1: jax.Array | InputBlocks, X2: jax.Array | InputBlocks
    ) -> jax.Array:
        """``K(X1, X2) (N, M)`` for ``X1 (N, D)`` and ``X2 (M, D)``.

        Either input (not both) may be :class:`InputBlocks`.
        """
        raise NotImplementedError

    def diag(self, X: jax.Array | InputBlocks) -> jax.Array:
        """``diag K(X, X) (N,)`` without forming the matrix."""
        raise NotImplementedError

    def __add__(self, other: Kernel | float) -> Sum:
        return Sum(self, _as_kernel(other))

    def __radd__(self, other: Kernel | float) -> Sum:
        return Sum(_as_kernel(other), self)

    def __mul__(self, other: Kernel | float) -> Product:
        return Product(self, _as_kernel(other))

    def __rmul__(self, other: Kernel | float) -> Product:
        return Product(_as_kernel(other), self)


def _kernel_dataclass(*fields: str):  # noqa: ANN202
    """Frozen dataclass and pytree with ``fields`` as leaves.

    No ``__eq__``: the fields are arrays.
    """

    def wrap(cls: type) -> type:
        cls = dataclass(frozen=True, eq=False)(cls)
        return jax.tree_util.register_dataclass(
            cls, data_fields=list(fields), meta_fields=[]
        )

    return wrap


class _Stationary(Kernel):
    """A stationary kernel of variance σ²: ``k(x, x) = σ²`` (the ``variance`` field)."""

    stationary: ClassVar[bool] = True

    def diag(self, X):  # noqa: ANN001, ANN201, D102
        return jnp.full(X.shape[:-1], self.variance, dtype=X.dtype)


@_kernel_dataclass("lengthscale", "variance")
class RBF(_Stationary):
    """Squared exponential ``σ² exp(−½ Σ_d (x_d − x'_d)²/ℓ_d²)`` (ARD).

    Attributes:
        lengthscale: ``(D,)`` or scalar ℓ.
        variance: σ² (scalar).
    """

    lengthscale: Any = 1.0
    variance: Any = 1.0

    def __call__(self, X1, X2):  # noqa: ANN001, ANN204, D102
        return self.variance * jnp.exp(-0.5 * _scaled_sqdist(X1, X2, self.lengthscale))


@_kernel_dataclass("lengthscale", "variance")
class Matern52(_Stationary):
    """Matérn 5/2 ``σ² (1 + √5 r + 5r²/3) exp(−√5 r)``, ``r² = Σ_d (x_d − x'_d)²/ℓ_d²``.

    Attributes:
        lengthscale: ``(D,)`` or scalar ℓ.
        variance: σ² (scalar).
    """

    lengthscale: Any = 1.0
    variance: Any = 1.0

    def __call__(self, X1, X2):  # noqa: ANN001, ANN204, D102
        d2 = _scaled_sqdist(X1, X2, self.lengthscale)
        # sqrt has an infinite derivative at 0; route exact zeros through a safe branch
        positive = d2 > 1e-30
        r = jnp.where(positive, jnp.sqrt(jnp.where(positive, d2, 1.0)), 0.0)
        s5r = jnp.sqrt(5.0) * r
        return self.variance * (1.0 + s5r + 5.0 / 3.0 * d2) * jnp.exp(-s5r)


@_kernel_dataclass("lengthscale", "variance")
class Linear(Kernel):
    """Linear ``σ² Σ_d x_d x'_d / ℓ_d²`` (ARD weights ``σ²/ℓ_d²``).

    Attributes:
        lengthscale: ``(D,)`` or scalar ℓ.
        variance: σ² (scalar).
    """

    lengthscale: Any = 1.0
    variance: Any = 1.0

    def __call__(self, X1, X2):  # noqa: ANN001, ANN204, D102
        w = 1.0 / (self.lengthscale * self.lengthscale)
        return self.variance * _weighted_cross(X1, X2, w)

    def diag(self, X):  # noqa: ANN001, ANN201, D102
        w = 1.0 / (self.lengthscale * self.lengthscale)
        return self.variance * _weighted_sq_norms(X, w)


@_kernel_dataclass("value")
class Constant(Kernel):
    """``k(x, x') = c``.

    Attributes:
        value: c (scalar).
    """

    value: Any = 1.0
    stationary: ClassVar[bool] = True

    def __call__(self, X1, X2):  # noqa: ANN001, ANN204, D102
        dtype = jnp.result_type(X1.dtype, X2.dtype)
        return jnp.full((X1.shape[0], X2.shape[0]), self.value, dtype=dtype)

    def diag(self, X):  # noqa: ANN001, ANN201, D102
        return jnp.full(X.shape[:-1], self.value, dtype=X.dtype)


@_kernel_dataclass("k1", "k2")
class Sum(Kernel):
    """``k₁(x, x') + k₂(x, x')``.

    Attributes:
        k1, k2: the summands.
    """

    k1: Kernel
    k2: Kernel

    @property
    def stationary(self) -> bool:  # type: ignore[override]
        """Whether both summands are stationary."""
        return self.k1.stationary and self.k2.stationary

    def __call__(self, X1, X2):  # noqa: ANN001, ANN204, D102
        return self.k1(X1, X2) + self.k2(X1, X2)

    def diag(self, X):  # noqa: ANN001, ANN201, D102
        return self.k1.diag(X) + self.k2.diag(X)


@_kernel_dataclass("k1", "k2")
class Product(Kernel):
    """``k₁(x, x') · k₂(x, x')`` (elementwise).

    Attributes:
        k1, k2: the factors.
    """

    k1: Kernel
    k2: Kernel

    @property
    def stationary(self) -> bool:  # type: ignore[override]
        """Whether both factors are stationary."""
        return self.k1.stationary and self.k2.stationary

    def __call__(self, X1, X2):  # noqa: ANN001, ANN204, D102
        return self.k1(X1, X2) * self.k2(X1, X2)

    def diag(self, X):  # noqa: ANN001, ANN201, D102
        return self.k1.diag(X) * self.k2.diag(X)


def _as_kernel(value: Kernel | float | jax.Array) -> Kernel:
    """A kernel, or a number (scalar array) as a :class:`Constant`."""
    if isinstance(value, Kernel):
        return value
    if jnp.ndim(value) != 0:
        raise TypeError(
            f"a kernel can be combined with a kernel or a scalar, got an array of "
            f"shape {jnp.shape(value)}"
        )
    return Constant(value)


@dataclass(frozen=True)
class KernelFamily:
    """A registry entry: the kernel a configuration names by string.

    Attributes:
        name: registry name (``SparseGPConfig.kernel``).
        kind: the :class:`Kernel` subclass, built from ``(lengthscale, variance)``.
    """

    name: str
    kind: type[Kernel]

    @property
    def stationary(self) -> bool:
        """Whether ``k(x, x)`` is constant."""
        return self.kind.stationary

    def kernel(self, variance: jax.Array, lengthscale: jax.Array) -> Kernel:
        """The kernel value at these hyperparameters (``()`` and ``(D,)``)."""
        return self.kind(lengthscale=lengthscale, variance=variance)

    def __call__(
        self, X1: jax.Array, X2: jax.Array, variance: jax.Array, lengthscale: jax.Array
    ) -> jax.Array:
        """``K(X1, X2)`` at the given hyperparameters (``self.kernel(…)(X1, X2)``)."""
        return self.kernel(variance, lengthscale)(X1, X2)

    def diag(
        self, X: jax.Array, variance: jax.Array, lengthscale: jax.Array
    ) -> jax.Array:
        """``diag K(X, X)`` at the given hyperparameters."""
        return self.kernel(variance, lengthscale).diag(X)


KERNELS: dict[str, KernelFamily] = {
    "rbf": KernelFamily("rbf", RBF),
    "matern52": KernelFamily("matern52", Matern52),
    "linear": KernelFamily("linear", Linear),
}


def get_kernel(name: str) -> KernelFamily:
    """Look up a kernel; unknown names raise ``ValueError`` listing valid ones."""
    try:
        return KERNELS[name]
    except KeyError:
        raise ValueError(
            f"unknown kernel {name!r}; valid kernels: {sorted(KERNELS)}"
        ) from None
