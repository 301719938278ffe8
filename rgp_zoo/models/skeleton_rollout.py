"""Free simulation of the skeleton GP-NARX, cascading down the joint tree.

One ``lax.scan`` over time (:func:`~rgp_zoo.models.rollout.narx_rollout`); inside a
step the joints are drawn in topological (parents-first) order, so a child's
control window starts with its parent's value *drawn at that step*; the control
``u`` is the test sequence's. :class:`RolloutPlan` is the static (hashable) wiring
of one step, the jitted simulation is compiled once per plan.

Cost per step ``O(S Σ_j M (D^j_in + P_j))`` for ``S`` paths and ``M`` inducing
points per joint.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from rgp_zoo.gp.posterior import GPLayerPosterior
from rgp_zoo.models.rollout import narx_rollout

__all__ = ["HORIZON_BUCKET", "RolloutPlan", "simulate"]

#: rollouts run a horizon rounded up to a multiple of this (controls padded by
#: repeating the last window), so test sequences of similar lengths share one
#: compiled rollout; the extra steps are dropped
HORIZON_BUCKET = 32


@dataclass(frozen=True)
class RolloutPlan:
    """Static (hashable) wiring of one rollout step.

    Attributes:
        lag_y: own-output lags ``L_y`` of every joint.
        lag_u: control lags ``L_u`` (0 without coupling).
        history: past output frames a step reads, ``max(L_y, L_u − 1)``.
        d_y: ``D_y``, all channels.
        d_u: ``D_u`` of the control (0 without).
        channels: each joint's channel indices, joints in topological order.
        parents: each joint's parent (index into ``channels``), -1 for no parent
            input.
        takes_u: whether each joint's control window holds ``u``.
    """

    lag_y: int
    lag_u: int
    history: int
    d_y: int
    d_u: int
    channels: tuple[tuple[int, ...], ...]
    parents: tuple[int, ...]  # -1: no parent input
    takes_u: tuple[bool, ...]


@partial(jax.jit, static_argnums=0)
def simulate(
    plan: RolloutPlan,
    posts: tuple[GPLayerPosterior, ...],
    alphas: tuple[jax.Array, ...],
    noises: tuple[jax.Array, ...],
    seed_y: jax.Array,
    u_win: jax.Array,
    key: jax.Array,
) -> jax.Array:
    """Sample paths of every channel, the joints drawn parents first at each step.

    Args:
        plan: the step's wiring (static: one compilation per plan).
        posts: each joint's layer posterior (topological order).
        alphas: each joint's ``u`` draws ``(S, P_j, M)`` as
            :meth:`~rgp_zoo.gp.posterior.GPLayerPosterior.sample_alpha` gives them.
        noises: each joint's noise variance ``(P_j,)``.
        seed_y: the last ``history`` true frames ``(history, D_y)``, oldest first.
        u_win: control windows ``(H, L_u·D_u)``, one per simulated step.
        key: the noise's PRNG key.

    Returns:
        ``(S, H, D_y)``, channels in the data's order.
    """
    L, D, Lu = plan.history, plan.d_y, plan.lag_u
    flat = np.concatenate([np.asarray(c) for c in plan.channels])
    inverse = np.argsort(flat)  # joint-major draws -> channel order

    def step(x, k, t):  # noqa: ANN001, ANN202
        S = x.shape[0]
        hist = x[:, : L * D].reshape(S, L, D)  # hist[:, i] = y_{t-1-i}
        u = x[:, L * D :].reshape(S, Lu, plan.d_u) if plan.d_u else None
        keys = jax.random.split(k, len(plan.channels))
        drawn: list[jax.Array] = []
        for j, ch in enumerate(plan.channels):
            parts = [hist[:, : plan.lag_y][:, :, list(ch)].reshape(S, -1)]
            ctrl = []
            if plan.parents[j] >= 0:
                p = plan.parents[j]
                past = hist[:, : Lu - 1][:, :, list(plan.channels[p])]
                ctrl.append(jnp.concatenate([drawn[p][:, None], past], axis=1))
            if plan.takes_u[j]:
                ctrl.append(u)
            if ctrl:
                parts.append(jnp.concatenate(ctrl, axis=-1).reshape(S, -1))
            mean, var = posts[j].f_given_u(jnp.concatenate(parts, axis=-1), alphas[j])
            eps = jax.random.normal(keys[j], mean.shape, dtype=mean.dtype)
            drawn.append(mean + jnp.sqrt(var + noises[j]) * eps)
        return jnp.concatenate(drawn, axis=-1)[:, inverse]

    return narx_rollout(step, seed_y, u_win, key, alphas[0].shape[0])
