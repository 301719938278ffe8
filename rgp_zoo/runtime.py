"""Process settings for program entry: float64 and the CPU settings.

The CPU settings of :mod:`rgp_zoo._fast.runtime` (BLAS threads, heap, compile
cache, XLA compile profile) are re-exported here.

None of these runs at import (no import-time side effects): the CLI, the test
session and the benchmark scripts call them once, before the first computation,
and so should a user's own program.
"""

from __future__ import annotations

from rgp_zoo._fast.runtime import (
    CACHE_MIN_COMPILE_S,
    CACHE_OPT_OUT,
    COMPILE_PROFILES,
    GLIBC_MALLOC_VARIABLES,
    MMAP_THRESHOLD,
    OPT_OUT,
    TRIM_THRESHOLD,
    TUNED_MALLOC_ENV,
    VERIFIED_JAXLIB,
    allocator_settings,
    compile_profile,
    default_cache_dir,
    enable_compilation_cache,
    limit_blas_threads,
    set_compile_profile,
    tune_allocator,
)

__all__ = [
    "CACHE_MIN_COMPILE_S",
    "CACHE_OPT_OUT",
    "COMPILE_PROFILES",
    "GLIBC_MALLOC_VARIABLES",
    "MMAP_THRESHOLD",
    "OPT_OUT",
    "TRIM_THRESHOLD",
    "TUNED_MALLOC_ENV",
    "VERIFIED_JAXLIB",
    "allocator_settings",
    "compile_profile",
    "default_cache_dir",
    "enable_compilation_cache",
    "enable_x64",
    "limit_blas_threads",
    "set_compile_profile",
    "tune_allocator",
]


def enable_x64(enabled: bool = True) -> None:
    """Switch JAX to float64 (call once, at program entry)."""
    import jax

    jax.config.update("jax_enable_x64", enabled)
