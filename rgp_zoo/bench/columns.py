"""Table columns: a metric's variable, label, orientation and level.

:func:`column` turns a suite's metric name (``mse``, ``coverage_90`` …) into a
:class:`Column`; the report bolds by its orientation.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from rgp_zoo.bench.errors import SpecError

__all__ = ["COLUMNS", "DEFAULT_LEVELS", "Column", "column"]

DEFAULT_LEVELS = (0.5, 0.8, 0.9, 0.95)


@dataclass(frozen=True)
class Column:
    """A reportable metric.

    Attributes:
        name: the name used in suites (``coverage_90`` = coverage at level 0.90).
        label: table header.
        orientation: ``"lower"`` / ``"higher"`` is better, or ``"nominal"``
            (closest to ``target`` is best), or ``"none"`` (not ranked).
        variable: the variable in ``results.nc``.
        level: the nominal level for coverage columns (selects the ``level``
            coordinate of ``variable``).
        target: the value a ``"nominal"`` column aims at (``None``: ``level``);
            1.0 for the ratios of a forecast's motion to the recorded motion.
    """

    name: str
    label: str
    orientation: str
    variable: str
    level: float | None = None
    target: float | None = None

    @property
    def nominal(self) -> float | None:
        """What a ``"nominal"`` column's best value is closest to."""
        return self.target if self.target is not None else self.level


# Orientation is pinned by tests/bench/test_spec.py (STYLE §5: GPflow's harness
# shipped NLPD with the wrong orientation). Where rgp_zoo.metrics declares an
# orientation it must agree with this table; a test checks that too.
COLUMNS: dict[str, Column] = {
    c.name: c
    for c in [
        Column("mse", "MSE", "lower", "mse"),
        Column("mse_thesis", "MSE (thesis)", "lower", "mse_thesis"),
        Column("rmse", "RMSE", "lower", "rmse"),
        Column("nlpd", "NLPD", "lower", "nlpd"),
        Column("crps", "CRPS", "lower", "crps"),
        Column("calibration_error", "cal. err.", "lower", "calibration_error"),
        Column("elbo_per_obs", "ELBO/obs", "higher", "elbo_per_obs"),
        Column("fit_seconds", "fit s", "lower", "fit_seconds"),
        Column("predict_seconds", "predict s", "lower", "predict_seconds"),
        Column("compile_seconds", "compile s", "lower", "compile_seconds"),
        Column("foot_skate", "foot skate cm/s", "lower", "foot_skate"),
        Column(
            "foot_skate_path_median", "skate/path cm/s", "lower",
            "foot_skate_path_median",
        ),
        Column(
            "foot_skate_mean_path", "skate mean path", "lower", "foot_skate_mean_path"
        ),
        Column("foot_skate_recorded", "skate recorded", "none", "foot_skate_recorded"),
        Column(
            "joint_speed_ratio", "speed ratio", "nominal", "joint_speed_ratio",
            target=1.0,
        ),
        Column(
            "joint_speed_ratio_late", "speed ratio (late)", "nominal",
            "joint_speed_ratio_late", target=1.0,
        ),
        Column(
            "hip_swing_ratio", "hip swing ratio", "nominal", "hip_swing_ratio",
            target=1.0,
        ),
        Column("mse_autonomous", "MSE (auto u)", "lower", "mse_autonomous"),
        Column("nlpd_autonomous", "NLPD (auto u)", "lower", "nlpd_autonomous"),
        Column("rmse_original", "RMSE (orig. units)", "lower", "rmse_original"),
        Column("kstep_rmse", "k-step RMSE", "lower", "kstep_rmse"),
        Column("kstep_nlpd", "k-step NLPD", "lower", "kstep_nlpd"),
        Column("kstep_crps", "k-step CRPS", "lower", "kstep_crps"),
        Column(
            "kstep_rmse_original", "k-step RMSE (orig.)", "lower", "kstep_rmse_original"
        ),
    ]
}
_COVERAGE = re.compile(r"^coverage_(\d{1,3})$")


def column(name: str, levels: tuple[float, ...] = DEFAULT_LEVELS) -> Column:
    """Look up a column; ``coverage_NN`` must name one of ``levels``.

    Raises:
        SpecError: unknown name (lists the valid ones).
    """
    if name in COLUMNS:
        return COLUMNS[name]
    m = _COVERAGE.match(name)
    if m:
        level = int(m.group(1)) / 100
        if any(abs(level - lv) < 1e-9 for lv in levels):
            return Column(name, f"cov. {m.group(1)} %", "nominal", "coverage", level)
    valid = sorted(COLUMNS) + [f"coverage_{round(lv * 100)}" for lv in levels]
    raise SpecError(f"unknown metric {name!r}; valid: {valid}")
