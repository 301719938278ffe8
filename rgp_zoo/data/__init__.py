"""Sequence containers, lagged windows, normalisation, toy systems and loaders."""

from rgp_zoo.data.errors import DatasetNotFoundError, DataValidationError, WindowError
from rgp_zoo.data.sequence import Sequence, SequenceBatch

__all__ = [
    "DataValidationError",
    "DatasetNotFoundError",
    "Sequence",
    "SequenceBatch",
    "WindowError",
]
