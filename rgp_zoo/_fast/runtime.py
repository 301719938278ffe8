"""Process settings for program entry on CPU: BLAS threads, heap, compile cache and
XLA compile profile.

None of these runs at import (no import-time side effects): the CLI, the test
session and the benchmark scripts call them once, before the first computation,
and so should a user's own program (``docs/performance.md`` has the numbers).
:mod:`rgp_zoo.runtime` (beside ``enable_x64``) and :mod:`rgp_zoo` re-export them.

With the switch off (``RGP_ZOO_FAST=0``, :func:`rgp_zoo._fast.enabled`) the plain
path leaves the process as it is: :func:`limit_blas_threads` sets nothing and
:func:`tune_allocator` calls no ``mallopt``. The compile cache and the compile
profile are explicit choices of the caller (with their own opt-outs) and do not
change what is computed; they apply either way.
"""

from __future__ import annotations

import ctypes
import os
import platform
import warnings
from pathlib import Path

from rgp_zoo._fast.switch import ENV, enabled

__all__ = [
    "COMPILE_PROFILES",
    "allocator_settings",
    "compile_profile",
    "enable_compilation_cache",
    "limit_blas_threads",
    "set_compile_profile",
    "tune_allocator",
]

#: glibc ``mallopt`` parameters (``<malloc.h>``)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: requests below this come from the heap, not from a fresh ``mmap`` (bytes)
MMAP_THRESHOLD = 1 << 30
#: free memory at the top of the heap kept rather than returned to the OS (bytes)
TRIM_THRESHOLD = (1 << 31) - 1
#: set to ``default`` to leave the C library's allocator as it is
OPT_OUT = "RGP_ZOO_MALLOC"
#: the environment that gives a new process the same heap settings (glibc reads it at start)
TUNED_MALLOC_ENV = {
    "MALLOC_MMAP_THRESHOLD_": str(MMAP_THRESHOLD),
    "MALLOC_TRIM_THRESHOLD_": str(TRIM_THRESHOLD),
}
#: every variable through which the environment can set glibc's malloc
GLIBC_MALLOC_VARIABLES = (*TUNED_MALLOC_ENV, "GLIBC_TUNABLES")
_state: dict[str, str] = {}


def limit_blas_threads(n: int = 1) -> None:
    """Default OpenBLAS to ``n`` threads (call once, at program entry).

    jaxlib's CPU Cholesky and triangular solves go through SciPy's OpenBLAS, whose
    threads compete with XLA's own pool: on the shared 2-core machines a 200x200
    Cholesky stalled for up to 300 ms and a 200x1024 triangular solve ran 2-4x
    slower with the default threading (``docs/performance.md``). The library reads
    ``OPENBLAS_NUM_THREADS`` when the first factorisation loads it, so this must
    run before that; an explicit setting in the environment wins. Sets nothing
    with the switch off.
    """
    if not enabled():
        return
    os.environ.setdefault("OPENBLAS_NUM_THREADS", str(int(n)))


def _user_set_glibc_malloc() -> bool:
    return any(k in os.environ for k in GLIBC_MALLOC_VARIABLES)


def tune_allocator() -> dict[str, str]:
    """Keep freed buffers in the process instead of unmapping them (glibc only).

    XLA on CPU allocates every intermediate of a step with ``malloc``. With
    glibc's defaults, buffers of megabytes come from ``mmap`` or are trimmed
    back to the OS when freed, so the next step takes a page fault on every
    4 KiB page it writes: at the mocap size (1024 x 1240 windows, 62 full
    q(u) factors of 100 x 100) that was half of a float64 GP-NARX step
    (``docs/performance.md``, *Allocator*). This sets glibc's mmap threshold to
    1 GiB and its trim threshold to 2 GiB in this process (``mallopt``) and in
    the environment, so spawned workers start with it. The cost: memory freed
    after a peak stays in the process (resident) until it exits.

    Does nothing with the switch off (``RGP_ZOO_FAST=0``), when
    ``RGP_ZOO_MALLOC=default``, when the environment already
    sets glibc's malloc (``GLIBC_TUNABLES``, ``MALLOC_*_THRESHOLD_``: an explicit
    setting wins) or off glibc. Idempotent.

    Returns:
        :func:`allocator_settings`.
    """
    if _state:
        return allocator_settings()
    if not enabled():
        _state["status"] = f"default ({ENV}=0)"
    elif os.environ.get(OPT_OUT, "").lower() == "default":
        _state["status"] = f"default ({OPT_OUT}=default)"
    elif _user_set_glibc_malloc():
        _state["status"] = "environment (glibc malloc variables already set)"
    elif platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        _state["status"] = "default (not glibc)"
    else:
        libc = ctypes.CDLL("libc.so.6")
        ok = libc.mallopt(_M_MMAP_THRESHOLD, ctypes.c_int(MMAP_THRESHOLD)) == 1
        ok &= libc.mallopt(_M_TRIM_THRESHOLD, ctypes.c_int(TRIM_THRESHOLD)) == 1
        if ok:
            os.environ.update(TUNED_MALLOC_ENV)
            _state["status"] = "tuned"
        else:  # pragma: no cover - an older glibc that rejects the values
            _state["status"] = "default (mallopt refused)"
    return allocator_settings()


def allocator_settings() -> dict[str, str]:
    """What :func:`tune_allocator` did and the glibc settings now in force."""
    out = {"status": _state.get("status", "default (tune_allocator not called)")}
    for key in GLIBC_MALLOC_VARIABLES:
        out[key] = os.environ.get(key, "(unset)")
    return out


#: set to ``off`` to compile every process afresh
CACHE_OPT_OUT = "RGP_ZOO_COMPILE_CACHE"
#: programs that compile faster than this are not written to the cache (s)
CACHE_MIN_COMPILE_S = 1.0


def default_cache_dir() -> Path:
    """``$RGP_ZOO_CACHE_DIR``, else ``$XDG_CACHE_HOME/rgp_zoo/xla`` (``~/.cache``)."""
    explicit = os.environ.get("RGP_ZOO_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "rgp_zoo" / "xla"


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Keep compiled XLA programs on disk, so a later process loads them.

    A latent-RGP step takes 11-15 s to compile on the 2-core machines, and the
    benchmark harness fits every task in a fresh worker process; with the cache
    only the first process that meets a (model, shapes, options) combination
    compiles it (``docs/performance.md``, *Compile cache*). JAX's persistent
    cache is keyed on the program, the backend and the JAX version, so an entry
    is never used for a different computation. Programs that compile in under
    :data:`CACHE_MIN_COMPILE_S` are not stored. Call at program entry, before the
    first compilation.

    The cache is trusted code: the directory is created private (``0700``); do
    not point it at a folder others can write. ``RGP_ZOO_COMPILE_CACHE=off``
    disables it.

    Args:
        path: the cache folder; default :func:`default_cache_dir`.

    Returns:
        the folder in use, or ``None`` when disabled.
    """
    if os.environ.get(CACHE_OPT_OUT, "").lower() == "off":
        return None
    import jax

    folder = Path(path) if path is not None else default_cache_dir()
    folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_S)
    # spawned workers (the benchmark's process pool) read these when JAX starts
    os.environ["JAX_COMPILATION_CACHE_DIR"] = str(folder)
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = str(CACHE_MIN_COMPILE_S)
    return folder


#: XLA CPU compiler options per profile (``docs/performance.md``, *Compile options*).
#: Measured on the 2-core machines, per SVI step against XLA's defaults (same process,
#: GP-NARX, latent RGP, GP-SSM): ``balanced`` (LLVM at -O1) compiles in 0.8-1.0x the
#: time at 0.98-1.02x the step time; ``fast-compile`` (also XLA's older loop emitters)
#: compiles in 0.5-0.65x the time at 1.07-1.20x the step time: for tests and short
#: fits, where compiling is most of the time.
COMPILE_PROFILES: dict[str, tuple[str, ...]] = {
    "xla": (),
    "balanced": ("--xla_backend_optimization_level=1",),
    "fast-compile": (
        "--xla_backend_optimization_level=1",
        "--xla_cpu_use_fusion_emitters=false",
    ),
}

#: the jaxlib series these options were measured with: XLA aborts the process on an
#: ``XLA_FLAGS`` option it does not know, so other versions get none of them
VERIFIED_JAXLIB = "0.10."


def _flag_name(flag: str) -> str:
    return flag.split("=", 1)[0]


def compile_profile() -> str:
    """The profile of :data:`COMPILE_PROFILES` that ``XLA_FLAGS`` now selects, or
    ``"custom"`` when it sets these options otherwise."""
    names = {_flag_name(f) for flags in COMPILE_PROFILES.values() for f in flags}
    given = {f for f in os.environ.get("XLA_FLAGS", "").split() if _flag_name(f) in names}
    for name, flags in COMPILE_PROFILES.items():
        if given == set(flags):
            return name
    return "custom"


def set_compile_profile(profile: str = "balanced") -> str:
    """Choose how hard XLA optimises the CPU programs of this process and its workers.

    Adds the profile's options to ``XLA_FLAGS``, which XLA reads when JAX's
    backend starts: call at program entry, before the first computation. An
    option the environment already sets is left as it is (an explicit setting
    wins). Other backends ignore these options. On a jaxlib outside
    :data:`VERIFIED_JAXLIB` nothing is set (with a warning): XLA aborts on an
    option it does not know.

    Args:
        profile: a key of :data:`COMPILE_PROFILES`.

    Returns:
        :func:`compile_profile` after the change.

    Raises:
        ValueError: an unknown profile.
        RuntimeError: JAX's backend has already started (the flags would not apply).
    """
    if profile not in COMPILE_PROFILES:
        raise ValueError(
            f"unknown compile profile {profile!r}; choose one of {sorted(COMPILE_PROFILES)}"
        )
    import jaxlib
    from jax._src import xla_bridge

    if not jaxlib.__version__.startswith(VERIFIED_JAXLIB):
        warnings.warn(
            f"compile profile {profile!r} not applied: its XLA options were verified "
            f"with jaxlib {VERIFIED_JAXLIB}x, this is jaxlib {jaxlib.__version__}",
            RuntimeWarning, stacklevel=2,
        )
        return compile_profile()
    current = os.environ.get("XLA_FLAGS", "").split()
    present = {_flag_name(f) for f in current}
    wanted = [f for f in COMPILE_PROFILES[profile] if _flag_name(f) not in present]
    if wanted and xla_bridge.backends_are_initialized():
        raise RuntimeError(
            f"set_compile_profile({profile!r}) after JAX's backend started: XLA has "
            "already read XLA_FLAGS; call it at program entry, before the first computation"
        )
    os.environ["XLA_FLAGS"] = " ".join(current + wanted)
    return compile_profile()
