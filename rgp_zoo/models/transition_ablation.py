"""Walk → run transition ablations: which input steers the mixed model's gait.

The mixed model (:mod:`rgp_zoo.models.mixed`) sees two controls, the class
weights ``c_t`` and the root delta ``u_t``. A transition that switches both
cannot say which one moved the gait; the four ablations below switch each alone,
from the same fitted model and the same seed window:

=========  ==============================  =====================================
ablation   class control after the switch  root-delta control after the switch
=========  ==============================  =====================================
neither    walk                            walking (continues the seed's walk)
class      walk → run (blended)            walking
control    walk                            running
both       walk → run (blended)            running
=========  ==============================  =====================================

Both root-delta streams come from training sequences only (no test data): the
walking stream continues the seed sequence with the other training walks, the
running stream strings the training runs together, each tiled in order when a
longer stream is needed. :func:`motion_statistics` measures one motion (or every
sample path) after the switch with the plausibility metrics of
:mod:`rgp_zoo.data.mocap.plausibility`, so a generated run and a recorded one are
measured by one function.
"""

from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from typing import TYPE_CHECKING

import numpy as np

from rgp_zoo.data.mocap.plausibility import (
    HIP_FLEXION,
    angle_channels,
    angular_speed,
    hip_swing,
    path_foot_skates,
)
from rgp_zoo.models.mixed import stride_frequency

if TYPE_CHECKING:
    from rgp_zoo.data.mocap.skeleton import Skeleton

__all__ = [
    "ABLATIONS",
    "MOTION_STATISTICS",
    "ablation_inputs",
    "control_stream",
    "motion_statistics",
]

# ablation -> (class switched, root-delta control switched)
ABLATIONS: dict[str, tuple[bool, bool]] = {
    "neither": (False, False),
    "class": (True, False),
    "control": (False, True),
    "both": (True, True),
}
MOTION_STATISTICS = ("stride_hz", "hip_swing_deg", "joint_speed_deg_per_frame",
                     "foot_skate_cm_s")


def control_stream(pieces: SequenceABC[np.ndarray], length: int) -> np.ndarray:
    """The controls ``pieces`` strung together in order, tiled to ``length`` rows.

    Args:
        pieces: control arrays ``(T_i, D_u)`` (one per sequence), in order.
        length: rows wanted (≥ 1).

    Returns:
        ``(length, D_u)``.

    Raises:
        ValueError: no pieces, pieces of different widths, or ``length < 1``.
    """
    if not pieces:
        raise ValueError("control_stream needs at least one control array")
    widths = {np.shape(p)[1] if np.ndim(p) == 2 else None for p in pieces}
    if len(widths) != 1 or None in widths:
        raise ValueError(f"control arrays must all be (T_i, D_u) of one width, got "
                         f"shapes {[np.shape(p) for p in pieces]}")
    if length < 1:
        raise ValueError(f"length must be >= 1, got {length}")
    one = np.concatenate([np.asarray(p, dtype=float) for p in pieces])
    reps = -(-length // one.shape[0])
    return np.concatenate([one] * reps)[:length]


def ablation_inputs(
    ablation: str,
    *,
    walk_controls: np.ndarray,
    run_controls: np.ndarray,
    switch: int,
    length: int,
    start_class: str = "walk",
    end_class: str = "run",
) -> tuple[str, np.ndarray]:
    """The class to switch to and the root-delta controls of one ablation.

    Args:
        ablation: one of :data:`ABLATIONS`.
        walk_controls: ``(≥ length, D_u)`` the start class's control stream,
            row 0 aligned with the seed window's first frame.
        run_controls: ``(≥ length − switch, D_u)`` the end class's stream.
        switch: the step (seed included) where the switch happens.
        length: ``T``, seed plus horizon.
        start_class: the seed's class.
        end_class: the class switched to.

    Returns:
        ``(class at the end, controls (T, D_u))``: ``end_class`` when the class
        is switched, else ``start_class``; the walk stream throughout, or its
        first ``switch`` rows then the run stream when the control is switched.

    Raises:
        ValueError: an unknown ablation, a switch outside ``(0, T)`` or a stream
            shorter than it must be.
    """
    if ablation not in ABLATIONS:
        raise ValueError(f"unknown transition ablation {ablation!r}; valid: "
                         f"{', '.join(ABLATIONS)}")
    if not 0 < switch < length:
        raise ValueError(f"switch step {switch} outside (0, T={length})")
    switch_class, switch_control = ABLATIONS[ablation]
    walk, run = np.asarray(walk_controls, float), np.asarray(run_controls, float)
    need_walk = switch if switch_control else length
    if walk.shape[0] < need_walk:
        raise ValueError(f"ablation {ablation!r} needs {need_walk} walking control "
                         f"rows, got {walk.shape[0]}")
    if switch_control and run.shape[0] < length - switch:
        raise ValueError(f"ablation {ablation!r} needs {length - switch} running "
                         f"control rows after the switch, got {run.shape[0]}")
    controls = (np.concatenate([walk[:switch], run[: length - switch]])
                if switch_control else walk[:length].copy())
    return (end_class if switch_class else start_class), controls


def motion_statistics(
    values: np.ndarray,
    names: SequenceABC[str],
    skeleton: Skeleton,
    frame_rate: float,
    *,
    first: int = 0,
) -> dict[str, np.ndarray]:
    """Gait statistics of motions from frame ``first`` on, one value per motion.

    Args:
        values: ``(S, T, D)`` motions (sample paths or a recorded sequence with
            ``S = 1``) in original units (ASF lengths, degrees).
        names: ``(D,)`` channel names.
        skeleton: the dataset's skeleton (forward kinematics for the feet).
        frame_rate: Hz.
        first: frames before it are left out (the seed and the blend).

    Returns:
        :data:`MOTION_STATISTICS` → ``(S,)``: stride frequency (Hz, peak of the
        hip-flexion periodogram), hip swing (degrees, std of hip flexion), joint
        angular speed (degrees per frame over the angle channels) and foot skate
        (cm/s over contact steps, the ground at the
        :data:`~rgp_zoo.data.mocap.plausibility.GROUND_PERCENTILE`-th percentile
        of the foot heights).

    Raises:
        ValueError: not ``(S, T, D)``, fewer than 2 frames after ``first``, or
            no hip-flexion channel.
    """
    v = np.asarray(values, dtype=float)
    names = list(names)
    if v.ndim != 3 or v.shape[-1] != len(names):
        raise ValueError(f"values must be (S, T, {len(names)}), got shape {v.shape}")
    v = v[:, first:]
    if v.shape[1] < 2:
        raise ValueError(f"{v.shape[1]} frame(s) after frame {first}: need >= 2")
    missing = [h for h in HIP_FLEXION if h not in names]
    if missing:
        raise ValueError(f"no hip-flexion channel(s) {missing} among the names")
    hips = tuple(names.index(h) for h in HIP_FLEXION)
    return {
        "stride_hz": np.array([stride_frequency(p, frame_rate, hips) for p in v]),
        "hip_swing_deg": np.asarray(hip_swing(v, names)),
        "joint_speed_deg_per_frame": np.asarray(
            angular_speed(v, angle_channels(names))),
        "foot_skate_cm_s": path_foot_skates(v, skeleton, frame_rate),
    }
