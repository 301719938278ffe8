"""Composable kernel values (sum, product, ARD) against hand computation."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rgp_zoo.gp.kernels import (
    KERNELS,
    RBF,
    Constant,
    InputBlocks,
    Kernel,
    Linear,
    Matern52,
    Product,
    Sum,
    get_kernel,
)


def _inputs(seed: int = 3, n1: int = 4, n2: int = 6, d: int = 3):
    rng = np.random.default_rng(seed)
    return jnp.asarray(rng.normal(size=(n1, d))), jnp.asarray(rng.normal(size=(n2, d)))


def _rbf_ref(X1, X2, var, ls):  # noqa: ANN001, ANN202
    X1, X2 = np.asarray(X1) / ls, np.asarray(X2) / ls
    r2 = np.sum((X1[:, None] - X2[None]) ** 2, axis=-1)
    return var * np.exp(-0.5 * r2)


def _linear_ref(X1, X2, var, ls):  # noqa: ANN001, ANN202
    return var * (np.asarray(X1) / ls) @ (np.asarray(X2) / ls).T


def test_sum_and_product_equal_the_hand_computation():
    X1, X2 = _inputs()
    ls, ls_lin = np.array([0.5, 1.0, 2.0]), np.array([1.5, 0.7, 3.0])
    rbf = RBF(lengthscale=jnp.asarray(ls), variance=1.3)
    lin = Linear(lengthscale=jnp.asarray(ls_lin), variance=0.4)
    a, b = _rbf_ref(X1, X2, 1.3, ls), _linear_ref(X1, X2, 0.4, ls_lin)
    s, p = rbf + lin, rbf * lin
    assert isinstance(s, Sum) and isinstance(p, Product)
    np.testing.assert_allclose(s(X1, X2), a + b, rtol=1e-12)
    np.testing.assert_allclose(p(X1, X2), a * b, rtol=1e-12)
    nested = (rbf + lin) * rbf
    np.testing.assert_allclose(nested(X1, X2), (a + b) * a, rtol=1e-12)
    for k in (s, p, nested):  # diag without the matrix equals the matrix's diagonal
        np.testing.assert_allclose(
            k.diag(X1), np.diag(np.asarray(k(X1, X1))), rtol=1e-12
        )


def test_numbers_combine_as_constant_kernels():
    X1, X2 = _inputs()
    rbf = RBF(lengthscale=jnp.array([0.5, 1.0, 2.0]))
    K = np.asarray(rbf(X1, X2))
    np.testing.assert_allclose((2.5 * rbf)(X1, X2), 2.5 * K, rtol=1e-14)
    np.testing.assert_allclose((rbf * 2.5)(X1, X2), 2.5 * K, rtol=1e-14)
    np.testing.assert_allclose((rbf + 0.5)(X1, X2), K + 0.5, rtol=1e-14)
    np.testing.assert_allclose((0.5 + rbf).diag(X1), rbf.diag(X1) + 0.5, rtol=1e-14)
    assert Constant(0.5).stationary and (rbf + 0.5).stationary
    assert not (rbf + Linear()).stationary and not (rbf * Linear()).stationary
    with pytest.raises(TypeError, match=r"kernel or a scalar.*shape \(3,\)"):
        rbf + jnp.ones(3)


def test_ard_vector_and_scalar_lengthscale():
    X1, X2 = _inputs()
    for kind in (RBF, Matern52, Linear):
        scalar = kind(lengthscale=0.8, variance=1.1)
        vector = kind(lengthscale=jnp.full(3, 0.8), variance=1.1)
        np.testing.assert_allclose(scalar(X1, X2), vector(X1, X2), rtol=1e-14)
        np.testing.assert_allclose(scalar.diag(X1), vector.diag(X1), rtol=1e-14)
    # ARD: stretching one input dimension by c equals a lengthscale c times larger
    ls = jnp.array([0.5, 1.0, 2.0])
    stretch = jnp.array([1.0, 4.0, 1.0])
    np.testing.assert_allclose(
        RBF(lengthscale=ls * stretch)(X1 * stretch, X2 * stretch),
        RBF(lengthscale=ls)(X1, X2),
        rtol=1e-12,
    )


def test_composite_on_input_blocks_equals_the_concatenation():
    X1, X2 = _inputs()
    k = RBF(lengthscale=jnp.array([0.5, 1.0, 2.0])) + Linear(
        lengthscale=0.9
    ) * Matern52(lengthscale=1.2)
    blocks = InputBlocks((X1[:, :1], X1[:, 1:]))
    np.testing.assert_allclose(k(blocks, X2), k(X1, X2), rtol=1e-12)
    np.testing.assert_allclose(k(X2, blocks), k(X2, X1), rtol=1e-12)
    np.testing.assert_allclose(k.diag(blocks), k.diag(X1), rtol=1e-12)


def test_registry_maps_config_names_to_kernel_values():
    X1, X2 = _inputs()
    ls = jnp.array([0.5, 1.0, 2.0])
    assert sorted(KERNELS) == ["linear", "matern52", "rbf"]
    for name, kind in (("rbf", RBF), ("matern52", Matern52), ("linear", Linear)):
        family = get_kernel(name)
        k = family.kernel(1.7, ls)
        assert isinstance(k, kind) and family.stationary == k.stationary
        # the name-and-values call the configs' code paths used is the value's
        np.testing.assert_array_equal(family(X1, X2, 1.7, ls), k(X1, X2))
        np.testing.assert_array_equal(family.diag(X1, 1.7, ls), k.diag(X1))
    with pytest.raises(ValueError, match=r"unknown kernel 'rbff'; valid kernels: \["):
        get_kernel("rbff")


def test_kernels_are_pytrees_through_jit_and_vmap():
    X1, X2 = _inputs()
    k = RBF(lengthscale=jnp.array([0.5, 1.0, 2.0]), variance=1.3) + Linear(variance=0.2)
    np.testing.assert_allclose(jax.jit(lambda k: k(X1, X2))(k), k(X1, X2), rtol=1e-14)
    leaves = jax.tree_util.tree_leaves(k)
    assert len(leaves) == 4
    # one kernel per output: leaves with a leading axis, evaluated by vmap
    batched = RBF(
        lengthscale=jnp.array([[0.5, 1.0, 2.0], [1.0, 1.0, 1.0]]),
        variance=jnp.array([1.3, 0.2]),
    )
    K = jax.vmap(lambda k: k(X1, X2))(batched)
    np.testing.assert_allclose(K[1], _rbf_ref(X1, X2, 0.2, np.ones(3)), rtol=1e-12)
    assert isinstance(batched, Kernel)


def test_gradients_match_finite_differences():
    """``∂ Σ K / ∂θ`` of a sum of products through the kernel values (float64,
    central differences with h = 1e-6: truncation ~h² and rounding ~1e-16/h)."""
    X1, X2 = _inputs()

    def total(theta):  # noqa: ANN001, ANN202
        k = RBF(lengthscale=theta[:3], variance=theta[3]) + Linear(
            lengthscale=theta[4], variance=theta[5]
        ) * Matern52(lengthscale=theta[6:9], variance=1.0)
        return jnp.sum(k(X1, X2) ** 2) + jnp.sum(k.diag(X1))

    theta = jnp.array([0.5, 1.0, 2.0, 1.3, 0.9, 0.4, 1.2, 0.8, 1.5])
    g = jax.grad(total)(theta)
    h = 1e-6
    fd = np.array(
        [
            (total(theta.at[i].add(h)) - total(theta.at[i].add(-h))) / (2 * h)
            for i in range(theta.shape[0])
        ]
    )
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-8)
    # and with respect to the inputs
    gx = jax.grad(lambda x: jnp.sum((RBF(lengthscale=theta[:3]) + Linear())(x, X2)))(X1)
    i, j = 2, 1
    e = jnp.zeros_like(X1).at[i, j].set(h)
    f = lambda x: jnp.sum((RBF(lengthscale=theta[:3]) + Linear())(x, X2))  # noqa: E731
    np.testing.assert_allclose(gx[i, j], (f(X1 + e) - f(X1 - e)) / (2 * h), rtol=1e-6)


def test_kernels_against_scikit_learn():
    sk = pytest.importorskip("sklearn.gaussian_process.kernels")
    X1, X2 = (np.asarray(x) for x in _inputs())
    ls = np.array([0.5, 1.0, 2.0])
    ours = RBF(lengthscale=jnp.asarray(ls), variance=1.3) + Linear(
        variance=0.4
    ) * Matern52(lengthscale=jnp.asarray(ls), variance=2.0)
    ref = sk.ConstantKernel(1.3) * sk.RBF(length_scale=ls) + sk.ConstantKernel(
        0.4
    ) * sk.DotProduct(sigma_0=0.0) * sk.ConstantKernel(2.0) * sk.Matern(
        length_scale=ls, nu=2.5
    )
    np.testing.assert_allclose(
        ours(jnp.asarray(X1), jnp.asarray(X2)), ref(X1, X2), rtol=1e-10
    )
    np.testing.assert_allclose(ours.diag(jnp.asarray(X1)), ref.diag(X1), rtol=1e-10)
