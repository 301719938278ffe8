"""Score one free-simulation forecast: every metric the bench reports, in one call.

A forecast is ``S`` sample paths ``(S, T, D)`` whose first ``seed_length`` steps are
the true seed frames, and ``H = T − seed_length`` simulated steps. Scores:

* ``mse`` — the honest headline: mean path vs truth over the ``H`` forecast steps
  only; ``rmse = sqrt(mse)``.
* ``mse_thesis`` — the reference thesis's convention (Table 4.1): mean over all
  ``T·D`` entries *including* the seed frames, where the prediction is the truth.
  With an exact seed, ``mse_thesis = mse · H / T``.
* ``nlpd``, ``crps``, ``coverage``, ``calibration_error`` over the forecast steps
  (see :mod:`rgp_zoo.metrics.calibration`); ``mse_per_step`` and ``crps_per_step``
  ``(H,)``.

Point forecasters (``deterministic=True``, one path) have no predictive spread:
NLPD, coverage and calibration error are NaN ("not applicable"), never made up;
their CRPS is the absolute error, which is the CRPS of a point forecast.

Cost: ``O(S·H·D·log S)``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from rgp_zoo.metrics.calibration import (
    DEFAULT_LEVELS,
    DEFAULT_VAR_FLOOR,
    _check_levels,
    calibration_error,
    crps_ensemble_per_element,
    interval_coverage,
    nlpd_from_samples,
)
from rgp_zoo.metrics.point import MetricInputError, _as_float_array, mse, mse_per_step

if TYPE_CHECKING:
    from rgp_zoo.core.prediction import Prediction
    from rgp_zoo.data.sequence import Sequence

__all__ = ["ForecastScores", "score_forecast", "score_prediction"]


@dataclass(frozen=True)
class ForecastScores:
    """All scores of one forecast (orientations in :data:`~rgp_zoo.metrics.METRICS`).

    Attributes:
        mse: forecast steps only (seed excluded), mean path.
        mse_thesis: all ``T·D`` entries, seed frames included.
        rmse: ``sqrt(mse)``.
        nlpd: per observation, Gaussian moment match (NaN if deterministic).
        crps: per observation, fair ensemble estimator.
        coverage: ``{level: coverage}`` (NaN values if deterministic).
        calibration_error: mean ``|coverage − level|`` (NaN if deterministic).
        mse_per_step: ``(H,)``.
        crps_per_step: ``(H,)``.
        horizon: ``H``.
        num_paths: ``S``.
        deterministic: whether it was scored as a point forecast.
    """

    mse: float
    mse_thesis: float
    rmse: float
    nlpd: float
    crps: float
    coverage: dict[float, float]
    calibration_error: float
    mse_per_step: np.ndarray
    crps_per_step: np.ndarray
    horizon: int
    num_paths: int
    deterministic: bool

    def as_dict(self) -> dict[str, float]:
        """Scalar scores keyed by registry name (coverage as ``coverage_90`` …)."""
        out: dict[str, float] = {
            "mse": self.mse,
            "mse_thesis": self.mse_thesis,
            "rmse": self.rmse,
            "nlpd": self.nlpd,
            "crps": self.crps,
            "calibration_error": self.calibration_error,
        }
        for level, cov in self.coverage.items():
            out[f"coverage_{round(100 * level)}"] = cov
        return out


def score_forecast(
    samples: ArrayLike,
    truth: ArrayLike,
    seed_length: int,
    *,
    levels: Iterable[float] = DEFAULT_LEVELS,
    var_floor: float = DEFAULT_VAR_FLOOR,
    deterministic: bool = False,
) -> ForecastScores:
    """Score sample paths against the true sequence.

    Args:
        samples: sample paths ``(S, T, D)``; steps ``< seed_length`` are the seed.
        truth: the true sequence ``(T, D)``, same units as ``samples``.
        seed_length: leading true frames, ``0 <= seed_length < T``.
        levels: central-interval levels for coverage.
        var_floor: NLPD variance clamp (squared units of ``y``).
        deterministic: a point forecast (``S`` must be 1): spread-based scores are
            NaN.

    Returns:
        A :class:`ForecastScores`.

    Raises:
        MetricInputError: (a ``ValueError``) bad shapes, ``seed_length`` leaving no
            forecast step, ``S = 1`` for a probabilistic forecast or ``S > 1`` for a
            deterministic one, or non-finite values.
    """
    s, y, seed_length = _checked_inputs(samples, truth, seed_length, deterministic)
    n_paths, t_total, _ = s.shape
    lv = _check_levels(levels)

    horizon = t_total - seed_length
    fs, fy = s[:, seed_length:], y[seed_length:]
    mean_path = fs.mean(axis=0)
    crps_el = crps_ensemble_per_element(fs, fy, fair=True)
    headline = mse(mean_path, fy)
    if deterministic:
        nlpd = float("nan")
        coverage = {level: float("nan") for level in lv}
        cal = float("nan")
    else:
        nlpd = nlpd_from_samples(fs, fy, var_floor)
        coverage = interval_coverage(fs, fy, lv)
        cal = calibration_error(coverage)
    return ForecastScores(
        mse=headline,
        mse_thesis=mse(s.mean(axis=0), y),
        rmse=float(np.sqrt(headline)),
        nlpd=nlpd,
        crps=float(np.mean(crps_el)),
        coverage=coverage,
        calibration_error=cal,
        mse_per_step=mse_per_step(mean_path, fy),
        crps_per_step=crps_el.mean(axis=1),
        horizon=horizon,
        num_paths=n_paths,
        deterministic=bool(deterministic),
    )


def _checked_inputs(
    samples: ArrayLike, truth: ArrayLike, seed_length: int, deterministic: bool
) -> tuple[np.ndarray, np.ndarray, int]:
    """``samples``, ``truth`` as float arrays and ``seed_length`` as an int, checked.

    Raises:
        MetricInputError: as :func:`score_forecast` says (all but the levels).
    """
    s = _as_float_array(samples, "samples", 3)
    y = _as_float_array(truth, "truth", 2)
    if s.shape[1:] != y.shape:
        raise MetricInputError(
            f"samples (S, T, D) and truth (T, D) disagree: samples {s.shape} has "
            f"(T, D) = {s.shape[1:]}, truth has {y.shape}"
        )
    n_paths, t_total, _ = s.shape
    if isinstance(seed_length, bool) or int(seed_length) != seed_length:
        raise MetricInputError(f"seed_length must be an integer, got {seed_length!r}")
    seed_length = int(seed_length)
    if not 0 <= seed_length < t_total:
        raise MetricInputError(
            f"seed_length must satisfy 0 <= seed_length < T = {t_total} so that at "
            f"least one step is forecast, got {seed_length}"
        )
    if deterministic and n_paths != 1:
        raise MetricInputError(
            "a deterministic (point) forecast has exactly S = 1 path, got "
            f"S = {n_paths}"
        )
    if not deterministic and n_paths < 2:
        raise MetricInputError(
            "a probabilistic forecast needs S >= 2 sample paths, got S = 1; pass "
            "deterministic=True for a point forecast"
        )
    if not np.all(np.isfinite(s)):
        bad = np.argwhere(~np.isfinite(s))[0]
        raise MetricInputError(
            f"samples hold {int(np.sum(~np.isfinite(s)))} non-finite value(s); first "
            f"at (path, step, channel) = {tuple(int(i) for i in bad)}"
        )
    if not np.all(np.isfinite(y)):
        raise MetricInputError("truth holds non-finite values")
    return s, y, seed_length


def score_prediction(
    prediction: Prediction,
    truth: ArrayLike | Sequence,
    **kwargs: Any,
) -> ForecastScores:
    """Score a :class:`~rgp_zoo.core.prediction.Prediction` (thin wrapper).

    Scores are in the prediction's units: for original units pass
    ``prediction.in_original_units()`` and the un-normalised truth.

    Args:
        prediction: the forecast; its ``seed_length`` and ``deterministic`` are
            used.
        truth: the true outputs ``(T', D)`` (or a ``Sequence``, whose ``y`` is
            used) with ``T' >= prediction.T``; only the first ``prediction.T``
            steps are scored (a forecast may stop before the sequence ends).
        **kwargs: ``levels`` and ``var_floor`` of :func:`score_forecast`.

    Raises:
        MetricInputError: truth shorter than the prediction, or as
            :func:`score_forecast`.
    """
    if "deterministic" in kwargs or "seed_length" in kwargs:
        raise TypeError(
            "score_prediction takes seed_length and deterministic from the "
            "Prediction; do not pass them"
        )
    y = getattr(truth, "y", truth)
    y = _as_float_array(y, "truth", 2)
    if y.shape[0] < prediction.T:
        raise MetricInputError(
            f"truth has T = {y.shape[0]} steps but the prediction has "
            f"T = {prediction.T} (seed {prediction.seed_length} + horizon)"
        )
    return score_forecast(
        prediction.samples,
        y[: prediction.T],
        prediction.seed_length,
        deterministic=prediction.deterministic,
        **kwargs,
    )
