"""A jaxlib 0.10 hang on CPU that the library warns about, and its workaround.

**What hangs.** On jaxlib 0.10.2 (CPU), the reverse pass of a batched Cholesky
followed by a batched triangular solve — ``jax.grad`` of
``sum(solve_triangular(cholesky(K), R) ** 2)`` with ``K (62, 100, 100)`` and
``R (62, 100, 1024)``, jitted and called repeatedly — never returns on the 2-core
machines: the first call completes, a later one hangs. Batch 2 runs. It hangs
under either OpenBLAS threading setting and with XLA's Eigen pool at one thread;
it runs pinned to one core (``taskset -c 0``) and with XLA's concurrency-optimised
CPU scheduler switched off. In rgp_zoo this is a sparse GP layer with one kernel
matrix per output (``kernel_batch``: a vmap of ``P`` Choleskys); shared kernels
and ``Z`` (the default) factorise one matrix and are not affected, and
:func:`rgp_zoo._fast.inverse_factor` has no batched LAPACK call in its reverse
pass. On the plain path (``RGP_ZOO_FAST=0``) that reverse pass is JAX's batched
one, so stacks of more than two layers (:mod:`rgp_zoo.gp.stack`) are exposed too.

**Workaround.** ``XLA_FLAGS=--xla_cpu_enable_concurrency_optimized_scheduler=false``
set before JAX starts, or a shared kernel and ``Z``.

**Upstream.** No report of this hang was found in JAX's tracker
(https://github.com/jax-ml/jax/issues) when it was fenced off here; the standalone
reproducer kept with the project's benchmark scripts (not part of the package) is
what such a report would carry. ``docs/performance.md`` (*Per-output kernels*)
has the measured runs.
"""

from __future__ import annotations

import os
import warnings

import jax

__all__ = ["SCHEDULER_FIX", "warn_batched_cholesky_hazard"]

#: the ``XLA_FLAGS`` option that avoids the hang
SCHEDULER_FIX = "--xla_cpu_enable_concurrency_optimized_scheduler=false"


def warn_batched_cholesky_hazard(d_out: int) -> None:
    """Warn (at trace time) that ``d_out`` batched Choleskys can hang jaxlib 0.10.

    Unless ``XLA_FLAGS`` already carries :data:`SCHEDULER_FIX` (see the module
    docstring). Nothing for ``d_out <= 2``, other JAX versions or other backends.
    """
    if (
        d_out > 2
        and jax.__version__.startswith("0.10.")
        and jax.default_backend() == "cpu"
        and SCHEDULER_FIX not in os.environ.get("XLA_FLAGS", "")
    ):
        warnings.warn(
            f"one kernel matrix per output ({d_out} Choleskys in a batch) can hang "
            f"jaxlib {jax.__version__} on CPU after the first step; set "
            f"XLA_FLAGS={SCHEDULER_FIX} before JAX starts (or share the kernel and "
            "Z). See docs/performance.md.",
            RuntimeWarning,
            stacklevel=3,
        )
