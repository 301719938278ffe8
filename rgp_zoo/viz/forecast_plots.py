"""Forecast images of a results page: prediction bands and mocap frame strips.

Drawn from forecast summaries (:mod:`rgp_zoo.bench.summary`: an
``xarray.Dataset`` with ``truth``, ``mean`` ``(T, D)``, ``std``, ``quantiles``,
``band_channel`` and the attrs naming preset, dataset, sequence and seed), in
original units.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rgp_zoo.viz.figures import save_png

__all__ = ["bands_block", "draw_bands", "draw_strip", "text_image"]


def draw_bands(blocks_of: list, path: Path) -> Path:  # noqa: ANN001
    """Stack every preset's bands (one summary each, table order) into one PNG.

    Args:
        blocks_of: the presets' forecast summaries on one dataset.
        path: the PNG written.
    """
    blocks = [bands_block(sm, legend=i == 0) for i, sm in enumerate(blocks_of)]
    width = max(b.shape[1] for b in blocks)
    canvas = np.full((sum(b.shape[0] for b in blocks), width, 3), 255, np.uint8)
    y = 0
    for b in blocks:
        canvas[y : y + b.shape[0], : b.shape[1]] = b[..., :3]
        y += b.shape[0]
    return save_png(canvas, path)


def bands_block(sm, *, legend: bool) -> np.ndarray:  # noqa: ANN001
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


def draw_strip(sm, path: Path) -> Path:  # noqa: ANN001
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
    header = text_image(
        [
            f"{a.get('preset')} on {a.get('dataset')}: test sequence "
            f"{a.get('sequence')}, seed {a.get('seed')}",
            f"top: the recorded motion; bottom: the forecast ({what}); frames "
            f"after the {L}-frame seed window, time from the first forecast frame",
        ],
        width=strip.shape[1],
    )
    return save_png(np.concatenate([header, strip], axis=0), path)


def text_image(lines: list[str], width: int) -> np.ndarray:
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
