"""NumPyro's softplus lower-Cholesky transform written without scatter.

NumPyro's ``SoftplusLowerCholeskyTransform`` places the unconstrained vector in
the matrix with a scatter and reads it back with a gather, whose reverse pass is a
scatter-add; on CPU without XLA's fusion emitters each scatter is a loop over its
elements (:mod:`rgp_zoo._fast.linalg`). :class:`SoftplusTrilTransform` is the same
map on the same unconstrained layout, placed and read back by gathers.

:data:`softplus_tril` is the constraint of the ``full`` family's ``q_scale_tril``
(lower-triangular, positive diagonal: NumPyro's ``softplus_lower_cholesky``);
``biject_to(softplus_tril)`` is :class:`SoftplusTrilTransform` when the switch is on
(:func:`rgp_zoo._fast.enabled`) and NumPyro's own transform when it is off.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from numpyro.distributions import constraints
from numpyro.distributions.transforms import SoftplusLowerCholeskyTransform, biject_to

from rgp_zoo._fast.linalg import diagonal, place_strict_lower, strict_lower
from rgp_zoo._fast.switch import enabled

__all__ = ["SoftplusTrilTransform", "softplus_tril"]


class _SoftplusTril(type(constraints.softplus_lower_cholesky)):
    """NumPyro's ``softplus_lower_cholesky``, bijected by :func:`biject_to` below."""


#: the constraint of the ``full`` family's ``q_scale_tril`` (lower-triangular,
#: positive diagonal): NumPyro's ``softplus_lower_cholesky`` with its transform
#: written without scatter
softplus_tril = _SoftplusTril()


class SoftplusTrilTransform(SoftplusLowerCholeskyTransform):
    """NumPyro's ``SoftplusLowerCholeskyTransform`` without scatter.

    The same map on the same unconstrained layout (``(..., n(n+1)/2)``: the
    ``n(n−1)/2`` entries below the diagonal row by row, then the ``n`` diagonal
    entries before the softplus), placed and read back by gathers
    (:func:`~rgp_zoo._fast.linalg.place_strict_lower`,
    :func:`~rgp_zoo._fast.linalg.strict_lower`,
    :func:`~rgp_zoo._fast.linalg.diagonal`), so that neither direction nor their
    reverse passes scatter.
    """

    codomain = softplus_tril

    def __call__(self, x: jax.Array) -> jax.Array:
        n = round((math.sqrt(1 + 8 * x.shape[-1]) - 1) / 2)
        diag = jax.nn.softplus(x[..., -n:])
        return place_strict_lower(x[..., :-n], n) + diag[..., None] * jnp.eye(
            n, dtype=x.dtype
        )

    def _inverse(self, y: jax.Array) -> jax.Array:
        d = diagonal(y)  # softplus⁻¹ below
        return jnp.concatenate([strict_lower(y), d + jnp.log(-jnp.expm1(-d))], axis=-1)


@biject_to.register(_SoftplusTril)
def _softplus_tril_transform(
    constraint: _SoftplusTril,
) -> SoftplusLowerCholeskyTransform:
    if enabled():
        return SoftplusTrilTransform()
    return SoftplusLowerCholeskyTransform()
