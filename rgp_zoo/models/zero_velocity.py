r"""Zero-velocity: repeat the last seed frame (a baseline a practitioner tries first).

**Zero-velocity** (``"zero_velocity"``; Martinez et al. 2017): :math:`\hat y_t =
y_{s-1}` for every forecast step ``t ≥ s`` (``s`` = seed length). A point
forecaster: one path, ``Prediction.deterministic = True``, so NLPD and coverage are
reported as not applicable.

Follows the :class:`~rgp_zoo.models.base.Architecture` contract and returns the
shared :class:`~rgp_zoo.core.prediction.Prediction`, so the same metrics score it
and the GP models. No sites, nothing learned; cost ``O(S H D)`` to forecast.

References: Martinez, Black & Romero (2017), *On human motion prediction using
recurrent neural networks*.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from rgp_zoo.core.config import TrainConfig
from rgp_zoo.core.prediction import Prediction
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.models._baseline_checks import _check_output_dim, _n_obs, _with_seed
from rgp_zoo.models.base import Architecture, FittedModel
from rgp_zoo.models.rollout import check_seed_window

__all__ = ["ZeroVelocity", "ZeroVelocityConfig"]


@dataclass(frozen=True, kw_only=True)
class ZeroVelocityConfig:
    """Zero-velocity has nothing to configure."""


class ZeroVelocity(Architecture):
    """Repeat the last seed frame (a deterministic point forecast)."""

    name: ClassVar[str] = "zero_velocity"
    description: ClassVar[str] = "repeat the last seed frame (Martinez et al. 2017)"
    Config: ClassVar[type] = ZeroVelocityConfig
    probabilistic: ClassVar[bool] = False

    def fit(
        self,
        train: SequenceBatch,
        config: ZeroVelocityConfig,
        train_config: TrainConfig,
        *,
        seed: int = 0,
    ) -> FittedModel:
        """Record the output dimension; nothing is learned."""
        self.check_data(train, config)
        return FittedModel(
            architecture=self.name,
            config=config,
            params={},
            n_obs=_n_obs(train),
            extras={"d_y": np.asarray(train.D_y)},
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
        """One path ``(1, s + H, D_y)``: the seed, then ``y_{s−1}`` repeated.

        ``num_paths`` and ``seed`` are accepted for the common signature and
        ignored (a point forecast has one path). Controls are not used, so the
        horizon may run past the end of the sequence.
        """
        _check_output_dim(self.name, sequence, int(fitted.extras["d_y"]))
        h = check_seed_window(
            sequence, seed_length, horizon, min_seed=1, num_paths=num_paths,
            uses_control=False,
        )
        last = sequence.y[seed_length - 1]
        forecast = np.broadcast_to(last, (1, h, sequence.D_y))
        return Prediction(
            samples=_with_seed(sequence, seed_length, forecast),
            seed_length=seed_length,
            sequence_name=sequence.name,
            deterministic=True,
        )
