"""The optimised GP-NARX step computes the same ELBO as a straightforward reference.

The step that ``fit_svi`` runs uses the rewritten kernel (weights on the inducing
side), the summed-variance conditional (``Σ_n var`` from ``A Aᵀ`` instead of
per-point q terms) and a cached, donated jitted step. The reference below is the
textbook composition written out densely in NumPy: explicit ``K_zz⁻¹``, per-point
marginal variances, the q(u) moments mapped to u when whitened, and NumPyro's own
``MultivariateNormal`` KL. Float64; the tolerance 1e-10 is relative (the two
differ only in rounding: ~1e-14 measured).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import numpyro.distributions as dist
import pytest
from numpyro import handlers
from numpyro.distributions.kl import kl_divergence
from numpyro.infer import TraceMeanField_ELBO

from rgp_zoo._fast.keys import KeyPool, pooled_keys
from rgp_zoo.gp.kernels import get_kernel
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.infer.config import TrainConfig
from rgp_zoo.infer.svi_setup import prepare_svi, svi_loss
from rgp_zoo.models.gp_narx import GPNARX, Config

RTOL = 1e-10
N, D, P, M, B = 40, 6, 3, 7, 16


def _rbf(X1, X2, var, ls):
    d2 = ((X1[:, None, :] - X2[None, :, :]) / ls) ** 2
    return var * np.exp(-0.5 * d2.sum(-1))


def _problem(seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(N, D))
    Y = np.sin(X[:, :P]) + 0.1 * rng.normal(size=(N, P))
    return X, Y, rng


def _params(rng, cfg: Config):
    gp = cfg.gp
    kb = () if gp.share_kernel else (P,)
    params = {
        "f/Z": rng.normal(size=(M, D)),
        "f/kernel/variance": rng.uniform(0.5, 1.5, size=kb),
        "f/kernel/lengthscale": rng.uniform(0.8, 2.0, size=kb + (D,)),
        "f/q_loc": 0.5 * rng.normal(size=(P, M)),
        "noise": rng.uniform(0.05, 0.2, size=P),
    }
    if gp.q_family == "full":
        L = np.tril(0.2 * rng.normal(size=(P, M, M)), -1)
        params["f/q_scale_tril"] = L + np.eye(M) * rng.uniform(0.3, 0.8, size=(P, M, 1))
    elif gp.q_family == "mean_field":
        params["f/q_scale"] = rng.uniform(0.2, 0.7, size=(P, M))
    else:
        params["f/q_cov_factor"] = 0.3 * rng.normal(size=(P, M, gp.q_rank))
        params["f/q_cov_diag"] = rng.uniform(0.05, 0.4, size=(P, M))
    return params


def _q_moments(params, family):
    m = params["f/q_loc"]
    if family == "full":
        L = params["f/q_scale_tril"]
        S = L @ np.swapaxes(L, -1, -2)
    elif family == "mean_field":
        S = np.stack([np.diag(s**2) for s in params["f/q_scale"]])
    else:
        F = params["f/q_cov_factor"]
        S = F @ np.swapaxes(F, -1, -2) + np.stack(
            [np.diag(d) for d in params["f/q_cov_diag"]]
        )
    return m, S


def reference_neg_elbo(params, X, Y, cfg: Config, n_total, u=None):
    """``−ELBO`` by the dense textbook formulas (NumPy, float64)."""
    gp = cfg.gp
    m_q, S_q = _q_moments(params, gp.q_family)
    Z, noise = params["f/Z"], params["noise"] + cfg.min_noise
    ell, kl = 0.0, 0.0
    for p in range(P):
        var = np.broadcast_to(params["f/kernel/variance"], (P,))[p]
        ls = np.broadcast_to(params["f/kernel/lengthscale"], (P, D))[p]
        Kzz = _rbf(Z, Z, var, ls)
        Kzz = Kzz + gp.jitter * np.mean(np.diag(Kzz)) * np.eye(M)
        Kzx, kxx = _rbf(Z, X, var, ls), np.full(X.shape[0], var)
        Kinv = np.linalg.inv(Kzz)
        Lz = np.linalg.cholesky(Kzz)
        # q over u (whitened q is over v = Lz⁻¹ u)
        T = Lz if gp.whiten else np.eye(M)
        mu_u, S_u = T @ m_q[p], T @ S_q[p] @ T.T
        Qxx = np.einsum("mn,mk,kn->n", Kzx, Kinv, Kzx)
        if u is None:  # analytic: q(f)
            f_mean = Kzx.T @ Kinv @ mu_u
            f_var = kxx - Qxx + np.einsum("mn,mk,kl,ln->n", Kzx, Kinv, S_u @ Kinv, Kzx)
        else:  # sampled u: p(f | u)
            f_mean = Kzx.T @ Kinv @ (T @ u[p])
            f_var = kxx - Qxx
        ell += np.sum(
            -0.5
            * (
                np.log(2 * np.pi * noise[p])
                + ((Y[:, p] - f_mean) ** 2 + f_var) / noise[p]
            )
        )
        prior_cov = np.eye(M) if gp.whiten else Kzz
        kl += float(
            kl_divergence(
                dist.MultivariateNormal(
                    jnp.asarray(m_q[p]), covariance_matrix=jnp.asarray(S_q[p])
                ),
                dist.MultivariateNormal(
                    jnp.zeros(M), covariance_matrix=jnp.asarray(prior_cov)
                ),
            )
        )
    return -(n_total / X.shape[0] * ell - kl)


def _ours(params, X, Y, cfg, n_total, u=None):
    arch = GPNARX()
    guide = (
        arch.guide
        if u is None
        else handlers.substitute(arch.guide, data={"f/u": jnp.asarray(u)})
    )
    return float(
        TraceMeanField_ELBO().loss(
            jax.random.PRNGKey(0),
            {k: jnp.asarray(v) for k, v in params.items()},
            arch.model,
            guide,
            {"X": jnp.asarray(X), "Y": jnp.asarray(Y)},
            config=cfg,
            n_total=n_total,
        )
    )


@pytest.mark.parametrize("estimator", ["analytic", "sampled_u"])
@pytest.mark.parametrize("family", ["full", "mean_field", "low_rank"])
@pytest.mark.parametrize("whiten", [True, False])
@pytest.mark.parametrize("share_kernel", [True, False])
def test_elbo_matches_the_dense_reference(estimator, family, whiten, share_kernel):
    X, Y, rng = _problem()
    cfg = Config(
        lag_y=1,
        gp=SparseGPConfig(
            num_inducing=M,
            estimator=estimator,
            q_family=family,
            whiten=whiten,
            share_kernel=share_kernel,
            q_rank=2,
        ),
    )
    params = _params(rng, cfg)
    u = 0.7 * rng.normal(size=(P, M)) if estimator == "sampled_u" else None
    Xb, Yb = X[:B], Y[:B]
    ref = reference_neg_elbo(params, Xb, Yb, cfg, N, u)
    ours = _ours(params, Xb, Yb, cfg, N, u)
    np.testing.assert_allclose(ours, ref, rtol=RTOL)


@pytest.mark.parametrize("estimator", ["analytic", "sampled_u"])
def test_compiled_fit_step_loss_matches_the_reference(estimator):
    """The loss the cached, donated step returns is the reference ELBO of its batch."""
    X, Y, rng = _problem(1)
    cfg = Config(lag_y=1, gp=SparseGPConfig(num_inducing=M, estimator=estimator))
    setup = prepare_svi(
        GPNARX(), {"X": X, "Y": Y}, cfg, TrainConfig(batch_size=B), seed=3
    )
    params = {k: np.asarray(v) for k, v in setup.constrain(setup.state).items()}
    idx = rng.permutation(N)[:B].astype(np.int32)
    key = np.asarray(jax.random.PRNGKey(11))
    mask = setup.freeze_mask()
    # the loss the step differentiates, as the benchmarks compile it (before the
    # step donates the parameters)
    direct = svi_loss(GPNARX(), cfg, setup.n_total, TraceMeanField_ELBO())(
        setup.unpack(setup.state), jnp.asarray(key),
        {"X": jnp.asarray(X[idx]), "Y": jnp.asarray(Y[idx])}, setup.transforms)
    _, _, loss = setup.step(
        setup.state,
        setup.opt_state,
        key,
        setup.data,
        idx,
        0.01,
        mask,
        setup.transforms,
    )
    np.testing.assert_allclose(float(loss), float(direct), rtol=RTOL)
    if estimator == "analytic":
        ref = reference_neg_elbo(params, X[idx], Y[idx], cfg, N)
        np.testing.assert_allclose(float(loss), ref, rtol=RTOL)
    else:
        # same key, same draw (the step's sites take their keys from a KeyPool of
        # its key): the jitted step's loss equals NumPyro's eager ELBO
        pool = KeyPool(jnp.asarray(key))
        eager = TraceMeanField_ELBO().loss(
            jnp.asarray(key),
            {k: jnp.asarray(v) for k, v in params.items()},
            pooled_keys(GPNARX().model, pool),
            pooled_keys(GPNARX().guide, pool),
            {"X": jnp.asarray(X[idx]), "Y": jnp.asarray(Y[idx])},
            config=cfg,
            n_total=N,
        )
        np.testing.assert_allclose(float(loss), float(eager), rtol=RTOL)


def _naive_sqdist(X1, X2, ls):
    a, b = X1 / ls, X2 / ls
    return jnp.maximum(
        jnp.sum(a * a, -1)[:, None] + jnp.sum(b * b, -1)[None, :] - 2.0 * a @ b.T, 0.0
    )


@pytest.mark.parametrize("name", ["rbf", "matern52", "linear"])
@pytest.mark.parametrize("shapes", [(7, 30), (30, 7)])
def test_kernel_gradients_match_the_naive_formulation(name, shapes):
    """Weights on the smaller operand change no value or gradient (inputs too)."""
    rng = np.random.default_rng(2)
    X1 = jnp.asarray(rng.normal(size=(shapes[0], 4)))
    X2 = jnp.asarray(rng.normal(size=(shapes[1], 4)))
    ls = jnp.asarray(rng.uniform(0.5, 2.0, size=4))
    G = jnp.asarray(rng.normal(size=shapes))
    k = get_kernel(name)

    def naive(X1, X2, ls):
        d2 = _naive_sqdist(X1, X2, ls)
        if name == "rbf":
            return 1.3 * jnp.exp(-0.5 * d2)
        if name == "linear":
            return 1.3 * (X1 / ls) @ (X2 / ls).T
        r = jnp.sqrt(d2)
        return (
            1.3 * (1 + jnp.sqrt(5.0) * r + 5.0 / 3.0 * d2) * jnp.exp(-jnp.sqrt(5.0) * r)
        )

    f_ours = lambda *a: jnp.sum(G * k(a[0], a[1], 1.3, a[2]))  # noqa: E731
    f_ref = lambda *a: jnp.sum(G * naive(*a))  # noqa: E731
    np.testing.assert_allclose(f_ours(X1, X2, ls), f_ref(X1, X2, ls), rtol=1e-12)
    for g1, g2 in zip(
        jax.grad(f_ours, argnums=(0, 1, 2))(X1, X2, ls),
        jax.grad(f_ref, argnums=(0, 1, 2))(X1, X2, ls),
        strict=True,
    ):
        np.testing.assert_allclose(g1, g2, rtol=1e-9, atol=1e-11)
