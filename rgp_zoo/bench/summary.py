"""Per-task forecast summaries: what the report draws bands and frame strips from.

The sample paths of a task (``DIR/samples/*.nc``, ArviZ, git-ignored because they
are large) are reduced to a small file that *is* committed,
``DIR/summaries/<preset>__<dataset>__seed<i>.nc``, so that the results pages and
their plots are reproducible from committed files alone (``report --check``). A
summary holds, for the **first test sequence** only, in original units:

* ``truth(time, channel)`` and ``mean(time, channel)`` — every channel (a mocap
  frame strip needs all 62 for forward kinematics);
* ``std(time, band)`` and ``quantile(quantile, time, band)`` (5, 25, 50, 75 and
  95 %) of the sample paths for at most :data:`MAX_BAND_CHANNELS` channels
  (``band_channel(band)`` indexes ``channel``): every channel when there are that
  few, else the ones whose *truth* varies most over the sequence (the same
  channels for every preset of a dataset, chosen from the data only);
* attributes: preset, dataset, seed, sequence name, seed length, number of paths,
  frame rate, whether the forecast is a point forecast, and for mocap data the
  skeleton as ASF text (``skeleton_asf``), so frame strips need no data files.

Only seed index 0 of each (preset, dataset) is summarised (the page shows one
forecast per preset; all seeds are scored in ``results.nc``). Values are float32
(they are drawn, not scored); a toy summary is about 8 kB, a 62-channel 120-step
mocap one about 75 kB.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "MAX_BAND_CHANNELS",
    "QUANTILES",
    "band_channels",
    "build_summary",
    "read_samples",
    "read_summary",
    "summary_context",
    "summary_from_samples",
    "write_summary",
]

MAX_BAND_CHANNELS = 3
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


def band_channels(truth: np.ndarray, k: int = MAX_BAND_CHANNELS) -> list[int]:
    """Channels to draw: all when ``D ≤ k``, else the ``k`` of largest truth std.

    Args:
        truth: ``(T, D)`` in original units.
        k: how many.

    Returns:
        Channel indices in ascending order (ties broken by index).
    """
    truth = np.asarray(truth, dtype=float)
    d = truth.shape[1]
    if d <= k:
        return list(range(d))
    sd = truth.std(axis=0)
    order = sorted(range(d), key=lambda i: (-sd[i], i))
    return sorted(order[:k])


def build_summary(
    paths: np.ndarray,
    truth: np.ndarray,
    *,
    sequence: str,
    seed_length: int,
    preset: str,
    dataset: str,
    seed: int,
    channel_names: tuple[str, ...] | list[str] | None = None,
    frame_rate: float | None = None,
    deterministic: bool = False,
    skeleton_asf: str | None = None,
):  # noqa: ANN201 - xarray.Dataset
    """Reduce one sequence's sample paths to a summary Dataset.

    Args:
        paths: ``(S, T, D)`` sample paths, original units (seed frames included).
        truth: ``(T, D)``.
        sequence: the test sequence's name.
        seed_length: true frames the forecast was seeded with.
        preset: the task's preset.
        dataset: the task's dataset.
        seed: the task's seed index.
        channel_names: one per channel (default ``y0 …``).
        frame_rate: Hz, or ``None``.
        deterministic: a point forecast (its spread is zero by construction).
        skeleton_asf: ASF text of the skeleton (mocap), or ``None``.

    Raises:
        ValueError: shapes disagree.
    """
    import xarray as xr

    paths = np.asarray(paths, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    if paths.ndim != 3 or paths.shape[1:] != truth.shape:
        raise ValueError(
            f"paths must be (S, T, D) with (T, D) = truth {truth.shape}, got "
            f"{paths.shape}"
        )
    T, D = truth.shape
    names = list(channel_names) if channel_names else [f"y{i}" for i in range(D)]
    if len(names) != D:
        raise ValueError(f"{len(names)} channel names for {D} channels")
    band = band_channels(truth)
    sub = paths[:, :, band]
    attrs: dict[str, Any] = {
        "preset": preset,
        "dataset": dataset,
        "seed": int(seed),
        "sequence": sequence,
        "seed_length": int(seed_length),
        "num_paths": int(paths.shape[0]),
        "frame_rate": float(frame_rate) if frame_rate else 0.0,
        "deterministic": int(bool(deterministic)),
        "units": "original",
    }
    if skeleton_asf:
        attrs["skeleton_asf"] = skeleton_asf
    f32 = np.float32
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged path → ±inf
        mean = paths.mean(axis=0).astype(f32)
        std = sub.std(axis=0).astype(f32)
        quant = np.quantile(sub, QUANTILES, axis=0).astype(f32)
    return xr.Dataset(
        {
            "truth": (("time", "channel"), truth.astype(f32)),
            "mean": (("time", "channel"), mean),
            "std": (("time", "band"), std),
            "quantiles": (("quantile", "time", "band"), quant),
            "band_channel": (("band",), np.asarray(band, dtype=np.int32)),
        },
        coords={
            "time": np.arange(T),
            "channel": np.asarray(names, dtype=str),
            "quantile": np.asarray(QUANTILES),
        },
        attrs=attrs,
    )


def write_summary(ds, path: Path) -> None:  # noqa: ANN001 - xarray.Dataset
    """Write a summary atomically.

    Classic netCDF (SciPy's writer): for files this small the HDF5 container of
    netCDF-4 costs more than the data (≈ 36 kB against 8 kB for a toy task).
    """
    from rgp_zoo.io import atomic_write_with

    atomic_write_with(Path(path), lambda tmp: ds.to_netcdf(tmp, engine="scipy"))


def read_summary(path: Path):  # noqa: ANN201 - xarray.Dataset
    """Open a summary file fully into memory."""
    import xarray as xr

    with xr.open_dataset(path, engine="scipy") as ds:
        return ds.load()


def read_samples(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read a task's ArviZ sample file back: sequence → (paths (S, T, D), truth).

    The inverse of :func:`rgp_zoo.bench.store.write_samples_netcdf`, in file
    order (the first entry is the first test sequence).
    """
    import xarray as xr

    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    with (
        xr.open_dataset(path, group="posterior_predictive", engine="h5netcdf") as pp,
        xr.open_dataset(path, group="observed_data", engine="h5netcdf") as obs,
    ):
        names = sorted(pp.data_vars, key=lambda v: int(str(v).split("_")[1]))
        for var in names:
            da = pp[var]
            out[str(da.attrs.get("sequence", var))] = (
                np.asarray(da.values[0]),
                np.asarray(obs[var].values),
            )
    return out


def summary_context(dataset: Any) -> dict[str, Any]:
    """What a summary needs from a loaded dataset besides the samples (picklable)."""
    skeleton = getattr(dataset, "skeleton", None)
    asf = None
    if skeleton is not None:
        from rgp_zoo.data.mocap.asf_writer import format_asf

        asf = format_asf(skeleton)
    first = dataset.test[0]
    return {
        "channel_names": tuple(first.y_names) or None,
        "frame_rate": first.frame_rate or getattr(dataset, "frame_rate", None),
        "skeleton_asf": asf,
    }


def summary_from_samples(
    samples: dict[str, tuple[np.ndarray, np.ndarray]],
    record: dict[str, Any],
    context: dict[str, Any],
):  # noqa: ANN201 - xarray.Dataset
    """The summary of a finished task from its samples and record."""
    k = record["key"]
    name, (paths, truth) = next(iter(samples.items()))
    return build_summary(
        paths,
        truth,
        sequence=name,
        seed_length=int(record.get("seed_length") or 0),
        preset=k["preset"],
        dataset=k["dataset"],
        seed=int(k["seed"]),
        channel_names=context.get("channel_names"),
        frame_rate=context.get("frame_rate"),
        deterministic=bool(record.get("deterministic", False)),
        skeleton_asf=context.get("skeleton_asf"),
    )
