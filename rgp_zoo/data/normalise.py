"""Normalisation with an exact inverse.

Two schemes, both ``x̃ = (x − mean) / (std + eps)`` with ``eps = 1e-5`` as in the
reference thesis:

* **per-sequence** — each sequence uses its own mean and std (the thesis's protocol;
  note a forecaster would not know a test sequence's statistics);
* **global** — statistics pooled over the training sequences, applied to every
  sequence (the honest protocol);
* **per-class** — statistics pooled over the training sequences of each class
  (``Sequence.label``), applied to every sequence of that class (class-aware
  normalisation of the mixed multi-motion model).

A :class:`Normaliser` holds the statistics of one sequence's ``y`` (and ``u``);
:func:`fit_normalisers` returns one per sequence of a batch for either scheme.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from rgp_zoo.data.errors import DataValidationError
from rgp_zoo.data.sequence import Sequence, SequenceBatch

__all__ = ["EPS", "Normaliser", "fit_normalisers", "normalise_batch"]

EPS = 1e-5
Scheme = Literal["per_sequence", "global", "per_class", "none"]


@dataclass(frozen=True)
class Normaliser:
    """Affine map ``x̃ = (x − mean) / (std + eps)`` for y (and u).

    Attributes:
        y_mean, y_std: ``(D_y,)``.
        u_mean, u_std: ``(D_u,)`` or ``None`` (controls left as they are).
        eps: the additive std floor.
    """

    y_mean: np.ndarray
    y_std: np.ndarray
    u_mean: np.ndarray | None = None
    u_std: np.ndarray | None = None
    eps: float = EPS

    @classmethod
    def identity(cls, d_y: int, d_u: int = 0) -> Normaliser:
        """A normaliser that leaves values unchanged (eps = 0)."""
        return cls(
            np.zeros(d_y), np.ones(d_y),
            np.zeros(d_u) if d_u else None, np.ones(d_u) if d_u else None, 0.0,
        )

    @classmethod
    def fit(cls, sequences: list[Sequence], *, normalise_u: bool = True) -> Normaliser:
        """Pool statistics over all steps of ``sequences``.

        The statistics are computed stably at any magnitude (see
        :func:`_mean_std`): values near 1e160 give a finite std, not an overflow.

        Raises:
            DataValidationError: no sequence, sequences of different ``D_y`` or
                ``D_u``, or statistics that are still not finite.
        """
        if not isinstance(sequences, SequenceBatch):
            sequences = list(sequences)
            if not sequences:
                raise DataValidationError(
                    "Normaliser.fit needs at least one sequence, got none"
                )
            sequences = SequenceBatch(sequences)  # checks shared D_y / D_u
        names = ", ".join(repr(n) for n in sequences.names[:3])
        where = f"sequences {names}{', ...' if len(sequences) > 3 else ''}"
        y = np.concatenate([s.y for s in sequences], axis=0)
        y_mean, y_std = _mean_std(y, f"y of {where}")
        u_mean = u_std = None
        if normalise_u and sequences.has_control:
            u = np.concatenate([s.u for s in sequences], axis=0)
            u_mean, u_std = _mean_std(u, f"u of {where}")
        return cls(y_mean, y_std, u_mean, u_std)

    @property
    def y_scale(self) -> np.ndarray:
        """``std + eps`` for y, ``(D_y,)``: multiply a normalised std by it."""
        return self.y_std + self.eps

    def transform_y(self, y: np.ndarray) -> np.ndarray:
        """Normalise outputs ``(..., D_y)``."""
        return (y - self.y_mean) / self.y_scale

    def inverse_y(self, y: np.ndarray) -> np.ndarray:
        """Undo :meth:`transform_y` exactly."""
        return y * self.y_scale + self.y_mean

    def inverse_var_y(self, var: np.ndarray) -> np.ndarray:
        """Map a variance ``(..., D_y)`` in normalised units to original units."""
        return var * self.y_scale**2

    def transform_u(self, u: np.ndarray | None) -> np.ndarray | None:
        """Normalise controls ``(..., D_u)`` (identity when u statistics are None)."""
        if u is None or self.u_mean is None:
            return u
        return (u - self.u_mean) / (self.u_std + self.eps)

    def inverse_u(self, u: np.ndarray | None) -> np.ndarray | None:
        """Undo :meth:`transform_u` exactly."""
        if u is None or self.u_mean is None:
            return u
        return u * (self.u_std + self.eps) + self.u_mean

    def transform(self, seq: Sequence) -> Sequence:
        """Normalise a sequence (y and, if fitted, u).

        Raises:
            DataValidationError: ``D_y`` differs from the fitted one, or the
                normalised values overflow (a sequence far larger than the
                statistics' scale).
        """
        if seq.D_y != self.y_mean.shape[0]:
            raise DataValidationError(
                f"sequence {seq.name!r} has D_y={seq.D_y} but the normaliser was "
                f"fitted on D_y={self.y_mean.shape[0]}"
            )
        with np.errstate(over="ignore", invalid="ignore"):  # checked just below
            y, u = self.transform_y(seq.y), self.transform_u(seq.u)
        for what, raw, out in (("y", seq.y, y), ("u", seq.u, u)):
            if out is not None and not np.all(np.isfinite(out)):
                t, d = np.argwhere(~np.isfinite(out))[0]
                scale = self.y_scale if what == "y" else self.u_std + self.eps
                raise DataValidationError(
                    f"sequence {seq.name!r}: normalising {what} overflows at step {t}, "
                    f"channel {d} (value {raw[t, d]:.6g}; the statistics' scale is "
                    f"{scale[d]:.6g})"
                )
        return seq.with_arrays(y, u)

    def inverse(self, seq: Sequence) -> Sequence:
        """Undo :meth:`transform` exactly."""
        return seq.with_arrays(self.inverse_y(seq.y), self.inverse_u(seq.u))


def _mean_std(x: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel mean and std of ``x (T, D)``, without overflow.

    Each channel is divided by the power of two at or above its largest
    magnitude before the (two-pass) moments and multiplied back after: the squares
    are of values in [-2, 2], and scaling by a power of two is exact, so ordinary
    data get the same bits as ``x.mean(0)``, ``x.std(0)``.

    Raises:
        DataValidationError: a statistic is still not finite (names ``what``).
    """
    peak = np.max(np.abs(x), axis=0)
    _, exponent = np.frexp(np.where(peak > 0, peak, 1.0))
    # 2^1024 is inf and 2^-1075 is 0: clipped, |x / scale| stays below 2
    scale = np.ldexp(np.ones_like(peak), np.clip(exponent, -1020, 1023))
    with np.errstate(over="ignore", invalid="ignore"):  # checked just below
        z = x / scale
        mean, std = z.mean(axis=0) * scale, z.std(axis=0) * scale
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(std))):
        d = int(np.flatnonzero(~(np.isfinite(mean) & np.isfinite(std)))[0])
        raise DataValidationError(
            f"normalisation statistics of {what} are not finite: channel {d} has "
            f"mean {mean[d]} and std {std[d]} (largest |value| {peak[d]:.6g})"
        )
    return mean, std


def fit_normalisers(
    batch: SequenceBatch,
    scheme: Scheme,
    *,
    reference: SequenceBatch | None = None,
    normalise_u: bool = True,
) -> list[Normaliser]:
    """One normaliser per sequence of ``batch`` under ``scheme``.

    Args:
        batch: the sequences to normalise.
        scheme: ``"per_sequence"`` (each its own statistics), ``"global"``
            (statistics of ``reference``, default ``batch`` itself), ``"per_class"``
            (statistics of the reference sequences with the same ``label``) or
            ``"none"``.
        reference: for ``"global"``/``"per_class"``, the training batch whose
            statistics are used.
        normalise_u: also normalise controls.

    Raises:
        DataValidationError: ``"per_class"`` with an unlabelled sequence or a
            class that has no reference sequence.
    """
    if scheme == "per_sequence":
        return [Normaliser.fit([s], normalise_u=normalise_u) for s in batch]
    if scheme == "global":
        ref = batch if reference is None else reference
        shared = Normaliser.fit(list(ref), normalise_u=normalise_u)
        return [shared for _ in batch]
    if scheme == "per_class":
        ref = batch if reference is None else reference
        by_class: dict[str, list[Sequence]] = {}
        for s in ref:
            if s.label is None:
                raise DataValidationError(
                    f"per-class normalisation needs labelled sequences; reference "
                    f"sequence {s.name!r} has no label"
                )
            by_class.setdefault(s.label, []).append(s)
        stats = {
            c: Normaliser.fit(seqs, normalise_u=normalise_u)
            for c, seqs in by_class.items()
        }
        out = []
        for s in batch:
            if s.label not in stats:
                raise DataValidationError(
                    f"sequence {s.name!r} has label {s.label!r} but the reference "
                    f"batch has only classes {sorted(stats)}"
                )
            out.append(stats[s.label])
        return out
    if scheme == "none":
        return [Normaliser.identity(batch.D_y, batch.D_u) for _ in batch]
    raise ValueError(
        f"unknown normalisation scheme {scheme!r}; valid: 'per_sequence', 'global', "
        "'per_class', 'none'"
    )


def normalise_batch(
    batch: SequenceBatch, normalisers: list[Normaliser]
) -> SequenceBatch:
    """Apply one normaliser per sequence."""
    if len(normalisers) != len(batch):
        raise DataValidationError(
            f"{len(normalisers)} normalisers for a batch of {len(batch)} sequences"
        )
    return SequenceBatch(
        n.transform(s) for n, s in zip(normalisers, batch, strict=True)
    )
