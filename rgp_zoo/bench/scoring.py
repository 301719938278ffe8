"""One scoring path: forecasts in original units, scored under a stated convention.

Every forecast reaches this module as sample paths in the data's **original units**
(degrees and ASF lengths for mocap, the record's units for sysid). Each metric is
then computed by one function per convention, so that rows of one table share units
whatever normalisation a preset trained with:

* **honest** — each test sequence is normalised with the *training* statistics of
  the dataset being scored: the pooled training sequences of the test sequence's
  class when the sequences carry labels (walk-training statistics for a walk
  sequence, run-training for a run sequence, also for a preset trained on walk and
  run together), the pooled training set otherwise. Simulated frames only.
* **thesis** — each test sequence is normalised by its *own* per-channel
  statistics and the seed frames are counted (Table 4.1 of the reference thesis).

Channels that never move in training (zero training variance: in CMU mocap the
clavicles and fingers) carry no information about spread: NLPD, CRPS, coverage and
calibration error leave them out (a constant channel would count as perfectly
covered). The MSEs keep every channel, as the thesis did: a forecast that keeps a
constant channel constant adds nothing to them. The number left out is reported
(``channels_excluded``).

**Plausibility** (mocap with a skeleton, :func:`score_plausibility`): scores that a
frozen pose or an averaged path cannot win, every one on the simulated frames in
original units, beside the recorded test frames' value on the same frames:

* ``foot_skate_path_median`` — each sample path's foot skate (cm/s,
  :func:`rgp_zoo.data.mocap.plausibility.foot_skate`, the ground at the
  :data:`~rgp_zoo.data.mocap.plausibility.GROUND_PERCENTILE`-th percentile of
  that path's foot heights), median over paths: the headline. Paths with no
  contact step are left out of the median.
* ``foot_skate_mean_path`` — the mean path's, same ground rule (the mean of many
  paths averages the gait away: a second column, not the headline).
* ``foot_skate_recorded`` — the recorded test frames', same rule and frame rate.
* ``joint_speed_ratio`` — per path, the mean absolute frame-to-frame change of the
  joint-angle channels that move in training (wrapped into ±180°) over the
  recorded frames'; median over paths. 1: as lively as the recording; 0: frozen;
  well above 1: jitter. ``joint_speed_ratio_late`` — the same over the second
  half of the simulated frames (a forecast that decays to a still pose).
* ``hip_swing_ratio`` — per path, the std of ``lfemur.rx``/``rfemur.rx`` over the
  simulated frames over the recorded frames', median over paths.
* ``motion_frozen`` — 1 when ``joint_speed_ratio`` or ``joint_speed_ratio_late``
  is below :data:`FROZEN_SPEED_RATIO` (0.2) (:func:`is_frozen`), else 0: a
  forecast so flagged is never the best of a plausibility column.

The old ``foot_skate``/``foot_skate_truth`` (mean path and recorded frames, the
ground at the lowest foot point) are kept unchanged for committed results.

Cost: ``O(S·T·D·log S)`` per sequence (the CRPS sort); plausibility adds forward
kinematics of ``S·H`` frames (about 50 µs a frame).
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from rgp_zoo.data.normalise import Normaliser, fit_normalisers
from rgp_zoo.data.sequence import SequenceBatch
from rgp_zoo.metrics import score_forecast

__all__ = [
    "CONVENTIONS",
    "FROZEN_SPEED_RATIO",
    "PLAUSIBILITY_SCORES",
    "SequenceScore",
    "is_frozen",
    "moving_channels",
    "score_paths",
    "score_plausibility",
    "scoring_normalisers",
    "sequence_seed",
]

Convention = Literal["honest", "thesis"]
CONVENTIONS: tuple[str, ...] = ("honest", "thesis")

# a channel whose training std is below this fraction of its scale (1 + |mean|)
# is constant: CMU's unused channels are exactly constant (std 0), real motion
# channels move by more than 1e-3 degrees
_CONSTANT_RTOL = 1e-9

#: a forecast whose joints move at under this fraction of the recorded frames'
#: angular speed (over the whole forecast or its second half) is frozen. A
#: zero-velocity forecast scores 0; a real training trial of subject 35 scored
#: as the "forecast" of each test trial scores 1.05-1.13 (walking, 30 Hz) and
#: 0.73-1.32 (running; either half), so 0.2 is far from both
FROZEN_SPEED_RATIO = 0.2

#: what :func:`score_plausibility` returns (the names in records and results.nc)
PLAUSIBILITY_SCORES: tuple[str, ...] = (
    "foot_skate_path_median",
    "foot_skate_mean_path",
    "foot_skate_recorded",
    "joint_speed_ratio",
    "joint_speed_ratio_late",
    "hip_swing_ratio",
    "motion_frozen",
)


def sequence_seed(task_seed: int, sequence_name: str) -> int:
    """The simulation seed of one test sequence, from the task seed and its name.

    A stable hash, so a sequence's draws do not depend on its position in the
    batch (nor on which other sequences are scored with it).

    Returns:
        An integer in ``[0, 2**31)``.
    """
    digest = hashlib.sha256(f"{int(task_seed)}/{sequence_name}".encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def moving_channels(train: SequenceBatch) -> np.ndarray:
    """Output channels that move in training: ``(D_y,)`` bool.

    A channel is constant when its pooled training std is zero up to rounding
    (``std <= 1e-9 · (1 + |mean|)``).
    """
    y = np.concatenate([np.asarray(s.y, dtype=np.float64) for s in train], axis=0)
    mean, std = y.mean(axis=0), y.std(axis=0)
    return std > _CONSTANT_RTOL * (1.0 + np.abs(mean))


def scoring_normalisers(
    train: SequenceBatch, test: SequenceBatch, convention: Convention
) -> list[Normaliser]:
    """One normaliser per test sequence: the units a convention scores in.

    Args:
        train: the training split, original units.
        test: the sequences to score, original units.
        convention: ``"honest"`` (training statistics of the sequence's class, or
            of the whole training set when unlabelled) or ``"thesis"`` (each
            sequence's own statistics).

    Raises:
        ValueError: an unknown convention.
    """
    if convention == "thesis":
        return fit_normalisers(test, "per_sequence", normalise_u=False)
    if convention != "honest":
        raise ValueError(f"unknown convention {convention!r}; valid: {CONVENTIONS}")
    train_labels = {s.label for s in train}
    if all(s.label is not None and s.label in train_labels for s in test) and all(
        s.label is not None for s in train
    ):
        return fit_normalisers(test, "per_class", reference=train, normalise_u=False)
    return fit_normalisers(test, "global", reference=train, normalise_u=False)


@dataclass(frozen=True)
class SequenceScore:
    """Scores of one forecast in one convention's units.

    Attributes:
        mse: mean path vs truth over the simulated steps, every channel.
        mse_thesis: over every frame (seed frames included), every channel.
        rmse: ``sqrt(mse)``.
        nlpd, crps: per observation over the simulated steps, moving channels.
        coverage: per level, moving channels (NaN for a point forecast).
        calibration_error: mean ``|coverage − level|``.
        mse_per_step: ``(H,)``, every channel.
        crps_per_step: ``(H,)``, moving channels.
    """

    mse: float
    mse_thesis: float
    rmse: float
    nlpd: float
    crps: float
    coverage: list[float]
    calibration_error: float
    mse_per_step: np.ndarray
    crps_per_step: np.ndarray


def score_paths(
    paths: np.ndarray,
    truth: np.ndarray,
    seed_length: int,
    normaliser: Normaliser,
    *,
    moving: np.ndarray,
    levels: SequenceABC[float],
    deterministic: bool = False,
) -> SequenceScore:
    """Score sample paths given in original units, in ``normaliser``'s units.

    Args:
        paths: ``(S, T, D)`` in original units; the first ``seed_length`` steps
            are the seed frames.
        truth: ``(T, D)`` in original units.
        seed_length: ``L``.
        normaliser: the convention's normaliser for this sequence
            (:func:`scoring_normalisers`).
        moving: ``(D,)`` bool, the channels spread-based scores use
            (:func:`moving_channels`).
        levels: central-interval levels.
        deterministic: a point forecast (one path).

    Raises:
        MetricInputError: as :func:`rgp_zoo.metrics.score_forecast`.
    """
    p = normaliser.transform_y(np.asarray(paths, dtype=np.float64))
    y = normaliser.transform_y(np.asarray(truth, dtype=np.float64))
    moving = np.asarray(moving, dtype=bool)
    whole = score_forecast(
        p, y, seed_length, levels=levels, deterministic=deterministic
    )
    if moving.all():
        spread = whole
    elif moving.any():
        spread = score_forecast(
            p[..., moving],
            y[..., moving],
            seed_length,
            levels=levels,
            deterministic=deterministic,
        )
    else:
        spread = None
    nan = float("nan")
    return SequenceScore(
        mse=float(whole.mse),
        mse_thesis=float(whole.mse_thesis),
        rmse=float(whole.rmse),
        nlpd=float(spread.nlpd) if spread else nan,
        crps=float(spread.crps) if spread else nan,
        coverage=_coverage_list(spread.coverage if spread else {}, levels),
        calibration_error=float(spread.calibration_error) if spread else nan,
        mse_per_step=np.asarray(whole.mse_per_step, dtype=float),
        crps_per_step=(
            np.asarray(spread.crps_per_step, dtype=float)
            if spread
            else np.full(whole.horizon, nan)
        ),
    )


def _coverage_list(cov: dict[float, float], levels: SequenceABC[float]) -> list[float]:
    out = []
    for lv in levels:
        val = float("nan")
        for k, v in cov.items():
            if abs(float(k) - float(lv)) < 1e-9:
                val = float(v)
        out.append(val)
    return out


def summarise(values: SequenceABC[Any]) -> float:
    """Mean over sequences of finite values (NaN when there are none)."""
    arr = np.asarray(values, dtype=float)
    ok = np.isfinite(arr)
    return float(arr[ok].mean()) if ok.any() else float("nan")


def is_frozen(speed_ratio: float, speed_ratio_late: float = float("nan")) -> float:
    """1.0 when either joint speed ratio is below :data:`FROZEN_SPEED_RATIO`.

    Returns:
        ``1.0`` (frozen or decayed to a still pose), ``0.0``, or NaN when neither
        ratio is finite (no mocap, or nothing to compare with).
    """
    r = np.asarray([speed_ratio, speed_ratio_late], dtype=float)
    r = r[np.isfinite(r)]
    if not r.size:
        return float("nan")
    return float(r.min() < FROZEN_SPEED_RATIO)


def _median(values: np.ndarray) -> float:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else float("nan")


def _ratio(num: np.ndarray, den: float) -> np.ndarray:
    num = np.asarray(num, dtype=float)
    if not (np.isfinite(den) and den > 0):
        return np.full(num.shape, np.nan)
    return num / den


def score_plausibility(
    paths: np.ndarray,
    truth: np.ndarray,
    seed_length: int,
    skeleton: Any,
    frame_rate: float | None,
    names: SequenceABC[str],
    *,
    moving: np.ndarray | None = None,
    ground_percentile: float | None = None,
) -> dict[str, float]:
    """Plausibility scores of one mocap forecast (see the module docstring).

    Args:
        paths: ``(S, T, D)`` in original units (ASF lengths, degrees); the first
            ``seed_length`` frames are the seed.
        truth: ``(T, D)`` the recorded frames, original units.
        seed_length: ``L``; every score uses frames ``L … T−1`` only.
        skeleton: the dataset's :class:`~rgp_zoo.data.mocap.skeleton.Skeleton`; the
            columns are in its default (depth-first) channel order.
        frame_rate: Hz; ``None``: the foot skates are NaN (speeds need it).
        names: ``(D,)`` channel names (``"lfemur.rx"`` …).
        moving: ``(D,)`` bool, channels that move in training
            (:func:`moving_channels`); ``None``: all.
        ground_percentile: the foot-skate ground percentile (``None``:
            :data:`~rgp_zoo.data.mocap.plausibility.GROUND_PERCENTILE`).

    Returns:
        ``{name: value}`` for every name in :data:`PLAUSIBILITY_SCORES`: cm/s for
        the foot skates, dimensionless ratios, ``motion_frozen`` 0/1. NaN where a
        score cannot be formed (fewer than 2 simulated frames, non-finite
        recorded frames, a recording that does not move).
    """
    from rgp_zoo.data.mocap.plausibility import GROUND_PERCENTILE

    q = GROUND_PERCENTILE if ground_percentile is None else float(ground_percentile)
    p = np.asarray(paths, dtype=np.float64)[:, seed_length:]
    y = np.asarray(truth, dtype=np.float64)[seed_length:]
    _, H, _ = p.shape  # (S, H, D)
    ok = np.isfinite(p).all(axis=(1, 2))  # a diverged path scores NaN, not partly
    out = dict.fromkeys(PLAUSIBILITY_SCORES, float("nan"))
    if H < 2 or not np.isfinite(y).all():
        return out
    out.update(_foot_skates(p, y, skeleton, frame_rate, q))
    out.update(_motion_ratios(p, y, ok, list(names), moving))
    return out


def _foot_skates(
    p: np.ndarray,
    y: np.ndarray,
    skeleton: Any,
    frame_rate: float | None,
    q: float,
) -> dict[str, float]:
    """The ``foot_skate_*`` scores of the simulated ``p (S, H, D)`` and ``y (H, D)``.

    One forward-kinematics pass over the paths, their mean and the recording; a
    diverged path scores NaN. ``foot_skate_mean_path`` is left out when the mean
    path is not finite.
    """
    from rgp_zoo.data.mocap.plausibility import path_foot_skates

    with np.errstate(all="ignore"):
        mean_path = p.mean(axis=0)
    skates = path_foot_skates(np.concatenate([p, mean_path[None], y[None]]),
                              skeleton, frame_rate, ground_percentile=q)
    out = {"foot_skate_path_median": _median(skates[:-2]),
           "foot_skate_recorded": float(skates[-1])}
    if np.isfinite(mean_path).all():
        out["foot_skate_mean_path"] = float(skates[-2])
    return out


def _motion_ratios(
    p: np.ndarray,
    y: np.ndarray,
    ok: np.ndarray,
    names: list[str],
    moving: np.ndarray | None,
) -> dict[str, float]:
    """Joint-speed and hip-swing ratios of ``p (S, H, D)`` to ``y``, and frozen."""
    from rgp_zoo.data.mocap.plausibility import (
        angle_channels,
        angular_speed,
        hip_swing,
    )

    nan = float("nan")
    H = p.shape[1]
    chans = angle_channels(names)
    if moving is not None:
        chans &= np.asarray(moving, dtype=bool)
    pf = np.where(ok[:, None, None], p, 0.0)  # NaN-free for the arithmetic

    def speed_ratio(first: int) -> float:
        if H - first < 2 or not chans.any():
            return nan
        r = _ratio(angular_speed(pf[:, first:], chans), angular_speed(y[first:], chans))
        return _median(np.where(ok, r, nan))

    out = {
        "joint_speed_ratio": speed_ratio(0),
        "joint_speed_ratio_late": speed_ratio(H // 2),
    }
    swing = _ratio(hip_swing(pf, names), hip_swing(y, names))
    out["hip_swing_ratio"] = _median(np.where(ok, swing, nan))
    out["motion_frozen"] = is_frozen(
        out["joint_speed_ratio"], out["joint_speed_ratio_late"]
    )
    return out
