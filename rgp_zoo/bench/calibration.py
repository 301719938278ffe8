r"""Recalibration inside the harness: spread factors fitted on training data only.

A suite that sets ``calibration`` (:class:`CalibrationSettings`) adds to every
probabilistic task a recalibration step that **never reads the test split**:

1. **Calibration forecasts** (:func:`calibration_folds`). ``"tail"``: each
   training sequence of ``T`` frames is cut into its first ``T − n`` frames (the
   *head*) and its last ``n = max(⌈f·T⌉, L + 5)`` (the *tail*), ``f`` =
   ``calibration_fraction``, ``L`` the seed length; a sequence whose head or tail
   would hold fewer than ``L + 5`` frames gives no tail and is kept whole in the
   fit. The preset is fitted on the heads (and the kept whole sequences) with the
   task's train configuration, fit seed and restarts
   (:func:`~rgp_zoo.bench.protocol.fit_preset`), and each tail is
   free-simulated from its first ``L`` frames exactly as a test sequence is
   scored (:func:`~rgp_zoo.bench.protocol.simulate_honest`: the heads'
   statistics, ``num_paths`` paths, the suite's horizon; draws seeded by
   ``calibration/<name>``). ``"loo"``: for each training
   sequence, the preset is fitted on the others and that sequence is simulated
   from its first ``L`` frames (``N`` fits; needs ``N ≥ 2``). With
   ``restart_pooling = "ensemble"`` every refit keeps all its starts and the
   held-out parts are simulated with their pooled paths, as the test sequences
   (:func:`~rgp_zoo.bench.forecasting.predict_pooled`).
2. **Factors** (:mod:`rgp_zoo.metrics.recalibration`), from the calibration
   forecasts in honest units over the channels that move in training (the
   spread-based scores' channels): a single factor ``s`` minimising the
   calibration forecasts' calibration error ``mean_l |coverage_l(s) − l|`` over
   the suite's levels (coverage averaged over calibration sequences, exact for
   every ``s`` on a log grid of 4001 factors from 0.02 to 50; ties: the middle),
   and per simulated step ``h`` a factor ``s_h`` (the same criterion in bins of at
   least 200 values, a monotone isotonic fit in ``log s``, linear between bin
   centres, flat beyond the longest calibration forecast).
3. **Applied unchanged to the test forecasts** (:func:`apply_calibration`): each
   test sequence's honest paths are rescaled about their mean,
   ``ȳ_t + s (y_{s,t} − ȳ_t)`` (resp. ``s_h``), and rescored by
   :func:`~rgp_zoo.bench.scoring.score_paths` exactly as the raw paths. The
   normalisation is affine with a positive scale per channel, so rescaling in
   original or normalised units is the same. The mean path, hence every MSE, is
   unchanged.

Names added to a task's ``metrics`` (and per sequence): ``coverage_cal``
(per level), ``calibration_error_cal``, ``nlpd_cal``, ``crps_cal`` (with ``s``)
and ``coverage_cal_h``, ``calibration_error_cal_h``, ``nlpd_cal_h``,
``crps_cal_h`` (with ``s_h``); ``spread_factor``; in ``per_step``:
``spread_factor_h`` (the factor applied at each test horizon step),
``coverage_per_step``, ``coverage_cal_per_step``, ``coverage_cal_h_per_step``
(``(H, K)``: coverage per step and level, honest units). The record also gets
``calibration_seconds`` (the calibration fits and simulations) and
``calibration`` (method, fraction, the calibration sequences, their raw and
calibrated coverage, the bins). A point forecast (no spread) is not calibrated:
every calibrated score and factor is NaN, and no calibration fit is run.

Cost: ``"tail"`` one more fit on ``1 − f`` of the training frames and one
simulation per calibration sequence; ``"loo"`` ``N`` fits on ``N − 1`` sequences.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rgp_zoo.bench.forecasting import ensemble_of, fit_preset, simulate_honest
from rgp_zoo.bench.scoring import moving_channels, score_paths
from rgp_zoo.bench.units import delayed_batch, mean_or_nan
from rgp_zoo.data.sequence import SequenceBatch
from rgp_zoo.metrics.recalibration import (
    fit_horizon_spread_factors,
    fit_spread_factor_levels,
    rescale_spread,
    rescale_spread_per_step,
)

__all__ = [
    "CALIBRATED_SCORES",
    "CALIBRATION_METHODS",
    "DEFAULT_CALIBRATION_FRACTION",
    "MIN_TAIL_STEPS",
    "Calibration",
    "CalibrationError",
    "CalibrationSettings",
    "apply_calibration",
    "calibration_folds",
    "coverage_per_step",
    "fit_calibration",
    "tail_split",
]

CALIBRATION_METHODS: tuple[str, ...] = ("tail", "loo", "auto")
DEFAULT_CALIBRATION_FRACTION = 0.3
#: simulated frames a tail (and the head left to fit on) must hold beyond the
#: seed window
MIN_TAIL_STEPS = 5
#: scalar scores recomputed on the rescaled paths: ``<name>_cal`` and
#: ``<name>_cal_h`` (``coverage_cal``/``coverage_cal_h`` are per level)
CALIBRATED_SCORES: tuple[str, ...] = ("calibration_error", "nlpd", "crps")
_VARIANTS = ("cal", "cal_h")


class CalibrationError(ValueError):
    """The calibration settings cannot be met by a task's training data."""


@dataclass(frozen=True)
class CalibrationSettings:
    """How a task is recalibrated (the suite's ``calibration`` keys).

    Attributes:
        method: ``"tail"``, ``"loo"`` (see the module docstring) or ``"auto"``:
            ``"loo"`` for training splits of at least two sequences, ``"tail"``
            for a single record (system identification); the method used is
            in each record's ``calibration``.
        fraction: the tail's share of each training sequence (``"tail"`` and
            ``"auto"``), in ``(0, 1)``.
    """

    method: str = "tail"
    fraction: float = DEFAULT_CALIBRATION_FRACTION

    def __post_init__(self) -> None:
        if self.method not in CALIBRATION_METHODS:
            raise CalibrationError(
                f"calibration must be one of {list(CALIBRATION_METHODS)}, got "
                f"{self.method!r}"
            )
        f = self.fraction
        if isinstance(f, bool) or not isinstance(f, int | float) or not 0 < f < 1:
            raise CalibrationError(
                f"calibration_fraction must be a number in (0, 1), got {f!r}"
            )

    def identity(self) -> dict[str, Any]:
        """What a task's result depends on (its hash): the fraction for tails."""
        out: dict[str, Any] = {"calibration": self.method}
        if self.method in ("tail", "auto"):
            out["calibration_fraction"] = float(self.fraction)
        return out

    def resolved(self, train: SequenceBatch) -> str:
        """The method used on ``train``: ``"auto"`` resolved by its size."""
        if self.method != "auto":
            return self.method
        return "loo" if len(train) >= 2 else "tail"


def tail_split(
    train: SequenceBatch, fraction: float, seed_length: int
) -> tuple[list[Any], list[Any], list[Any]]:
    """Cut each training sequence into head and tail (see the module docstring).

    Args:
        train: training sequences, original units.
        fraction: ``f`` in ``(0, 1)``.
        seed_length: ``L``.

    Returns:
        ``(heads, tails, whole)``: the heads and tails of the sequences long
        enough (same order, same names), and the sequences kept whole.

    Raises:
        CalibrationError: no sequence is long enough.
    """
    need = seed_length + MIN_TAIL_STEPS
    heads, tails, whole = [], [], []
    for s in train:
        n = max(math.ceil(fraction * s.T), need)
        if s.T - n >= need:
            heads.append(s.slice(0, s.T - n))
            tails.append(s.slice(s.T - n))
        else:
            whole.append(s)
    if not tails:
        raise CalibrationError(
            f"calibration 'tail' with fraction {fraction:g} needs a training "
            f"sequence of at least {2 * need} frames (head and tail of seed "
            f"length {seed_length} + {MIN_TAIL_STEPS} each); the longest has "
            f"{max(s.T for s in train)} ({len(train)} sequences): use "
            "calibration = 'loo' or a shorter seed"
        )
    return heads, tails, whole


def calibration_folds(
    train: SequenceBatch, settings: CalibrationSettings, seed_length: int
) -> list[tuple[SequenceBatch, SequenceBatch]]:
    """``(fit on, simulate)`` pairs of batches, training data only.

    Raises:
        CalibrationError: no tail is long enough (``"tail"``), fewer than two
            training sequences or none longer than the seed (``"loo"``).
    """
    if settings.resolved(train) == "tail":
        heads, tails, whole = tail_split(train, settings.fraction, seed_length)
        return [(SequenceBatch([*heads, *whole]), SequenceBatch(tails))]
    seqs = list(train)
    if len(seqs) < 2:
        raise CalibrationError(
            f"calibration 'loo' leaves one training sequence out, so it needs at "
            f"least 2; this dataset has {len(seqs)}: use calibration = 'tail'"
        )
    folds = [
        (SequenceBatch(seqs[:k] + seqs[k + 1 :]), SequenceBatch([s]))
        for k, s in enumerate(seqs)
        if s.T > seed_length
    ]
    if not folds:
        raise CalibrationError(
            f"calibration 'loo': no training sequence is longer than the seed "
            f"window {seed_length}"
        )
    return folds


@dataclass
class Calibration:
    """Spread factors fitted on a task's training data.

    Attributes:
        settings: how they were fitted.
        spread_factor: ``s``.
        spread_factor_h: ``(H_c,)`` per simulated step (flat beyond).
        sequences: names of the calibration forecasts.
        coverage_raw: their coverage per level before rescaling.
        coverage: at ``s``.
        coverage_h: at ``s_h``.
        bins: :func:`~rgp_zoo.metrics.recalibration.fit_horizon_spread_factors`'s
            ``info``.
        seconds: wall time of the calibration fits and simulations.
        method: the method used (``settings.method`` with ``"auto"`` resolved).
    """

    settings: CalibrationSettings
    spread_factor: float
    spread_factor_h: np.ndarray
    sequences: list[str]
    coverage_raw: list[float]
    coverage: list[float]
    coverage_h: list[float]
    bins: dict[str, list[float]] = field(default_factory=dict)
    seconds: float = 0.0
    method: str = ""

    def factors_for(self, horizon: int) -> np.ndarray:
        """``s_h`` for steps ``0 … horizon − 1`` (the last one held beyond)."""
        c = np.asarray(self.spread_factor_h, dtype=float)
        return np.concatenate([c[:horizon], np.full(max(0, horizon - c.size), c[-1])])

    def record(self) -> dict[str, Any]:
        """JSON-ready description for the task record."""
        return {
            **self.settings.identity(),
            "method": self.method or self.settings.method,
            "spread_factor": self.spread_factor,
            "sequences": list(self.sequences),
            "coverage_raw": list(self.coverage_raw),
            "coverage": list(self.coverage),
            "coverage_h": list(self.coverage_h),
            "bins": self.bins,
        }


def _moving_held_out(
    sims: list[tuple[np.ndarray, np.ndarray, Any, bool]],
    moving: np.ndarray,
    seed_length: int,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Simulated frames of the moving channels, honest units, finite paths only."""
    out = []
    for paths, truth, honest, _ in sims:
        p = honest.transform_y(paths)[:, seed_length:][..., moving]
        y = honest.transform_y(truth)[seed_length:][..., moving]
        ok = np.isfinite(p).all(axis=(1, 2))
        if ok.sum() >= 2 and np.isfinite(y).all():
            out.append((p[ok], y))
    return out


def fit_calibration(
    architecture: Any,
    preset: Any,
    train: SequenceBatch,
    settings: CalibrationSettings,
    *,
    train_config: Any,
    seed: int,
    num_paths: int,
    horizon: int | None,
    levels: tuple[float, ...],
    restarts: int = 1,
    restart_pooling: str = "best",
) -> Calibration:
    """Fit the spread factors of one task from its training data.

    Args:
        architecture: registry entry.
        preset: the task's preset.
        train: the task's training split, original units.
        settings: method and fraction.
        train_config: the task's (budgeted) train configuration.
        seed: the task seed (the fits use it, as the task's own fit).
        num_paths: S.
        horizon: the suite's cap on simulated steps.
        levels: coverage levels (the criterion's).
        restarts: fit starts, as the task's.
        restart_pooling: as the task's: ``"ensemble"`` simulates each held-out
            part with the pooled paths of all ``restarts`` starts of its refit.

    Raises:
        CalibrationError: see :func:`calibration_folds`, or no calibration
            forecast has a spread (fewer than two finite paths, no moving channel).
    """
    t0 = time.perf_counter()
    held, names = _held_out_forecasts(
        architecture,
        preset,
        train,
        settings,
        train_config=train_config,
        seed=seed,
        num_paths=num_paths,
        horizon=horizon,
        restarts=restarts,
        restart_pooling=restart_pooling,
    )
    if not held:
        raise CalibrationError(
            "no calibration forecast has a spread to rescale (fewer than two "
            "finite paths, or no channel moves in training)"
        )
    s, cov = fit_spread_factor_levels(held, levels)
    s_h, bins = fit_horizon_spread_factors(held, levels)
    cov_h = _mean_coverage(
        [(rescale_spread_per_step(p, s_h[: p.shape[1]]), y) for p, y in held], levels
    )
    return Calibration(
        settings=settings,
        spread_factor=float(s),
        spread_factor_h=np.asarray(s_h, dtype=float),
        sequences=names,
        coverage_raw=_mean_coverage(held, levels),
        coverage=[float(c) for c in cov],
        coverage_h=cov_h,
        bins=bins,
        seconds=time.perf_counter() - t0,
        method=settings.resolved(train),
    )


def _held_out_forecasts(
    architecture: Any,
    preset: Any,
    train: SequenceBatch,
    settings: CalibrationSettings,
    *,
    train_config: Any,
    seed: int,
    num_paths: int,
    horizon: int | None,
    restarts: int,
    restart_pooling: str,
) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[str]]:
    """Fit on each fold and simulate its held-out part.

    Returns:
        ``(held, names)``: the pairs of :func:`_moving_held_out` over every fold,
        and the names of the simulated sequences.
    """
    L = preset.protocol.seed_length
    held: list[tuple[np.ndarray, np.ndarray]] = []
    names: list[str] = []
    for fit_on, simulate in calibration_folds(train, settings, L):
        fitted, starts, *_ = fit_preset(
            architecture,
            preset,
            fit_on,
            train_config=train_config,
            seed=seed,
            restarts=restarts,
        )
        sims = simulate_honest(
            architecture,
            fitted,
            preset,
            fit_on,
            simulate,
            seed=seed,
            num_paths=num_paths,
            horizon=horizon,
            seed_prefix="calibration/",
            ensemble=ensemble_of(starts, restart_pooling),
        )
        moving = moving_channels(delayed_batch(fit_on, preset.protocol))
        held += _moving_held_out(sims, moving, L)
        names += [s.name for s in simulate]
    return held, names


def _mean_coverage(
    pairs: list[tuple[np.ndarray, np.ndarray]], levels: tuple[float, ...]
) -> list[float]:
    """Interval coverage per level, averaged over the ``(paths, truth)`` pairs."""
    from rgp_zoo.metrics.calibration import interval_coverage

    return np.mean(
        [list(interval_coverage(p, y, levels).values()) for p, y in pairs], axis=0
    ).tolist()


def coverage_per_step(
    paths: np.ndarray,
    truth: np.ndarray,
    seed_length: int,
    normaliser: Any,
    *,
    moving: np.ndarray,
    levels: tuple[float, ...],
) -> np.ndarray:
    """Coverage per simulated step and level over the moving channels: ``(H, K)``.

    The same intervals as :func:`~rgp_zoo.metrics.calibration.interval_coverage`
    (sample quantiles, bounds inclusive), in ``normaliser``'s units.
    """
    moving = np.asarray(moving, dtype=bool)
    H = truth.shape[0] - seed_length
    if not moving.any():
        return np.full((H, len(levels)), np.nan)
    p = normaliser.transform_y(np.asarray(paths, float))[:, seed_length:][..., moving]
    y = normaliser.transform_y(np.asarray(truth, float))[seed_length:][..., moving]
    probs = np.concatenate([[(1 - lv) / 2, (1 + lv) / 2] for lv in levels])
    q = np.quantile(p, probs, axis=0)
    return np.stack(
        [
            np.mean((y >= q[2 * k]) & (y <= q[2 * k + 1]), axis=-1)
            for k in range(len(levels))
        ],
        axis=-1,
    )


def apply_calibration(
    result: Any,
    calibration: Calibration | None,
    *,
    preset: Any,
    train: SequenceBatch,
    levels: tuple[float, ...],
) -> None:
    """Add the calibrated scores of ``result``'s test forecasts in place.

    Args:
        result: a :class:`~rgp_zoo.bench.protocol.ProtocolResult` of the task.
        calibration: its factors; ``None`` (a point forecast): every calibrated
            score NaN.
        preset: the task's preset (seed length, input delay).
        train: the training split (moving channels), original units.
        levels: coverage levels.
    """
    L = preset.protocol.seed_length
    moving = moving_channels(delayed_batch(train, preset.protocol))
    tally = _CalibratedScores(levels=levels, moving=moving, seed_length=L)
    if len(result.samples) != len(result.normalisers):
        raise CalibrationError(
            f"{len(result.normalisers)} test sequences but {len(result.samples)} "
            "distinct names: calibrated scores need unique test sequence names"
        )
    h_max = 0
    for i, (paths, truth) in enumerate(result.samples.values()):
        h_max = max(h_max, truth.shape[0] - L)
        honest = result.normalisers[i]["honest"]
        if calibration is None:
            tally.add_nan(truth.shape[0] - L)
        else:
            tally.add(paths, truth, honest, calibration)
    tally.write(result, calibration, h_max)


@dataclass
class _CalibratedScores:
    """The calibrated scores of a task's test sequences, gathered one by one.

    ``seq``: per-sequence values by score name (``coverage_cal``, ``mse_cal`` …);
    ``steps``: per-sequence ``(H, K)`` coverage per step, raw and calibrated.
    """

    levels: tuple[float, ...]
    moving: np.ndarray
    seed_length: int
    seq: dict[str, list[Any]] = field(init=False)
    steps: dict[str, list[np.ndarray]] = field(init=False)

    def __post_init__(self) -> None:
        """Empty lists for every score."""
        self.seq = {}
        for v in _VARIANTS:
            self.seq[f"coverage_{v}"] = []
            for k in CALIBRATED_SCORES:
                self.seq[f"{k}_{v}"] = []
        self.steps = {
            "coverage_per_step": [],
            "coverage_cal_per_step": [],
            "coverage_cal_h_per_step": [],
        }

    def add_nan(self, H: int) -> None:
        """A sequence of ``H`` simulated steps without factors: NaN everywhere."""
        nan, K = float("nan"), len(self.levels)
        for v in _VARIANTS:
            self.seq[f"coverage_{v}"].append([nan] * K)
            for k in CALIBRATED_SCORES:
                self.seq[f"{k}_{v}"].append(nan)
        for k in self.steps:
            self.steps[k].append(np.full((H, K), nan))

    def add(
        self,
        paths: np.ndarray,
        truth: np.ndarray,
        honest: Any,
        calibration: Calibration,
    ) -> None:
        """Score one sequence's paths rescaled by each variant's factors."""
        nan, K, L = float("nan"), len(self.levels), self.seed_length
        H = truth.shape[0] - L
        score = dict(moving=self.moving, levels=self.levels)
        self.steps["coverage_per_step"].append(
            coverage_per_step(paths, truth, L, honest, **score)
        )
        scaled = {
            "cal": np.concatenate(
                [paths[:, :L], rescale_spread(paths[:, L:], calibration.spread_factor)],
                axis=1,
            ),
            "cal_h": rescale_spread_per_step(paths, calibration.factors_for(H), L),
        }
        for v, p in scaled.items():
            if not np.isfinite(p).all():
                sc = None
            else:
                sc = score_paths(p, truth, L, honest, **score)
            self.seq[f"coverage_{v}"].append(sc.coverage if sc else [nan] * K)
            for k in CALIBRATED_SCORES:
                self.seq[f"{k}_{v}"].append(float(getattr(sc, k)) if sc else nan)
            self.steps[f"coverage_{v}_per_step"].append(
                coverage_per_step(p, truth, L, honest, **score)
                if sc
                else np.full((H, K), nan)
            )

    def write(self, result: Any, calibration: Calibration | None, h_max: int) -> None:
        """Means over the sequences into ``result`` (as the raw scores)."""
        nan, K = float("nan"), len(self.levels)
        for k, v in self.seq.items():
            if k.startswith("coverage_"):
                result.metrics[k] = np.asarray(v, float).reshape(-1, K).mean(0).tolist()
            else:
                result.metrics[k] = mean_or_nan(v)
            result.per_sequence[k] = v
        result.metrics["spread_factor"] = (
            calibration.spread_factor if calibration else nan
        )
        for k, arrs in self.steps.items():
            result.per_step[k] = [
                list(row) for row in np.asarray(_per_step_levels(arrs, K)).tolist()
            ]
        result.per_step["spread_factor_h"] = (
            calibration.factors_for(h_max).tolist() if calibration else [nan] * h_max
        )
        result.calibration = calibration.record() if calibration else None
        result.calibration_seconds = calibration.seconds if calibration else None


def _per_step_levels(arrs: list[np.ndarray], K: int) -> np.ndarray:
    """Mean over sequences per step and level, ``(H_max, K)`` (NaN past ends)."""
    h_max = max((a.shape[0] for a in arrs), default=0)
    padded = np.full((len(arrs), h_max, K), np.nan)
    for j, a in enumerate(arrs):
        padded[j, : a.shape[0]] = a
    out = np.full((h_max, K), np.nan)
    ok = ~np.all(np.isnan(padded), axis=0)
    n = np.sum(~np.isnan(padded), axis=0)
    out[ok] = np.nansum(padded, axis=0)[ok] / n[ok]
    return out
