"""Per-channel prediction plots: mean path and ±2σ band against the truth.

As the thesis's Figs 4.3 and 4.8: one panel per chosen channel, the true sequence
in black, the predictive mean in colour and a shaded band of mean ± 2 std (from
``std`` directly, or from sample paths: their mean and standard deviation). Uses an
explicit Agg canvas: no import-time side effects.
"""

from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["plot_prediction_bands"]


def plot_prediction_bands(
    truth: np.ndarray,
    mean: np.ndarray | None = None,
    std: np.ndarray | None = None,
    *,
    samples: np.ndarray | None = None,
    channels: SequenceABC[int] | None = None,
    names: SequenceABC[str] | None = None,
    frame_rate: float | None = None,
    path: str | Path | None = None,
    n_sample_paths: int = 0,
) -> Figure:
    """Plot truth, predictive mean and ±2σ band for some channels.

    Args:
        truth: ``(T, D)``.
        mean: ``(T, D)`` predictive mean (or from ``samples``).
        std: ``(T, D)`` predictive standard deviation (or from ``samples``).
        samples: ``(S, T, D)`` sample paths, used when ``mean``/``std`` are None.
        channels: indices to plot (default: all, at most 12).
        names: one name per channel of D (default ``"y{d}"``).
        frame_rate: Hz; the x axis is then seconds, else steps.
        path: write a PNG there if given.
        n_sample_paths: also draw this many sample paths thinly.

    Returns:
        The matplotlib ``Figure``.

    Raises:
        ValueError: inconsistent shapes or nothing to plot.

    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    truth, mean, std, samples = _checked(truth, mean, std, samples)
    d = truth.shape[1]
    chans = list(range(min(d, 12))) if channels is None else list(channels)
    if not chans or any(not 0 <= c < d for c in chans):
        raise ValueError(f"channels must be indices in [0, {d}), got {chans}")
    labels = list(names) if names is not None else [f"y{i}" for i in range(d)]
    t = np.arange(truth.shape[0]) / (frame_rate or 1.0)
    ncol = min(3, len(chans))
    nrow = int(np.ceil(len(chans) / ncol))
    fig = Figure(figsize=(4.0 * ncol, 2.4 * nrow), dpi=100)
    FigureCanvasAgg(fig)
    for k, c in enumerate(chans):
        ax = fig.add_subplot(nrow, ncol, k + 1)
        if std is not None:
            s = np.asarray(std)[:, c]
            ax.fill_between(
                t,
                mean[:, c] - 2 * s,
                mean[:, c] + 2 * s,
                color="tab:blue",
                alpha=0.25,
                lw=0,
                label="±2σ",
            )
        if samples is not None:
            for i in range(min(n_sample_paths, samples.shape[0])):
                ax.plot(t, samples[i, :, c], color="tab:blue", lw=0.5, alpha=0.5)
        ax.plot(t, truth[:, c], color="k", lw=1.2, label="truth")
        ax.plot(t, mean[:, c], color="tab:blue", lw=1.2, label="mean")
        ax.set_title(labels[c], fontsize=9)
        ax.set_xlabel("time (s)" if frame_rate else "step", fontsize=8)
        if k == 0:
            ax.legend(fontsize=7)
    fig.tight_layout()
    if path is not None:
        fig.savefig(Path(path))
    return fig


def _checked(truth, mean, std, samples):  # noqa: ANN001, ANN202
    """``(truth, mean, std, samples)`` as float64, mean/std from samples if absent.

    Raises:
        ValueError: inconsistent shapes, or neither a mean nor samples.
    """
    truth = np.asarray(truth, dtype=np.float64)
    if truth.ndim != 2:
        raise ValueError(f"truth must be (T, D), got shape {truth.shape}")
    if samples is not None:
        samples = np.asarray(samples, dtype=np.float64)
        if samples.ndim != 3 or samples.shape[1:] != truth.shape:
            raise ValueError(
                f"samples must be (S, {truth.shape[0]}, {truth.shape[1]}), got "
                f"{samples.shape}"
            )
        mean = samples.mean(axis=0) if mean is None else mean
        std = samples.std(axis=0) if std is None else std
    if mean is None:
        raise ValueError("give mean (and std) or samples")
    mean = np.asarray(mean, dtype=np.float64)
    if mean.shape != truth.shape or (std is not None and np.shape(std) != truth.shape):
        raise ValueError(
            f"mean/std must match truth {truth.shape}, got {mean.shape} / "
            f"{None if std is None else np.shape(std)}"
        )
    return truth, mean, std, samples
