"""Euler angles unwrapped in time: no 360-degree jumps inside a trial.

Raw CMU Euler angles are written in a bounded range (about ±180°), so a joint that
turns past the bound jumps by 360° between two frames although it moved a few
degrees. A model reads such a jump as motion. :func:`unwrap_angles` adds the
multiple of 360° that makes each step of each angle channel at most 180°
(``numpy.unwrap`` with period 360), and reports where it changed values. Root
translations (``.tx``, ``.ty``, ``.tz``) are not angles and are left alone.

Cost: ``O(T·D)``.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass

import numpy as np

__all__ = ["AngleUnwrapWarning", "UnwrapChange", "angle_columns", "unwrap_angles"]

_TRANSLATIONS = (".tx", ".ty", ".tz")


class AngleUnwrapWarning(UserWarning):
    """Angles of a trial were unwrapped (the message says which and where)."""


@dataclass(frozen=True)
class UnwrapChange:
    """One channel that :func:`unwrap_angles` changed.

    Attributes:
        channel: its name (e.g. ``"rhumerus.rz"``).
        first_frame: the first frame whose value changed (0-based).
        frames: how many frames changed.
        max_shift: the largest change, degrees (a multiple of 360).
    """

    channel: str
    first_frame: int
    frames: int
    max_shift: float


def angle_columns(channel_names: SequenceABC[str]) -> list[int]:
    """Columns holding angles: every channel but root translations."""
    return [i for i, c in enumerate(channel_names) if not c.endswith(_TRANSLATIONS)]


def unwrap_angles(
    values: np.ndarray,
    channel_names: SequenceABC[str],
    *,
    source: str = "",
    warn: bool = True,
) -> tuple[np.ndarray, list[UnwrapChange]]:
    """Unwrap the angle channels of one trial in time.

    Args:
        values: ``(T, D)`` frames in degrees (and ASF lengths for translations).
        channel_names: ``D`` names; see :func:`angle_columns`.
        source: where the values came from, for the warning (e.g. a file path).
        warn: emit an :class:`AngleUnwrapWarning` when something changed.

    Returns:
        ``(unwrapped (T, D), changes)``; ``changes`` is empty when no step of any
        angle channel exceeded 180°.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != len(channel_names):
        raise ValueError(
            f"values must be (T, {len(channel_names)}) for the channel names given, "
            f"got shape {v.shape}"
        )
    cols = angle_columns(channel_names)
    out = v.copy()
    if v.shape[0] > 1 and cols:
        out[:, cols] = np.unwrap(v[:, cols], period=360.0, axis=0)
    changes = []
    for c in cols:
        diff = out[:, c] - v[:, c]
        moved = np.flatnonzero(np.abs(diff) > 1e-9)
        if moved.size:
            changes.append(
                UnwrapChange(
                    str(channel_names[c]), int(moved[0]), int(moved.size),
                    float(diff[np.argmax(np.abs(diff))]),
                )
            )
    if changes and warn:
        where = "; ".join(
            f"{ch.channel} from frame {ch.first_frame} ({ch.frames} frames, "
            f"{ch.max_shift:+g} deg)"
            for ch in changes
        )
        warnings.warn(
            f"{source or 'trial'}: unwrapped 360-degree jumps in {len(changes)} "
            f"angle channel(s): {where}",
            AngleUnwrapWarning,
            stacklevel=2,
        )
    return out, changes
