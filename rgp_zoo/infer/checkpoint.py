"""Checkpoints of fitted models as one ``.npz`` (arrays + a JSON header), no pickle.

Layout: every parameter under ``param:<name>``, every extra array under
``extra:<name>``, the ELBO trace under ``elbo_trace`` and a UTF-8 JSON header under
``__header__`` holding the format version, architecture, config class and values,
and training record. Files are written atomically (temporary file + rename) and
read with ``allow_pickle=False``.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from rgp_zoo import __version__
from rgp_zoo.io import atomic_write_with
from rgp_zoo.models.base import FittedModel, config_from_dict, config_to_dict

__all__ = ["FORMAT_VERSION", "CheckpointError", "load_checkpoint", "save_checkpoint"]

FORMAT_VERSION = 1
_MAGIC = "rgp_zoo-checkpoint"


class CheckpointError(ValueError):
    """A checkpoint is corrupted, foreign, or does not match what was expected."""


def save_checkpoint(path: str | Path, fitted: FittedModel) -> Path:
    """Write ``fitted`` to ``path`` (``.npz`` appended if missing), atomically."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_suffix(path.suffix + ".npz")
    header = {
        "magic": _MAGIC,
        "format_version": FORMAT_VERSION,
        "package_version": __version__,
        "architecture": fitted.architecture,
        "config_class": type(fitted.config).__qualname__,
        "config": config_to_dict(fitted.config),
        "n_obs": fitted.n_obs,
        "fit_seconds": fitted.fit_seconds,
        "compile_seconds": fitted.compile_seconds,
    }
    arrays: dict[str, np.ndarray] = {
        "__header__": np.frombuffer(json.dumps(header).encode(), dtype=np.uint8),
        "elbo_trace": np.asarray(fitted.elbo_trace),
    }
    arrays.update({f"param:{k}": np.asarray(v) for k, v in fitted.params.items()})
    arrays.update({f"extra:{k}": np.asarray(v) for k, v in fitted.extras.items()})
    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)

    atomic_write_with(path, write)
    return path


def load_checkpoint(
    path: str | Path,
    *,
    expected_architecture: str | None = None,
    expected_config: Any | None = None,
) -> FittedModel:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Args:
        path: the ``.npz`` file.
        expected_architecture: refuse a checkpoint of another architecture.
        expected_config: refuse a checkpoint whose config differs.

    Raises:
        CheckpointError: unreadable/corrupted file, not an rgp_zoo checkpoint,
            unsupported format version, unknown architecture, or a mismatch with
            the expected architecture/config (the message says which).
    """
    from rgp_zoo.models import UnknownArchitectureError, get_architecture

    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise CheckpointError(f"{path}: not a readable checkpoint ({exc})") from exc
    if "__header__" not in arrays:
        raise CheckpointError(f"{path}: no rgp_zoo header; not an rgp_zoo checkpoint")
    try:
        header = json.loads(arrays["__header__"].tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: corrupted header ({exc})") from exc
    if header.get("magic") != _MAGIC:
        raise CheckpointError(f"{path}: not an rgp_zoo checkpoint (bad magic)")
    if header.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {header.get('format_version')} is not "
            f"supported (this rgp_zoo reads version {FORMAT_VERSION})"
        )
    name = header["architecture"]
    if expected_architecture is not None and name != expected_architecture:
        raise CheckpointError(
            f"{path}: checkpoint is of architecture {name!r}, expected "
            f"{expected_architecture!r}"
        )
    try:
        arch = get_architecture(name)
    except UnknownArchitectureError as exc:
        raise CheckpointError(f"{path}: {exc}") from exc
    if header["config_class"] != arch.Config.__qualname__:
        raise CheckpointError(
            f"{path}: config class {header['config_class']!r} does not match "
            f"architecture {name!r} ({arch.Config.__qualname__!r})"
        )
    try:
        config = config_from_dict(arch.Config, header["config"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: config cannot be rebuilt ({exc})") from exc
    if expected_config is not None and config != expected_config:
        raise CheckpointError(
            f"{path}: checkpoint config differs from the expected config:\n"
            f"  checkpoint: {config}\n  expected:   {expected_config}"
        )
    return FittedModel(
        architecture=name,
        config=config,
        params={k[6:]: v for k, v in arrays.items() if k.startswith("param:")},
        elbo_trace=arrays.get("elbo_trace", np.zeros(0)),
        n_obs=int(header["n_obs"]),
        fit_seconds=float(header["fit_seconds"]),
        compile_seconds=float(header["compile_seconds"]),
        extras={k[6:]: v for k, v in arrays.items() if k.startswith("extra:")},
    )
