"""The variational distribution over inducing outputs and its KL to the prior.

For P outputs with M inducing points each, q(u) factorises over outputs,

.. math::  q(u_p) = \\mathcal N(m_p,\\; S_p),\\qquad S_p = F_p F_p^\\top + \\operatorname{diag}(d_p),

which covers the three families of the core with one representation:

==============  ====================  ===============  ==================
family          ``cov_factor`` F      ``cov_diag`` d   cost of a KL
==============  ====================  ===============  ==================
``full``        lower-triangular      —                O(P M³) unwhitened
``mean_field``  —                     ``s²``           O(P M)  whitened
``low_rank``    ``W`` (M, r)          ``c``            O(P M r²)
==============  ====================  ===============  ==================

(the low-rank ``W Wᵀ + diag(c)`` form is the reference thesis's). The prior is
``N(0, I)`` when whitened (``u = L_z v``) and ``N(0, K_zz)`` otherwise.
:class:`InducingPosterior` is a NumPyro distribution, and ``kl_divergence`` is
registered for it against both priors, so ``TraceMeanField_ELBO`` uses the closed
form.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from numpyro.distributions import (
    Distribution,
    Independent,
    MultivariateNormal,
    Normal,
    constraints,
)
from numpyro.distributions.kl import kl_divergence

from rgp_zoo._fast import SoftplusTrilTransform, softplus_tril, standard_normal
from rgp_zoo.gp.linalg import diagonal, solve_lower, triangular_inverse

__all__ = [
    "InducingPosterior",
    "InducingPrior",
    "Q_FAMILIES",
    "WhitenedInducingPrior",
    "inducing_prior",
    "kl_to_prior",
    "softplus_tril",
    "SoftplusTrilTransform",
]

Q_FAMILIES = ("full", "mean_field", "low_rank")


class InducingPosterior(Distribution):
    """``N(loc, F Fᵀ + diag(d))`` per output; batch ``(P,)``, event ``(M,)``.

    Args:
        loc: ``(P, M)``.
        cov_factor: ``(P, M, K)`` or ``None``.
        cov_diag: ``(P, M)`` positive, or ``None``.
        factor_is_tril: ``cov_factor`` is a square lower-triangular Cholesky
            factor with positive diagonal (the ``full`` family).
    """

    arg_constraints = {"loc": constraints.real_vector}
    support = constraints.real_vector
    reparametrized_params = ["loc", "cov_factor", "cov_diag"]
    pytree_data_fields = ("loc", "cov_factor", "cov_diag")
    pytree_aux_fields = ("factor_is_tril",)

    def __init__(
        self,
        loc: jax.Array,
        cov_factor: jax.Array | None = None,
        cov_diag: jax.Array | None = None,
        *,
        factor_is_tril: bool = False,
        validate_args: bool | None = None,
    ) -> None:
        if cov_factor is None and cov_diag is None:
            raise ValueError("InducingPosterior needs cov_factor, cov_diag or both")
        self.loc = loc
        self.cov_factor = cov_factor
        self.cov_diag = cov_diag
        self.factor_is_tril = factor_is_tril
        super().__init__(
            batch_shape=loc.shape[:-1], event_shape=loc.shape[-1:],
            validate_args=validate_args,
        )

    @property
    def covariance_matrix(self) -> jax.Array:
        """Dense ``S (P, M, M)``."""
        M = self.loc.shape[-1]
        S = jnp.zeros(self.loc.shape[:-1] + (M, M), dtype=self.loc.dtype)
        if self.cov_factor is not None:
            S = S + self.cov_factor @ jnp.swapaxes(self.cov_factor, -1, -2)
        if self.cov_diag is not None:
            S = S + jax.vmap(jnp.diag)(self.cov_diag.reshape(-1, M)).reshape(S.shape)
        return S

    @property
    def mean(self) -> jax.Array:
        """``(P, M)``."""
        return self.loc

    @property
    def variance(self) -> jax.Array:
        """Marginal variances ``(P, M)``."""
        var = jnp.zeros_like(self.loc)
        if self.cov_factor is not None:
            var = var + jnp.sum(self.cov_factor**2, axis=-1)
        if self.cov_diag is not None:
            var = var + self.cov_diag
        return var

    def sample(self, key: jax.Array, sample_shape: tuple[int, ...] = ()) -> jax.Array:
        """Reparameterised draw ``loc + F ε₁ + √d ⊙ ε₂``.

        ``ε₁`` and ``ε₂`` are the two parts of one standard-normal draw (one
        random call, not a key split and two: each costs the compiled step a loop).
        """
        shape = sample_shape + self.batch_shape + self.event_shape
        out = jnp.broadcast_to(self.loc, shape)
        f_shape = () if self.cov_factor is None else (
            sample_shape + self.cov_factor.shape[:-2] + self.cov_factor.shape[-1:])
        n_f = 0 if self.cov_factor is None else math.prod(f_shape)
        n_d = 0 if self.cov_diag is None else math.prod(shape)
        eps = standard_normal(key, (n_f + n_d,), self.loc.dtype)
        if self.cov_factor is not None:
            out = out + jnp.einsum("...mk,...k->...m", self.cov_factor,
                                   eps[:n_f].reshape(f_shape))
        if self.cov_diag is not None:
            out = out + jnp.sqrt(self.cov_diag) * eps[n_f:].reshape(shape)
        return out

    def log_det(self) -> jax.Array:
        """``log |S|`` per output ``(P,)``, exploiting the family's structure."""
        F, d = self.cov_factor, self.cov_diag
        if d is None and self.factor_is_tril:
            return 2.0 * jnp.sum(jnp.log(diagonal(F)), -1)
        if F is None:
            return jnp.sum(jnp.log(d), axis=-1)
        if d is None:
            return 2.0 * jnp.sum(
                jnp.log(diagonal(jnp.linalg.cholesky(self.covariance_matrix))), -1)
        # matrix determinant lemma: |D + F Fᵀ| = |D| |I + Fᵀ D⁻¹ F|
        K = F.shape[-1]
        cap = jnp.eye(K, dtype=F.dtype) + jnp.swapaxes(F, -1, -2) @ (F / d[..., None])
        Lc = jnp.linalg.cholesky(cap)
        return jnp.sum(jnp.log(d), -1) + 2.0 * jnp.sum(
            jnp.log(diagonal(Lc)), -1)

    def log_prob(self, value: jax.Array) -> jax.Array:
        """Log density (dense ``O(M³)``; the ELBO uses the closed-form KL instead)."""
        L = jnp.linalg.cholesky(self.covariance_matrix)
        return MultivariateNormal(self.loc, scale_tril=L).log_prob(value)


class WhitenedInducingPrior(Independent):
    """The whitened prior ``N(0, I)`` over ``v`` (``u = L_z v``); batch ``(P,)``.

    ``num_outputs`` may be a batch shape, e.g. ``(G, P)`` for a stack of G layers
    (:mod:`rgp_zoo.gp.stack`).
    """

    def __init__(
        self, num_outputs: int | tuple[int, ...], num_inducing: int, dtype: jnp.dtype
    ) -> None:
        batch = (num_outputs,) if isinstance(num_outputs, int) else tuple(num_outputs)
        loc = jnp.zeros(batch + (num_inducing,), dtype=dtype)
        super().__init__(Normal(loc, jnp.ones_like(loc)), 1)

    def tree_flatten(self):  # noqa: ANN201, D102 - rebuilt from shapes only
        return (), (self.batch_shape, self.event_shape[0], self.base_dist.loc.dtype)

    @classmethod
    def tree_unflatten(cls, aux, params):  # noqa: ANN001, ANN206, D102
        return cls(*aux)


class InducingPrior(MultivariateNormal):
    """The unwhitened prior ``N(0, K_zz)`` with ``K_zz = L_z L_zᵀ``; batch ``(P,)``."""


def inducing_prior(num_outputs: int, Lz: jax.Array, whiten: bool) -> Distribution:
    """``p(u)``: ``N(0, I)`` (whitened) or ``N(0, K_zz = L_z L_zᵀ)``, batch ``(P,)``.

    Args:
        num_outputs: P.
        Lz: Cholesky of ``K_zz``, ``(Pk, M, M)`` with ``Pk ∈ {1, P}``.
        whiten: which parameterisation.
    """
    M = Lz.shape[-1]
    if whiten:
        return WhitenedInducingPrior(num_outputs, M, Lz.dtype)
    loc = jnp.zeros((num_outputs, M), dtype=Lz.dtype)
    return InducingPrior(loc, scale_tril=jnp.broadcast_to(Lz, (num_outputs, M, M)))


def kl_to_prior(q: InducingPosterior, Lz: jax.Array | None) -> jax.Array:
    """``KL[q(u) ‖ p(u)]`` per output ``(P,)``.

    Whitened (``Lz=None``), ``p = N(0, I)``:
        ``½ (tr S + mᵀm − M − log|S|)``.
    Unwhitened, ``p = N(0, K)`` with ``K = L Lᵀ``:
        ``½ (tr(K⁻¹S) + mᵀK⁻¹m − M + log|K| − log|S|)``, where
        ``tr(K⁻¹ F Fᵀ) = ‖L⁻¹F‖²_F`` and ``tr(K⁻¹ diag d) = Σᵢ dᵢ ‖L⁻¹eᵢ‖²``.
    """
    m = q.loc
    M = m.shape[-1]
    if Lz is None:
        trace = jnp.sum(q.variance, axis=-1)
        maha = jnp.sum(m * m, axis=-1)
        logdet_p = 0.0
    else:
        Lz = jnp.broadcast_to(Lz, m.shape[:-1] + (M, M))
        trace = jnp.zeros(m.shape[:-1], dtype=m.dtype)
        if q.cov_factor is not None:
            trace = trace + jnp.sum(solve_lower(Lz, q.cov_factor) ** 2, axis=(-2, -1))
        if q.cov_diag is not None:
            Linv = triangular_inverse(Lz)
            trace = trace + jnp.sum(q.cov_diag * jnp.sum(Linv**2, axis=-2), axis=-1)
        alpha = solve_lower(Lz, m[..., None])[..., 0]
        maha = jnp.sum(alpha * alpha, axis=-1)
        logdet_p = 2.0 * jnp.sum(jnp.log(diagonal(Lz)), axis=-1)
    return 0.5 * (trace + maha - M + logdet_p - q.log_det())


@kl_divergence.register(InducingPosterior, WhitenedInducingPrior)
def _kl_whitened(p: InducingPosterior, q: WhitenedInducingPrior) -> jax.Array:
    return kl_to_prior(p, None)


@kl_divergence.register(InducingPosterior, InducingPrior)
def _kl_unwhitened(p: InducingPosterior, q: InducingPrior) -> jax.Array:
    return kl_to_prior(p, q.scale_tril)
