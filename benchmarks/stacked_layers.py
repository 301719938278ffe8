"""The stacked-layers experiment of ``perf_skeleton.py`` (measured, not adopted).

Evaluating many small GP layers (the 29 joints of the skeleton GP-NARX) as one
stack of layers: kernel matrices and moments for all layers at once, with
``L_z⁻¹`` from :func:`inverse_cholesky` so that the stack needs no batched LAPACK
call (those can hang jaxlib 0.10 on CPU: ``repro_batched_cholesky_hang.py``). At
the thesis sizes it was 4-8 % *slower* than the per-joint loop
(``docs/performance.md``, *Skeleton GP-NARX*), so the library keeps the loop and
this code lives with the benchmark that measured it. It mirrors the sites of
:func:`rgp_zoo.gp.layer.sparse_gp_model` on purpose (the test
``tests/perf/test_stacked_layers.py`` checks they stay equal).
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpyro
from jax.scipy.linalg import solve_triangular

from rgp_zoo.gp.conditional import summed_moments
from rgp_zoo.gp.inducing import WhitenedInducingPrior
from rgp_zoo.gp.kernels import get_kernel
from rgp_zoo.gp.layer import (
    SparseGPConfig,
    _inducing_inputs,
    _kernel_hyperparameters_model,
    q_u,
)
from rgp_zoo.gp.linalg import add_jitter, cholesky

__all__ = ["inverse_cholesky", "stackable", "stacked_sparse_gp_model"]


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




def stackable(config: SparseGPConfig) -> bool:
    """Whether :func:`stacked_sparse_gp_model` supports ``config``.

    It needs the analytic estimator and the whitened parameterisation with one
    kernel and one Z per layer (then nothing after the Cholesky needs a solve).
    """
    return (config.estimator == "analytic" and config.whiten
            and config.share_kernel and config.share_inducing)


def stacked_sparse_gp_model(
    Xs: Sequence[jax.Array], prefixes: Sequence[str], *, d_out: int,
    config: SparseGPConfig,
) -> tuple[jax.Array, jax.Array]:
    """Model side of G independent layers with P outputs each, as one batch.

    Layer g declares exactly the sites of :func:`sparse_gp_model` under
    ``scope(prefix=prefixes[g])`` (same names, shapes and initial values), and its
    moments equal ``sparse_gp_model(Xs[g], d_out=d_out, config=config,
    summed_var=True)``. The kernel matrices and the moments are computed for all
    layers at once (inputs of different widths are zero-padded, with lengthscale 1
    in the padding, which adds nothing to any kernel of :mod:`rgp_zoo.gp.kernels`),
    so a step of many small layers is a few large operations instead of many small
    ones. ``A = L_z⁻¹ K_zx`` is a batched matrix product with ``L_z⁻¹`` from
    :func:`inverse_cholesky`, two LAPACK calls per layer forward
    and none backward; they stay one call per layer, because batched LAPACK calls
    can hang jaxlib 0.10 on CPU (``benchmarks/repro_batched_cholesky_hang.py``).

    Args:
        Xs: the layers' inputs ``(N, D_g)`` (equal N).
        prefixes: one scope prefix per layer, e.g. ``"joint/lfemur/f"``.
        d_out: P, the outputs of every layer.
        config: shared by every layer; :func:`stackable` must hold.

    Returns:
        ``mean (G, P, N)`` and ``Σ_n var (G, P)`` of ``q(f)``.
    """
    if not stackable(config):
        raise ValueError(
            "stacked_sparse_gp_model needs estimator='analytic', whiten=True and a "
            f"shared kernel and Z, got {config}"
        )
    if len(Xs) != len(prefixes) or not Xs:
        raise ValueError(
            f"need one prefix per input array, got {len(Xs)} inputs and "
            f"{len(prefixes)} prefixes"
        )
    M = config.num_inducing
    sites = []
    for X, prefix in zip(Xs, prefixes, strict=True):
        with numpyro.handlers.scope(prefix=prefix):
            variance, lengthscale = _kernel_hyperparameters_model(
                X.shape[-1], d_out, config
            )
            Z = _inducing_inputs(X.shape[-1], d_out, config)
            numpyro.sample("u", WhitenedInducingPrior(d_out, M, X.dtype))
            sites.append((variance, lengthscale, Z, q_u(d_out, config)))
    width = max(X.shape[-1] for X in Xs)

    def pad(a: jax.Array, value: float) -> jax.Array:
        widths = [(0, 0)] * (a.ndim - 1) + [(0, width - a.shape[-1])]
        return jnp.pad(a, widths, constant_values=value)

    X = jnp.stack([pad(x, 0.0) for x in Xs])  # (G, N, D)
    Z = jnp.stack([pad(s[2], 0.0) for s in sites])  # (G, M, D)
    variance = jnp.stack([s[0] for s in sites])  # (G,)
    lengthscale = jnp.stack([pad(s[1], 1.0) for s in sites])  # (G, D)
    kernel = get_kernel(config.kernel)
    Kzz = jax.vmap(lambda z, v, ls: kernel(z, z, v, ls))(Z, variance, lengthscale)
    Kzx = jax.vmap(kernel)(Z, X, variance, lengthscale)
    kxx = jax.vmap(kernel.diag)(X, variance, lengthscale)
    Lz_inv = jnp.stack([
        inverse_cholesky(Kzz[g], config.jitter) for g in range(len(Xs))
    ])  # (G, M, M)
    A = Lz_inv @ Kzx  # (G, M, N)

    def stack_q(field: str) -> jax.Array | None:
        values = [getattr(s[3], field) for s in sites]
        return None if values[0] is None else jnp.stack(values)

    # (None, a q family without that term, is an empty pytree to vmap)
    return jax.vmap(
        lambda a, k, m, f, d: summed_moments(a[None], k[None], m, f, d)
    )(A, kxx, stack_q("loc"), stack_q("cov_factor"), stack_q("cov_diag"))
