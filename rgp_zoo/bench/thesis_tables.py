"""The reference thesis's result tables, rebuilt from ``results.nc`` (Wang 2018).

Rendered into a suite's page by :func:`rgp_zoo.bench.markdown.render_markdown` when
some preset of the suite carries ``[thesis]`` numbers on ``cmu_walk``,
``cmu_run`` or ``cmu_walk_run``:

* **Table 4.1** — rows: the variants of :data:`TABLE_4_1` in the suite (then any
  other preset with thesis numbers on those datasets), then the baselines of
  :data:`BASELINES`; columns: walk test sequences 1–4 and run test sequences
  1–4. Each cell is the mean ± standard error over the ok seeds of
  ``mse_thesis_seq`` (the thesis convention) with the thesis's value in
  brackets. A preset run on ``cmu_walk_run`` fills both halves from its test
  sequences, split by their class (``sequence_label``: walk first, then run, as
  the dataset's ``meta["test_classes"]``); its thesis vector is ordered the same
  way (walk 1–4, run 1–4). Other presets take walk from ``cmu_walk`` and run
  from ``cmu_run``.
* **Table 4.2** — latent V1 and V3 by hidden dimension (:data:`TABLE_4_2`), the
  thesis values from the preset's ``[thesis.table_4_2]`` where the thesis's two
  tables disagree, else from ``[thesis]``.
* **Beyond the thesis** — per variant and dataset: honest MSE (training
  statistics, seed frames excluded), NLPD, CRPS, 90 % coverage and foot skate of
  the mean forecast (cm/s), with the recorded test frames' foot skate as the
  reference row.

A cell with no finished seed is "—" followed by the reason (not in the suite, not
run yet, skipped, failed, diverged), never a number. Everything is a pure
function of ``results.nc`` (``report --check`` re-renders it).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from rgp_zoo.bench.cells import (
    attr_json,
    cell,
    fmt,
    provenance_line,
    sequence_stats,
    summarise,
)
from rgp_zoo.bench.spec import column

__all__ = ["BASELINES", "TABLE_4_1", "TABLE_4_2", "thesis_sections"]

WALK, RUN, MIXED = "cmu_walk", "cmu_run", "cmu_walk_run"
#: the datasets of the thesis's tables, and the class each block reads
BLOCKS = (("walk", WALK), ("run", RUN))
#: test sequences per block (thesis: 4 walk, 4 run)
PER_BLOCK = 4
#: Table 4.1's variants, in the thesis's order
TABLE_4_1 = (
    "fo_v1",
    "fo_v2",
    "fo_v3",
    "fo_v4",
    "latent_v1",
    "latent_v2",
    "latent_v3",
)
#: Table 4.2: family → presets for hidden dimensions 1, 2, 3
TABLE_4_2 = (
    ("latent V1", ("latent_v1", "latent_v1_hd2", "latent_v1_hd3")),
    ("latent V3", ("latent_v3", "latent_v3_hd2", "latent_v3_hd3")),
)
#: baseline rows after the variants (no thesis numbers)
BASELINES = ("zero_velocity", "linear_ar_mocap", "gru_mocap")
_HD_ONLY = {p for _, ps in TABLE_4_2 for p in ps[1:]}
_RUN_NOTE = (
    "Run columns are not like-for-like with the thesis: the shared "
    "`cmu35WalkJog.mat` holds the jog sequences at every 4th frame (30 Hz, about "
    "40 frames, half of them seed), the thesis used every 2nd (60 Hz). For scale, "
    "under the thesis convention predicting the normalised zero (each test "
    "sequence's own mean) scores 0.700 0.708 0.683 0.694 on walk 1–4 and 0.485 "
    "0.440 0.460 0.451 on the 30 Hz run sequences."
)


def _names(ds, coord: str) -> list[str]:  # noqa: ANN001
    return [str(x) for x in ds[coord].values]


def _status_reason(ds, pi: int, di: int | None) -> str:  # noqa: ANN001
    """Why a (preset, dataset) has no finished seed."""
    if di is None:
        return "not in suite"
    sts = [str(s) for s in ds["status"].values[pi, di]]
    for bad in ("diverged", "failed"):
        if bad in sts:
            return bad
    if all(s == "skipped" for s in sts):
        return "skipped"
    if all(s == "missing" for s in sts):
        return "not run yet"
    return "no value"


def _ran(ds, pi: int, di: int) -> bool:  # noqa: ANN001
    return bool(np.any(ds["status"].values[pi, di] != "missing"))


def _source(ds, preset: str, thesis: dict) -> str:  # noqa: ANN001
    """``"mixed"`` when the preset's Table 4.1 cells come from ``cmu_walk_run``."""
    if MIXED in thesis:
        return "mixed"
    if WALK in thesis or RUN in thesis:
        return "separate"
    datasets, pi = _names(ds, "dataset"), _names(ds, "preset").index(preset)
    if any(d in datasets and _ran(ds, pi, datasets.index(d)) for d in (WALK, RUN)):
        return "separate"
    if MIXED in datasets and _ran(ds, pi, datasets.index(MIXED)):
        return "mixed"
    return "separate"


def _block_cells(ds, preset: str, thesis: dict, block: str, var: str) -> list[str]:  # noqa: ANN001
    """The four cells of one block (walk or run) of one row."""
    datasets = _names(ds, "dataset")
    pi = _names(ds, "preset").index(preset)
    k = [b for b, _ in BLOCKS].index(block)
    if _source(ds, preset, thesis) == "mixed":
        d, ref = MIXED, list(thesis.get(MIXED, ()))[k * PER_BLOCK : (k + 1) * PER_BLOCK]
    else:
        d = dict(BLOCKS)[block]
        ref = list(thesis.get(d, ()))
    di = datasets.index(d) if d in datasets else None
    seqs: list[int] = []
    if di is not None and "sequence_name" in ds:
        names = ds["sequence_name"].values[di]
        if d == MIXED:
            labels = ds["sequence_label"].values[di] if "sequence_label" in ds else []
            seqs = [q for q, lab in enumerate(labels) if str(lab) == block]
        else:
            seqs = [q for q, n in enumerate(names) if str(n)]
    n_row = (
        int(np.sum(np.isin(ds["status"].values[pi, di], ["ok", "failed", "diverged"])))
        if di is not None
        else 0
    )
    out = []
    for j in range(PER_BLOCK):
        m, se, n = (
            sequence_stats(ds, var, pi, di, seqs[j])
            if di is not None and j < len(seqs)
            else (math.nan, math.nan, 0)
        )
        text = cell(m, se, n, n_row)
        if text == "—":
            reason = _status_reason(ds, pi, di)
            if reason == "no value" and d == MIXED and not seqs:
                reason = "no class labels in results.nc"
            text = f"— {reason}"
        if j < len(ref):
            text += f" ({ref[j]:.3f})"
        out.append(text)
    return out


def _header(first: str) -> list[str]:
    cols = [f"{b} {j + 1}" for b, _ in BLOCKS for j in range(PER_BLOCK)]
    return [
        f"| {first} | " + " | ".join(cols) + " |",
        "|---|" + "---:|" * len(cols),
    ]


def _rows_4_1(ds, thesis_all: dict) -> tuple[list[str], list[str]]:  # noqa: ANN001
    """(variant rows, baseline rows) of Table 4.1 present in the suite."""
    presets = _names(ds, "preset")
    variants = [p for p in TABLE_4_1 if p in presets]
    variants += [
        p
        for p in presets
        if p not in variants
        and p not in _HD_ONLY
        and any(d in thesis_all.get(p, {}) for d in (WALK, RUN, MIXED))
    ]
    baselines = [p for p in BASELINES if p in presets and p not in variants]
    return variants, baselines


def _table_4_1(ds, thesis_all: dict) -> list[str]:  # noqa: ANN001
    variants, baselines = _rows_4_1(ds, thesis_all)
    lines = [
        "### Table 4.1: MSE per test sequence (thesis convention)",
        "",
        provenance_line(ds),
        "",
        "Each cell: mean ± standard error over seeds (n shown when fewer than ran) "
        "of the MSE under the thesis's convention (each test sequence normalised "
        "by its own statistics, the 20 seed frames included), with the thesis's "
        "value in brackets. Presets run on `cmu_walk_run` fill both halves from "
        "its walk and run test sequences.",
        "",
        *_header("variant"),
    ]
    for p in [*variants, *baselines]:
        th = thesis_all.get(p, {})
        cells = [
            c for b, _ in BLOCKS for c in _block_cells(ds, p, th, b, "mse_thesis_seq")
        ]
        lines.append(f"| `{p}` | " + " | ".join(cells) + " |")
    return [*lines, "", _RUN_NOTE, ""]


def _table_4_2(ds, thesis_all: dict, tables: dict) -> list[str]:  # noqa: ANN001
    presets = _names(ds, "preset")
    families = [(f, ps) for f, ps in TABLE_4_2 if any(p in presets for p in ps)]
    if not families:
        return []
    lines = [
        "### Table 4.2: latent models by hidden dimension (thesis convention)",
        "",
        provenance_line(ds),
        "",
        "Cells as in Table 4.1; the thesis's values are those of its Table 4.2 "
        "(where they differ from its Table 4.1 for the same model, the preset's "
        "`[thesis.table_4_2]`).",
        "",
        *_header("model"),
    ]
    for family, ps in families:
        for hd, p in enumerate(ps, start=1):
            label = f"{family} HD{hd} (`{p}`)"
            if p not in presets:
                lines.append(
                    f"| {label} | " + " | ".join(["— not in suite"] * 8) + " |"
                )
                continue
            th = tables.get(p, {}).get("table_4_2") or thesis_all.get(p, {})
            cells = [
                c
                for b, _ in BLOCKS
                for c in _block_cells(ds, p, th, b, "mse_thesis_seq")
            ]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def _extras(ds, thesis_all: dict) -> list[str]:  # noqa: ANN001
    """Honest scores and foot skate per variant and dataset."""
    presets, datasets = _names(ds, "preset"), _names(ds, "dataset")
    variants, baselines = _rows_4_1(ds, thesis_all)
    rows = [*variants, *[p for _, ps in TABLE_4_2 for p in ps[1:] if p in presets]]
    rows += baselines
    levels = tuple(float(v) for v in ds["level"].values)
    cols = [column("mse"), column("nlpd"), column("crps")]
    if any(abs(lv - 0.9) < 1e-9 for lv in levels):
        cols.append(column("coverage_90", levels))
    cols.append(column("foot_skate"))
    stats = {c.name: summarise(ds, c) for c in cols if c.variable in ds}
    lines = [
        "### Beyond the thesis: honest scores and foot skate",
        "",
        provenance_line(ds),
        "",
        "Per variant and dataset, mean ± standard error over seeds: MSE, NLPD and "
        "CRPS per observation in units normalised with the *training* statistics, "
        "over the simulated frames only (no seed frames); coverage of the central "
        "90 % interval; foot skate of the mean forecast after the seed window "
        "(cm/s, original units; the recorded test frames' value is the reference, "
        "real capture is not skate-free).",
        "",
        "| variant | data | n | " + " | ".join(c.label for c in cols) + " |",
        "|---|---|---:|" + "---:|" * len(cols),
    ]
    for p in rows:
        pi = presets.index(p)
        src = _source(ds, p, thesis_all.get(p, {}))
        for d in [MIXED] if src == "mixed" else [WALK, RUN]:
            di = datasets.index(d) if d in datasets else None
            if di is None:
                continue
            n_row = int(np.sum(ds["status"].values[pi, di] == "ok"))
            cells = []
            for c in cols:
                if c.name not in stats:
                    cells.append("— not in results.nc")
                    continue
                mean, se, n = (a[pi, di] for a in stats[c.name])
                entry = cell(float(mean), float(se), int(n), n_row)
                if entry == "—":
                    entry = f"— {_status_reason(ds, pi, di)}"
                cells.append(entry)
            lines.append(f"| `{p}` | {d} | {n_row} | " + " | ".join(cells) + " |")
    if "foot_skate_truth" in ds:
        for d in (WALK, RUN, MIXED):
            if d not in datasets:
                continue
            di = datasets.index(d)
            v = np.where(
                ds["status"].values[:, di] == "ok",
                ds["foot_skate_truth"].values[:, di],
                np.nan,
            )
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                ref = float(np.nanmean(v)) if np.isfinite(v).any() else math.nan
            cells = [""] * (len(cols) - 1) + [fmt(ref)]
            lines.append(
                f"| recorded test frames | {d} | | " + " | ".join(cells) + " |"
            )
    return [*lines, ""]


def thesis_sections(ds) -> list[str]:  # noqa: ANN001
    """Markdown lines of the thesis tables, or ``[]`` when no preset has numbers.

    Args:
        ds: a ``results.nc`` Dataset (see :mod:`rgp_zoo.bench.store`).
    """
    thesis_all = attr_json(ds, "thesis", {})
    tables = attr_json(ds, "thesis_tables", {})
    if not any(d in v for v in thesis_all.values() for d in (WALK, RUN, MIXED)):
        return []
    return [
        "## Thesis tables",
        "",
        *_table_4_1(ds, thesis_all),
        *_table_4_2(ds, thesis_all, tables),
        *_extras(ds, thesis_all),
    ]
