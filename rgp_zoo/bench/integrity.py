"""Integrity of a results folder: digests of task records, hashes of side files.

A record lists the SHA-256 of each side file it wrote (``files``) and carries
``digest``, the SHA-256 of the canonical JSON of every other field
(:func:`record_digest`); :func:`record_problems` says what no longer matches and
:func:`verify_folder` raises on the first bad file (see :mod:`rgp_zoo.bench.store`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from rgp_zoo.bench.errors import ResultsCorruptError, ResultsFormatError
from rgp_zoo.bench.layout import FORMAT_VERSION, task_file_stem

__all__ = [
    "check_manifest",
    "file_sha256",
    "record_digest",
    "record_problems",
    "verify_folder",
]


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def record_digest(record: dict) -> str:
    """SHA-256 of the canonical JSON of a record without its ``digest`` field.

    Canonical: sorted keys, ``(",", ":")`` separators; JSON round-trips Python
    floats exactly, so a record read back gives the digest it was written with.
    """
    rest = {k: v for k, v in record.items() if k != "digest"}
    text = json.dumps(rest, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _unreadable(path: Path) -> str | None:
    """Why a side file does not open as what it should be (``None``: it opens).

    Summaries are classic netCDF (read fully: they are small); sample files are
    HDF5, whose library checks the stored end of file against the real one.
    """
    try:
        if path.parent.name == "summaries":
            from rgp_zoo.bench.summary import read_summary

            read_summary(path)
        else:
            import h5py

            with h5py.File(path, "r"):
                pass
    except Exception as exc:  # noqa: BLE001 - any reader failure means unusable
        return f"truncated or not a netCDF file ({type(exc).__name__}: {exc})"
    return None


def _side_file_problems(root: Path, record: dict, *, hash_samples: bool) -> list[str]:
    """Problems of the side files a record lists (or, for old records, has)."""
    out = []
    files = record.get("files")
    if files is None:  # an older harness: no hashes, only check what is there
        k = record.get("key") or {}
        stem = task_file_stem(
            k.get("preset", ""), k.get("dataset", ""), k.get("seed", 0)
        )
        for sub in ("summaries", "samples") if hash_samples else ("summaries",):
            f = root / sub / f"{stem}.nc"
            why = _unreadable(f) if f.is_file() else None
            if why:
                out.append(f"{f}: {why}")
        return out
    for rel, sha in sorted(files.items()):
        f = root / rel
        if rel.startswith("samples/") and not hash_samples:
            continue
        if not f.is_file():
            # samples are not committed; a resume rebuilds a summary from them,
            # and to a report a missing summary is a page without its plot
            rebuilt = any(
                r.startswith("samples/") and (root / r).is_file() for r in files
            )
            if hash_samples and not rel.startswith("samples/") and not rebuilt:
                out.append(f"{f}: missing (its record lists it)")
            continue
        if file_sha256(f) != sha:
            why = _unreadable(f) or "its content changed after the task wrote it"
            out.append(f"{f}: does not match the SHA-256 in its record ({why})")
    return out


def record_problems(
    root: Path, path: Path, record: dict, *, hash_samples: bool
) -> list[str]:
    """What is wrong with a stored record and its side files (empty: intact).

    Args:
        root: the results folder.
        path: the record's file (named in the messages).
        record: its parsed content.
        hash_samples: also hash the (large) sample files.
    """
    if "digest" in record and record["digest"] != record_digest(record):
        return [
            f"{path}: its content does not match its digest (edited or damaged "
            "after the task wrote it)"
        ]
    return _side_file_problems(Path(root), record, hash_samples=hash_samples)


def verify_folder(root: str | Path) -> None:
    """Check every task record of a results folder and the summaries they list.

    What ``report`` reads besides ``results.nc``; sample files are not read, and
    a missing summary is not an error (the page then lacks its plot).

    Raises:
        ResultsCorruptError: the first bad file, by path, and what is wrong.
    """
    root = Path(root)
    for f in sorted((root / "tasks").glob("*.json")):
        try:
            rec = json.loads(f.read_text())
        except (OSError, ValueError) as exc:
            raise ResultsCorruptError(
                f"{f}: truncated or not a JSON task record ({exc})"
            ) from None
        if not isinstance(rec, dict):
            raise ResultsCorruptError(f"{f}: not a JSON object (a task record)")
        problems = record_problems(root, f, rec, hash_samples=False)
        if problems:
            raise ResultsCorruptError(problems[0])


def check_manifest(root: Path, suite: str | None = None) -> dict:
    """Read ``root/manifest.json``; refuse incompatible versions or another suite."""
    manifest = Path(root) / "manifest.json"
    try:
        meta = json.loads(manifest.read_text())
    except (OSError, ValueError) as exc:
        raise ResultsFormatError(
            f"{manifest}: unreadable results manifest ({exc}); refusing to mix "
            "results — use a fresh --out folder"
        ) from None
    found = meta.get("format_version")
    if found != FORMAT_VERSION:
        raise ResultsFormatError(
            f"{root} holds results in format version {found!r} (written by rgp_zoo "
            f"{meta.get('rgp_zoo_version', '?')}); this harness reads and writes "
            f"format {FORMAT_VERSION}, so mixing them would silently compare unlike "
            "records. Use a fresh --out folder or delete the old one."
        )
    if suite is not None and meta.get("suite") != suite:
        raise ResultsFormatError(
            f"{root} holds results of suite {meta.get('suite')!r}, not {suite!r}; "
            "use a separate --out folder per suite"
        )
    return meta
