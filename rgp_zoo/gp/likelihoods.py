"""Likelihood terms: Gaussian (closed form) and Student-t (Gauss-Hermite)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
from numpyro.distributions import StudentT, constraints

__all__ = [
    "GAUSS_HERMITE_DEGREE",
    "gaussian_expected_log_lik",
    "noise_variance",
    "student_t_df",
    "student_t_expected_log_lik",
]

# nodes of the quadrature over q(f). log St is far from a polynomial over f once
# q(f)'s sd exceeds the Student-t scale: at sd/scale = 2.7 and ν = 3 the error
# against adaptive quadrature is 3e-3 (relative) with 20 nodes, 1e-4 with 40,
# 2e-5 with 60 (tests/gp/test_likelihoods.py); at sd/scale < 1 it is < 1e-7
GAUSS_HERMITE_DEGREE = 40


def noise_variance(
    name: str, size: int | tuple[int, ...], init: float, min_noise: float
) -> jax.Array:
    """A positive noise-variance param ``(size,)`` (or of shape ``size``) plus the
    floor ``min_noise``.

    The param site ``name`` holds σ² − floor (initialised to ``init``); every
    Gaussian likelihood of the zoo declares its noise through this.
    """
    shape = (size,) if isinstance(size, int) else tuple(size)
    return numpyro.param(
        name, jnp.full(shape, init), constraint=constraints.positive
    ) + min_noise


def gaussian_expected_log_lik(
    y: jax.Array, f_mean: jax.Array, f_var: jax.Array, noise_var: jax.Array
) -> jax.Array:
    """``E_{N(f; μ, v)}[log N(y | f, σ²)] = log N(y | μ, σ²) − v / (2σ²)``, elementwise.

    Args:
        y, f_mean, f_var: broadcastable arrays, e.g. ``(P, N)``.
        noise_var: σ², broadcastable (e.g. ``(P, 1)``).
    """
    return -0.5 * (
        jnp.log(2.0 * jnp.pi * noise_var) + ((y - f_mean) ** 2 + f_var) / noise_var
    )


def student_t_df(
    name: str, size: int | tuple[int, ...], init: float
) -> jax.Array:
    """Degrees of freedom ``ν > 2`` ``(size,)``: a param site holding ``ν − 2``.

    ``ν > 2`` keeps the noise variance ``σ² ν / (ν − 2)`` finite, so that the
    free simulations' spread stays defined.
    """
    if not init > 2.0:
        raise ValueError(f"initial degrees of freedom must be > 2, got {init}")
    shape = (size,) if isinstance(size, int) else tuple(size)
    return numpyro.param(
        name, jnp.full(shape, init - 2.0), constraint=constraints.positive
    ) + 2.0


def student_t_expected_log_lik(
    y: jax.Array,
    f_mean: jax.Array,
    f_var: jax.Array,
    scale: jax.Array,
    df: jax.Array,
    degree: int = GAUSS_HERMITE_DEGREE,
) -> jax.Array:
    """``E_{N(f; μ, v)}[log St(y | f, σ, ν)]`` elementwise, by Gauss-Hermite.

    With nodes ``x_k`` and weights ``w_k`` of ``∫ e^{-x²} g(x) dx``:
    ``E g(f) ≈ Σ_k w_k g(μ + √(2v) x_k) / √π`` (exact for polynomials of degree
    ``2·degree − 1`` in f).

    Args:
        y, f_mean, f_var: broadcastable arrays, e.g. ``(P, N)``.
        scale: σ, the Student-t scale (not its standard deviation), e.g. ``(P, 1)``.
        df: ν, e.g. ``(P, 1)``.
        degree: quadrature nodes.
    """
    x, w = np.polynomial.hermite.hermgauss(degree)
    f = f_mean[..., None] + jnp.sqrt(2.0 * f_var)[..., None] * x
    logp = StudentT(df[..., None], f, scale[..., None]).log_prob(y[..., None])
    return jnp.sum(logp * w, axis=-1) / np.sqrt(np.pi)
