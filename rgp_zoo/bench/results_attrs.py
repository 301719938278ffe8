"""What each variable of ``results.nc`` means: orientation, long name, units.

Applied by :func:`rgp_zoo.bench.results_file.assemble`; the report reads the
orientations (lower / higher / nominal) to bold the best rows.
"""

from __future__ import annotations

from rgp_zoo.bench.scoring import FROZEN_SPEED_RATIO
from rgp_zoo.data.mocap.plausibility import GROUND_PERCENTILE

__all__ = ["describe"]


def describe(ds) -> None:  # noqa: ANN001 - xarray.Dataset
    """Set the orientation, long name and units of ``ds``'s variables in place."""
    orient = {
        "mse": "lower",
        "mse_thesis": "lower",
        "rmse": "lower",
        "nlpd": "lower",
        "crps": "lower",
        "calibration_error": "lower",
        "elbo_per_obs": "higher",
        "coverage": "nominal",
        "foot_skate": "lower",
        "rmse_original": "lower",
        "mse_autonomous": "lower",
        "nlpd_autonomous": "lower",
        "crps_autonomous": "lower",
        "calibration_error_autonomous": "lower",
        "coverage_autonomous": "nominal",
        "kstep_mse": "lower",
        "kstep_rmse": "lower",
        "kstep_nlpd": "lower",
        "kstep_crps": "lower",
        "kstep_rmse_original": "lower",
        "kstep_coverage": "nominal",
    }
    for k, o in orient.items():
        ds[k].attrs["orientation"] = o
    ds["mse"].attrs["long_name"] = (
        "MSE of the mean path over the simulated frames, every channel, in units "
        "of the training statistics of the sequence's class (honest protocol, "
        "rgp_zoo.bench.scoring)"
    )
    ds["mse_thesis"].attrs["long_name"] = (
        "MSE of the mean path over every frame (seed included) and channel, each "
        "test sequence normalised by its own statistics (thesis Table 4.1 convention)"
    )
    ds["oracle_control"].attrs["long_name"] = (
        "1: the forecast reads the test sequence's true future root motion "
        "(a control derived from its outputs); the *_autonomous scores hold the "
        "seed window's mean control instead"
    )
    ds["channels_excluded"].attrs["long_name"] = (
        "output channels with zero training variance, left out of every honest score"
    )
    ds["rmse_original"].attrs["long_name"] = (
        "RMSE of the mean path over the simulated frames, original units"
    )
    ds["nlpd"].attrs["long_name"] = "negative log predictive density per observation"
    ds["elbo_per_obs"].attrs["long_name"] = "final ELBO per observation"
    for k, what in (
        ("foot_skate", "the mean forecast"),
        ("foot_skate_truth", "the recorded test frames"),
    ):
        ds[k].attrs["long_name"] = (
            f"foot skate of {what} after the seed window, cm/s (mocap)"
        )
        ds[k].attrs["units"] = "cm/s"
    _plausibility_attrs(ds)
    _calibration_attrs(ds)


_CAL_WHAT = {
    "cal": "after rescaling each path about the mean by the task's spread_factor",
    "cal_h": "after rescaling each path about the mean by spread_factor_h per step",
}


def _calibration_attrs(ds) -> None:  # noqa: ANN001 - xarray.Dataset
    """Orientation and meaning of the recalibrated scores (calibration.py)."""
    for v, what in _CAL_WHAT.items():
        for k, orient in (
            ("coverage", "nominal"),
            ("calibration_error", "lower"),
            ("nlpd", "lower"),
            ("crps", "lower"),
        ):
            name = f"{k}_{v}"
            ds[name].attrs["long_name"] = (
                f"{k} of the honest test forecasts {what}; factors fitted on "
                "training data only (rgp_zoo.bench.calibration)"
            )
            ds[name].attrs["orientation"] = orient
            ds[f"{name}_seq"].attrs["long_name"] = ds[name].attrs["long_name"]
    ds["spread_factor"].attrs["long_name"] = (
        "single spread factor s fitted on the training data's calibration "
        "forecasts (least calibration error over the levels); NaN: not calibrated"
    )
    ds["spread_factor_h"].attrs["long_name"] = (
        "spread factor applied at each test horizon step (monotone in the step, "
        "flat beyond the longest calibration forecast)"
    )
    for k, what in (
        ("coverage_per_step", "raw paths"),
        ("coverage_cal_per_step", "paths rescaled by spread_factor"),
        ("coverage_cal_h_per_step", "paths rescaled by spread_factor_h"),
    ):
        ds[k].attrs["long_name"] = (
            f"coverage per horizon step and level of the {what}, moving channels, "
            "mean over the test sequences reaching the step (calibrated tasks only)"
        )
        ds[k].attrs["orientation"] = "nominal"
    ds["calibration_seconds"].attrs["long_name"] = (
        "wall time of the calibration fits and simulations"
    )
    ds["calibration_seconds"].attrs["units"] = "s"


# what each plausibility score means, its units and orientation ("nominal" with
# attr nominal: closest to it is best; no orientation: a reference, not ranked)
_GROUND = f"ground at the {GROUND_PERCENTILE:g}th percentile of"


_PLAUSIBILITY_ATTRS: dict[str, tuple[str, str, str | None]] = {
    "foot_skate_path_median": (
        "foot skate per sample path after the seed window, median over paths; "
        f"{_GROUND} the path's foot heights (mocap)",
        "cm/s",
        "lower",
    ),
    "foot_skate_mean_path": (
        f"foot skate of the mean path after the seed window; {_GROUND} its foot "
        "heights (mocap)",
        "cm/s",
        "lower",
    ),
    "foot_skate_recorded": (
        "foot skate of the recorded test frames after the seed window; "
        f"{_GROUND} their foot heights (mocap)",
        "cm/s",
        None,
    ),
    "joint_speed_ratio": (
        "mean absolute frame-to-frame joint-angle change of each path over the "
        "recorded frames', moving angle channels, median over paths (mocap)",
        "1",
        "nominal",
    ),
    "joint_speed_ratio_late": (
        "joint_speed_ratio over the second half of the simulated frames (mocap)",
        "1",
        "nominal",
    ),
    "hip_swing_ratio": (
        "std of lfemur.rx/rfemur.rx of each path over the recorded frames', "
        "median over paths (mocap)",
        "1",
        "nominal",
    ),
    "motion_frozen": (
        f"1: joint_speed_ratio or joint_speed_ratio_late below {FROZEN_SPEED_RATIO:g} "
        "(a frozen or decayed forecast, never best in a plausibility column); "
        "0: moving (mocap)",
        "1",
        None,
    ),
}


def _plausibility_attrs(ds) -> None:  # noqa: ANN001 - xarray.Dataset
    """Meaning, units and orientation of the plausibility scores."""
    for k, (what, units, orient) in _PLAUSIBILITY_ATTRS.items():
        for name in (k, f"{k}_seq"):
            ds[name].attrs["long_name"] = what
            ds[name].attrs["units"] = units
        if orient is not None:
            ds[k].attrs["orientation"] = orient
        if orient == "nominal":
            ds[k].attrs["nominal"] = 1.0
