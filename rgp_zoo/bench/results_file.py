"""``results.nc``: every task record of a suite as one labelled Dataset.

:func:`assemble` builds the Dataset (dims preset, dataset, seed, plus level,
horizon, step and sequence; the variables are listed in :mod:`rgp_zoo.bench.store`)
from the records, :func:`write_results` writes it atomically and
:func:`read_results` opens it, refusing other format versions.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rgp_zoo.bench.errors import ResultsCorruptError, ResultsFormatError
from rgp_zoo.bench.layout import FORMAT_VERSION
from rgp_zoo.bench.results_attrs import describe
from rgp_zoo.bench.scoring import PLAUSIBILITY_SCORES
from rgp_zoo.io import atomic_write_with

__all__ = [
    "CALIBRATION_LEVEL_VARS",
    "CALIBRATION_SCALARS",
    "CALIBRATION_STEP_LEVEL_VARS",
    "PROTOCOL_LEVEL_VARS",
    "PROTOCOL_SCALARS",
    "PROTOCOL_SEQUENCE_VARS",
    "assemble",
    "read_results",
    "write_results",
]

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
    "nlpd",
    "crps",
    "calibration_error",
    "mse_autonomous",
    "rmse_original",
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


def _strings(values: Iterable[str]) -> np.ndarray:
    return np.asarray(list(values), dtype=object)


#: scalar scores per task (NaN unless the task finished ok)
_SCALAR_VARS = (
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
#: timings per task (kept for failed tasks too)
_TIMING_VARS = (
    "fit_seconds",
    "predict_seconds",
    "compile_seconds",
    "wall_seconds",
    "calibration_seconds",
)
#: scores per test sequence, stored as ``<name>_seq``
_SEQUENCE_VARS = (
    "mse",
    "mse_thesis",
    "foot_skate",
    *PROTOCOL_SEQUENCE_VARS,
    *PLAUSIBILITY_SCORES,
    *CALIBRATION_SCALARS,
)


@dataclass
class _Grid:
    """The arrays of ``results.nc`` while records are filled in.

    Task arrays are ``(P, D, S[, …])``; ``seq_names``/``seq_labels`` are
    ``(D, Q)``. Built by :meth:`empty`, one :meth:`fill` per record.
    """

    arr: dict[str, np.ndarray]
    cov: np.ndarray
    level_vars: dict[str, np.ndarray]
    seq_cov: np.ndarray
    seq_level: dict[str, np.ndarray]
    per_step: dict[str, np.ndarray]
    step_level: dict[str, np.ndarray]
    trace: np.ndarray
    seq_mse: dict[str, np.ndarray]
    status: np.ndarray
    error: np.ndarray
    commit: np.ndarray
    command: np.ndarray
    task_seed: np.ndarray
    deterministic: np.ndarray
    seq_names: np.ndarray
    seq_labels: np.ndarray

    @classmethod
    def empty(
        cls, shape: tuple[int, int, int], *, K: int, H: int, T: int, Q: int
    ) -> _Grid:
        """NaN (``missing``) arrays for ``shape = (P, D, S)`` tasks."""
        D = shape[1]
        return cls(
            arr={k: np.full(shape, np.nan) for k in _SCALAR_VARS + _TIMING_VARS},
            cov=np.full(shape + (K,), np.nan),
            level_vars={
                k: np.full(shape + (K,), np.nan)
                for k in (*PROTOCOL_LEVEL_VARS, *CALIBRATION_LEVEL_VARS)
            },
            seq_cov=np.full(shape + (Q, K), np.nan),
            seq_level={
                k: np.full(shape + (Q, K), np.nan) for k in CALIBRATION_LEVEL_VARS
            },
            per_step={
                k: np.full(shape + (H,), np.nan)
                for k in ("mse", "crps", "spread_factor_h")
            },
            step_level={
                k: np.full(shape + (H, K), np.nan) for k in CALIBRATION_STEP_LEVEL_VARS
            },
            trace=np.full(shape + (T,), np.nan),
            seq_mse={k: np.full(shape + (Q,), np.nan) for k in _SEQUENCE_VARS},
            status=np.full(shape, "missing", dtype=object),
            error=np.full(shape, "", dtype=object),
            commit=np.full(shape, "", dtype=object),
            command=np.full(shape, "", dtype=object),
            task_seed=np.full(shape, -1, dtype=np.int64),
            deterministic=np.zeros(shape, dtype=bool),
            seq_names=np.full((D, Q), "", dtype=object),
            seq_labels=np.full((D, Q), "", dtype=object),
        )

    def fill(self, idx: tuple[int, int, int], r: dict, K: int) -> None:
        """Write one record at task index ``idx``; scores only when it is ``ok``."""
        self.status[idx] = r["status"]
        self.error[idx] = r.get("error") or ""
        self.commit[idx] = r.get("commit") or ""
        self.command[idx] = r.get("command") or ""
        self.task_seed[idx] = r["task_seed"]
        self.deterministic[idx] = bool(r.get("deterministic", False))
        for k in _TIMING_VARS:
            self.arr[k][idx] = r.get(k, np.nan) if r.get(k) is not None else np.nan
        if r["status"] == "ok":
            self._fill_scores(idx, r, K)
        tr = np.asarray(r.get("elbo_trace", []), dtype=float)
        self.trace[idx + (slice(0, tr.size),)] = tr

    def _fill_scores(self, idx: tuple[int, int, int], r: dict, K: int) -> None:
        m = r.get("metrics") or {}
        for k in _SCALAR_VARS:
            self.arr[k][idx] = m.get(k, np.nan)
        c = m.get("coverage") or []
        if len(c) == K:
            self.cov[idx] = c
        for k, a in self.level_vars.items():
            c = m.get(k) or []
            if len(c) == K:
                a[idx] = c
        for k in self.per_step:
            v = np.asarray(r.get("per_step", {}).get(k, []), dtype=float)
            self.per_step[k][idx + (slice(0, v.size),)] = v
        for k, a in self.step_level.items():
            v = np.asarray(r.get("per_step", {}).get(k, []), dtype=float)
            if v.ndim == 2 and v.shape[1] == K:
                a[idx + (slice(0, v.shape[0]),)] = v
        qs = r.get("per_sequence", {})
        for k, a in self.seq_level.items():
            for j, c in enumerate(qs.get(k, [])):
                if isinstance(c, list) and len(c) == K:
                    a[idx + (j,)] = c
        for k in self.seq_mse:
            v = np.asarray(qs.get(k, []), dtype=float)
            self.seq_mse[k][idx + (slice(0, v.size),)] = v
        for j, c in enumerate(qs.get("coverage", [])):
            if isinstance(c, list) and len(c) == K:
                self.seq_cov[idx + (j,)] = c
        for j, n in enumerate(qs.get("names", [])):
            self.seq_names[idx[1], j] = n
        for j, lab in enumerate(qs.get("labels", [])):
            self.seq_labels[idx[1], j] = lab or ""

    def data_vars(self, *, with_command: bool) -> dict[str, Any]:
        """The task variables of ``results.nc``, in the file's order."""
        dims = ("preset", "dataset", "seed")
        out: dict[str, Any] = {
            k: (dims, self.arr[k]) for k in _SCALAR_VARS + _TIMING_VARS
        }
        out["coverage"] = (dims + ("level",), self.cov)
        out["mse_per_step"] = (dims + ("horizon",), self.per_step["mse"])
        out["crps_per_step"] = (dims + ("horizon",), self.per_step["crps"])
        out["spread_factor_h"] = (dims + ("horizon",), self.per_step["spread_factor_h"])
        for k, a in self.step_level.items():
            out[k] = (dims + ("horizon", "level"), a)
        out["elbo_trace"] = (dims + ("step",), self.trace)
        out["mse_seq"] = (dims + ("sequence",), self.seq_mse["mse"])
        out["mse_thesis_seq"] = (dims + ("sequence",), self.seq_mse["mse_thesis"])
        out["foot_skate_seq"] = (dims + ("sequence",), self.seq_mse["foot_skate"])
        for k in (*PROTOCOL_SEQUENCE_VARS, *PLAUSIBILITY_SCORES, *CALIBRATION_SCALARS):
            out[f"{k}_seq"] = (dims + ("sequence",), self.seq_mse[k])
        out["coverage_seq"] = (dims + ("sequence", "level"), self.seq_cov)
        for k, a in self.seq_level.items():
            out[f"{k}_seq"] = (dims + ("sequence", "level"), a)
        for k, a in self.level_vars.items():
            out[k] = (dims + ("level",), a)
        out["status"] = (dims, self.status.astype(str))
        out["error"] = (dims, self.error.astype(str))
        out["commit"] = (dims, self.commit.astype(str))
        if with_command:  # records of this harness say which command made them
            out["command"] = (dims, self.command.astype(str))
        out["task_seed"] = (dims, self.task_seed)
        out["deterministic"] = (dims, self.deterministic)
        return out


def _clean_attrs(attrs: dict[str, Any], contributors: list[dict]) -> dict[str, Any]:
    """Provenance attrs for netCDF: JSON unless str/int/float, plus the format."""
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
    return clean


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

    S, K = seeds, len(levels)
    recs = list(records.values())
    H = max([len(r.get("per_step", {}).get("mse", [])) for r in recs] + [1])
    T = max([len(r.get("elbo_trace", [])) for r in recs] + [1])
    Q = max([len(r.get("per_sequence", {}).get("names", [])) for r in recs] + [1])
    g = _Grid.empty((len(presets), len(datasets), S), K=K, H=H, T=T, Q=Q)
    pi = {p: i for i, p in enumerate(presets)}
    di = {d: i for i, d in enumerate(datasets)}
    for (p, d), reason in skipped.items():
        if p in pi and d in di:
            g.status[pi[p], di[d], :] = "skipped"
            g.error[pi[p], di[d], :] = reason
    for (p, d, s), r in records.items():
        if p not in pi or d not in di or s >= S:
            continue
        g.fill((pi[p], di[d], s), r, K)
    contributors = _contributors(records, pi, di, S)
    data_vars = g.data_vars(with_command=bool(contributors))
    data_vars["config_hash"] = (
        ("preset",),
        np.asarray([config_hashes.get(p, "") for p in presets], dtype=str),
    )
    data_vars["sequence_name"] = (("dataset", "sequence"), g.seq_names.astype(str))
    data_vars["sequence_label"] = (("dataset", "sequence"), g.seq_labels.astype(str))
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
    ds = xr.Dataset(data_vars, coords=coords, attrs=_clean_attrs(attrs, contributors))
    describe(ds)
    return ds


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
