"""Recognition networks: the recursive sampler's density, padding, registration."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpyro import handlers
from numpyro.distributions import Normal

from rgp_zoo.models import ConfigError, recognition
from rgp_zoo.models.recognition import (
    EncoderConfig,
    RecognitionConfig,
    StepNetwork,
    backward_gru,
    forward_windows,
    gaussian_head,
    module_params,
    nest_module_params,
    observation_features,
    sample_recurrent,
    step_network,
    window_encoder,
)


def _linear_net(W: jax.Array, d_window: int) -> StepNetwork:
    """A one-layer (linear) step network ``[h̄, x] @ W``."""
    return StepNetwork(params={"out": {"kernel": W, "bias": jnp.zeros(W.shape[1])}},
                       d_window=d_window)


def test_gaussian_head_starts_at_the_initial_scale():
    mu, sigma = gaussian_head(jnp.zeros((3, 4)), 2, init_scale=0.3, min_scale=1e-3)
    np.testing.assert_allclose(mu, 0.0)
    np.testing.assert_allclose(sigma, 0.3, rtol=1e-12)


def test_recursive_draws_and_their_log_density():
    """log q from the scan equals the teacher-forced Gaussian density of the draw."""
    rng = np.random.default_rng(0)
    B, T, L, D, E = 3, 7, 2, 2, 1
    W = jnp.asarray(0.3 * rng.standard_normal((L * D + E, 2 * D)))
    exo = jnp.asarray(rng.standard_normal((B, T, E)))
    feat = jnp.zeros((B, T, 0))
    window0 = jnp.asarray(rng.standard_normal((B, L * D)))
    mask = jnp.ones((B, T))
    kw = {"d_h": D, "init_scale": 0.5, "min_scale": 1e-3}
    h, log_q = sample_recurrent(
        _linear_net(W, L * D), jax.random.PRNGKey(1), window0, exo, feat, mask, **kw
    )
    assert h.shape == (B, T, D) and log_q.shape == (B, T)
    # teacher forcing: windows built from the draws themselves
    hist = jnp.concatenate(
        [window0.reshape(B, L, D)[:, ::-1], h], axis=1
    )  # oldest first
    ref = []
    for t in range(T):
        win = jnp.concatenate([hist[:, L + t - 1 - k] for k in range(L)], -1)
        mu, sigma = gaussian_head(
            jnp.concatenate([win, exo[:, t]], -1) @ W, D, 0.5, 1e-3
        )
        ref.append(jnp.sum(Normal(mu, sigma).log_prob(h[:, t]), -1))
    np.testing.assert_allclose(log_q, jnp.stack(ref, 1), rtol=1e-10)


@pytest.mark.parametrize("hidden", [(5, 4), ()])
def test_split_step_network_is_the_registered_mlp(hidden):
    """The first layer split at the recurrent inputs computes the flax MLP itself."""
    from rgp_zoo.models.recognition import _mlp

    rng = np.random.default_rng(3)
    d_window, d_static, d_h = 4, 3, 2
    config = RecognitionConfig(hidden=hidden)
    with handlers.seed(rng_seed=0):
        net = step_network("rec", config, d_window + d_static, d_h, jnp.float64,
                           d_window=d_window)
    window = jnp.asarray(rng.standard_normal((6, d_window)))
    static = jnp.asarray(rng.standard_normal((6, d_static)))
    flax_net = _mlp(hidden, 2 * d_h, "float64")
    want = flax_net.apply({"params": net.params}, jnp.concatenate([window, static], -1))
    got = net(window, net.static_projection(static))
    assert got.shape == (6, 2 * d_h)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
    assert sorted(net.params) == sorted([f"hidden{i}" for i in range(len(hidden))]
                                        + ["out"])


def _recurrence_loss_inputs(hidden, L, seed=4):
    """A step network with ``hidden`` layers and inputs of a small recursion."""
    rng = np.random.default_rng(seed)
    B, T, d_h, d_static = 3, 6, 2, 3
    config = RecognitionConfig(hidden=hidden)
    with handlers.seed(rng_seed=seed):
        net = step_network("rec", config, L * d_h + d_static, d_h, jnp.float64,
                           d_window=L * d_h)
    # weights of order one, so every term of the gradient is exercised
    params = jax.tree.map(lambda w: jnp.asarray(rng.normal(0, 0.5, w.shape)),
                          net.params)
    inputs = {
        "window0": jnp.asarray(rng.standard_normal((B, L * d_h))),
        "exo": jnp.asarray(rng.standard_normal((B, T, d_static))),
        "offset": jnp.asarray(0.1 * rng.standard_normal((B, T, d_h))),
    }
    return params, inputs, L * d_h, d_h


def _recurrence_loss(params, inputs, d_window, d_h, *, autodiff_reference):
    """A loss reading every output of the sampler: h (cubed) and log q."""
    from rgp_zoo._fast import recurrences

    net = StepNetwork(params=params, d_window=d_window)
    kw = {"d_h": d_h, "init_scale": 0.4, "min_scale": 1e-3}
    exo = inputs["exo"]
    if autodiff_reference:  # the same forward scan, differentiated by JAX
        B, T = exo.shape[:2]
        eps = jax.random.normal(jax.random.PRNGKey(5), (T, B, d_h))
        kernel_h, layers = net.recurrent_weights()
        shift = float(np.log(np.expm1(0.4 - 1e-3)))  # σ(0) = 0.4
        h, sigma, *_ = recurrences._recurrence_scan(
            (d_h, shift, 1e-3), kernel_h, layers, inputs["window0"],
            jnp.swapaxes(net.static_projection(exo), 0, 1),
            jnp.swapaxes(inputs["offset"], 0, 1), eps)
        log_q = jnp.sum(-0.5 * (eps**2 + jnp.log(2 * jnp.pi)) - jnp.log(sigma), -1)
        h, log_q = jnp.swapaxes(h, 0, 1), jnp.swapaxes(log_q, 0, 1)
    else:
        h, log_q = sample_recurrent(
            net, jax.random.PRNGKey(5), inputs["window0"], exo,
            jnp.zeros(exo.shape[:2] + (0,)), jnp.ones(exo.shape[:2]),
            loc_offset=inputs["offset"], **kw)
    return jnp.sum(h**3) + jnp.sum(jnp.sin(log_q))


@pytest.mark.parametrize(("hidden", "L"), [((6, 5), 3), ((), 1), ((4,), 2)])
def test_recurrence_reverse_pass_equals_autodiff(hidden, L):
    """The hand-written reverse pass equals JAX's autodiff of the same scan."""
    params, inputs, d_window, d_h = _recurrence_loss_inputs(hidden, L)
    args = (params, inputs, d_window, d_h)
    # under jit: one compile per program instead of op-by-op dispatch
    static = ("d_window", "d_h", "autodiff_reference")
    loss = jax.jit(_recurrence_loss, static_argnums=(2, 3), static_argnames=static)
    grad = jax.jit(jax.grad(_recurrence_loss, argnums=(0, 1)), static_argnums=(2, 3),
                   static_argnames=static)
    mine = grad(*args, autodiff_reference=False)
    ref = grad(*args, autodiff_reference=True)
    np.testing.assert_allclose(
        loss(*args, autodiff_reference=False),
        loss(*args, autodiff_reference=True), rtol=1e-12)
    for got, want in zip(jax.tree.leaves(mine), jax.tree.leaves(ref)):
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


def test_recurrence_reverse_pass_against_finite_differences():
    from jax.test_util import check_grads

    params, inputs, d_window, d_h = _recurrence_loss_inputs((5, 4), 2)
    check_grads(
        jax.jit(lambda p, x: _recurrence_loss(p, x, d_window, d_h,
                                              autodiff_reference=False)),
        (params, inputs), order=1, modes=["rev"], eps=1e-6, atol=1e-6, rtol=1e-6)


def test_recursive_draws_do_not_depend_on_padding():
    rng = np.random.default_rng(1)
    B, T, D = 2, 5, 1
    W = jnp.asarray(0.3 * rng.standard_normal((D + 1, 2 * D)))
    exo = jnp.asarray(rng.standard_normal((B, T + 3, 1)))
    kw = {"d_h": D, "init_scale": 0.5, "min_scale": 1e-3}
    w0 = jnp.zeros((B, D))
    mask = jnp.concatenate([jnp.ones((B, T)), jnp.zeros((B, 3))], 1)
    h_pad, lq_pad = sample_recurrent(
        _linear_net(W, D),
        jax.random.PRNGKey(2),
        w0,
        exo,
        jnp.zeros((B, T + 3, 0)),
        mask,
        **kw,
    )
    h, lq = sample_recurrent(
        _linear_net(W, D),
        jax.random.PRNGKey(2),
        w0,
        exo[:, :T],
        jnp.zeros((B, T, 0)),
        mask[:, :T],
        **kw,
    )
    np.testing.assert_array_equal(h_pad[:, :T], h)
    np.testing.assert_array_equal(lq_pad[:, :T], lq)
    np.testing.assert_array_equal(lq_pad[:, T:], 0.0)  # masked steps add nothing


def test_forward_windows_read_ahead_and_ignore_padding():
    y = jnp.arange(6.0).reshape(1, 6, 1)
    mask = jnp.asarray([[1, 1, 1, 1, 0, 0]], dtype=float)
    f = forward_windows(y, mask, 3)
    assert f.shape == (1, 6, 6)
    np.testing.assert_array_equal(f[0, 0], [0, 1, 2, 1, 1, 1])
    np.testing.assert_array_equal(
        f[0, 3], [3, 0, 0, 1, 0, 0]
    )  # past the last real step
    short = forward_windows(y[:, :4], mask[:, :4], 3)
    np.testing.assert_array_equal(f[:, :4], short)


def test_backward_gru_state_of_real_steps_ignores_padding():
    rng = np.random.default_rng(3)
    cfg = RecognitionConfig(kind="gru", gru_size=4)
    y = jnp.asarray(rng.standard_normal((2, 8, 2)))
    u = jnp.zeros((2, 8, 0))
    mask = jnp.asarray(np.r_[np.ones(5), np.zeros(3)][None].repeat(2, 0))
    seeded = handlers.seed(observation_features, 0)
    tr = handlers.trace(seeded).get_trace("gru", cfg, y[:, :5], u[:, :5], mask[:, :5])
    params = {"gru$params": tr["gru$params"]["value"]}
    full = handlers.substitute(seeded, data=params)("gru", cfg, y, u, mask)
    short = handlers.substitute(seeded, data=params)(
        "gru", cfg, y[:, :5], u[:, :5], mask[:, :5]
    )
    assert full.shape == (2, 8, 4)
    np.testing.assert_allclose(full[:, :5], short, rtol=1e-12)


def _gru_case(lengths=(9, 6, 2), T=9, F=5, H=4):
    """Inputs, mask, flax's GRU parameters and a loss weight on the real steps."""
    rng = np.random.default_rng(0)
    lengths = np.asarray(lengths)
    mask = jnp.asarray((np.arange(T)[None] < lengths[:, None]).astype(float))
    x = jnp.asarray(rng.standard_normal((len(lengths), T, F))) * mask[..., None]
    module = recognition._backward_gru(H, "float64")
    params = module.init(jax.random.PRNGKey(1), x, jnp.asarray(lengths, jnp.int32))
    w = jnp.asarray(rng.standard_normal((len(lengths), T, H))) * mask[..., None]
    return module, params["params"], x, mask, jnp.asarray(lengths, jnp.int32), w


def test_backward_gru_equals_flax_rnn_on_real_steps_and_in_its_gradient():
    module, params, x, mask, lengths, w = _gru_case()

    @jax.jit  # one compile per loss instead of op-by-op dispatch
    def flax_loss(p):  # noqa: ANN001, ANN202
        return jnp.sum(w * module.apply({"params": p}, x, lengths) ** 3)

    @jax.jit
    def our_loss(p):  # noqa: ANN001, ANN202
        return jnp.sum(w * backward_gru(p, x, mask) ** 3)

    real = np.asarray(mask)[..., None] > 0
    ours = backward_gru(params, x, mask)
    np.testing.assert_allclose(np.where(real, ours, 0.0),
                               np.where(real, module.apply({"params": params}, x,
                                                           lengths), 0.0),
                               rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(np.where(real, 0.0, ours), 0.0)  # padding: state 0
    # the hand-written reverse pass against autodiff of flax's cell
    for a, b in zip(jax.tree.leaves(jax.jit(jax.grad(our_loss))(params)),
                    jax.tree.leaves(jax.jit(jax.grad(flax_loss))(params)), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-13)
    from jax.test_util import check_grads

    check_grads(our_loss, (params,), order=1, modes=["rev"], eps=1e-6, atol=1e-6,
                rtol=1e-6)


def test_encoder_registers_one_flax_module_and_round_trips():
    cfg = EncoderConfig(hidden=(5,))
    x = jnp.ones((3, 4))
    tr = handlers.trace(handlers.seed(window_encoder, 0)).get_trace("enc", cfg, x, 2)
    (site,) = [s for s in tr.values() if s["type"] == "param"]
    assert site["name"] == "enc$params"
    tree = site["value"]
    # flatten as fit_svi does for a FittedModel, then rebuild
    flat = {
        f"enc$params/{layer}/{p}": np.asarray(v)
        for layer, leaves in tree.items()
        for p, v in leaves.items()
    }
    rebuilt = module_params(flat | {"noise": np.ones(1)}, "enc")
    jax.tree.map(np.testing.assert_array_equal, rebuilt, tree)
    nested = nest_module_params(flat | {"noise": np.ones(1)})
    assert set(nested) == {"enc$params", "noise"}
    with pytest.raises(KeyError, match=r"no site 'dec\$params'"):
        module_params(flat, "dec")


@pytest.mark.parametrize(
    ("cls", "kwargs", "match"),
    [
        (RecognitionConfig, {"hidden": (0,)}, "hidden layer widths must be > 0"),
        (
            RecognitionConfig,
            {"hidden": "wide"},
            "hidden layer widths must be > 0|sequence of",
        ),
        (RecognitionConfig, {"init_scale": 1e-5}, "init_scale must be > min_scale"),
        (RecognitionConfig, {"min_scale": 0.0}, "min_scale must be > 0"),
        (EncoderConfig, {"window": -1}, "EncoderConfig.window must be > 0"),
    ],
)
def test_bad_recognition_config(cls, kwargs, match):
    with pytest.raises(ConfigError, match=match):
        cls(**kwargs)
