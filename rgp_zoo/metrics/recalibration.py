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

**Every level at once** (:func:`fit_spread_factor_levels`, the harness's
calibration, :mod:`rgp_zoo.bench.calibration`). Rescaling about the mean moves
each sample quantile to ``ȳ + c (q − ȳ)``, so for every held-out value ``y`` and
level ``l`` the factors that cover it form an interval ``[c_lo, c_hi]``
(:func:`covering_factors`; ``c_hi = ∞`` when the interval ``[q_lo, q_hi]``
contains the mean), and the coverage of a held-out set at factor ``c`` is the
weighted fraction of values with ``c_lo ≤ c ≤ c_hi`` — exact for every ``c``, no
re-simulation. The factor is the one minimising the calibration error
``mean_l |coverage_l(c) − l|`` over :data:`LOG_SPREAD_GRID`; where a range of
factors ties, the middle (in log) of the tied grid points.

**Per horizon step** (:func:`fit_horizon_spread_factors`): the same criterion in
bins of consecutive steps holding at least ``min_values`` held-out values each,
then an isotonic (weighted least-squares, in ``log c``) fit over the bins — rising
or falling, whichever fits better — and linear interpolation between bin centres,
flat before the first and after the last: ``c_h`` for steps beyond the longest
held-out forecast is the last one's (:func:`rescale_spread_per_step`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from rgp_zoo.core.prediction import rescale_about_mean
from rgp_zoo.metrics.calibration import (
    _check_levels,
    _samples_and_truth,
    interval_coverage,
)
from rgp_zoo.metrics.point import MetricInputError, _as_float_array

__all__ = [
    "DEFAULT_SPREAD_GRID",
    "LOG_SPREAD_GRID",
    "MIN_BIN_VALUES",
    "covering_factors",
    "fit_horizon_spread_factors",
    "fit_spread_factor",
    "fit_spread_factor_levels",
    "rescale_spread",
    "rescale_spread_per_step",
    "spread_coverage",
]

#: factors searched by :func:`fit_spread_factor`: 0.5, 0.55, …, 6
DEFAULT_SPREAD_GRID: tuple[float, ...] = tuple(
    float(c) for c in np.round(np.arange(0.5, 6.0001, 0.05), 2)
)
#: factors searched by :func:`fit_spread_factor_levels`: 1/50 … 50, 4001 points
#: evenly spaced in log (neighbours 0.2 % apart, finer than any coverage
#: estimate from a few thousand values resolves)
LOG_SPREAD_GRID: np.ndarray = np.geomspace(0.02, 50.0, 4001)
#: held-out values per bin of :func:`fit_horizon_spread_factors`: the standard
#: error of a 90 % coverage from 200 independent values is 0.021, of a
#: Gaussian forecast's factor about 6 %
MIN_BIN_VALUES = 200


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
    return rescale_about_mean(s, c)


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
        np.mean(
            [
                interval_coverage(rescale_spread(s, c), t, (level,))[float(level)]
                for s, t in held_out
            ]
        )
        for c in factors
    ]
    return factors[int(np.argmin(np.abs(np.asarray(pooled) - level)))]


def rescale_spread_per_step(
    samples: ArrayLike, factors: ArrayLike, seed_length: int = 0
) -> np.ndarray:
    """Paths rescaled about their mean by one factor per simulated step.

    Args:
        samples: sample paths ``(S, T, D)``.
        factors: ``(H_c,)``, ``c_h > 0`` for simulated step ``h = 0, 1, …``
            (frame ``seed_length + h``); steps beyond ``H_c`` take the last.
        seed_length: leading frames left as they are.

    Returns:
        ``(S, T, D)``.
    """
    s = _as_float_array(samples, "samples", 3)
    c = np.asarray(factors, dtype=np.float64).ravel()
    if c.size == 0 or not np.all(np.isfinite(c) & (c > 0)):
        raise MetricInputError(
            f"per-step spread factors must be positive numbers, got {c[:5]}"
        )
    H = s.shape[1] - int(seed_length)
    full = np.concatenate([c[:H], np.full(max(0, H - c.size), c[-1])])
    out = s.copy()
    fs = s[:, seed_length:]
    mean = fs.mean(axis=0, keepdims=True)
    out[:, seed_length:] = mean + full[None, :, None] * (fs - mean)
    return out


def covering_factors(
    samples: ArrayLike, truth: ArrayLike, levels: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]:
    r"""The spread factors under which each true value is covered, per level.

    With ``ȳ`` the path mean, ``a = q_{(1−l)/2} − ȳ``, ``b = q_{(1+l)/2} − ȳ``
    (sample quantiles as :func:`~rgp_zoo.metrics.calibration.interval_coverage`)
    and ``d = y − ȳ``, the value is covered by the rescaled paths iff
    ``c·a ≤ d ≤ c·b``: for ``c > 0`` an interval ``[c_lo, c_hi]``.

    Args:
        samples: ``(S, T, D)``, ``S >= 2``.
        truth: ``(T, D)``.
        levels: central-interval levels in ``(0, 1)``.

    Returns:
        ``(c_lo, c_hi)``, each ``(K, T, D)``; ``c_hi`` may be ``inf``; a value no
        factor covers has ``c_lo = c_hi = inf``.
    """
    s, y = _samples_and_truth(samples, truth)
    lv = _check_levels(levels)
    if s.shape[0] < 2:
        raise MetricInputError(
            f"covering_factors needs S >= 2 sample paths, got S = {s.shape[0]}"
        )
    mean = s.mean(axis=0)
    probs = np.concatenate([[(1 - level) / 2, (1 + level) / 2] for level in lv])
    q = np.quantile(s, probs, axis=0) - mean[None]  # (2K, T, D)
    d = y - mean
    lo = np.zeros((len(lv),) + d.shape)
    hi = np.full(lo.shape, np.inf)
    empty = np.zeros(lo.shape, dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(len(lv)):
            a, b = q[2 * k], q[2 * k + 1]
            # d <= c·b
            lo[k] = np.where(b > 0, np.maximum(lo[k], d / b), lo[k])
            hi[k] = np.where(b < 0, np.minimum(hi[k], d / b), hi[k])
            empty[k] |= (b == 0) & (d > 0)
            # c·a <= d
            lo[k] = np.where(a < 0, np.maximum(lo[k], d / a), lo[k])
            hi[k] = np.where(a > 0, np.minimum(hi[k], d / a), hi[k])
            empty[k] |= (a == 0) & (d < 0)
    empty |= (lo > hi) | (hi <= 0)
    lo[empty] = np.inf
    hi[empty] = np.inf
    return lo, hi


def spread_coverage(
    c_lo: np.ndarray, c_hi: np.ndarray, weights: np.ndarray, grid: ArrayLike
) -> np.ndarray:
    """Weighted coverage at every factor of ``grid``, per level.

    Args:
        c_lo: ``(K, N)`` lower ends from :func:`covering_factors`, flattened.
        c_hi: ``(K, N)`` upper ends.
        weights: ``(N,)``, summing to 1.
        grid: ``(G,)`` factors.

    Returns:
        ``(K, G)``: ``Σ_n w_n [c_lo ≤ c ≤ c_hi]``.
    """
    g = np.asarray(grid, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    out = np.empty((c_lo.shape[0], g.size))
    for k in range(c_lo.shape[0]):
        order = np.argsort(c_lo[k], kind="stable")
        cum_lo = np.concatenate([[0.0], np.cumsum(w[order])])
        n_lo = np.searchsorted(c_lo[k][order], g, side="right")
        order = np.argsort(c_hi[k], kind="stable")
        cum_hi = np.concatenate([[0.0], np.cumsum(w[order])])
        n_hi = np.searchsorted(c_hi[k][order], g, side="left")
        # [c_lo <= c] − [c_hi < c]; empty sets have c_lo = c_hi = inf: neither
        out[k] = cum_lo[n_lo] - cum_hi[n_hi]
    return out


def _best_factor(cov: np.ndarray, levels: np.ndarray, grid: np.ndarray) -> float:
    """The grid factor of least ``mean_l |cov_l − l|``; ties: the middle one."""
    err = np.mean(np.abs(cov - levels[:, None]), axis=0)
    best = np.flatnonzero(err <= err.min() + 1e-12)
    return float(grid[best[(best.size - 1) // 2]])


def _held_out_factors(
    held_out: Sequence[tuple[ArrayLike, ArrayLike]], levels: tuple[float, ...]
) -> list[tuple[np.ndarray, np.ndarray]]:
    if not held_out:
        raise MetricInputError("spread factors need at least one held-out forecast")
    return [covering_factors(s, t, levels) for s, t in held_out]


def fit_spread_factor_levels(
    held_out: Sequence[tuple[ArrayLike, ArrayLike]],
    levels: Sequence[float],
    grid: ArrayLike = LOG_SPREAD_GRID,
) -> tuple[float, np.ndarray]:
    """The factor minimising the held-out calibration error over every level.

    Coverage is the mean over held-out forecasts of each one's coverage (every
    held-out sequence weighs the same, as test sequences do in a task's score);
    the criterion is ``mean_l |coverage_l(c) − l|``; ties go to the middle tied
    grid point (see the module docstring).

    Args:
        held_out: ``(samples (S, H_k, D), truth (H_k, D))`` pairs, simulated
            steps only, forecasts of data the model was not fitted on.
        levels: central-interval levels.
        grid: increasing candidate factors (> 0).

    Returns:
        ``(c, coverage)``: the factor and the held-out coverage per level at it.
    """
    lv = _check_levels(levels)
    g = np.asarray(grid, dtype=np.float64)
    pairs = _held_out_factors(held_out, lv)
    lo = np.concatenate([p[0].reshape(len(lv), -1) for p in pairs], axis=1)
    hi = np.concatenate([p[1].reshape(len(lv), -1) for p in pairs], axis=1)
    w = np.concatenate(
        [np.full(p[0][0].size, 1.0 / (p[0][0].size * len(pairs))) for p in pairs]
    )
    cov = spread_coverage(lo, hi, w, g)
    c = _best_factor(cov, np.asarray(lv), g)
    return c, cov[:, int(np.searchsorted(g, c))]


def _isotonic_log(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted isotonic fit of ``log values``, rising or falling (better SSE)."""
    from scipy.optimize import isotonic_regression

    x = np.log(values)
    fits = [
        isotonic_regression(x, weights=weights, increasing=inc).x
        for inc in (True, False)
    ]
    sse = [float(np.sum(weights * (x - f) ** 2)) for f in fits]
    return np.exp(fits[int(np.argmin(sse))])


def fit_horizon_spread_factors(
    held_out: Sequence[tuple[ArrayLike, ArrayLike]],
    levels: Sequence[float],
    *,
    min_values: int = MIN_BIN_VALUES,
    grid: ArrayLike = LOG_SPREAD_GRID,
) -> tuple[np.ndarray, dict[str, list[float]]]:
    """One spread factor per simulated step, monotone in the step.

    Steps are grouped from the first into bins of consecutive steps holding at
    least ``min_values`` held-out values (``#forecasts reaching the step × D``;
    a short last bin joins the one before); each bin's factor minimises its
    calibration error over every level (values weigh the same); the bin factors
    are fitted by an isotonic regression of ``log c`` weighted by bin size
    (rising or falling, whichever has the smaller weighted squared error) and
    interpolated linearly between bin centres (mean step), flat outside.

    Args:
        held_out: as :func:`fit_spread_factor_levels`.
        levels: central-interval levels.
        min_values: values per bin (>= 1).
        grid: candidate factors.

    Returns:
        ``(c_h, info)``: ``(H_max,)`` factors for steps ``0 … H_max − 1`` (the
        longest held-out forecast); ``info`` holds the bins' ``start`` step,
        ``centre``, ``values``, ``raw`` factor and ``fitted`` factor.
    """
    lv = _check_levels(levels)
    if isinstance(min_values, bool) or int(min_values) < 1:
        raise MetricInputError(f"min_values must be >= 1, got {min_values!r}")
    g = np.asarray(grid, dtype=np.float64)
    pairs = _held_out_factors(held_out, lv)
    H = max(p[0].shape[1] for p in pairs)
    per_step = [
        int(sum(p[0].shape[2] for p in pairs if p[0].shape[1] > h)) for h in range(H)
    ]
    starts, n = [0], 0
    for h in range(H):
        n += per_step[h]
        if n >= min_values and h + 1 < H:
            starts.append(h + 1)
            n = 0
    if len(starts) > 1 and sum(per_step[starts[-1] :]) < min_values:
        starts.pop()
    edges = [*starts, H]
    raw, centre, size = [], [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        lo = np.concatenate([p[0][:, a:b].reshape(len(lv), -1) for p in pairs], axis=1)
        hi = np.concatenate([p[1][:, a:b].reshape(len(lv), -1) for p in pairs], axis=1)
        cov = spread_coverage(lo, hi, np.full(lo.shape[1], 1.0 / lo.shape[1]), g)
        raw.append(_best_factor(cov, np.asarray(lv), g))
        steps = np.arange(a, b)
        centre.append(float(np.average(steps, weights=per_step[a:b])))
        size.append(float(lo.shape[1]))
    fitted = _isotonic_log(np.asarray(raw), np.asarray(size))
    c_h = np.interp(np.arange(H), centre, fitted)
    info = {
        "start": [float(a) for a in starts],
        "centre": centre,
        "values": size,
        "raw": raw,
        "fitted": fitted.tolist(),
    }
    return c_h, info
