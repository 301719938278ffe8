"""Small parameter arrays packed into one vector for the SVI step.

Every parameter array costs the compiled step its own fused kernels: Adam's two
moment updates, the normalised update, the freeze mask and the parameter update,
about seven per array, which XLA compiles anew for every differently shaped array
(8-12 ms per kernel on the 2-core machines), and a latent RGP with a GRU recognition
network has 35 arrays, most of them biases and small weight matrices.
Packed, the optimiser sees one vector plus the few large arrays: the latent RGP
steps compile 120-180 fewer fused kernels (1-2.5 s less), and step within a few
per cent of the unpacked time (``docs/performance.md``, *Compile anatomy*, which
compares both: ``prepare_svi(..., max_packed_size=0)``). Large arrays stay separate
because concatenating their gradients would copy megabytes per step for no
compile-time gain (one array is a handful of kernels whatever its size).

The packing is a function of the parameters' structure, shapes and dtypes only,
so it is hashable and equal across fits of the same shapes (the step cache keys on
it). ``unpack`` splits the vector with one ``split``, whose transpose (the
gradient) is one concatenation. With the switch off (:func:`rgp_zoo._fast.enabled`)
:func:`pack_limit` is 0: nothing is packed, Adam updates every array on its own.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from rgp_zoo._fast.switch import enabled

__all__ = ["PACK_MAX_SIZE", "ParamPacking", "pack_limit"]

#: arrays of at most this many elements are packed (64 Ki: 512 KiB in float64)
PACK_MAX_SIZE = 1 << 16


def pack_limit(max_packed_size: int | None = None) -> int:
    """``max_packed_size`` when given, else :data:`PACK_MAX_SIZE` (tuned) or 0
    (plain: nothing packed)."""
    if max_packed_size is not None:
        return int(max_packed_size)
    return PACK_MAX_SIZE if enabled() else 0


@dataclass(frozen=True)
class ParamPacking:
    """How a parameter pytree maps to the step's state ``(packed, *separate)``.

    Attributes:
        treedef: the parameters' tree structure.
        shapes: each leaf's shape, in ``jax.tree.leaves`` order.
        dtypes: each leaf's dtype name.
        packed: indices of the leaves in the packed vector, in order.
        separate: indices of the leaves kept as their own arrays, in order.
    """

    treedef: Any
    shapes: tuple[tuple[int, ...], ...]
    dtypes: tuple[str, ...]
    packed: tuple[int, ...]
    separate: tuple[int, ...]

    @classmethod
    def of(cls, tree: Any, max_packed_size: int = PACK_MAX_SIZE) -> ParamPacking:
        """The packing of ``tree``: leaves of at most ``max_packed_size`` elements
        and of the most common such dtype go into the vector, the rest stay apart."""
        leaves, treedef = jax.tree.flatten(tree)
        shapes = tuple(tuple(int(d) for d in np.shape(x)) for x in leaves)
        dtypes = tuple(jnp.asarray(x).dtype.name for x in leaves)
        small = [i for i, s in enumerate(shapes) if int(np.prod(s)) <= max_packed_size]
        dtype = Counter(dtypes[i] for i in small).most_common(1)
        packed = tuple(i for i in small if dtype and dtypes[i] == dtype[0][0])
        separate = tuple(i for i in range(len(leaves)) if i not in packed)
        return cls(treedef, shapes, dtypes, packed, separate)

    @property
    def packed_dtype(self) -> str:
        """dtype of the packed vector (when nothing is packed, the first leaf's)."""
        if self.packed:
            return self.dtypes[self.packed[0]]
        return self.dtypes[0] if self.dtypes else jnp.zeros(()).dtype.name

    @property
    def packed_size(self) -> int:
        """Length of the packed vector."""
        return sum(int(np.prod(self.shapes[i])) for i in self.packed)

    def _check(self, tree: Any) -> list[Any]:
        leaves, treedef = jax.tree.flatten(tree)
        if treedef != self.treedef:
            raise ValueError(
                f"parameter tree {treedef} does not match the packing's {self.treedef}"
            )
        return leaves

    def _packed_vector(self, pieces: list[jax.Array]) -> jax.Array:
        if not pieces:
            return jnp.zeros((0,), self.packed_dtype)
        return jnp.concatenate(pieces)

    def pack(self, tree: Any) -> tuple[jax.Array, ...]:
        """The step state ``(packed (n,), *separate leaves)`` of a parameter tree."""
        leaves = self._check(tree)
        vector = self._packed_vector([jnp.ravel(leaves[i]) for i in self.packed])
        return (vector, *(jnp.asarray(leaves[i]) for i in self.separate))

    def unpack(self, state: tuple[jax.Array, ...]) -> Any:
        """The parameter tree of a step state (inverse of :meth:`pack`)."""
        vector, *separate = state
        leaves: list[Any] = [None] * len(self.shapes)
        if self.packed:
            sizes = [int(np.prod(self.shapes[i])) for i in self.packed]
            pieces = jnp.split(vector, np.cumsum(sizes)[:-1].tolist())
            for i, piece in zip(self.packed, pieces, strict=True):
                leaves[i] = piece.reshape(self.shapes[i])
        for i, leaf in zip(self.separate, separate, strict=True):
            leaves[i] = leaf
        return jax.tree.unflatten(self.treedef, leaves)

    def pack_mask(self, mask: Any) -> tuple[jax.Array, ...]:
        """A per-leaf scalar mask tree (0/1 per leaf) in the state's layout: the
        packed leaves' values repeated over their elements, the separate leaves'
        scalars as they are."""
        leaves = self._check(mask)
        vector = self._packed_vector([
            jnp.full(int(np.prod(self.shapes[i])), leaves[i], self.packed_dtype)
            for i in self.packed
        ])
        return (vector, *(jnp.asarray(leaves[i]) for i in self.separate))
