"""The one sparse-GP conditional every architecture uses.

Notation: inducing inputs ``Z (M, D)``, test inputs ``X (N, D)``,
``K_zz = L_z L_zᵀ``, ``K_zx``, ``k_xx = diag K_xx``. q(u) per output is
``N(m, S)`` with ``S = F Fᵀ + diag(d)`` (see :mod:`rgp_zoo.gp.inducing`).

Derivation. Let ``A = L_z⁻¹ K_zx`` (M, N). The prior conditional is
``p(f | u) = N(K_xz K_zz⁻¹ u, K_xx − K_xz K_zz⁻¹ K_zx)`` and
``K_xz K_zz⁻¹ K_zx = Aᵀ A``.

* Unwhitened, ``u ~ N(m, S)``: with ``B = K_zz⁻¹ K_zx = L_z⁻ᵀ A``,
  ``q(f) = N(Bᵀ m,  K_xx − AᵀA + Bᵀ S B)``.
* Whitened, ``u = L_z v`` and ``v ~ N(m, S)``: ``K_xz K_zz⁻¹ L_z v = Aᵀ v``, so the
  same formula holds with ``B = A``.

Hence one code path with ``B = A`` (whiten) or ``B = L_z⁻ᵀ A``; the marginal
variance is ``k_xx − Σ_m A² + Σ_k (Fᵀ B)² + Σ_m d B²``. A point ``u`` (``S = 0``)
gives ``p(f | u)`` itself, which the sampled-u estimator of the training layer uses.

Prediction and rollouts (``GPLayerPosterior.f_given_u`` in :mod:`rgp_zoo.gp.posterior`,
which the ``predict`` of every GP architecture and the GP-SSM's training rollout
call) evaluate the same point-``u`` conditional with one ``u`` per sample path:
the mean as ``K_xz α`` with ``α = K_zz⁻¹ u`` from :func:`inducing_weights`
(``u = L_z v`` when whitened, so ``α = L_z⁻ᵀ v``: one triangular solve per draw,
two unwhitened), formed once per path outside the time recursion so that each
step costs ``O(M)`` per output and input; the variance as
:func:`prior_variance` of ``A = L_z⁻¹ K_zx``, the term shared with
:func:`projected_moments`.

Summed variances. A Gaussian likelihood needs the marginal variances only through
``Σ_n var_pn`` (weighted by ``1/σ_p²``). With ``H = B Bᵀ`` (M, M) — ``H = G = A Aᵀ``
whitened, ``H = L_z⁻ᵀ G L_z⁻¹`` otherwise —

    ``Σ_n var_pn = Σ_n k_xx − tr G + tr(F_pᵀ H F_p) + Σ_m d_pm H_mm``,

which costs ``O(Pk M² N)`` for ``G`` plus ``O(P M² K)`` for the q terms, instead of
the ``O(P M K N)`` of forming ``Fᵀ B`` point by point (``K = M`` for the full
family: at P = 62, M = 100, N = 1024 that is 0.12 instead of 1.3 GFLOP). The mean
needs no ``B`` either: ``Bᵀ m = Aᵀ (L_z⁻¹ m)`` unwhitened.

Shapes: ``P`` outputs, kernel batch ``Pk ∈ {1, P}`` (``Pk = 1`` when outputs share
kernel and Z, so one ``L_z`` and one ``A`` serve all outputs). Cost
``O(Pk M² N)`` for ``A`` plus ``O(P M K N)`` for the ``F`` term.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rgp_zoo.gp.linalg import diagonal, quadratic_traces, solve_lower, solve_upper

__all__ = [
    "conditional",
    "inducing_weights",
    "prior_variance",
    "projected_moments",
    "projection",
    "summed_moments",
]


def projection(Lz: jax.Array, Kzx: jax.Array, whiten: bool) -> tuple[jax.Array, jax.Array]:
    """``A = L_z⁻¹ K_zx`` and ``B`` (``A`` if whitened, else ``K_zz⁻¹ K_zx``).

    Args:
        Lz: ``(Pk, M, M)``.
        Kzx: ``(Pk, M, N)``.
    """
    A = solve_lower(Lz, Kzx)
    B = A if whiten else solve_upper(Lz, A)
    return A, B


def _project(coeff: jax.Array, B: jax.Array, spec_shared: str, spec_batched: str) -> jax.Array:
    """Contract per-output coefficients with ``B``, broadcasting ``Pk = 1``."""
    if B.shape[0] == 1:
        return jnp.einsum(spec_shared, coeff, B[0])
    return jnp.einsum(spec_batched, coeff, B)


def conditional(
    Kzx: jax.Array,
    Kxx: jax.Array,
    Lz: jax.Array,
    q_loc: jax.Array,
    q_cov_factor: jax.Array | None = None,
    q_cov_diag: jax.Array | None = None,
    *,
    whiten: bool,
    full_cov: bool = False,
    summed_var: bool = False,
) -> tuple[jax.Array, jax.Array]:
    """Moments of ``q(f(X)) = ∫ p(f | u) q(u) du`` for P outputs.

    Args:
        Kzx: ``(Pk, M, N)``.
        Kxx: ``(Pk, N)`` (marginal) or ``(Pk, N, N)`` when ``full_cov``.
        Lz: ``(Pk, M, M)`` Cholesky of ``K_zz`` (jitter included).
        q_loc: ``(P, M)``; a sampled ``u`` here with no covariance gives
            ``p(f | u)``.
        q_cov_factor: ``(P, M, K)`` or ``None``.
        q_cov_diag: ``(P, M)`` or ``None``.
        whiten: q is over ``v = L_z⁻¹ u``.
        full_cov: return ``(P, N, N)`` covariances instead of ``(P, N)`` variances.
        summed_var: return ``Σ_n var (P,)`` instead of ``var (P, N)``, computed
            without per-point q terms (see the module docstring).

    Returns:
        ``mean (P, N)`` and ``var (P, N)`` (or ``cov (P, N, N)``, or the summed
        variance ``(P,)``).
    """
    if summed_var:
        if full_cov:
            raise ValueError("summed_var and full_cov are exclusive")
        return _conditional_summed(Kzx, Kxx, Lz, q_loc, q_cov_factor, q_cov_diag,
                                   whiten=whiten)
    A, B = projection(Lz, Kzx, whiten)
    return projected_moments(A, B, Kxx, q_loc, q_cov_factor, q_cov_diag,
                             full_cov=full_cov)


def prior_variance(A: jax.Array, Kxx: jax.Array) -> jax.Array:
    """Marginal variance of ``p(f | u)``: ``k_xx − Σ_m A²``.

    ``Σ_m A² = diag(Aᵀ A) = diag(K_xz K_zz⁻¹ K_zx)``.

    Args:
        A: ``(..., M, N)``, ``L_z⁻¹ K_zx``.
        Kxx: ``(..., N)`` marginal prior variances.

    Returns:
        ``(..., N)``; not clipped at 0 (rounding can make it slightly negative
        where ``x`` is an inducing input).
    """
    return Kxx - jnp.sum(A * A, axis=-2)


def inducing_weights(Lz: jax.Array, u: jax.Array, *, whiten: bool) -> jax.Array:
    """``α = K_zz⁻¹ u`` for draws ``u (..., P, M)``, so that ``E[f(x) | u] = K_xz α``.

    Unwhitened: ``α = L_z⁻ᵀ (L_z⁻¹ u)``. Whitened the draw is ``v`` with
    ``u = L_z v``, so ``α = L_z⁻ᵀ v``. Triangular solves (no inverse of ``K_zz``),
    one system per output with the draws of the leading axes as right-hand
    sides. Cost ``O(S P M²)`` for ``S`` draws.

    Args:
        Lz: ``(Pk, M, M)`` Cholesky factor of ``K_zz``, ``Pk ∈ {1, P}``.
        u: ``(P, M)`` or ``(S, P, M)`` (any number of leading axes).
        whiten: whether ``u`` holds ``v = L_z⁻¹ u``.

    Returns:
        ``α`` of the shape of ``u``.
    """
    P, M = u.shape[-2:]
    Lp = jnp.broadcast_to(Lz, (P, M, M))

    def weights(draw: jax.Array) -> jax.Array:  # (P, M)
        w = draw[..., None] if whiten else solve_lower(Lp, draw[..., None])
        return solve_upper(Lp, w)[..., 0]

    for _ in range(u.ndim - 2):
        weights = jax.vmap(weights)
    return weights(u)


def projected_moments(
    A: jax.Array, B: jax.Array, Kxx: jax.Array, q_loc: jax.Array,
    q_cov_factor: jax.Array | None = None, q_cov_diag: jax.Array | None = None, *,
    full_cov: bool = False,
) -> tuple[jax.Array, jax.Array]:
    """:func:`conditional`'s moments from the projections of :func:`projection`.

    Args:
        A: ``(Pk, M, N)``, ``L_z⁻¹ K_zx``.
        B: ``(Pk, M, N)``, ``A`` (whitened) or ``K_zz⁻¹ K_zx``.
        Kxx, q_loc, q_cov_factor, q_cov_diag, full_cov: as in :func:`conditional`.
    """
    P = q_loc.shape[0]
    N = A.shape[-1]
    mean = _project(q_loc, B, "pm,mn->pn", "pm,pmn->pn")
    if not full_cov:
        var = jnp.broadcast_to(prior_variance(A, Kxx), (P, N))
        if q_cov_factor is not None:
            FtB = _project(q_cov_factor, B, "pmk,mn->pkn", "pmk,pmn->pkn")
            var = var + jnp.sum(FtB * FtB, axis=-2)
        if q_cov_diag is not None:
            var = var + _project(q_cov_diag, B * B, "pm,mn->pn", "pm,pmn->pn")
        return mean, var
    cov = Kxx - jnp.einsum("pmn,pmk->pnk", A, A)
    cov = jnp.broadcast_to(cov, (P,) + cov.shape[1:])
    if q_cov_factor is not None:
        FtB = _project(q_cov_factor, B, "pmk,mn->pkn", "pmk,pmn->pkn")
        cov = cov + jnp.einsum("pkn,pkl->pnl", FtB, FtB)
    if q_cov_diag is not None:
        Bb = jnp.broadcast_to(B, (P,) + B.shape[1:])
        cov = cov + jnp.einsum("pmn,pm,pml->pnl", Bb, q_cov_diag, Bb)
    return mean, cov


def _conditional_summed(
    Kzx: jax.Array, Kxx: jax.Array, Lz: jax.Array, q_loc: jax.Array,
    q_cov_factor: jax.Array | None, q_cov_diag: jax.Array | None, *, whiten: bool,
) -> tuple[jax.Array, jax.Array]:
    """``mean (P, N)`` and ``Σ_n var (P,)``; the algebra is in the module docstring."""
    A = solve_lower(Lz, Kzx)  # (Pk, M, N)
    if whiten:
        return summed_moments(A, Kxx, q_loc, q_cov_factor, q_cov_diag)
    if A.shape[0] == 1:  # Bᵀ m = Aᵀ L_z⁻¹ m
        coeff = solve_lower(Lz[0], q_loc.T).T
    else:
        coeff = solve_lower(Lz, q_loc[..., None])[..., 0]
    return summed_moments(A, Kxx, coeff, q_cov_factor, q_cov_diag, Lz=Lz)


def summed_moments(
    A: jax.Array, Kxx: jax.Array, coeff: jax.Array, q_cov_factor: jax.Array | None,
    q_cov_diag: jax.Array | None, *, Lz: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """``mean (P, N)`` and ``Σ_n var (P,)`` from the projection ``A = L_z⁻¹ K_zx``.

    Args:
        A: ``(Pk, M, N)``.
        Kxx: ``(Pk, N)`` marginal prior variances.
        coeff: ``(P, M)``: q's mean when whitened, ``L_z⁻¹ m`` otherwise.
        q_cov_factor, q_cov_diag: q(u)'s covariance (``(P, M, K)``, ``(P, M)``).
        Lz: ``None`` when whitened (``H = G``); else ``(Pk, M, M)`` for
            ``H = L_z⁻ᵀ G L_z⁻¹``.

    With ``Lz=None`` there is no factorisation or solve here, so the function can
    be ``vmap``-ed over independent layers without batched LAPACK calls.
    """
    P = coeff.shape[0]
    shared = A.shape[0] == 1
    mean = _project(coeff, A, "pm,mn->pn", "pm,pmn->pn")
    base = jnp.sum(Kxx, axis=-1) - jnp.sum(A * A, axis=(-2, -1))  # (Pk,), tr G
    var_sum = jnp.broadcast_to(base, (P,))
    if q_cov_factor is None and q_cov_diag is None:
        return mean, var_sum
    if Lz is None and q_cov_factor is None:  # diag(H) = Σ_n A², no (M, M) product
        h = jnp.sum(A * A, axis=-1)  # (Pk, M)
        return mean, var_sum + jnp.sum(q_cov_diag * (h[0] if shared else h), axis=-1)
    G = jnp.einsum("kmn,kln->kml", A, A)  # (Pk, M, M)
    H = G if Lz is None else solve_upper(Lz, jnp.swapaxes(solve_upper(Lz, G), -1, -2))
    if q_cov_factor is not None and shared:
        var_sum = var_sum + quadratic_traces(H[0], q_cov_factor)
    elif q_cov_factor is not None:
        HF = jnp.einsum("pmk,plm->plk", q_cov_factor, H)
        var_sum = var_sum + jnp.sum(q_cov_factor * HF, axis=(-2, -1))
    if q_cov_diag is not None:
        h = diagonal(H)  # (Pk, M)
        var_sum = var_sum + jnp.sum(q_cov_diag * (h[0] if shared else h), axis=-1)
    return mean, var_sum

