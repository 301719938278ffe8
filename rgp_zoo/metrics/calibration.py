r"""Probabilistic scores: NLPD, CRPS, central-interval coverage, calibration error.

Everything is reported **per observation** (mean over the ``T·D`` scalar
predictions), never summed (STYLE §5).

* **NLPD** of a Gaussian predictive ``N(m, v)`` at ``y``:
  :math:`\tfrac12\log(2\pi v) + \tfrac{(y-m)^2}{2v}` (nats per observation). From
  sample paths the predictive is moment matched per step and channel
  (:func:`nlpd_from_samples`); the variance is clamped from below at ``var_floor``
  so a collapsed ensemble gives a large, finite score.
* **CRPS** :math:`= \mathbb E|X-y| - \tfrac12\mathbb E|X-X'|` (units of ``y``).
  Closed form for a Gaussian (Gneiting & Raftery 2007, eq. 21):
  :math:`\sigma\,[z(2\Phi(z)-1) + 2\varphi(z) - 1/\sqrt\pi]`,
  :math:`z=(y-m)/\sigma`. From an ensemble of ``S`` samples the *fair* estimator
  (Ferro 2014) divides the pair term by ``S(S-1)`` instead of ``S^2``, which makes
  it unbiased for the CRPS of the distribution the samples come from. The pair sum
  is computed in ``O(S log S)`` by sorting:
  :math:`\sum_{i<j}|x_i-x_j| = \sum_k (2k-S+1)\,x_{(k)}` (0-based order
  statistics). With ``S = 1`` the pair term vanishes and the CRPS is the absolute
  error — the correct CRPS of a point forecast.
* **Coverage** of the central ``level`` interval ``[q_{(1-l)/2}, q_{(1+l)/2}]`` of
  the sample quantiles (NumPy's default linear interpolation), bounds inclusive;
  the target is the nominal level itself.
* **Calibration error** :math:`=\operatorname{mean}_l |\mathrm{coverage}_l - l|`.

Cost: ``O(S·T·D·log S)`` for the ensemble scores, ``O(T·D)`` for the Gaussian ones.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import ndtr

from rgp_zoo.metrics.point import (
    MetricInputError,
    _as_float_array,
    _check_same_shape,
)

__all__ = [
    "DEFAULT_LEVELS",
    "DEFAULT_VAR_FLOOR",
    "calibration_error",
    "crps_ensemble",
    "crps_ensemble_per_element",
    "crps_gaussian",
    "crps_gaussian_per_element",
    "gaussian_nlpd",
    "gaussian_nlpd_per_element",
    "interval_coverage",
    "nlpd_from_samples",
]

#: central-interval levels scored by default
DEFAULT_LEVELS: tuple[float, ...] = (0.5, 0.8, 0.9, 0.95)
#: lower clamp on predictive variances in NLPD (in squared units of ``y``)
DEFAULT_VAR_FLOOR: float = 1e-6

_LOG_2PI = float(np.log(2.0 * np.pi))
_INV_SQRT_PI = float(1.0 / np.sqrt(np.pi))


def _check_var_floor(var_floor: float) -> float:
    floor = float(var_floor)
    if not (np.isfinite(floor) and floor >= 0.0):
        raise MetricInputError(
            f"var_floor must be a finite number >= 0, got {var_floor}"
        )
    return floor


def _samples_and_truth(
    samples: ArrayLike, truth: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    s = _as_float_array(samples, "samples", 3)
    y = _as_float_array(truth, "truth", 2)
    if s.shape[1:] != y.shape:
        raise MetricInputError(
            f"samples (S, T, D) and truth (T, D) disagree: samples {s.shape} has "
            f"(T, D) = {s.shape[1:]}, truth has {y.shape}"
        )
    return s, y


# --------------------------------------------------------------------------- NLPD


def gaussian_nlpd_per_element(
    mean: ArrayLike,
    var: ArrayLike,
    truth: ArrayLike,
    var_floor: float = DEFAULT_VAR_FLOOR,
) -> np.ndarray:
    """Negative log density of ``truth`` under ``N(mean, max(var, var_floor))``.

    Args:
        mean: predictive means ``(T, D)``.
        var: predictive variances ``(T, D)``, ``>= 0``.
        truth: observed values ``(T, D)``.
        var_floor: variances are **clamped** from below, ``v = max(var, var_floor)``
            (not added), so a well-spread forecast is scored exactly.

    Returns:
        ``(T, D)`` array of NLPD values in nats.

    Raises:
        MetricInputError: shapes differ, negative variances, invalid floor, or a
            zero variance left after flooring (``var_floor = 0``).
    """
    m = _as_float_array(mean, "mean", 2)
    v = _as_float_array(var, "var", 2)
    y = _as_float_array(truth, "truth", 2)
    _check_same_shape(m, y, "mean", "truth")
    _check_same_shape(v, y, "var", "truth")
    if np.any(v < 0):
        raise MetricInputError(
            f"var must be >= 0, found minimum {float(np.min(v))}"
        )
    v = np.maximum(v, _check_var_floor(var_floor))
    if np.any(v == 0):
        raise MetricInputError(
            "a predictive variance is 0 and var_floor is 0; the NLPD is infinite — "
            "use var_floor > 0"
        )
    return 0.5 * (_LOG_2PI + np.log(v) + (y - m) ** 2 / v)


def gaussian_nlpd(
    mean: ArrayLike,
    var: ArrayLike,
    truth: ArrayLike,
    var_floor: float = DEFAULT_VAR_FLOOR,
) -> float:
    """Mean NLPD per observation of Gaussian predictives (lower is better, nats).

    Args:
        mean: predictive means ``(T, D)``.
        var: predictive variances ``(T, D)``; clamped at ``var_floor`` from below
            (see :func:`gaussian_nlpd_per_element`).
        truth: observed values ``(T, D)``.
        var_floor: the variance clamp (default ``1e-6``).

    Returns:
        The mean over all ``T·D`` entries.
    """
    return float(np.mean(gaussian_nlpd_per_element(mean, var, truth, var_floor)))


def nlpd_from_samples(
    samples: ArrayLike, truth: ArrayLike, var_floor: float = DEFAULT_VAR_FLOOR
) -> float:
    """NLPD per observation of the Gaussian moment match of sample paths.

    Per step and channel the predictive is ``N(mean_s x, var_s x)`` with the
    unbiased sample variance (``ddof = 1``, as
    :attr:`rgp_zoo.core.prediction.Prediction.var`), clamped at ``var_floor``.

    Args:
        samples: sample paths ``(S, T, D)`` with ``S >= 2``.
        truth: observed values ``(T, D)``.
        var_floor: the variance clamp (default ``1e-6``).

    Returns:
        Mean NLPD over the ``T·D`` entries (lower is better, nats/observation).

    Raises:
        MetricInputError: bad shapes or fewer than two sample paths.
    """
    s, y = _samples_and_truth(samples, truth)
    if s.shape[0] < 2:
        raise MetricInputError(
            f"nlpd_from_samples needs S >= 2 sample paths to estimate a variance, got "
            f"S = {s.shape[0]} (score point forecasts with deterministic=True)"
        )
    return gaussian_nlpd(s.mean(axis=0), s.var(axis=0, ddof=1), y, var_floor)


# --------------------------------------------------------------------------- CRPS


def crps_gaussian_per_element(
    mean: ArrayLike, std: ArrayLike, truth: ArrayLike
) -> np.ndarray:
    """Closed-form CRPS of ``N(mean, std²)`` at ``truth``, element-wise.

    Args:
        mean: predictive means ``(T, D)``.
        std: predictive standard deviations ``(T, D)``, ``>= 0``; ``std = 0``
            gives the limit ``|truth − mean|``.
        truth: observed values ``(T, D)``.

    Returns:
        ``(T, D)`` CRPS values in units of ``y``.
    """
    m = _as_float_array(mean, "mean", 2)
    sd = _as_float_array(std, "std", 2)
    y = _as_float_array(truth, "truth", 2)
    _check_same_shape(m, y, "mean", "truth")
    _check_same_shape(sd, y, "std", "truth")
    if np.any(sd < 0):
        raise MetricInputError(f"std must be >= 0, found minimum {float(np.min(sd))}")
    err = y - m
    positive = sd > 0
    safe_sd = np.where(positive, sd, 1.0)
    z = err / safe_sd
    pdf = np.exp(-0.5 * z**2) / np.sqrt(2.0 * np.pi)
    closed = safe_sd * (z * (2.0 * ndtr(z) - 1.0) + 2.0 * pdf - _INV_SQRT_PI)
    return np.where(positive, closed, np.abs(err))


def crps_gaussian(mean: ArrayLike, std: ArrayLike, truth: ArrayLike) -> float:
    """Mean closed-form Gaussian CRPS per observation (lower is better).

    Args:
        mean: predictive means ``(T, D)``.
        std: predictive standard deviations ``(T, D)``.
        truth: observed values ``(T, D)``.
    """
    return float(np.mean(crps_gaussian_per_element(mean, std, truth)))


def crps_ensemble_per_element(
    samples: ArrayLike, truth: ArrayLike, fair: bool = True
) -> np.ndarray:
    """Ensemble CRPS per step and channel, ``O(S log S)`` by sorting.

    Args:
        samples: ensemble ``(S, T, D)``.
        truth: observed values ``(T, D)``.
        fair: the unbiased estimator (pair term over ``S(S−1)``) when True, the
            plug-in CRPS of the empirical distribution (over ``S²``) when False.
            Identical for ``S = 1`` (absolute error).

    Returns:
        ``(T, D)`` CRPS values in units of ``y``.
    """
    s, y = _samples_and_truth(samples, truth)
    n = s.shape[0]
    abs_term = np.mean(np.abs(s - y[None]), axis=0)
    if n == 1:
        return abs_term
    xs = np.sort(s, axis=0)
    weights = 2.0 * np.arange(n) - n + 1.0  # (S,)
    pair_sum = np.tensordot(weights, xs, axes=(0, 0))  # Σ_{i<j} |x_i − x_j|, (T, D)
    # ½ E|X − X'| = ½ · 2·pair_sum / (S² or S(S−1))
    denom = n * (n - 1) if fair else n * n
    return abs_term - pair_sum / denom


def crps_ensemble(samples: ArrayLike, truth: ArrayLike, fair: bool = True) -> float:
    """Mean ensemble CRPS per observation (lower is better).

    Args:
        samples: ensemble ``(S, T, D)``.
        truth: observed values ``(T, D)``.
        fair: use the unbiased ("fair") estimator (default).
    """
    return float(np.mean(crps_ensemble_per_element(samples, truth, fair=fair)))


# ----------------------------------------------------------------- coverage


def _check_levels(levels: Iterable[float]) -> tuple[float, ...]:
    out = tuple(float(level) for level in levels)
    if not out:
        raise MetricInputError("levels must hold at least one level in (0, 1)")
    bad = [level for level in out if not 0.0 < level < 1.0]
    if bad:
        raise MetricInputError(f"levels must lie in (0, 1), got {bad}")
    if len(set(out)) != len(out):
        raise MetricInputError(f"levels must be distinct, got {out}")
    return out


def interval_coverage(
    samples: ArrayLike,
    truth: ArrayLike,
    levels: Iterable[float] = DEFAULT_LEVELS,
) -> dict[float, float]:
    """Fraction of true values inside the central sample-quantile intervals.

    Args:
        samples: sample paths ``(S, T, D)``, ``S >= 2``.
        truth: observed values ``(T, D)``.
        levels: nominal central-interval levels in ``(0, 1)``.

    Returns:
        ``{level: coverage}`` with coverage in ``[0, 1]`` over the ``T·D`` entries;
        the ideal value is the level itself (orientation "target").

    Raises:
        MetricInputError: bad shapes, fewer than two paths, or invalid levels.
    """
    s, y = _samples_and_truth(samples, truth)
    lv = _check_levels(levels)
    if s.shape[0] < 2:
        raise MetricInputError(
            f"interval_coverage needs S >= 2 sample paths, got S = {s.shape[0]}"
        )
    probs = np.concatenate([[(1 - level) / 2, (1 + level) / 2] for level in lv])
    q = np.quantile(s, probs, axis=0)  # (2L, T, D)
    out: dict[float, float] = {}
    for i, level in enumerate(lv):
        lo, hi = q[2 * i], q[2 * i + 1]
        out[level] = float(np.mean((y >= lo) & (y <= hi)))
    return out


def calibration_error(coverage: Mapping[float, float]) -> float:
    """Mean absolute gap between empirical and nominal coverage (lower is better).

    Args:
        coverage: ``{level: coverage}`` as returned by :func:`interval_coverage`.

    Returns:
        ``mean_l |coverage_l − l|`` in ``[0, 1]``; NaN if any coverage is NaN.
    """
    if not coverage:
        raise MetricInputError("calibration_error needs at least one coverage level")
    _check_levels(coverage.keys())
    gaps = [abs(float(c) - float(level)) for level, c in coverage.items()]
    return float(np.mean(gaps))
