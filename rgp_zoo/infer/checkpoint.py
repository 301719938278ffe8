"""Checkpoints of fitted models as one ``.npz`` (arrays + a JSON header), no pickle.

Layout: every parameter under ``param:<name>``, every extra array under
``extra:<name>``, the ELBO trace under ``elbo_trace`` and a UTF-8 JSON header under
``__header__`` holding the format version, architecture, config class and values,
training record, a manifest of the arrays' shapes (``param_shapes``,
``extra_shapes``) and the training data's signature (``train_signature``:
dimensions, channel names, lengths, labels). The manifest and signature are
optional on reading, so files written before they were added still load (checked
less). Files are written atomically (temporary file + rename) and read with
``allow_pickle=False``.

Loading checks the file against what it claims to hold: the header's entries and
their types, the arrays against the manifest, and — for architectures that can
derive it (:func:`~rgp_zoo.infer.training.param_shapes`) — the
parameter names and shapes against what the architecture's initialisation gives
for the config and the recorded training signature. A deleted, added or
re-shaped array raises :class:`CheckpointError` naming it.
"""

from __future__ import annotations

import json
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from rgp_zoo import __version__
from rgp_zoo.infer.training import param_shapes
from rgp_zoo.io import atomic_write_with
from rgp_zoo.models.base import FittedModel
from rgp_zoo.models.config_io import config_from_dict, config_to_dict

__all__ = ["FORMAT_VERSION", "CheckpointError", "load_checkpoint", "save_checkpoint"]

FORMAT_VERSION = 1
_MAGIC = "rgp_zoo-checkpoint"

#: header entries every checkpoint has, with the JSON types they must have
_REQUIRED: dict[str, tuple[type, ...]] = {
    "architecture": (str,),
    "config_class": (str,),
    "config": (dict,),
    "n_obs": (int,),
    "fit_seconds": (int, float),
    "compile_seconds": (int, float),
}


class CheckpointError(ValueError):
    """A checkpoint is corrupted, foreign, or does not match what was expected."""


def save_checkpoint(path: str | Path, fitted: FittedModel) -> Path:
    """Write ``fitted`` to ``path`` (``.npz`` appended if missing), atomically."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_suffix(path.suffix + ".npz")
    params = {k: np.asarray(v) for k, v in fitted.params.items()}
    extras = {k: np.asarray(v) for k, v in fitted.extras.items()}
    header = {
        "magic": _MAGIC,
        "format_version": FORMAT_VERSION,
        "package_version": __version__,
        "architecture": fitted.architecture,
        "config_class": type(fitted.config).__qualname__,
        "config": config_to_dict(fitted.config),
        "n_obs": int(fitted.n_obs),
        "fit_seconds": float(fitted.fit_seconds),
        "compile_seconds": float(fitted.compile_seconds),
        "param_shapes": {k: list(v.shape) for k, v in params.items()},
        "extra_shapes": {k: list(v.shape) for k, v in extras.items()},
        "train_signature": fitted.train_signature,
    }
    arrays: dict[str, np.ndarray] = {
        "__header__": np.frombuffer(json.dumps(header).encode(), dtype=np.uint8),
        "elbo_trace": np.asarray(fitted.elbo_trace),
    }
    arrays.update({f"param:{k}": v for k, v in params.items()})
    arrays.update({f"extra:{k}": v for k, v in extras.items()})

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
            unsupported format version (or one that is not an integer), a
            missing or mistyped header entry, unknown architecture, a mismatch
            with the expected architecture/config, or parameter/extra arrays
            that are missing, unexpected, mis-shaped, non-numeric or non-finite
            (against the header's manifest and the architecture's own
            initialisation; the message names them).
    """
    path = Path(path)
    arrays, header = _read(path)
    name = header["architecture"]
    arch, config = _architecture_and_config(
        path, header, expected_architecture, expected_config
    )
    params = {k[6:]: v for k, v in arrays.items() if k.startswith("param:")}
    extras = {k[6:]: v for k, v in arrays.items() if k.startswith("extra:")}
    _check_values(path, params)
    for key, found in (("param_shapes", params), ("extra_shapes", extras)):
        if key in header:
            _compare(path, f"{key[:-7]} array", found,
                     _manifest(path, header, key), "the header's manifest")
    signature = _signature(path, header)
    if signature:
        expected = _architecture_shapes(path, arch, config, signature)
        if expected is not None:
            _compare(path, "param array", params, expected,
                     f"what {name!r} initialises for this config and training data "
                     f"(D_y={signature.get('D_y')}, D_u={signature.get('D_u')})")
    trace = arrays.get("elbo_trace", np.zeros(0))
    if trace.ndim != 1 or not np.issubdtype(trace.dtype, np.number):
        raise CheckpointError(
            f"{path}: elbo_trace must be a 1-D numeric array, got dtype {trace.dtype} "
            f"and shape {trace.shape}"
        )
    return FittedModel(
        architecture=name,
        config=config,
        params=params,
        elbo_trace=trace,
        n_obs=header["n_obs"],
        fit_seconds=float(header["fit_seconds"]),
        compile_seconds=float(header["compile_seconds"]),
        extras=extras,
        train_signature=signature,
    )


def _read(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The file's arrays and its checked header (magic, version, entries)."""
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
    if not isinstance(header, dict):
        raise CheckpointError(
            f"{path}: corrupted header (a JSON {type(header).__name__}, expected an "
            "object)"
        )
    if header.get("magic") != _MAGIC:
        raise CheckpointError(f"{path}: not an rgp_zoo checkpoint (bad magic)")
    _check_version(path, header)
    _check_header(path, header)
    return arrays, header


def _architecture_and_config(
    path: Path,
    header: dict[str, Any],
    expected_architecture: str | None,
    expected_config: Any | None,
) -> tuple[Any, Any]:
    """The header's architecture and rebuilt config, checked against the expected."""
    from rgp_zoo.models import UnknownArchitectureError, get_architecture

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
    except (TypeError, ValueError, KeyError) as exc:
        raise CheckpointError(f"{path}: config cannot be rebuilt ({exc})") from exc
    if expected_config is not None and config != expected_config:
        raise CheckpointError(
            f"{path}: checkpoint config differs from the expected config:\n"
            f"  checkpoint: {config}\n  expected:   {expected_config}"
        )
    return arch, config


def _check_version(path: Path, header: dict[str, Any]) -> None:
    """Refuse a missing, non-integer or unsupported ``format_version``."""
    if "format_version" not in header:
        raise CheckpointError(f"{path}: header has no 'format_version' entry")
    v = header["format_version"]
    if type(v) is not int:  # a bool is an int to isinstance, and True == 1
        kind = "the string" if isinstance(v, str) else f"a {type(v).__name__}"
        raise CheckpointError(
            f"{path}: checkpoint format version is {kind} {v!r}, not an integer; "
            f"this rgp_zoo reads the integer format version {FORMAT_VERSION}"
        )
    if v != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {v} is not supported (this rgp_zoo "
            f"reads version {FORMAT_VERSION})"
        )


def _check_header(path: Path, header: dict[str, Any]) -> None:
    """Every required header entry is there, with its JSON type."""
    for key, types in _REQUIRED.items():
        if key not in header:
            raise CheckpointError(
                f"{path}: header has no {key!r} entry (found: {sorted(header)}); "
                "the file is truncated or was not written by save_checkpoint"
            )
        value = header[key]
        if isinstance(value, bool) or not isinstance(value, types):
            raise CheckpointError(
                f"{path}: header entry {key!r} must be "
                f"{' or '.join(t.__name__ for t in types)}, got "
                f"{type(value).__name__} {value!r}"
            )
    if header["n_obs"] < 0:
        raise CheckpointError(f"{path}: header entry 'n_obs' is {header['n_obs']} < 0")


def _manifest(path: Path, header: dict[str, Any], key: str) -> dict[str, tuple]:
    """The header's ``{name: shape}`` manifest ``key``, checked for form."""
    m = header[key]
    ok = isinstance(m, dict) and all(
        isinstance(s, list) and all(type(d) is int and d >= 0 for d in s)
        for s in m.values()
    )
    if not ok:
        raise CheckpointError(
            f"{path}: header entry {key!r} must map names to shapes (lists of "
            f"non-negative integers), got {m!r:.200}"
        )
    return {k: tuple(s) for k, s in m.items()}


def _signature(path: Path, header: dict[str, Any]) -> dict[str, Any]:
    """The header's ``train_signature`` (``{}`` when absent), checked for form."""
    sig = header.get("train_signature") or {}

    def bad(why: str) -> CheckpointError:
        return CheckpointError(f"{path}: header entry 'train_signature' {why}")

    if not isinstance(sig, dict):
        raise bad(f"must be an object, got {type(sig).__name__}")
    if not sig:
        return {}
    keys = ("D_y", "D_u", "y_names", "u_names", "lengths", "labels")
    missing = [k for k in keys if k not in sig]
    if missing:
        raise bad(f"has no {missing} (found {sorted(sig)})")
    d_y, d_u = sig["D_y"], sig["D_u"]
    if type(d_y) is not int or d_y < 1 or type(d_u) is not int or d_u < 0:
        raise bad(f"has D_y={d_y!r}, D_u={d_u!r}; expected integers >= 1 and >= 0")
    for key, n in (("y_names", d_y), ("u_names", d_u)):
        names = sig[key]
        if not (isinstance(names, list) and len(names) == n
                and all(isinstance(x, str) for x in names)):
            raise bad(f"entry {key!r} must be {n} strings, got {names!r:.200}")
    lengths, labels = sig["lengths"], sig["labels"]
    if not (isinstance(lengths, list) and lengths
            and all(type(t) is int and t >= 1 for t in lengths)):
        raise bad(f"entry 'lengths' must be positive integers, got {lengths!r:.200}")
    if not (isinstance(labels, list) and len(labels) == len(lengths)
            and all(x is None or isinstance(x, str) for x in labels)):
        raise bad(f"entry 'labels' must be {len(lengths)} strings or nulls, got "
                  f"{labels!r:.200}")
    return sig


def _check_values(path: Path, params: dict[str, np.ndarray]) -> None:
    """Parameters are real numeric arrays with finite values."""
    bad_type = sorted(
        k for k, v in params.items()
        if not (np.issubdtype(v.dtype, np.floating)
                or np.issubdtype(v.dtype, np.integer))
    )
    if bad_type:
        raise CheckpointError(
            f"{path}: parameter array(s) {bad_type} are not real numeric arrays "
            f"(dtypes {[str(params[k].dtype) for k in bad_type]})"
        )
    bad = sorted(k for k, v in params.items() if not np.all(np.isfinite(v)))
    if bad:
        raise CheckpointError(
            f"{path}: parameter array(s) {bad} hold non-finite values (NaN/inf)"
        )


def _compare(
    path: Path, what: str, found: dict[str, np.ndarray],
    expected: dict[str, tuple[int, ...]], source: str,
) -> None:
    """Raise naming the missing, unexpected and mis-shaped arrays of ``found``."""
    missing = sorted(set(expected) - set(found))
    extra = sorted(set(found) - set(expected))
    shaped = sorted(
        f"{k} {tuple(found[k].shape)} (expected {tuple(expected[k])})"
        for k in set(found) & set(expected)
        if tuple(found[k].shape) != tuple(expected[k])
    )
    problems = []
    if missing:
        problems.append(f"missing {what}(s) {missing}")
    if extra:
        problems.append(f"unexpected {what}(s) {extra}")
    if shaped:
        problems.append(f"mis-shaped {what}(s): {'; '.join(shaped)}")
    if problems:
        raise CheckpointError(
            f"{path}: the checkpoint's arrays do not match {source}: "
            + "; ".join(problems)
        )


def _architecture_shapes(
    path: Path, arch: Any, config: Any, signature: dict[str, Any]
) -> dict[str, tuple[int, ...]] | None:
    """:func:`~rgp_zoo.infer.training.param_shapes`, or ``None`` with a warning.

    ``None`` when they cannot be derived (an architecture that refuses the
    reconstructed data).
    """
    try:
        return param_shapes(arch, config, signature)
    except Exception as exc:  # noqa: BLE001 - the manifest check still applies
        warnings.warn(
            f"{path}: could not derive the parameter shapes of {arch.name!r} from "
            f"the training signature ({type(exc).__name__}: {exc}); the arrays "
            "were checked against the header's manifest only",
            RuntimeWarning,
            stacklevel=3,
        )
        return None
