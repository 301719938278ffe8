"""A fitted sparse-GP layer at prediction time: the cache and its forecast-side sites.

:func:`sparse_gp_posterior` is the third face of the layer of
:mod:`rgp_zoo.gp.layer`: where ``sparse_gp_model`` and ``sparse_gp_guide`` declare
the layer's sites for training, it declares the same sites (through the same
helpers) for a forecast and returns a :class:`GPLayerPosterior`, the cache a
rollout needs (``L_z``, ``L_z⁻¹``, the kernel at the fitted hyperparameters and
q(u)). Run it with a fit's values bound to the sites
(:mod:`rgp_zoo.core.forecast_mode`), or call :func:`layer_posterior` with the
params. ``p(f | u)`` at new inputs is the point-``u`` case of the one conditional
of :mod:`rgp_zoo.gp.conditional`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from numpyro import handlers

from rgp_zoo.core.forecast_mode import MissingParameterError, with_fitted_params
from rgp_zoo.gp.conditional import inducing_weights, prior_variance
from rgp_zoo.gp.inducing import InducingPosterior
from rgp_zoo.gp.kernels import Kernel
from rgp_zoo.gp.layer import (  # the layer's own declarations, shared
    SparseGPConfig,
    _hyperparameter_sites,
    _inducing_inputs,
    _kernel_batch,
    _kernel_blocks,
    _kernel_hyperparameters_model,
    _lognormal_q_params,
    layer_kernel,
    q_u,
)
from rgp_zoo.gp.linalg import cholesky, triangular_inverse

__all__ = [
    "GPLayerPosterior",
    "layer_posterior",
    "sparse_gp_posterior",
]


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["Z", "kernel", "Lz", "Lz_inv", "q"],
    meta_fields=["whiten"],
)
@dataclass(frozen=True)
class GPLayerPosterior:
    """What a fitted layer needs at prediction, computed once per fit.

    ``p(f | u)`` at new inputs is the point-``u`` case of the one conditional
    (:mod:`rgp_zoo.gp.conditional`): mean ``K_xz α`` with ``α = K_zz⁻¹ u`` from
    :func:`~rgp_zoo.gp.conditional.inducing_weights` (once per sample path), and
    variance :func:`~rgp_zoo.gp.conditional.prior_variance` of ``A = L_z⁻¹ K_zx``,
    projected with ``L_z⁻¹`` as a matrix as the training layer does (one product
    per step inside a rollout; a triangular solve there costs 15-50x on CPU).

    Attributes:
        Z: ``(M, D)`` or ``(P, M, D)``.
        kernel: the kernel value at the fitted hyperparameters (posterior medians
            when variational); its leaves have a leading ``(P,)`` axis when
            ``Pk = P``.
        Lz: ``(Pk, M, M)`` Cholesky factor of ``K_zz`` (jitter included).
        Lz_inv: ``(Pk, M, M)``, ``L_z⁻¹``.
        q: q(u) (over v when whitened).
        whiten: parameterisation.
    """

    Z: jax.Array
    kernel: Kernel
    Lz: jax.Array
    Lz_inv: jax.Array
    q: InducingPosterior
    whiten: bool

    def alpha(self, u: jax.Array) -> jax.Array:
        """``α = K_zz⁻¹ u`` ``(…, P, M)`` for draws ``u (…, P, M)`` of the ``u`` site.

        Whitened, the site holds ``v`` (``u = L_z v``), so ``α = L_z⁻ᵀ v``
        (:func:`~rgp_zoo.gp.conditional.inducing_weights`). ``α`` of ``q.loc`` is
        the posterior mean's.
        """
        return inducing_weights(self.Lz, u, whiten=self.whiten)

    def sample_alpha(self, key: jax.Array, num_paths: int) -> jax.Array:
        """Draw ``u_s ~ q(u)`` and return ``α_s = K_zz⁻¹ u_s`` ``(S, P, M)``.

        Then ``E[f(x) | u_s] = K_xz α_s`` costs ``O(M)`` per output and input. One
        jitted program (compiled once per shape, not once per operation).
        """
        return _sample_alpha(self, key, num_paths)

    def _sample_alpha(self, key: jax.Array, num_paths: int) -> jax.Array:
        return self.alpha(self.q.sample(key, (num_paths,)))  # (S, P, M)

    def f_given_u(
        self, X: jax.Array, alpha: jax.Array
    ) -> tuple[jax.Array, jax.Array]:
        """``p(f | u)`` moments at ``X (S, D)`` for per-path ``α (S, P, M)``.

        Returns:
            ``mean (S, P)``, ``var (S, P)`` (clipped at 0).
        """
        if self.Lz.shape[0] == 1:
            Kxz = self.kernel(X, self.Z)  # (S, M)
            mean = jnp.einsum("sm,spm->sp", Kxz, alpha)
            Ki = jnp.swapaxes(self.Lz_inv, -1, -2) @ self.Lz_inv
            q = jnp.sum((Kxz @ Ki[0]) * Kxz, axis=-1)
            var = jnp.broadcast_to((self.kernel.diag(X) - q)[:, None], mean.shape)
        else:
            P = alpha.shape[1]
            Zb = jnp.broadcast_to(self.Z, (P,) + self.Z.shape[-2:])
            Kxz = jax.vmap(lambda k, z: k(X, z))(self.kernel, Zb)  # (P, S, M)
            mean = jnp.einsum("psm,spm->sp", Kxz, alpha)
            A = self.Lz_inv @ jnp.swapaxes(Kxz, -1, -2)  # (P, M, S)
            kxx = jax.vmap(lambda k: k.diag(X))(self.kernel)  # (P, S)
            var = prior_variance(A, kxx).T
        return mean, jnp.maximum(var, 0.0)


_sample_alpha = jax.jit(GPLayerPosterior._sample_alpha, static_argnums=2)


def _posterior_factors(
    Z: jax.Array, variance: jax.Array, lengthscale: jax.Array, *,
    config: SparseGPConfig, d_out: int,
) -> tuple[jax.Array, jax.Array]:
    """``L_z`` and ``L_z⁻¹`` ``(Pk, M, M)`` (concrete inputs: escalating jitter)."""
    X0 = jnp.zeros((1, Z.shape[-1]), dtype=Z.dtype)
    Kzz, _, _ = _kernel_blocks(X0, Z, variance, lengthscale, config, d_out)
    Lz = cholesky(Kzz, config.jitter)
    return Lz, triangular_inverse(Lz)


#: :func:`_posterior_factors` as one program (the jitter used once)
_posterior_factors_jit = jax.jit(
    _posterior_factors, static_argnames=("config", "d_out")
)


def sparse_gp_posterior(
    *, d_in: int, d_out: int, config: SparseGPConfig
) -> GPLayerPosterior:
    """Forecast side of the layer: declare a fitted layer's sites, return its cache.

    The sites are those of :func:`sparse_gp_model` and :func:`sparse_gp_guide`,
    declared by the same helpers; run it with the fit's values bound to them
    (:func:`rgp_zoo.core.forecast_mode.with_fitted_params`), under the layer's
    ``scope``. The kernel is taken at the point hyperparameters, or at the
    LogNormal q's medians ``exp(loc)`` when they are variational.

    Args:
        d_in: D, the layer's input dimension.
        d_out: P.
        config: the layer's configuration.
    """
    batch = _kernel_batch(d_out, config)
    if config.hyperparameters == "point":
        variance, lengthscale = _kernel_hyperparameters_model(d_in, batch, config)
    else:  # LogNormal median
        variance, lengthscale = (
            jnp.exp(_lognormal_q_params(*site)[0])
            for site in _hyperparameter_sites(d_in, batch, config)
        )
    Z = _inducing_inputs(d_in, () if config.share_inducing else (d_out,), config)
    # jitted: eagerly, every operation would be compiled on its own (the 29
    # joints of the skeleton GP-NARX: 7.9 s, now 3.9 s); on concrete values the
    # jitter is escalated eagerly where the one-jitter factor failed
    Lz, Lz_inv = _posterior_factors_jit(Z, variance, lengthscale, config=config,
                                        d_out=d_out)
    traced = isinstance(Lz_inv, jax.core.Tracer)  # inside a model: jitter once
    if not traced and not bool(jnp.all(jnp.isfinite(Lz_inv))):
        Lz, Lz_inv = _posterior_factors(Z, variance, lengthscale, config=config,
                                        d_out=d_out)
    q = q_u(d_out, config)
    kernel = layer_kernel(variance, lengthscale, config, d_out)
    return GPLayerPosterior(Z, kernel, Lz, Lz_inv, q, config.whiten)


def layer_posterior(
    params: Mapping[str, Any], prefix: str, d_out: int, config: SparseGPConfig
) -> GPLayerPosterior:
    """The prediction-time cache of a fitted layer, from its constrained params.

    :func:`sparse_gp_posterior` run under ``scope(prefix)`` with ``params`` bound
    to its sites, for callers that hold a fit's params rather than run a
    forecast-mode NumPyro function.

    Args:
        params: constrained parameter values by full site name.
        prefix: the layer's scope prefix (e.g. ``"f"``; ``""`` for none).
        d_out: P.
        config: the layer's configuration.

    Raises:
        MissingParameterError: a site of the layer is missing from ``params``
            (a ``KeyError`` naming it).
    """
    z_site = f"{prefix}/Z" if prefix else "Z"
    if z_site not in params:
        raise MissingParameterError(f"layer {prefix!r} has no parameter {z_site!r}")
    d_in = int(np.shape(params[z_site])[-1])

    def declare() -> GPLayerPosterior:
        if not prefix:
            return sparse_gp_posterior(d_in=d_in, d_out=d_out, config=config)
        with handlers.scope(prefix=prefix):
            return sparse_gp_posterior(d_in=d_in, d_out=d_out, config=config)

    return with_fitted_params(declare, params)()
