"""Input checks and seed-window helpers shared by the non-SVI baselines.

The zero-velocity, linear-AR, ridge-AR, predict-the-mean and GRU baselines
(:mod:`~rgp_zoo.models.zero_velocity`, :mod:`~rgp_zoo.models.linear_ar`,
:mod:`~rgp_zoo.models.ridge_ar`, :mod:`~rgp_zoo.models.mean_forecast`,
:mod:`~rgp_zoo.models.gru`) validate their configs and test sequences with these,
so that one wrong input gives one message whichever baseline sees it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.models.base import ConfigError, IncompatibleDataError


def _check_int(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ConfigError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ConfigError(f"{name} must be >= {minimum}, got {value}")


def _check_positive(name: str, value: Any) -> None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")


def _check_output_dim(name: str, sequence: Sequence, d_y: int) -> None:
    if sequence.D_y != d_y:
        raise IncompatibleDataError(
            f"{name} was fitted on D_y={d_y} outputs, sequence {sequence.name!r} has "
            f"D_y={sequence.D_y}"
        )


def _control_or_error(name: str, sequence: Sequence, d_u: int) -> np.ndarray | None:
    """The sequence's controls if the model uses ``d_u > 0`` of them."""
    if d_u == 0:
        return None
    if sequence.u is None or sequence.D_u != d_u:
        raise IncompatibleDataError(
            f"{name} was fitted with D_u={d_u} controls, sequence {sequence.name!r} "
            f"has D_u={sequence.D_u}"
        )
    return np.asarray(sequence.u)


def _with_seed(
    sequence: Sequence, seed_length: int, forecast: np.ndarray
) -> np.ndarray:
    """Prepend the true seed frames to ``forecast (S, H, D)`` → ``(S, s + H, D)``."""
    s = forecast.shape[0]
    seed = np.broadcast_to(sequence.y[:seed_length], (s, seed_length, sequence.D_y))
    return np.concatenate([seed, np.asarray(forecast, dtype=sequence.y.dtype)], axis=1)


def _n_obs(train: SequenceBatch) -> int:
    return int(sum(s.T * s.D_y for s in train))
