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

Cost: ``O(S·T·D·log S)`` per sequence (the CRPS sort).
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
    "SequenceScore",
    "moving_channels",
    "score_paths",
    "scoring_normalisers",
    "sequence_seed",
]

Convention = Literal["honest", "thesis"]
CONVENTIONS: tuple[str, ...] = ("honest", "thesis")

# a channel whose training std is below this fraction of its scale (1 + |mean|)
# is constant: CMU's unused channels are exactly constant (std 0), real motion
# channels move by more than 1e-3 degrees
_CONSTANT_RTOL = 1e-9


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
