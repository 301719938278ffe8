"""Provenance of a run: versions, commit, machine, device, precision, command."""

from __future__ import annotations

import datetime as _dt
import os
import platform
import shlex
import subprocess
import sys
from importlib import metadata
from pathlib import Path

__all__ = ["command_line", "git_commit", "provenance"]

_DEPENDENCIES = (
    "jax",
    "jaxlib",
    "numpyro",
    "optax",
    "numpy",
    "scipy",
    "xarray",
    "arviz",
    "h5netcdf",
    "dask",
    "distributed",
)


def git_commit() -> str:
    """``HEAD`` of the source tree the package runs from (``+dirty`` if modified).

    ``"unknown"`` for an installed package outside a git checkout.
    """
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        return "unknown"
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def command_line(argv: list[str] | None = None) -> str:
    """The command as a user would type it (``python -m rgp_zoo.bench …``)."""
    args = sys.argv[1:] if argv is None else argv
    return " ".join(["python -m rgp_zoo.bench", *map(shlex.quote, args)]).strip()


def _versions() -> dict[str, str]:
    out = {}
    for name in _DEPENDENCIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def provenance(argv: list[str] | None = None) -> dict[str, object]:
    """Everything a results file should say about how it was made."""
    import jax

    import rgp_zoo

    dev = jax.devices()[0]
    return {
        "rgp_zoo_version": rgp_zoo.__version__,
        "commit": git_commit(),
        "dependencies": _versions(),
        "python": platform.python_version(),
        "machine": f"{platform.system()} {platform.machine()}, {os.cpu_count()} CPUs",
        "device": f"{dev.platform}:{getattr(dev, 'device_kind', str(dev))}",
        "float_precision": "float64" if jax.config.jax_enable_x64 else "float32",
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "command": command_line(argv),
        "created": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }
