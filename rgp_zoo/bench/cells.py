"""Cells of the results tables: seed statistics, formatting, which rows are bold.

The shared bottom of the report (:mod:`rgp_zoo.bench.tables`,
:mod:`rgp_zoo.bench.thesis_tables`, :mod:`rgp_zoo.bench.markdown`): every table of a
results page is built from ``results.nc`` (dims preset, dataset, seed) with these
helpers, so a cell reads the same wherever it appears.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np

from rgp_zoo.bench.scoring import PLAUSIBILITY_SCORES
from rgp_zoo.bench.spec import Column, column

__all__ = [
    "PLAUSIBILITY_VARIABLES",
    "REFERENCE_ARCHITECTURES",
    "attr_json",
    "best_rows",
    "cell",
    "contributors",
    "dataset_groups",
    "fmt",
    "frozen_rows",
    "has_calibration",
    "mean_se",
    "oracle_rows",
    "provenance_line",
    "result_levels",
    "sequence_stats",
    "short_commit",
    "suite_columns",
    "summarise",
    "table_rows",
]


def attr_json(ds, key: str, default):  # noqa: ANN001, ANN202
    """A JSON-encoded attribute of ``ds`` (``default`` when absent, raw if not JSON)."""
    raw = ds.attrs.get(key)
    if raw is None:
        return default
    try:
        return json.loads(raw) if isinstance(raw, str) else raw
    except ValueError:
        return raw


def result_levels(ds) -> tuple[float, ...]:  # noqa: ANN001
    """The nominal coverage levels of the results."""
    return tuple(float(v) for v in ds["level"].values)


def summarise(ds, col: Column):  # noqa: ANN001, ANN201
    """Mean, standard error and n over ok seeds: three ``(preset, dataset)`` arrays."""
    da = ds[col.variable]
    if col.level is not None:
        da = da.sel(level=col.level, method="nearest")
    vals = np.where(ds["status"].values == "ok", da.values, np.nan)
    vals = np.where(np.isfinite(vals), vals, np.nan)
    n = np.sum(np.isfinite(vals), axis=-1)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: n = 0
        mean = np.nanmean(vals, axis=-1)
        sd = np.nanstd(vals, axis=-1, ddof=1)
    se = np.where(n > 1, sd / np.sqrt(np.maximum(n, 1)), np.nan)
    mean = np.where(n > 0, mean, np.nan)
    return mean, se, n


def _badness(col: Column, mean: np.ndarray) -> np.ndarray:
    if col.orientation == "lower":
        return mean
    if col.orientation == "higher":
        return -mean
    if col.orientation == "nominal":
        return np.abs(mean - col.nominal)
    return np.full_like(mean, np.nan)


def best_rows(col: Column, means: np.ndarray) -> set[int]:
    """Row indices holding the best finite mean of one column (ties all bold)."""
    bad = _badness(col, np.asarray(means, dtype=float))
    finite = np.isfinite(bad)
    if not finite.any():
        return set()
    best = np.min(bad[finite])
    return {i for i in np.flatnonzero(finite) if bad[i] <= best + 1e-12 * abs(best)}


def fmt(x: float) -> str:
    """A number for a table cell: three decimals, one past 100, exponent past 1e4."""
    if not math.isfinite(x):
        return "—"
    if x != 0 and (abs(x) >= 1e4 or abs(x) < 1e-3):
        return f"{x:.2e}"
    return f"{x:.1f}" if abs(x) >= 100 else f"{x:.3f}"


def cell(mean: float, se: float, n: int, n_row: int) -> str:
    """``mean ± se``, with ``(n=…)`` when fewer seeds than the row's; "—" if none."""
    if n == 0 or not math.isfinite(mean):
        return "—"
    text = fmt(mean)
    if n > 1 and math.isfinite(se):
        text += f" ± {fmt(se)}"
    if n != n_row:
        text += f" (n={n})"
    return text


def short_commit(commit: str) -> str:
    """The first 12 characters of a commit, keeping a ``+dirty`` mark."""
    return commit[:12] + ("+dirty" if commit.endswith("+dirty") else "")


def contributors(ds, di: int | None) -> list[tuple[str, str, int]]:  # noqa: ANN001
    """(command, commit, tasks) behind one dataset's (``None``: all) finished tasks.

    Oldest first (the order of the file's ``commands`` attribute); ``[]`` for a
    results file whose records do not name their command (older harness).
    """
    if "command" not in ds.data_vars:
        return []
    cut = slice(None) if di is None else slice(di, di + 1)
    status = ds["status"].values[:, cut, :]
    ran = np.isin(status, ["ok", "failed", "diverged"])
    pairs = zip(
        ds["command"].values[:, cut, :][ran],
        ds["commit"].values[:, cut, :][ran],
        strict=True,
    )
    counts: dict[tuple[str, str], int] = {}
    for cmd, commit in pairs:
        key = (str(cmd), str(commit))
        counts[key] = counts.get(key, 0) + 1
    order = {
        (c.get("command", ""), c.get("commit", "")): k
        for k, c in enumerate(attr_json(ds, "commands", []))
    }
    keys = sorted(counts, key=lambda k: (order.get(k, len(order)), k))
    return [(cmd, commit, counts[cmd, commit]) for cmd, commit in keys]


def provenance_line(ds, di: int | None = None) -> str:  # noqa: ANN001
    """The line above a table; ``di``: its dataset (``None``: every dataset).

    One command and commit (or a file from an older harness, which recorded
    only the last command): the single-command line. Several: each command
    with its commit and how many of the table's tasks it produced.
    """
    a = ds.attrs
    commit = str(a.get("commit", "unknown"))
    command = str(a.get("command", "?"))
    who = contributors(ds, di)
    if len(who) == 1:
        command, commit = who[0][0] or command, who[0][1] or commit
    head = (
        f"_Provenance: rgp_zoo {a.get('rgp_zoo_version', '?')}, "
        + ("" if len(who) > 1 else f"commit `{short_commit(commit)}`, ")
        + f"{a.get('created', '?')}, {a.get('machine', '?')}, "
        f"{a.get('device', '?')}, {a.get('float_precision', '?')}; "
    )
    if len(who) <= 1:
        return head + f"command: `{command}`_"
    parts = [
        (f"`{cmd}`" if cmd else "a command not recorded (older harness)")
        + f" at commit `{short_commit(c) or 'unknown'}` ({n} task{'s' * (n != 1)})"
        for cmd, c, n in who
    ]
    return head + f"tasks from {len(who)} commands: " + "; ".join(parts) + "_"


def dataset_groups(ds) -> dict[str, list[str]]:  # noqa: ANN001
    """Dataset group -> its datasets, in the results' order."""
    out: dict[str, list[str]] = {}
    for d, g in zip(ds["dataset"].values, ds["dataset_group"].values, strict=True):
        out.setdefault(str(g) or "datasets", []).append(str(d))
    return out


def suite_columns(ds) -> list[Column]:  # noqa: ANN001
    """The columns of the main table: the suite's metrics."""
    names = attr_json(
        ds,
        "metrics",
        ["mse", "nlpd", "crps", "coverage_90", "elbo_per_obs", "fit_seconds"],
    )
    return [column(m, result_levels(ds)) for m in names]


# Bold marks the best row *among rows that are comparable* in a column:
# - ELBO/obs is never bolded: the bounds of different models (other likelihoods,
#   other units, closed-form evidence, point estimates) are not comparable;
# - speed and foot-skate columns leave out reference forecasters (a frozen pose or
#   the training marginal is trivially fast and trivially skate-free) and point
#   forecasts.
REFERENCE_ARCHITECTURES = frozenset({"zero_velocity", "mean_forecast"})
_NEVER_BOLD = frozenset({"elbo_per_obs"})


def _learned_only(col: Column) -> bool:
    return (
        col.variable.endswith("_seconds")
        or col.variable.startswith("foot_skate")
        or col.variable in PLAUSIBILITY_VARIABLES
    )


#: the motion-plausibility columns, in their own table per mocap dataset
#: (:func:`plausibility_table`); the recorded frames' skate is shown, not ranked
PLAUSIBILITY_VARIABLES = tuple(v for v in PLAUSIBILITY_SCORES if v != "motion_frozen")


def frozen_rows(ds, di: int) -> set[int]:  # noqa: ANN001
    """Presets whose forecasts on dataset ``di`` are frozen on most finished seeds.

    ``motion_frozen`` (:func:`rgp_zoo.bench.scoring.is_frozen`: a joint speed
    ratio under 0.2, over the whole forecast or its second half) averaged over the
    ok seeds, at least one half. Such a row is never bold in a plausibility column:
    a frozen pose trivially has no foot skate.
    """
    if "motion_frozen" not in ds:
        return set()
    v = np.where(
        ds["status"].values[:, di, :] == "ok",
        ds["motion_frozen"].values[:, di, :],
        np.nan,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        m = np.nanmean(v, axis=-1)
    return {int(i) for i in np.flatnonzero(np.nan_to_num(m, nan=0.0) >= 0.5)}


def _reference_rows(ds, di: int) -> set[int]:  # noqa: ANN001
    configs = attr_json(ds, "preset_configs", {})
    det = ds["deterministic"].values[:, di, :] if "deterministic" in ds else None
    out = set()
    for i, p in enumerate(str(x) for x in ds["preset"].values):
        arch = (configs.get(p) or {}).get("architecture", "")
        if arch in REFERENCE_ARCHITECTURES or (det is not None and det[i].any()):
            out.add(i)
    return out


def oracle_rows(ds, di: int) -> set[int]:  # noqa: ANN001
    """Presets whose forecasts on dataset ``di`` read true future controls."""
    if "oracle_control" not in ds:
        return set()
    v = np.nan_to_num(ds["oracle_control"].values[:, di, :], nan=0.0)
    return {int(i) for i in np.flatnonzero(v.max(axis=-1) > 0)}


def table_rows(ds, di: int, cols: list[Column]):  # noqa: ANN001, ANN202
    """Rows of dataset ``di``'s table: presets, rows kept, n, cells and bold marks.

    Returns:
        ``(presets, keep, n_row, cells, bold)``: preset names, the indices of
        presets with a task that ran, ok seeds per kept row, and the cell text and
        bold flag per ``(row, column)``.
    """
    presets = [str(p) for p in ds["preset"].values]
    status = ds["status"].values[:, di, :]
    keep = [
        i
        for i in range(len(presets))
        if not np.all(np.isin(status[i], ["skipped", "missing"]))
    ]
    n_row = {i: int(np.sum(status[i] == "ok")) for i in keep}
    stats = [summarise(ds, c) for c in cols]
    reference = _reference_rows(ds, di) | frozen_rows(ds, di)
    cells, bold = {}, {}
    for j, c in enumerate(cols):
        mean, se, n = (a[:, di] for a in stats[j])
        eligible = (
            [i for i in keep if not (_learned_only(c) and i in reference)]
            if c.variable not in _NEVER_BOLD
            else []
        )
        rows_mean = np.array([mean[i] for i in eligible])
        best = {eligible[k] for k in best_rows(c, rows_mean)} if eligible else set()
        for i in keep:
            cells[i, j] = cell(float(mean[i]), float(se[i]), int(n[i]), n_row[i])
            bold[i, j] = i in best and cells[i, j] != "—"
    return presets, keep, n_row, cells, bold


def has_calibration(ds, di: int | None = None) -> bool:  # noqa: ANN001
    """Whether the results hold recalibrated scores (of dataset ``di``, or any)."""
    if "coverage_cal" not in ds:
        return False
    v = ds["coverage_cal"].values
    return bool(np.isfinite(v if di is None else v[:, di]).any())


def mean_se(v: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of a 1-d array (NaN when empty, s.e. NaN for one)."""
    if not v.size:
        return math.nan, math.nan
    se = float(np.std(v, ddof=1) / math.sqrt(v.size)) if v.size > 1 else math.nan
    return float(np.mean(v)), se


def sequence_stats(
    ds,  # noqa: ANN001
    var: str,
    pi: int,
    di: int,
    q: int,
) -> tuple[float, float, int]:
    """Mean, standard error and n over the ok seeds of one test sequence's score.

    Args:
        ds: a ``results.nc`` Dataset.
        var: a ``(preset, dataset, seed, sequence)`` variable, e.g. ``mse_thesis_seq``.
        pi: preset index.
        di: dataset index.
        q: sequence index.
    """
    vals = np.where(
        ds["status"].values[pi, di] == "ok", ds[var].values[pi, di, :, q], np.nan
    )
    v = vals[np.isfinite(vals)]
    n = int(v.size)
    m = float(np.mean(v)) if n else math.nan
    se = float(np.std(v, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return m, se, n
