"""The honest protocol's units, controls and input delay (no fitting, no scoring).

Which statistics a forecast is scored in (:func:`honest_normaliser`) and which a
model reads (:func:`model_normalisers`, seed-centred variants), how controls are
delayed (:func:`delay_inputs`) and what a forecaster may know of future controls
(:func:`autonomous_control`); see :mod:`rgp_zoo.bench.protocol` and
``docs/protocol.md``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from rgp_zoo.bench.scoring import scoring_normalisers
from rgp_zoo.data.errors import WindowError
from rgp_zoo.data.normalise import Normaliser, fit_normalisers
from rgp_zoo.data.sequence import Sequence, SequenceBatch

__all__ = [
    "OFFSET_SPREADS",
    "autonomous_control",
    "delay_inputs",
    "delayed_batch",
    "finite_or_nan",
    "forecast_foot_skate",
    "forecast_horizon",
    "honest_normaliser",
    "honest_and_model_units",
    "is_derived_control",
    "mean_or_nan",
    "model_normalisers",
    "per_step_mean",
    "resolved_input_delay",
    "seed_centred",
    "training_stat_control",
    "window_mean_spread",
]


def honest_normaliser(
    train: SequenceBatch, scheme: str, normalise_u: bool
) -> Normaliser:
    """Pooled training-set statistics (identity for ``none``).

    Kept for scripts that normalise a whole training set at once; the protocol
    itself uses :func:`model_normalisers` (per class where labelled).
    """
    if scheme == "none":
        return Normaliser.identity(train.D_y, train.D_u)
    return Normaliser.fit(list(train), normalise_u=normalise_u)


def model_normalisers(
    train: SequenceBatch, test: SequenceBatch, scheme: str, normalise_u: bool
) -> list[Normaliser]:
    """Per test sequence, the map into the model's units from training data only.

    ``global``/``per_class``/``none``: the preset's own scheme w.r.t. the training
    set. ``per_sequence`` (whose test statistics a forecaster cannot know): the
    honest scoring statistics (training statistics of the sequence's class), with
    the controls' training statistics when ``normalise_u``.
    """
    if scheme != "per_sequence":
        return fit_normalisers(test, scheme, reference=train, normalise_u=normalise_u)
    out = []
    for norm, seq in zip(scoring_normalisers(train, test, "honest"), test, strict=True):
        if normalise_u and seq.has_control:
            ref = [s for s in train if s.label == seq.label] or list(train)
            u_stats = Normaliser.fit(ref, normalise_u=True)
            norm = dataclasses.replace(norm, u_mean=u_stats.u_mean, u_std=u_stats.u_std)
        out.append(norm)
    return out


# departures of a seed window's mean within this many training spreads are read as
# motion, not as a person's offset. narx_mocap, seed 0, honest MSE over the 56
# moving channels on 35_05-08 / 02_01: training centring 0.449 0.438 0.458 0.689
# / 18.5; 1 spread 0.532 0.666 0.600 0.787 / 3.61; 3 spreads 0.449 0.438 0.458
# 0.693 / 3.64
OFFSET_SPREADS = 3.0


def window_mean_spread(train: SequenceBatch, seed_length: int) -> np.ndarray:
    """How far a seed window's mean strays from the training mean, per channel.

    The RMS deviation of every ``L``-frame window mean of the training sequences
    from their pooled mean, ``(D_y,)``.
    """
    y = [np.asarray(s.y, dtype=np.float64) for s in train]
    mu = np.concatenate(y).mean(axis=0)
    devs = []
    for v in y:
        if v.shape[0] < seed_length or seed_length < 1:
            continue
        c = np.cumsum(np.vstack([np.zeros((1, v.shape[1])), v]), axis=0)
        means = (c[seed_length:] - c[:-seed_length]) / seed_length
        devs.append(means - mu)
    if not devs:
        return np.zeros(mu.shape)
    return np.sqrt(np.mean(np.concatenate(devs) ** 2, axis=0))


def seed_centred(
    norm: Normaliser,
    seq: Sequence,
    seed_length: int,
    spread: np.ndarray | None = None,
) -> Normaliser:
    """``norm`` with each output's offset moved towards ``seq``'s seed window.

    Only the first ``seed_length`` frames, which the forecaster is given, are
    read; the scale stays the training one.

    Args:
        norm: the training-statistics normaliser.
        seq: the test sequence.
        seed_length: ``L``.
        spread: ``None``: the offset is the seed window's mean. Else ``(D_y,)``
            from :func:`window_mean_spread`: the departure ``d`` of the seed mean
            from the training mean is shrunk to ``max(0, 1 − (k·spread)²/d²)·d``
            with ``k =`` :data:`OFFSET_SPREADS`, so a departure within what
            training windows show moves nothing and a person's constant offset
            far beyond it is removed.
    """
    if seed_length < 1:
        return norm
    seed_mean = np.asarray(seq.y[:seed_length], dtype=np.float64).mean(axis=0)
    if spread is None:
        return dataclasses.replace(norm, y_mean=seed_mean)
    d = seed_mean - norm.y_mean
    bound = OFFSET_SPREADS * np.asarray(spread, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        keep = np.where(d != 0, np.maximum(0.0, 1.0 - bound**2 / d**2), 0.0)
    return dataclasses.replace(norm, y_mean=norm.y_mean + keep * d)


def is_derived_control(seq: Sequence) -> bool:
    """Whether ``seq.u`` is the root delta of its own outputs (thesis eq. 4.2).

    Such a control is computed from the future outputs: a forecast that reads it
    reads ground truth. It is recognised by its channel names, ``d_<y name>`` of
    the root channels (:func:`rgp_zoo.data.mocap.control.root_delta_names`).
    """
    from rgp_zoo.data.mocap.channels import ROOT_CHANNELS
    from rgp_zoo.data.mocap.control import root_delta_names

    if seq.u is None or len(seq.y_names) <= max(ROOT_CHANNELS):
        return False
    return tuple(seq.u_names) == root_delta_names(seq.y_names)


def training_stat_control(seq: Sequence, norm: Normaliser) -> Sequence:
    """The root-delta control recomputed with training statistics ``norm``."""
    from rgp_zoo.data.mocap.control import root_delta_control

    return seq.with_arrays(seq.y, root_delta_control(seq.y, normaliser=norm))


def resolved_input_delay(protocol: Any, seq: Sequence) -> int:
    """The preset's ``input_delay``, or the data's convention when unset.

    ``0`` (feedthrough) for a control derived from the outputs of the same frame
    (:func:`is_derived_control`), ``1`` (strictly causal) for an exogenous input;
    ``0`` for data without controls (nothing to shift).
    """
    delay = getattr(protocol, "input_delay", None)
    if seq.u is None:
        return 0
    if delay is None:
        return 0 if is_derived_control(seq) else 1
    return int(delay)


def delay_inputs(seq: Sequence, delay: int) -> Sequence:
    """``seq`` with controls shifted ``delay`` steps later: ``u'_t = u_{t−delay}``.

    With ``delay = 1`` a model's control window ``u'_t … u'_{t−L_u+1}`` is the
    strictly causal ``u_{t−1} … u_{t−L_u}``. The first ``delay`` rows, whose
    inputs precede the record, repeat ``u_0``.
    """
    if delay == 0 or seq.u is None:
        return seq
    u = np.asarray(seq.u)
    shifted = np.concatenate([np.repeat(u[:1], delay, axis=0), u[:-delay]], axis=0)
    return seq.with_arrays(seq.y, shifted)


def delayed_batch(batch: SequenceBatch, protocol: Any) -> SequenceBatch:
    """``batch`` with each sequence's controls delayed as ``protocol`` says."""
    return SequenceBatch(
        delay_inputs(s, resolved_input_delay(protocol, s)) for s in batch
    )


def autonomous_control(u: np.ndarray, seed_length: int) -> np.ndarray:
    """The control a forecaster has at test time: the seed window's mean step.

    Args:
        u: ``(T, D_u)`` root-delta control (row 0 is zero by construction).
        seed_length: ``L``; rows ``1 … L−1`` are known.

    Returns:
        ``(T, D_u)``: the first ``L`` rows of ``u``, then their mean (over rows
        ``1 … L−1``) held constant.
    """
    u = np.asarray(u, dtype=float)
    known = u[1:seed_length] if seed_length > 1 else u[:seed_length]
    held = known.mean(axis=0) if known.size else np.zeros(u.shape[1])
    out = u.copy()
    out[seed_length:] = held
    return out


def forecast_foot_skate(
    values: np.ndarray, skeleton: Any, frame_rate: float | None, seed_length: int
) -> float:
    """Foot skate (cm/s) of one motion's frames after the seed window.

    Args:
        values: ``(T, 62)`` channel values in original units (ASF lengths, degrees).
        skeleton: the dataset's :class:`~rgp_zoo.data.mocap.skeleton.Skeleton`.
        frame_rate: Hz (``None``: NaN, speeds need it).
        seed_length: frames to leave out at the start.

    Returns:
        The mean horizontal foot speed over contact steps; NaN when there are
        fewer than 2 frames, no contact, no frame rate or non-finite values.
    """
    from rgp_zoo.data.mocap.plausibility import foot_skate

    v = np.asarray(values, dtype=float)[seed_length:]
    if not frame_rate or v.shape[0] < 2 or not np.all(np.isfinite(v)):
        return float("nan")
    with np.errstate(all="ignore"):
        return foot_skate(skeleton.forward_kinematics(v), skeleton, float(frame_rate))


def finite_or_nan(x: Any) -> float:
    """``float(x)``, NaN when ``x`` is not a number (``None``, a string)."""
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def mean_or_nan(v: list[float]) -> float:
    """The mean of ``v`` (NaN when empty)."""
    arr = np.asarray(v, dtype=float)
    return float(np.mean(arr)) if arr.size else float("nan")


def per_step_mean(arrs: list[np.ndarray]) -> list[float]:
    """Per step, the NaN-ignoring mean over arrays of unequal length ``(H_j,)``."""
    h_max = max(len(a) for a in arrs)
    padded = np.full((len(arrs), h_max), np.nan)
    for j, a in enumerate(arrs):
        padded[j, : len(a)] = a
    mean = np.full(h_max, np.nan)
    col_ok = ~np.all(np.isnan(padded), axis=0)
    with np.errstate(all="ignore"):
        mean[col_ok] = np.nanmean(padded[:, col_ok], axis=0)
    return mean.tolist()


def forecast_horizon(
    seq: Sequence, seed_length: int, horizon: int | None, what: str
) -> int:
    """``H = min(horizon, T − L)``; raises when nothing is left to forecast."""
    H = seq.T - seed_length if horizon is None else min(horizon, seq.T - seed_length)
    if H < 1:
        raise WindowError(
            f"{what} sequence {seq.name!r} has T={seq.T} steps, not more than the "
            f"seed window {seed_length}: nothing to forecast"
        )
    return H


def honest_and_model_units(
    train: SequenceBatch, test: SequenceBatch, proto: Any
) -> tuple[list[Normaliser], list[Normaliser]]:
    """Per test sequence: the honest scoring units and the model's input units.

    ``train`` has its controls delayed already (:func:`delayed_batch`).
    """
    L = proto.seed_length
    honest = scoring_normalisers(train, test, "honest")
    model = model_normalisers(train, test, proto.normalisation, proto.normalise_u)
    centring = getattr(proto, "test_centring", None) or "training"
    if centring != "training":
        spread = window_mean_spread(train, L) if centring == "offset" else None
        model = [
            seed_centred(n, s, L, spread) for n, s in zip(model, test, strict=True)
        ]
    return honest, model
