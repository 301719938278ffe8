"""The forecast type (re-exported from :mod:`rgp_zoo.core.prediction`).

:class:`~rgp_zoo.core.prediction.Prediction` is in the core layer so that the
architectures build it and the metrics read it without importing the trainer;
this module keeps the import path ``rgp_zoo.infer.prediction`` working.
"""

from rgp_zoo.core.prediction import Prediction

__all__ = ["Prediction"]
