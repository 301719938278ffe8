"""Tables and plots from ``results.nc``: the docs' results pages. Never trains.

``python -m rgp_zoo.bench report DIR... --docs docs/results`` writes, per results
folder, ``docs/results/<suite>.md`` and PNGs in ``docs/results/<suite>/``, and
``docs/results/index.md``:

* one section per dataset group (``toy``, ``mocap``, ``sysid`` …) and one table per
  dataset in it (datasets of a group differ in scale, so they are not averaged);
  rows = presets, columns = the suite's metrics, each cell the mean ± standard
  error over the seeds that finished ``ok`` (``n`` column; a cell over fewer seeds
  says so), the best mean per column in **bold** by the metric's orientation
  (lower / higher / closest to the nominal level for coverage);
* a provenance line above every table (package version, commit, date, machine,
  device, precision, and the command that produced the results; when the
  table's tasks came from several commands or commits — ``--only`` passes,
  resumes — each of them, with its commit and task count);
* failed, diverged and skipped tasks listed under the table, with their error;
* where presets carry the thesis's numbers, a per-test-sequence comparison, and
  for CMU walk/run the thesis's Tables 4.1 and 4.2 with honest scores and foot
  skate beside them (:mod:`rgp_zoo.bench.thesis_tables`);
* under each table, the forecasts of seed 0 on the first test sequence, drawn
  from the folder's committed summaries (:mod:`rgp_zoo.bench.summary`): truth,
  mean and ±2σ band of a few channels for every preset in one PNG, and for mocap
  data a frame strip per preset (truth above, the mean forecast below, forward
  kinematics in original units);
* the per-dataset settings the suite imposed (``lags = "dataset"``) and the
  compute: task wall time per preset and in total;
* plots: ELBO traces, MSE and CRPS against horizon, reliability diagram;
* ``index.md``: a table and a toctree of every generated page in the folder, so a
  new suite's page appears by itself.

``--check`` renders the Markdown (pages and index) again from the committed
results and fails if the committed pages differ or reference an image that is
missing (PNG bytes depend on the matplotlib build, so their content is not
compared); with ``--no-plots`` only the Markdown is compared, against the page
as ``report`` writes it with its plots (or without, for a page written with
``--no-plots``), and images are not looked for. Everything in a page comes from
``results.nc`` and ``summaries/``, so the output is a pure function of committed
files; before rendering, the folder's task records and the summaries they list
are verified (:func:`rgp_zoo.bench.store.verify_folder`), and a truncated,
unreadable or altered file raises
:class:`~rgp_zoo.bench.errors.ResultsCorruptError` naming it.
"""

from __future__ import annotations

import difflib
import json
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rgp_zoo.bench.errors import ResultsCorruptError
from rgp_zoo.bench.scoring import PLAUSIBILITY_SCORES
from rgp_zoo.bench.spec import Column, column
from rgp_zoo.bench.store import read_results, verify_folder

__all__ = [
    "CheckResult",
    "ForecastImage",
    "best_rows",
    "forecast_images",
    "format_table_console",
    "load_summaries",
    "render_index",
    "render_markdown",
    "report",
    "sequence_stats",
    "summarise",
    "write_plots",
]


def _attr_json(ds, key: str, default):  # noqa: ANN001, ANN202
    raw = ds.attrs.get(key)
    if raw is None:
        return default
    try:
        return json.loads(raw) if isinstance(raw, str) else raw
    except ValueError:
        return raw


def _levels(ds) -> tuple[float, ...]:  # noqa: ANN001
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


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return "—"
    if x != 0 and (abs(x) >= 1e4 or abs(x) < 1e-3):
        return f"{x:.2e}"
    return f"{x:.1f}" if abs(x) >= 100 else f"{x:.3f}"


def _cell(mean: float, se: float, n: int, n_row: int) -> str:
    if n == 0 or not math.isfinite(mean):
        return "—"
    text = _fmt(mean)
    if n > 1 and math.isfinite(se):
        text += f" ± {_fmt(se)}"
    if n != n_row:
        text += f" (n={n})"
    return text


def _short(commit: str) -> str:
    return commit[:12] + ("+dirty" if commit.endswith("+dirty") else "")


def _contributors(ds, di: int | None) -> list[tuple[str, str, int]]:  # noqa: ANN001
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
        for k, c in enumerate(_attr_json(ds, "commands", []))
    }
    keys = sorted(counts, key=lambda k: (order.get(k, len(order)), k))
    return [(cmd, commit, counts[cmd, commit]) for cmd, commit in keys]


def _provenance_line(ds, di: int | None = None) -> str:  # noqa: ANN001
    """The line above a table; ``di``: its dataset (``None``: every dataset).

    One command and commit (or a file from an older harness, which recorded
    only the last command): the single-command line. Several: each command
    with its commit and how many of the table's tasks it produced.
    """
    a = ds.attrs
    commit = str(a.get("commit", "unknown"))
    command = str(a.get("command", "?"))
    who = _contributors(ds, di)
    if len(who) == 1:
        command, commit = who[0][0] or command, who[0][1] or commit
    head = (
        f"_Provenance: rgp_zoo {a.get('rgp_zoo_version', '?')}, "
        + ("" if len(who) > 1 else f"commit `{_short(commit)}`, ")
        + f"{a.get('created', '?')}, {a.get('machine', '?')}, "
        f"{a.get('device', '?')}, {a.get('float_precision', '?')}; "
    )
    if len(who) <= 1:
        return head + f"command: `{command}`_"
    parts = [
        (f"`{cmd}`" if cmd else "a command not recorded (older harness)")
        + f" at commit `{_short(c) or 'unknown'}` ({n} task{'s' * (n != 1)})"
        for cmd, c, n in who
    ]
    return head + f"tasks from {len(who)} commands: " + "; ".join(parts) + "_"


def _groups(ds) -> dict[str, list[str]]:  # noqa: ANN001
    out: dict[str, list[str]] = {}
    for d, g in zip(ds["dataset"].values, ds["dataset_group"].values, strict=True):
        out.setdefault(str(g) or "datasets", []).append(str(d))
    return out


def _columns(ds) -> list[Column]:  # noqa: ANN001
    names = _attr_json(
        ds,
        "metrics",
        ["mse", "nlpd", "crps", "coverage_90", "elbo_per_obs", "fit_seconds"],
    )
    return [column(m, _levels(ds)) for m in names]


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
    v = np.where(ds["status"].values[:, di, :] == "ok",
                 ds["motion_frozen"].values[:, di, :], np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        m = np.nanmean(v, axis=-1)
    return {int(i) for i in np.flatnonzero(np.nan_to_num(m, nan=0.0) >= 0.5)}


def _reference_rows(ds, di: int) -> set[int]:  # noqa: ANN001
    configs = _attr_json(ds, "preset_configs", {})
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


def _table_rows(ds, di: int, cols: list[Column]):  # noqa: ANN001, ANN202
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
        eligible = [
            i for i in keep if not (_learned_only(c) and i in reference)
        ] if c.variable not in _NEVER_BOLD else []
        rows_mean = np.array([mean[i] for i in eligible])
        best = {eligible[k] for k in best_rows(c, rows_mean)} if eligible else set()
        for i in keep:
            cells[i, j] = _cell(float(mean[i]), float(se[i]), int(n[i]), n_row[i])
            bold[i, j] = i in best and cells[i, j] != "—"
    return presets, keep, n_row, cells, bold


def plausibility_table(ds, di: int) -> list[str]:  # noqa: ANN001
    """Motion plausibility of dataset ``di``'s forecasts against its recorded frames.

    Foot skate per sample path (median over paths; the mean path beside it; the
    recorded test frames' value at the same frame rate), and the ratios of the
    forecasts' joint angular speed (whole forecast, second half) and hip swing
    to the recorded frames' (1 = as much motion as the recording). Empty when
    the results hold none of these (old harness, data without a skeleton).
    Bold: lowest skate, ratio closest to 1, among learned, not frozen forecasts.
    """
    if not all(v in ds for v in PLAUSIBILITY_VARIABLES):
        return []
    cols = [column(v) for v in PLAUSIBILITY_VARIABLES]
    if not np.isfinite(
        np.stack([ds[v].values[:, di, :] for v in PLAUSIBILITY_VARIABLES])
    ).any():
        return []
    presets, keep, n_row, cells, bold = _table_rows(ds, di, cols)
    frozen = frozen_rows(ds, di)
    keep = [i for i in keep if any(cells[i, j] != "—" for j in range(len(cols)))]
    if not keep:
        return []
    out = [
        "Motion plausibility (simulated frames after the seed window; foot skate "
        "in cm/s with the ground at the 5th percentile of foot height; ratios "
        "against the recorded test frames, 1 is best; *frozen*: a speed ratio "
        "under 0.2, never bold):",
        "",
        "| preset | n | " + " | ".join(c.label for c in cols) + " | motion |",
        "|---|---:|" + "---:|" * len(cols) + "---|",
    ]
    for i in keep:
        row = [f"**{cells[i, j]}**" if bold[i, j] else cells[i, j]
               for j in range(len(cols))]
        flag = "frozen" if i in frozen else ""
        out.append(f"| {presets[i]} | {n_row[i]} | " + " | ".join(row) + f" | {flag} |")
    return out


def has_calibration(ds, di: int | None = None) -> bool:  # noqa: ANN001
    """Whether the results hold recalibrated scores (of dataset ``di``, or any)."""
    if "coverage_cal" not in ds:
        return False
    v = ds["coverage_cal"].values
    return bool(np.isfinite(v if di is None else v[:, di]).any())


def calibration_columns(ds) -> list[Column]:  # noqa: ANN001
    """Raw beside calibrated scores, and the fitted spread factor.

    Coverage at 90 % (or the level nearest it), the calibration error, NLPD and
    CRPS.
    """
    lv = min(_levels(ds), key=lambda x: abs(x - 0.9))
    pct = f"{round(100 * lv)} %"
    return [
        Column("coverage", f"cov. {pct} raw", "nominal", "coverage", lv),
        Column("coverage_cal", f"cov. {pct} cal.", "nominal", "coverage_cal", lv),
        Column("coverage_cal_h", f"cov. {pct} cal./step", "nominal",
               "coverage_cal_h", lv),
        Column("calibration_error", "cal. err. raw", "lower", "calibration_error"),
        Column("calibration_error_cal", "cal. err. cal.", "lower",
               "calibration_error_cal"),
        Column("calibration_error_cal_h", "cal. err. cal./step", "lower",
               "calibration_error_cal_h"),
        Column("nlpd", "NLPD raw", "lower", "nlpd"),
        Column("nlpd_cal", "NLPD cal.", "lower", "nlpd_cal"),
        Column("crps", "CRPS raw", "lower", "crps"),
        Column("crps_cal", "CRPS cal.", "lower", "crps_cal"),
        Column("spread_factor", "spread factor s", "none", "spread_factor"),
    ]


def calibration_table(ds, di: int) -> list[str]:  # noqa: ANN001
    """Raw and recalibrated scores of dataset ``di`` (empty without calibration).

    The spread factors were fitted on training data only (the suite's
    ``calibration`` method) and applied unchanged to the test forecasts: *cal.*
    scales every path's deviation from the path mean by one factor ``s``,
    *cal./step* by a per-step factor ``s_h``.
    """
    if not has_calibration(ds, di):
        return []
    cols = calibration_columns(ds)
    presets, keep, n_row, cells, bold = _table_rows(ds, di, cols)
    keep = [i for i in keep if np.isfinite(ds["spread_factor"].values[i, di]).any()]
    if not keep:
        return []
    method = _attr_json(ds, "calibration", {}) or {}
    how = ""
    if method.get("method") == "tail":
        how = (f" (method `tail`: refitted on the first {1 - method['fraction']:g} "
               f"of each training sequence, the last {method['fraction']:g} "
               "free-simulated)")
    elif method.get("method"):
        how = f" (method `{method['method']}`)"
    out = [
        f"Calibration{how}: spread factors fitted on the training sequences only "
        "and applied unchanged to these test forecasts (raw: as simulated; cal.: "
        "one factor s; cal./step: a factor per step):",
    ]
    # two tables of the same rows, so that each fits a 1280 px page
    for part in (range(0, 6), range(6, len(cols))):
        out += [
            "",
            "| preset | n | " + " | ".join(cols[j].label for j in part) + " |",
            "|---|---:|" + "---:|" * len(part),
        ]
        for i in keep:
            row = [f"**{cells[i, j]}**" if bold[i, j] else cells[i, j] for j in part]
            out.append(f"| {presets[i]} | {n_row[i]} | " + " | ".join(row) + " |")
    return out


def _problems(ds, di: int) -> list[str]:  # noqa: ANN001
    out = []
    for pi, p in enumerate(ds["preset"].values):
        for si in ds["seed"].values:
            st = str(ds["status"].values[pi, di, si])
            if st in ("failed", "diverged"):
                out.append(
                    f"- `{p}` seed {si}: **{st}** — "
                    f"{str(ds['error'].values[pi, di, si]).strip()[:300]}"
                )
        sts = ds["status"].values[pi, di]
        if np.all(sts == "skipped"):
            out.append(f"- `{p}`: skipped — {str(ds['error'].values[pi, di, 0])[:300]}")
    return out


def _thesis_table(ds, di: int) -> list[str]:  # noqa: ANN001
    thesis = _attr_json(ds, "thesis", {})
    d = str(ds["dataset"].values[di])
    rows = [
        (pi, str(p))
        for pi, p in enumerate(ds["preset"].values)
        if d in thesis.get(str(p), {})
    ]
    if not rows:
        return []
    names = [str(n) for n in ds["sequence_name"].values[di] if str(n)]
    lines = [
        "",
        "Thesis convention (MSE incl. seed frames, per test sequence) vs the "
        "thesis's value:",
        "",
        "| preset | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for pi, p in rows:
        ref = thesis[p][d]
        cells = []
        for q in range(len(names)):
            m, se, n = sequence_stats(ds, "mse_thesis_seq", pi, di, q)
            r = f" (thesis {ref[q]:.3f})" if q < len(ref) else ""
            cells.append(_cell(m, se, n, n) + r)
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    return lines


_TRIAL_NAME = re.compile(r"^(\d{1,3})_\d{1,3}$")


def _subject_seed_means(ds, var: str, pi: int, di: int, idx: list[int]):  # noqa: ANN001, ANN202
    """Per ok seed, the mean of ``var`` over the sequences ``idx``: ``(seeds,)``."""
    vals = ds[var].values[pi, di][:, idx]
    if vals.ndim == 3:  # coverage_seq: (seed, sequence, level) -> the 0.9 level
        levels = np.asarray(ds["level"].values, dtype=float)
        k = int(np.argmin(np.abs(levels - 0.9)))
        vals = vals[..., k]
    ok = ds["status"].values[pi, di] == "ok"
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        per_seed = np.nanmean(vals, axis=1)
    return per_seed[ok & np.isfinite(per_seed)]


def subject_table(ds, di: int) -> list[str]:  # noqa: ANN001
    """Per-subject honest MSE and 90 % coverage (trials named ``SS_TT``).

    Only for a dataset whose test sequences come from two or more subjects; the
    first subject is the reference the others' MSE is divided by (for a
    cross-subject suite, the training subject).
    """
    names = [str(n) for n in ds["sequence_name"].values[di] if str(n)]
    subjects = [m.group(1) if (m := _TRIAL_NAME.match(n)) else None for n in names]
    if None in subjects or len(set(subjects)) < 2 or "coverage_seq" not in ds:
        return []
    order = list(dict.fromkeys(subjects))
    groups = {sub: [q for q, x in enumerate(subjects) if x == sub] for sub in order}
    head = " | ".join(
        f"{sub} MSE | {sub} cov. 90 %" + (f" | {sub} / {order[0]}" if k else "")
        for k, sub in enumerate(order)
    )
    lines = [
        "",
        "Per subject (honest MSE and 90 % coverage, mean over the subject's test "
        f"trials, then mean ± s.e. over seeds; the ratio is to subject {order[0]}'s "
        "MSE):",
        "",
        f"| preset | {head} |",
        "|---|" + "---:|" * (3 * len(order) - 1),
    ]
    status = ds["status"].values[:, di, :]
    for pi, p in enumerate(str(x) for x in ds["preset"].values):
        if not (status[pi] == "ok").any():
            continue
        cells, ref = [], math.nan
        for k, sub in enumerate(order):
            mse = _subject_seed_means(ds, "mse_seq", pi, di, groups[sub])
            cov = _subject_seed_means(ds, "coverage_seq", pi, di, groups[sub])
            m, c = _mean_se(mse), _mean_se(cov)
            cells += [_cell(*m, len(mse), len(mse)), _cell(*c, len(cov), len(cov))]
            if k == 0:
                ref = m[0]
            else:
                cells.append(_fmt(m[0] / ref) if ref else "—")
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    return lines


def _mean_se(v: np.ndarray) -> tuple[float, float]:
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


def _compute_lines(ds) -> list[str]:  # noqa: ANN001
    """Wall time per preset and in total (sum over finished tasks)."""
    wall = ds["wall_seconds"].values
    fit = ds["fit_seconds"].values
    status = ds["status"].values
    ran = np.isin(status, ["ok", "failed", "diverged"])
    total = float(np.nansum(np.where(ran, wall, np.nan)))
    if not ran.any():
        return []
    out = [
        "## Compute",
        "",
        f"{int(ran.sum())} tasks ran; their wall time adds up to "
        f"{total / 60:.1f} min ({total:.0f} s: fit, compile and free simulation; "
        "without process start-up and data loading). Per preset (sum over its "
        "tasks, and the mean fit time per task):",
        "",
        "| preset | tasks | wall s (sum) | fit s (mean) |",
        "|---|---:|---:|---:|",
    ]
    for pi, p in enumerate(ds["preset"].values):
        r = ran[pi]
        if not r.any():
            continue
        w = float(np.nansum(np.where(r, wall[pi], np.nan)))
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            f = float(np.nanmean(np.where(r, fit[pi], np.nan)))
        out.append(f"| {p} | {int(r.sum())} | {w:.1f} | {_fmt(f)} |")
    return [*out, ""]


def _key_order(key: str) -> tuple[int, str]:
    """Output lags before control lags, then by name."""
    return ({"lag_y": 0, "lag_u": 1}.get(key, 2), key)


def _override_lines(ds) -> list[str]:  # noqa: ANN001
    """The ``[config]`` fields the suite replaced per dataset (e.g. lags)."""
    out = []
    fewer = _attr_json(ds, "preset_seeds", {})
    if fewer:
        out += [
            "## Seeds",
            "",
            f"Every preset runs {ds.sizes['seed']} seed(s) except (suite "
            "`preset_seeds`, to keep the run within its time budget): "
            + ", ".join(f"`{p}` {n}" for p, n in sorted(fewer.items()))
            + ". Their cells average over that many.",
            "",
        ]
    over = _attr_json(ds, "config_overrides", {})
    if not over:
        return out
    by_dataset: dict[str, dict[str, set]] = {}
    for key, changes in over.items():
        p, d = key.split("/", 1)
        entry = by_dataset.setdefault(d, {})
        entry.setdefault(json.dumps(changes, sort_keys=True), set()).add(p)
    out += [
        "## Per-dataset settings",
        "",
        'The suite takes each dataset\'s recommended lags (`lags = "dataset"`); '
        "they replace the presets' own `[config]` values where the architecture "
        "has both `lag_y` and `lag_u` (datasets not listed keep the presets' lags):",
        "",
        "| dataset | setting | presets |",
        "|---|---|---|",
    ]
    for d in sorted(by_dataset):
        for changes, ps in sorted(by_dataset[d].items()):
            items = sorted(
                json.loads(changes).items(),
                key=lambda kv: _key_order(kv[0]),
            )
            ch = ", ".join(f"{k} = {v}" for k, v in items)
            out.append(f"| {d} | {ch} | {', '.join(sorted(ps))} |")
    return [*out, ""]


def _caption(ds) -> str:  # noqa: ANN001
    """What the cells mean, for the protocol that produced ``ds``."""
    paths = f"{ds.attrs.get('num_paths', '?')} sample paths per forecast."
    if "channels_excluded" not in ds:  # results of the harness before the one path
        return (
            "Cells are mean ± standard error over seeds (n = seeds that finished); "
            "**bold** is the best per column among comparable rows (lower is better "
            "for MSE, NLPD, CRPS, calibration error and seconds; coverage: closest "
            "to its nominal level; ELBO/obs is not bolded, the bounds of different "
            "models are not comparable; seconds and foot skate leave out reference "
            "and point forecasters). **These results predate the one scoring path "
            "of `docs/protocol.md`**: MSE, NLPD and CRPS are per observation in "
            "units of the pooled training statistics over the simulated frames, "
            "every channel counted (constant ones too); MSE (thesis) normalises "
            "each test sequence by its own statistics only for presets trained "
            "per sequence (presets trained with global normalisation are in pooled "
            "training units), and controlled presets read the test sequence's true "
            f"future root motion. {paths}"
        )
    return (
        "Cells are mean ± standard error over seeds (n = seeds that finished); "
        "**bold** is the best per column among comparable rows (lower is better for "
        "MSE, NLPD, CRPS, calibration error and seconds; coverage: closest to its "
        "nominal level; ELBO/obs is not bolded, the bounds of different models are "
        "not comparable; seconds and foot skate leave out reference and point "
        "forecasters). Honest protocol (`docs/protocol.md`): MSE, NLPD, CRPS and "
        "coverage are per observation over the simulated frames (NLPD, CRPS and "
        "coverage over the channels that move in training), in units of the "
        "training statistics of the test sequence's class, whatever normalisation "
        "the preset trained with; MSE "
        "(thesis) is the reference thesis's convention (each test sequence "
        "normalised by its own statistics, every channel, seed frames included). "
        "A preset marked † reads the test sequence's true future root motion "
        "(oracle control); MSE (auto u) is its forecast with the seed window's "
        f"mean root motion held instead. {paths}"
    )


def render_markdown(  # noqa: ANN201
    ds,  # noqa: ANN001
    *,
    images: str | None = None,
    summaries: dict | None = None,
) -> str:
    """The results page of one suite (see the module docstring).

    Args:
        ds: a ``results.nc`` Dataset.
        images: relative folder of the plots (omit to leave them out).
        summaries: from :func:`load_summaries`: adds, under each dataset's
            table, its prediction bands and (mocap) frame strips.
    """
    suite = ds.attrs.get("suite", "suite")
    cols = _columns(ds)
    forecasts = forecast_images(ds, summaries or {}) if images else []
    out = [
        f"<!-- generated by `python -m rgp_zoo.bench report` from results.nc "
        f"(suite {suite}); do not edit by hand -->",
        "",
        f"# Suite `{suite}`",
        "",
    ]
    if ds.attrs.get("suite_description"):
        out += [str(ds.attrs["suite_description"]), ""]
    out += [_caption(ds), ""]
    from rgp_zoo.bench.thesis_tables import thesis_sections

    out += thesis_sections(ds)
    for group, datasets in _groups(ds).items():
        out += [f"## {group}", ""]
        for d in datasets:
            di = [str(x) for x in ds["dataset"].values].index(d)
            cols_d = cols
            if oracle_rows(ds, di) and "mse_autonomous" not in {c.name for c in cols}:
                cols_d = [*cols, column("mse_autonomous")]
            presets, keep, n_row, cells, bold = _table_rows(ds, di, cols_d)
            out += [f"### {d}", "", _provenance_line(ds, di), ""]
            if not keep:
                out += ["No finished tasks.", ""]
            else:
                labels = " | ".join(c.label for c in cols_d)
                out.append(f"| preset | n | {labels} |")
                out.append("|---|---:|" + "---:|" * len(cols_d))
                oracle = oracle_rows(ds, di)
                for i in keep:
                    row = [
                        f"**{cells[i, j]}**" if bold[i, j] else cells[i, j]
                        for j in range(len(cols_d))
                    ]
                    name = f"{presets[i]} †" if i in oracle else presets[i]
                    out.append(f"| {name} | {n_row[i]} | " + " | ".join(row) + " |")
                out.append("")
            calib = calibration_table(ds, di)
            if calib:
                out += [*calib, ""]
            plaus = plausibility_table(ds, di)
            if plaus:
                out += [*plaus, ""]
            probs = _problems(ds, di)
            if probs:
                out += ["Not in the table:", "", *probs, ""]
            th = _thesis_table(ds, di)
            if th:
                out += [*th, ""]
            subjects = subject_table(ds, di)
            if subjects:
                out += [*subjects, ""]
            for item in (f for f in forecasts if f.dataset == d):
                if item.kind == "no_strip":
                    out += [f"_{item.alt}_", ""]
                else:
                    out += [f"![{item.alt}]({images}/{item.file})", ""]
    out += _override_lines(ds)
    out += _compute_lines(ds)
    descriptions = _attr_json(ds, "preset_descriptions", {})
    hashes = _attr_json(ds, "preset_config_hashes", {})
    if descriptions:
        out += [
            "## Presets",
            "",
            "| preset | description | config hash |",
            "|---|---|---|",
        ]
        out += [
            f"| {p} | {descriptions[p]} | `{hashes.get(p, '')}` |"
            for p in sorted(descriptions)
        ]
        out.append("")
    if images:
        out += [
            "## Plots",
            "",
            f"![ELBO per observation during training]({images}/elbo.png)",
            "",
            f"![MSE and CRPS against horizon]({images}/horizon.png)",
            "",
            f"![Reliability: observed vs nominal coverage]({images}/reliability.png)",
            "",
        ]
        if has_calibration(ds):
            out += [
                f"![Calibration: raw and recalibrated reliability, coverage "
                f"against horizon]({images}/calibration.png)",
                "",
            ]
    return "\n".join(out).rstrip() + "\n"


def format_table_console(ds) -> str:  # noqa: ANN001
    """A plain-text version of the tables (what ``run`` prints)."""
    cols = _columns(ds)
    lines = [
        f"suite {ds.attrs.get('suite', '?')} — mean ± s.e. over seeds; "
        "* = best per column"
    ]
    for d_i, d in enumerate(ds["dataset"].values):
        presets, keep, n_row, cells, bold = _table_rows(ds, d_i, cols)
        if not keep:
            continue
        header = ["preset", "n", *(c.label for c in cols)]
        rows = [
            [
                presets[i],
                str(n_row[i]),
                *(
                    (cells[i, j] + ("*" if bold[i, j] else ""))
                    for j in range(len(cols))
                ),
            ]
            for i in keep
        ]
        widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]
        lines += ["", f"dataset {d}"]
        lines.append("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
        lines.append("  ".join("-" * w for w in widths))
        lines += [
            "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows
        ]
        for p in _problems(ds, d_i):
            lines.append("  " + p.replace("**", "").replace("`", ""))
    return "\n".join(lines)


def _grid(n: int, ncols: int = 4) -> tuple[int, int]:
    """(rows, cols) of a panel grid for ``n`` datasets, at most ``ncols`` wide."""
    c = max(1, min(n, ncols))
    return math.ceil(n / c), c


def preset_style(i: int, n: int) -> dict[str, Any]:
    """Line colour (and dashes past 20) of preset ``i`` of ``n`` in every plot.

    Up to 10 presets: matplotlib's ``tab10``; up to 20: ``tab20``, so no two
    presets share a colour; beyond 20 the colours repeat with dotted lines.
    """
    import matplotlib

    cmap = matplotlib.colormaps["tab10" if n <= 10 else "tab20"]
    style: dict[str, Any] = {"color": cmap(i % cmap.N)}
    if i >= cmap.N:
        style["linestyle"] = ":"
    return style


def _figure_legend(fig, presets: list[str], drawn: set[int], note: str = "") -> None:  # noqa: ANN001
    """One legend above the panels: every preset drawn, style fixed by index."""
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], label=p, **preset_style(i, len(presets)))
        for i, p in enumerate(presets)
        if i in drawn
    ]
    # as many columns as the figure is wide (about 1.5 in a label), at most 8
    width = fig.get_size_inches()[0]
    ncol = max(1, min(len(handles), 8, int(width // 1.5)))
    if handles:
        fig.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, 0.95),
            ncol=ncol,
            fontsize="small",
            frameon=False,
        )
        # the panels start below the legend's rows (read by _finish)
        fig._rgp_top_inches = 0.4 + 0.22 * math.ceil(len(handles) / ncol)
    if note:
        fig.text(0.5, 0.005, note, ha="center", va="bottom", fontsize="x-small")


def _suptitle(fig, text: str) -> None:  # noqa: ANN001
    fig.suptitle(text, fontsize="medium", y=0.995)


def _finish(fig, path: Path) -> Path:  # noqa: ANN001
    """Lay out below the title and legend (their rows) and above the note (0.4 in)."""
    h = fig.get_size_inches()[1]
    top = max(0.6, getattr(fig, "_rgp_top_inches", 0.6))
    fig.tight_layout(rect=(0, 0.4 / h, 1, 1 - top / h))
    fig.set_dpi(90)
    return _save_png(fig, path)


def _smooth(y: np.ndarray, w: int) -> np.ndarray:
    """Centred moving mean over ``w`` steps, ignoring NaN (NaN stays NaN)."""
    if w <= 1:
        return y
    ok = np.isfinite(y)
    kernel = np.ones(w)
    num = np.convolve(np.where(ok, y, 0.0), kernel, mode="same")
    den = np.convolve(ok.astype(float), kernel, mode="same")
    with np.errstate(all="ignore"):
        out = num / den
    out[~ok] = np.nan
    return out


def _save_png(fig_or_array, path: Path) -> Path:  # noqa: ANN001
    """Save a figure or RGB array as a 128-colour PNG (a third of the bytes).

    The palette is median-cut over the image: with up to 20 preset colours and
    their anti-aliased edges, 128 entries keep every line's hue (64 merged the
    greens and purples of ``tab20`` into greys); the committed docs stay small.
    """
    from PIL import Image

    if isinstance(fig_or_array, np.ndarray):
        img = Image.fromarray(fig_or_array[..., :3])
    else:
        fig_or_array.canvas.draw()
        img = Image.fromarray(np.asarray(fig_or_array.canvas.buffer_rgba())[..., :3])
    img.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(
        path, optimize=True
    )
    return path


def _log_floor(ax, values: list[np.ndarray]) -> None:  # noqa: ANN001
    """Keep exact zeros (a point forecast crossing the truth) from the log axis."""
    v = np.concatenate([a[np.isfinite(a) & (a > 0)] for a in values] or [[]])
    if v.size:
        ax.set_ylim(bottom=max(float(v.min()), float(np.percentile(v, 2)) / 3))


def write_plots(ds, folder: Path, summaries: dict | None = None) -> list[Path]:  # noqa: ANN001
    """The suite's PNGs: ELBO traces, MSE/CRPS vs horizon, reliability, forecasts.

    Args:
        ds: a ``results.nc`` Dataset.
        folder: where the PNGs go.
        summaries: from :func:`load_summaries`; adds the prediction bands of each
            dataset and, for mocap data, one frame strip per preset.

    Every figure names the suite, says what is averaged and carries its own
    legend, so it reads without the page around it.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    suite = str(ds.attrs.get("suite", "suite"))
    datasets = [str(d) for d in ds["dataset"].values]
    presets = [str(p) for p in ds["preset"].values]
    ok = ds["status"].values == "ok"
    n = len(datasets)
    rows, cols = _grid(n)
    paths = []

    def _mean(var: str) -> np.ndarray:
        v = np.where(ok[..., None], ds[var].values, np.nan)
        with np.errstate(all="ignore"):
            return np.nanmean(v, axis=2)

    def _n_seeds(pi: int, di: int) -> int:
        return int(ok[pi, di].sum())

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        # ---- ELBO traces (the first steps are clipped so convergence shows)
        fig, axes = plt.subplots(
            rows, cols, figsize=(4 * cols, 3 * rows + 0.9), squeeze=False
        )
        tr = _mean("elbo_trace")
        drawn: set[int] = set()
        for k in range(rows * cols):
            ax = axes.flat[k]
            if k >= n:
                ax.set_visible(False)
                continue
            di, d = k, datasets[k]
            tails = []
            for pi in range(len(presets)):
                y = tr[pi, di]
                fin = np.isfinite(y)
                if fin.sum() == 1:  # closed form: its evidence, no training
                    closed = {**preset_style(pi, len(presets)), "linestyle": "--"}
                    ax.axhline(y[fin][0], lw=1, **closed)
                    tails.append(y[fin])
                    drawn.add(pi)
                elif fin.any():
                    y = y[: np.flatnonzero(fin)[-1] + 1]
                    ax.plot(y, lw=1, **preset_style(pi, len(presets)))
                    tails.append(y[len(y) // 5 :])
                    drawn.add(pi)
            if tails:
                t = np.concatenate(tails)
                lo, hi = float(np.nanpercentile(t, 5)), float(np.nanmax(t))
                pad = 0.1 * (hi - lo) or 0.1 * max(abs(hi), 1.0)
                ax.set_ylim(lo - pad, hi + pad)
            else:
                ax.text(0.5, 0.5, "no SVI preset", ha="center", transform=ax.transAxes)
            ax.set(title=d, xlabel="SVI step (logged)", ylabel="ELBO / observation")
        _suptitle(fig, f"suite {suite}: ELBO per observation during training")
        _figure_legend(
            fig,
            presets,
            drawn,
            "mean over seeds; y axis: the 5th percentile to the maximum over the "
            "last 80 % of steps; dashed: "
            "a closed-form model's log evidence per observation (no training)",
        )
        paths.append(_finish(fig, folder / "elbo.png"))
        plt.close(fig)

        # ---- MSE and CRPS against horizon (log scale: baselines differ by decades)
        fig, axes = plt.subplots(
            2 * rows, cols, figsize=(4 * cols, 5.4 * rows + 0.9), squeeze=False
        )
        drawn = set()
        h = ds["horizon"].values
        for r, var in enumerate(("mse_per_step", "crps_per_step")):
            m = _mean(var)
            label = var.replace("_per_step", "").upper()
            for k in range(rows * cols):
                ax = axes[2 * (k // cols) + r, k % cols]
                if k >= n:
                    ax.set_visible(False)
                    continue
                fin = np.isfinite(m[:, k])
                h_k = int(np.flatnonzero(fin.any(axis=0))[-1]) + 1 if fin.any() else 0
                w = h_k // 40 if h_k > 100 else 1
                lines = [_smooth(m[pi, k], w) for pi in range(len(presets))]
                for pi, y in enumerate(lines):
                    if np.isfinite(y).any():
                        ax.plot(h, y, lw=1, **preset_style(pi, len(presets)))
                        drawn.add(pi)
                ax.set_yscale("log")
                _log_floor(ax, lines)
                ax.set(
                    title=f"{datasets[k]}: {label}"
                    + (f" ({w}-step mean)" if w > 1 else ""),
                    xlabel="steps after the seed window",
                    ylabel=f"{label} (normalised units)",
                )
        _suptitle(fig, f"suite {suite}: forecast error against horizon")
        _figure_legend(
            fig,
            presets,
            drawn,
            "mean over test sequences and seeds; units normalised with the "
            "training statistics; log scale; horizons over 100 steps smoothed by "
            "a moving mean of 1/40 of the horizon",
        )
        paths.append(_finish(fig, folder / "horizon.png"))
        plt.close(fig)

        # ---- reliability: observed vs nominal coverage of central intervals
        fig, axes = plt.subplots(
            rows, cols, figsize=(3.6 * cols, 3.9 * rows + 0.9), squeeze=False
        )
        cov = _mean("coverage")
        lv = ds["level"].values
        drawn = set()
        for k in range(rows * cols):
            ax = axes.flat[k]
            if k >= n:
                ax.set_visible(False)
                continue
            ax.plot([0, 1], [0, 1], color="grey", lw=0.8, ls="--")
            for pi in range(len(presets)):
                if np.isfinite(cov[pi, k]).any():
                    ax.plot(lv, cov[pi, k], marker="o", lw=1,
                            **preset_style(pi, len(presets)))
                    drawn.add(pi)
            ax.set(
                title=datasets[k],
                xlabel="nominal coverage",
                ylabel="observed coverage",
                xlim=(0, 1.02),
                ylim=(0, 1.02),
            )
        _suptitle(fig, f"suite {suite}: reliability of the central intervals")
        _figure_legend(
            fig,
            presets,
            drawn,
            "dashed: perfect calibration; above it = under-confident; "
            "point forecasts have no intervals",
        )
        paths.append(_finish(fig, folder / "reliability.png"))
        plt.close(fig)

        if has_calibration(ds):
            paths.append(_calibration_plot(ds, folder))

    for item in forecast_images(ds, summaries or {}):
        if item.file:
            paths.append(_draw_forecast(item, folder, summaries or {}))
    return paths


def _seed_mean(ds, var: str) -> np.ndarray:  # noqa: ANN001
    """``var`` averaged over the ok seeds: ``(preset, dataset, …)``."""
    v = ds[var].values
    ok = (ds["status"].values == "ok").reshape(ds["status"].shape + (1,) * (v.ndim - 3))
    with np.errstate(all="ignore"):
        return np.nanmean(np.where(ok, v, np.nan), axis=2)


def _calibration_plot(ds, folder: Path) -> Path:  # noqa: ANN001
    """``calibration.png``: raw (solid) and recalibrated (dashed) forecasts.

    Per dataset, the reliability diagram with the single factor and, below it,
    the 90 % coverage against horizon with the per-step factor; calibrated
    presets only.
    """
    import matplotlib.pyplot as plt

    suite = str(ds.attrs.get("suite", "suite"))
    datasets = [str(d) for d in ds["dataset"].values]
    presets = [str(p) for p in ds["preset"].values]
    show = [k for k in range(len(datasets)) if has_calibration(ds, k)]
    cols = max(1, min(len(show), 4))
    rows = math.ceil(len(show) / cols)
    # at least 10 inches wide: the title and the note must fit over one panel
    fig, axes = plt.subplots(2 * rows, cols, figsize=(max(4 * cols, 10), 7.4 * rows
                                                      + 1.2), squeeze=False)
    lv = ds["level"].values
    li = int(np.argmin(np.abs(lv - 0.9)))
    raw, cal = _seed_mean(ds, "coverage"), _seed_mean(ds, "coverage_cal")
    step_raw = _seed_mean(ds, "coverage_per_step")[..., li]
    step_cal = _seed_mean(ds, "coverage_cal_h_per_step")[..., li]
    h = ds["horizon"].values
    drawn: set[int] = set()
    for j in range(rows * cols):
        r, c = 2 * (j // cols), j % cols
        top, bottom = axes[r, c], axes[r + 1, c]
        if j >= len(show):
            top.set_visible(False)
            bottom.set_visible(False)
            continue
        k = show[j]
        top.plot([0, 1], [0, 1], color="grey", lw=0.8)
        bottom.axhline(lv[li], color="grey", lw=0.8)
        for pi in range(len(presets)):
            if not np.isfinite(cal[pi, k]).any():
                continue
            st = preset_style(pi, len(presets))
            top.plot(lv, raw[pi, k], marker="o", lw=1, **st)
            top.plot(lv, cal[pi, k], marker="s", lw=1, **{**st, "linestyle": "--"})
            # a single test sequence gives 0/1 per step: a moving mean of 1/15 of
            # the horizon shows the trend
            w = max(1, int(np.isfinite(step_raw[pi, k]).sum()) // 15)
            bottom.plot(h, _smooth(step_raw[pi, k], w), lw=1, **st)
            bottom.plot(h, _smooth(step_cal[pi, k], w), lw=1,
                        **{**st, "linestyle": "--"})
            drawn.add(pi)
        top.set(title=f"{datasets[k]}: reliability", xlabel="nominal coverage",
                ylabel="observed coverage", xlim=(0, 1.02), ylim=(0, 1.02))
        bottom.set(title=f"{datasets[k]}: {round(100 * lv[li])} % coverage by step",
                   xlabel="steps after the seed window", ylabel="observed coverage",
                   ylim=(0, 1.02))
    _suptitle(fig, f"suite {suite}: calibration on the test sequences, raw and "
                   "recalibrated")
    _figure_legend(
        fig, presets, drawn,
        "solid: raw forecasts; dashed: spread rescaled by the factors fitted on "
        "training data\n(top: one factor s; bottom: a factor per step, moving mean "
        "over 1/15 of the horizon); grey: nominal; mean over test sequences and seeds",
    )
    path = _finish(fig, folder / "calibration.png")
    plt.close(fig)
    return path


@dataclass(frozen=True)
class ForecastImage:
    """One forecast PNG of a results page.

    Attributes:
        dataset: the dataset.
        kind: ``"bands"`` (every preset, a few channels), ``"strip"`` (one
            preset, mocap frame strip) or ``"no_strip"`` (a note instead: the
            forecast's joints span more than :data:`MAX_BODY_RATIO` times the
            height range of the recorded ones, or are not finite).
        presets: the presets drawn, in table order.
        file: file name inside the suite's image folder (``""``: no image).
        alt: the image's alt text (for ``"no_strip"``, the note).
    """

    dataset: str
    kind: str
    presets: tuple[str, ...]
    file: str
    alt: str


def load_summaries(root: str | Path, ds) -> dict[tuple[str, str], object]:  # noqa: ANN001
    """Per (preset, dataset): the forecast summary of seed 0, when it finished ok.

    Args:
        root: the results folder (its ``summaries/`` subfolder is read).
        ds: its ``results.nc`` Dataset (only ``ok`` tasks are used).

    Raises:
        ResultsCorruptError: a summary does not open.
    """
    from rgp_zoo.bench.store import task_file_stem
    from rgp_zoo.bench.summary import read_summary

    folder = Path(root) / "summaries"
    out: dict[tuple[str, str], object] = {}
    if not folder.is_dir():
        return out
    status = ds["status"].values
    for pi, p in enumerate(ds["preset"].values):
        for di, d in enumerate(ds["dataset"].values):
            f = folder / f"{task_file_stem(str(p), str(d), 0)}.nc"
            if status[pi, di, 0] == "ok" and f.is_file():
                try:
                    out[str(p), str(d)] = read_summary(f)
                except Exception as exc:  # noqa: BLE001 - any reader failure
                    raise ResultsCorruptError(
                        f"{f}: truncated or not a netCDF file "
                        f"({type(exc).__name__}: {exc})"
                    ) from None
    return out


def forecast_images(ds, summaries: dict) -> list[ForecastImage]:  # noqa: ANN001
    """The forecast PNGs a page shows (a pure function of results + summaries)."""
    out = []
    presets = [str(p) for p in ds["preset"].values]
    for d in (str(x) for x in ds["dataset"].values):
        have = tuple(p for p in presets if (p, d) in summaries)
        if not have:
            continue
        first = summaries[have[0], d]
        chans = [str(first["channel"].values[i]) for i in first["band_channel"].values]
        out.append(
            ForecastImage(
                d,
                "bands",
                have,
                f"bands_{d}.png",
                f"{d}: truth, predictive mean and ±2σ band of channels "
                f"{', '.join(chans)} on test sequence {first.attrs['sequence']}, "
                "one row per preset",
            )
        )
        for p in have:
            sm = summaries[p, d]
            if not sm.attrs.get("skeleton_asf"):
                continue
            ratio = _body_size_ratio(sm)
            if ratio <= MAX_BODY_RATIO:
                out.append(
                    ForecastImage(
                        d,
                        "strip",
                        (p,),
                        f"strip_{d}__{p}.png",
                        f"{d}: frames of test sequence {sm.attrs['sequence']} "
                        f"after the seed window, truth above, {p}'s mean "
                        "forecast below",
                    )
                )
            else:
                size = f"{ratio:.3g}×" if math.isfinite(ratio) else "non-finite"
                out.append(
                    ForecastImage(
                        d,
                        "no_strip",
                        (p,),
                        "",
                        f"No frame strip for `{p}`: its mean forecast's joints "
                        f"span {size} the height range of the recording's, so "
                        "the figures would not be legible.",
                    )
                )
    return out


#: a forecast spanning more than this many times the recorded height gets no strip
MAX_BODY_RATIO = 3.0


def _body_size_ratio(sm) -> float:  # noqa: ANN001
    """Height range of the forecast's joints over that of the recording.

    Bone lengths are fixed, so only the root (its height, its tilt) can blow a
    forecast up; the strip's axes fit both rows on one ground plane, so a root
    that sinks or flies away would shrink the recorded figures out of sight.
    """
    from rgp_zoo.data.mocap.asf import parse_asf

    skel = parse_asf(str(sm.attrs["skeleton_asf"]), source="summary")
    L = int(sm.attrs.get("seed_length", 0))

    def size(values: np.ndarray) -> float:
        with np.errstate(all="ignore"):
            z = skel.forward_kinematics(values.astype(float)[L:])[..., 1]  # Y up
            return float(np.max(z) - np.min(z))

    pred = sm["mean"].values
    if not np.all(np.isfinite(pred)):
        return math.inf
    ratio = size(pred) / max(size(sm["truth"].values), 1e-12)
    return ratio if math.isfinite(ratio) else math.inf


def _draw_forecast(item: ForecastImage, folder: Path, summaries: dict) -> Path:
    """Render one :class:`ForecastImage` to ``folder/item.file``."""
    path = folder / item.file
    if item.kind == "strip":
        return _draw_strip(summaries[item.presets[0], item.dataset], path)
    blocks = [
        _bands_block(summaries[p, item.dataset], legend=i == 0)
        for i, p in enumerate(item.presets)
    ]
    width = max(b.shape[1] for b in blocks)
    canvas = np.full((sum(b.shape[0] for b in blocks), width, 3), 255, np.uint8)
    y = 0
    for b in blocks:
        canvas[y : y + b.shape[0], : b.shape[1]] = b[..., :3]
        y += b.shape[0]
    return _save_png(canvas, path)


def _bands_block(sm, *, legend: bool) -> np.ndarray:  # noqa: ANN001
    """One preset's bands (``plot_prediction_bands``) as an RGB array.

    Args:
        sm: the preset's forecast summary.
        legend: put the legend (shared by every block of the image) on top.
    """
    from rgp_zoo.viz.bands import plot_prediction_bands

    band = [int(i) for i in sm["band_channel"].values]
    names = [str(sm["channel"].values[i]) for i in band]
    truth = sm["truth"].values[:, band].astype(float)
    mean = sm["mean"].values[:, band].astype(float)
    std = sm["std"].values.astype(float)
    rate = float(sm.attrs.get("frame_rate") or 0.0) or None
    L = int(sm.attrs.get("seed_length", 0))
    fig = plot_prediction_bands(
        truth, mean, std, channels=range(len(band)), names=names, frame_rate=rate
    )
    q = sm["quantiles"]
    t = np.arange(truth.shape[0]) / (rate or 1.0)
    for k, ax in enumerate(fig.axes):
        if ax.get_legend() is not None:
            ax.get_legend().remove()
        for lvl in (0.05, 0.95):
            ax.plot(
                t,
                q.sel(quantile=lvl, method="nearest").values[:, k],
                color="tab:blue",
                lw=0.6,
                ls=":",
                label="5 % and 95 % quantiles of the paths" if lvl == 0.05 else None,
            )
        if L:
            ax.axvspan(
                t[0],
                t[min(L, len(t)) - 1],
                color="0.88",
                zorder=0,
                label=f"seed window ({L} true frames)",
            )
    a = sm.attrs
    what = (
        "point forecast"
        if int(a.get("deterministic", 0))
        else f"{a.get('num_paths', '?')} sample paths"
    )
    w, h = fig.get_size_inches()
    top = 0.4 if legend else 0.2  # inches for the title (and legend)
    w = max(w, 10.0)  # one or two channels: wide panels, room for the title
    fig.set_size_inches(w, h + top)
    fig.suptitle(
        f"{a.get('preset')} on {a.get('dataset')}: test sequence "
        f"{a.get('sequence')}, seed {a.get('seed')}, {what} (original units)",
        fontsize=9,
        y=1 - 0.05 / (h + top),
        va="top",
    )
    if legend:
        handles, labels = fig.axes[0].get_legend_handles_labels()
        fig.legend(
            handles,
            labels,
            loc="upper center",
            bbox_to_anchor=(0.5, 1 - 0.2 / (h + top)),
            ncol=min(len(handles), 5),
            fontsize=7,
            frameon=False,
        )
    fig.tight_layout(rect=(0, 0, 1, 1 - top / (h + top)))
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba()).copy()


def _draw_strip(sm, path: Path) -> Path:  # noqa: ANN001
    """Frame strip of one preset's mean forecast on a mocap sequence.

    ``frame_strip`` draws the panels (truth above, prediction below); a header
    with what is shown is stacked on top, so the PNG reads on its own.
    """
    from PIL import Image

    from rgp_zoo.data.mocap.asf import parse_asf
    from rgp_zoo.viz.skeleton import frame_strip

    skel = parse_asf(str(sm.attrs["skeleton_asf"]), source="summary")
    L = int(sm.attrs.get("seed_length", 0))
    # summaries are in original units (ASF lengths, degrees): what FK expects
    truth = skel.forward_kinematics(sm["truth"].values.astype(float))[L:]
    pred = skel.forward_kinematics(sm["mean"].values.astype(float))[L:]
    rate = float(sm.attrs.get("frame_rate") or 0.0) or None
    a = sm.attrs
    frame_strip(
        path,
        skel,
        truth,
        pred,
        n_frames=8,
        frame_rate=rate,
        labels=("truth", str(a.get("preset"))),
    )
    what = (
        "point forecast"
        if int(a.get("deterministic", 0))
        else f"mean of {a.get('num_paths')} sample paths"
    )
    strip = np.asarray(Image.open(path).convert("RGB"))
    header = _text_image(
        [
            f"{a.get('preset')} on {a.get('dataset')}: test sequence "
            f"{a.get('sequence')}, seed {a.get('seed')}",
            f"top: the recorded motion; bottom: the forecast ({what}); frames "
            f"after the {L}-frame seed window, time from the first forecast frame",
        ],
        width=strip.shape[1],
    )
    return _save_png(np.concatenate([header, strip], axis=0), path)


def _text_image(lines: list[str], width: int) -> np.ndarray:
    """A white RGB band ``width`` pixels wide with centred lines of text."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    dpi = 100
    fig = Figure(figsize=(width / dpi, 0.22 * len(lines) + 0.12), dpi=dpi)
    FigureCanvasAgg(fig)
    for k, line in enumerate(lines):
        fig.text(
            0.5,
            1 - (k + 0.75) / (len(lines) + 0.5),
            line,
            ha="center",
            va="center",
            fontsize=10 if k == 0 else 8,
        )
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3]
    return img[:, :width].copy()


@dataclass
class CheckResult:
    """What ``report`` wrote, or (``--check``) which pages drifted."""

    written: list[Path] = field(default_factory=list)
    drifted: list[tuple[Path, str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No drift."""
        return not self.drifted


GENERATED = "<!-- generated by `python -m rgp_zoo.bench report`"
#: suites listed first on the index, in this order; any others follow by name
SUITE_ORDER = ("quick", "ci", "sysid", "thesis", "full")
_IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+)\)")


def _page_description(text: str) -> str:
    """The first paragraph under a generated page's title (its suite description)."""
    lines = text.splitlines()
    for k, line in enumerate(lines):
        if line.startswith("# "):
            for rest in lines[k + 1 :]:
                if rest.strip():
                    return "" if rest.startswith(("Cells are", "#")) else rest.strip()
    return ""


def render_index(pages: dict[str, str]) -> str:
    """``index.md`` of the results section: a table and a toctree of every page.

    Args:
        pages: suite name → the text of its generated page.
    """
    names = sorted(
        pages,
        key=lambda n: (
            SUITE_ORDER.index(n) if n in SUITE_ORDER else len(SUITE_ORDER),
            n,
        ),
    )
    out = [
        f"{GENERATED} from the suite pages beside it; do not edit by hand -->",
        "",
        "# Results",
        "",
        "Pages in this section are generated by `python -m rgp_zoo.bench report` "
        "from committed benchmark results (`benchmarks/results/<suite>/`: "
        "`results.nc`, the task records and small forecast summaries); they are "
        "never edited by hand and the docs build never trains a model. Each table "
        "carries a provenance line with the command, commit, date and machine that "
        "produced it, and the test suite runs `report --check` on every committed "
        "results folder, so a page that differs from its results fails CI.",
        "",
    ]
    if names:
        out += ["| suite | what it runs |", "|---|---|"]
        out += [f"| [{n}]({n}.md) | {_page_description(pages[n])} |" for n in names]
        out += ["", "```{toctree}", ":maxdepth: 1", ":hidden:", "", *names, "```"]
    else:
        out.append("No results have been committed yet.")
    return "\n".join(out).rstrip() + "\n"


def _generated_pages(docs: Path) -> dict[str, str]:
    """Suite pages already in ``docs`` (written by ``report``; index excluded)."""
    out = {}
    for f in sorted(docs.glob("*.md")) if docs.is_dir() else []:
        if f.name == "index.md":
            continue
        text = f.read_text(encoding="utf-8")
        if text.startswith(GENERATED):
            out[f.stem] = text
    return out


def _drift(page: Path, old: str, new: str, source: str) -> tuple[Path, str]:
    diff = "".join(
        difflib.unified_diff(
            old.splitlines(True),
            new.splitlines(True),
            fromfile=f"{page} (committed)",
            tofile=f"{page} (from {source})",
            n=1,
        )
    )
    return page, diff or f"{page} is missing"


def report(
    dirs: list[str | Path], docs: str | Path, *, check: bool = False, plots: bool = True
) -> CheckResult:
    """Write (or check) ``docs/<suite>.md``, its plots, and ``docs/index.md``.

    Each results folder gives one page (tables, and under each table the
    forecast plots drawn from the folder's committed summaries) and a folder of
    PNGs; PNGs no longer referenced are removed. ``index.md`` lists every
    generated page in ``docs`` (so a new suite appears by itself).

    With ``check``, nothing is written: a page or index that differs from what
    the results produce, or an image the page references but ``docs`` lacks,
    is reported as drift (PNG bytes depend on the matplotlib build, so their
    content is not compared). With ``check`` and not ``plots``, only the
    Markdown is compared: a page that references images against the page with
    its plots, any other against the page without; images are not looked for.

    Raises:
        ResultsCorruptError: a results file, task record or summary of a folder
            is truncated, unreadable or differs from its recorded hash.
    """
    docs = Path(docs)
    result = CheckResult()
    pages = _generated_pages(docs)
    for d in dirs:
        ds = read_results(d)
        if Path(d).is_dir():
            verify_folder(d)
        suite = str(ds.attrs.get("suite", Path(d).name))
        page = docs / f"{suite}.md"
        old = page.read_text(encoding="utf-8") if page.is_file() else ""
        # --check --no-plots: the Markdown as the committed page was written
        images = plots or (check and bool(_IMAGE.search(old)))
        summaries = load_summaries(d, ds) if images else {}
        text = render_markdown(
            ds, images=suite if images else None, summaries=summaries
        )
        pages[suite] = text
        if check:
            if old != text:
                result.drifted.append(_drift(page, old, text, str(d)))
            for ref in _IMAGE.findall(text) if plots else []:
                if not (docs / ref).is_file():
                    result.drifted.append(
                        (page, f"{page} shows {ref}, which is not in {docs}")
                    )
            continue
        page.parent.mkdir(parents=True, exist_ok=True)
        page.write_text(text, encoding="utf-8")
        result.written.append(page)
        if plots:
            pngs = write_plots(ds, docs / suite, summaries)
            for stale in set((docs / suite).glob("*.png")) - set(pngs):
                stale.unlink()
            result.written += pngs
    index = docs / "index.md"
    text = render_index(pages)
    if check:
        old = index.read_text(encoding="utf-8") if index.is_file() else ""
        if old != text:
            result.drifted.append(_drift(index, old, text, "the suite pages"))
    else:
        index.write_text(text, encoding="utf-8")
        result.written.append(index)
    return result
