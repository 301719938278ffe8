"""Minibatches of training data: units along each entry's axis, drawn per epoch.

Training data are arrays with one axis per minibatched unit (the architecture's
``batch_axis``: axis 0 unless it says otherwise); entries without one (masks,
layouts) are held whole by every minibatch. The indices are drawn on the host
(:func:`batch_schedule`: one seeded permutation per epoch) and gathered on the
device inside the compiled step (:func:`minibatch`).
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

__all__ = ["batch_schedule", "minibatch", "n_units"]


def n_units(data: dict[str, Any], axes: dict[str, int | None]) -> int:
    """The minibatched units of training ``data`` (size of each entry's ``axes``).

    Raises:
        ValueError: no minibatched entry, or entries of different unit counts.
    """
    units = {k: int(v.shape[axes[k]]) for k, v in data.items() if axes[k] is not None}
    if not units:
        raise ValueError(f"training data {sorted(data)} has no minibatched entry")
    if len(set(units.values())) > 1:
        raise ValueError(f"training data entries have different unit counts: {units}")
    return next(iter(units.values()))


def minibatch(
    data: dict[str, Any], idx: Any, axes: dict[str, int | None], **take: Any
) -> dict[str, Any]:
    """Units ``idx`` of every entry of ``data`` along its ``axes`` (``None``: whole)."""
    return {k: v if axes[k] is None else jnp.take(v, idx, axis=axes[k], **take)
            for k, v in data.items()}


def batch_schedule(n: int, batch_size: int | None, steps: int, seed: int) -> np.ndarray:
    """Minibatch indices ``(steps, B)``: a fresh permutation of ``n`` per epoch."""
    if batch_size is None or batch_size >= n:
        return np.empty((steps, 0), dtype=np.int32)
    rng = np.random.default_rng(seed)
    per_epoch = n // batch_size
    epochs = -(-steps // per_epoch)
    perms = [rng.permutation(n)[: per_epoch * batch_size] for _ in range(epochs)]
    return np.concatenate(perms).reshape(-1, batch_size)[:steps].astype(np.int32)
