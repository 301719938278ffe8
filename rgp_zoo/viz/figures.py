"""Figure conventions shared by the results plots: preset colours, legend, PNG.

Every results figure draws preset ``i`` of ``n`` in one fixed style
(:func:`preset_style`), carries one legend above its panels, and is saved as a
128-colour PNG (:func:`save_png`) so the committed docs stay small.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "figure_legend",
    "finish",
    "log_floor",
    "panel_grid",
    "preset_style",
    "save_png",
    "smooth",
    "suptitle",
]


def panel_grid(n: int, ncols: int = 4) -> tuple[int, int]:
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


def figure_legend(fig, presets: list[str], drawn: set[int], note: str = "") -> None:  # noqa: ANN001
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
        # the panels start below the legend's rows (read by finish)
        fig._rgp_top_inches = 0.4 + 0.22 * math.ceil(len(handles) / ncol)
    if note:
        fig.text(0.5, 0.005, note, ha="center", va="bottom", fontsize="x-small")


def suptitle(fig, text: str) -> None:  # noqa: ANN001
    """The figure's title, at the top edge."""
    fig.suptitle(text, fontsize="medium", y=0.995)


def finish(fig, path: Path) -> Path:  # noqa: ANN001
    """Lay out below the title and legend (their rows) and above the note (0.4 in)."""
    h = fig.get_size_inches()[1]
    top = max(0.6, getattr(fig, "_rgp_top_inches", 0.6))
    fig.tight_layout(rect=(0, 0.4 / h, 1, 1 - top / h))
    fig.set_dpi(90)
    return save_png(fig, path)


def smooth(y: np.ndarray, w: int) -> np.ndarray:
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


def save_png(fig_or_array, path: Path) -> Path:  # noqa: ANN001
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
    img.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    return path


def log_floor(ax, values: list[np.ndarray]) -> None:  # noqa: ANN001
    """Keep exact zeros (a point forecast crossing the truth) from the log axis."""
    v = np.concatenate([a[np.isfinite(a) & (a > 0)] for a in values] or [[]])
    if v.size:
        ax.set_ylim(bottom=max(float(v.min()), float(np.percentile(v, 2)) / 3))
