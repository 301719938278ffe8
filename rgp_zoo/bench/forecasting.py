"""Fit a preset and free-simulate under the honest protocol, as a task does.

:func:`fit_preset` (restarts, the best training ELBO wins) and
:func:`simulate_honest` are shared by the task's own scoring
(:mod:`rgp_zoo.bench.protocol`) and the recalibration fit
(:mod:`rgp_zoo.bench.calibration`); :func:`k_step_scores` re-seeds every ``k``
steps.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from rgp_zoo.bench.scoring import score_paths, sequence_seed
from rgp_zoo.bench.units import (
    delay_inputs,
    delayed_batch,
    finite_or_nan,
    forecast_horizon,
    honest_and_model_units,
    is_derived_control,
    resolved_input_delay,
    training_stat_control,
)
from rgp_zoo.data.normalise import Normaliser, fit_normalisers, normalise_batch
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.infer.training import fit_model

__all__ = [
    "best_start",
    "fit_preset",
    "k_step_scores",
    "restart_seeds",
    "simulate_honest",
]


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
    train_d = delayed_batch(train, proto)
    train_n = normalise_batch(
        train_d,
        fit_normalisers(train_d, proto.normalisation, normalise_u=proto.normalise_u),
    )
    t0 = time.perf_counter()
    starts = []
    for start_seed in restart_seeds(seed, restarts):
        starts.append(
            fit_model(architecture, train_n, config, train_config, seed=start_seed)
        )
    fit_wall = time.perf_counter() - t0
    elbos = [finite_or_nan(f.final_elbo_per_obs) for f in starts]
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
    train = delayed_batch(train, proto)
    honest, model = honest_and_model_units(train, sequences, proto)
    out = []
    for i, seq in enumerate(sequences):
        H = forecast_horizon(seq, L, horizon, "calibration")
        seq_h = (
            training_stat_control(seq, honest[i]) if is_derived_control(seq) else seq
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


def k_step_scores(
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
