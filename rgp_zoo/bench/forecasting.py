"""Fit a preset and free-simulate under the honest protocol, as a task does.

:func:`fit_preset` (restarts, the best training ELBO wins) and
:func:`simulate_honest` are shared by the task's own scoring
(:mod:`rgp_zoo.bench.protocol`) and the recalibration fit
(:mod:`rgp_zoo.bench.calibration`); :func:`k_step_scores` re-seeds every ``k``
steps.

Every forecast goes through :func:`predict_pooled`. With ``restart_pooling =
"best"`` it simulates the chosen start alone, as a single-start task; with
``"ensemble"`` it pools the sample paths of every start (:func:`ensemble_of`),
a uniform mixture over the ``N`` fitted models that carries the spread between
their local optima (a deep ensemble over restarts). The ``S`` paths are split
as evenly as possible (:func:`path_shares`: ``S // N`` each, the remainder to
the first starts), and start ``r`` draws with ``restart_seeds(seed, N)[r]``,
``seed`` the forecast's own seed: start 0 keeps it, so ``N = 1`` is the
single-start forecast bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence as SequenceABC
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
    "RESTART_POOLINGS",
    "best_start",
    "check_restart_pooling",
    "ensemble_of",
    "fit_preset",
    "k_step_scores",
    "path_shares",
    "predict_pooled",
    "restart_seeds",
    "simulate_honest",
]

# what a task forecasts with when it fits several starts: the best training ELBO's
# start alone (the default), or the pooled paths of every start
RESTART_POOLINGS = ("best", "ensemble")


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
    """Seeds of ``restarts`` starts from one seed: ``seed`` first, then stable hashes.

    The fit seeds from the task seed, and in an ensemble each start's draw seeds
    from a forecast's seed (:func:`predict_pooled`). Start 0 keeps ``seed``, so
    ``restarts = 1`` reproduces the single start.
    """
    return [seed] + [sequence_seed(seed, f"restart/{r}") for r in range(1, restarts)]


def check_restart_pooling(pooling: Any, restarts: int, num_paths: int) -> None:
    """Refuse an unknown ``restart_pooling``, or an ensemble with too few paths.

    Raises:
        ConfigError: ``pooling`` not one of :data:`RESTART_POOLINGS`, or
            ``"ensemble"`` with ``num_paths < restarts`` (a start without paths).
    """
    from rgp_zoo.models.base import ConfigError

    if pooling not in RESTART_POOLINGS:
        raise ConfigError(
            f"restart_pooling must be one of {list(RESTART_POOLINGS)}, got {pooling!r}"
        )
    if pooling == "ensemble" and num_paths < restarts:
        raise ConfigError(
            f"restart_pooling = 'ensemble' gives every start at least one path, so "
            f"it needs num_paths >= restarts; got num_paths = {num_paths} and "
            f"restarts = {restarts}"
        )


def ensemble_of(starts: list[Any], pooling: str) -> list[Any] | None:
    """The fitted models whose paths are pooled: every start, or ``None`` (best)."""
    return list(starts) if pooling == "ensemble" else None


def path_shares(num_paths: int, n: int) -> list[int]:
    """Paths per start: ``num_paths // n`` each, the remainder to the first starts."""
    q, r = divmod(num_paths, n)
    return [q + (i < r) for i in range(n)]


def predict_pooled(
    architecture: Any,
    models: SequenceABC[Any],
    sequence: Sequence,
    *,
    num_paths: int,
    seed: int,
    **kw: Any,
) -> Any:
    """``architecture.predict`` of a uniform mixture over ``models``.

    Model ``r`` simulates ``path_shares(num_paths, N)[r]`` paths with seed
    ``restart_seeds(seed, N)[r]``; the paths (and latent paths, where every model
    has them) are concatenated in model order. One model is its own
    ``predict`` unchanged. A point forecast (``deterministic``: one path whatever
    ``num_paths``) is not pooled: the first model's stands, as a mixture of point
    masses is neither a point forecast nor a predictive spread.

    Args:
        architecture: registry entry of every model.
        models: fitted models (at least one), in start order.
        sequence: in the models' units.
        num_paths: S, the pooled paths (at least ``len(models)``).
        seed: the forecast's seed.
        **kw: the rest of ``predict``'s arguments (seed length, horizon).

    Returns:
        A :class:`~rgp_zoo.core.prediction.Prediction` with ``S`` paths.
    """
    n = len(models)
    shares, seeds = path_shares(num_paths, n), restart_seeds(seed, n)
    first = architecture.predict(
        models[0], sequence, num_paths=shares[0], seed=seeds[0], **kw
    )
    if n == 1 or first.deterministic:
        return first
    preds = [first] + [
        architecture.predict(m, sequence, num_paths=k, seed=s, **kw)
        for m, k, s in zip(models[1:], shares[1:], seeds[1:], strict=True)
    ]
    latent = [p.latent_samples for p in preds]
    return dataclasses.replace(
        first,
        samples=np.concatenate([np.asarray(p.samples) for p in preds], axis=0),
        latent_samples=None
        if any(z is None for z in latent)
        else np.concatenate([np.asarray(z) for z in latent], axis=0),
    )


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
    ensemble: list[Any] | None = None,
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
        ensemble: fitted models whose paths are pooled instead of ``fitted``'s
            alone (:func:`predict_pooled`); ``None``: ``fitted`` alone.

    Returns:
        Per sequence ``(paths (S, L+H, D), truth (L+H, D), honest normaliser,
        deterministic)``, paths and truth in original units.
    """
    proto = preset.protocol
    L = proto.seed_length
    train = delayed_batch(train, proto)
    honest, model = honest_and_model_units(train, sequences, proto)
    models = [fitted] if ensemble is None else ensemble
    out = []
    for i, seq in enumerate(sequences):
        H = forecast_horizon(seq, L, horizon, "calibration")
        seq_h = (
            training_stat_control(seq, honest[i]) if is_derived_control(seq) else seq
        )
        seq_in = delay_inputs(seq_h, resolved_input_delay(proto, seq))
        pred = predict_pooled(
            architecture,
            models,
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
