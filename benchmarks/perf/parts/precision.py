"""The ``precision`` part: collapse-to-exact ELBO with float32 kernel matrices."""

from __future__ import annotations

from perf.environment import set_precision
from perf.options import RunOptions
from perf.runner import run_worker


def work_precision(task: dict) -> dict:
    """Collapse-to-exact ELBO with the kernel matrices built in float32.

    Z = X and q(v) the exact posterior, so the float64 bound equals the exact log
    marginal likelihood; here ``K_zz``, ``K_zx`` are evaluated on float32 inputs
    and cast back (the float64 Cholesky, conditional and ELBO accumulate the rest).
    """
    import jax
    import jax.numpy as jnp
    import numpy as np

    set_precision("f64")
    import numpyro.distributions as dist

    from rgp_zoo.gp.conditional import conditional
    from rgp_zoo.gp.inducing import InducingPosterior, kl_to_prior
    from rgp_zoo.gp.kernels import get_kernel
    from rgp_zoo.gp.likelihoods import gaussian_expected_log_lik
    from rgp_zoo.gp.linalg import cholesky

    out = []
    k = get_kernel("rbf")
    for n, d, jit in ((15, 2, 1e-10), (200, 20, 1e-8)):
        rng = np.random.default_rng(0)
        X = jnp.asarray(rng.normal(size=(n, d)))
        y = jnp.asarray(
            np.sin(X @ rng.normal(size=d) / np.sqrt(d)) + 0.1 * rng.normal(size=n)
        )
        var, ls, noise = 0.7, jnp.full(d, 0.9 * np.sqrt(d)), 0.05
        exact = float(
            dist.MultivariateNormal(
                jnp.zeros(n), k(X, X, var, ls) + noise * jnp.eye(n)
            ).log_prob(y)
        )
        row = {"n": n, "d": d, "jitter": jit}
        for name, kdt in (("float64", jnp.float64), ("float32 kernel", jnp.float32)):
            Xk = X.astype(kdt)
            K = k(Xk, Xk, jnp.asarray(var, kdt), ls.astype(kdt)).astype(jnp.float64)
            K = 0.5 * (K + K.T)
            Lz = cholesky(K[None], jit)
            prec = jnp.eye(n) + Lz[0].T @ Lz[0] / noise
            S = jnp.linalg.inv(prec)
            m = S @ Lz[0].T @ y / noise
            L = jnp.linalg.cholesky(0.5 * (S + S.T))
            q = InducingPosterior(m[None], L[None], None, factor_is_tril=True)
            mean, v = conditional(
                K[None], jnp.diag(K)[None], Lz, q.loc, q.cov_factor, whiten=True
            )
            elbo = float(
                jnp.sum(gaussian_expected_log_lik(y[None], mean, v, noise))
                - jnp.sum(kl_to_prior(q, None))
            )
            row[name] = abs(elbo - exact) / abs(exact)
        out.append(row)
    jax.clear_caches()
    return {"rows": out}


def precision_sentence(rows: list[dict]) -> str:
    """The page's sentence on :func:`work_precision`'s rows."""
    return (
        "Collapse-to-exact (Z = X, q = exact posterior) relative error of "
        "the ELBO against the exact log marginal likelihood, kernel "
        "matrices built in float64 vs float32 (then cast; Cholesky, "
        "conditional and ELBO in float64): "
        + "; ".join(
            f"N={x['n']}, D={x['d']}: {x['float64']:.1e} vs "
            f"{x['float32 kernel']:.1e}"
            for x in rows
        )
        + "."
    )


def measure_precision(report: dict, opts: RunOptions) -> None:
    """Run the precision worker; ``report`` keeps (and the console shows) its text."""
    r = run_worker("precision", {}, 120, opts.env)
    if r["status"] == "ok":
        txt = precision_sentence(r["result"]["rows"])
        report["precision"] = txt
        print("\n" + txt)
