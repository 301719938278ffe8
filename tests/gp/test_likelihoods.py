"""Likelihood terms against references: the Gaussian closed form, Monte Carlo,
and NumPyro's own Student-t density."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import pytest
from numpyro.distributions import StudentT

from rgp_zoo.gp.likelihoods import (
    gaussian_expected_log_lik,
    student_t_df,
    student_t_expected_log_lik,
)

Y = jnp.array([[0.3, -1.2, 2.5], [0.0, 0.7, -4.0]])        # (P=2, N=3)
MU = jnp.array([[0.1, -1.0, 0.5], [0.2, 0.4, 0.0]])
VAR = jnp.array([[0.05, 0.3, 0.01], [1e-4, 0.8, 0.2]])
SCALE = jnp.array([[0.2], [0.5]])                          # (P, 1)


def _adaptive_quadrature(log_density, y, mu, var):
    """E_{N(f; mu, var)}[log_density(y, f)] by scipy's adaptive quadrature."""
    from scipy import integrate, stats

    sd = np.sqrt(var)
    val, _ = integrate.quad(
        lambda f: stats.norm.pdf(f, mu, sd) * log_density(y, f),
        mu - 12 * sd, mu + 12 * sd, epsabs=1e-12, epsrel=1e-12, limit=200)
    return val


@pytest.mark.parametrize("kind", ["gaussian", "student_t"])
def test_expected_log_lik_matches_adaptive_quadrature(kind):
    from scipy import stats

    df = np.array([[3.0], [8.0]])
    if kind == "gaussian":
        got = gaussian_expected_log_lik(Y, MU, VAR, SCALE**2)
    else:
        got = student_t_expected_log_lik(Y, MU, VAR, SCALE, jnp.asarray(df))
    want = np.empty(Y.shape)
    for p in range(Y.shape[0]):
        for n in range(Y.shape[1]):
            s, d = float(SCALE[p, 0]), df[p, 0]
            dens = ((lambda y, f, s=s: stats.norm.logpdf(y, f, s)) if kind == "gaussian"
                    else (lambda y, f, s=s, d=d: stats.t.logpdf(y, d, f, s)))
            want[p, n] = _adaptive_quadrature(dens, float(Y[p, n]), float(MU[p, n]),
                                              float(VAR[p, n]))
    # 40 Gauss-Hermite nodes against an adaptive integral: log St is no
    # polynomial, and at [0, 1] (q(f)'s sd 2.7x the scale, ν = 3) the rule is
    # off by 7e-5 relative; elsewhere by < 1e-7
    np.testing.assert_allclose(got, want, rtol=1e-9 if kind == "gaussian" else 1e-4)


def test_student_t_quadrature_is_exact_at_zero_variance_and_gaussian_at_large_df():
    df = jnp.full((2, 1), 4.0)
    np.testing.assert_allclose(
        student_t_expected_log_lik(Y, MU, jnp.zeros_like(VAR), SCALE, df),
        StudentT(df, MU, SCALE).log_prob(Y), rtol=1e-12)
    big = jnp.full((2, 1), 1e7)
    np.testing.assert_allclose(student_t_expected_log_lik(Y, MU, VAR, SCALE, big),
                               gaussian_expected_log_lik(Y, MU, VAR, SCALE**2),
                               rtol=1e-5)


def test_student_t_quadrature_gradient_matches_finite_differences():
    df = jnp.array([[3.0], [6.0]])

    def total(mu, var):
        return jnp.sum(student_t_expected_log_lik(Y, mu, var, SCALE, df))

    g_mu, g_var = jax.grad(total, argnums=(0, 1))(MU, VAR)
    h = 1e-6
    e = jnp.zeros_like(MU).at[1, 2].set(h)
    np.testing.assert_allclose(g_mu[1, 2], (total(MU + e, VAR) - total(MU - e, VAR)) / (2 * h),
                               rtol=1e-6)
    d = jnp.zeros_like(VAR).at[0, 1].set(h)
    np.testing.assert_allclose(g_var[0, 1], (total(MU, VAR + d) - total(MU, VAR - d)) / (2 * h),
                               rtol=1e-6)


def test_student_t_df_is_above_two():
    with numpyro.handlers.seed(rng_seed=0), numpyro.handlers.trace() as tr:
        df = student_t_df("df", 3, 5.0)
    np.testing.assert_allclose(df, 5.0)
    np.testing.assert_allclose(tr["df"]["value"], 3.0)
    with pytest.raises(ValueError, match="must be > 2"):
        student_t_df("df", 3, 2.0)
