"""Physical-plausibility metrics computed from forward-kinematics positions.

* **Foot contact** — per foot, the *foot point* is the lower of the toe base (end of
  ``lfoot``/``rfoot``) and the toe tip (end of ``ltoes``/``rtoes``). Over the step
  from frame t to t+1 the foot is in contact when the foot point at t is at most
  ``height_cm`` (default 5 cm) above the ground **and** its horizontal (X–Z) speed
  over the step is below ``speed_cm_s`` (default 100 cm/s). The ground is the
  lowest foot point of the sequence unless given (``ground_cm``), or, with
  ``ground_percentile=q``, the ``q``-th percentile of the foot-point heights of
  both feet over every frame (:data:`GROUND_PERCENTILE` = 5): real CMU trials
  have short toe artefacts several cm below the floor, and the minimum lets one
  such frame set the ground for a whole trial.
* **Foot skate** — the mean horizontal foot-point speed (cm/s) over all contact
  steps of both feet. Real capture is not skate-free: marker jitter and the speed
  gate give CMU walking ≈ 13 cm/s at 30 Hz (≈ 18 cm/s at 120 Hz); always compare a
  generated motion with the real test sequence at the same frame rate and
  thresholds.
* **Bone-length error** — mean absolute deviation (cm) of the FK segment lengths
  from the rest pose's; 0 up to round-off for any angle-space model (a check).
* **Joint angular speed** — the mean absolute frame-to-frame change (degrees per
  frame) of the given angle channels, each difference wrapped into
  ``[-180, 180)`` so that a heading crossing ±180° is a small step
  (:func:`angular_speed`).
* **Hip swing** — the standard deviation (degrees) over frames of the hip
  flexion channels (:data:`HIP_FLEXION`: ``lfemur.rx``, ``rfemur.rx``), averaged
  over the two (:func:`hip_swing`); a sinusoid of peak-to-peak ``A`` has ``A/√8``.

Lengths are converted from ASF units to cm as the CMU FAQ states:
``cm = units × (1 / length) × 2.54`` with ``length`` from the ASF ``:units``
(0.45 for CMU). Cost: O(T·J).
"""

from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from typing import TYPE_CHECKING

import numpy as np

from rgp_zoo.data.mocap.kinematics import bone_lengths

if TYPE_CHECKING:
    from rgp_zoo.data.mocap.skeleton import Skeleton

__all__ = [
    "CONTACT_HEIGHT_CM",
    "CONTACT_SPEED_CM_S",
    "FEET",
    "GROUND_PERCENTILE",
    "HIP_FLEXION",
    "angle_channels",
    "angular_speed",
    "bone_length_error",
    "foot_contact",
    "foot_points",
    "foot_skate",
    "ground_height",
    "hip_swing",
    "path_foot_skates",
]

CONTACT_HEIGHT_CM = 5.0
CONTACT_SPEED_CM_S = 100.0
# the 5th percentile of both feet's heights: at 30 Hz a 3-4 s walk has ~200
# foot-frames, so up to ~10 artefact frames below the floor cannot move it, and
# each foot is down ~60 % of the time, so it stays at the floor (subject 35's
# walking test trials at 30 Hz: the 5th percentile 0.3-0.9 cm above the minimum;
# 118_01 at 30 Hz: the minimum is a -2.5 cm toe artefact, the 5th percentile 0.15)
GROUND_PERCENTILE = 5.0
FEET: tuple[tuple[str, str], ...] = (("lfoot", "ltoes"), ("rfoot", "rtoes"))
HIP_FLEXION: tuple[str, ...] = ("lfemur.rx", "rfemur.rx")
_ANGLE_DOFS = ("rx", "ry", "rz")


def _check_positions(positions: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    p = np.asarray(positions, dtype=np.float64)
    j = len(skeleton.joint_names)
    if p.ndim != 3 or p.shape[1:] != (j, 3):
        raise ValueError(f"positions must be (T, {j}, 3), got shape {p.shape}")
    return p


def foot_points(
    positions: np.ndarray,
    skeleton: Skeleton,
    feet: SequenceABC[tuple[str, str]] = FEET,
) -> np.ndarray:
    """Per foot, the lower of its two points: ``(T, F, 3)`` in cm."""
    p = _check_positions(positions, skeleton) * skeleton.cm_per_unit
    names = skeleton.joint_names
    out = []
    for a, b in feet:
        pts = p[:, [names.index(a), names.index(b)], :]  # (T, 2, 3)
        low = pts[..., 1].argmin(axis=1)
        out.append(pts[np.arange(p.shape[0]), low])
    return np.stack(out, axis=1)


def ground_height(heights: np.ndarray, percentile: float | None = None) -> float:
    """The ground (cm) from foot-point heights ``(T, F)`` in cm.

    Args:
        heights: foot-point heights of every frame and foot.
        percentile: ``None``: the minimum; else this percentile (0-100) of all
            the heights (:data:`GROUND_PERCENTILE` is the harness's choice).

    Raises:
        ValueError: ``percentile`` outside ``[0, 100]``.
    """
    h = np.asarray(heights, dtype=np.float64)
    if percentile is None:
        return float(h.min())
    if not 0.0 <= float(percentile) <= 100.0:
        raise ValueError(f"ground percentile must be in [0, 100], got {percentile}")
    return float(np.percentile(h, float(percentile)))


def _contact_and_speed(
    positions: np.ndarray,
    skeleton: Skeleton,
    frame_rate: float,
    height_cm: float,
    speed_cm_s: float,
    ground_cm: float | None,
    feet: SequenceABC[tuple[str, str]],
    ground_percentile: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    if not frame_rate > 0:
        raise ValueError(f"frame_rate must be > 0 Hz, got {frame_rate}")
    if ground_cm is not None and ground_percentile is not None:
        raise ValueError("give ground_cm or ground_percentile, not both")
    fp = foot_points(positions, skeleton, feet)
    if fp.shape[0] < 2:
        raise ValueError("foot contact needs at least 2 frames")
    ground = (
        ground_height(fp[..., 1], ground_percentile) if ground_cm is None else ground_cm
    )
    speed = np.linalg.norm(np.diff(fp[..., [0, 2]], axis=0), axis=-1) * frame_rate
    low = (fp[:-1, :, 1] - ground) <= height_cm
    return low & (speed < speed_cm_s), speed


def foot_contact(
    positions: np.ndarray,
    skeleton: Skeleton,
    frame_rate: float,
    *,
    height_cm: float = CONTACT_HEIGHT_CM,
    speed_cm_s: float = CONTACT_SPEED_CM_S,
    ground_cm: float | None = None,
    feet: SequenceABC[tuple[str, str]] = FEET,
    ground_percentile: float | None = None,
) -> np.ndarray:
    """Contact mask ``(T-1, F)`` per step t→t+1 and foot (see module docstring).

    Args:
        positions: ``(T, J, 3)`` FK positions in ASF units (Y up).
        skeleton: gives joint names and the unit conversion.
        frame_rate: Hz.
        height_cm: max height of the foot point above the ground.
        speed_cm_s: max horizontal speed of the foot point.
        ground_cm: ground height in cm; ``None``: from the sequence's foot
            points (:func:`ground_height` with ``ground_percentile``).
        feet: ``(toe base, toe tip)`` joint names per foot.
        ground_percentile: ``None``: the ground is the lowest foot point; else
            this percentile of the foot-point heights.

    Raises:
        ValueError: bad shapes, a non-positive frame rate, fewer than 2 frames,
            or both ``ground_cm`` and ``ground_percentile``.

    """
    contact, _ = _contact_and_speed(
        positions,
        skeleton,
        frame_rate,
        height_cm,
        speed_cm_s,
        ground_cm,
        feet,
        ground_percentile,
    )
    return contact


def foot_skate(
    positions: np.ndarray,
    skeleton: Skeleton,
    frame_rate: float,
    *,
    height_cm: float = CONTACT_HEIGHT_CM,
    speed_cm_s: float = CONTACT_SPEED_CM_S,
    ground_cm: float | None = None,
    feet: SequenceABC[tuple[str, str]] = FEET,
    ground_percentile: float | None = None,
) -> float:
    """Mean horizontal foot speed while in contact, cm/s (NaN if never in contact).

    Arguments as in :func:`foot_contact`. Lower is better.
    """
    contact, speed = _contact_and_speed(
        positions,
        skeleton,
        frame_rate,
        height_cm,
        speed_cm_s,
        ground_cm,
        feet,
        ground_percentile,
    )
    return float(speed[contact].mean()) if contact.any() else float("nan")


def path_foot_skates(
    values: np.ndarray,
    skeleton: Skeleton,
    frame_rate: float | None,
    *,
    ground_percentile: float | None = GROUND_PERCENTILE,
) -> np.ndarray:
    """Foot skate (cm/s) of each of ``S`` motions given as channel values.

    Args:
        values: ``(S, T, D)`` channel values in original units (ASF lengths,
            degrees), e.g. sample paths or ``y[None]`` for one recording.
        skeleton: the skeleton the channels belong to (forward kinematics).
        frame_rate: Hz; ``None`` or 0: every skate is NaN (speeds need it).
        ground_percentile: the ground rule of :func:`foot_contact` (default: the
            harness's :data:`GROUND_PERCENTILE`; ``None``: the lowest foot point).

    Returns:
        ``(S,)``: :func:`foot_skate` of each motion; NaN for a motion with a
        non-finite value or no contact step, and for all without a frame rate.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 3:
        raise ValueError(f"values must be (S, T, D), got shape {v.shape}")
    S, T, D = v.shape
    out = np.full(S, np.nan)
    ok = np.isfinite(v).all(axis=(1, 2))
    if not frame_rate or not ok.any():
        return out
    with np.errstate(all="ignore"):
        pos = skeleton.forward_kinematics(v[ok].reshape(-1, D))
    pos = pos.reshape(int(ok.sum()), T, *pos.shape[1:])
    out[ok] = [foot_skate(p, skeleton, float(frame_rate),
                          ground_percentile=ground_percentile) for p in pos]
    return out


def bone_length_error(positions: np.ndarray, skeleton: Skeleton) -> float:
    """Mean ``|FK segment length − rest length|`` over frames and bones, in cm."""
    p = _check_positions(positions, skeleton)
    rest = np.array(
        [np.linalg.norm(skeleton.bone(n).offset) for n in skeleton.joint_names[1:]]
    )
    err = np.abs(bone_lengths(skeleton, p) - rest)
    return float(err.mean() * skeleton.cm_per_unit)


def angle_channels(names: SequenceABC[str]) -> np.ndarray:
    """Which channels are joint angles (``bone.rx|ry|rz``): ``(D,)`` bool.

    The root's translations (``root.tx`` …, lengths) are not angles.
    """
    return np.array([str(n).rsplit(".", 1)[-1] in _ANGLE_DOFS for n in names])


def angular_speed(
    values: np.ndarray, channels: np.ndarray | None = None
) -> float | np.ndarray:
    """Mean absolute frame-to-frame angle change, degrees per frame.

    Args:
        values: ``(T, D)`` channel values in degrees (or ``(S, T, D)``: one value
            per path is then returned as an ``(S,)`` array).
        channels: ``(D,)`` bool or integer indices of the angle channels to use
            (``None``: all).

    Returns:
        The mean over frames ``t = 1 … T−1`` and the chosen channels of
        ``|wrap(θ_t − θ_{t−1})|`` with ``wrap`` into ``[-180, 180)``; NaN with
        fewer than 2 frames or no channel.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim not in (2, 3):
        raise ValueError(f"values must be (T, D) or (S, T, D), got shape {v.shape}")
    if channels is not None:
        v = v[..., np.asarray(channels)]
    if v.shape[-2] < 2 or v.shape[-1] == 0:
        out = np.full(v.shape[:-2], np.nan)
        return float(out) if v.ndim == 2 else out
    d = np.diff(v, axis=-2)
    d = (d + 180.0) % 360.0 - 180.0
    out = np.abs(d).mean(axis=(-2, -1))
    return float(out) if v.ndim == 2 else out


def hip_swing(
    values: np.ndarray,
    names: SequenceABC[str],
    hips: SequenceABC[str] = HIP_FLEXION,
) -> float | np.ndarray:
    """Hip swing amplitude: the std over frames of the hip flexion channels, degrees.

    Args:
        values: ``(T, D)`` channel values in degrees (or ``(S, T, D)``: an
            ``(S,)`` array, one per path).
        names: ``(D,)`` channel names (``"lfemur.rx"`` …).
        hips: the hip flexion channels, averaged.

    Returns:
        The mean over ``hips`` of each channel's std over frames; NaN when a
        channel is missing or there are fewer than 2 frames.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim not in (2, 3):
        raise ValueError(f"values must be (T, D) or (S, T, D), got shape {v.shape}")
    names = list(names)
    if not all(h in names for h in hips) or v.shape[-2] < 2:
        out = np.full(v.shape[:-2], np.nan)
        return float(out) if v.ndim == 2 else out
    idx = [names.index(h) for h in hips]
    out = v[..., idx].std(axis=-2).mean(axis=-1)
    return float(out) if v.ndim == 2 else out
