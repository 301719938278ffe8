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

``results.nc`` has dims ``(preset, dataset, seed)`` plus ``level`` (coverage),
``horizon`` (per-step scores, step 1 = first simulated frame), ``step`` (logged
ELBO steps) and ``sequence`` (test sequences, per dataset, NaN-padded). Variables:
``elbo_per_obs``, ``mse``, ``mse_thesis``, ``rmse``, ``nlpd``, ``crps``,
``coverage(level)``, ``calibration_error``, ``mse_per_step(horizon)``,
``crps_per_step(horizon)``, ``elbo_trace(step)``, ``mse_seq(sequence)``,
``mse_thesis_seq(sequence)``, ``foot_skate``/``foot_skate_truth`` (cm/s, mocap
with a skeleton; NaN otherwise) and ``foot_skate_seq(sequence)``,
``sequence_label(dataset, sequence)`` (the test sequences' classes, ``""`` when
unlabelled), ``fit_seconds``, ``predict_seconds``,
``compile_seconds``, ``status`` (``ok``/``failed``/``diverged``/``skipped``/
``missing``), ``error``, ``task_seed``, ``commit``; ``config_hash(preset)``;
provenance in ``attrs``. The sample files are InferenceData netCDF
(``posterior_predictive`` and ``observed_data`` groups, dims ``chain=1``,
``draw=S``), readable with ``arviz.from_netcdf``; one variable per test sequence,
in original units.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from rgp_zoo.bench.errors import ResultsFormatError
from rgp_zoo.io import atomic_write_bytes, atomic_write_with

__all__ = [
    "FORMAT_VERSION",
    "ResultStore",
    "assemble",
    "atomic_write_bytes",
    "read_results",
]

FORMAT_VERSION = 1
STATUSES = ("ok", "failed", "diverged", "skipped", "missing")


def task_file_stem(preset: str, dataset: str, seed_index: int) -> str:
    """File name stem of a task's record and samples."""
    return f"{preset}__{dataset}__seed{seed_index}"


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
    """A results folder (see the module docstring).

    Args:
        root: the folder; created if missing.
        suite: the suite name written into (and checked against) the manifest.

    Raises:
        ResultsFormatError: the folder was written by an incompatible format
            version, or holds another suite's results.
    """

    def __init__(self, root: str | Path, suite: str) -> None:
        self.root = Path(root)
        self.suite = suite
        manifest = self.root / "manifest.json"
        if manifest.exists():
            check_manifest(self.root, suite)
        else:
            self.root.mkdir(parents=True, exist_ok=True)
            import rgp_zoo

            atomic_write_bytes(
                manifest,
                json.dumps(
                    {
                        "format_version": FORMAT_VERSION,
                        "suite": suite,
                        "rgp_zoo_version": rgp_zoo.__version__,
                    },
                    indent=1,
                ).encode(),
            )
        # leftovers of a killed run (one run per folder at a time)
        for stray in [*self.root.glob(".*.tmp"), *self.root.glob("*/.*.tmp")]:
            stray.unlink(missing_ok=True)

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
        """The stored record of a task (``None`` if absent or unreadable)."""
        path = self.record_path(preset, dataset, seed_index)
        try:
            rec = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        if rec.get("format_version") != FORMAT_VERSION:
            return None
        return rec

    def write(
        self,
        record: dict,
        samples: dict | None = None,
        summary=None,  # noqa: ANN001
    ) -> Path:
        """Store a finished task: samples and summary first, then the record.

        Args:
            record: the task's record.
            samples: sequence → (paths, truth), original units (or ``None``).
            summary: its :func:`~rgp_zoo.bench.summary.build_summary` Dataset.
        """
        k = record["key"]
        key = (k["preset"], k["dataset"], k["seed"])
        if summary is not None:
            from rgp_zoo.bench.summary import write_summary

            write_summary(summary, self.summary_path(*key))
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
        path = self.record_path(k["preset"], k["dataset"], k["seed"])
        atomic_write_bytes(path, json.dumps(record, indent=1).encode())
        return path

    def records(self) -> list[dict]:
        """Every stored record."""
        out = []
        for f in sorted(self.tasks_dir.glob("*.json")):
            try:
                out.append(json.loads(f.read_text()))
            except ValueError:
                continue
        return out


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
    )
    timing = ("fit_seconds", "predict_seconds", "compile_seconds", "wall_seconds")
    arr = {k: np.full(shape, np.nan) for k in scalar_names + timing}
    cov = np.full(shape + (K,), np.nan)
    per_step = {k: np.full(shape + (H,), np.nan) for k in ("mse", "crps")}
    trace = np.full(shape + (T,), np.nan)
    seq_mse = {
        k: np.full(shape + (Q,), np.nan) for k in ("mse", "mse_thesis", "foot_skate")
    }
    status = np.full(shape, "missing", dtype=object)
    error = np.full(shape, "", dtype=object)
    commit = np.full(shape, "", dtype=object)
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
            for k in per_step:
                v = np.asarray(r.get("per_step", {}).get(k, []), dtype=float)
                per_step[k][idx + (slice(0, v.size),)] = v
            qs = r.get("per_sequence", {})
            for k in seq_mse:
                v = np.asarray(qs.get(k, []), dtype=float)
                seq_mse[k][idx + (slice(0, v.size),)] = v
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
    data_vars["elbo_trace"] = (dims + ("step",), trace)
    data_vars["mse_seq"] = (dims + ("sequence",), seq_mse["mse"])
    data_vars["mse_thesis_seq"] = (dims + ("sequence",), seq_mse["mse_thesis"])
    data_vars["foot_skate_seq"] = (dims + ("sequence",), seq_mse["foot_skate"])
    data_vars["status"] = (dims, status.astype(str))
    data_vars["error"] = (dims, error.astype(str))
    data_vars["commit"] = (dims, commit.astype(str))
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
    }
    for k, o in orient.items():
        ds[k].attrs["orientation"] = o
    ds["mse"].attrs["long_name"] = (
        "MSE of the mean path, seed frames excluded, "
        "training-statistics normalisation (honest headline)"
    )
    ds["mse_thesis"].attrs["long_name"] = (
        "MSE of the mean path, seed frames "
        "included, the preset's own normalisation (thesis Table 4.1 convention)"
    )
    ds["nlpd"].attrs["long_name"] = "negative log predictive density per observation"
    ds["elbo_per_obs"].attrs["long_name"] = "final ELBO per observation"
    for k, what in (("foot_skate", "the mean forecast"), ("foot_skate_truth", "the "
                    "recorded test frames")):
        ds[k].attrs["long_name"] = (
            f"foot skate of {what} after the seed window, cm/s (mocap)"
        )
        ds[k].attrs["units"] = "cm/s"
    return ds


def write_results(ds, path: Path) -> None:  # noqa: ANN001 - xarray.Dataset
    """Write ``results.nc`` atomically."""
    atomic_write_with(Path(path), lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"))


def read_results(root: str | Path):
    """Open ``root/results.nc`` (or a ``.nc`` path), refusing other format versions.

    Raises:
        ResultsFormatError: no results file, or an incompatible format version.
    """
    import xarray as xr

    p = Path(root)
    path = p if p.suffix == ".nc" else p / "results.nc"
    if not path.is_file():
        raise ResultsFormatError(
            f"{path} does not exist; run the suite first "
            "(python -m rgp_zoo.bench run --suite NAME --out DIR)"
        )
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        ds = ds.load()
    found = ds.attrs.get("format_version")
    if isinstance(found, np.integer):
        found = int(found)
    if found != FORMAT_VERSION:
        raise ResultsFormatError(
            f"{path} is in results format version {found!r}; this harness reads "
            f"format {FORMAT_VERSION}. Re-run the suite into a fresh folder."
        )
    return ds
