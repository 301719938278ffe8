"""CPU tuning, fenced off: one switch, the plain reference path beside each piece.

rgp_zoo's steps were tuned on 2-core CPU machines, where compile time and
allocator, scatter and LAPACK overheads dominate. Every such piece lives in this
package, behind one switch (``RGP_ZOO_FAST``: 1, the default, tuned; 0 plain),
with the textbook implementation beside it:

* :mod:`~rgp_zoo._fast.linalg`: custom VJPs without scatter or batched LAPACK in
  reverse (plain: ``jnp.diagonal``, ``.at[].set``, ``jnp.linalg.cholesky``,
  ``einsum``, differentiated by JAX);
* :mod:`~rgp_zoo._fast.tril`: a scatter-free softplus Cholesky transform (plain:
  NumPyro's ``SoftplusLowerCholeskyTransform``);
* :mod:`~rgp_zoo._fast.recurrences`: hand-written reverse scans of the GRU and the
  step recognition (plain: JAX differentiates the same scans);
* :mod:`~rgp_zoo._fast.noise`: one flat, materialised normal draw (plain:
  ``jax.random.normal``);
* :mod:`~rgp_zoo._fast.keys`: one key split for all sites (plain: NumPyro's
  ``seed``, a split per site);
* :mod:`~rgp_zoo._fast.packing`: the small parameter arrays in one vector (plain:
  every array on its own);
* :mod:`~rgp_zoo._fast.cache`: compiled steps and initialisations kept across fits
  (plain: compiled afresh per fit);
* :mod:`~rgp_zoo._fast.runtime`: OpenBLAS threads and glibc ``mallopt`` at program
  entry (plain: the process as it is).

The switch is read when a function is traced (:func:`enabled`; tests use
:func:`fast_path`). Values are the same on both paths, gradients agree to rounding
(``tests/fast/``), except the key pool: its keys are another, equally valid
stream, so stochastic losses draw other numbers on the plain path. The default
(tuned) path is the one every committed result was computed with.

:mod:`~rgp_zoo._fast.hazards` keeps the note on jaxlib 0.10's hang with batched
Choleskys on CPU (what hangs, the workaround) and the warning the GP layer gives.
The measured times behind these choices are in ``docs/performance.md``.

The library's model code imports only the names below.
"""

from __future__ import annotations

import importlib
from typing import Any

#: where each public name lives; imported on first use (PEP 562), so that importing
#: this package (``rgp_zoo.runtime`` does, at program entry) loads neither JAX nor
#: NumPy: OpenBLAS reads its thread count when it is first loaded, after
#: :func:`~rgp_zoo._fast.runtime.limit_blas_threads` has set it
_HOMES = {
    "CompiledCache": "cache",
    "warn_batched_cholesky_hazard": "hazards",
    "site_keys": "keys",
    "diagonal": "linalg",
    "inverse_factor": "linalg",
    "place_strict_lower": "linalg",
    "quadratic_traces": "linalg",
    "strict_lower": "linalg",
    "standard_normal": "noise",
    "PACK_MAX_SIZE": "packing",
    "ParamPacking": "packing",
    "pack_limit": "packing",
    "gru_states": "recurrences",
    "recurrence": "recurrences",
    "split_mlp": "recurrences",
    "ENV": "switch",
    "enabled": "switch",
    "fast_path": "switch",
    "SoftplusTrilTransform": "tril",
    "softplus_tril": "tril",
}


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


__all__ = sorted(_HOMES)
