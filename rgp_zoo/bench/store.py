"""The results folder: one atomic record per finished task, and ``results.nc``.

Layout of ``DIR`` (format version :data:`FORMAT_VERSION`)::

    DIR/manifest.json                       format version, suite name
    DIR/tasks/<preset>__<dataset>__seed<i>.json     one record per finished task
    DIR/samples/<preset>__<dataset>__seed<i>.nc     its sample paths (ArviZ)
    DIR/summaries/<preset>__<dataset>__seed<i>.nc   their summary (for plots)
    DIR/results.nc                          all records as one xarray Dataset

The samples are large and not committed; the summaries
(:mod:`rgp_zoo.bench.summary`: mean and quantile bands of the first test sequence)
are small and committed, so the report's plots need only committed files.

Each file is written to a temporary name in the same folder, flushed and fsynced,
then moved into place with :func:`os.replace` (atomic on POSIX and Windows), the
samples and summary before the record: a record on disk means the task finished
and everything it produced is there. A process killed at any point leaves finished
tasks intact and at worst a stray ``*.tmp`` file, which is ignored and removed.

**One run per folder.** A :class:`ResultStore` holds an exclusive, non-blocking
``fcntl.flock`` on ``DIR/.lock`` (which records the holder's pid, host and
command) from its creation to :meth:`ResultStore.close`; a second run on the
folder gets :class:`~rgp_zoo.bench.errors.ResultsLockedError` naming the holder,
and stray ``*.tmp`` files are deleted only while the lock is held. The kernel
drops the lock when its process dies, so a killed run never blocks the next.

**Integrity.** A record lists the SHA-256 of each side file it wrote
(``files``: path relative to ``DIR`` → hex digest) and carries ``digest``, the
SHA-256 of the canonical JSON (sorted keys, no spaces) of every other field.
:meth:`ResultStore.load` (resume) rejects a record whose digest or side files
do not match — the task is re-run — and :func:`verify_folder` (``report``)
raises :class:`~rgp_zoo.bench.errors.ResultsCorruptError` naming the bad file.
A missing sample file is not an error (samples are not committed); on resume,
a missing summary that its record lists is rebuilt from the samples when they
are there and re-run otherwise (to ``report`` it is a page without that plot,
which ``--check`` shows as drift). Records of older harnesses (no ``digest``)
are checked only for side files that no longer open.

**Provenance per task.** Each record stores the ``command`` that produced it,
its ``commit`` (``+dirty`` when the tree had uncommitted changes) and ``dirty``;
``results.nc`` is assembled from every valid record on disk and lists the
distinct commands with their commits and task counts (attr ``commands``, a
``command`` variable per task) when its records carry them.

``results.nc`` has dims ``(preset, dataset, seed)`` plus ``level`` (coverage),
``horizon`` (per-step scores, step 1 = first simulated frame), ``step`` (logged
ELBO steps) and ``sequence`` (test sequences, per dataset, NaN-padded). Variables:
``elbo_per_obs``, ``mse``, ``mse_thesis``, ``rmse``, ``nlpd``, ``crps``,
``coverage(level)``, ``calibration_error``, ``mse_per_step(horizon)``,
``crps_per_step(horizon)``, ``elbo_trace(step)``, ``mse_seq(sequence)``,
``mse_thesis_seq(sequence)``, ``foot_skate``/``foot_skate_truth`` (cm/s, mocap
with a skeleton; NaN otherwise) and ``foot_skate_seq(sequence)``, the
plausibility scores of :data:`~rgp_zoo.bench.scoring.PLAUSIBILITY_SCORES`
(``foot_skate_path_median``, ``foot_skate_mean_path``, ``foot_skate_recorded`` in
cm/s, ``joint_speed_ratio``, ``joint_speed_ratio_late``, ``hip_swing_ratio``,
``motion_frozen``; NaN for data without a skeleton and in records of harnesses
that did not compute them) each with its ``<name>_seq(sequence)``,
``sequence_label(dataset, sequence)`` (the test sequences' classes, ``""`` when
unlabelled), ``fit_seconds``, ``predict_seconds``,
``compile_seconds``, the recalibrated scores of suites with ``calibration``
(:mod:`rgp_zoo.bench.calibration`; NaN elsewhere): ``coverage_cal(level)``,
``calibration_error_cal``, ``nlpd_cal``, ``crps_cal`` (single factor),
``coverage_cal_h(level)``, ``calibration_error_cal_h``, ``nlpd_cal_h``,
``crps_cal_h`` (per-step factor), each with its ``_seq(sequence[, level])``,
``spread_factor``, ``spread_factor_h(horizon)``, ``coverage_per_step``,
``coverage_cal_per_step``, ``coverage_cal_h_per_step`` ``(horizon, level)``,
``calibration_seconds``; ``status`` (``ok``/``failed``/``diverged``/``skipped``/
``missing``), ``error``, ``task_seed``, ``commit`` (and ``command`` when the
records carry it); ``config_hash(preset)``;
provenance in ``attrs``. The sample files are InferenceData netCDF
(``posterior_predictive`` and ``observed_data`` groups, dims ``chain=1``,
``draw=S``), readable with ``arviz.from_netcdf``; one variable per test sequence,
in original units.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import socket
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from rgp_zoo.bench.errors import (
    ResultsCorruptError,
    ResultsFolderError,
    ResultsFormatError,
    ResultsLockedError,
)
from rgp_zoo.bench.scoring import FROZEN_SPEED_RATIO, PLAUSIBILITY_SCORES
from rgp_zoo.data.mocap.plausibility import GROUND_PERCENTILE
from rgp_zoo.io import atomic_write_bytes, atomic_write_with

__all__ = [
    "FORMAT_VERSION",
    "LOCK_NAME",
    "FolderLock",
    "ResultStore",
    "assemble",
    "atomic_write_bytes",
    "check_output_folder",
    "file_sha256",
    "read_results",
    "record_digest",
    "verify_folder",
]

FORMAT_VERSION = 1

# scores of rgp_zoo.bench.protocol beyond the headline ones (NaN in results of
# older harnesses, which did not compute them)
PROTOCOL_SCALARS: tuple[str, ...] = (
    "rmse_original",
    "mse_autonomous",
    "nlpd_autonomous",
    "crps_autonomous",
    "calibration_error_autonomous",
    "oracle_control",
    "channels_excluded",
    "kstep_mse",
    "kstep_rmse",
    "kstep_nlpd",
    "kstep_crps",
    "kstep_rmse_original",
    "restart_chosen",
)
PROTOCOL_LEVEL_VARS: tuple[str, ...] = ("coverage_autonomous", "kstep_coverage")
PROTOCOL_SEQUENCE_VARS: tuple[str, ...] = (
    "nlpd", "crps", "calibration_error", "mse_autonomous", "rmse_original",
)
# the recalibrated scores of rgp_zoo.bench.calibration (NaN for tasks of suites
# without ``calibration``, point forecasts, and records of older harnesses)
CALIBRATION_SCALARS: tuple[str, ...] = (
    "calibration_error_cal",
    "nlpd_cal",
    "crps_cal",
    "calibration_error_cal_h",
    "nlpd_cal_h",
    "crps_cal_h",
)
CALIBRATION_LEVEL_VARS: tuple[str, ...] = ("coverage_cal", "coverage_cal_h")
CALIBRATION_STEP_LEVEL_VARS: tuple[str, ...] = (
    "coverage_per_step",
    "coverage_cal_per_step",
    "coverage_cal_h_per_step",
)
STATUSES = ("ok", "failed", "diverged", "skipped", "missing")
#: the lock file inside a results folder
LOCK_NAME = ".lock"


def task_file_stem(preset: str, dataset: str, seed_index: int) -> str:
    """File name stem of a task's record and samples."""
    return f"{preset}__{dataset}__seed{seed_index}"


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


def check_output_folder(path: str | Path) -> Path:
    """Refuse a results folder that is a file or cannot be created (creates none).

    Raises:
        ResultsFolderError: ``path`` or an existing ancestor is not a folder, or
            the nearest existing ancestor is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ResultsFolderError(
            f"{path}: exists and is not a folder; --out needs a results folder"
        )
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise ResultsFolderError(
            f"{path}: cannot be created, {probe} is a file, not a folder"
        )
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ResultsFolderError(
            f"{path}: cannot be created or written ({probe} is not writable)"
        )
    return path


class FolderLock:
    """An exclusive, non-blocking ``flock`` on ``folder/.lock``.

    The file holds the holder's pid, host, command and start time (JSON), for
    the error another run gets. Released by :meth:`release` (which removes the
    file) or by the kernel when the process dies (the file stays, unlocked).

    Args:
        folder: an existing folder.
        command: what the holder runs (default: ``sys.argv``).
    """

    def __init__(self, folder: str | Path, command: str | None = None) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.command = command if command is not None else " ".join(sys.argv)
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        """Whether this object holds the lock."""
        return self._fd is not None

    def acquire(self) -> FolderLock:
        """Take the lock or raise.

        Raises:
            ResultsLockedError: another process (or store) holds it.
            ResultsFolderError: the lock file cannot be created.
        """
        try:
            import fcntl
        except ImportError:  # Windows: no flock; one run per folder is on the user
            return self
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise ResultsFolderError(
                    f"{self.folder}: cannot create its lock file {self.path} ({exc})"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise ResultsLockedError(
                    f"{self.folder} is in use by another run ({self._holder()}); "
                    "one run per results folder at a time: wait for it to finish "
                    "or use another --out folder"
                ) from None
            # a holder that released (and removed the file) between our open and
            # our flock leaves us locking an orphan inode: retry on the new file
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        info = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": self.command,
            "since": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
        }
        # written in place, not by os.replace: the lock belongs to this inode
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode(), 0)
        self._fd = fd
        return self

    def _holder(self) -> str:
        try:
            info = json.loads(self.path.read_text())
            return (
                f"pid {info['pid']} on {info.get('host', '?')}, since "
                f"{info.get('since', '?')}: {info.get('command') or '?'}"
            )
        except (OSError, ValueError, KeyError, TypeError):
            return "holder not recorded"

    def release(self) -> None:
        """Remove the lock file and drop the lock (idempotent)."""
        if self._fd is None:
            return
        self.path.unlink(missing_ok=True)  # while held: nobody else owns this name
        os.close(self._fd)
        self._fd = None


def write_samples_netcdf(
    path: Path, samples: dict[str, tuple[np.ndarray, np.ndarray]], attrs: dict[str, Any]
) -> None:
    """Write sample paths as ArviZ InferenceData netCDF (atomically).

    Args:
        path: destination.
        samples: sequence name → (paths ``(S, T, D)``, truth ``(T, D)``).
        attrs: stored on both groups.
    """
    import xarray as xr

    pp, obs = {}, {}
    for i, (name, (paths, truth)) in enumerate(samples.items()):
        var = f"y_{i}"
        pp[var] = xr.DataArray(
            np.asarray(paths)[None],
            dims=("chain", "draw", f"time_{i}", f"channel_{i}"),
            attrs={"sequence": name},
        )
        obs[var] = xr.DataArray(
            np.asarray(truth),
            dims=(f"time_{i}", f"channel_{i}"),
            attrs={"sequence": name},
        )
    clean = {
        k: (v if isinstance(v, int | float | str) else json.dumps(v))
        for k, v in attrs.items()
    }
    ds_pp = xr.Dataset(
        pp,
        coords={
            "chain": [0],
            "draw": np.arange(next(iter(samples.values()))[0].shape[0]),
        },
        attrs=clean,
    )
    ds_obs = xr.Dataset(obs, attrs=clean)

    def writer(tmp: str) -> None:
        ds_pp.to_netcdf(tmp, group="posterior_predictive", mode="w", engine="h5netcdf")
        ds_obs.to_netcdf(tmp, group="observed_data", mode="a", engine="h5netcdf")

    atomic_write_with(Path(path), writer)


class ResultStore:
    """A results folder (see the module docstring), locked while the store is open.

    Use as a context manager, or call :meth:`close`; the lock is held in between.

    Args:
        root: the folder; created if missing.
        suite: the suite name written into (and checked against) the manifest.
        command: the holder's command, recorded in the lock file.

    Attributes:
        rejected: one line per stored record :meth:`load` refused (path: why).

    Raises:
        ResultsFolderError: ``root`` is a file or cannot be created.
        ResultsLockedError: another run holds the folder.
        ResultsFormatError: the folder was written by an incompatible format
            version, or holds another suite's results.
    """

    def __init__(
        self, root: str | Path, suite: str, *, command: str | None = None
    ) -> None:
        self.root = Path(root)
        self.suite = suite
        self.rejected: list[str] = []
        check_output_folder(self.root)
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ResultsFolderError(
                f"{self.root}: cannot be created ({exc})"
            ) from None
        self._lock = FolderLock(self.root, command).acquire()
        try:
            self._open_manifest()
            # leftovers of a killed run: no other run can be writing them now
            for stray in [*self.root.glob(".*.tmp"), *self.root.glob("*/.*.tmp")]:
                stray.unlink(missing_ok=True)
        except BaseException:
            self._lock.release()
            raise

    def _open_manifest(self) -> None:
        manifest = self.root / "manifest.json"
        if manifest.exists():
            check_manifest(self.root, self.suite)
            return
        import rgp_zoo

        atomic_write_bytes(
            manifest,
            json.dumps(
                {
                    "format_version": FORMAT_VERSION,
                    "suite": self.suite,
                    "rgp_zoo_version": rgp_zoo.__version__,
                },
                indent=1,
            ).encode(),
        )

    def close(self) -> None:
        """Release the folder's lock (idempotent)."""
        self._lock.release()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def tasks_dir(self) -> Path:
        """Folder of the per-task records."""
        return self.root / "tasks"

    @property
    def samples_dir(self) -> Path:
        """Folder of the per-task sample files."""
        return self.root / "samples"

    def record_path(self, preset: str, dataset: str, seed_index: int) -> Path:
        """Where a task's record lives."""
        return self.tasks_dir / f"{task_file_stem(preset, dataset, seed_index)}.json"

    def samples_path(self, preset: str, dataset: str, seed_index: int) -> Path:
        """Where a task's sample paths live."""
        return self.samples_dir / f"{task_file_stem(preset, dataset, seed_index)}.nc"

    @property
    def summaries_dir(self) -> Path:
        """Folder of the per-task forecast summaries."""
        return self.root / "summaries"

    def summary_path(self, preset: str, dataset: str, seed_index: int) -> Path:
        """Where a task's forecast summary lives."""
        return self.summaries_dir / f"{task_file_stem(preset, dataset, seed_index)}.nc"

    def load(self, preset: str, dataset: str, seed_index: int) -> dict | None:
        """The stored record of a task, if it is intact.

        ``None`` when absent, unreadable, of another format version, or failing
        its checks (digest, side-file hashes; see the module docstring): such a
        task is re-run. Refusals of a record that exists are added to
        :attr:`rejected`.
        """
        path = self.record_path(preset, dataset, seed_index)
        if not path.is_file():
            return None
        try:
            rec = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            self.rejected.append(f"{path}: not a readable JSON record ({exc})")
            return None
        if not isinstance(rec, dict) or rec.get("format_version") != FORMAT_VERSION:
            return None
        problems = record_problems(self.root, path, rec, hash_samples=True)
        if problems:
            self.rejected += problems
            return None
        return rec

    def _seal(self, record: dict, files: dict[str, str]) -> dict:
        record = {k: v for k, v in record.items() if k != "digest"}
        record["files"] = files
        record["digest"] = record_digest(record)
        return record

    def write(
        self,
        record: dict,
        samples: dict | None = None,
        summary=None,  # noqa: ANN001
    ) -> Path:
        """Store a finished task: samples and summary first, then the record.

        The record written carries ``files`` (SHA-256 of each side file) and
        ``digest`` (see the module docstring); ``record`` itself is not changed.

        Args:
            record: the task's record.
            samples: sequence → (paths, truth), original units (or ``None``).
            summary: its :func:`~rgp_zoo.bench.summary.build_summary` Dataset.
        """
        k = record["key"]
        key = (k["preset"], k["dataset"], k["seed"])
        files: dict[str, str] = {}
        if summary is not None:
            from rgp_zoo.bench.summary import write_summary

            write_summary(summary, self.summary_path(*key))
            files[self._rel(self.summary_path(*key))] = file_sha256(
                self.summary_path(*key)
            )
        else:  # never leave a summary of an earlier run of this task behind
            self.summary_path(*key).unlink(missing_ok=True)
        if not samples:
            self.samples_path(*key).unlink(missing_ok=True)
        if samples:
            write_samples_netcdf(
                self.samples_path(k["preset"], k["dataset"], k["seed"]),
                samples,
                {
                    "preset": k["preset"],
                    "dataset": k["dataset"],
                    "seed": k["seed"],
                    "task_seed": record["task_seed"],
                    "units": "original",
                    "seed_length": record.get("seed_length", 0),
                },
            )
            files[self._rel(self.samples_path(*key))] = file_sha256(
                self.samples_path(*key)
            )
        path = self.record_path(k["preset"], k["dataset"], k["seed"])
        atomic_write_bytes(
            path, json.dumps(self._seal(record, files), indent=1).encode()
        )
        return path

    def attach_summary(self, record: dict, summary) -> dict:  # noqa: ANN001
        """Write a summary for a stored record and re-seal the record with its hash.

        For records whose task finished without one (older runs, or a summary
        that failed); returns the record as written.
        """
        from rgp_zoo.bench.summary import write_summary

        k = record["key"]
        dest = self.summary_path(k["preset"], k["dataset"], k["seed"])
        write_summary(summary, dest)
        files = dict(record.get("files") or {})
        samples = self.samples_path(k["preset"], k["dataset"], k["seed"])
        if "files" not in record and samples.is_file():
            files[self._rel(samples)] = file_sha256(samples)
        files[self._rel(dest)] = file_sha256(dest)
        sealed = self._seal(record, files)
        atomic_write_bytes(
            self.record_path(k["preset"], k["dataset"], k["seed"]),
            json.dumps(sealed, indent=1).encode(),
        )
        return sealed

    def _rel(self, path: Path) -> str:
        return path.relative_to(self.root).as_posix()

    def records(self) -> list[dict]:
        """Every stored record that parses (unchecked; see :meth:`load`)."""
        out = []
        for f in sorted(self.tasks_dir.glob("*.json")):
            try:
                out.append(json.loads(f.read_text()))
            except ValueError:
                continue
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


def _strings(values: Iterable[str]) -> np.ndarray:
    return np.asarray(list(values), dtype=object)


def assemble(
    records: dict[tuple[str, str, int], dict],
    *,
    presets: list[str],
    datasets: list[str],
    seeds: int,
    levels: tuple[float, ...],
    config_hashes: dict[str, str],
    groups: dict[str, str],
    skipped: dict[tuple[str, str], str],
    attrs: dict[str, Any],
):
    """Build the ``results.nc`` Dataset from task records.

    Args:
        records: (preset, dataset, seed index) → record; absent tasks are
            ``missing`` (or ``skipped`` when listed in ``skipped``).
        presets: the ``preset`` coordinate.
        datasets: the ``dataset`` coordinate.
        seeds: number of seed indices.
        levels: the ``level`` coordinate (coverage levels).
        config_hashes: preset → config hash.
        groups: dataset → group label.
        skipped: (preset, dataset) → reason the pair was not run.
        attrs: provenance (values are JSON-encoded unless str/int/float).
    """
    import xarray as xr

    P, D, S, K = len(presets), len(datasets), seeds, len(levels)
    shape = (P, D, S)
    recs = list(records.values())
    H = max([len(r.get("per_step", {}).get("mse", [])) for r in recs] + [1])
    T = max([len(r.get("elbo_trace", [])) for r in recs] + [1])
    Q = max([len(r.get("per_sequence", {}).get("names", [])) for r in recs] + [1])

    scalar_names = (
        "mse",
        "mse_thesis",
        "rmse",
        "nlpd",
        "crps",
        "calibration_error",
        "elbo_per_obs",
        "foot_skate",
        "foot_skate_truth",
        *PROTOCOL_SCALARS,
        *PLAUSIBILITY_SCORES,
        *CALIBRATION_SCALARS,
        "spread_factor",
    )
    timing = (
        "fit_seconds",
        "predict_seconds",
        "compile_seconds",
        "wall_seconds",
        "calibration_seconds",
    )
    arr = {k: np.full(shape, np.nan) for k in scalar_names + timing}
    cov = np.full(shape + (K,), np.nan)
    level_vars = {
        k: np.full(shape + (K,), np.nan)
        for k in (*PROTOCOL_LEVEL_VARS, *CALIBRATION_LEVEL_VARS)
    }
    seq_cov = np.full(shape + (Q, K), np.nan)
    seq_level = {k: np.full(shape + (Q, K), np.nan) for k in CALIBRATION_LEVEL_VARS}
    per_step = {
        k: np.full(shape + (H,), np.nan) for k in ("mse", "crps", "spread_factor_h")
    }
    step_level = {
        k: np.full(shape + (H, K), np.nan) for k in CALIBRATION_STEP_LEVEL_VARS
    }
    trace = np.full(shape + (T,), np.nan)
    seq_mse = {
        k: np.full(shape + (Q,), np.nan)
        for k in (
            "mse",
            "mse_thesis",
            "foot_skate",
            *PROTOCOL_SEQUENCE_VARS,
            *PLAUSIBILITY_SCORES,
            *CALIBRATION_SCALARS,
        )
    }
    status = np.full(shape, "missing", dtype=object)
    error = np.full(shape, "", dtype=object)
    commit = np.full(shape, "", dtype=object)
    command = np.full(shape, "", dtype=object)
    task_seed = np.full(shape, -1, dtype=np.int64)
    deterministic = np.zeros(shape, dtype=bool)
    seq_names = np.full((D, Q), "", dtype=object)
    seq_labels = np.full((D, Q), "", dtype=object)
    pi = {p: i for i, p in enumerate(presets)}
    di = {d: i for i, d in enumerate(datasets)}
    for (p, d), reason in skipped.items():
        if p in pi and d in di:
            status[pi[p], di[d], :] = "skipped"
            error[pi[p], di[d], :] = reason
    for (p, d, s), r in records.items():
        if p not in pi or d not in di or s >= S:
            continue
        idx = (pi[p], di[d], s)
        status[idx] = r["status"]
        error[idx] = r.get("error") or ""
        commit[idx] = r.get("commit") or ""
        command[idx] = r.get("command") or ""
        task_seed[idx] = r["task_seed"]
        deterministic[idx] = bool(r.get("deterministic", False))
        for k in timing:
            arr[k][idx] = r.get(k, np.nan) if r.get(k) is not None else np.nan
        m = r.get("metrics") or {}
        if r["status"] == "ok":
            for k in scalar_names:
                arr[k][idx] = m.get(k, np.nan)
            c = m.get("coverage") or []
            if len(c) == K:
                cov[idx] = c
            for k, a in level_vars.items():
                c = m.get(k) or []
                if len(c) == K:
                    a[idx] = c
            for k in per_step:
                v = np.asarray(r.get("per_step", {}).get(k, []), dtype=float)
                per_step[k][idx + (slice(0, v.size),)] = v
            for k, a in step_level.items():
                v = np.asarray(r.get("per_step", {}).get(k, []), dtype=float)
                if v.ndim == 2 and v.shape[1] == K:
                    a[idx + (slice(0, v.shape[0]),)] = v
            qs = r.get("per_sequence", {})
            for k, a in seq_level.items():
                for j, c in enumerate(qs.get(k, [])):
                    if isinstance(c, list) and len(c) == K:
                        a[idx + (j,)] = c
            for k in seq_mse:
                v = np.asarray(qs.get(k, []), dtype=float)
                seq_mse[k][idx + (slice(0, v.size),)] = v
            for j, c in enumerate(qs.get("coverage", [])):
                if isinstance(c, list) and len(c) == K:
                    seq_cov[idx + (j,)] = c
            for j, n in enumerate(qs.get("names", [])):
                seq_names[di[d], j] = n
            for j, lab in enumerate(qs.get("labels", [])):
                seq_labels[di[d], j] = lab or ""
        tr = np.asarray(r.get("elbo_trace", []), dtype=float)
        trace[idx + (slice(0, tr.size),)] = tr

    dims = ("preset", "dataset", "seed")
    data_vars: dict[str, Any] = {k: (dims, arr[k]) for k in scalar_names + timing}
    data_vars["coverage"] = (dims + ("level",), cov)
    data_vars["mse_per_step"] = (dims + ("horizon",), per_step["mse"])
    data_vars["crps_per_step"] = (dims + ("horizon",), per_step["crps"])
    data_vars["spread_factor_h"] = (dims + ("horizon",), per_step["spread_factor_h"])
    for k, a in step_level.items():
        data_vars[k] = (dims + ("horizon", "level"), a)
    data_vars["elbo_trace"] = (dims + ("step",), trace)
    data_vars["mse_seq"] = (dims + ("sequence",), seq_mse["mse"])
    data_vars["mse_thesis_seq"] = (dims + ("sequence",), seq_mse["mse_thesis"])
    data_vars["foot_skate_seq"] = (dims + ("sequence",), seq_mse["foot_skate"])
    for k in (*PROTOCOL_SEQUENCE_VARS, *PLAUSIBILITY_SCORES, *CALIBRATION_SCALARS):
        data_vars[f"{k}_seq"] = (dims + ("sequence",), seq_mse[k])
    data_vars["coverage_seq"] = (dims + ("sequence", "level"), seq_cov)
    for k, a in seq_level.items():
        data_vars[f"{k}_seq"] = (dims + ("sequence", "level"), a)
    for k, a in level_vars.items():
        data_vars[k] = (dims + ("level",), a)
    data_vars["status"] = (dims, status.astype(str))
    data_vars["error"] = (dims, error.astype(str))
    data_vars["commit"] = (dims, commit.astype(str))
    contributors = _contributors(records, pi, di, S)
    if contributors:  # records of this harness say which command made them
        data_vars["command"] = (dims, command.astype(str))
    data_vars["task_seed"] = (dims, task_seed)
    data_vars["deterministic"] = (dims, deterministic)
    data_vars["config_hash"] = (
        ("preset",),
        np.asarray([config_hashes.get(p, "") for p in presets], dtype=str),
    )
    data_vars["sequence_name"] = (("dataset", "sequence"), seq_names.astype(str))
    data_vars["sequence_label"] = (("dataset", "sequence"), seq_labels.astype(str))
    coords = {
        "preset": np.asarray(presets, dtype=str),
        "dataset": np.asarray(datasets, dtype=str),
        "seed": np.arange(S),
        "level": np.asarray(levels, dtype=float),
        "horizon": np.arange(1, H + 1),
        "step": np.arange(T),
        "sequence": np.arange(Q),
        "dataset_group": (
            "dataset",
            np.asarray([groups.get(d, "") for d in datasets], dtype=str),
        ),
    }
    clean = {
        k: (
            v
            if isinstance(v, int | float | str) and not isinstance(v, bool)
            else json.dumps(v, sort_keys=True)
        )
        for k, v in attrs.items()
    }
    clean["format_version"] = FORMAT_VERSION
    if contributors:
        clean["commands"] = json.dumps(contributors)
    ds = xr.Dataset(data_vars, coords=coords, attrs=clean)
    orient = {
        "mse": "lower",
        "mse_thesis": "lower",
        "rmse": "lower",
        "nlpd": "lower",
        "crps": "lower",
        "calibration_error": "lower",
        "elbo_per_obs": "higher",
        "coverage": "nominal",
        "foot_skate": "lower",
        "rmse_original": "lower",
        "mse_autonomous": "lower",
        "nlpd_autonomous": "lower",
        "crps_autonomous": "lower",
        "calibration_error_autonomous": "lower",
        "coverage_autonomous": "nominal",
        "kstep_mse": "lower",
        "kstep_rmse": "lower",
        "kstep_nlpd": "lower",
        "kstep_crps": "lower",
        "kstep_rmse_original": "lower",
        "kstep_coverage": "nominal",
    }
    for k, o in orient.items():
        ds[k].attrs["orientation"] = o
    ds["mse"].attrs["long_name"] = (
        "MSE of the mean path over the simulated frames, every channel, in units "
        "of the training statistics of the sequence's class (honest protocol, "
        "rgp_zoo.bench.scoring)"
    )
    ds["mse_thesis"].attrs["long_name"] = (
        "MSE of the mean path over every frame (seed included) and channel, each "
        "test sequence normalised by its own statistics (thesis Table 4.1 convention)"
    )
    ds["oracle_control"].attrs["long_name"] = (
        "1: the forecast reads the test sequence's true future root motion "
        "(a control derived from its outputs); the *_autonomous scores hold the "
        "seed window's mean control instead"
    )
    ds["channels_excluded"].attrs["long_name"] = (
        "output channels with zero training variance, left out of every honest score"
    )
    ds["rmse_original"].attrs["long_name"] = (
        "RMSE of the mean path over the simulated frames, original units"
    )
    ds["nlpd"].attrs["long_name"] = "negative log predictive density per observation"
    ds["elbo_per_obs"].attrs["long_name"] = "final ELBO per observation"
    for k, what in (
        ("foot_skate", "the mean forecast"),
        ("foot_skate_truth", "the recorded test frames"),
    ):
        ds[k].attrs["long_name"] = (
            f"foot skate of {what} after the seed window, cm/s (mocap)"
        )
        ds[k].attrs["units"] = "cm/s"
    _plausibility_attrs(ds)
    _calibration_attrs(ds)
    return ds


_CAL_WHAT = {
    "cal": "after rescaling each path about the mean by the task's spread_factor",
    "cal_h": "after rescaling each path about the mean by spread_factor_h per step",
}


def _calibration_attrs(ds) -> None:  # noqa: ANN001 - xarray.Dataset
    """Orientation and meaning of the recalibrated scores (calibration.py)."""
    for v, what in _CAL_WHAT.items():
        for k, orient in (
            ("coverage", "nominal"),
            ("calibration_error", "lower"),
            ("nlpd", "lower"),
            ("crps", "lower"),
        ):
            name = f"{k}_{v}"
            ds[name].attrs["long_name"] = (
                f"{k} of the honest test forecasts {what}; factors fitted on "
                "training data only (rgp_zoo.bench.calibration)"
            )
            ds[name].attrs["orientation"] = orient
            ds[f"{name}_seq"].attrs["long_name"] = ds[name].attrs["long_name"]
    ds["spread_factor"].attrs["long_name"] = (
        "single spread factor s fitted on the training data's calibration "
        "forecasts (least calibration error over the levels); NaN: not calibrated"
    )
    ds["spread_factor_h"].attrs["long_name"] = (
        "spread factor applied at each test horizon step (monotone in the step, "
        "flat beyond the longest calibration forecast)"
    )
    for k, what in (
        ("coverage_per_step", "raw paths"),
        ("coverage_cal_per_step", "paths rescaled by spread_factor"),
        ("coverage_cal_h_per_step", "paths rescaled by spread_factor_h"),
    ):
        ds[k].attrs["long_name"] = (
            f"coverage per horizon step and level of the {what}, moving channels, "
            "mean over the test sequences reaching the step (calibrated tasks only)"
        )
        ds[k].attrs["orientation"] = "nominal"
    ds["calibration_seconds"].attrs["long_name"] = (
        "wall time of the calibration fits and simulations"
    )
    ds["calibration_seconds"].attrs["units"] = "s"


# what each plausibility score means, its units and orientation ("nominal" with
# attr nominal: closest to it is best; no orientation: a reference, not ranked)
_GROUND = f"ground at the {GROUND_PERCENTILE:g}th percentile of"
_PLAUSIBILITY_ATTRS: dict[str, tuple[str, str, str | None]] = {
    "foot_skate_path_median": (
        "foot skate per sample path after the seed window, median over paths; "
        f"{_GROUND} the path's foot heights (mocap)",
        "cm/s",
        "lower",
    ),
    "foot_skate_mean_path": (
        f"foot skate of the mean path after the seed window; {_GROUND} its foot "
        "heights (mocap)",
        "cm/s",
        "lower",
    ),
    "foot_skate_recorded": (
        "foot skate of the recorded test frames after the seed window; "
        f"{_GROUND} their foot heights (mocap)",
        "cm/s",
        None,
    ),
    "joint_speed_ratio": (
        "mean absolute frame-to-frame joint-angle change of each path over the "
        "recorded frames', moving angle channels, median over paths (mocap)",
        "1",
        "nominal",
    ),
    "joint_speed_ratio_late": (
        "joint_speed_ratio over the second half of the simulated frames (mocap)",
        "1",
        "nominal",
    ),
    "hip_swing_ratio": (
        "std of lfemur.rx/rfemur.rx of each path over the recorded frames', "
        "median over paths (mocap)",
        "1",
        "nominal",
    ),
    "motion_frozen": (
        f"1: joint_speed_ratio or joint_speed_ratio_late below {FROZEN_SPEED_RATIO:g} "
        "(a frozen or decayed forecast, never best in a plausibility column); "
        "0: moving (mocap)",
        "1",
        None,
    ),
}


def _plausibility_attrs(ds) -> None:  # noqa: ANN001 - xarray.Dataset
    for k, (what, units, orient) in _PLAUSIBILITY_ATTRS.items():
        for name in (k, f"{k}_seq"):
            ds[name].attrs["long_name"] = what
            ds[name].attrs["units"] = units
        if orient is not None:
            ds[k].attrs["orientation"] = orient
        if orient == "nominal":
            ds[k].attrs["nominal"] = 1.0


def _contributors(
    records: dict[tuple[str, str, int], dict],
    pi: dict[str, int],
    di: dict[str, int],
    seeds: int,
) -> list[dict[str, Any]]:
    """The distinct (command, commit) pairs behind the records in the results.

    In order of each pair's first finished task; ``[]`` when no record names its
    command (every record from an older harness). A record without one counts as
    command ``""`` (not recorded).
    """
    inside = [
        r for (p, d, s), r in records.items() if p in pi and d in di and s < seeds
    ]
    if not any("command" in r for r in inside):
        return []
    by: dict[tuple[str, str], dict[str, Any]] = {}
    for r in sorted(inside, key=lambda r: r.get("finished_at") or 0.0):
        key = (r.get("command") or "", r.get("commit") or "")
        entry = by.setdefault(
            key,
            {
                "command": key[0],
                "commit": key[1],
                "dirty": bool(r.get("dirty", key[1].endswith("+dirty"))),
                "tasks": 0,
            },
        )
        entry["tasks"] += 1
    return list(by.values())


def write_results(ds, path: Path) -> None:  # noqa: ANN001 - xarray.Dataset
    """Write ``results.nc`` atomically."""
    atomic_write_with(Path(path), lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"))


def read_results(root: str | Path):
    """Open ``root/results.nc`` (or a ``.nc`` path), refusing other format versions.

    Raises:
        ResultsFormatError: no results file, or an incompatible format version.
        ResultsCorruptError: the file is truncated or not netCDF.
    """
    import xarray as xr

    p = Path(root)
    path = p if p.suffix == ".nc" else p / "results.nc"
    if not path.is_file():
        raise ResultsFormatError(
            f"{path} does not exist; run the suite first "
            "(python -m rgp_zoo.bench run --suite NAME --out DIR)"
        )
    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            ds = ds.load()
    except (OSError, ValueError) as exc:
        raise ResultsCorruptError(
            f"{path}: truncated or not a netCDF file ({type(exc).__name__}: {exc}); "
            "re-run the suite into its folder to rebuild it from the task records"
        ) from None
    found = ds.attrs.get("format_version")
    if isinstance(found, np.integer):
        found = int(found)
    if found != FORMAT_VERSION:
        raise ResultsFormatError(
            f"{path} is in results format version {found!r}; this harness reads "
            f"format {FORMAT_VERSION}. Re-run the suite into a fresh folder."
        )
    return ds
