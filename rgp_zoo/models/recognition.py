r"""Recognition networks: amortised Gaussian posteriors over latent states.

The weights are flax (``flax.linen``) modules registered with
:func:`numpyro.contrib.module.flax_module`, so they are ``numpyro.param`` sites
(``<name>$params``, flattened to ``<name>$params/<layer>/<kernel|bias>`` in a
fitted model) trained with the rest of the ELBO, as in NumPyro's VAE example.
The backward GRU keeps flax's ``GRUCell`` weights and initialisation but is
evaluated by :func:`backward_gru`, one ``lax.scan`` with the input products
taken before the loop.

Two pieces.

**Window encoder** (:func:`window_encoder`) — an MLP over a flattened window of
frames (and their mask) giving ``q(z) = N(μ, diag σ²)`` of a block of latent
values: the initial latent window of a latent-RGP subsequence, the initial state
of GP-SSM (PR-SSM's recognition model, Doerr et al. 2018).

**Recurrent step recognition** (:func:`sample_recurrent`) — REVARB-style
amortisation (Mattos et al. 2016; Wang 2018, thesis §4.2): for steps
``t = 1 … T``

.. math::

    q(h_t \mid \bar h_{t-1}, e_t, c_t)
        = \mathcal N(\mu_t, \operatorname{diag}\sigma_t^2),
    \qquad (\mu_t, \log\sigma_t) = \mathrm{MLP}([\bar h_{t-1}, e_t, c_t]),

applied recursively in ``lax.scan`` with reparameterised draws
``h_t = μ_t + σ_t ⊙ ε_t``, so ``q(h) = q(h̄_0) ∏_t q(h_t | h̄_{t−1}, …)`` is a
non-mean-field (autoregressive) Gaussian whose log density at the draw is
``Σ_t Σ_d [log N(ε_{t,d}; 0, 1) − log σ_{t,d}]``. ``h̄_{t−1}`` is the previous
latent window (most recent first), ``e_t`` the exogenous window (controls ``ū_t``
for the first layer, the window of the layer below for stacked layers) and
``c_t`` observation features chosen by ``RecognitionConfig.kind``:

============  =====================================================================
kind          ``c_t``
============  =====================================================================
``control``   none: the thesis's MLP on ``[h̄_{t−1}, ū_t]``
``window``    the next W frames ``y_t … y_{t+W−1}`` of the subsequence and their mask
``gru``       the state of a backward GRU over ``[y, u]``: a summary of ``y_{t:T}``
============  =====================================================================

The observation kinds read from ``t`` onwards because the exact posterior of a
(higher-order) Markov latent chain factorises as ``∏_t p(h_t | h̄_{t−1}, y_{t:T})``
(Krishnan et al. 2017, "Structured inference networks"); ``control`` sees no
observations after the initial window.

The class default is chosen on training data by the suite
``recognition_choice`` (``python -m rgp_zoo.bench run --suite recognition_choice``;
latent RGP, 800 Adam steps, 3 seeds, the three kinds on the same data and
schedule) by a rule fixed before its run: the kind with the highest mean final
training ELBO per observation (the same model; the kinds differ only in q(h), so
the higher bound is the better posterior). Mean final ELBO per observation:

====================  ===============  ===============  ===============
problem               control          window           gru
====================  ===============  ===============  ===============
sine (latent_toy*)    3.005 ± 0.047    2.917 ± 0.010    2.983 ± 0.086
toy control system    0.591 ± 0.019    0.561 ± 0.009    0.574 ± 0.027
====================  ===============  ===============  ===============

``control`` is highest on both, within one standard error of ``gru``
(the rule decides), so it is the class default; the test scores sit beside it in
``docs/results/recognition_choice.md``. The mocap presets do not take the
default: they use the kind chosen on training walks by the ``select_on_training``
suite (latent V1, each of subject 35's four training walks left out in turn, 3
seeds, mean held-out honest MSE: ``window`` 0.4457, ``gru`` 0.4462, ``control``
0.4483).

Cost per step of the scan: one MLP pass, ``O(B · Σ_k n_k n_{k+1})`` for layer
widths ``n_k``; the GRU adds one backward scan ``O(B T G (G + F))``.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import numpyro

from rgp_zoo._fast import gru_states, recurrence, split_mlp, standard_normal
from rgp_zoo.core.forecast_mode import site_value

__all__ = [
    "RECOGNITION_KINDS",
    "EncoderConfig",
    "RecognitionConfig",
    "StepNetwork",
    "forward_windows",
    "gaussian_draw",
    "gaussian_head",
    "module_params",
    "nest_module_params",
    "observation_features",
    "sample_recurrent",
    "step_network",
    "window_encoder",
]

RECOGNITION_KINDS = ("control", "window", "gru")


def _config_error(msg: str) -> Exception:
    from rgp_zoo.models.base import ConfigError

    return ConfigError(msg)


def _check_sizes(owner: str, hidden: tuple[int, ...]) -> tuple[int, ...]:
    try:
        sizes = tuple(int(h) for h in hidden)
    except (TypeError, ValueError):
        raise _config_error(
            f"{owner}.hidden must be a sequence of layer widths, got {hidden!r}"
        ) from None
    bad = [h for h in sizes if h <= 0]
    if bad:
        raise _config_error(f"{owner}.hidden layer widths must be > 0, got {sizes}")
    return sizes


def _check_scales(owner: str, init_scale: float, min_scale: float) -> None:
    if not (np.isfinite(min_scale) and min_scale > 0):
        raise _config_error(f"{owner}.min_scale must be > 0, got {min_scale}")
    if not (np.isfinite(init_scale) and init_scale > min_scale):
        raise _config_error(
            f"{owner}.init_scale must be > min_scale={min_scale}, got {init_scale}"
        )


@dataclass(frozen=True, kw_only=True)
class RecognitionConfig:
    """The recurrent step recognition ``q(h_t | h̄_{t−1}, e_t, c_t)``.

    Attributes:
        kind: observation features, ``"control"`` (thesis; the default, chosen
            on training data, see the module docstring), ``"window"`` or ``"gru"``.
        hidden: MLP hidden widths (thesis: ``(200, 200)``), each > 0; ``()`` is
            a linear map.
        window: W, frames read by kind ``"window"`` (> 0).
        gru_size: hidden size of the backward GRU of kind ``"gru"`` (> 0).
        init_scale: σ of ``q(h_t)`` at initialisation (> ``min_scale``).
        min_scale: floor added to σ (> 0).
    """

    kind: str = "control"
    hidden: tuple[int, ...] = (200, 200)
    window: int = 10
    gru_size: int = 32
    init_scale: float = 0.1
    min_scale: float = 1e-4

    def __post_init__(self) -> None:
        if self.kind not in RECOGNITION_KINDS:
            raise _config_error(
                f"unknown recognition kind {self.kind!r}; valid: "
                f"{list(RECOGNITION_KINDS)}"
            )
        object.__setattr__(
            self, "hidden", _check_sizes("RecognitionConfig", self.hidden)
        )
        if int(self.window) <= 0:
            raise _config_error(
                f"RecognitionConfig.window must be > 0, got {self.window}"
            )
        if int(self.gru_size) <= 0:
            raise _config_error(
                f"RecognitionConfig.gru_size must be > 0, got {self.gru_size}"
            )
        _check_scales("RecognitionConfig", self.init_scale, self.min_scale)


@dataclass(frozen=True, kw_only=True)
class EncoderConfig:
    """A window encoder ``q(z | frames) = N(μ, diag σ²)``.

    Attributes:
        hidden: MLP hidden widths, each > 0.
        window: frames read (> 0), or ``None`` for the architecture's default.
        init_scale: σ at initialisation (> ``min_scale``).
        min_scale: floor added to σ (> 0).
    """

    hidden: tuple[int, ...] = (200, 200)
    window: int | None = None
    init_scale: float = 0.1
    min_scale: float = 1e-4

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", _check_sizes("EncoderConfig", self.hidden))
        if self.window is not None and int(self.window) <= 0:
            raise _config_error(f"EncoderConfig.window must be > 0, got {self.window}")
        _check_scales("EncoderConfig", self.init_scale, self.min_scale)


# ----------------------------------------------------------------------------------
# flax modules (built lazily, so importing this file does not import flax)
# ----------------------------------------------------------------------------------


@functools.lru_cache(maxsize=64)
def _mlp(hidden: tuple[int, ...], out: int, dtype: str) -> Any:
    import flax.linen as nn

    class GaussianMLP(nn.Module):
        """``tanh`` MLP with a linear output layer of ``out`` units."""

        @nn.compact
        def __call__(self, x: jax.Array) -> jax.Array:
            for i, width in enumerate(hidden):
                x = nn.tanh(nn.Dense(width, param_dtype=dtype, name=f"hidden{i}")(x))
            # a small output layer: the initial q is close to N(0, init_scale²)
            return nn.Dense(
                out,
                param_dtype=dtype,
                name="out",
                kernel_init=nn.initializers.variance_scaling(1e-2, "fan_in", "normal"),
            )(x)

    return _JitInit(GaussianMLP())


@functools.lru_cache(maxsize=16)
def _backward_gru(size: int, dtype: str) -> Any:
    import flax.linen as nn

    class BackwardGRU(nn.Module):
        """A GRU run from the last real step back: ``c_t`` summarises ``x_{t:T}``.

        Its ``init`` gives the recognition's GRU parameters; :func:`backward_gru`
        evaluates them (the tests compare it with this module's ``apply``)."""

        @nn.compact
        def __call__(self, x: jax.Array, lengths: jax.Array) -> jax.Array:
            rnn = nn.RNN(
                nn.GRUCell(size, param_dtype=dtype),
                reverse=True,
                keep_order=True,
                name="gru",
            )
            return rnn(x, seq_lengths=lengths)

    return _JitInit(BackwardGRU())


class _JitInit:
    """A flax module whose ``init`` is one jit-compiled program.

    ``flax_module`` initialises the weights in the first (eager) trace of the
    guide; jitted, that is one compilation instead of an op-by-op dispatch of
    every initialiser. ``apply`` is the module's own.
    """

    def __init__(self, module: Any) -> None:
        self.module = module
        self.init = jax.jit(module.init)
        self.apply = module.apply


def _dtype_name(x: jax.Array) -> str:
    return jnp.dtype(x.dtype).name


# ----------------------------------------------------------------------------------
# pieces used by the models
# ----------------------------------------------------------------------------------


def gaussian_head(
    raw: jax.Array, d: int, init_scale: float, min_scale: float
) -> tuple[jax.Array, jax.Array]:
    """Split network output ``(..., 2d)`` into ``μ`` and ``σ = σ_min + softplus(·)``.

    The softplus is offset so that a zero pre-activation gives ``σ = init_scale``.
    """
    mu = raw[..., :d]
    sigma = min_scale + jax.nn.softplus(raw[..., d:] + _softplus_shift(init_scale,
                                                                        min_scale))
    return mu, sigma


def _softplus_shift(init_scale: float, min_scale: float) -> float:
    """``s`` with ``min_scale + softplus(s) = init_scale``."""
    return float(np.log(np.expm1(init_scale - min_scale)))


def window_encoder(
    name: str, config: EncoderConfig, x: jax.Array, d_out: int
) -> tuple[jax.Array, jax.Array]:
    """Register the encoder ``name`` and return ``μ, σ`` of shape ``(B, d_out)``.

    Args:
        name: the module's site name (``<name>$params``; scopes apply).
        config: its configuration.
        x: flattened windows ``(B, F)``.
        d_out: number of latent values encoded.
    """
    from numpyro.contrib.module import flax_module

    net = flax_module(
        name,
        _mlp(config.hidden, 2 * d_out, _dtype_name(x)),
        input_shape=(1, x.shape[-1]),
    )
    return gaussian_head(net(x), d_out, config.init_scale, config.min_scale)


@dataclass(frozen=True)
class StepNetwork:
    """The step MLP with its first layer split at the recurrent inputs.

    ``MLP([h̄_{t−1}, x_t])`` for the recurrent window ``h̄_{t−1} (…, d_window)`` and
    the inputs known before the scan, ``x_t = [e_t, c_t]``: the first layer is
    ``h̄_{t−1} K_h + (x_t K_x + b)``, so :meth:`static_projection` computes the
    bracket for every step in one matrix product outside ``lax.scan``, and only
    ``d_window`` of the first layer's inputs stay in the loop (its gradient
    ``K̄_x = Σ_t x_tᵀ ḡ_t`` is then one product too, not a per-step accumulation).
    Same weights (flax's ``hidden{i}``/``out`` ``Dense`` layout) and the same
    function as the unsplit MLP, up to rounding.

    Attributes:
        params: the module's flax params (``{"hidden0": {"kernel", "bias"}, …}``).
        d_window: width of the recurrent part of the input.
    """

    params: Mapping[str, Any]
    d_window: int

    @property
    def _layers(self) -> list[str]:
        hidden = sorted((k for k in self.params if k.startswith("hidden")),
                        key=lambda k: int(k[len("hidden"):]))
        return [*hidden, "out"]

    def static_projection(self, x: jax.Array) -> jax.Array:
        """``x K_x + b`` of the first layer for ``x (…, d_in − d_window)``."""
        first = self.params[self._layers[0]]
        return x @ first["kernel"][self.d_window:] + first["bias"]

    def recurrent_weights(self) -> tuple[jax.Array, tuple[tuple[jax.Array, ...], ...]]:
        """The weights used inside the loop.

        Returns:
            the first layer's window rows ``(d_window, H_0)`` and the
            ``(kernel, bias)`` of every later layer.
        """
        first, *rest = self._layers
        later = tuple((self.params[n]["kernel"], self.params[n]["bias"]) for n in rest)
        return self.params[first]["kernel"][: self.d_window], later

    def __call__(self, window: jax.Array, projected: jax.Array) -> jax.Array:
        """``(…, 2 d_h)`` from ``window (…, d_window)`` and its step's projection."""
        kernel_h, later = self.recurrent_weights()
        return split_mlp(kernel_h, later, window, projected)[0]


def step_network(
    name: str, config: RecognitionConfig, d_in: int, d_h: int, dtype: Any, *,
    d_window: int,
) -> StepNetwork:
    """Register the step MLP ``name`` (``[h̄_{t−1}, e_t, c_t] (…, d_in) → (…, 2d_h)``).

    Returns:
        the split network over its registered weights (:class:`StepNetwork`).
    """
    from numpyro.contrib.module import flax_module

    net = flax_module(
        name, _mlp(config.hidden, 2 * d_h, jnp.dtype(dtype).name), input_shape=(1, d_in)
    )
    # Module.apply with a method returning the weights the closure was given
    params = net(method=lambda module: module.variables["params"])
    return StepNetwork(params=params, d_window=int(d_window))


def forward_windows(y: jax.Array, mask: jax.Array, width: int) -> jax.Array:
    """``[y_t m_t, …, y_{t+W−1} m_{t+W−1}, m_t, …, m_{t+W−1}]`` per step.

    Steps past the end (and masked steps) read zeros with mask 0, so padding a
    subsequence does not change the features of its real steps.

    Args:
        y: ``(B, T, D)``.
        mask: ``(B, T)`` (1 on real steps).
        width: W.

    Returns:
        ``(B, T, W·D + W)``.
    """
    B, T, D = y.shape
    m = mask.astype(y.dtype)
    ym = jnp.concatenate([y * m[..., None], jnp.zeros((B, width - 1, D), y.dtype)], 1)
    mm = jnp.concatenate([m, jnp.zeros((B, width - 1), y.dtype)], 1)
    ys = [ym[:, k : k + T] for k in range(width)]
    ms = [mm[:, k : k + T, None] for k in range(width)]
    return jnp.concatenate(ys + ms, axis=-1)


def observation_features(
    name: str, config: RecognitionConfig, y: jax.Array, u: jax.Array, mask: jax.Array
) -> jax.Array:
    """Observation features ``c_t`` of the recognition kind, ``(B, T, F)``.

    Args:
        name: site name of the GRU module (kind ``"gru"``).
        config: the recognition configuration.
        y: ``(B, T, D_y)`` the subsequence's observations (zero-padded).
        u: ``(B, T, D_u)`` its controls (``D_u`` may be 0).
        mask: ``(B, T)``.
    """
    if config.kind == "control":
        return jnp.zeros(y.shape[:2] + (0,), y.dtype)
    if config.kind == "window":
        return forward_windows(y, mask, int(config.window))
    x = jnp.concatenate([y, u], axis=-1) * mask[..., None].astype(y.dtype)
    module = _backward_gru(int(config.gru_size), _dtype_name(y))
    # the parameters of flax's GRUCell (site, tree and initialisation), evaluated
    # by backward_gru (flax's nn.RNN gives the same real steps)
    params = numpyro.param(
        f"{name}$params",
        lambda key: module.init(key, x, jnp.sum(mask, -1).astype(jnp.int32))["params"],
    )
    return backward_gru(params, x, mask)


def backward_gru(params: Mapping[str, Any], x: jax.Array, mask: jax.Array) -> jax.Array:
    """The backward GRU's state at every step, ``(B, T, H)``: ``c_t`` summarises
    ``x_{t:T'}`` (``T'`` the last real step).

    The state of flax's ``nn.RNN(nn.GRUCell(H), reverse=True, keep_order=True)``
    with ``seq_lengths`` on the real steps (``params``: its ``{"GRUCell_0": …}``
    tree), written as one reverse ``lax.scan`` whose body holds only the
    recurrent product: the three input products of every step are one product
    before the loop. Masked steps keep the state (0 after the last real step).

    Args:
        params: the GRU cell's weights (``ir, iz, in`` kernel and bias; ``hr, hz``
            kernel; ``hn`` kernel and bias).
        x: inputs ``(B, T, F)``.
        mask: ``(B, T)``, 1 on real steps (padding after them).
    """
    cell = params["GRUCell_0"]
    w_in = jnp.concatenate([cell[g]["kernel"] for g in ("ir", "iz", "in")], axis=1)
    b_in = jnp.concatenate([cell[g]["bias"] for g in ("ir", "iz", "in")])
    w_h = jnp.concatenate([cell[g]["kernel"] for g in ("hr", "hz", "hn")], axis=1)
    b_hn = cell["hn"]["bias"]
    projected = jnp.swapaxes(x @ w_in + b_in, 0, 1)  # (T, B, 3H)
    states = gru_states(projected, w_h, b_hn, jnp.swapaxes(mask > 0, 0, 1))
    return jnp.swapaxes(states, 0, 1)


def _std_normal_logpdf(eps: jax.Array) -> jax.Array:
    return -0.5 * (eps * eps + jnp.log(2.0 * jnp.pi))


def sample_recurrent(
    net: StepNetwork,
    key: jax.Array,
    window0: jax.Array,
    exo: jax.Array,
    feat: jax.Array,
    mask: jax.Array,
    *,
    d_h: int,
    init_scale: float,
    min_scale: float,
    loc_offset: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """Draw ``h_1 … h_T`` recursively from the step recognition (``lax.scan``).

    The noise ``ε ~ N(0, I)`` is one time-major ``(T, B, d_h)`` draw; under JAX's
    partitionable threefry (``jax_threefry_partitionable``, the default) each value
    depends only on its index, so the draws of the first ``T'`` steps do not depend
    on how far the subsequence is padded. Everything that does not depend on the draws — the noise and the
    first layer's product with ``[e_t, c_t]`` — is computed for all steps before
    the scan, which carries only the latent window (:func:`rgp_zoo._fast.recurrence`,
    which has a hand-written reverse pass).

    Args:
        net: the step network (:func:`step_network`).
        key: PRNG key.
        window0: the initial latent window ``h̄_0`` ``(B, L·d_h)``, most recent first.
        exo: exogenous windows ``e_t`` ``(B, T, E)``.
        feat: observation features ``c_t`` ``(B, T, F)``.
        mask: ``(B, T)``; masked steps add nothing to the log density.
        d_h: latent dimension.
        init_scale: σ at a zero pre-activation (:func:`gaussian_head`).
        min_scale: floor of σ.
        loc_offset: ``(B, T, d_h)`` added to ``μ_t`` (a linear skip from the
            observations), or ``None``.

    Returns:
        ``h (B, T, d_h)`` and ``log q(h_t | …)`` per step ``(B, T)`` (0 where masked).
    """
    B, T = exo.shape[:2]
    # time-major: with JAX's partitionable threefry each draw depends only on its
    # index, so the first T' steps' noise does not depend on the padding
    eps = standard_normal(key, (T, B, d_h), window0.dtype)
    projected = net.static_projection(jnp.concatenate([exo, feat], axis=-1))
    if loc_offset is None:
        loc_offset = jnp.zeros(exo.shape[:2] + (d_h,), window0.dtype)
    kernel_h, layers = net.recurrent_weights()
    shift = _softplus_shift(float(init_scale), float(min_scale))
    h, sigma = recurrence(
        (int(d_h), shift, float(min_scale)),
        kernel_h,
        layers,
        window0,
        jnp.swapaxes(projected, 0, 1),
        jnp.swapaxes(loc_offset, 0, 1),
        eps,
    )
    log_q = jnp.sum(_std_normal_logpdf(eps) - jnp.log(sigma), axis=-1)  # (T, B)
    return jnp.swapaxes(h, 0, 1), jnp.swapaxes(log_q, 0, 1) * mask.astype(h.dtype)


def gaussian_draw(
    key: jax.Array, mu: jax.Array, sigma: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Reparameterised ``z = μ + σ ε`` and ``log N(z; μ, σ²)`` (last axis summed)."""
    eps = standard_normal(key, mu.shape, mu.dtype)
    return mu + sigma * eps, jnp.sum(_std_normal_logpdf(eps) - jnp.log(sigma), -1)


def nest_module_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """Fold a fitted model's flat ``<name>$params/<path>`` entries back together.

    Every group becomes one nested ``<name>$params`` entry — the param map the model and
    guide take (e.g. to evaluate the ELBO of a fitted model).
    """
    out: dict[str, Any] = {}
    for key, value in params.items():
        if "$params/" in key:
            name = key.split("$params/")[0]
            if f"{name}$params" not in out:
                out[f"{name}$params"] = module_params(params, name)
        else:
            out[key] = jnp.asarray(value)
    return out


def module_params(
    params: Mapping[str, Any], name: str, dtype: Any = None
) -> dict[str, Any]:
    """The nested flax params of module ``name`` from flat ``name$params/…`` entries.

    Raises:
        MissingParameterError: the fitted parameters hold no such module (a
            ``KeyError``).
    """
    return site_value(params, f"{name}$params", dtype)
