"""rgp_zoo: Recurrent Gaussian Process sequence models in NumPyro/JAX.

Float64 is *not* switched on here (no import-time side effects): the CLI, the
test session and the benchmark scripts call the program-entry settings of
:mod:`rgp_zoo.runtime` (:func:`enable_x64`, :func:`limit_blas_threads`,
:func:`tune_allocator`, :func:`enable_compilation_cache`, :func:`set_compile_profile`).
"""

from importlib.metadata import PackageNotFoundError, version

from rgp_zoo.runtime import (
    allocator_settings,
    enable_compilation_cache,
    enable_x64,
    limit_blas_threads,
    set_compile_profile,
    tune_allocator,
)

try:
    __version__ = version("rgp_zoo")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

__all__ = [
    "__version__",
    "allocator_settings",
    "enable_compilation_cache",
    "enable_x64",
    "limit_blas_threads",
    "set_compile_profile",
    "tune_allocator",
]
