"""The bottom layer: types every other layer shares, importing nothing above.

:class:`~rgp_zoo.core.prediction.Prediction` (what every architecture's forecast
is), :class:`~rgp_zoo.core.config.TrainConfig` and its parts (how to train, kept
apart from what), :class:`~rgp_zoo.core.errors.ConfigError`, and the forecast
mode that runs a NumPyro function with a fit's values bound to its sites
(:mod:`rgp_zoo.core.forecast_mode`). The layers
above are described in ``docs/architecture.md``.
"""

from rgp_zoo.core.config import IDENTITY_WHEN_SET, Convergence, Stage, TrainConfig
from rgp_zoo.core.errors import ConfigError
from rgp_zoo.core.prediction import OutputScaling, Prediction, rescale_about_mean

__all__ = [
    "IDENTITY_WHEN_SET",
    "ConfigError",
    "Convergence",
    "OutputScaling",
    "Prediction",
    "Stage",
    "TrainConfig",
    "rescale_about_mean",
]
