"""Flat standard-normal draws: the same values as ``jax.random.normal`` of the shape."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rgp_zoo._fast.noise import standard_normal


@pytest.mark.parametrize("shape", [(), (1,), (10, 20, 2), (256,), (62, 100),
                                   (3, 257)])
@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_equals_jax_normal_of_the_shape(shape, dtype):
    key = jax.random.PRNGKey(7)
    out = standard_normal(key, shape, dtype)
    assert out.shape == shape and out.dtype == dtype
    # partitionable threefry (JAX's default): each value depends on its index only
    np.testing.assert_array_equal(out, jax.random.normal(key, shape, dtype))


def test_default_dtype_is_jaxs_default_float():
    assert standard_normal(jax.random.PRNGKey(0), (2,)).dtype == jnp.float64


def _flops(fn, *args) -> float:  # noqa: ANN001
    """XLA's operation count of ``fn`` compiled for ``args`` (its cost analysis)."""
    cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    return float((cost[0] if isinstance(cost, list) else cost)["flops"])


def test_the_draw_is_computed_once_not_per_element_of_a_larger_consumer():
    """The reverse pass of ``F ε`` over F ``(8, 10, 10)`` is the outer product of
    the cotangent and ε ``(8, 10)``; XLA fused the normal transform into it,
    recomputing ε for each of its 800 entries, before the draw was materialised.

    Measured by what the compiled program costs, not by how its text reads: with
    the draw computed once, the gradient costs exactly the draw plus the gradient
    with ε given as an input (XLA's flop counts add up: 12 573 + 2 480 = 15 053
    on CPU); ``jax.random.normal`` fused into the consumer costs more (24 909).
    """
    def loss(F, eps):  # noqa: ANN001, ANN202
        return jnp.sum(jnp.einsum("pmk,pk->pm", F, eps) ** 2)

    F, key = jnp.ones((8, 10, 10)), jax.random.PRNGKey(0)
    given = _flops(jax.grad(loss), F, jax.random.normal(key, (8, 10), F.dtype))
    cost, grads = {}, {}
    for name, draw in (("ours", standard_normal), ("jax", jax.random.normal)):
        once = _flops(lambda k, draw=draw: draw(k, (8, 10), F.dtype), key)
        grad = jax.grad(lambda F, k, draw=draw: loss(F, draw(k, (8, 10), F.dtype)))
        cost[name] = _flops(grad, F, key) - (given + once)
        grads[name] = jax.jit(grad)(F, key)
    np.testing.assert_allclose(grads["ours"], grads["jax"], rtol=1e-14)
    assert cost["jax"] > 0, cost  # the hazard exists: the draw is recomputed
    assert cost["ours"] <= 0, cost  # ours: computed once, then consumed
