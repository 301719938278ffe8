"""The tables of a results page beyond the main one, and the console table.

Calibration (raw beside recalibrated), motion plausibility, per-subject scores,
the thesis's per-sequence convention, failed tasks, per-dataset settings and
compute; each a list of Markdown lines (empty when the results hold nothing for
it), built from :mod:`rgp_zoo.bench.cells`.
"""

from __future__ import annotations

import json
import math
import re
import warnings

import numpy as np

from rgp_zoo.bench.cells import (
    PLAUSIBILITY_VARIABLES,
    attr_json,
    cell,
    fmt,
    frozen_rows,
    has_calibration,
    mean_se,
    result_levels,
    sequence_stats,
    suite_columns,
    table_rows,
)
from rgp_zoo.bench.spec import Column, column

__all__ = [
    "calibration_columns",
    "calibration_table",
    "compute_lines",
    "format_table_console",
    "override_lines",
    "plausibility_table",
    "problem_lines",
    "subject_table",
    "thesis_sequence_table",
]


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
    presets, keep, n_row, cells, bold = table_rows(ds, di, cols)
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
        row = [
            f"**{cells[i, j]}**" if bold[i, j] else cells[i, j]
            for j in range(len(cols))
        ]
        flag = "frozen" if i in frozen else ""
        out.append(f"| {presets[i]} | {n_row[i]} | " + " | ".join(row) + f" | {flag} |")
    return out


def calibration_columns(ds) -> list[Column]:  # noqa: ANN001
    """Raw beside calibrated scores, and the fitted spread factor.

    Coverage at 90 % (or the level nearest it), the calibration error, NLPD and
    CRPS.
    """
    lv = min(result_levels(ds), key=lambda x: abs(x - 0.9))
    pct = f"{round(100 * lv)} %"
    return [
        Column("coverage", f"cov. {pct} raw", "nominal", "coverage", lv),
        Column("coverage_cal", f"cov. {pct} cal.", "nominal", "coverage_cal", lv),
        Column(
            "coverage_cal_h", f"cov. {pct} cal./step", "nominal", "coverage_cal_h", lv
        ),
        Column("calibration_error", "cal. err. raw", "lower", "calibration_error"),
        Column(
            "calibration_error_cal", "cal. err. cal.", "lower", "calibration_error_cal"
        ),
        Column(
            "calibration_error_cal_h",
            "cal. err. cal./step",
            "lower",
            "calibration_error_cal_h",
        ),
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
    presets, keep, n_row, cells, bold = table_rows(ds, di, cols)
    keep = [i for i in keep if np.isfinite(ds["spread_factor"].values[i, di]).any()]
    if not keep:
        return []
    method = attr_json(ds, "calibration", {}) or {}
    how = ""
    if method.get("method") == "tail":
        how = (
            f" (method `tail`: refitted on the first {1 - method['fraction']:g} "
            f"of each training sequence, the last {method['fraction']:g} "
            "free-simulated)"
        )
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


def problem_lines(ds, di: int) -> list[str]:  # noqa: ANN001
    """Failed, diverged and skipped tasks of dataset ``di``, one bullet each."""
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


def thesis_sequence_table(ds, di: int) -> list[str]:  # noqa: ANN001
    """Per test sequence, the thesis-convention MSE beside the thesis's value."""
    thesis = attr_json(ds, "thesis", {})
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
            cells.append(cell(m, se, n, n) + r)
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
            m, c = mean_se(mse), mean_se(cov)
            cells += [cell(*m, len(mse), len(mse)), cell(*c, len(cov), len(cov))]
            if k == 0:
                ref = m[0]
            else:
                cells.append(fmt(m[0] / ref) if ref else "—")
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    return lines


def compute_lines(ds) -> list[str]:  # noqa: ANN001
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
        out.append(f"| {p} | {int(r.sum())} | {w:.1f} | {fmt(f)} |")
    return [*out, ""]


def _key_order(key: str) -> tuple[int, str]:
    """Output lags before control lags, then by name."""
    return ({"lag_y": 0, "lag_u": 1}.get(key, 2), key)


def override_lines(ds) -> list[str]:  # noqa: ANN001
    """The ``[config]`` fields the suite replaced per dataset (e.g. lags)."""
    out = []
    fewer = attr_json(ds, "preset_seeds", {})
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
    over = attr_json(ds, "config_overrides", {})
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


def format_table_console(ds) -> str:  # noqa: ANN001
    """A plain-text version of the tables (what ``run`` prints)."""
    cols = suite_columns(ds)
    lines = [
        f"suite {ds.attrs.get('suite', '?')} — mean ± s.e. over seeds; "
        "* = best per column"
    ]
    for d_i, d in enumerate(ds["dataset"].values):
        presets, keep, n_row, cells, bold = table_rows(ds, d_i, cols)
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
        for p in problem_lines(ds, d_i):
            lines.append("  " + p.replace("**", "").replace("`", ""))
    return "\n".join(lines)
