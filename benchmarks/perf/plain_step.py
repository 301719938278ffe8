"""The hand-written plain-JAX SVGP step: the expert's baseline of the step table."""

from __future__ import annotations


def plain_loss(p, eps, Xb, Yb, *, n_total, estimator, min_noise, jitter):  # noqa: ANN001, ANN201
    """Negative ELBO of a P-output SVGP, written out in plain JAX (the baseline).

    Shared ARD-RBF kernel and Z, whitened q(v_p) = N(m_p, L_p L_p^T), Gaussian
    noise per output; the same estimator, parameterisation (exp for positives,
    softplus diagonal for L) and minibatch scaling as rgp_zoo's GP-NARX. ``eps``
    ``(P, M)`` is the standard-normal draw of ``sampled_u`` (unused by ``analytic``).
    """
    import jax
    import jax.numpy as jnp

    ls = jnp.exp(p["log_ls"])
    var = jnp.exp(p["log_var"])
    noise = jnp.exp(p["log_noise"]) + min_noise
    Z, m, raw = p["Z"], p["q_loc"], p["q_tril_raw"]
    M, B = Z.shape[0], Xb.shape[0]
    w = 1.0 / (ls * ls)
    zw = Z * w  # scale the small operand only: the gradient needs G @ X, not X / ls

    def sqdist(Xa):  # (M, n)
        d2 = (
            jnp.sum(Z * zw, -1)[:, None]
            + jnp.sum(Xa * Xa * w, -1)[None, :]
            - 2.0 * zw @ Xa.T
        )
        return jnp.maximum(d2, 0.0)

    Kzz = var * jnp.exp(-0.5 * sqdist(Z))
    Kzz = Kzz + jitter * var * jnp.eye(M, dtype=Kzz.dtype)
    Lz = jnp.linalg.cholesky(Kzz)
    A = jax.scipy.linalg.solve_triangular(
        Lz, var * jnp.exp(-0.5 * sqdist(Xb)), lower=True
    )  # (M, B)
    diag = jnp.diagonal(raw, axis1=-2, axis2=-1)
    L = jnp.tril(raw, -1) + jax.nn.softplus(diag)[..., None] * jnp.eye(
        M, dtype=raw.dtype
    )
    base = B * var - jnp.sum(A * A)  # sum_n (k_xx - a_n^T a_n)
    if estimator == "analytic":
        mean = m @ A
        GL = jnp.einsum("mn,pnk->pmk", A @ A.T, L)
        var_sum = base + jnp.sum(L * GL, axis=(1, 2))  # tr(L^T G L) per output
    else:
        mean = (m + jnp.einsum("pmk,pk->pm", L, eps)) @ A
        var_sum = base
    r = Yb.T - mean
    ell = -0.5 * (
        B * jnp.sum(jnp.log(2.0 * jnp.pi * noise))
        + jnp.sum(jnp.sum(r * r, 1) / noise)
        + jnp.sum(var_sum / noise)
    )
    kl = 0.5 * (
        jnp.sum(L * L)
        + jnp.sum(m * m)
        - m.size
        - 2.0 * jnp.sum(jnp.log(jnp.diagonal(L, axis1=-2, axis2=-1)))
    )
    return -(n_total / B * ell - kl)


def plain_params_from(constrained: dict, min_noise: float) -> dict:
    """Plain-step parameters equal to rgp_zoo's constrained GP-NARX parameters."""
    import jax.numpy as jnp
    import numpy as np

    L = jnp.asarray(constrained["f/q_scale_tril"])
    d = jnp.diagonal(L, axis1=-2, axis2=-1)
    d_raw = d + jnp.log(-jnp.expm1(-d))  # softplus^-1
    raw = jnp.tril(L, -1) + d_raw[..., None] * jnp.eye(L.shape[-1], dtype=L.dtype)
    del min_noise
    return {
        "log_ls": jnp.log(jnp.asarray(constrained["f/kernel/lengthscale"])),
        "log_var": jnp.log(jnp.asarray(constrained["f/kernel/variance"])),
        "log_noise": jnp.log(jnp.asarray(constrained["noise"])),
        "Z": jnp.asarray(constrained["f/Z"]),
        "q_loc": jnp.asarray(constrained["f/q_loc"]),
        "q_tril_raw": raw.astype(np.asarray(L).dtype),
    }


def make_plain_step(estimator: str, n_total: int, min_noise: float, jitter: float, tx):  # noqa: ANN001, ANN201
    """The jitted plain-JAX step: gather, loss, gradient, the same optax chain."""
    from functools import partial

    import jax
    import jax.numpy as jnp

    def step(p, opt_state, key, X, Y, idx, lr):  # noqa: ANN001, ANN202
        Xb = jnp.take(X, idx, axis=0, mode="clip")
        Yb = jnp.take(Y, idx, axis=0, mode="clip")
        eps = jax.random.normal(key, p["q_loc"].shape, dtype=X.dtype)
        loss, g = jax.value_and_grad(
            partial(
                plain_loss,
                n_total=n_total,
                estimator=estimator,
                min_noise=min_noise,
                jitter=jitter,
            )
        )(p, eps, Xb, Yb)
        upd, opt_state = tx.update(g, opt_state, p)
        return jax.tree.map(lambda a, u: a - lr * u, p, upd), opt_state, loss

    return jax.jit(step, donate_argnums=(0, 1))


def plain_tx():  # noqa: ANN202
    import optax

    return optax.chain(optax.clip_by_global_norm(100.0), optax.scale_by_adam())
