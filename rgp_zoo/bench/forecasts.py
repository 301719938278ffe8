"""Which forecast images a results page shows, from the folder's summaries.

A pure function of ``results.nc`` and ``summaries/`` (:mod:`rgp_zoo.bench.summary`):
per dataset one image of prediction bands for every preset, and for mocap data a
frame strip per preset (or a note where the forecast's figure would not be
legible). Drawing them is :mod:`rgp_zoo.viz.forecast_plots`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rgp_zoo.bench.errors import ResultsCorruptError

__all__ = [
    "MAX_BODY_RATIO",
    "ForecastImage",
    "body_size_ratio",
    "forecast_images",
    "load_summaries",
]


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
            ratio = body_size_ratio(sm)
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


def body_size_ratio(sm) -> float:  # noqa: ANN001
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
