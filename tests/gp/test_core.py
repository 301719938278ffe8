"""The shared sparse-GP core against exact references."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import numpyro.distributions as dist
import pytest
from numpyro.distributions.kl import kl_divergence
from numpyro.infer import TraceMeanField_ELBO

from rgp_zoo.gp.conditional import conditional
from rgp_zoo.gp.inducing import InducingPosterior, inducing_prior, kl_to_prior
from rgp_zoo.gp.kernels import InputBlocks, get_kernel
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.gp.likelihoods import gaussian_expected_log_lik
from rgp_zoo.gp.linalg import CholeskyError, cholesky
from rgp_zoo.models.gp_narx import GPNARX
from rgp_zoo.models.gp_narx import Config as NARXConfig

JIT = 1e-10  # relative jitter small enough that Z = X is exact to ~1e-9


@pytest.fixture
def problem():
    rng = np.random.default_rng(0)
    N, D = 15, 2
    X = rng.normal(size=(N, D))
    y = np.sin(X @ np.array([1.0, -0.5])) + 0.1 * rng.normal(size=N)
    return jnp.asarray(X), jnp.asarray(y), 0.7, jnp.array([0.9, 1.3]), 0.05


def _exact_posterior(K, Lz, y, noise, whiten):
    N = K.shape[0]
    if whiten:  # v ~ N(0, I), f = Aᵀ v = Lz v at Z = X
        prec = jnp.eye(N) + Lz.T @ Lz / noise
        S = jnp.linalg.inv(prec)
        m = S @ Lz.T @ y / noise
    else:
        G = jnp.linalg.solve(K + noise * jnp.eye(N), K)
        S = K - K @ G
        m = G.T @ y
    S = 0.5 * (S + S.T)
    return m, jnp.linalg.cholesky(S)


@pytest.mark.parametrize("whiten", [True, False])
def test_collapse_to_exact_lml(problem, whiten):
    X, y, var, ls, noise = problem
    k = get_kernel("rbf")
    K = k(X, X, var, ls)
    Lz = cholesky(K[None], JIT)
    m, L = _exact_posterior(K, Lz[0], y, noise, whiten)
    q = InducingPosterior(m[None], L[None], None, factor_is_tril=True)
    mean, v = conditional(K[None], jnp.diag(K)[None], Lz, q.loc, q.cov_factor,
                          whiten=whiten)
    elbo = jnp.sum(gaussian_expected_log_lik(y[None], mean, v, noise)) - jnp.sum(
        kl_to_prior(q, None if whiten else Lz))
    exact = dist.MultivariateNormal(jnp.zeros_like(y), K + noise * jnp.eye(len(y))
                                    ).log_prob(y)
    np.testing.assert_allclose(float(elbo), float(exact), rtol=1e-6)


def test_collapse_to_exact_through_numpyro_model(problem):
    """The GP-NARX model/guide pair under TraceMeanField_ELBO gives the same bound."""
    X, y, var, ls, noise = problem
    cfg = NARXConfig(lag_y=1, min_noise=0.0, gp=SparseGPConfig(
        num_inducing=X.shape[0], estimator="analytic", jitter=JIT))
    K = get_kernel("rbf")(X, X, var, ls)
    Lz = cholesky(K[None], JIT)
    m, L = _exact_posterior(K, Lz[0], y, noise, whiten=True)
    params = {"f/Z": X, "f/kernel/variance": jnp.asarray(var),
              "f/kernel/lengthscale": ls, "f/q_loc": m[None],
              "f/q_scale_tril": L[None], "noise": jnp.array([noise])}
    arch = GPNARX()
    batch = {"X": X, "Y": y[:, None]}
    loss = TraceMeanField_ELBO().loss(jax.random.PRNGKey(0), params, arch.model,
                                      arch.guide, batch, config=cfg, n_total=len(y))
    exact = dist.MultivariateNormal(jnp.zeros_like(y), K + noise * jnp.eye(len(y))
                                    ).log_prob(y)
    np.testing.assert_allclose(-float(loss), float(exact), rtol=1e-6)


def test_whitened_and_unwhitened_conditionals_agree(problem):
    X, y, var, ls, noise = problem
    rng = np.random.default_rng(1)
    k = get_kernel("matern52")
    Z = jnp.asarray(rng.normal(size=(6, 2)))
    Lz = cholesky(k(Z, Z, var, ls)[None], 1e-8)
    m_v = jnp.asarray(rng.normal(size=(2, 6)))
    R = jnp.tril(jnp.asarray(rng.normal(size=(2, 6, 6)))) * 0.3 + 0.5 * jnp.eye(6)
    Kzx, kxx = k(Z, X, var, ls)[None], k.diag(X, var, ls)[None]
    mw, vw = conditional(Kzx, kxx, Lz, m_v, R, whiten=True)
    # the same q expressed over u = Lz v
    m_u = jnp.einsum("mn,pn->pm", Lz[0], m_v)
    R_u = jnp.einsum("mn,pnk->pmk", Lz[0], R)
    mu, vu = conditional(Kzx, kxx, Lz, m_u, R_u, whiten=False)
    np.testing.assert_allclose(mw, mu, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(vw, vu, rtol=1e-7, atol=1e-10)
    _, cov = conditional(Kzx, k(X, X, var, ls)[None], Lz, m_v, R, whiten=True,
                         full_cov=True)
    np.testing.assert_allclose(jnp.diagonal(cov, axis1=-2, axis2=-1), vw, rtol=1e-8,
                               atol=1e-10)


def _families(rng, P, M):
    loc = jnp.asarray(rng.normal(size=(P, M)))
    tril = jnp.tril(jnp.asarray(rng.normal(size=(P, M, M)))) * 0.2 + 0.6 * jnp.eye(M)
    d = jnp.asarray(rng.uniform(0.1, 0.9, size=(P, M)))
    W = jnp.asarray(rng.normal(size=(P, M, 2))) * 0.4
    return {
        "full": InducingPosterior(loc, tril, None, factor_is_tril=True),
        "mean_field": InducingPosterior(loc, None, d),
        "low_rank": InducingPosterior(loc, W, d),
    }


@pytest.mark.parametrize("family", ["full", "mean_field", "low_rank"])
@pytest.mark.parametrize("whiten", [True, False])
def test_kl_matches_numpyro_kl_divergence(family, whiten):
    rng = np.random.default_rng(2)
    P, M = 3, 5
    q = _families(rng, P, M)[family]
    Z = jnp.asarray(rng.normal(size=(M, 2)))
    Lz = cholesky(get_kernel("rbf")(Z, Z, 1.3, jnp.array([0.8, 1.1]))[None], 1e-6)
    prior = inducing_prior(P, Lz, whiten)
    ours = kl_divergence(q, prior)  # dispatches to the registered closed form
    ref_q = dist.MultivariateNormal(q.loc, covariance_matrix=q.covariance_matrix)
    ref_p = dist.MultivariateNormal(
        jnp.zeros((P, M)), scale_tril=jnp.broadcast_to(
            jnp.eye(M) if whiten else Lz[0], (P, M, M)))
    np.testing.assert_allclose(ours, kl_divergence(ref_q, ref_p), rtol=1e-9)


def test_inducing_posterior_sampling_moments():
    rng = np.random.default_rng(3)
    q = _families(rng, 2, 4)["low_rank"]
    s = q.sample(jax.random.PRNGKey(0), (200_000,))
    np.testing.assert_allclose(s.mean(0), q.loc, atol=0.01)
    emp = jnp.einsum("spm,spn->pmn", s - q.loc, s - q.loc) / s.shape[0]
    np.testing.assert_allclose(emp, q.covariance_matrix, atol=0.01)


def test_elbo_gradient_matches_finite_differences(problem):
    X, y, var, ls, noise = problem
    k = get_kernel("rbf")
    rng = np.random.default_rng(4)
    Z = jnp.asarray(rng.normal(size=(5, 2)))
    R = jnp.tril(jnp.asarray(rng.normal(size=(1, 5, 5)))) * 0.1 + 0.3 * jnp.eye(5)

    def elbo(theta):
        ls_, m = theta[:2], theta[2:][None]
        Lz = cholesky(k(Z, Z, var, ls_)[None], 1e-6)
        mean, v = conditional(k(Z, X, var, ls_)[None], k.diag(X, var, ls_)[None], Lz,
                              m, R, whiten=True)
        q = InducingPosterior(m, R, None, factor_is_tril=True)
        return jnp.sum(gaussian_expected_log_lik(y[None], mean, v, noise)) - jnp.sum(
            kl_to_prior(q, None))

    theta = jnp.concatenate([ls, jnp.asarray(rng.normal(size=5))])
    g = jax.grad(elbo)(theta)
    h = 1e-6
    fd = np.array([(elbo(theta.at[i].add(h)) - elbo(theta.at[i].add(-h))) / (2 * h)
                   for i in range(theta.shape[0])])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", ["rbf", "matern52", "linear"])
def test_kernels_against_explicit_formulas(name):
    rng = np.random.default_rng(5)
    X1, X2 = rng.normal(size=(4, 3)), rng.normal(size=(5, 3))
    var, ls = 1.7, np.array([0.5, 1.0, 2.0])
    k = get_kernel(name)
    K = np.asarray(k(jnp.asarray(X1), jnp.asarray(X2), var, jnp.asarray(ls)))
    ref = np.empty((4, 5))
    for i in range(4):
        for j in range(5):
            r2 = np.sum(((X1[i] - X2[j]) / ls) ** 2)
            if name == "rbf":
                ref[i, j] = var * np.exp(-0.5 * r2)
            elif name == "matern52":
                r = np.sqrt(r2)
                ref[i, j] = var * (1 + np.sqrt(5) * r + 5 * r2 / 3) * np.exp(-np.sqrt(5) * r)
            else:
                ref[i, j] = var * np.sum(X1[i] * X2[j] / ls**2)
    np.testing.assert_allclose(K, ref, rtol=1e-10)
    np.testing.assert_allclose(
        k.diag(jnp.asarray(X1), var, jnp.asarray(ls)),
        np.diag(np.asarray(k(jnp.asarray(X1), jnp.asarray(X1), var, jnp.asarray(ls)))),
        rtol=1e-10)


def test_matern_gradient_finite_at_coincident_points():
    k = get_kernel("matern52")
    X = jnp.zeros((2, 2))
    g = jax.grad(lambda x: jnp.sum(k(x, X, 1.0, jnp.ones(2))))(X)
    assert bool(jnp.all(jnp.isfinite(g)))


def test_cholesky_escalates_then_raises():
    K = jnp.array([[1.0, 1.0], [1.0, 1.0]])  # singular: fixed by jitter
    L = cholesky(K, 1e-12)
    assert bool(jnp.all(jnp.isfinite(L)))
    bad = jnp.array([[1.0, 2.0], [2.0, 1.0]])  # indefinite: no jitter helps
    with pytest.raises(CholeskyError, match=r"2x2 matrix .* jitter 1e-06, 1e-05"):
        cholesky(bad, 1e-6, max_tries=3)


def test_shared_and_per_output_kernels_agree(problem):
    """Per-output kernels set to identical values reproduce the shared layer."""
    X, y, var, ls, noise = problem
    k = get_kernel("rbf")
    rng = np.random.default_rng(6)
    Z = jnp.asarray(rng.normal(size=(4, 2)))
    m = jnp.asarray(rng.normal(size=(3, 4)))
    d = jnp.full((3, 4), 0.2)
    Lz = cholesky(k(Z, Z, var, ls)[None], 1e-6)
    shared = conditional(k(Z, X, var, ls)[None], k.diag(X, var, ls)[None], Lz, m, None,
                         d, whiten=True)
    rep = lambda a: jnp.broadcast_to(a, (3,) + a.shape[1:])  # noqa: E731
    per = conditional(rep(k(Z, X, var, ls)[None]), rep(k.diag(X, var, ls)[None]),
                      rep(Lz), m, None, d, whiten=True)
    np.testing.assert_allclose(shared[0], per[0], rtol=1e-12)
    np.testing.assert_allclose(shared[1], per[1], rtol=1e-12)


def test_quadratic_traces_and_their_gradient_match_the_einsum():
    """The custom reverse pass of tr(F_pᵀ H F_p) against autodiff and differences."""
    from rgp_zoo.gp.linalg import quadratic_traces

    rng = np.random.default_rng(5)
    A = rng.normal(size=(7, 12))
    H = jnp.asarray(A @ A.T)  # symmetric, as G = A Aᵀ is
    F = jnp.asarray(np.tril(rng.normal(size=(4, 7, 7))))
    c = jnp.asarray(rng.normal(size=4))

    def mine(H, F):
        return jnp.sum(c * quadratic_traces(H, F))

    def reference(H, F):
        return jnp.sum(c * jnp.einsum("pmk,ml,plk->p", F, H, F))

    np.testing.assert_allclose(quadratic_traces(H, F),
                               jnp.einsum("pmk,ml,plk->p", F, H, F), rtol=1e-13)
    got = jax.jit(jax.grad(mine, argnums=(0, 1)))(H, F)
    want = jax.grad(reference, argnums=(0, 1))(H, F)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12)
    # a non-square factor (low-rank family) and central differences along F
    F2 = jnp.asarray(rng.normal(size=(3, 7, 2)))
    E = jnp.asarray(rng.normal(size=F2.shape))
    h = 1e-6

    def f2(F):
        return jnp.sum(c[:3] * quadratic_traces(H, F))

    fd = (f2(F2 + h * E) - f2(F2 - h * E)) / (2 * h)
    np.testing.assert_allclose(jnp.sum(jax.grad(f2)(F2) * E), fd, rtol=1e-7)


@pytest.mark.parametrize("name", ["rbf", "matern52", "linear"])
def test_input_blocks_equal_the_concatenated_inputs(name):
    """Column blocks give the kernel of the concatenation, and the same gradients;
    in the blocked program the data block's input cotangent is never formed."""
    rng = np.random.default_rng(7)
    latent, data = rng.standard_normal((30, 3)), rng.standard_normal((30, 9))
    Z = jnp.asarray(rng.standard_normal((6, 12)))
    ls, var = jnp.asarray(rng.uniform(0.5, 2.0, 12)), 1.3
    k = get_kernel(name)

    def loss(h, Z, ls, blocked):
        X = InputBlocks((h, jnp.asarray(data))) if blocked else jnp.concatenate(
            [h, jnp.asarray(data)], -1)
        Kzx, kxx = k(Z, X, var, ls), k.diag(X, var, ls)
        return jnp.sum(jnp.sin(Kzx)) + jnp.sum(kxx**2) + jnp.sum(k(X, Z, var, ls) ** 2)

    args = (jnp.asarray(latent), Z, ls)
    np.testing.assert_allclose(loss(*args, True), loss(*args, False), rtol=1e-12)
    got = jax.grad(loss, argnums=(0, 1, 2))(*args, True)
    want = jax.grad(loss, argnums=(0, 1, 2))(*args, False)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-10, atol=1e-12)
    blocks = InputBlocks((args[0], jnp.asarray(data)))
    assert blocks.shape == (30, 12) and blocks.dtype == jnp.float64
    np.testing.assert_array_equal(blocks.concatenate(), np.concatenate([latent, data], -1))
    # the reverse pass of the blocked kernel has no (30, 12)-wide input cotangent
    def hlo(blocked):
        grad = jax.grad(lambda h, Z, ls: loss(h, Z, ls, blocked))
        return jax.jit(grad).lower(*args).compile().as_text()

    assert "f64[30,12]" not in hlo(True)
    assert "f64[30,12]" in hlo(False)


def test_layer_posterior_matches_the_eager_factors_and_escalates_jitter():
    """The jitted prediction cache equals the factors computed op by op, and a
    kernel matrix the one-jitter factor fails on goes through cholesky's
    escalating jitter (as the eager code did)."""
    from rgp_zoo.gp.posterior import layer_posterior

    rng = np.random.default_rng(7)
    cfg = SparseGPConfig(num_inducing=5, q_family="mean_field", jitter=1e-6)
    params = {"f/Z": rng.normal(size=(5, 3)), "f/kernel/variance": np.array(1.3),
              "f/kernel/lengthscale": np.array([0.7, 1.1, 2.0]),
              "f/q_loc": rng.normal(size=(2, 5)), "f/q_scale": np.full((2, 5), 0.2)}
    post = layer_posterior(params, "f", 2, cfg)
    K = get_kernel("rbf")(params["f/Z"], params["f/Z"], 1.3, params["f/kernel/lengthscale"])
    L = cholesky(jnp.asarray(K), 1e-6)
    np.testing.assert_allclose(post.Lz[0], L, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(post.Lz_inv[0], np.linalg.inv(L), rtol=1e-9)
    # five identical inducing points: singular K, which 1e-16 relative jitter
    # cannot factor; the eager fallback escalates it
    from rgp_zoo.gp.linalg import add_jitter

    singular = jnp.full((5, 5), 1.3)
    assert not np.all(np.isfinite(jnp.linalg.cholesky(add_jitter(singular, 1e-16))))
    bad = dict(params, **{"f/Z": np.zeros((5, 3))})
    post = layer_posterior(bad, "f", 2, dataclasses.replace(cfg, jitter=1e-16))
    assert np.all(np.isfinite(post.Lz_inv))
    ref = cholesky(singular, 1e-16)  # escalated
    np.testing.assert_allclose(post.Lz[0], ref, rtol=1e-12)


@pytest.mark.parametrize("estimator", ["analytic", "sampled_u"])
@pytest.mark.parametrize("family", ["full", "mean_field", "low_rank"])
def test_layer_projection_by_inverse_factor_equals_the_cholesky_conditional(
    family, estimator
):
    """A whitened layer with one kernel matrix projects with ``L_z⁻¹`` as a matrix
    (``sparse_gp_model``); its moments, summed or not, and their gradients with
    respect to Z and the lengthscales are those of
    :func:`conditional` with the Cholesky factor and triangular solves."""
    from numpyro.handlers import seed, substitute

    from rgp_zoo.gp.layer import sparse_gp_model

    rng = np.random.default_rng(8)
    P, M, D = 3, 7, 4
    X = jnp.asarray(rng.normal(size=(13, D)))
    cfg = SparseGPConfig(num_inducing=M, q_family=family, q_rank=2,
                         estimator=estimator)
    q = _families(rng, P, M)[family]
    params = {"Z": jnp.asarray(rng.normal(size=(M, D))), "kernel/variance": 1.3,
              "kernel/lengthscale": jnp.asarray(rng.uniform(0.8, 2.0, size=D)),
              "u": jnp.asarray(rng.normal(size=(P, M))), "q_loc": q.loc}
    if family == "full":
        params["q_scale_tril"] = q.cov_factor
    elif family == "mean_field":
        params["q_scale"] = jnp.sqrt(q.cov_diag)
    else:
        params["q_cov_factor"], params["q_cov_diag"] = q.cov_factor, q.cov_diag

    def layer(p, summed):  # noqa: ANN001, ANN202
        return substitute(seed(sparse_gp_model, 0), data=p)(
            X, d_out=P, config=cfg, summed_var=summed)

    def reference(p, summed):  # noqa: ANN001, ANN202
        k = get_kernel("rbf")
        ls = p["kernel/lengthscale"]
        Lz = cholesky(k(p["Z"], p["Z"], p["kernel/variance"], ls)[None], cfg.jitter)
        Kzx, kxx = k(p["Z"], X, p["kernel/variance"], ls)[None], k.diag(
            X, p["kernel/variance"], ls)[None]
        if estimator == "sampled_u":
            return conditional(Kzx, kxx, Lz, p["u"], whiten=True, summed_var=summed)
        qp = InducingPosterior(
            p["q_loc"],
            p.get("q_scale_tril", p.get("q_cov_factor")),
            p["q_scale"] ** 2 if "q_scale" in p else p.get("q_cov_diag"),
            factor_is_tril=family == "full")
        return conditional(Kzx, kxx, Lz, qp.loc, qp.cov_factor, qp.cov_diag,
                           whiten=True, summed_var=summed)

    for summed in (False, True):
        for got, ref in zip(layer(params, summed), reference(params, summed),
                            strict=True):
            np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-13)
        weights = jnp.asarray(rng.normal(size=(2, P, 13)))

        def scalar(fn, Z, ls, summed=summed, w=weights):  # noqa: ANN001, ANN202
            mean, var = fn(dict(params, **{"Z": Z, "kernel/lengthscale": ls}), summed)
            w_var = w[1] if var.ndim == 2 else w[1, :, 0]
            return jnp.sum(w[0] * mean) + jnp.sum(w_var * var)

        got = jax.grad(lambda Z, ls: scalar(layer, Z, ls), (0, 1))(
            params["Z"], params["kernel/lengthscale"])
        ref = jax.grad(lambda Z, ls: scalar(reference, Z, ls), (0, 1))(
            params["Z"], params["kernel/lengthscale"])
        for g, r in zip(got, ref, strict=True):
            np.testing.assert_allclose(g, r, rtol=1e-9, atol=1e-11)


def _scatters(hlo: str) -> int:
    """Scatter instructions in compiled HLO text (not names in its metadata)."""
    import re

    return len(re.findall(r"\sscatter\(", hlo))


def test_softplus_tril_transform_is_numpyros_without_scatter():
    """q(u)'s ``full`` factor: the same map, inverse, log-Jacobian and gradients as
    NumPyro's ``SoftplusLowerCholeskyTransform`` on the same unconstrained layout,
    and no scatter in the compiled gradient (XLA's CPU backend without fusion
    emitters runs each scatter as a loop over its elements)."""
    from numpyro.distributions.transforms import (
        SoftplusLowerCholeskyTransform,
        biject_to,
    )

    from rgp_zoo.gp.inducing import SoftplusTrilTransform, softplus_tril

    ours, theirs = biject_to(softplus_tril), SoftplusLowerCholeskyTransform()
    assert isinstance(ours, SoftplusTrilTransform)
    x = jnp.asarray(np.random.default_rng(9).normal(size=(3, 2, 21)))  # n = 6
    y = ours(x)
    np.testing.assert_array_equal(y, theirs(x))
    assert softplus_tril.check(y).all()
    np.testing.assert_allclose(ours.inv(y), theirs.inv(y), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(ours.inv(y), x, rtol=1e-12, atol=1e-13)
    np.testing.assert_array_equal(ours.log_abs_det_jacobian(x, y),
                                  theirs.log_abs_det_jacobian(x, y))
    w = jnp.asarray(np.random.default_rng(10).normal(size=(3, 2, 6, 6)))

    def loss(t, x):  # noqa: ANN001, ANN202
        L = t(x)
        return jnp.sum(w * L) + jnp.sum(jnp.log(jnp.diagonal(L, axis1=-2, axis2=-1)))

    g = jax.grad(lambda x: loss(ours, x))
    np.testing.assert_allclose(g(x), jax.grad(lambda x: loss(theirs, x))(x), rtol=1e-14)
    assert not _scatters(jax.jit(g).lower(x).compile().as_text())


def test_diagonal_and_strict_lower_placement_reverse_passes():
    """``linalg.diagonal`` and ``linalg.place_strict_lower``: values and gradients of
    ``jnp.diagonal`` and of NumPyro's ``vec_to_tril_matrix``, with no scatter."""
    from numpyro.distributions.util import vec_to_tril_matrix

    from rgp_zoo.gp.linalg import diagonal, place_strict_lower

    rng = np.random.default_rng(11)
    X = jnp.asarray(rng.normal(size=(4, 5, 5)))
    t = jnp.asarray(rng.normal(size=(4, 10)))
    w, v = jnp.asarray(rng.normal(size=(4, 5))), jnp.asarray(rng.normal(size=(4, 5, 5)))
    np.testing.assert_array_equal(diagonal(X), jnp.diagonal(X, axis1=-2, axis2=-1))
    np.testing.assert_array_equal(place_strict_lower(t, 5), vec_to_tril_matrix(t, -1))
    pairs = (
        (lambda X: jnp.sum(w * diagonal(X) ** 2),
         lambda X: jnp.sum(w * jnp.diagonal(X, axis1=-2, axis2=-1) ** 2), X),
        (lambda t: jnp.sum(v * place_strict_lower(t, 5) ** 2),
         lambda t: jnp.sum(v * vec_to_tril_matrix(t, -1) ** 2), t),
    )
    for ours, ref, arg in pairs:
        np.testing.assert_allclose(jax.grad(ours)(arg), jax.grad(ref)(arg), rtol=1e-14)
        assert not _scatters(jax.jit(jax.grad(ours)).lower(arg).compile().as_text())
