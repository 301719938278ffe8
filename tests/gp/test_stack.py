"""The layer stack (rgp_zoo.gp.stack) is G separate layers, and its padding is inert."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import pytest
from numpyro.distributions.kl import kl_divergence
from numpyro.handlers import seed, substitute, trace
from numpyro.infer import TraceMeanField_ELBO

from rgp_zoo.gp.inducing import InducingPosterior, WhitenedInducingPrior
from rgp_zoo.gp.layer import SparseGPConfig, sparse_gp_model
from rgp_zoo.gp.linalg import cholesky, inverse_cholesky, solve_lower
from rgp_zoo.gp.stack import (
    StackLayout,
    check_stackable,
    stack_layer_params,
    stacked_sparse_gp_guide,
    stacked_sparse_gp_model,
    unstack_layer_params,
)
from rgp_zoo.models.base import ConfigError

M, N = 6, 11
LAYOUT = StackLayout(input_dims=(3, 5, 2), output_dims=(2, 1, 3))


def test_inverse_cholesky_and_its_gradient_match_autodiff_of_the_factor():
    """L⁻¹ of a batch of matrices and the hand-written reverse pass against JAX's
    Cholesky + solve, matrix by matrix, and finite differences."""
    rng = np.random.default_rng(3)
    B = rng.normal(size=(3, 8, 8))
    K = jnp.asarray(B @ np.swapaxes(B, 1, 2) + 0.5 * np.eye(8))
    R = jnp.asarray(rng.normal(size=(3, 8, 5)))
    W = jnp.asarray(rng.normal(size=(3, 8, 5)))

    def mine(K, R):
        return jnp.sum(W * (inverse_cholesky(K, 1e-6) @ R) ** 2)

    def reference(K, R):
        return sum(jnp.sum(W[g] * solve_lower(cholesky(K[g], 1e-6), R[g]) ** 2)
                   for g in range(3))

    np.testing.assert_allclose(jax.jit(mine)(K, R), reference(K, R), rtol=1e-13)
    got = jax.jit(jax.grad(mine, argnums=(0, 1)))(K, R)
    want = jax.jit(jax.grad(reference, argnums=(0, 1)))(K, R)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-11, atol=1e-13)
    E = jnp.asarray(rng.normal(size=(3, 8, 8)))
    E = 0.5 * (E + np.swapaxes(E, 1, 2))  # a symmetric direction, as K's
    h = 1e-6
    fd = (mine(K + h * E, R) - mine(K - h * E, R)) / (2 * h)
    np.testing.assert_allclose(jnp.sum(got[0] * E), fd, rtol=1e-7)
    # concrete input: the jitter escalates as cholesky's does
    assert np.all(np.isfinite(inverse_cholesky(jnp.ones((4, 4)), 1e-12)))


def test_layout_masks_padding_and_errors():
    np.testing.assert_array_equal(LAYOUT.input_mask[1], [True] * 5)
    np.testing.assert_array_equal(LAYOUT.input_mask[2], [True, True, False, False, False])
    np.testing.assert_array_equal(LAYOUT.output_mask.sum(axis=1), [2, 1, 3])
    assert StackLayout.from_masks(LAYOUT.input_mask, LAYOUT.output_mask) == LAYOUT
    xs = [np.full((4, d), g + 1.0) for g, d in enumerate(LAYOUT.input_dims)]
    X = LAYOUT.pad_inputs(xs)
    assert X.shape == (3, 4, 5)
    np.testing.assert_array_equal(X[2, :, :2], 3.0)
    np.testing.assert_array_equal(X[2, :, 2:], 0.0)
    with pytest.raises(ValueError, match="layer 1's inputs have shape"):
        LAYOUT.pad_inputs([xs[0], xs[0], xs[2]])
    with pytest.raises(ValueError, match="one input and one output width"):
        StackLayout((1, 2), (1,))
    with pytest.raises(ValueError, match=">= 1"):
        StackLayout((1, 0), (1, 1))


@pytest.mark.parametrize("change", [{"whiten": False}, {"share_kernel": False},
                                    {"share_inducing": False}])
def test_unsupported_layers_are_refused(change):
    with pytest.raises(ConfigError, match="=True"):
        check_stackable(SparseGPConfig(**change))


def _layer_params(rng, family: str, hyper: str = "point") -> list[dict]:
    layers = []
    for g, (d, p) in enumerate(zip(LAYOUT.input_dims, LAYOUT.output_dims, strict=True)):
        layer = {"Z": rng.normal(size=(M, d)), "q_loc": rng.normal(size=(p, M))}
        if hyper == "point":
            layer["kernel/variance"] = np.array(0.5 + g)
            layer["kernel/lengthscale"] = rng.uniform(0.5, 2.0, size=d)
        else:
            layer["kernel/variance_loc"] = np.array(np.log(0.5 + g))
            layer["kernel/variance_scale"] = np.array(0.1)
            layer["kernel/lengthscale_loc"] = rng.normal(0.0, 0.3, size=d)
            layer["kernel/lengthscale_scale"] = rng.uniform(0.05, 0.2, size=d)
        if family == "mean_field":
            layer["q_scale"] = rng.uniform(0.1, 1.0, size=(p, M))
        elif family == "low_rank":
            layer["q_cov_factor"] = 0.3 * rng.normal(size=(p, M, 2))
            layer["q_cov_diag"] = rng.uniform(0.1, 1.0, size=(p, M))
        else:
            layer["q_scale_tril"] = np.tril(0.3 * rng.normal(size=(p, M, M))) + np.eye(M)
        layers.append(layer)
    return layers


def _config(family: str, estimator: str = "analytic", hyper: str = "point"):
    return SparseGPConfig(num_inducing=M, q_family=family, q_rank=2,
                          estimator=estimator, hyperparameters=hyper)


@pytest.mark.parametrize("estimator", ["analytic", "sampled_u"])
@pytest.mark.parametrize("family", ["mean_field", "low_rank", "full"])
def test_stack_equals_one_layer_at_a_time(family, estimator):
    """Layers of 3/5/2 inputs and 2/1/3 outputs as one stack: each layer's moments
    (at the same u for sampled_u) and KL are the layer's own."""
    cfg = _config(family, estimator)
    rng = np.random.default_rng(4)
    xs = [rng.normal(size=(N, d)) for d in LAYOUT.input_dims]
    layers = _layer_params(rng, family)
    stacked = stack_layer_params(layers, "s/f", LAYOUT)
    u = rng.normal(size=(3, LAYOUT.d_out, M))
    stacked["s/f/u"] = u
    X = jnp.asarray(LAYOUT.pad_inputs(xs))

    def stack_fn():
        with numpyro.handlers.scope(prefix="s/f"):
            return stacked_sparse_gp_model(X, LAYOUT.input_mask, LAYOUT.output_mask,
                                           config=cfg)

    mean, var = substitute(seed(stack_fn, 0), data=stacked)()
    assert mean.shape == (3, LAYOUT.d_out, N) and var.shape == (3, LAYOUT.d_out)
    for g, (x, layer) in enumerate(zip(xs, layers, strict=True)):
        P = LAYOUT.output_dims[g]
        data = {**layer, "u": u[g, :P]}
        ref_mean, ref_var = substitute(seed(sparse_gp_model, 0), data=data)(
            jnp.asarray(x), d_out=P, config=cfg, summed_var=True)
        np.testing.assert_allclose(mean[g, :P], ref_mean, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(var[g, :P], ref_var, rtol=1e-10)

    # the stacked q(u) against the prior: the sum of the layers' KLs, padding 0
    def guide_fn():
        with numpyro.handlers.scope(prefix="s/f"):
            stacked_sparse_gp_guide(LAYOUT.input_mask, LAYOUT.output_mask, config=cfg)

    tr = trace(substitute(seed(guide_fn, 0), data=stacked)).get_trace()
    q = tr["s/f/u"]["fn"]
    kl = kl_divergence(q, WhitenedInducingPrior((3, LAYOUT.d_out), M, q.loc.dtype))
    assert np.all(np.asarray(kl)[~LAYOUT.output_mask] == 0.0)
    for g, layer in enumerate(layers):
        P = LAYOUT.output_dims[g]
        tril = layer.get("q_scale_tril", layer.get("q_cov_factor"))
        diag = layer.get("q_cov_diag", layer["q_scale"] ** 2 if "q_scale" in layer
                         else None)
        ref = InducingPosterior(jnp.asarray(layer["q_loc"]), tril, diag,
                                factor_is_tril=family == "full")
        np.testing.assert_allclose(
            kl[g, :P], kl_divergence(ref, WhitenedInducingPrior(P, M, ref.loc.dtype)),
            rtol=1e-12)


def _stack_elbo(cfg: SparseGPConfig, X, Y):  # noqa: ANN001, ANN202
    """A masked Gaussian likelihood on the stack, as an architecture writes one."""
    mask = LAYOUT.output_mask

    def model():
        with numpyro.handlers.scope(prefix="s/f"):
            mean, var = stacked_sparse_gp_model(X, LAYOUT.input_mask, mask, config=cfg)
        ell = -0.5 * ((Y - mean) ** 2 / 0.1 + jnp.log(2 * jnp.pi * 0.1))
        numpyro.factor("ell", jnp.sum(jnp.where(mask[..., None], ell, 0.0))
                       - 0.5 * jnp.sum(jnp.where(mask, var / 0.1, 0.0)))

    def guide():
        with numpyro.handlers.scope(prefix="s/f"):
            stacked_sparse_gp_guide(LAYOUT.input_mask, mask, config=cfg)

    def loss(params):  # noqa: ANN001, ANN202
        return TraceMeanField_ELBO().loss(jax.random.PRNGKey(0), params, model, guide)

    return loss


@pytest.mark.parametrize("hyper", ["point", "variational"])
@pytest.mark.parametrize("family", ["mean_field", "low_rank", "full"])
def test_padding_is_inert(family, hyper):
    """Any values in the padded entries of every stacked param leave the ELBO
    unchanged, and its gradient there is exactly 0."""
    cfg = _config(family, "analytic", hyper)
    rng = np.random.default_rng(5)
    X = jnp.asarray(LAYOUT.pad_inputs([rng.normal(size=(N, d))
                                       for d in LAYOUT.input_dims]))
    Y = jnp.asarray(rng.normal(size=(3, LAYOUT.d_out, N)))
    params = {k: jnp.asarray(v) for k, v in stack_layer_params(
        _layer_params(rng, family, hyper), "s/f", LAYOUT).items()}
    loss = jax.jit(_stack_elbo(cfg, X, Y))  # one compile, not op-by-op dispatch
    views = unstack_layer_params(params, "s/f", LAYOUT)
    padded = {}  # True where an entry is padding
    for k, v in params.items():
        real = np.asarray(stack_layer_params(
            [{kk: np.ones_like(vv) for kk, vv in view.items()} for view in views],
            "s/f", LAYOUT)[k])
        ones = np.asarray(stack_layer_params(
            [{kk: np.full_like(vv, 2.0) for kk, vv in view.items()} for view in views],
            "s/f", LAYOUT)[k])
        padded[k] = real == ones  # pad values do not depend on the layers' values
    assert any(m.any() for m in padded.values())
    moved = {k: jnp.where(padded[k], v + rng.uniform(0.5, 1.5, size=v.shape), v)
             for k, v in params.items()}
    # constrained sites must stay valid: lower triangles, positive scales
    if "s/f/q_scale_tril" in moved:
        moved["s/f/q_scale_tril"] = jnp.tril(moved["s/f/q_scale_tril"])
    np.testing.assert_array_equal(loss(moved), loss(params))
    grads = jax.jit(jax.grad(loss))(params)
    for k, g in grads.items():
        np.testing.assert_array_equal(np.asarray(g)[padded[k]], 0.0, err_msg=k)
        assert np.any(np.asarray(g)[~padded[k]] != 0.0), k


def test_stack_and_unstack_round_trip():
    layers = _layer_params(np.random.default_rng(6), "full")
    for layer, noise in zip(layers, ([0.1, 0.2], [0.3], [0.4, 0.5, 0.6]), strict=True):
        layer["noise"] = np.asarray(noise)
    stacked = stack_layer_params(layers, "s/f", LAYOUT, extra={"noise": "P"})
    assert stacked["s/f/Z"].shape == (3, M, 5) and stacked["s/noise"].shape == (3, 3)
    np.testing.assert_array_equal(stacked["s/f/q_scale_tril"][1, 1:], np.eye(M)[None].repeat(2, 0))
    back = unstack_layer_params(stacked, "s/f", LAYOUT, extra={"noise": "P"})
    for layer, view in zip(layers, back, strict=True):
        assert set(view) == set(layer)
        for k, v in layer.items():
            np.testing.assert_array_equal(view[k], v)
    with pytest.raises(KeyError, match="not a site"):
        stack_layer_params([{"bogus": np.zeros(2)}] * 3, "s/f", LAYOUT)
