"""The evaluation protocol: normalise → fit → free-simulate each test sequence → score.

:func:`evaluate` fits a preset and hands the fitted model to :func:`score_fitted`,
which is public: it scores *any* fitted model on given sequences exactly as the
harness does. For a preset with normalisation scheme ``s`` (``per_sequence``,
``global``, ``per_class`` or ``none``) and seed length ``L``:

1. **Train.** Each training sequence is normalised under ``s`` and the
   architecture is fitted on the result.
2. **Simulate (honest).** Each test sequence is mapped into the model's units
   with *training* statistics only (a forecaster cannot know a test sequence's
   own mean and std): scheme ``s`` w.r.t. the training set, and for
   ``per_sequence`` presets the training statistics of the sequence's class
   (:func:`rgp_zoo.bench.scoring.scoring_normalisers`). A control derived from the
   outputs themselves (the mocap root delta, ``u`` named ``d_<root channel>``) is
   recomputed with the same training statistics. The model is seeded with the first
   ``L`` frames and simulates ``S`` paths for ``H = min(horizon, T − L)`` steps,
   with a seed drawn from the task seed and the sequence's name
   (:func:`~rgp_zoo.bench.scoring.sequence_seed`).
3. **Score, one path for every preset.** The paths are mapped back to original
   units and scored by :mod:`rgp_zoo.bench.scoring` under the **honest** protocol
   (training statistics of the sequence's class, simulated frames: ``mse``,
   ``rmse``, ``nlpd``, ``crps``, ``coverage``, ``calibration_error``, per-step
   curves) and the **thesis** convention (each test sequence's own statistics,
   seed frames counted: ``mse_thesis``). For ``per_sequence`` presets the thesis
   score re-simulates the sequence normalised by its own statistics, as the thesis
   did (so the model sees the units it was trained in); for the others the honest
   paths are rescored. Spread-based scores leave out the channels that never move
   in training (``channels_excluded``).
4. **Oracle controls.** When the control is derived from the future outputs the
   honest forecast reads ground truth it could not have (``oracle_control`` = 1 if
   the forecast depends on it). Every such task is also simulated with the
   control a forecaster has at test time, the seed window's mean root delta held
   constant, and scored the same way (``*_autonomous``).
5. **Foot skate (mocap with a skeleton).** The honest forecast's mean path, in
   original units, after the seed window, through forward kinematics:
   :func:`rgp_zoo.data.mocap.plausibility.foot_skate` in cm/s, with the recorded
   frames' value beside it (``foot_skate_truth``), both with the ground at the
   lowest foot point (kept as committed results have it). Beside them the
   scores a frozen or averaged forecast cannot win
   (:func:`rgp_zoo.bench.scoring.score_plausibility`): foot skate per sample path
   (median over paths) and of the mean path, with the ground at a low
   percentile of foot height, the recorded frames' under the same rule; joint
   angular speed and hip swing ratios against the recorded frames, and the
   ``motion_frozen`` flag. NaN for data without a skeleton.
6. **Calibration (opt-in, suite key ``calibration``).** Spread factors fitted on
   the training data alone (the tails of the training sequences or
   leave-one-sequence-out, simulated as in step 2) rescale the honest test paths
   about their mean, which are rescored as in step 3 (``*_cal``, ``*_cal_h``,
   ``spread_factor``; :mod:`rgp_zoo.bench.calibration`).

Every scalar score is the mean over test sequences (each scored on its own);
per-step scores are averaged over the sequences that reach that step. Every metric
is also kept per sequence, with group (class label) means.

Cost: one ``fit`` plus one to three ``predict`` calls per test sequence
(calibration: one more fit, or one per training sequence).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from rgp_zoo.bench.scoring import (
    PLAUSIBILITY_SCORES,
    is_frozen,
    moving_channels,
    score_paths,
    score_plausibility,
    scoring_normalisers,
    sequence_seed,
    summarise,
)
from rgp_zoo.data.errors import WindowError
from rgp_zoo.data.normalise import Normaliser, fit_normalisers, normalise_batch
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.infer.training import fit_model

__all__ = [
    "PROTOCOL_VERSION",
    "ProtocolResult",
    "autonomous_control",
    "best_start",
    "delay_inputs",
    "evaluate",
    "forecast_foot_skate",
    "honest_normaliser",
    "is_derived_control",
    "resolved_input_delay",
    "fit_preset",
    "restart_seeds",
    "score_fitted",
    "simulate_honest",
]

# how tasks are simulated and scored: part of every task's hash, so records scored
# another way are never reused. 1: the harness before the one scoring path; 2: the
# one scoring path (honest units by class, moving channels, training-statistics
# controls with oracle flags, causal inputs, per-sequence seeds by name)
PROTOCOL_VERSION = 2

# scores computed under each convention and kept per sequence
_SCALARS = ("mse", "rmse", "nlpd", "crps", "calibration_error")
_AUTONOMOUS = ("mse", "nlpd", "crps", "calibration_error")


@dataclasses.dataclass
class ProtocolResult:
    """What one (preset, dataset, seed) evaluation produced.

    Attributes:
        metrics: scalar scores, means over test sequences (``coverage`` and
            ``coverage_autonomous`` are lists over ``levels``).
        per_step: ``mse``/``crps`` per horizon step, ``(H_max,)`` lists (NaN past
            a sequence's end).
        per_sequence: names, labels (``""`` for none) and every metric per test
            sequence (``coverage``: one list over levels per sequence).
        groups: class label → metric means over that class's sequences.
        normalisers: per test sequence, the honest and thesis normalisers used
            (``{"honest": Normaliser, "thesis": Normaliser}``).
        elbo_trace: ELBO per observation per logged step.
        fit_seconds, compile_seconds, predict_seconds: timings.
        samples: test-sequence name → (paths ``(S, T, D)``, truth ``(T, D)``) in
            original units, for the ArviZ posterior-predictive file.
        samples_normalised: the same in honest units.
        deterministic: the forecasts carry no spread.
        calibration: what :mod:`rgp_zoo.bench.calibration` fitted (``None``: not
            asked for, or a point forecast).
        calibration_seconds: its wall time (``None``: not asked for).
    """

    metrics: dict[str, Any]
    per_step: dict[str, list[float]]
    per_sequence: dict[str, list[Any]]
    elbo_trace: list[float]
    fit_seconds: float
    compile_seconds: float
    predict_seconds: float
    samples: dict[str, tuple[np.ndarray, np.ndarray]]
    deterministic: bool
    groups: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    normalisers: list[dict[str, Normaliser]] = dataclasses.field(default_factory=list)
    samples_normalised: dict[str, tuple[np.ndarray, np.ndarray]] = dataclasses.field(
        default_factory=dict
    )
    calibration: dict[str, Any] | None = None
    calibration_seconds: float | None = None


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


def _training_stat_control(seq: Sequence, norm: Normaliser) -> Sequence:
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


def _delayed_batch(batch: SequenceBatch, protocol: Any) -> SequenceBatch:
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
        skeleton: the dataset's :class:`~rgp_zoo.data.mocap.asf.Skeleton`.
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


def _finite_or_nan(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def _mean(v: list[float]) -> float:
    arr = np.asarray(v, dtype=float)
    return float(np.mean(arr)) if arr.size else float("nan")


def _per_step_mean(arrs: list[np.ndarray]) -> list[float]:
    h_max = max(len(a) for a in arrs)
    padded = np.full((len(arrs), h_max), np.nan)
    for j, a in enumerate(arrs):
        padded[j, : len(a)] = a
    mean = np.full(h_max, np.nan)
    col_ok = ~np.all(np.isnan(padded), axis=0)
    with np.errstate(all="ignore"):
        mean[col_ok] = np.nanmean(padded[:, col_ok], axis=0)
    return mean.tolist()


def evaluate(
    architecture: Any,
    preset: Any,
    train: SequenceBatch,
    test: SequenceBatch,
    *,
    train_config: Any,
    seed: int,
    num_paths: int,
    horizon: int | None,
    levels: tuple[float, ...],
    skeleton: Any = None,
    restarts: int = 1,
    k_step: int | None = None,
    calibration: Any = None,
) -> ProtocolResult:
    """Fit one task and score it (see the module docstring).

    Args:
        architecture: registry entry.
        preset: :class:`~rgp_zoo.bench.presets.Preset`.
        train: the training split, original units.
        test: the test split, original units.
        train_config: the (budgeted) :class:`~rgp_zoo.infer.config.TrainConfig`.
        seed: the task seed (the fit uses it; each test sequence is simulated
            with :func:`~rgp_zoo.bench.scoring.sequence_seed`).
        num_paths: S.
        horizon: cap on simulated steps (``None``: to the end).
        levels: coverage levels.
        skeleton: the dataset's skeleton (mocap): adds ``foot_skate``,
            ``foot_skate_truth`` and the plausibility scores
            (:data:`~rgp_zoo.bench.scoring.PLAUSIBILITY_SCORES`); ``None``: NaN.
        restarts: fit this many starts (:func:`restart_seeds`) and keep the one
            with the best final training ELBO per observation; the rule, every
            start's ELBO and the chosen start are stored in ``metrics``
            (``restart_elbos``, ``restart_chosen``). Test data plays no part.
        k_step: also score ``k``-step-ahead forecasts (see :func:`score_fitted`).
        calibration: a :class:`~rgp_zoo.bench.calibration.CalibrationSettings`:
            fit spread factors on the training data only
            (:func:`~rgp_zoo.bench.calibration.fit_calibration`) and add the
            calibrated scores (``*_cal``, ``*_cal_h``, ``spread_factor``);
            ``None``: none. Point forecasts are left uncalibrated (NaN).

    Raises:
        ConfigError: ``restarts`` is not a positive integer.
        CalibrationError: no training sequence can give a calibration forecast.
        Whatever fitting or prediction raises (the runner records it).
    """
    if isinstance(restarts, bool) or not isinstance(restarts, int) or restarts < 1:
        from rgp_zoo.models.base import ConfigError

        raise ConfigError(f"restarts must be an integer >= 1, got {restarts!r}")
    fitted, starts, elbos, chosen, fit_wall = fit_preset(
        architecture,
        preset,
        train,
        train_config=train_config,
        seed=seed,
        restarts=restarts,
    )
    result = score_fitted(
        architecture,
        fitted,
        preset,
        train,
        test,
        seed=seed,
        num_paths=num_paths,
        horizon=horizon,
        levels=levels,
        skeleton=skeleton,
        k_step=k_step,
    )
    result.fit_seconds = float(sum(f.fit_seconds or 0.0 for f in starts)) or fit_wall
    result.compile_seconds = float(sum(f.compile_seconds or 0.0 for f in starts))
    if restarts > 1:
        result.metrics["restart_elbos"] = elbos
        result.metrics["restart_chosen"] = chosen
    if calibration is not None:
        from rgp_zoo.bench.calibration import apply_calibration, fit_calibration

        cal = None
        if not result.deterministic:
            cal = fit_calibration(
                architecture,
                preset,
                train,
                calibration,
                train_config=train_config,
                seed=seed,
                num_paths=num_paths,
                horizon=horizon,
                levels=levels,
                restarts=restarts,
            )
        apply_calibration(result, cal, preset=preset, train=train, levels=levels)
    return result


def fit_preset(
    architecture: Any,
    preset: Any,
    train: SequenceBatch,
    *,
    train_config: Any,
    seed: int,
    restarts: int = 1,
) -> tuple[Any, list[Any], list[float], int, float]:
    """Fit ``preset`` on ``train`` (original units) as :func:`evaluate` does.

    The controls are delayed as the preset says, every sequence is normalised
    under the preset's scheme with ``train``'s statistics, and ``restarts``
    starts (:func:`restart_seeds`) are fitted; the best final training ELBO wins.

    Returns:
        ``(fitted, starts, elbos, chosen, wall_seconds)``.
    """
    proto = preset.protocol
    config = preset.build_config(architecture)
    train_d = _delayed_batch(train, proto)
    train_n = normalise_batch(
        train_d,
        fit_normalisers(train_d, proto.normalisation, normalise_u=proto.normalise_u),
    )
    t0 = time.perf_counter()
    starts = []
    for start_seed in restart_seeds(seed, restarts):
        starts.append(fit_model(architecture, train_n, config, train_config,
                                seed=start_seed))
    fit_wall = time.perf_counter() - t0
    elbos = [_finite_or_nan(f.final_elbo_per_obs) for f in starts]
    chosen = best_start(elbos)
    return starts[chosen], starts, elbos, chosen, fit_wall


def restart_seeds(seed: int, restarts: int) -> list[int]:
    """Fit seeds of ``restarts`` starts: the task seed first, then stable hashes.

    Start 0 is the single-start fit, so ``restarts = 1`` reproduces it.
    """
    return [seed] + [sequence_seed(seed, f"restart/{r}") for r in range(1, restarts)]


def best_start(elbos: list[float]) -> int:
    """Index of the highest finite training ELBO (the first start if none is)."""
    arr = np.asarray(elbos, dtype=float)
    if not np.isfinite(arr).any():
        return 0
    return int(np.nanargmax(np.where(np.isfinite(arr), arr, -np.inf)))


def score_fitted(
    architecture: Any,
    fitted: Any,
    preset: Any,
    train: SequenceBatch,
    test: SequenceBatch,
    *,
    seed: int,
    num_paths: int,
    horizon: int | None,
    levels: tuple[float, ...],
    skeleton: Any = None,
    k_step: int | None = None,
) -> ProtocolResult:
    """Score an already fitted model on ``test`` with the harness's protocol.

    The fitted model must have been trained on ``train`` normalised under the
    preset's scheme (as :func:`evaluate` does); ``train`` supplies every statistic
    the scores use, so any sequences with the training set's channels can be
    scored (other subjects, other trials).

    Args:
        architecture: registry entry of ``fitted``.
        fitted: a :class:`~rgp_zoo.models.base.FittedModel`.
        preset: the preset it was fitted with (protocol: scheme, seed length).
        train: the training split in original units.
        test: the sequences to score, original units.
        seed: the task seed; sequence draws use
            :func:`~rgp_zoo.bench.scoring.sequence_seed` (independent of order).
        num_paths: S.
        horizon: cap on simulated steps (``None``: to the end).
        levels: coverage levels.
        skeleton: the dataset's skeleton (mocap foot skate and plausibility
            scores, :func:`~rgp_zoo.bench.scoring.score_plausibility`) or
            ``None`` (those scores NaN).
        k_step: also score ``k``-step-ahead forecasts: from every ``k``-th frame
            ``t ≥ L`` the model is seeded with the true frames ``t−L … t−1`` and
            simulates ``min(k, T − t)`` steps; the segments are pooled into
            ``kstep_mse``/``kstep_rmse``/``kstep_nlpd``/``kstep_crps``/
            ``kstep_coverage`` (honest units) and ``kstep_rmse_original``.

    Returns:
        A :class:`ProtocolResult` (timings of the fit taken from ``fitted``).

    Raises:
        WindowError: a test sequence no longer than the seed window.
    """
    proto = preset.protocol
    scheme, L = proto.normalisation, proto.seed_length
    train = _delayed_batch(train, proto)  # controls as the model was trained
    moving = moving_channels(train)
    honest_units, model_units = _honest_units(train, test, proto)
    thesis_units = scoring_normalisers(train, test, "thesis")
    # the thesis re-simulation of per-sequence presets: each test sequence in its
    # own units, controls too when the preset normalises them
    thesis_model_units = fit_normalisers(
        _delayed_batch(test, proto), "per_sequence", normalise_u=proto.normalise_u
    )

    seq_scores: dict[str, list[Any]] = {k: [] for k in _SCALARS + ("mse_thesis",)}
    seq_scores["coverage"] = []
    auto: dict[str, list[Any]] = {k: [] for k in _AUTONOMOUS + ("coverage",)}
    oracle: list[bool] = []
    steps: dict[str, list[np.ndarray]] = {"mse": [], "crps": []}
    skate: dict[str, list[float]] = {"foot_skate": [], "foot_skate_truth": []}
    plaus: dict[str, list[float]] = {k: [] for k in PLAUSIBILITY_SCORES}
    samples: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    samples_n: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    deterministic = False
    t_pred = 0.0
    rmse_orig: list[float] = []
    kstep: dict[str, list[Any]] = {}

    def simulate(
        seq_in: Sequence, norm: Normaliser, kw: dict
    ) -> tuple[Any, np.ndarray]:
        nonlocal t_pred, deterministic
        t1 = time.perf_counter()
        pred = architecture.predict(fitted, norm.transform(seq_in), **kw)
        t_pred += time.perf_counter() - t1
        deterministic = deterministic or bool(pred.deterministic)
        return pred, norm.inverse_y(np.asarray(pred.samples, dtype=np.float64))

    for i, seq in enumerate(test):
        H = _horizon(seq, L, horizon, "test")
        kw = dict(
            seed_length=L,
            horizon=H,
            num_paths=num_paths,
            seed=sequence_seed(seed, seq.name),
        )
        derived = is_derived_control(seq)
        delay = resolved_input_delay(proto, seq)
        seq_h = _training_stat_control(seq, honest_units[i]) if derived else seq
        pred, paths = simulate(delay_inputs(seq_h, delay), model_units[i], kw)
        truth = np.asarray(seq.y[: L + H], dtype=np.float64)
        det = bool(pred.deterministic)
        sc = score_paths(
            paths,
            truth,
            L,
            honest_units[i],
            moving=moving,
            levels=levels,
            deterministic=det,
        )
        if scheme == "per_sequence":  # the thesis re-simulated in its own units
            _, paths_t = simulate(delay_inputs(seq, delay), thesis_model_units[i], kw)
        else:
            paths_t = paths
        sc_t = score_paths(
            paths_t,
            truth,
            L,
            thesis_units[i],
            moving=moving,
            levels=levels,
            deterministic=det,
        )
        for k in _SCALARS:
            seq_scores[k].append(_finite_or_nan(getattr(sc, k)))
        seq_scores["mse_thesis"].append(_finite_or_nan(sc_t.mse_thesis))
        seq_scores["coverage"].append(sc.coverage)
        steps["mse"].append(sc.mse_per_step)
        steps["crps"].append(sc.crps_per_step)

        if derived:
            u_auto = autonomous_control(np.asarray(seq_h.u), L)
            seq_a = delay_inputs(seq_h.with_arrays(seq_h.y, u_auto), delay)
            _, paths_a = simulate(seq_a, model_units[i], kw)
            reads = not np.array_equal(paths_a, paths)
            sc_a = (
                score_paths(
                    paths_a,
                    truth,
                    L,
                    honest_units[i],
                    moving=moving,
                    levels=levels,
                    deterministic=det,
                )
                if reads
                else sc
            )
        else:
            reads, sc_a = False, sc
        oracle.append(reads)
        for k in _AUTONOMOUS:
            auto[k].append(_finite_or_nan(getattr(sc_a, k)))
        auto["coverage"].append(sc_a.coverage)

        rmse_orig.append(float(np.sqrt(np.mean((paths.mean(0) - truth)[L:] ** 2))))
        if k_step:
            seq_k = delay_inputs(seq_h, delay)
            for k, v in _k_step_scores(
                seq_k,
                model_units[i],
                honest_units[i],
                k_step,
                L,
                kw,
                simulate,
                moving=moving,
                levels=levels,
                deterministic=det,
            ).items():
                kstep.setdefault(k, []).append(v)
        samples[seq.name] = (paths, truth)
        samples_n[seq.name] = (
            honest_units[i].transform_y(paths),
            honest_units[i].transform_y(truth),
        )
        if skeleton is not None:
            with np.errstate(all="ignore"):
                mean_path = paths.mean(axis=0)
            rate = seq.frame_rate
            skate["foot_skate"].append(
                forecast_foot_skate(mean_path, skeleton, rate, L)
            )
            skate["foot_skate_truth"].append(
                forecast_foot_skate(truth, skeleton, rate, L)
            )
            pl = score_plausibility(
                paths, truth, L, skeleton, rate, seq.y_names, moving=moving
            )
        else:
            skate["foot_skate"].append(float("nan"))
            skate["foot_skate_truth"].append(float("nan"))
            pl = dict.fromkeys(PLAUSIBILITY_SCORES, float("nan"))
        for k in PLAUSIBILITY_SCORES:
            plaus[k].append(pl[k])

    metrics: dict[str, Any] = {
        k: _mean(v) for k, v in seq_scores.items() if k != "coverage"
    }
    metrics.update({k: summarise(v) for k, v in skate.items()})
    metrics.update({k: summarise(v) for k, v in plaus.items()})
    # the task's flag from its mean ratios (the per-sequence flags are kept too)
    metrics["motion_frozen"] = is_frozen(
        metrics["joint_speed_ratio"], metrics["joint_speed_ratio_late"]
    )
    metrics["coverage"] = (
        np.asarray(seq_scores["coverage"], float).mean(axis=0).tolist()
    )
    for k in _AUTONOMOUS:
        metrics[f"{k}_autonomous"] = _mean(auto[k])
    metrics["coverage_autonomous"] = (
        np.asarray(auto["coverage"], float).mean(axis=0).tolist()
    )
    metrics["rmse_original"] = _mean(rmse_orig)
    for k, v in kstep.items():
        metrics[f"kstep_{k}"] = (
            np.asarray(v, float).mean(axis=0).tolist() if k == "coverage" else _mean(v)
        )
    metrics["oracle_control"] = float(any(oracle))
    metrics["channels_excluded"] = float(np.sum(~moving))
    metrics["elbo_per_obs"] = _finite_or_nan(fitted.final_elbo_per_obs)

    names = [s.name for s in test]
    labels = [s.label or "" for s in test]
    per_sequence: dict[str, list[Any]] = {"names": names, "labels": labels}
    per_sequence.update(seq_scores)
    per_sequence.update({f"{k}_autonomous": v for k, v in auto.items()})
    per_sequence["oracle_control"] = oracle
    per_sequence["rmse_original"] = rmse_orig
    per_sequence.update({f"kstep_{k}": v for k, v in kstep.items()})
    per_sequence.update(skate)
    per_sequence.update(plaus)
    groups: dict[str, dict[str, Any]] = {}
    for lab in dict.fromkeys(labels):
        idx = [j for j, x in enumerate(labels) if x == lab]
        g = {
            k: _mean([seq_scores[k][j] for j in idx])
            for k in _SCALARS + ("mse_thesis",)
        }
        g["coverage"] = (
            np.asarray([seq_scores["coverage"][j] for j in idx], float)
            .mean(axis=0)
            .tolist()
        )
        g["n"] = len(idx)
        groups[lab] = g
    trace = np.asarray(fitted.elbo_trace, dtype=float).ravel()
    return ProtocolResult(
        metrics=metrics,
        per_step={k: _per_step_mean(v) for k, v in steps.items()},
        per_sequence=per_sequence,
        elbo_trace=trace.tolist(),
        fit_seconds=float(fitted.fit_seconds or 0.0),
        compile_seconds=float(fitted.compile_seconds or 0.0),
        predict_seconds=t_pred,
        samples=samples,
        deterministic=deterministic,
        groups=groups,
        normalisers=[
            {"honest": h, "thesis": t}
            for h, t in zip(honest_units, thesis_units, strict=True)
        ],
        samples_normalised=samples_n,
    )


def _horizon(seq: Sequence, seed_length: int, horizon: int | None, what: str) -> int:
    """``H = min(horizon, T − L)``; raises when nothing is left to forecast."""
    H = seq.T - seed_length if horizon is None else min(horizon, seq.T - seed_length)
    if H < 1:
        raise WindowError(
            f"{what} sequence {seq.name!r} has T={seq.T} steps, not more than the "
            f"seed window {seed_length}: nothing to forecast"
        )
    return H


def _honest_units(
    train: SequenceBatch, test: SequenceBatch, proto: Any
) -> tuple[list[Normaliser], list[Normaliser]]:
    """Per test sequence: the honest scoring units and the model's input units.

    ``train`` has its controls delayed already (:func:`_delayed_batch`).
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


def simulate_honest(
    architecture: Any,
    fitted: Any,
    preset: Any,
    train: SequenceBatch,
    sequences: SequenceBatch,
    *,
    seed: int,
    num_paths: int,
    horizon: int | None,
    seed_prefix: str = "",
) -> list[tuple[np.ndarray, np.ndarray, Normaliser, bool]]:
    """Free-simulate ``sequences`` as :func:`score_fitted` does its honest forecasts.

    Same units, controls, input delay, seed length and horizon.

    Args:
        architecture: registry entry of ``fitted``.
        fitted: the fitted model.
        preset: its preset (protocol).
        train: what ``fitted`` was fitted on, original units.
        sequences: to simulate, original units.
        seed: task seed; sequence ``s`` draws with
            ``sequence_seed(seed, seed_prefix + s.name)``.
        num_paths: S.
        horizon: cap on simulated steps.
        seed_prefix: keeps these draws apart from the test sequences'.

    Returns:
        Per sequence ``(paths (S, L+H, D), truth (L+H, D), honest normaliser,
        deterministic)``, paths and truth in original units.
    """
    proto = preset.protocol
    L = proto.seed_length
    train = _delayed_batch(train, proto)
    honest, model = _honest_units(train, sequences, proto)
    out = []
    for i, seq in enumerate(sequences):
        H = _horizon(seq, L, horizon, "calibration")
        seq_h = (
            _training_stat_control(seq, honest[i]) if is_derived_control(seq) else seq
        )
        seq_in = delay_inputs(seq_h, resolved_input_delay(proto, seq))
        pred = architecture.predict(
            fitted,
            model[i].transform(seq_in),
            seed_length=L,
            horizon=H,
            num_paths=num_paths,
            seed=sequence_seed(seed, seed_prefix + seq.name),
        )
        paths = model[i].inverse_y(np.asarray(pred.samples, dtype=np.float64))
        truth = np.asarray(seq.y[: L + H], dtype=np.float64)
        out.append((paths, truth, honest[i], bool(pred.deterministic)))
    return out


def _k_step_scores(
    seq: Sequence,
    model_norm: Normaliser,
    honest_norm: Normaliser,
    k: int,
    seed_length: int,
    kw: dict[str, Any],
    simulate: Any,
    *,
    moving: np.ndarray,
    levels: tuple[float, ...],
    deterministic: bool,
) -> dict[str, Any]:
    """Pooled ``k``-step-ahead scores of one sequence (see :func:`score_fitted`)."""
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ValueError(f"k_step must be an integer >= 1, got {k!r}")
    L = seed_length
    se, nlpd, crps, cov, se_orig, n = 0.0, 0.0, 0.0, np.zeros(len(levels)), 0.0, 0
    for t in range(L, seq.T, k):
        h = min(k, seq.T - t)
        part = seq.slice(t - L, t + h)
        seg_kw = dict(kw, horizon=h, seed=sequence_seed(kw["seed"], f"k{k}@{t}"))
        _, paths = simulate(part, model_norm, seg_kw)
        truth = np.asarray(part.y, dtype=np.float64)
        sc = score_paths(
            paths,
            truth,
            L,
            honest_norm,
            moving=moving,
            levels=levels,
            deterministic=deterministic,
        )
        se += sc.mse * h
        nlpd += sc.nlpd * h
        crps += sc.crps * h
        cov += np.asarray(sc.coverage, dtype=float) * h
        se_orig += float(np.mean((paths.mean(0) - truth)[L:] ** 2)) * h
        n += h
    return {
        "mse": se / n,
        "rmse": math.sqrt(se / n),
        "nlpd": nlpd / n,
        "crps": crps / n,
        "coverage": (cov / n).tolist(),
        "rmse_original": math.sqrt(se_orig / n),
    }


def is_finite_result(result: ProtocolResult) -> bool:
    """Whether the headline MSE is finite (a non-finite one marks divergence)."""
    return math.isfinite(result.metrics.get("mse", float("nan")))
