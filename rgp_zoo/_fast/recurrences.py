"""Hand-written reverse passes of the recognition networks' recurrences.

The backward GRU of the observation features (:func:`gru_states`) and the step
recognition's recursive draws (:func:`recurrence`) are ``lax.scan`` loops. JAX's
reverse pass of a scan accumulates each weight's gradient inside the loop, a small
product per step and layer; the hand-written reverse passes here carry only the
state's cotangent through the loop and emit the pre-activations' cotangents, so
every weight gradient is one product over all ``(t, b)`` after it. With the switch
off (:func:`rgp_zoo._fast.enabled`) JAX differentiates the same forward scans.
Values are the same either way; gradients agree to rounding
(``tests/fast/test_equivalence.py``).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from rgp_zoo._fast.switch import enabled

__all__ = ["gru_states", "recurrence", "split_mlp"]


def split_mlp(
    kernel_h: jax.Array, later: tuple, window: jax.Array, projected: jax.Array
) -> tuple[jax.Array, list[jax.Array]]:
    """The step MLP split at its recurrent inputs (recognition's ``StepNetwork``).

    ``x = window K_h + projected``, then ``tanh`` and the ``(kernel, bias)`` of each
    later layer; returns the output and the hidden activations.
    """
    x = window @ kernel_h + projected
    acts = []
    for kernel, bias in later:
        acts.append(jnp.tanh(x))
        x = acts[-1] @ kernel + bias
    return x, acts


def _gru_scan(projected, w_h, b_hn, mask):  # noqa: ANN001, ANN202
    """The reverse scan; per step the state and the residuals the reverse pass
    reads: the state before the step, the gates ``r, z``, the candidate ``n`` and
    ``a = h W_hn + b_hn``."""
    H = w_h.shape[0]

    def step(h, inputs):  # noqa: ANN001, ANN202
        p_t, m_t = inputs
        hh = h @ w_h
        r_z = jax.nn.sigmoid(p_t[:, : 2 * H] + hh[:, : 2 * H])
        r, z = r_z[:, :H], r_z[:, H:]
        a = hh[:, 2 * H :] + b_hn
        n = jnp.tanh(p_t[:, 2 * H :] + r * a)
        new = jnp.where(m_t[:, None], (1.0 - z) * n + z * h, h)
        return new, (new, h, r, z, n, a)

    h0 = jnp.zeros((projected.shape[1], H), projected.dtype)
    _, out = jax.lax.scan(step, h0, (projected, mask), reverse=True)
    return out


def gru_states(
    projected: jax.Array, w_h: jax.Array, b_hn: jax.Array, mask: jax.Array
) -> jax.Array:
    """States ``(T, B, H)`` of the backward GRU, time-major.

    ``projected (T, B, 3H)``: the input products ``x_t W_in + b_in`` of the three
    gates; ``w_h (H, 3H)`` the recurrent kernels, ``b_hn (H,)``; ``mask (T, B)``
    boolean. The forward pass is one reverse ``lax.scan`` (:func:`_gru_scan`);
    tuned, its reverse pass is hand-written (:func:`_gru_states`), plain, JAX
    differentiates the scan.
    """
    if enabled():
        return _gru_states(projected, w_h, b_hn, mask)
    return _gru_scan(projected, w_h, b_hn, mask)[0]


@jax.custom_vjp
def _gru_states(projected, w_h, b_hn, mask):  # noqa: ANN001, ANN202
    """:func:`gru_states` whose reverse pass is a scan forward in time carrying the
    state's cotangent ``(B, H)`` and emitting the gate pre-activations'
    cotangents, from which ``W_h``'s gradient is one product over all ``(t, b)``
    after the loop."""
    return _gru_scan(projected, w_h, b_hn, mask)[0]


def _gru_states_fwd(projected, w_h, b_hn, mask):  # noqa: ANN001, ANN202
    states, *residuals = _gru_scan(projected, w_h, b_hn, mask)
    return states, (w_h, mask, *residuals)


def _gru_states_bwd(residuals, g_states):  # noqa: ANN001, ANN202
    w_h, mask, h_prev, r, z, n, a = residuals

    def back(g_carry, inputs):  # noqa: ANN001, ANN202
        g_out, m_t, h_t, r_t, z_t, n_t, a_t = inputs
        g = g_carry + g_out
        m = m_t[:, None]
        g_npre = g * (1.0 - z_t) * (1.0 - n_t * n_t)
        g_rpre = g_npre * a_t * r_t * (1.0 - r_t)
        g_zpre = g * (h_t - n_t) * z_t * (1.0 - z_t)
        g_p = jnp.where(m, jnp.concatenate([g_rpre, g_zpre, g_npre], -1), 0.0)
        g_hh = jnp.where(m, jnp.concatenate([g_rpre, g_zpre, g_npre * r_t], -1), 0.0)
        g_h = jnp.where(m, g * z_t, g) + g_hh @ w_h.T
        return g_h, (g_p, g_hh)

    # the forward scan ran from the last step back; its reverse runs from the first
    _, (g_projected, g_hh) = jax.lax.scan(
        back, jnp.zeros_like(h_prev[0]), (g_states, mask, h_prev, r, z, n, a)
    )
    H = w_h.shape[0]
    g_w_h = jnp.einsum("tbi,tbj->ij", h_prev, g_hh)
    g_b_hn = jnp.sum(g_hh[..., 2 * H :], axis=(0, 1))
    return g_projected, g_w_h, g_b_hn, None


_gru_states.defvjp(_gru_states_fwd, _gru_states_bwd)


def _recurrence_scan(head, kernel_h, layers, window0, projected, offset, eps):  # noqa: ANN001, ANN202
    """The forward scan; per step also the residuals the reverse pass reads."""
    d_h, shift, min_scale = head

    def step(window, inputs):  # noqa: ANN001, ANN202
        p_t, o_t, eps_t = inputs
        x, acts = split_mlp(kernel_h, layers, window, p_t)
        z = x[:, d_h:] + shift
        sigma = min_scale + jax.nn.softplus(z)
        h_t = x[:, :d_h] + o_t + sigma * eps_t
        new = jnp.concatenate([h_t, window[:, : window.shape[1] - d_h]], axis=-1)
        return new, (h_t, sigma, window, tuple(acts), jax.nn.sigmoid(z))

    _, out = jax.lax.scan(step, window0, (projected, offset, eps))
    return out


def recurrence(
    head: tuple[int, float, float], kernel_h: jax.Array, layers: tuple,
    window0: jax.Array, projected: jax.Array, offset: jax.Array, eps: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """``h (T, B, d_h)`` and ``σ (T, B, d_h)`` of the recursive draws
    ``h_t = μ_t + offset_t + σ_t ε_t`` of the step recognition.

    ``head = (d_h, shift, min_scale)`` (``σ = min_scale + softplus(z + shift)``);
    ``kernel_h (L·d_h, H_0)`` the first layer's rows for the window ``(B, L·d_h)``
    (``window0`` the first, most recent first), ``layers`` the ``(kernel, bias)``
    pairs after the first; ``projected (T, B, H_0)``, ``offset`` and
    ``eps (T, B, d_h)`` time-major. The forward pass is one ``lax.scan``
    (:func:`_recurrence_scan`); tuned, its reverse pass is hand-written
    (:func:`_recurrence`), plain, JAX differentiates the scan.
    """
    if enabled():
        return _recurrence(head, kernel_h, layers, window0, projected, offset, eps)
    h, sigma, *_ = _recurrence_scan(head, kernel_h, layers, window0, projected,
                                    offset, eps)
    return h, sigma


@functools.partial(jax.custom_vjp, nondiff_argnums=(0,))
def _recurrence(head, kernel_h, layers, window0, projected, offset, eps):  # noqa: ANN001, ANN202
    """:func:`recurrence` whose reverse pass is a reverse scan carrying only the
    window's cotangent ``(B, L·d_h)`` and emitting each step's pre-activation
    cotangents, from which every weight gradient is one product over all ``(t, b)``
    after the loop (autodiff accumulates a per-step product per layer in the loop).
    """
    h, sigma, *_ = _recurrence_scan(head, kernel_h, layers, window0, projected,
                                    offset, eps)
    return h, sigma


def _recurrence_fwd(head, kernel_h, layers, window0, projected, offset, eps):  # noqa: ANN001, ANN202
    h, sigma, windows, acts, dsoft = _recurrence_scan(
        head, kernel_h, layers, window0, projected, offset, eps
    )
    return (h, sigma), (kernel_h, layers, windows, acts, dsoft, sigma, eps)


def _recurrence_bwd(head, residuals, cotangents):  # noqa: ANN001, ANN202
    d_h = head[0]
    kernel_h, layers, windows, acts, dsoft, sigma, eps = residuals
    g_h, g_sigma = cotangents

    def back(g_window, inputs):  # noqa: ANN001, ANN202
        gh_t, gs_t, eps_t, dsoft_t, acts_t = inputs
        g_loc = gh_t + g_window[:, :d_h]  # h_t is also the window's first entry
        g_pre = jnp.concatenate([g_loc, (g_loc * eps_t + gs_t) * dsoft_t], axis=-1)
        g_layers = []
        for (kernel, _), a in zip(reversed(layers), reversed(acts_t)):
            g_layers.append(g_pre)
            g_pre = (g_pre @ kernel.T) * (1.0 - a * a)
        g_prev = g_pre @ kernel_h.T + jnp.concatenate(
            [g_window[:, d_h:], jnp.zeros_like(g_window[:, :d_h])], axis=-1
        )
        return g_prev, (g_pre, tuple(reversed(g_layers)), g_loc)

    g_window0, (g_first, g_layers, g_loc) = jax.lax.scan(
        back, jnp.zeros_like(windows[0]), (g_h, g_sigma, eps, dsoft, acts),
        reverse=True,
    )
    g_kernel_h = jnp.einsum("tbi,tbj->ij", windows, g_first)
    g_weights = tuple(
        (jnp.einsum("tbi,tbj->ij", a, g), jnp.sum(g, axis=(0, 1)))
        for a, g in zip(acts, g_layers)
    )
    return g_kernel_h, g_weights, g_window0, g_first, g_loc, g_loc * sigma


_recurrence.defvjp(_recurrence_fwd, _recurrence_bwd)
