"""The PRNG keys of one loss evaluation, split from its key in one call.

NumPyro's ``seed`` handler splits its key once for every site that asks for one
(each sample site, ``numpyro.prng_key()``, each plate), and each split is a
threefry call that depends on the one before. On CPU, XLA compiles every
threefry call to a while loop of about seven fused kernels (``docs/performance.md``,
*Compile anatomy*): in a latent RGP step (4.2a, GRU recognition) the chain was 7
of the step's 17 loops and 49 of its 596 fused kernels. :class:`KeyPool` instead
splits a block of :data:`POOL_BLOCK` keys at once and hands them out in the
order the sites ask (one threefry call per ``POOL_BLOCK - 1`` requests); a key
nothing consumes costs nothing (XLA removes it).

The keys are a deterministic function of the evaluation's key and the order of
the requests, so the same key gives the same draws; they differ from the draws
NumPyro's ``seed`` handler would give for the same key. With the switch off
(:func:`rgp_zoo._fast.enabled`) :func:`site_keys` leaves model and guide as they
are, so NumPyro's ``seed`` splits a key per site (other, equally valid draws).
"""

from __future__ import annotations

import functools
from typing import Any, Callable

import jax
from numpyro.primitives import Messenger

from rgp_zoo._fast.switch import enabled

__all__ = ["POOL_BLOCK", "KeyPool", "pooled_keys", "site_keys"]

#: keys split per threefry call (the last one seeds the next block)
POOL_BLOCK = 32

_KEYED_MESSAGES = ("sample", "prng_key", "plate", "control_flow")


class KeyPool:
    """Fresh keys from ``key`` on request, split :data:`POOL_BLOCK` at a time.

    Args:
        key: a PRNG key (one evaluation's: make a new pool per evaluation).
        block: keys per split (≥ 2).
    """

    def __init__(self, key: jax.Array, block: int = POOL_BLOCK) -> None:
        if block < 2:
            raise ValueError(f"KeyPool block must be >= 2, got {block}")
        self.block = int(block)
        self._spare = key
        self._keys: jax.Array | None = None
        self._next = self.block - 1

    def next_key(self) -> jax.Array:
        """A key no other request of this pool got."""
        if self._next == self.block - 1:
            keys = jax.random.split(self._spare, self.block)
            self._keys, self._spare, self._next = keys, keys[-1], 0
        key = self._keys[self._next]
        self._next += 1
        return key


class _PooledSeed(Messenger):
    """Gives every keyless site below it a key from ``pool`` (the sites NumPyro's
    ``seed`` would split a key for); sites that already have a key or a value are
    left as they are."""

    def __init__(self, pool: KeyPool) -> None:
        self.pool = pool
        super().__init__()

    def process_message(self, msg: dict[str, Any]) -> None:
        if msg["type"] not in _KEYED_MESSAGES:
            return
        if msg["kwargs"].get("rng_key") is not None or msg["value"] is not None:
            return
        msg["kwargs"]["rng_key"] = self.pool.next_key()


def pooled_keys(fn: Callable[..., Any], pool: KeyPool) -> Callable[..., Any]:
    """``fn`` (a model or guide) with its sites' keys drawn from ``pool``.

    Innermost of the handlers around ``fn``, it answers every key request before
    an enclosing ``seed`` sees it, so ``seed`` splits nothing. Wrap the model and
    the guide of one evaluation with the same pool: requests are served in the
    order they run (the guide first under NumPyro's ELBOs).
    """

    @functools.wraps(fn)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        with _PooledSeed(pool):
            return fn(*args, **kwargs)

    return wrapped


def site_keys(key: jax.Array) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """The wrapper that gives a model's and a guide's sites their keys, for one
    evaluation's ``key``: :func:`pooled_keys` over one :class:`KeyPool` of ``key``
    (tuned), or the identity (plain: NumPyro's ``seed`` splits a key per site).

    Wrap the model and the guide of one evaluation with the same wrapper.
    """
    if not enabled():
        return lambda fn: fn
    pool = KeyPool(key)
    return lambda fn: pooled_keys(fn, pool)
