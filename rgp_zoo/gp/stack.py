r"""G independent sparse-GP layers of different widths, evaluated as one stack.

Layer g has ``D_g`` inputs, ``P_g`` outputs, M inducing points, its own kernel
and Z (shared by its outputs) and a whitened q(u) — the layer of
:func:`rgp_zoo.gp.layer.sparse_gp_model` with ``share_kernel``,
``share_inducing`` and ``whiten``. The stack pads every layer to
``D = max D_g`` inputs and ``P = max P_g`` outputs (:class:`StackLayout`):

* **inputs**: X's padding columns are 0 and Z's are held at 0, so every kernel of
  :mod:`rgp_zoo.gp.kernels` sees only the layer's own dimensions (a stationary
  kernel's ``x_d − z_d`` and the linear kernel's ``x_d z_d`` vanish there); the
  lengthscale's padding is held at 1.
* **outputs**: q(u)'s padding rows are held at the whitened prior ``N(0, I)``, so
  their KL is exactly 0; the caller leaves the padded outputs out of its
  likelihood (``output_mask``).

"Held at" means the model uses ``where(mask, param, value)``: padded entries of a
parameter enter neither the ELBO nor its gradient, so the stack's ELBO is the sum
of the G layers' ELBOs (``tests/gp/test_stack.py``).

Sites (before the caller's ``scope`` prefix), the layer's with a leading G axis:

==========================  ======  ===========================================
name                        type    shape
==========================  ======  ===========================================
``Z``                       param   ``(G, M, D)``
``kernel/variance``         param   ``(G,)`` (``…_loc``/``…_scale`` if variational)
``kernel/lengthscale``      param   ``(G, D)`` (likewise)
``u``                       sample  ``(G, P, M)``
``q_loc``, q's scale        param   ``(G, P, M)``, ``(G, P, M[, M or r])``
==========================  ======  ===========================================

Why a stack: XLA compiles the kernels of a Python loop of G layers once per
distinct width and emits every layer's operations; a stack is one layer's
operations, whatever G (``docs/performance.md``, *Measurements behind the code*,
has the counts). The G Choleskys stay one
LAPACK call per layer forward and none in the reverse pass
(:func:`rgp_zoo.gp.linalg.inverse_cholesky`). A stack's products are batched
over G and run on one thread, and it pads every layer to its widest, so
:func:`partition_layers` splits layers of very different widths into a few
stacks, which also run side by side.

Cost ``O(G (M² N + M D N + M³ + P M N))`` with the padded widths.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import jax
import jax.numpy as jnp
import numpy as np
import numpyro

from rgp_zoo.gp.conditional import summed_moments
from rgp_zoo.gp.inducing import WhitenedInducingPrior
from rgp_zoo.gp.kernels import get_kernel
from rgp_zoo.gp.layer import (
    SparseGPConfig,
    _config_error,
    _inducing_inputs,
    _kernel_hyperparameters_guide,
    _kernel_hyperparameters_model,
    projected_source,
    q_u,
)
from rgp_zoo.gp.linalg import inverse_cholesky

__all__ = [
    "StackLayout",
    "check_stackable",
    "partition_layers",
    "stack_layer_params",
    "stacked_sparse_gp_guide",
    "stacked_sparse_gp_model",
    "unstack_layer_params",
]


def check_stackable(config: SparseGPConfig, what: str = "a layer stack") -> None:
    """Raise ``ConfigError`` unless ``config`` is a layer the stack supports.

    The stack needs one kernel and one Z per layer (``share_kernel``,
    ``share_inducing``) and the whitened parameterisation (the padded outputs'
    q(u) is then the prior ``N(0, I)``, whatever the layer's kernel).
    """
    bad = [name for name in ("whiten", "share_kernel", "share_inducing")
           if not getattr(config, name)]
    if bad:
        raise _config_error(
            f"{what} evaluates its layers as one stack, which needs "
            f"{', '.join(f'{b}=True' for b in bad)} in the layer's SparseGPConfig"
        )


@dataclass(frozen=True)
class StackLayout:
    """The widths of G stacked layers.

    Attributes:
        input_dims: ``D_g`` per layer (≥ 1).
        output_dims: ``P_g`` per layer (≥ 1).
    """

    input_dims: tuple[int, ...]
    output_dims: tuple[int, ...]

    def __post_init__(self) -> None:
        if len(self.input_dims) != len(self.output_dims) or not self.input_dims:
            raise ValueError(
                f"need one input and one output width per layer (≥ 1 layer), got "
                f"{self.input_dims} and {self.output_dims}"
            )
        if min(self.input_dims) < 1 or min(self.output_dims) < 1:
            raise ValueError(
                f"layer widths must be >= 1, got inputs {self.input_dims} and "
                f"outputs {self.output_dims}"
            )

    @classmethod
    def from_masks(cls, input_mask: np.ndarray, output_mask: np.ndarray) -> StackLayout:
        """The layout of ``input_mask (G, D)`` and ``output_mask (G, P)``."""
        return cls(tuple(int(n) for n in np.sum(input_mask, axis=1)),
                   tuple(int(n) for n in np.sum(output_mask, axis=1)))

    def subset(self, layers: Sequence[int]) -> StackLayout:
        """The layout of the layers ``layers`` (indices, in that order)."""
        return StackLayout(tuple(self.input_dims[g] for g in layers),
                           tuple(self.output_dims[g] for g in layers))

    @property
    def n_layers(self) -> int:
        """G."""
        return len(self.input_dims)

    @property
    def d_in(self) -> int:
        """D, the padded input width."""
        return max(self.input_dims)

    @property
    def d_out(self) -> int:
        """P, the padded output width."""
        return max(self.output_dims)

    @cached_property
    def input_mask(self) -> np.ndarray:
        """``(G, D)`` bool: column d is one of layer g's inputs."""
        return np.arange(self.d_in) < np.asarray(self.input_dims)[:, None]

    @cached_property
    def output_mask(self) -> np.ndarray:
        """``(G, P)`` bool: row p is one of layer g's outputs."""
        return np.arange(self.d_out) < np.asarray(self.output_dims)[:, None]

    def pad_inputs(self, xs: Sequence[np.ndarray]) -> np.ndarray:
        """The layers' inputs ``(N, D_g)`` as one zero-padded ``(G, N, D)``."""
        return self._pad(xs, self.input_dims, self.d_in, "inputs")

    def pad_outputs(self, ys: Sequence[np.ndarray]) -> np.ndarray:
        """The layers' targets ``(N, P_g)`` as one zero-padded ``(G, N, P)``."""
        return self._pad(ys, self.output_dims, self.d_out, "outputs")

    def _pad(self, arrays: Sequence[np.ndarray], widths: tuple[int, ...], width: int,
             what: str) -> np.ndarray:
        if len(arrays) != self.n_layers:
            raise ValueError(f"{len(arrays)} {what} arrays for {self.n_layers} layers")
        n = arrays[0].shape[0]
        out = np.zeros((self.n_layers, n, width), dtype=np.result_type(*arrays))
        for g, (a, w) in enumerate(zip(arrays, widths, strict=True)):
            if a.shape != (n, w):
                raise ValueError(
                    f"layer {g}'s {what} have shape {a.shape}, the layout says {(n, w)}"
                )
            out[g, :, :w] = a
        return out


def partition_layers(layout: StackLayout, n_stacks: int) -> tuple[tuple[int, ...], ...]:
    """Split G layers into at most ``n_stacks`` stacks of similar widths.

    A stack pads its layers to its widest, so the split minimises the padded
    width ``Σ_stacks G_s (D_s + P_s)`` (what the stack's ``M N (D + P)`` terms
    cost; the ``M² N + M³`` terms are per layer whatever the split): layers sorted
    by ``(D_g, P_g)``, cut into contiguous runs by dynamic programming, with
    fewer stacks where more would not cut the padding. Deterministic.

    Returns:
        The stacks, each the indices of its layers in ascending order, ordered by
        their smallest index.
    """
    if n_stacks < 1:
        raise ValueError(f"n_stacks must be >= 1, got {n_stacks}")
    order = sorted(range(layout.n_layers),
                   key=lambda g: (layout.input_dims[g], layout.output_dims[g], g))
    D = [layout.input_dims[g] for g in order]
    P = [layout.output_dims[g] for g in order]
    n, k_max = len(order), min(n_stacks, len(order))

    def cost(i: int, j: int) -> int:  # sorted layers i..j-1 as one stack
        return (j - i) * (max(D[i:j]) + max(P[i:j]))

    inf = float("inf")
    # best[k][j]: the first j sorted layers in k stacks; cut[k][j]: where the last starts
    best = [[inf] * (n + 1) for _ in range(k_max + 1)]
    cut = [[0] * (n + 1) for _ in range(k_max + 1)]
    best[0][0] = 0
    for k in range(1, k_max + 1):
        for j in range(1, n + 1):
            for i in range(k - 1, j):
                c = best[k - 1][i] + cost(i, j)
                if c < best[k][j]:
                    best[k][j], cut[k][j] = c, i
    k = min(range(1, k_max + 1), key=lambda kk: (best[kk][n], kk))
    runs, j = [], n
    while k:
        i = cut[k][j]
        runs.append(tuple(sorted(order[i:j])))
        j, k = i, k - 1
    return tuple(sorted(runs))


# --------------------------------------------------------------------------------
# the sites
# --------------------------------------------------------------------------------
def stacked_sparse_gp_model(
    X: jax.Array, input_mask: jax.Array, output_mask: jax.Array, *,
    config: SparseGPConfig,
) -> tuple[jax.Array, jax.Array]:
    """Model side of the stack: declare the sites, return moments of every layer's f.

    Args:
        X: the layers' inputs, zero-padded, ``(G, N, D)``
            (:meth:`StackLayout.pad_inputs`).
        input_mask: ``(G, D)`` bool (:attr:`StackLayout.input_mask`).
        output_mask: ``(G, P)`` bool (:attr:`StackLayout.output_mask`).
        config: every layer's configuration (:func:`check_stackable` must hold).

    Returns:
        ``mean (G, P, N)`` and ``Σ_n var (G, P)``: of ``q(f)`` (estimator
        ``analytic``) or of ``p(f | u)`` at the sampled ``u`` (``sampled_u``).
        Padded outputs have mean 0 and finite variances; mask them out.
    """
    check_stackable(config)
    (G, D), P = input_mask.shape, output_mask.shape[1]
    variance, lengthscale = _kernel_hyperparameters_model(D, (G,), config)
    lengthscale = jnp.where(input_mask, lengthscale, 1.0)
    Z = jnp.where(input_mask[:, None, :], _inducing_inputs(D, (G,), config), 0.0)
    kernel = get_kernel(config.kernel).kernel(variance, lengthscale)  # leaves (G, …)
    Kzz = jax.vmap(lambda k, z: k(z, z))(kernel, Z)
    Kzx = jax.vmap(lambda k, z, x: k(z, x))(kernel, Z, X)  # (G, M, N)
    kxx = jax.vmap(lambda k, x: k.diag(x))(kernel, X)
    A = inverse_cholesky(Kzz, config.jitter) @ Kzx  # (G, M, N) = L_z⁻¹ K_zx
    u = numpyro.sample("u", WhitenedInducingPrior((G, P), config.num_inducing, X.dtype))
    coeff, factor, diag = projected_source(u, (G, P), config, rows=output_mask)

    def moments(a, k, m, f, d):  # noqa: ANN001, ANN202 - one layer, Pk = 1
        return summed_moments(a[None], k[None], m, f, d)

    # (None, a q family without that term, is an empty pytree to vmap)
    return jax.vmap(moments)(A, kxx, coeff, factor, diag)


def stacked_sparse_gp_guide(
    input_mask: jax.Array, output_mask: jax.Array, *, config: SparseGPConfig
) -> jax.Array:
    """Guide side of the stack: q over the hyperparameters (if variational) and u.

    Returns:
        The sampled ``u (G, P, M)`` (padded rows drawn from ``N(0, I)``).
    """
    check_stackable(config)
    _kernel_hyperparameters_guide(input_mask.shape[1], (input_mask.shape[0],), config,
                                  input_mask)
    return numpyro.sample("u", q_u(output_mask.shape, config, rows=output_mask))


# --------------------------------------------------------------------------------
# per-layer views of the stacked parameters
# --------------------------------------------------------------------------------
#: which axis of a stacked param (after the layer axis) is padded, by site name:
#: ``"D"`` the inputs (last axis), ``"P"`` the outputs (first axis after G)
_PADDED_AXIS = {
    "Z": "D", "kernel/lengthscale": "D", "kernel/lengthscale_loc": "D",
    "kernel/lengthscale_scale": "D", "kernel/variance": None,
    "kernel/variance_loc": None, "kernel/variance_scale": None,
    "q_loc": "P", "q_scale": "P", "q_scale_tril": "P", "q_cov_factor": "P",
    "q_cov_diag": "P",
}


def _site(name: str, prefix: str) -> str:
    return f"{prefix}/{name}" if prefix else name


def unstack_layer_params(
    params: Mapping[str, np.ndarray], prefix: str, layout: StackLayout,
    extra: Mapping[str, str] | None = None,
) -> list[dict[str, np.ndarray]]:
    """Layer g's parameters as :func:`~rgp_zoo.gp.layer.sparse_gp_model` names them.

    Args:
        params: stacked values by full site name (constrained).
        prefix: the stack's scope prefix, e.g. ``"joints/f"``.
        layout: the stack's widths.
        extra: further stacked params ``{site: "P" | "D" | None}`` to slice
            alike (e.g. a likelihood's ``(G, P)`` noise), named relative to the
            prefix's parent.

    Returns:
        One dict per layer, keyed by the unprefixed site names (``Z``,
        ``kernel/variance``, ``q_loc`` …, and ``extra``'s names), of copies.
    """
    parent = prefix.rpartition("/")[0]
    sites = {_site(n, prefix): (n, axis) for n, axis in _PADDED_AXIS.items()}
    sites.update({_site(n, parent): (n, axis) for n, axis in (extra or {}).items()})
    out: list[dict[str, np.ndarray]] = [{} for _ in range(layout.n_layers)]
    for full, (name, axis) in sites.items():
        if full not in params:
            continue
        value = np.asarray(params[full])
        for g, layer in enumerate(out):
            v = value[g]
            if axis == "D":
                v = v[..., : layout.input_dims[g]]
            elif axis == "P":
                v = v[: layout.output_dims[g]]
            layer[name] = np.array(v)  # a copy: editing a view leaves params be
    return out


#: values a padded entry is given when per-layer params are stacked (those of the
#: prior; the model holds padded entries at such values anyway)
_PAD_VALUE = {"kernel/lengthscale": 1.0, "kernel/lengthscale_scale": 1.0,
              "q_scale": 1.0, "q_cov_diag": 1.0}


def stack_layer_params(
    layers: Sequence[Mapping[str, np.ndarray]], prefix: str, layout: StackLayout,
    extra: Mapping[str, str] | None = None,
) -> dict[str, np.ndarray]:
    """The inverse of :func:`unstack_layer_params`: per-layer params, padded and
    stacked under ``prefix`` (``extra`` under the prefix's parent)."""
    parent = prefix.rpartition("/")[0]
    axes = {**_PADDED_AXIS, **(extra or {})}
    out: dict[str, np.ndarray] = {}
    for name in layers[0]:
        if name not in axes:
            raise KeyError(f"{name!r} is not a site of the layer stack")
        axis = axes[name]
        parts = []
        for layer in layers:
            v = np.asarray(layer[name])
            if axis is not None:
                ax = v.ndim - 1 if axis == "D" else 0
                width = layout.d_in if axis == "D" else layout.d_out
                if name == "q_scale_tril":  # padded rows: the identity factor
                    eye = np.broadcast_to(np.eye(v.shape[-1]), (width,) + v.shape[1:])
                    v = np.concatenate([v, eye[v.shape[0]:]], axis=0)
                else:
                    pad = [(0, 0)] * v.ndim
                    pad[ax] = (0, width - v.shape[ax])
                    v = np.pad(v, pad, constant_values=_PAD_VALUE.get(name, 0.0))
            parts.append(v)
        is_extra = extra is not None and name in extra
        out[_site(name, parent if is_extra else prefix)] = np.stack(parts)
    return out
