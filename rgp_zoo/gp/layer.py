"""A multi-output sparse-GP layer as effectful NumPyro building blocks.

``sparse_gp_model`` and ``sparse_gp_guide`` declare the layer's sites; call them
under ``numpyro.handlers.scope(prefix=...)`` once per layer (``f``, ``g``, a motion
class …) so site names never need hand-building. The prediction-time side
(:func:`~rgp_zoo.gp.posterior.sparse_gp_posterior`, the same sites declared for a
forecast) is :mod:`rgp_zoo.gp.posterior`. Sites (before the prefix):

=================================  ======  ===========================================  ======
name                               type    shape                                        where
=================================  ======  ===========================================  ======
``Z``                              param   ``(M, D)`` shared / ``(P, M, D)``            model
``kernel/variance``                param   ``()`` shared / ``(P,)``                     model*
``kernel/lengthscale``             param   ``(D,)`` shared / ``(P, D)``                 model*
``u``                              sample  ``(P, M)``                                   both
``q_loc``                          param   ``(P, M)``                                   guide
``q_scale_tril``                   param   ``(P, M, M)`` (family ``full``)              guide
``q_scale``                        param   ``(P, M)`` (``mean_field``)                  guide
``q_cov_factor``, ``q_cov_diag``   param   ``(P, M, r)``, ``(P, M)`` (``low_rank``)     guide
=================================  ======  ===========================================  ======

(*) With ``hyperparameters="variational"`` the kernel hyperparameters are
LogNormal sample sites in the model with LogNormal guides
(``…_loc``/``…_scale`` params) instead of point estimates.

Estimators of the expected log-likelihood (``ELL``):

* ``"analytic"`` — ``E_q(f)[log p(y|f)]`` in closed form from q(u)'s moments (the
  model reads the guide's ``q_*`` params from the shared param store). Per step
  ``O(P·M·r·N)`` (``O(P·M²·N)`` for the ``full`` family) with per-point variances;
  ``O(Pk·M²·N + P·M²·r)`` with ``summed_var=True``, which is all a Gaussian
  likelihood needs (GP-NARX uses it, and defaults to this estimator).
* ``"sampled_u"`` — one reparameterised ``u ~ q(u)`` per particle, then
  ``E_{p(f|u)}[log p(y|f)]`` in closed form (Rao-Blackwellised over f).
  ``O(P·M·N)`` per step whatever the family.

Cost of the layer: ``O(Pk·M²·N + Pk·M³)`` with ``Pk`` kernel matrices.
References: Titsias 2009; Hensman et al. 2013, 2015 (SVGP).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist
from numpyro.distributions import constraints

from rgp_zoo._fast import warn_batched_cholesky_hazard
from rgp_zoo.core.errors import ConfigError
from rgp_zoo.gp.conditional import (
    conditional,
    projected_moments,
    summed_moments,
)
from rgp_zoo.gp.inducing import (
    Q_FAMILIES,
    InducingPosterior,
    WhitenedInducingPrior,
    inducing_prior,
    softplus_tril,
)
from rgp_zoo.gp.kernels import KERNELS, Kernel, get_kernel
from rgp_zoo.gp.linalg import cholesky, inverse_cholesky

__all__ = [
    "SparseGPConfig",
    "init_inducing_inputs",
    "layer_kernel",
    "q_u",
    "sparse_gp_guide",
    "sparse_gp_model",
]

Estimator = Literal["analytic", "sampled_u"]


def _config_error(msg: str) -> Exception:
    return ConfigError(msg)


@dataclass(frozen=True, kw_only=True)
class SparseGPConfig:
    """Configuration of one multi-output sparse-GP layer.

    Attributes:
        num_inducing: M.
        kernel: ``"rbf"`` (ARD SE), ``"matern52"`` or ``"linear"``.
        q_family: ``"full"``, ``"mean_field"`` or ``"low_rank"``.
        q_rank: r for ``low_rank``.
        whiten: parameterise q over ``v = L_z⁻¹ u``.
        share_kernel: one kernel for all outputs (else one per output).
        share_inducing: one Z for all outputs (else one per output).
        hyperparameters: ``"point"`` (MAP-free point estimates) or
            ``"variational"`` (LogNormal q over variance and lengthscales).
        init_lengthscale: initial ARD lengthscale (> 0), or ``None`` for
            ``√D · std_d(X)`` per input dimension.
        init_variance: initial signal variance σ² (> 0).
        init_q_scale: initial std of q(v) (whitened) or fraction of the prior
            std (unwhitened), > 0.
        jitter: relative jitter added to K_zz (> 0).
        estimator: expected log-likelihood estimator (see module docstring). The
            class default stays ``"sampled_u"``, the one every layer supports
            (GP-SSM samples f inside its rollout); architectures whose layer sees
            observed inputs and a Gaussian likelihood (GP-NARX) default to
            ``"analytic"`` in their own config.
    """

    num_inducing: int = 50
    kernel: str = "rbf"
    q_family: str = "full"
    q_rank: int = 5
    whiten: bool = True
    share_kernel: bool = True
    share_inducing: bool = True
    hyperparameters: str = "point"
    init_lengthscale: float | None = None
    init_variance: float = 1.0
    init_q_scale: float = 0.1
    jitter: float = 1e-6
    estimator: str = "sampled_u"

    def __post_init__(self) -> None:
        if int(self.num_inducing) < 1:
            raise _config_error(f"num_inducing must be >= 1, got {self.num_inducing}")
        if self.kernel not in KERNELS:
            raise _config_error(
                f"unknown kernel {self.kernel!r}; valid: {sorted(KERNELS)}"
            )
        if self.q_family not in Q_FAMILIES:
            raise _config_error(
                f"unknown q_family {self.q_family!r}; valid: {list(Q_FAMILIES)}"
            )
        if int(self.q_rank) < 1:
            raise _config_error(f"q_rank must be >= 1, got {self.q_rank}")
        if self.hyperparameters not in ("point", "variational"):
            raise _config_error(
                f"hyperparameters must be 'point' or 'variational', got "
                f"{self.hyperparameters!r}"
            )
        if self.estimator not in ("analytic", "sampled_u"):
            raise _config_error(
                f"estimator must be 'analytic' or 'sampled_u', got {self.estimator!r}"
            )
        for name in ("init_variance", "init_q_scale", "jitter"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise _config_error(f"{name} must be a positive number, got {value}")
        if self.init_lengthscale is not None and not (
            np.isfinite(self.init_lengthscale) and self.init_lengthscale > 0
        ):
            raise _config_error(
                f"init_lengthscale must be positive (or None for the data-based "
                f"default), got {self.init_lengthscale}"
            )

    @property
    def kernel_batch(self) -> bool:
        """Whether there is one kernel matrix per output (``Pk = P``)."""
        return not (self.share_kernel and self.share_inducing)


def init_inducing_inputs(X: np.ndarray, num_inducing: int, seed: int) -> np.ndarray:
    """Initial Z ``(M, D)``: a random subset of the rows of ``X (N, D)``.

    With fewer rows than M, the rows are repeated with small perturbations.
    """
    rng = np.random.default_rng(seed)
    n = X.shape[0]
    if n >= num_inducing:
        return X[rng.choice(n, size=num_inducing, replace=False)].copy()
    idx = rng.choice(n, size=num_inducing, replace=True)
    return X[idx] + 1e-3 * rng.standard_normal((num_inducing, X.shape[1]))


def default_lengthscale(X: np.ndarray) -> np.ndarray:
    """``√D · std_d(X)`` per input dimension ``(D,)`` (1 where a column is constant)."""
    std = X.std(axis=0)
    std = np.where(std > 1e-8, std, 1.0)
    return np.sqrt(X.shape[1]) * std


def _kernel_batch(d_out: int, config: SparseGPConfig) -> tuple[int, ...]:
    """The kernels' leading shape: ``()`` shared, ``(P,)`` one per output."""
    return () if config.share_kernel else (d_out,)


def _lengthscale0(config: SparseGPConfig) -> float:
    return 1.0 if config.init_lengthscale is None else config.init_lengthscale


def _kernel_hyperparameters_model(
    d_in: int, batch: tuple[int, ...], config: SparseGPConfig
) -> tuple[jax.Array, jax.Array]:
    """Declare (point) or sample (variational) the kernel hyperparameters:
    ``variance batch`` and ``lengthscale batch + (d_in,)``."""
    ls0 = _lengthscale0(config)
    if config.hyperparameters == "point":
        variance = numpyro.param(
            "kernel/variance", jnp.full(batch, config.init_variance),
            constraint=constraints.positive,
        )
        lengthscale = numpyro.param(
            "kernel/lengthscale", jnp.full(batch + (d_in,), ls0),
            constraint=constraints.positive,
        )
        return variance, lengthscale
    variance = numpyro.sample(
        "kernel/variance",
        dist.LogNormal(jnp.full(batch, np.log(config.init_variance)), 1.0)
        .to_event(len(batch)),
    )
    lengthscale = numpyro.sample(
        "kernel/lengthscale",
        dist.LogNormal(jnp.full(batch + (d_in,), np.log(ls0)), 1.0)
        .to_event(len(batch) + 1),
    )
    return variance, lengthscale


def _kernel_hyperparameters_guide(
    d_in: int, batch: tuple[int, ...], config: SparseGPConfig,
    input_mask: jax.Array | None = None,
) -> None:
    """LogNormal q over the hyperparameters (variational only); lengthscales where
    ``input_mask (batch + (d_in,))`` is False are held at the prior (KL 0)."""
    if config.hyperparameters == "point":
        return
    masks = (None, input_mask)
    for (name, shape, init), mask in zip(
        _hyperparameter_sites(d_in, batch, config), masks, strict=True
    ):
        loc, scale = _lognormal_q_params(name, shape, init)
        if mask is not None:  # the prior LogNormal(log init, 1)
            loc, scale = jnp.where(mask, loc, np.log(init)), jnp.where(mask, scale, 1.0)
        numpyro.sample(name, dist.LogNormal(loc, scale).to_event(len(shape)))


def _hyperparameter_sites(
    d_in: int, batch: tuple[int, ...], config: SparseGPConfig
) -> tuple[tuple[str, tuple[int, ...], float], ...]:
    """``(name, shape, initial value)`` of the variance and the lengthscales."""
    return (("kernel/variance", batch, config.init_variance),
            ("kernel/lengthscale", batch + (d_in,), _lengthscale0(config)))


def _lognormal_q_params(
    name: str, shape: tuple[int, ...], init: float
) -> tuple[jax.Array, jax.Array]:
    """Declare the LogNormal q's ``{name}_loc`` (log scale) and ``{name}_scale``."""
    loc = numpyro.param(f"{name}_loc", jnp.full(shape, np.log(init)))
    scale = numpyro.param(
        f"{name}_scale", jnp.full(shape, 0.05), constraint=constraints.positive
    )
    return loc, scale


def _inducing_inputs(d_in: int, batch: tuple[int, ...], config: SparseGPConfig) -> jax.Array:
    """Declare ``Z batch + (M, d_in)``."""
    shape = batch + (config.num_inducing, d_in)
    return numpyro.param(
        "Z", lambda key: jax.random.normal(key, shape), constraint=constraints.real
    )


def q_u(
    d_out: int | tuple[int, ...], config: SparseGPConfig, *,
    rows: jax.Array | None = None,
) -> InducingPosterior:
    """Declare q(u)'s params (``q_loc`` and the family's scale) and return q(u).

    Args:
        d_out: P, or the batch shape of q (``(G, P)`` for a layer stack).
        config: the layer's configuration.
        rows: optional bool mask of that batch shape; rows where it is False are
            held at the whitened prior ``N(0, I)`` (their KL is exactly 0).
    """
    batch = (d_out,) if isinstance(d_out, int) else tuple(d_out)
    M, s0 = config.num_inducing, config.init_q_scale
    keep = None if rows is None else rows[..., None]  # (batch, 1)
    keep2 = None if rows is None else rows[..., None, None]  # (batch, 1, 1)

    def held(value: jax.Array, prior: float | jax.Array,
             mask: jax.Array | None) -> jax.Array:
        return value if mask is None else jnp.where(mask, value, prior)

    loc = held(numpyro.param("q_loc", jnp.zeros(batch + (M,))), 0.0, keep)
    if config.q_family == "full":
        eye = jnp.eye(M)
        tril = numpyro.param(
            "q_scale_tril", jnp.broadcast_to(s0 * eye, batch + (M, M)),
            constraint=softplus_tril,
        )
        tril = held(tril, eye, keep2)
        return InducingPosterior(loc, tril, None, factor_is_tril=True)
    if config.q_family == "mean_field":
        scale = numpyro.param(
            "q_scale", jnp.full(batch + (M,), s0), constraint=constraints.softplus_positive
        )
        return InducingPosterior(loc, None, held(scale, 1.0, keep) ** 2)
    factor = numpyro.param(
        "q_cov_factor",
        lambda key: 1e-3 * jax.random.normal(key, batch + (M, config.q_rank)),
    )
    diag = numpyro.param(
        "q_cov_diag", jnp.full(batch + (M,), s0**2),
        constraint=constraints.softplus_positive,
    )
    return InducingPosterior(loc, held(factor, 0.0, keep2), held(diag, 1.0, keep))


def projected_source(
    u: jax.Array, d_out: int | tuple[int, ...], config: SparseGPConfig, *,
    rows: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array | None, jax.Array | None]:
    """What the projections map, by the estimator: q(u)'s ``(loc, factor, diag)``
    (``analytic``; declares q's params, as :func:`q_u` with ``d_out`` and ``rows``)
    or the draw ``(u, None, None)`` (``sampled_u``)."""
    if config.estimator == "analytic":
        q = q_u(d_out, config, rows=rows)
        return q.loc, q.cov_factor, q.cov_diag
    return u, None, None


def _kernel_blocks(
    X: jax.Array, Z: jax.Array, variance: jax.Array, lengthscale: jax.Array,
    config: SparseGPConfig, d_out: int,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``Kzz (Pk, M, M)`` (no jitter), ``Kzx (Pk, M, N)``, ``kxx (Pk, N)``."""
    kernel = layer_kernel(variance, lengthscale, config, d_out)
    if not config.kernel_batch:
        return kernel(Z, Z)[None], kernel(Z, X)[None], kernel.diag(X)[None]
    warn_batched_cholesky_hazard(d_out)
    Zb = jnp.broadcast_to(Z, (d_out,) + Z.shape[-2:])
    Kzz = jax.vmap(lambda k, z: k(z, z))(kernel, Zb)
    Kzx = jax.vmap(lambda k, z: k(z, X))(kernel, Zb)
    kxx = jax.vmap(lambda k: k.diag(X))(kernel)
    return Kzz, Kzx, kxx


def layer_kernel(
    variance: jax.Array, lengthscale: jax.Array, config: SparseGPConfig, d_out: int
) -> Kernel:
    """The layer's kernel value at its hyperparameters (``config.kernel`` by name).

    With one kernel matrix per output (``config.kernel_batch``) the value's leaves
    get a leading output axis (``variance (P,)``, ``lengthscale (P, D)``), so the
    kernel is evaluated per output by ``jax.vmap`` over it.
    """
    family = get_kernel(config.kernel)
    if not config.kernel_batch:
        return family.kernel(variance, lengthscale)
    return family.kernel(
        jnp.broadcast_to(variance, (d_out,)),
        jnp.broadcast_to(lengthscale, (d_out, lengthscale.shape[-1])),
    )


def sparse_gp_model(
    X: jax.Array, *, d_out: int, config: SparseGPConfig, summed_var: bool = False
) -> tuple[jax.Array, jax.Array]:
    """Model side of the layer: declare sites, return moments of f at ``X``.

    Args:
        X: inputs ``(N, D)``, an array or :class:`~rgp_zoo.gp.kernels.InputBlocks`.
        d_out: P outputs.
        config: the layer's configuration.
        summed_var: return ``Σ_n var (P,)`` instead of ``var (P, N)`` — all a
            Gaussian likelihood needs, and ``O(M² N + P M³)`` instead of
            ``O(P M² N)`` for the analytic estimator with a full q(u).

    Returns:
        ``mean (P, N)`` and ``var (P, N)`` (or ``(P,)`` summed): of ``q(f)``
        (estimator ``analytic``) or of ``p(f | u)`` at the sampled ``u``
        (``sampled_u``).
    """
    d_in = X.shape[-1]
    variance, lengthscale = _kernel_hyperparameters_model(
        d_in, _kernel_batch(d_out, config), config)
    Z = _inducing_inputs(d_in, () if config.share_inducing else (d_out,), config)
    Kzz, Kzx, kxx = _kernel_blocks(X, Z, variance, lengthscale, config, d_out)
    # whitened with one kernel matrix: project with L_z⁻¹ as a matrix (a product,
    # no solve forward or backward: linalg.inverse_cholesky); otherwise solve
    by_inverse = config.whiten and not config.kernel_batch
    if by_inverse:
        A = inverse_cholesky(Kzz, config.jitter) @ Kzx
        prior = WhitenedInducingPrior(d_out, A.shape[-2], A.dtype)
    else:
        Lz = cholesky(Kzz, config.jitter)
        prior = inducing_prior(d_out, Lz, config.whiten)
    u = numpyro.sample("u", prior)
    coeff, factor, diag = projected_source(u, d_out, config)
    if not by_inverse:
        return conditional(Kzx, kxx, Lz, coeff, factor, diag, whiten=config.whiten,
                           summed_var=summed_var)
    if summed_var:
        return summed_moments(A, kxx, coeff, factor, diag)
    return projected_moments(A, A, kxx, coeff, factor, diag)


def sparse_gp_guide(*, d_in: int, d_out: int, config: SparseGPConfig) -> jax.Array:
    """Guide side of the layer: q over hyperparameters (if variational) and u.

    Returns:
        The sampled ``u (P, M)``.
    """
    _kernel_hyperparameters_guide(d_in, _kernel_batch(d_out, config), config)
    return numpyro.sample("u", q_u(d_out, config))
