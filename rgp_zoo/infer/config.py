"""Training options (re-exported from :mod:`rgp_zoo.core.config`, where they live).

The training options are in the core layer so that architectures can take them
without importing the trainer; this module keeps the import path
``rgp_zoo.infer.config`` working.
"""

from rgp_zoo.core.config import (
    IDENTITY_WHEN_SET,
    ConfigError,
    Convergence,
    Stage,
    TrainConfig,
)

__all__ = ["ConfigError", "Convergence", "IDENTITY_WHEN_SET", "Stage", "TrainConfig"]
