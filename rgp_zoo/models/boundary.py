"""What ``fit`` and ``predict`` check and record at the boundary of an architecture.

The training data become a non-empty :class:`SequenceBatch`
(:func:`as_training_batch`); a channel whose typical magnitude is too large to
square without overflow is refused (:func:`check_magnitude`, the limit
:func:`max_data_magnitude`); a fit records what its parameter shapes may depend on
(:func:`train_signature`), from which :func:`signature_batch` rebuilds data of the
same shapes. :class:`~rgp_zoo.models.base.Architecture` wraps every subclass's
``fit`` and ``predict`` with these checks; :func:`~rgp_zoo.infer.training.fit_model`
applies them to the architectures it trains. Cost: the magnitude check takes a
median per channel, O(T·D) per sequence; the rest O(N).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rgp_zoo.data.errors import DataValidationError
from rgp_zoo.data.sequence import Sequence, SequenceBatch

__all__ = [
    "as_training_batch",
    "check_magnitude",
    "max_data_magnitude",
    "signature_batch",
    "train_signature",
]


#: the typical magnitude allowed is √(largest float) times this: squares of such
#: values, divided by a variance floor of 1e-6 and summed over a million
#: observations, stay finite
_MAGNITUDE_HEADROOM = 1e-6


def max_data_magnitude() -> float:
    """The largest typical magnitude that ``fit`` and ``predict`` accept.

    A channel's median ``|value|`` may be at most ``√(max float) · 1e-6`` in the
    float type JAX computes in (float64: 1.3e148; float32, without x64: 1.8e13).
    """
    import jax

    dtype = jax.dtypes.canonicalize_dtype(np.float64)
    return float(np.sqrt(np.finfo(dtype).max)) * _MAGNITUDE_HEADROOM


def check_magnitude(seq: Sequence, where: str, limit: float | None = None) -> None:
    """Refuse a sequence whose channels are too large to train on or simulate.

    A channel's typical magnitude (median ``|value|`` over its steps) above
    ``limit`` (default :func:`max_data_magnitude`) means un-normalised data whose
    squares overflow in the ELBO and the kernels; one outlier in a channel of
    ordinary values is left to the training loop (it diverges, and
    :class:`~rgp_zoo.infer.fit.DivergenceError` says where).

    Raises:
        DataValidationError: naming ``where``, the sequence, the channel, its
            magnitude and the limit.
    """
    limit = max_data_magnitude() if limit is None else limit
    for what, arr, names in (("y", seq.y, seq.y_names), ("u", seq.u, seq.u_names)):
        if arr is None:
            continue
        typical = np.median(np.abs(arr), axis=0)
        bad = np.flatnonzero(typical > limit)
        if bad.size:
            d = int(bad[0])
            raise DataValidationError(
                f"{where}: sequence {seq.name!r}: {what} channel {d} ({names[d]!r}) "
                f"has typical magnitude (median |value|) {typical[d]:.3g}, above "
                f"the {limit:.3g} whose squares the model can compute without "
                "overflow; normalise the data first (rgp_zoo.data.normalise)"
            )


def as_training_batch(train: Any, where: str) -> SequenceBatch:
    """``train`` as a non-empty :class:`SequenceBatch`.

    A list or tuple of sequences, or one sequence, is converted.

    Raises:
        DataValidationError: empty, not sequences, or inconsistent sequences
            (the message starts with ``where``).
    """
    if isinstance(train, SequenceBatch):
        return train
    if isinstance(train, Sequence):
        return SequenceBatch([train])
    if isinstance(train, list | tuple):
        if not train:
            raise DataValidationError(
                f"{where}: the training data is empty (an empty {type(train).__name__}"
                "); pass a SequenceBatch of at least one Sequence"
            )
        try:
            return SequenceBatch(train)
        except DataValidationError as exc:
            raise DataValidationError(f"{where}: {exc}") from None
    raise DataValidationError(
        f"{where}: the training data must be a SequenceBatch (or a list of "
        f"Sequence), got {type(train).__name__}"
    )


def train_signature(batch: SequenceBatch) -> dict[str, Any]:
    """What a fit's parameter shapes may depend on, JSON-ready.

    ``D_y``, ``D_u``, the channel names, the sequence lengths and labels (see
    :meth:`~rgp_zoo.models.base.Architecture.param_shapes`,
    :func:`signature_batch`).
    """
    return {
        "D_y": batch.D_y,
        "D_u": batch.D_u,
        "y_names": [str(n) for n in batch[0].y_names],
        "u_names": [str(n) for n in batch[0].u_names],
        "lengths": [int(t) for t in batch.lengths],
        "labels": [None if s.label is None else str(s.label) for s in batch],
    }


def signature_batch(signature: dict[str, Any]) -> SequenceBatch:
    """Random data of the shapes of ``signature`` (:func:`train_signature`).

    Sequences of its dimensions, channel names, lengths and labels.
    """
    d_y, d_u = int(signature["D_y"]), int(signature["D_u"])
    lengths, labels = signature["lengths"], signature["labels"]
    if len(labels) != len(lengths):
        raise ValueError(f"{len(lengths)} lengths but {len(labels)} labels")
    rng = np.random.default_rng(0)
    return SequenceBatch(
        Sequence(
            rng.standard_normal((int(t), d_y)),
            rng.standard_normal((int(t), d_u)) if d_u else None,
            name=f"signature{i}",
            y_names=tuple(signature["y_names"]),
            u_names=tuple(signature["u_names"]) if d_u else (),
            label=label,
        )
        for i, (t, label) in enumerate(zip(lengths, labels, strict=True))
    )
