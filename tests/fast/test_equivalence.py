"""The tuned and the plain path of :mod:`rgp_zoo._fast` compute the same thing.

Each CPU-tuned piece is compared with the plain reference beside it, in float64:
values (equal, or to 1e-12 relative where the two order their floating-point
operations differently) and gradients (1e-10 relative: the reverse passes are
different algebra for the same derivative). Then one GP-NARX SVI setup, whose
analytic loss does not depend on the draws, is stepped on both paths: packing,
keys, transforms and VJPs together give the same losses and parameters to
rounding.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpyro.distributions.transforms import SoftplusLowerCholeskyTransform, biject_to

from rgp_zoo import _fast
from rgp_zoo._fast import fast_path, recurrences

GRAD_RTOL = 1e-10


def _both(fn, *args):
    """``fn(*args)`` and its gradient of a scalar loss, tuned and plain."""
    out = {}
    for on in (True, False):
        with fast_path(on):
            val = fn(*args)
            loss = lambda *a: jnp.sum(jnp.sin(fn(*a)))  # noqa: E731
            grads = jax.grad(loss, argnums=tuple(range(len(args))))(*args)
            out[on] = (val, grads)
    return out[True], out[False]


def _spd(rng, batch, n):
    A = rng.normal(size=batch + (n, n))
    return jnp.asarray(A @ np.swapaxes(A, -1, -2) + n * np.eye(n))


def test_switch_reads_the_environment_and_the_context_overrides_it(monkeypatch):
    monkeypatch.delenv(_fast.ENV, raising=False)
    assert _fast.enabled()
    monkeypatch.setenv(_fast.ENV, "0")
    assert not _fast.enabled()
    with fast_path(True):
        assert _fast.enabled()
    assert not _fast.enabled()
    monkeypatch.setenv(_fast.ENV, "maybe")
    with pytest.raises(ValueError, match="RGP_ZOO_FAST"):
        _fast.enabled()


def test_diagonal_and_strict_lower_placement():
    rng = np.random.default_rng(0)
    X = jnp.asarray(rng.normal(size=(3, 5, 5)))
    (v1, g1), (v0, g0) = _both(_fast.diagonal, X)
    np.testing.assert_array_equal(v1, v0)
    np.testing.assert_array_equal(g1[0], g0[0])
    t = jnp.asarray(rng.normal(size=(2, 10)))
    (v1, g1), (v0, g0) = _both(lambda t: _fast.place_strict_lower(t, 5), t)
    np.testing.assert_array_equal(v1, v0)
    np.testing.assert_array_equal(g1[0], g0[0])
    np.testing.assert_array_equal(_fast.strict_lower(v1), t)


def test_inverse_factor():
    K = _spd(np.random.default_rng(1), (4,), 6)
    (v1, g1), (v0, g0) = _both(_fast.inverse_factor, K)
    np.testing.assert_allclose(v1, v0, rtol=1e-12, atol=1e-15)
    # the tuned reverse pass returns the symmetrised gradient (K is symmetric)
    g0s = 0.5 * (g0[0] + jnp.swapaxes(g0[0], -1, -2))
    np.testing.assert_allclose(g1[0], g0s, rtol=GRAD_RTOL, atol=1e-13)


def test_quadratic_traces():
    rng = np.random.default_rng(2)
    H = _spd(rng, (), 5)
    F = jnp.asarray(rng.normal(size=(3, 5, 4)))
    (v1, g1), (v0, g0) = _both(_fast.quadratic_traces, H, F)
    np.testing.assert_allclose(v1, v0, rtol=1e-12)
    np.testing.assert_allclose(g1[1], g0[1], rtol=GRAD_RTOL)
    # the tuned pass gives H̄ for symmetric H; the plain one the general H̄
    np.testing.assert_allclose(g1[0], 0.5 * (g0[0] + g0[0].T), rtol=GRAD_RTOL)


def test_softplus_tril_transform_is_numpyros_on_the_plain_path():
    x = jnp.asarray(np.random.default_rng(3).normal(size=(2, 15)))
    with fast_path(True):
        assert isinstance(biject_to(_fast.softplus_tril), _fast.SoftplusTrilTransform)
    with fast_path(False):
        assert type(biject_to(_fast.softplus_tril)) is SoftplusLowerCholeskyTransform
    (v1, g1), (v0, g0) = _both(lambda x: biject_to(_fast.softplus_tril)(x), x)
    np.testing.assert_array_equal(v1, v0)
    np.testing.assert_allclose(g1[0], g0[0], rtol=1e-13)
    for on in (True, False):
        with fast_path(on):
            back = biject_to(_fast.softplus_tril).inv(v1)
        np.testing.assert_allclose(back, x, rtol=1e-12)


@pytest.mark.parametrize("shape", [(7,), (4, 3, 2)])
def test_standard_normal_is_jax_random_normal(shape):
    key = jax.random.PRNGKey(11)
    with fast_path(True):
        tuned = _fast.standard_normal(key, shape)
    with fast_path(False):
        plain = _fast.standard_normal(key, shape)
    np.testing.assert_array_equal(tuned, plain)


def test_gru_states():
    rng = np.random.default_rng(4)
    T, B, H = 6, 3, 4
    projected = jnp.asarray(rng.normal(size=(T, B, 3 * H)))
    w_h = jnp.asarray(0.5 * rng.normal(size=(H, 3 * H)))
    b_hn = jnp.asarray(rng.normal(size=(H,)))
    mask = jnp.asarray(np.arange(T)[:, None] < np.array([6, 4, 1])[None, :])
    (v1, g1), (v0, g0) = _both(
        lambda p, w, b: recurrences.gru_states(p, w, b, mask), projected, w_h, b_hn
    )
    np.testing.assert_array_equal(v1, v0)
    for a, b in zip(g1, g0, strict=True):
        np.testing.assert_allclose(a, b, rtol=GRAD_RTOL, atol=1e-13)


def test_recurrence():
    rng = np.random.default_rng(5)
    T, B, d_h, L, H0, H1 = 5, 3, 2, 2, 6, 4
    head = (d_h, float(np.log(np.expm1(0.4 - 1e-3))), 1e-3)
    kernel_h = jnp.asarray(0.5 * rng.normal(size=(L * d_h, H0)))
    layers = (
        (
            jnp.asarray(0.5 * rng.normal(size=(H0, H1))),
            jnp.asarray(rng.normal(size=(H1,))),
        ),
        (
            jnp.asarray(0.5 * rng.normal(size=(H1, 2 * d_h))),
            jnp.asarray(rng.normal(size=(2 * d_h,))),
        ),
    )
    window0 = jnp.asarray(rng.normal(size=(B, L * d_h)))
    projected = jnp.asarray(rng.normal(size=(T, B, H0)))
    offset = jnp.asarray(0.1 * rng.normal(size=(T, B, d_h)))
    eps = jnp.asarray(rng.normal(size=(T, B, d_h)))

    def fn(kernel_h, layers, window0, projected, offset, eps):  # noqa: ANN001, ANN202
        h, sigma = recurrences.recurrence(
            head, kernel_h, layers, window0, projected, offset, eps
        )
        return jnp.concatenate([h**3, jnp.log(sigma)], axis=-1)

    args = (kernel_h, layers, window0, projected, offset, eps)
    (v1, g1), (v0, g0) = _both(fn, *args)
    np.testing.assert_array_equal(v1, v0)
    for a, b in zip(jax.tree.leaves(g1), jax.tree.leaves(g0), strict=True):
        np.testing.assert_allclose(a, b, rtol=GRAD_RTOL, atol=1e-13)


def test_plain_path_leaves_keys_and_parameters_alone():
    fn = lambda: None  # noqa: E731
    with fast_path(False):
        assert _fast.site_keys(jax.random.PRNGKey(0))(fn) is fn
        assert _fast.pack_limit() == 0
    with fast_path(True):
        assert _fast.site_keys(jax.random.PRNGKey(0))(fn) is not fn
        assert _fast.pack_limit() == _fast.PACK_MAX_SIZE
    assert _fast.pack_limit(5) == 5


def _narx_steps(on: bool, n_steps: int = 4):
    from rgp_zoo.gp.layer import SparseGPConfig
    from rgp_zoo.infer.config import TrainConfig
    from rgp_zoo.infer.minibatch import batch_schedule
    from rgp_zoo.infer.svi_setup import prepare_svi, step_cache_info
    from rgp_zoo.models.gp_narx import GPNARX, Config

    rng = np.random.default_rng(0)
    N, P, M = 48, 3, 8
    X = rng.normal(size=(N, 3))
    Y = np.sin(X[:, :P]) + 0.1 * rng.normal(size=(N, P))
    cfg = Config(
        lag_y=1,
        gp=SparseGPConfig(num_inducing=M, q_family="full", estimator="analytic"),
    )
    with fast_path(on):
        before = step_cache_info()["misses"]
        setup = prepare_svi(
            GPNARX(), {"X": X, "Y": Y}, cfg, TrainConfig(batch_size=16), seed=0
        )
        cached = step_cache_info()["misses"] - before
        keys = np.asarray(jax.random.split(jax.random.PRNGKey(3), n_steps))
        schedule = batch_schedule(N, 16, n_steps, seed=1)
        mask = setup.freeze_mask(("noise",))
        state, opt, losses = setup.state, setup.opt_state, []
        for k, idx in zip(keys, schedule, strict=True):
            state, opt, loss = setup.step(
                state, opt, k, setup.data, idx, 0.02, mask, setup.transforms
            )
            losses.append(float(loss))
        params = {k: np.asarray(v) for k, v in setup.constrain(state).items()}
    return losses, params, len(setup.state), cached


def test_gp_narx_steps_agree_on_both_paths():
    losses1, params1, n1, cached1 = _narx_steps(True)
    losses0, params0, n0, cached0 = _narx_steps(False)
    assert n1 < n0  # packed vs every array on its own
    assert cached1 in (0, 1) and cached0 == 0  # the plain path keeps nothing
    np.testing.assert_allclose(losses1, losses0, rtol=1e-11)
    assert losses1[-1] != losses1[0]
    assert sorted(params1) == sorted(params0)
    for name in params1:
        # four Adam steps (lr 0.02): rounding of the reordered algebra only
        np.testing.assert_allclose(
            params1[name], params0[name], rtol=1e-9, atol=1e-11, err_msg=name
        )
