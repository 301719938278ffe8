r"""Post-hoc recalibration of sample-path forecasts by a spread factor.

Free simulation of a sparse GP tends to under-cover on motion capture
(``docs/calibration.md``). The simplest repair that keeps the mean forecast is to
rescale every path about the ensemble mean,

.. math::

    \tilde y_s = \bar y + c\,(y_s - \bar y),\qquad
    \bar y = \textstyle\frac1S\sum_s y_s,

with one factor ``c > 0`` per model, chosen on *held-out training* forecasts (e.g.
leave one training sequence out) so that their pooled central-interval coverage
at ``level`` is nearest the nominal level, then applied unchanged to the test
forecasts. The MSE of the mean is unchanged; ``c > 1`` widens every interval.

Cost: ``O(G·S·T·D·log S)`` for a grid of ``G`` factors.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from rgp_zoo.metrics.calibration import interval_coverage
from rgp_zoo.metrics.point import MetricInputError, _as_float_array

__all__ = ["DEFAULT_SPREAD_GRID", "fit_spread_factor", "rescale_spread"]

#: factors searched by :func:`fit_spread_factor`: 0.5, 0.55, …, 6
DEFAULT_SPREAD_GRID: tuple[float, ...] = tuple(
    float(c) for c in np.round(np.arange(0.5, 6.0001, 0.05), 2)
)


def rescale_spread(samples: ArrayLike, factor: float) -> np.ndarray:
    """Paths rescaled about their mean: ``mean + factor · (samples − mean)``.

    Args:
        samples: sample paths ``(S, T, D)``.
        factor: ``c > 0`` (1 leaves the paths as they are).

    Returns:
        ``(S, T, D)``; steps where all paths agree (seed frames) are unchanged.
    """
    s = _as_float_array(samples, "samples", 3)
    c = float(factor)
    if not (np.isfinite(c) and c > 0):
        raise MetricInputError(f"spread factor must be a positive number, got {factor}")
    mean = s.mean(axis=0, keepdims=True)
    return mean + c * (s - mean)


def fit_spread_factor(
    held_out: Sequence[tuple[ArrayLike, ArrayLike]],
    level: float = 0.9,
    grid: Sequence[float] = DEFAULT_SPREAD_GRID,
) -> float:
    """The factor whose pooled coverage on held-out forecasts is nearest ``level``.

    Args:
        held_out: ``(samples (S, T_k, D), truth (T_k, D))`` pairs, forecasts of
            sequences the model was not fitted on (simulated steps only).
        level: the central-interval level to match, in ``(0, 1)``.
        grid: candidate factors (> 0), searched exhaustively.

    Returns:
        The factor of ``grid`` minimising ``|mean_k coverage_k(c) − level|``
        (the mean over pairs, so every held-out sequence weighs the same; ties go
        to the smaller factor).

    Raises:
        MetricInputError: no pairs, an empty or non-positive grid, bad shapes.
    """
    if not held_out:
        raise MetricInputError("fit_spread_factor needs at least one held-out forecast")
    factors = [float(c) for c in grid]
    if not factors or not all(np.isfinite(c) and c > 0 for c in factors):
        raise MetricInputError(f"grid must hold positive factors, got {list(grid)[:5]}")
    pooled = [
        np.mean([
            interval_coverage(rescale_spread(s, c), t, (level,))[float(level)]
            for s, t in held_out
        ])
        for c in factors
    ]
    return factors[int(np.argmin(np.abs(np.asarray(pooled) - level)))]
