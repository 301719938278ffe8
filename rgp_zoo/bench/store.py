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

import json
from pathlib import Path
from typing import Any

import numpy as np

from rgp_zoo.bench.errors import ResultsFolderError
from rgp_zoo.bench.integrity import (
    check_manifest,
    file_sha256,
    record_digest,
    record_problems,
    verify_folder,
)
from rgp_zoo.bench.layout import FORMAT_VERSION, STATUSES, task_file_stem
from rgp_zoo.bench.lock import LOCK_NAME, FolderLock, check_output_folder
from rgp_zoo.bench.results_file import (
    CALIBRATION_LEVEL_VARS,
    CALIBRATION_SCALARS,
    CALIBRATION_STEP_LEVEL_VARS,
    PROTOCOL_LEVEL_VARS,
    PROTOCOL_SCALARS,
    PROTOCOL_SEQUENCE_VARS,
    assemble,
    read_results,
    write_results,
)
from rgp_zoo.io import atomic_write_bytes, atomic_write_with

__all__ = [
    "CALIBRATION_LEVEL_VARS",
    "CALIBRATION_SCALARS",
    "CALIBRATION_STEP_LEVEL_VARS",
    "FORMAT_VERSION",
    "LOCK_NAME",
    "PROTOCOL_LEVEL_VARS",
    "PROTOCOL_SCALARS",
    "PROTOCOL_SEQUENCE_VARS",
    "STATUSES",
    "FolderLock",
    "ResultStore",
    "assemble",
    "atomic_write_bytes",
    "check_manifest",
    "check_output_folder",
    "file_sha256",
    "read_results",
    "record_digest",
    "record_problems",
    "task_file_stem",
    "verify_folder",
    "write_results",
    "write_samples_netcdf",
]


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
