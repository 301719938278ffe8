"""Provenance of a run: versions, commit, machine, device, precision, command.

Committed results come from clean commits (STYLE §5): :func:`check_clean_output`
refuses a results folder inside the source tree's ``benchmarks/results/`` while
that tree has uncommitted changes to tracked files (``--allow-dirty`` for
scratch output); other folders, such as the default ``bench-results/``, are
never refused. Each task record stores the command, commit and dirty flag that
produced it (:mod:`rgp_zoo.bench.store`).
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import shlex
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from rgp_zoo.bench.errors import DirtyTreeError

__all__ = [
    "COMMITTED_RESULTS",
    "check_clean_output",
    "command_line",
    "dirty_files",
    "git_commit",
    "provenance",
    "source_root",
]

#: where committed results live, relative to the source tree's root
COMMITTED_RESULTS = Path("benchmarks") / "results"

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


def source_root() -> Path | None:
    """The git checkout the package runs from (``None`` for an installed package)."""
    root = Path(__file__).resolve().parents[2]
    return root if (root / ".git").exists() else None


def _git(root: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(root), *args],
        capture_output=True,
        text=True,
        timeout=10,
        check=True,
    ).stdout


def dirty_files(root: Path) -> list[str]:
    """Tracked files of the work tree ``root`` with uncommitted changes.

    Untracked files are not counted (as in :func:`git_commit`'s ``+dirty``).

    Raises:
        OSError: git is missing; ``subprocess.SubprocessError``: git failed.
    """
    out = _git(root, "status", "--porcelain", "--untracked-files=no")
    return [line[3:] for line in out.splitlines() if line.strip()]


def git_commit(root: Path | None = None) -> str:
    """``HEAD`` of the source tree (default: the package's), ``+dirty`` if modified.

    ``"unknown"`` for an installed package outside a git checkout.
    """
    root = root or source_root()
    if root is None:
        return "unknown"
    try:
        head = _git(root, "rev-parse", "HEAD").strip()
        dirty = dirty_files(root)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def check_clean_output(
    out: str | Path, *, allow_dirty: bool = False, root: Path | None = None
) -> None:
    """Refuse to write committed results from a tree with uncommitted changes.

    Args:
        out: the results folder a run will write.
        allow_dirty: write anyway (scratch output; the records say ``+dirty``).
        root: the source tree (default :func:`source_root`); ``out`` is refused
            only when it lies under ``root/benchmarks/results``.

    Raises:
        DirtyTreeError: names the modified files and the way out.
    """
    root = root or source_root()
    if allow_dirty or root is None:
        return
    committed = (Path(root) / COMMITTED_RESULTS).resolve()
    target = Path(out).resolve()
    if target != committed and committed not in target.parents:
        return
    try:
        dirty = dirty_files(Path(root))
    except (OSError, subprocess.SubprocessError) as exc:
        raise DirtyTreeError(
            f"{out} is under {COMMITTED_RESULTS}/ (committed results) but git could "
            f"not say whether {root} is clean ({exc}); pass --allow-dirty for "
            "scratch output"
        ) from None
    if dirty:
        shown = ", ".join(dirty[:10]) + (
            f" and {len(dirty) - 10} more" if len(dirty) > 10 else ""
        )
        raise DirtyTreeError(
            f"refusing to write {out}: it is under {COMMITTED_RESULTS}/ (committed "
            f"results), which must come from a clean commit, and {root} has "
            f"uncommitted changes to {len(dirty)} tracked file(s): {shown}. Commit "
            "or stash them, write elsewhere (e.g. bench-results/), or pass "
            "--allow-dirty for scratch output (the records say +dirty)"
        )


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
