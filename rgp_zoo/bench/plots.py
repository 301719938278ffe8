"""The PNGs of a results page: which plots a suite gets, drawn by :mod:`rgp_zoo.viz`.

ELBO traces, MSE/CRPS against horizon and the reliability diagram for every
suite; the calibration plot when the results hold recalibrated scores; the
forecast images :func:`rgp_zoo.bench.forecasts.forecast_images` lists.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from rgp_zoo.bench.cells import has_calibration
from rgp_zoo.bench.forecasts import ForecastImage, forecast_images
from rgp_zoo.viz.forecast_plots import draw_bands, draw_strip
from rgp_zoo.viz.results_plots import (
    plot_calibration,
    plot_elbo,
    plot_horizon,
    plot_reliability,
)

__all__ = ["draw_forecast", "write_plots"]


def write_plots(ds, folder: Path, summaries: dict | None = None) -> list[Path]:  # noqa: ANN001
    """The suite's PNGs: ELBO traces, MSE/CRPS vs horizon, reliability, forecasts.

    Args:
        ds: a ``results.nc`` Dataset.
        folder: where the PNGs go.
        summaries: from :func:`~rgp_zoo.bench.forecasts.load_summaries`; adds the
            prediction bands of each dataset and, for mocap data, one frame strip
            per preset.

    Every figure names the suite, says what is averaged and carries its own
    legend, so it reads without the page around it.
    """
    import matplotlib

    matplotlib.use("Agg")

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        paths.append(plot_elbo(ds, folder / "elbo.png"))
        paths.append(plot_horizon(ds, folder / "horizon.png"))
        paths.append(plot_reliability(ds, folder / "reliability.png"))
        if has_calibration(ds):
            show = [k for k in range(ds.sizes["dataset"]) if has_calibration(ds, k)]
            paths.append(plot_calibration(ds, folder / "calibration.png", show))
    for item in forecast_images(ds, summaries or {}):
        if item.file:
            paths.append(draw_forecast(item, folder, summaries or {}))
    return paths


def draw_forecast(item: ForecastImage, folder: Path, summaries: dict) -> Path:
    """Render one :class:`~rgp_zoo.bench.forecasts.ForecastImage` into ``folder``."""
    path = folder / item.file
    if item.kind == "strip":
        return draw_strip(summaries[item.presets[0], item.dataset], path)
    return draw_bands([summaries[p, item.dataset] for p in item.presets], path)
