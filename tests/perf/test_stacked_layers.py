"""The stacked-layers experiment of ``benchmarks/perf_skeleton.py`` stays one computation.

``benchmarks/stacked_layers.py`` is benchmark code (measured slower than the
per-joint loop, so not in the library), but the published comparison is only
meaningful while it declares the same sites and moments as the library's layer.
"""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import pytest
from numpyro.handlers import seed, substitute, trace

from rgp_zoo.gp.layer import SparseGPConfig, sparse_gp_model
from rgp_zoo.gp.linalg import cholesky, solve_lower

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from stacked_layers import inverse_cholesky, stacked_sparse_gp_model  # noqa: E402


def test_inverse_cholesky_and_its_gradient_match_autodiff_of_the_factor():
    """L⁻¹ and the hand-written reverse pass against JAX's Cholesky + solve."""
    rng = np.random.default_rng(3)
    B = rng.normal(size=(8, 8))
    K = jnp.asarray(B @ B.T + 0.5 * np.eye(8))
    R = jnp.asarray(rng.normal(size=(8, 5)))
    W = jnp.asarray(rng.normal(size=(8, 5)))

    def mine(K, R):
        return jnp.sum(W * (inverse_cholesky(K, 1e-6) @ R) ** 2)

    def reference(K, R):
        return jnp.sum(W * solve_lower(cholesky(K, 1e-6), R) ** 2)

    np.testing.assert_allclose(jax.jit(mine)(K, R), reference(K, R), rtol=1e-13)
    got = jax.jit(jax.grad(mine, argnums=(0, 1)))(K, R)
    want = jax.jit(jax.grad(reference, argnums=(0, 1)))(K, R)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-11, atol=1e-13)
    # and against central finite differences along a symmetric direction
    E = jnp.asarray(rng.normal(size=(8, 8)))
    E = 0.5 * (E + E.T)
    h = 1e-6
    fd = (mine(K + h * E, R) - mine(K - h * E, R)) / (2 * h)
    np.testing.assert_allclose(jnp.sum(got[0] * E), fd, rtol=1e-7)
    # concrete input: the jitter escalates as cholesky's does
    singular = jnp.ones((4, 4))
    assert np.all(np.isfinite(inverse_cholesky(singular, 1e-12)))


@pytest.mark.parametrize("family", ["mean_field", "low_rank", "full"])
def test_stacked_layers_equal_one_layer_at_a_time(family):
    """G layers of different input widths as one stack: same sites, same moments."""

    cfg = SparseGPConfig(num_inducing=6, q_family=family, q_rank=2,
                         estimator="analytic")
    rng = np.random.default_rng(4)
    widths, P, N = (3, 5, 2), 2, 11
    Xs = [jnp.asarray(rng.normal(size=(N, d))) for d in widths]
    prefixes = [f"layer{g}/f" for g in range(len(widths))]
    params = {}
    for g, d in enumerate(widths):
        pre = prefixes[g]
        params[f"{pre}/Z"] = rng.normal(size=(6, d))
        params[f"{pre}/kernel/variance"] = np.array(0.5 + g)
        params[f"{pre}/kernel/lengthscale"] = rng.uniform(0.5, 2.0, size=d)
        params[f"{pre}/q_loc"] = rng.normal(size=(P, 6))
        if family == "mean_field":
            params[f"{pre}/q_scale"] = rng.uniform(0.1, 1.0, size=(P, 6))
        elif family == "low_rank":
            params[f"{pre}/q_cov_factor"] = 0.3 * rng.normal(size=(P, 6, 2))
            params[f"{pre}/q_cov_diag"] = rng.uniform(0.1, 1.0, size=(P, 6))
        else:
            params[f"{pre}/q_scale_tril"] = np.tril(0.3 * rng.normal(size=(P, 6, 6))) \
                + np.eye(6)

    def stacked():
        return stacked_sparse_gp_model(Xs, prefixes, d_out=P, config=cfg)

    def one_at_a_time():
        out = []
        for X, pre in zip(Xs, prefixes, strict=True):
            with numpyro.handlers.scope(prefix=pre):
                out.append(sparse_gp_model(X, d_out=P, config=cfg, summed_var=True))
        return jnp.stack([m for m, _ in out]), jnp.stack([v for _, v in out])

    def run(fn):
        tr = trace(substitute(seed(fn, 0), data=params)).get_trace()
        sites = {k: (v["type"], jnp.shape(v["value"])) for k, v in tr.items()}
        return substitute(seed(fn, 0), data=params)(), sites

    (mean, var), sites = run(stacked)
    (ref_mean, ref_var), ref_sites = run(one_at_a_time)
    assert sites == ref_sites
    assert mean.shape == (3, P, N) and var.shape == (3, P)
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(var, ref_var, rtol=1e-10)
