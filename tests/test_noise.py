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


def _fused_output_shapes_computing(hlo: str, op: str) -> list[str]:
    """Output shapes of the fused computations of ``hlo`` with ops named ``op``."""
    import re

    shapes = []
    for m in re.finditer(r"\n%?fused_computation[\w.]* \([^)]*\) -> (\S+) \{(.*?)\n\}",
                         hlo, re.S):
        if op in m.group(2):
            shapes.append(m.group(1))
    return shapes


def test_the_draw_is_computed_once_not_per_element_of_a_larger_consumer():
    """The reverse pass of ``F ε`` over F ``(8, 10, 10)`` is the outer product of
    the cotangent and ε ``(8, 10)``; XLA fused the normal transform into it,
    recomputing ε for each of its 800 entries, before the draw was materialised."""
    def loss(F, key, draw):  # noqa: ANN001, ANN202
        eps = draw(key, (8, 10), F.dtype)
        return jnp.sum(jnp.einsum("pmk,pk->pm", F, eps) ** 2)

    F, key = jnp.ones((8, 10, 10)), jax.random.PRNGKey(0)
    shapes, grads = {}, {}
    for name, draw in (("ours", standard_normal), ("jax", jax.random.normal)):
        grad = jax.jit(jax.grad(lambda F, k, draw=draw: loss(F, k, draw)))
        shapes[name] = _fused_output_shapes_computing(
            grad.lower(F, key).compile().as_text(), "erf_inv")
        grads[name] = grad(F, key)
    np.testing.assert_allclose(grads["ours"], grads["jax"], rtol=1e-14)
    assert any("[8,10,10]" in s for s in shapes["jax"]), shapes  # the hazard exists
    assert shapes["ours"] and not any("[8,10,10]" in s for s in shapes["ours"]), shapes
