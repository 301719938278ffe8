r"""Predict-the-mean: the training outputs' marginal, a calibrated probabilistic floor.

Every forecast step after the seed window is an independent draw from the training
outputs' per-channel marginal, fitted by moments in the units the model is trained
in:

.. math::

    \hat y_{t,d} \sim \mathcal N(m_d, s_d^2)\ \text{i.i.d. over } t \ge s,\qquad
    m_d = \tfrac1n\textstyle\sum y_{t,d},\quad
    s_d^2 = \tfrac1{n-1}\textstyle\sum (y_{t,d} - m_d)^2,

pooled over every step of every training sequence (``s`` = seed length; the seed
frames are the truth, as for every architecture). Its mean path is the constant
``m``: the MSE any forecaster should beat, with NLPD, CRPS and coverage of a
forecast that knows the marginal and nothing about the dynamics (beside
zero-velocity, which knows the last frame and nothing else). Controls are not
used. Cost: ``O(N T D)`` to fit, ``O(S H D)`` to sample.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from rgp_zoo.core.config import TrainConfig
from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.models._baseline_checks import _check_output_dim, _n_obs, _with_seed
from rgp_zoo.models.base import Architecture, ConfigError, FittedModel
from rgp_zoo.models.rollout import check_seed_window

__all__ = ["MeanForecast", "MeanForecastConfig"]


@dataclass(frozen=True, kw_only=True)
class MeanForecastConfig:
    """Predict-the-mean.

    Attributes:
        min_std: floor of each channel's std (> 0), in training units, so a
            channel that is constant in training still has a proper density.
    """

    min_std: float = 1e-6

    def __post_init__(self) -> None:
        v = self.min_std
        if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
            raise ConfigError(f"MeanForecastConfig.min_std must be > 0, got {v!r}")


class MeanForecast(Architecture):
    """I.i.d. Gaussian draws from the training outputs' per-channel marginal."""

    name: ClassVar[str] = "mean_forecast"
    description: ClassVar[str] = (
        "predict the training mean: i.i.d. N(mean, std²) per channel after the seed"
    )
    Config: ClassVar[type] = MeanForecastConfig

    def fit(
        self,
        train: SequenceBatch,
        config: MeanForecastConfig,
        train_config: TrainConfig | None = None,
        *,
        seed: int = 0,
    ) -> FittedModel:
        """Pool the training outputs: ``extras["mean"]``, ``extras["std"]`` ``(D,)``."""
        start = time.perf_counter()
        self.check_data(train, config)
        y = np.concatenate([np.asarray(s.y, dtype=np.float64) for s in train])
        ddof = 1 if y.shape[0] > 1 else 0
        std = np.maximum(y.std(axis=0, ddof=ddof), float(config.min_std))
        return FittedModel(
            architecture=self.name,
            config=config,
            params={},
            n_obs=_n_obs(train),
            fit_seconds=time.perf_counter() - start,
            extras={
                "mean": y.mean(axis=0),
                "std": std,
                "d_y": np.asarray(train.D_y),
            },
        )

    def predict(
        self,
        fitted: FittedModel,
        sequence: Sequence,
        *,
        seed_length: int = 20,
        horizon: int | None = None,
        num_paths: int = 100,
        seed: int = 0,
    ) -> Prediction:
        """``(S, s + H, D)``: the seed frames, then i.i.d. ``N(mean, std²)`` draws.

        Controls are not used, so the horizon may run past the sequence's end.
        """
        _check_output_dim(self.name, sequence, int(fitted.extras["d_y"]))
        h = check_seed_window(
            sequence, seed_length, horizon, min_seed=0, num_paths=num_paths,
            uses_control=False,
        )
        z = np.random.default_rng(seed).standard_normal((num_paths, h, sequence.D_y))
        forecast = fitted.extras["mean"] + fitted.extras["std"] * z
        return Prediction(
            samples=_with_seed(sequence, seed_length, forecast),
            seed_length=seed_length,
            sequence_name=sequence.name,
        )
