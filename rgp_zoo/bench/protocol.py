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
   (:func:`~rgp_zoo.bench.scoring.sequence_seed`). With ``restarts = N`` the
   forecaster is the start of best training ELBO, or with ``restart_pooling =
   "ensemble"`` the uniform mixture of all ``N`` starts: each simulates its share
   of the ``S`` paths with its own seed
   (:func:`~rgp_zoo.bench.forecasting.predict_pooled`) and the paths are pooled.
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
from typing import Any

import numpy as np

from rgp_zoo.bench.calibration import apply_calibration, fit_calibration
from rgp_zoo.bench.forecasting import (
    RESTART_POOLINGS,
    best_start,
    check_restart_pooling,
    ensemble_of,
    fit_preset,
    predict_pooled,
    restart_seeds,
    simulate_honest,
)
from rgp_zoo.bench.sequence_scores import (
    SequenceScores,
    Simulator,
    TestUnits,
    label_groups,
    per_sequence_scores,
    score_sequence,
    task_metrics,
)
from rgp_zoo.bench.units import (
    autonomous_control,
    delay_inputs,
    delayed_batch,
    forecast_foot_skate,
    honest_normaliser,
    is_derived_control,
    per_step_mean,
    resolved_input_delay,
    seed_centred,
    window_mean_spread,
)
from rgp_zoo.data.normalise import Normaliser
from rgp_zoo.data.sequence import SequenceBatch

__all__ = [
    "PROTOCOL_VERSION",
    "RESTART_POOLINGS",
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
    "predict_pooled",
    "restart_seeds",
    "score_fitted",
    "seed_centred",
    "simulate_honest",
    "window_mean_spread",
]

# how tasks are simulated and scored: part of every task's hash, so records scored
# another way are never reused. 1: the harness before the one scoring path; 2: the
# one scoring path (honest units by class, moving channels, training-statistics
# controls with oracle flags, causal inputs, per-sequence seeds by name)
PROTOCOL_VERSION = 2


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
    restart_pooling: str = "best",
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
        restart_pooling: ``"best"``: forecast with the chosen start alone;
            ``"ensemble"``: pool the sample paths of every start, in every
            forecast the task scores (honest, thesis, autonomous, ``k``-step) and
            in the calibration refits, which fit all starts too
            (:func:`~rgp_zoo.bench.forecasting.predict_pooled`). The ELBO columns
            stay the chosen start's.
        k_step: also score ``k``-step-ahead forecasts (see :func:`score_fitted`).
        calibration: a :class:`~rgp_zoo.bench.calibration.CalibrationSettings`:
            fit spread factors on the training data only
            (:func:`~rgp_zoo.bench.calibration.fit_calibration`) and add the
            calibrated scores (``*_cal``, ``*_cal_h``, ``spread_factor``);
            ``None``: none. Point forecasts are left uncalibrated (NaN).

    Raises:
        ConfigError: ``restarts`` is not a positive integer, or
            ``restart_pooling`` is unknown or an ensemble has fewer paths than
            starts.
        CalibrationError: no training sequence can give a calibration forecast.
        Whatever fitting or prediction raises (the runner records it).
    """
    _check_restarts(restarts)
    check_restart_pooling(restart_pooling, restarts, num_paths)
    fit = {"train_config": train_config, "restarts": restarts}
    sim = {"seed": seed, "num_paths": num_paths, "horizon": horizon, "levels": levels}
    fitted, starts, elbos, chosen, fit_wall = fit_preset(
        architecture, preset, train, seed=seed, **fit
    )
    result = score_fitted(
        architecture,
        fitted,
        preset,
        train,
        test,
        skeleton=skeleton,
        k_step=k_step,
        ensemble=ensemble_of(starts, restart_pooling),
        **sim,
    )
    _record_fit(result, starts, fit_wall, restarts, elbos, chosen)
    if calibration is not None:
        pool = {"restart_pooling": restart_pooling}
        _calibrate(
            result, architecture, preset, train, calibration, **fit, **pool, **sim
        )
    return result


def _check_restarts(restarts: Any) -> None:
    """Refuse a ``restarts`` that is not a positive integer (``ConfigError``)."""
    if isinstance(restarts, bool) or not isinstance(restarts, int) or restarts < 1:
        from rgp_zoo.models.base import ConfigError

        raise ConfigError(f"restarts must be an integer >= 1, got {restarts!r}")


def _record_fit(
    result: ProtocolResult,
    starts: list[Any],
    fit_wall: float,
    restarts: int,
    elbos: list[float],
    chosen: int,
) -> None:
    """The fit's timings (summed over the starts) and, with restarts, their ELBOs."""
    result.fit_seconds = float(sum(f.fit_seconds or 0.0 for f in starts)) or fit_wall
    result.compile_seconds = float(sum(f.compile_seconds or 0.0 for f in starts))
    if restarts > 1:
        result.metrics["restart_elbos"] = elbos
        result.metrics["restart_chosen"] = chosen


def _calibrate(
    result: ProtocolResult,
    architecture: Any,
    preset: Any,
    train: SequenceBatch,
    calibration: Any,
    **fit: Any,
) -> None:
    """Fit spread factors on ``train`` and add the calibrated scores to ``result``.

    A point forecast gets no factors (its calibrated scores NaN). ``fit``: the
    keyword arguments of :func:`~rgp_zoo.bench.calibration.fit_calibration`
    (``levels`` among them).
    """
    cal = None
    if not result.deterministic:
        cal = fit_calibration(architecture, preset, train, calibration, **fit)
    apply_calibration(result, cal, preset=preset, train=train, levels=fit["levels"])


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
    ensemble: list[Any] | None = None,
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
        ensemble: fitted models (every start of one fit, ``fitted`` among them)
            whose sample paths are pooled in every forecast instead of
            ``fitted``'s alone (:func:`~rgp_zoo.bench.forecasting.predict_pooled`);
            ``None``: ``fitted`` alone. The ELBO and timings stay ``fitted``'s.

    Returns:
        A :class:`ProtocolResult` (timings of the fit taken from ``fitted``).

    Raises:
        WindowError: a test sequence no longer than the seed window.
    """
    proto = preset.protocol
    train = delayed_batch(train, proto)  # controls as the model was trained
    units = TestUnits.of(train, test, proto)
    simulate = Simulator(architecture, fitted, ensemble)
    acc = SequenceScores()
    for i, seq in enumerate(test):
        score_sequence(
            acc,
            simulate,
            seq,
            units.at(i),
            proto,
            seed=seed,
            num_paths=num_paths,
            horizon=horizon,
            levels=levels,
            skeleton=skeleton,
            k_step=k_step,
        )
    return _protocol_result(acc, units, simulate, fitted, test)


def _protocol_result(
    acc: SequenceScores,
    units: TestUnits,
    simulate: Simulator,
    fitted: Any,
    test: SequenceBatch,
) -> ProtocolResult:
    """The task's result from the pooled sequence scores."""
    trace = np.asarray(fitted.elbo_trace, dtype=float).ravel()
    return ProtocolResult(
        metrics=task_metrics(acc, units.moving, fitted),
        per_step={k: per_step_mean(v) for k, v in acc.steps.items()},
        per_sequence=per_sequence_scores(acc, test),
        elbo_trace=trace.tolist(),
        fit_seconds=float(fitted.fit_seconds or 0.0),
        compile_seconds=float(fitted.compile_seconds or 0.0),
        predict_seconds=simulate.seconds,
        samples=acc.samples,
        deterministic=simulate.deterministic,
        groups=label_groups(acc, [s.label or "" for s in test]),
        normalisers=[
            {"honest": h, "thesis": t}
            for h, t in zip(units.honest, units.thesis, strict=True)
        ],
        samples_normalised=acc.samples_n,
    )


def is_finite_result(result: ProtocolResult) -> bool:
    """Whether the headline MSE is finite (a non-finite one marks divergence)."""
    return math.isfinite(result.metrics.get("mse", float("nan")))
