"""Summary plots of a results file: ELBO traces, error against horizon, reliability.

Each function takes a ``results.nc`` Dataset (dims preset, dataset, seed; the
``status`` variable marks the ok seeds averaged over) and writes one PNG that
names the suite, says what is averaged and carries its own legend, so it reads
without the page around it. Callers switch matplotlib to a non-interactive
backend and silence the all-NaN warnings of empty cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rgp_zoo.viz.figures import (
    figure_legend,
    finish,
    log_floor,
    panel_grid,
    preset_style,
    smooth,
    suptitle,
)

__all__ = [
    "plot_calibration",
    "plot_elbo",
    "plot_horizon",
    "plot_reliability",
    "seed_mean",
]


def _ok_mean(ds, var: str) -> np.ndarray:  # noqa: ANN001
    """``var`` ``(preset, dataset, seed, step)`` averaged over the ok seeds."""
    ok = ds["status"].values == "ok"
    v = np.where(ok[..., None], ds[var].values, np.nan)
    with np.errstate(all="ignore"):
        return np.nanmean(v, axis=2)


def _names(ds) -> tuple[str, list[str], list[str]]:  # noqa: ANN001
    """The suite's name, its datasets and its presets."""
    return (
        str(ds.attrs.get("suite", "suite")),
        [str(d) for d in ds["dataset"].values],
        [str(p) for p in ds["preset"].values],
    )


def plot_elbo(ds, path: Path) -> Path:  # noqa: ANN001
    """``elbo.png``: ELBO per observation during training, per dataset."""
    import matplotlib.pyplot as plt

    suite, datasets, presets = _names(ds)
    n = len(datasets)
    rows, cols = panel_grid(n)
    fig, axes = plt.subplots(
        rows, cols, figsize=(4 * cols, 3 * rows + 0.9), squeeze=False
    )
    tr = _ok_mean(ds, "elbo_trace")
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
    suptitle(fig, f"suite {suite}: ELBO per observation during training")
    figure_legend(
        fig,
        presets,
        drawn,
        "mean over seeds; y axis: the 5th percentile to the maximum over the "
        "last 80 % of steps; dashed: "
        "a closed-form model's log evidence per observation (no training)",
    )
    out = finish(fig, path)
    plt.close(fig)
    return out


def plot_horizon(ds, path: Path) -> Path:  # noqa: ANN001
    """``horizon.png``: MSE and CRPS against horizon (log scale), per dataset."""
    import matplotlib.pyplot as plt

    suite, datasets, presets = _names(ds)
    n = len(datasets)
    rows, cols = panel_grid(n)
    fig, axes = plt.subplots(
        2 * rows, cols, figsize=(4 * cols, 5.4 * rows + 0.9), squeeze=False
    )
    drawn = set()
    h = ds["horizon"].values
    for r, var in enumerate(("mse_per_step", "crps_per_step")):
        m = _ok_mean(ds, var)
        label = var.replace("_per_step", "").upper()
        for k in range(rows * cols):
            ax = axes[2 * (k // cols) + r, k % cols]
            if k >= n:
                ax.set_visible(False)
                continue
            fin = np.isfinite(m[:, k])
            h_k = int(np.flatnonzero(fin.any(axis=0))[-1]) + 1 if fin.any() else 0
            w = h_k // 40 if h_k > 100 else 1
            lines = [smooth(m[pi, k], w) for pi in range(len(presets))]
            for pi, y in enumerate(lines):
                if np.isfinite(y).any():
                    ax.plot(h, y, lw=1, **preset_style(pi, len(presets)))
                    drawn.add(pi)
            ax.set_yscale("log")
            log_floor(ax, lines)
            ax.set(
                title=f"{datasets[k]}: {label}"
                + (f" ({w}-step mean)" if w > 1 else ""),
                xlabel="steps after the seed window",
                ylabel=f"{label} (normalised units)",
            )
    suptitle(fig, f"suite {suite}: forecast error against horizon")
    figure_legend(
        fig,
        presets,
        drawn,
        "mean over test sequences and seeds; units normalised with the "
        "training statistics; log scale; horizons over 100 steps smoothed by "
        "a moving mean of 1/40 of the horizon",
    )
    out = finish(fig, path)
    plt.close(fig)
    return out


def plot_reliability(ds, path: Path) -> Path:  # noqa: ANN001
    """``reliability.png``: observed against nominal coverage, per dataset."""
    import matplotlib.pyplot as plt

    suite, datasets, presets = _names(ds)
    n = len(datasets)
    rows, cols = panel_grid(n)
    fig, axes = plt.subplots(
        rows, cols, figsize=(3.6 * cols, 3.9 * rows + 0.9), squeeze=False
    )
    cov = _ok_mean(ds, "coverage")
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
                ax.plot(
                    lv, cov[pi, k], marker="o", lw=1, **preset_style(pi, len(presets))
                )
                drawn.add(pi)
        ax.set(
            title=datasets[k],
            xlabel="nominal coverage",
            ylabel="observed coverage",
            xlim=(0, 1.02),
            ylim=(0, 1.02),
        )
    suptitle(fig, f"suite {suite}: reliability of the central intervals")
    figure_legend(
        fig,
        presets,
        drawn,
        "dashed: perfect calibration; above it = under-confident; "
        "point forecasts have no intervals",
    )
    out = finish(fig, path)
    plt.close(fig)
    return out


def seed_mean(ds, var: str) -> np.ndarray:  # noqa: ANN001
    """``var`` averaged over the ok seeds: ``(preset, dataset, …)``."""
    v = ds[var].values
    ok = (ds["status"].values == "ok").reshape(ds["status"].shape + (1,) * (v.ndim - 3))
    with np.errstate(all="ignore"):
        return np.nanmean(np.where(ok, v, np.nan), axis=2)


def plot_calibration(ds, path: Path, show: list[int]) -> Path:  # noqa: ANN001
    """``calibration.png``: raw (solid) and recalibrated (dashed) forecasts.

    Per dataset, the reliability diagram with the single factor and, below it,
    the 90 % coverage against horizon with the per-step factor; calibrated
    presets only.

    Args:
        ds: a ``results.nc`` Dataset with recalibrated scores.
        path: the PNG written.
        show: indices of the datasets drawn (those with recalibrated scores).
    """
    import matplotlib.pyplot as plt

    suite = str(ds.attrs.get("suite", "suite"))
    datasets = [str(d) for d in ds["dataset"].values]
    presets = [str(p) for p in ds["preset"].values]
    cols = max(1, min(len(show), 4))
    rows = math.ceil(len(show) / cols)
    # at least 10 inches wide: the title and the note must fit over one panel
    fig, axes = plt.subplots(
        2 * rows, cols, figsize=(max(4 * cols, 10), 7.4 * rows + 1.2), squeeze=False
    )
    curves = _CalibrationCurves.of(ds, datasets, presets)
    drawn: set[int] = set()
    for j in range(rows * cols):
        r, c = 2 * (j // cols), j % cols
        top, bottom = axes[r, c], axes[r + 1, c]
        if j >= len(show):
            top.set_visible(False)
            bottom.set_visible(False)
            continue
        curves.draw(top, bottom, show[j], drawn)
    suptitle(
        fig, f"suite {suite}: calibration on the test sequences, raw and recalibrated"
    )
    figure_legend(
        fig,
        presets,
        drawn,
        "solid: raw forecasts; dashed: spread rescaled by the factors fitted on "
        "training data\n(top: one factor s; bottom: a factor per step, moving mean "
        "over 1/15 of the horizon); grey: nominal; mean over test sequences and seeds",
    )
    out = finish(fig, path)
    plt.close(fig)
    return out


@dataclass(frozen=True)
class _CalibrationCurves:
    """The seed means :func:`plot_calibration` draws, and one dataset's panels.

    Attributes:
        datasets: the dataset names.
        presets: the preset names.
        levels: the coverage levels ``(K,)``.
        li: the index of the level closest to 0.9 (the bottom panels').
        raw: raw coverage ``(preset, dataset, K)``.
        cal: coverage under the single factor, same shape.
        step_raw: raw coverage per step at ``levels[li]`` ``(preset, dataset, H)``.
        step_cal: the same under the per-step factors.
        horizon: the steps ``(H,)``.
    """

    datasets: list[str]
    presets: list[str]
    levels: np.ndarray
    li: int
    raw: np.ndarray
    cal: np.ndarray
    step_raw: np.ndarray
    step_cal: np.ndarray
    horizon: np.ndarray

    @classmethod
    def of(cls, ds, datasets: list[str], presets: list[str]) -> _CalibrationCurves:  # noqa: ANN001
        """The curves of a ``results.nc`` Dataset with recalibrated scores."""
        lv = ds["level"].values
        li = int(np.argmin(np.abs(lv - 0.9)))
        raw, cal = seed_mean(ds, "coverage"), seed_mean(ds, "coverage_cal")
        step_raw = seed_mean(ds, "coverage_per_step")[..., li]
        step_cal = seed_mean(ds, "coverage_cal_h_per_step")[..., li]
        h = ds["horizon"].values
        return cls(datasets, presets, lv, li, raw, cal, step_raw, step_cal, h)

    def draw(self, top, bottom, k: int, drawn: set[int]) -> None:  # noqa: ANN001
        """Dataset ``k``'s reliability (``top``) and coverage by step (``bottom``).

        Adds the presets drawn (those with calibrated scores) to ``drawn``.
        """
        lv, li, h, n = self.levels, self.li, self.horizon, len(self.presets)
        top.plot([0, 1], [0, 1], color="grey", lw=0.8)
        bottom.axhline(lv[li], color="grey", lw=0.8)
        for pi in range(n):
            if not np.isfinite(self.cal[pi, k]).any():
                continue
            st = preset_style(pi, n)
            top.plot(lv, self.raw[pi, k], marker="o", lw=1, **st)
            top.plot(lv, self.cal[pi, k], marker="s", lw=1, **{**st, "linestyle": "--"})
            # a single test sequence gives 0/1 per step: a moving mean of 1/15 of
            # the horizon shows the trend
            w = max(1, int(np.isfinite(self.step_raw[pi, k]).sum()) // 15)
            bottom.plot(h, smooth(self.step_raw[pi, k], w), lw=1, **st)
            bottom.plot(
                h, smooth(self.step_cal[pi, k], w), lw=1, **{**st, "linestyle": "--"}
            )
            drawn.add(pi)
        top.set(
            title=f"{self.datasets[k]}: reliability",
            xlabel="nominal coverage",
            ylabel="observed coverage",
            xlim=(0, 1.02),
            ylim=(0, 1.02),
        )
        bottom.set(
            title=f"{self.datasets[k]}: {round(100 * lv[li])} % coverage by step",
            xlabel="steps after the seed window",
            ylabel="observed coverage",
            ylim=(0, 1.02),
        )
