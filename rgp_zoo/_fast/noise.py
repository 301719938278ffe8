"""Standard-normal draws that compile fast on CPU (plain: ``jax.random.normal``).

``jax.random.normal(key, shape)`` compiles to threefry kernels shaped like its
output; for multi-dimensional shapes XLA's CPU backend takes markedly longer to
compile them than the same draw as one flat vector (``python
benchmarks/perf_noise.py``: the latent RGP's four noise shapes compile in 0.57-0.70x
the time when drawn flat). :func:`standard_normal` draws flat and reshapes.

Under JAX's partitionable threefry (``jax_threefry_partitionable``, the default)
every value depends only on its index, so the result equals
``jax.random.normal(key, shape)`` exactly; otherwise it is an equally valid,
different draw.

The draw is materialised once: XLA otherwise fuses the normal transform (an
``erf_inv`` polynomial per value) into a consumer larger than the draw and
recomputes it for every element of that consumer — the reverse pass of ``F ε``
over the ``full`` q(u) factors ``(62, 100, 100)`` of the latent RGP's emission
evaluated the 6200 values of ``ε`` for each of its 620 000 entries. XLA's CPU
pipeline removes ``optimization_barrier`` before fusion, so :func:`_materialised`
ends the draw with a reduction, which XLA never fuses into an elementwise
consumer.

With the switch off (:func:`rgp_zoo._fast.enabled`) :func:`standard_normal` is
``jax.random.normal(key, shape, dtype)``: the same values, fused as XLA likes.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from rgp_zoo._fast.switch import enabled

__all__ = ["standard_normal"]


def standard_normal(
    key: jax.Array, shape: tuple[int, ...], dtype: jnp.dtype | None = None
) -> jax.Array:
    """``N(0, I)`` of ``shape`` (tuned: one flat draw of ``prod(shape)`` values).

    Args:
        key: a PRNG key.
        shape: the output shape.
        dtype: a floating dtype; default JAX's default float (as
            ``jax.random.normal``).
    """
    if dtype is None:
        dtype = jax.dtypes.canonicalize_dtype(jnp.float64)
    if not enabled():
        return jax.random.normal(key, shape, dtype)
    flat = jax.random.normal(key, (math.prod(shape),), dtype)
    return _materialised(flat).reshape(shape)


def _materialised(x: jax.Array) -> jax.Array:
    """``x`` itself (``x + 0``, exact), computed by a reduction over ``[x, 0]`` so
    that XLA materialises it instead of fusing (and recomputing) its producer into
    each consumer."""
    return jnp.sum(jnp.stack([x, jnp.zeros_like(x)]), axis=0)
