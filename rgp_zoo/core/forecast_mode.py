"""Forecast mode: a NumPyro function run with a fit's parameters bound to its sites.

An architecture's free simulation is a NumPyro function that declares the param
sites it needs through the same helpers its ``model`` and ``guide`` use (the
sparse-GP layer's :func:`~rgp_zoo.gp.posterior.sparse_gp_posterior`,
:func:`~rgp_zoo.gp.likelihoods.noise_variance` …) and records the paths as a
``numpyro.deterministic`` site. :func:`run_forecast` runs it under
``handlers.substitute`` with the fitted values, so a site's name is written once,
where it is declared, and never rebuilt by hand from a flat dict of names.

The substitution is strict: a param site the fit does not hold raises
:class:`MissingParameterError` naming it (the default would silently return the
site's initial value and forecast from an untrained model). A pytree-valued site
(``flax_module``'s ``name$params``), which a fit stores flat as one entry per
leaf (``name$params/hidden0/kernel`` …), is nested back (:func:`site_value`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import jax
import jax.numpy as jnp
from numpyro import handlers

__all__ = ["MissingParameterError", "run_forecast", "site_value", "with_fitted_params"]


class MissingParameterError(KeyError):
    """A forecast declared a param site that the fitted parameters do not hold."""

    def __str__(self) -> str:  # KeyError would print the message quoted
        return str(self.args[0])


def site_value(params: Mapping[str, Any], name: str, dtype: Any = None) -> Any:
    """The value of site ``name``: ``params[name]``, or its flat leaves nested.

    A fit stores a pytree-valued site as one entry ``name/<path>`` per leaf.

    Args:
        params: fitted values by name.
        name: the site.
        dtype: cast the leaves to it (default: as stored).

    Raises:
        MissingParameterError: neither ``name`` nor any ``name/…`` leaf is there.
    """
    if name in params:
        return jax.tree.map(lambda v: jnp.asarray(v, dtype=dtype), params[name])
    prefix = f"{name}/"
    tree: dict[str, Any] = {}
    for key, value in params.items():
        if key.startswith(prefix):
            *parents, leaf = key[len(prefix):].split("/")
            node = tree
            for part in parents:
                node = node.setdefault(part, {})
            node[leaf] = jnp.asarray(value, dtype=dtype)
    if not tree:
        near = sorted(k for k in params if k.split("/")[-1] == name.split("/")[-1])
        raise MissingParameterError(
            f"the fitted parameters have no site {name!r}"
            + (f" (same leaf name: {near[:4]})" if near else "")
        )
    return tree


def with_fitted_params(
    fn: Callable[..., Any], params: Mapping[str, Any]
) -> Callable[..., Any]:
    """``fn`` with every param site it declares bound to ``params[name]``.

    Args:
        fn: a NumPyro function (param sites by full, scoped name).
        params: constrained values by site name, as a fit returns them (arrays,
            or pytrees for ``flax_module`` params).

    Raises (when the returned function runs):
        MissingParameterError: a declared param site is not in ``params``.
    """

    def lookup(msg: dict[str, Any]) -> Any:
        if msg["type"] != "param":
            return None  # sample sites keep their own behaviour
        return site_value(params, msg["name"])

    return handlers.substitute(fn, substitute_fn=lookup)


def run_forecast(
    fn: Callable[..., Any], params: Mapping[str, Any], *args: Any, **kwargs: Any
) -> dict[str, Any]:
    """Run ``fn(*args, **kwargs)`` with fitted ``params``; its deterministic sites.

    Returns:
        The value of every ``numpyro.deterministic`` site ``fn`` records, by name.
    """
    trace = handlers.trace(with_fitted_params(fn, params)).get_trace(*args, **kwargs)
    return {name: site["value"] for name, site in trace.items()
            if site["type"] == "deterministic"}
