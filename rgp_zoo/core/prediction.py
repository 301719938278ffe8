"""The one forecast type every architecture returns, so the same metrics score all.

In the core layer: architectures (:mod:`rgp_zoo.models`) build it, the metrics and
the harness read it, and it imports nothing of the package.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

__all__ = ["OutputScaling", "Prediction", "rescale_about_mean"]


class OutputScaling(Protocol):
    """What maps model units back to original units.

    :class:`rgp_zoo.data.normalise.Normaliser` is one.
    """

    def inverse_y(self, y: np.ndarray) -> np.ndarray:
        """``y`` ``(..., D_y)`` in model units, mapped to original units."""
        ...


def rescale_about_mean(samples: np.ndarray, factor: float) -> np.ndarray:
    """Paths rescaled about their mean: ``mean + factor · (samples − mean)``.

    The arithmetic of :func:`rgp_zoo.metrics.recalibration.rescale_spread`,
    which checks its inputs first.

    Args:
        samples: sample paths ``(S, T, D)``, computed in float64.
        factor: ``c > 0`` (1 leaves the paths as they are).

    Returns:
        ``(S, T, D)``; steps where all paths agree (seed frames) are unchanged.

    Raises:
        ValueError: ``factor`` not a finite positive number.
    """
    s = np.asarray(samples, dtype=np.float64)
    c = float(factor)
    if not (math.isfinite(c) and c > 0):
        raise ValueError(f"spread factor must be a positive number, got {factor}")
    mean = s.mean(axis=0, keepdims=True)
    return mean + c * (s - mean)


@dataclass(frozen=True)
class Prediction:
    """Free-simulation forecast of one sequence.

    Steps ``0 … seed_length−1`` are the true seed frames (copied into every path);
    steps ``seed_length … T−1`` are simulated.

    Attributes:
        samples: sample paths ``(S, T, D_y)`` in the units the model was trained in
            (normalised units when a normaliser is attached).
        seed_length: number of leading true frames.
        sequence_name: which test sequence this forecasts.
        normaliser: maps model units back to original units (``None``: identity).
        deterministic: True for point forecasters (S = 1, no predictive spread):
            likelihood-based scores are then not applicable.
        latent_samples: optional latent paths ``(S, T, D_h)`` for latent models.
    """

    samples: np.ndarray
    seed_length: int
    sequence_name: str = "sequence"
    normaliser: OutputScaling | None = None
    deterministic: bool = False
    latent_samples: np.ndarray | None = None

    def __post_init__(self) -> None:
        s = np.asarray(self.samples)
        if s.ndim != 3:
            raise ValueError(f"samples must be (S, T, D), got shape {s.shape}")
        if s.shape[0] < 1:
            raise ValueError(
                f"a Prediction needs at least one sample path, got samples of shape "
                f"{s.shape} (S = 0)"
            )
        if not 0 <= self.seed_length <= s.shape[1]:
            raise ValueError(
                f"seed_length={self.seed_length} outside [0, T={s.shape[1]}]"
            )
        object.__setattr__(self, "samples", s)

    @property
    def num_paths(self) -> int:
        """S."""
        return int(self.samples.shape[0])

    @property
    def T(self) -> int:  # noqa: N802
        """Total steps including the seed."""
        return int(self.samples.shape[1])

    @property
    def mean(self) -> np.ndarray:
        """Per-step predictive mean ``(T, D_y)`` (Monte Carlo over paths)."""
        return self.samples.mean(axis=0)

    @property
    def var(self) -> np.ndarray:
        """Per-step predictive variance ``(T, D_y)`` (unbiased, 0 when S = 1)."""
        if self.num_paths < 2:
            return np.zeros(self.samples.shape[1:])
        return self.samples.var(axis=0, ddof=1)

    @property
    def forecast_samples(self) -> np.ndarray:
        """The simulated part only, ``(S, T − seed_length, D_y)``."""
        return self.samples[:, self.seed_length :]

    def in_original_units(self) -> Prediction:
        """The same forecast with samples mapped through the normaliser's inverse."""
        if self.normaliser is None:
            return self
        return replace(
            self, samples=self.normaliser.inverse_y(self.samples), normaliser=None
        )

    def with_spread(self, factor: float) -> Prediction:
        """Paths rescaled about their mean by ``factor`` (seed frames unchanged).

        See :mod:`rgp_zoo.metrics.recalibration` for choosing the factor.

        Raises:
            ValueError: ``factor`` not a finite positive number.
        """
        return replace(self, samples=rescale_about_mean(self.samples, factor))

    def with_normaliser(self, normaliser: OutputScaling | None) -> Prediction:
        """Attach the normaliser that maps these samples to original units."""
        return replace(self, normaliser=normaliser)
