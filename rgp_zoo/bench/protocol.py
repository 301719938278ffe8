"""The evaluation protocol: normalise → fit → free-simulate each test sequence → score.

For a preset with normalisation scheme ``s`` (``per_sequence``, ``global`` or
``none``) and seed length ``L``:

1. **Train.** Each training sequence is normalised under ``s`` (``global`` = the
   training set's pooled statistics) and the architecture is fitted on the result.
2. **Honest score (the headline).** Each test sequence is normalised with the
   *training* statistics (``global`` w.r.t. the training set; unchanged for ``none``),
   because a forecaster cannot know a test sequence's own mean and std. The model
   is seeded with its first ``L`` frames and free-simulates ``S`` paths for
   ``H = min(horizon, T − L)`` steps; the paths are scored in those normalised units
   by :func:`rgp_zoo.metrics.score_forecast` with the seed frames *excluded*
   (``mse``, ``rmse``, ``nlpd``, ``crps``, ``coverage``, ``calibration_error``,
   ``mse_per_step``, ``crps_per_step``).
3. **Thesis score (for comparability).** The reference thesis normalised each test
   sequence with its *own* statistics (for ``per_sequence`` presets) and averaged
   the squared error of the mean path over all frames *including* the ``L`` seed
   frames (its Table 4.1). ``mse_thesis`` is that number: the test sequence is
   normalised under ``s`` itself, simulated again (same seed) and scored with the
   seed frames included. For ``global``/``none`` presets the two normalisations
   coincide and one simulation serves both.

4. **Foot skate (mocap with a skeleton).** The honest forecast's mean path, in
   original units, after the seed window, through forward kinematics:
   :func:`rgp_zoo.data.mocap.plausibility.foot_skate` in cm/s (its own lowest foot
   point as the ground), with the recorded frames' value beside it
   (``foot_skate_truth``: real capture is not skate-free).

Every scalar score is the mean over test sequences (each sequence scored on its
own); per-step scores are averaged over the sequences that reach that step. The
per-sequence ``mse``/``mse_thesis``/``foot_skate`` and the sequences' class
labels (``Sequence.label``) are kept too (the thesis reports per sequence).

Cost: one ``fit`` plus one or two ``predict`` calls per test sequence; foot skate
one forward kinematics pass ``O(H·J)`` per test sequence.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from rgp_zoo.data.normalise import Normaliser, fit_normalisers, normalise_batch
from rgp_zoo.data.sequence import SequenceBatch

__all__ = ["ProtocolResult", "evaluate", "forecast_foot_skate", "honest_normaliser"]


@dataclasses.dataclass
class ProtocolResult:
    """What one (preset, dataset, seed) evaluation produced.

    Attributes:
        metrics: scalar scores (``coverage`` is a list over ``levels``).
        per_step: ``mse``/``crps`` per horizon step, ``(H_max,)`` lists (NaN past
            a sequence's end).
        per_sequence: names, labels (``""`` for none) and ``mse``/``mse_thesis``/
            ``foot_skate`` per test sequence.
        elbo_trace: ELBO per observation per logged step.
        fit_seconds, compile_seconds, predict_seconds: timings.
        samples: test-sequence name → (paths ``(S, T, D)``, truth ``(T, D)``) in
            original units, for the ArviZ posterior-predictive file.
        deterministic: the forecasts carry no spread.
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


def honest_normaliser(
    train: SequenceBatch, scheme: str, normalise_u: bool
) -> Normaliser:
    """Training-set statistics (identity for ``none``): what a forecaster may know."""
    if scheme == "none":
        return Normaliser.identity(train.D_y, train.D_u)
    return Normaliser.fit(list(train), normalise_u=normalise_u)


def _as_dict(scores: Any) -> dict[str, Any]:
    if isinstance(scores, dict):
        return scores
    if dataclasses.is_dataclass(scores):
        return {f.name: getattr(scores, f.name) for f in dataclasses.fields(scores)}
    return dict(vars(scores))


def _coverage(scores: dict[str, Any], levels: tuple[float, ...]) -> list[float]:
    """Coverage per level from ``score_forecast`` output."""
    cov = scores.get("coverage")
    out = []
    for lv in levels:
        val = float("nan")
        if isinstance(cov, dict):
            for k, v in cov.items():
                if abs(float(k) - lv) < 1e-9:
                    val = float(v)
        out.append(val)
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
        v = float(x)
    except (TypeError, ValueError):
        return float("nan")
    return v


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
    score_fn: Any = None,
    skeleton: Any = None,
) -> ProtocolResult:
    """Run the protocol for one task (see the module docstring).

    Args:
        architecture: registry entry.
        preset: :class:`~rgp_zoo.bench.presets.Preset`.
        train: the training split, original units.
        test: the test split, original units.
        train_config: the (budgeted) :class:`~rgp_zoo.infer.config.TrainConfig`.
        seed: the task seed (fit uses it; sequence ``i`` is simulated with
            ``seed + 1 + i``).
        num_paths: S.
        horizon: cap on simulated steps (``None``: to the end).
        levels: coverage levels.
        score_fn: defaults to :func:`rgp_zoo.metrics.score_forecast`.
        skeleton: the dataset's skeleton (mocap): adds ``foot_skate`` and
            ``foot_skate_truth``; ``None``: both NaN.

    Raises:
        Whatever fitting or prediction raises (the runner records it).
    """
    if score_fn is None:
        from rgp_zoo.metrics import score_forecast as score_fn
    proto = preset.protocol
    scheme, L = proto.normalisation, proto.seed_length
    config = preset.build_config(architecture)

    train_n = normalise_batch(
        train, fit_normalisers(train, scheme, normalise_u=proto.normalise_u)
    )
    t0 = time.perf_counter()
    fitted = architecture.fit(train_n, config, train_config, seed=seed)
    fit_wall = time.perf_counter() - t0

    honest = honest_normaliser(train, scheme, proto.normalise_u)
    thesis_norms = fit_normalisers(
        test, scheme, reference=train, normalise_u=proto.normalise_u
    )
    same_units = scheme != "per_sequence"

    scalars: dict[str, list[float]] = {
        k: []
        for k in ("mse", "mse_thesis", "rmse", "nlpd", "crps", "calibration_error")
    }
    coverage: list[list[float]] = []
    steps: dict[str, list[np.ndarray]] = {"mse": [], "crps": []}
    names: list[str] = []
    labels: list[str] = []
    skate: dict[str, list[float]] = {"foot_skate": [], "foot_skate_truth": []}
    samples: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    deterministic = False
    t_pred = 0.0
    for i, seq in enumerate(test):
        H = seq.T - L if horizon is None else min(horizon, seq.T - L)
        if H < 1:
            from rgp_zoo.data.errors import WindowError

            raise WindowError(
                f"test sequence {seq.name!r} has T={seq.T} steps, not more than the "
                f"seed window {L}: nothing to forecast"
            )
        kw = dict(seed_length=L, horizon=H, num_paths=num_paths, seed=seed + 1 + i)
        seq_h = honest.transform(seq)
        t1 = time.perf_counter()
        pred = architecture.predict(fitted, seq_h, **kw)
        t_pred += time.perf_counter() - t1
        deterministic = deterministic or bool(pred.deterministic)
        truth = seq_h.y[: L + H]
        sc = _as_dict(
            score_fn(
                pred.samples,
                truth,
                L,
                levels=levels,
                deterministic=bool(pred.deterministic),
            )
        )
        if same_units:
            mse_thesis = _finite_or_nan(sc["mse_thesis"])
        else:
            seq_t = thesis_norms[i].transform(seq)
            t1 = time.perf_counter()
            pred_t = architecture.predict(fitted, seq_t, **kw)
            t_pred += time.perf_counter() - t1
            sc_t = _as_dict(
                score_fn(
                    pred_t.samples,
                    seq_t.y[: L + H],
                    L,
                    levels=levels,
                    deterministic=bool(pred_t.deterministic),
                )
            )
            mse_thesis = _finite_or_nan(sc_t["mse_thesis"])
        for k in ("mse", "rmse", "nlpd", "crps", "calibration_error"):
            scalars[k].append(_finite_or_nan(sc.get(k)))
        scalars["mse_thesis"].append(mse_thesis)
        coverage.append(_coverage(sc, levels))
        steps["mse"].append(
            np.asarray(sc.get("mse_per_step", np.full(H, np.nan)), dtype=float)
        )
        steps["crps"].append(
            np.asarray(sc.get("crps_per_step", np.full(H, np.nan)), dtype=float)
        )
        names.append(seq.name)
        labels.append(seq.label or "")
        paths = honest.inverse_y(np.asarray(pred.samples))
        samples[seq.name] = (paths, np.asarray(seq.y[: L + H]))
        if skeleton is not None:
            with np.errstate(all="ignore"):
                mean_path = paths.mean(axis=0)
            rate = seq.frame_rate
            skate["foot_skate"].append(
                forecast_foot_skate(mean_path, skeleton, rate, L)
            )
            skate["foot_skate_truth"].append(
                forecast_foot_skate(seq.y[: L + H], skeleton, rate, L)
            )
        else:
            skate["foot_skate"].append(float("nan"))
            skate["foot_skate_truth"].append(float("nan"))

    h_max = max(len(a) for a in steps["mse"])
    per_step = {}
    for k, arrs in steps.items():
        padded = np.full((len(arrs), h_max), np.nan)
        for j, a in enumerate(arrs):
            padded[j, : len(a)] = a
        with np.errstate(all="ignore"):
            col_ok = ~np.all(np.isnan(padded), axis=0)
            mean = np.full(h_max, np.nan)
            mean[col_ok] = np.nanmean(padded[:, col_ok], axis=0)
        per_step[k] = mean.tolist()

    def _mean(v: list[float]) -> float:
        arr = np.asarray(v, dtype=float)
        return float(np.mean(arr)) if arr.size else float("nan")

    def _nanmean(v: list[float]) -> float:
        arr = np.asarray(v, dtype=float)
        ok = np.isfinite(arr)
        return float(np.mean(arr[ok])) if ok.any() else math.nan

    metrics: dict[str, Any] = {k: _mean(v) for k, v in scalars.items()}
    metrics.update({k: _nanmean(v) for k, v in skate.items()})
    metrics["coverage"] = np.asarray(coverage, dtype=float).mean(axis=0).tolist()
    trace = np.asarray(fitted.elbo_trace, dtype=float).ravel()
    metrics["elbo_per_obs"] = _finite_or_nan(fitted.final_elbo_per_obs)
    fit_seconds = float(fitted.fit_seconds) if fitted.fit_seconds else fit_wall
    return ProtocolResult(
        metrics=metrics,
        per_step=per_step,
        per_sequence={
            "names": names,
            "labels": labels,
            "mse": scalars["mse"],
            "mse_thesis": scalars["mse_thesis"],
            "foot_skate": skate["foot_skate"],
        },
        elbo_trace=trace.tolist(),
        fit_seconds=fit_seconds,
        compile_seconds=float(fitted.compile_seconds or 0.0),
        predict_seconds=t_pred,
        samples=samples,
        deterministic=deterministic,
    )


def is_finite_result(result: ProtocolResult) -> bool:
    """Whether the headline MSE is finite (a non-finite one marks divergence)."""
    return math.isfinite(result.metrics.get("mse", float("nan")))
