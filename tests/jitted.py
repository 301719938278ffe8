"""ELBO evaluations under ``jit`` for the tests, one compiled program per model.

An eager ``elbo.loss`` of a NumPyro model dispatches (and compiles) every primitive
on its own: for the models of this zoo that is 2-10 s of a test's time, where one
``jit`` of the whole loss is well under one. The compiled loss is cached by what it
closes over (ELBO class and options, model, guide, static keyword arguments), so
tests that evaluate the same model on same-shaped data compile it once.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import jax

_CACHE: dict[tuple, Callable] = {}


def _elbo_key(elbo: Any) -> tuple:
    return (type(elbo), tuple(sorted((k, repr(v)) for k, v in vars(elbo).items())))


def elbo_loss(
    elbo: Any,
    key: jax.Array,
    params: Mapping[str, Any],
    model: Callable,
    guide: Callable,
    data: Any = None,
    **static: Any,
) -> Any:
    """``elbo.loss(key, params, model, guide, data, **static)`` under ``jit``.

    ``static`` (configs, ``n_total``) must be hashable; they are compiled in.
    ``data=None`` calls model and guide without a positional argument.
    """
    cache_key = (_elbo_key(elbo), model, guide, data is None,
                 tuple(sorted(static.items())))
    fn = _CACHE.get(cache_key)
    if fn is None:
        if data is None:
            def loss(k, p, d):  # noqa: ANN001, ANN202, ARG001
                return elbo.loss(k, p, model, guide, **static)
        else:
            def loss(k, p, d):  # noqa: ANN001, ANN202
                return elbo.loss(k, p, model, guide, d, **static)
        fn = _CACHE[cache_key] = jax.jit(loss)
    return fn(key, params, data)
