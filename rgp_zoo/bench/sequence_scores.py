"""Scores of one fitted model on each test sequence, and the task's means of them.

The steps of :func:`rgp_zoo.bench.protocol.score_fitted`: every test sequence's
units (:class:`TestUnits`), the simulator that times ``predict``
(:class:`Simulator`), the honest, thesis, autonomous, ``k``-step and motion scores
of one sequence (:func:`score_sequence`, collected in :class:`SequenceScores`),
and the task's metrics, per-sequence lists and per-class groups from them.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from rgp_zoo.bench.forecasting import k_step_scores, predict_pooled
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
from rgp_zoo.bench.units import (
    autonomous_control,
    delay_inputs,
    delayed_batch,
    finite_or_nan,
    forecast_foot_skate,
    forecast_horizon,
    honest_and_model_units,
    is_derived_control,
    mean_or_nan,
    resolved_input_delay,
    training_stat_control,
)
from rgp_zoo.data.normalise import Normaliser, fit_normalisers
from rgp_zoo.data.sequence import Sequence, SequenceBatch

__all__ = [
    "SCALARS",
    "AUTONOMOUS",
    "SequenceScores",
    "Simulator",
    "TestUnits",
    "label_groups",
    "per_sequence_scores",
    "score_motion",
    "score_sequence",
    "task_metrics",
]

# scores computed under each convention and kept per sequence
SCALARS = ("mse", "rmse", "nlpd", "crps", "calibration_error")
AUTONOMOUS = ("mse", "nlpd", "crps", "calibration_error")


@dataclasses.dataclass(frozen=True)
class TestUnits:
    """The units of every test sequence (see :func:`score_fitted`).

    ``honest``: scoring units; ``model``: what the model reads; ``thesis``: the
    thesis convention's scoring units; ``thesis_model``: the thesis
    re-simulation's inputs for per-sequence presets (``None`` otherwise);
    ``moving``: the channels that move in training ``(D,)``.
    """

    moving: np.ndarray
    honest: list[Normaliser]
    model: list[Normaliser]
    thesis: list[Normaliser]
    thesis_model: list[Normaliser] | None

    @classmethod
    def of(cls, train: SequenceBatch, test: SequenceBatch, proto: Any) -> TestUnits:
        """``train`` has its controls delayed already."""
        moving = moving_channels(train)
        honest, model = honest_and_model_units(train, test, proto)
        thesis = scoring_normalisers(train, test, "thesis")
        # the thesis re-simulation of per-sequence presets: each test sequence in
        # its own units, controls too when the preset normalises them
        thesis_model = fit_normalisers(
            delayed_batch(test, proto), "per_sequence", normalise_u=proto.normalise_u
        )
        if proto.normalisation != "per_sequence":
            thesis_model = None
        return cls(moving, honest, model, thesis, thesis_model)

    def at(self, i: int) -> tuple[Normaliser, Normaliser, Normaliser, Any, Any]:
        """Test sequence ``i``'s ``(honest, model, thesis, thesis_model, moving)``."""
        tm = None if self.thesis_model is None else self.thesis_model[i]
        return self.honest[i], self.model[i], self.thesis[i], tm, self.moving


class Simulator:
    """``architecture.predict`` in original units, timed; notes point forecasts.

    ``ensemble``: fitted models whose paths are pooled instead of ``fitted``'s
    alone (:func:`~rgp_zoo.bench.forecasting.predict_pooled`); ``None``:
    ``fitted`` alone.
    """

    def __init__(
        self, architecture: Any, fitted: Any, ensemble: list[Any] | None = None
    ) -> None:
        self.architecture, self.fitted = architecture, fitted
        self.models = [fitted] if ensemble is None else ensemble
        self.seconds = 0.0
        self.deterministic = False

    def __call__(
        self, seq_in: Sequence, norm: Normaliser, kw: dict
    ) -> tuple[Any, np.ndarray]:
        """Simulate ``seq_in`` read in ``norm``'s units; paths in original units."""
        t1 = time.perf_counter()
        pred = predict_pooled(
            self.architecture, self.models, norm.transform(seq_in), **kw
        )
        self.seconds += time.perf_counter() - t1
        self.deterministic = self.deterministic or bool(pred.deterministic)
        return pred, norm.inverse_y(np.asarray(pred.samples, dtype=np.float64))


@dataclasses.dataclass
class SequenceScores:
    """Per test sequence, every score of :func:`score_fitted`, in test order."""

    seq: dict[str, list[Any]] = dataclasses.field(
        default_factory=lambda: {
            **{k: [] for k in SCALARS + ("mse_thesis",)},
            "coverage": [],
        }
    )
    auto: dict[str, list[Any]] = dataclasses.field(
        default_factory=lambda: {k: [] for k in AUTONOMOUS + ("coverage",)}
    )
    oracle: list[bool] = dataclasses.field(default_factory=list)
    steps: dict[str, list[np.ndarray]] = dataclasses.field(
        default_factory=lambda: {"mse": [], "crps": []}
    )
    skate: dict[str, list[float]] = dataclasses.field(
        default_factory=lambda: {"foot_skate": [], "foot_skate_truth": []}
    )
    plaus: dict[str, list[float]] = dataclasses.field(
        default_factory=lambda: {k: [] for k in PLAUSIBILITY_SCORES}
    )
    samples: dict[str, tuple[np.ndarray, np.ndarray]] = dataclasses.field(
        default_factory=dict
    )
    samples_n: dict[str, tuple[np.ndarray, np.ndarray]] = dataclasses.field(
        default_factory=dict
    )
    rmse_orig: list[float] = dataclasses.field(default_factory=list)
    kstep: dict[str, list[Any]] = dataclasses.field(default_factory=dict)


def score_sequence(
    acc: SequenceScores,
    simulate: Simulator,
    seq: Sequence,
    units: tuple[Normaliser, Normaliser, Normaliser, Any, Any],
    proto: Any,
    *,
    seed: int,
    num_paths: int,
    horizon: int | None,
    levels: tuple[float, ...],
    skeleton: Any,
    k_step: int | None,
) -> None:
    """Simulate and score one test sequence into ``acc`` (see :func:`score_fitted`)."""
    honest, model, thesis, thesis_model, moving = units
    L = proto.seed_length
    H = forecast_horizon(seq, L, horizon, "test")
    kw = dict(
        seed_length=L,
        horizon=H,
        num_paths=num_paths,
        seed=sequence_seed(seed, seq.name),
    )
    derived = is_derived_control(seq)
    delay = resolved_input_delay(proto, seq)
    seq_h = training_stat_control(seq, honest) if derived else seq
    pred, paths = simulate(delay_inputs(seq_h, delay), model, kw)
    truth = np.asarray(seq.y[: L + H], dtype=np.float64)
    det = bool(pred.deterministic)
    score = dict(moving=moving, levels=levels, deterministic=det)
    sc = score_paths(paths, truth, L, honest, **score)
    if thesis_model is not None:  # the thesis re-simulated in its own units
        _, paths_t = simulate(delay_inputs(seq, delay), thesis_model, kw)
    else:
        paths_t = paths
    sc_t = score_paths(paths_t, truth, L, thesis, **score)
    for k in SCALARS:
        acc.seq[k].append(finite_or_nan(getattr(sc, k)))
    acc.seq["mse_thesis"].append(finite_or_nan(sc_t.mse_thesis))
    acc.seq["coverage"].append(sc.coverage)
    acc.steps["mse"].append(sc.mse_per_step)
    acc.steps["crps"].append(sc.crps_per_step)

    if derived:
        u_auto = autonomous_control(np.asarray(seq_h.u), L)
        seq_a = delay_inputs(seq_h.with_arrays(seq_h.y, u_auto), delay)
        _, paths_a = simulate(seq_a, model, kw)
        reads = not np.array_equal(paths_a, paths)
        sc_a = score_paths(paths_a, truth, L, honest, **score) if reads else sc
    else:
        reads, sc_a = False, sc
    acc.oracle.append(reads)
    for k in AUTONOMOUS:
        acc.auto[k].append(finite_or_nan(getattr(sc_a, k)))
    acc.auto["coverage"].append(sc_a.coverage)

    acc.rmse_orig.append(float(np.sqrt(np.mean((paths.mean(0) - truth)[L:] ** 2))))
    if k_step:
        seq_k = delay_inputs(seq_h, delay)
        for k, v in k_step_scores(
            seq_k, model, honest, k_step, L, kw, simulate, **score
        ).items():
            acc.kstep.setdefault(k, []).append(v)
    acc.samples[seq.name] = (paths, truth)
    acc.samples_n[seq.name] = (honest.transform_y(paths), honest.transform_y(truth))
    score_motion(acc, paths, truth, seq, L, skeleton, moving)


def score_motion(
    acc: SequenceScores,
    paths: np.ndarray,
    truth: np.ndarray,
    seq: Sequence,
    L: int,
    skeleton: Any,
    moving: np.ndarray,
) -> None:
    """Foot skate and plausibility of one forecast (NaN without a skeleton)."""
    if skeleton is not None:
        with np.errstate(all="ignore"):
            mean_path = paths.mean(axis=0)
        rate = seq.frame_rate
        acc.skate["foot_skate"].append(
            forecast_foot_skate(mean_path, skeleton, rate, L)
        )
        acc.skate["foot_skate_truth"].append(
            forecast_foot_skate(truth, skeleton, rate, L)
        )
        pl = score_plausibility(
            paths, truth, L, skeleton, rate, seq.y_names, moving=moving
        )
    else:
        acc.skate["foot_skate"].append(float("nan"))
        acc.skate["foot_skate_truth"].append(float("nan"))
        pl = dict.fromkeys(PLAUSIBILITY_SCORES, float("nan"))
    for k in PLAUSIBILITY_SCORES:
        acc.plaus[k].append(pl[k])


def task_metrics(
    acc: SequenceScores, moving: np.ndarray, fitted: Any
) -> dict[str, Any]:
    """The task's metrics: each score's mean over the test sequences."""
    metrics: dict[str, Any] = {
        k: mean_or_nan(v) for k, v in acc.seq.items() if k != "coverage"
    }
    metrics.update({k: summarise(v) for k, v in acc.skate.items()})
    metrics.update({k: summarise(v) for k, v in acc.plaus.items()})
    # the task's flag from its mean ratios (the per-sequence flags are kept too)
    metrics["motion_frozen"] = is_frozen(
        metrics["joint_speed_ratio"], metrics["joint_speed_ratio_late"]
    )
    metrics["coverage"] = np.asarray(acc.seq["coverage"], float).mean(axis=0).tolist()
    for k in AUTONOMOUS:
        metrics[f"{k}_autonomous"] = mean_or_nan(acc.auto[k])
    metrics["coverage_autonomous"] = (
        np.asarray(acc.auto["coverage"], float).mean(axis=0).tolist()
    )
    metrics["rmse_original"] = mean_or_nan(acc.rmse_orig)
    for k, v in acc.kstep.items():
        metrics[f"kstep_{k}"] = (
            np.asarray(v, float).mean(axis=0).tolist()
            if k == "coverage"
            else mean_or_nan(v)
        )
    metrics["oracle_control"] = float(any(acc.oracle))
    metrics["channels_excluded"] = float(np.sum(~moving))
    metrics["elbo_per_obs"] = finite_or_nan(fitted.final_elbo_per_obs)
    return metrics


def per_sequence_scores(
    acc: SequenceScores, test: SequenceBatch
) -> dict[str, list[Any]]:
    """Every score per test sequence, with the sequences' names and labels."""
    names = [s.name for s in test]
    labels = [s.label or "" for s in test]
    per_sequence: dict[str, list[Any]] = {"names": names, "labels": labels}
    per_sequence.update(acc.seq)
    per_sequence.update({f"{k}_autonomous": v for k, v in acc.auto.items()})
    per_sequence["oracle_control"] = acc.oracle
    per_sequence["rmse_original"] = acc.rmse_orig
    per_sequence.update({f"kstep_{k}": v for k, v in acc.kstep.items()})
    per_sequence.update(acc.skate)
    per_sequence.update(acc.plaus)
    return per_sequence


def label_groups(acc: SequenceScores, labels: list[str]) -> dict[str, dict[str, Any]]:
    """Per sequence label (class), the scalar scores' means and the coverage."""
    groups: dict[str, dict[str, Any]] = {}
    for lab in dict.fromkeys(labels):
        idx = [j for j, x in enumerate(labels) if x == lab]
        g = {
            k: mean_or_nan([acc.seq[k][j] for j in idx])
            for k in SCALARS + ("mse_thesis",)
        }
        g["coverage"] = (
            np.asarray([acc.seq["coverage"][j] for j in idx], float)
            .mean(axis=0)
            .tolist()
        )
        g["n"] = len(idx)
        groups[lab] = g
    return groups
