"""Gaussian likelihood terms."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpyro
from numpyro.distributions import constraints

__all__ = ["gaussian_expected_log_lik", "noise_variance"]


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
