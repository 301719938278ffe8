"""The latent RGP's layers: their site names and their initialisation from data.

* Names: with ``H ≥ 2`` stacked latent layers, layer ``l``'s sites are scoped
  ``layer{l}/`` (:func:`layer_prefix`, :func:`layer_scope`, :func:`scoped_name`);
  a single layer's are unscoped.
* Initialisation: :func:`layer_init_params` gives a sparse-GP layer's ``Z`` (a
  subset of its input rows) and ARD lengthscales (also used by
  :mod:`rgp_zoo.models.gp_ssm`), :func:`pca_skip` the recognition mean's linear
  skip from the outputs' principal components (REVARB initialises the latent means
  from the outputs; Mattos et al. 2016).
"""

from __future__ import annotations

import contextlib

import numpy as np
from numpyro import handlers

from rgp_zoo.gp.layer import SparseGPConfig, default_lengthscale, init_inducing_inputs

__all__ = [
    "layer_init_params",
    "layer_prefix",
    "layer_scope",
    "pca_skip",
    "scoped_name",
]


def layer_prefix(layer: int, num_layers: int) -> str:
    """Layer ``layer``'s (0-based) scope: ``""`` for one layer, else ``layer{l+1}``."""
    return "" if num_layers == 1 else f"layer{layer + 1}"


def layer_scope(layer: int, num_layers: int) -> contextlib.AbstractContextManager:
    """A ``handlers.scope`` of :func:`layer_prefix` (none for a single layer)."""
    prefix = layer_prefix(layer, num_layers)
    return handlers.scope(prefix=prefix) if prefix else contextlib.nullcontext()


def scoped_name(prefix: str, name: str) -> str:
    """The site name ``name`` under the scope ``prefix`` (``name`` if it is empty)."""
    return f"{prefix}/{name}" if prefix else name


def layer_init_params(
    prefix: str, X: np.ndarray, d_out: int, gp: SparseGPConfig, seed: int
) -> dict[str, np.ndarray]:
    """Initial Z (a subset of the rows of ``X``) and ARD lengthscales from ``X``.

    Args:
        prefix: the layer's site prefix (``"f"``, ``"layer2/f"``, ``"g"``).
        X: the layer's inputs ``(n, D_in)``.
        d_out: the layer's outputs ``P``.
        gp: the layer's sparse-GP settings.
        seed: picks the rows of ``Z``.

    Returns:
        ``{prefix}/Z`` ``(M, D_in)`` (``(P, M, D_in)`` without ``share_inducing``)
        and the lengthscales ``(D_in,)`` (``(P, D_in)`` without ``share_kernel``)
        as ``{prefix}/kernel/lengthscale``, or their log as ``…/lengthscale_loc``
        for variational hyperparameters.
    """
    Z = init_inducing_inputs(X, gp.num_inducing, seed)
    if not gp.share_inducing:
        Z = np.broadcast_to(Z, (d_out,) + Z.shape).copy()
    ls = (
        default_lengthscale(X)
        if gp.init_lengthscale is None
        else np.full(X.shape[1], gp.init_lengthscale)
    )
    if not gp.share_kernel:
        ls = np.broadcast_to(ls, (d_out, X.shape[1])).copy()
    out = {f"{prefix}/Z": Z}
    if gp.hyperparameters == "point":
        out[f"{prefix}/kernel/lengthscale"] = ls
    else:
        out[f"{prefix}/kernel/lengthscale_loc"] = np.log(ls)
    return out


def pca_skip(Y: np.ndarray, d_h: int) -> np.ndarray:
    """The initial skip ``A (D_h, D_y)`` of the recognition mean (PCA of ``Y``).

    ``A y`` are the top-``D_h`` principal components of ``Y`` scaled to unit
    variance (rows past ``D_y`` zero), so that at initialisation
    ``E q(h_t) ≈ A y_t`` — REVARB initialises the latent means from the outputs.
    """
    Yc = Y - Y.mean(axis=0)
    _, s, Vt = np.linalg.svd(Yc, full_matrices=False)
    k = min(d_h, Vt.shape[0])
    std = s[:k] / np.sqrt(max(len(Y) - 1, 1))
    A = np.zeros((d_h, Y.shape[1]), Y.dtype)
    A[:k] = Vt[:k] / np.where(std > 1e-12, std, 1.0)[:, None]
    return A
