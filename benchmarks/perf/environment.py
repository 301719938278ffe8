"""What a table records about this process and machine, and the precision switch."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

from perf.settings import ROOT


def thread_settings() -> dict[str, str]:
    """Thread and allocator environment of this process (recorded with every table)."""
    from rgp_zoo.runtime import TUNED_MALLOC_ENV

    keys = (
        "XLA_FLAGS",
        "OPENBLAS_NUM_THREADS",
        "OMP_NUM_THREADS",
        "MKL_NUM_THREADS",
        "JAX_PLATFORMS",
        "JAX_ENABLE_X64",
        *TUNED_MALLOC_ENV,
    )
    out = {k: os.environ.get(k, "(unset)") for k in keys}
    try:
        out["affinity"] = str(len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        out["affinity"] = "n/a"
    return out


def machine() -> dict[str, object]:
    """CPU, cores, memory, OS and package versions."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = "unknown"
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = f"{int(line.split()[1]) / 2**20:.1f} GiB"
    except OSError:
        pass
    from importlib import metadata

    versions = {}
    for name in ("jax", "jaxlib", "numpyro", "optax", "numpy", "scipy", "gpjax"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "memory": mem,
        "os": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "versions": versions,
    }


def load_average() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def git_commit() -> str:
    """The checked-out commit (short hash; ``+`` if the tree has changes)."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True,
                              text=True).stdout.strip()

    head = git("rev-parse", "--short", "HEAD")
    return head + ("+" if git("status", "--porcelain", "--untracked-files=no") else "")


def set_precision(precision: str) -> None:
    import jax

    jax.config.update("jax_enable_x64", precision == "f64")
