r"""Free-simulation cross-validation of a grid of ridge AR/ARX candidates.

How :class:`~rgp_zoo.models.ridge_ar.RidgeAR` scores its (lags, penalty)
candidates by the error the benchmark scores, the free simulation, not the one-step
error (Ljung 1999):

* :func:`cv_folds`: with ``N >=`` :data:`MIN_LOO_SEQUENCES` training sequences,
  leave-one-sequence-out (fit on ``N − 1``, seed the held-out one with its first
  ``seed_length`` frames, simulate the rest); with fewer, one validation split (fit
  on the head of each sequence, simulate its held-back tail);
* :func:`score_candidates`: per lag pair the windows of each fold's training part
  are decomposed once (:func:`~rgp_zoo.models.ridge_algebra.ridge_basis`), every
  penalty's weights follow, and the noise-free simulations of all (held-out
  sequence, penalty) candidates run as one batched ``lax.scan``
  (:func:`cv_errors`; lags padded with zero weights to a few shared layouts, so a
  grid compiles a few simulations). Optionally each output also takes its own
  best penalty and that coupled combination is scored too;
* :func:`ranked_candidates`: the candidates by CV score, best first, in the order
  the stability guard tries them.

A simulation that diverges (non-finite values) scores ``+inf``.

Cost: per lag pair and fold a Gram eigendecomposition ``O(n P min(n, P))`` and
``O(K P r D)`` for the ``K`` penalties' weights (``r = min(n, P)``); simulations
``O(F K H P D)`` for ``F`` held-out simulations of ``H`` steps.

References: Ljung (1999), *System Identification: Theory for the User*, for choosing
a model structure by its simulation error on validation data.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from rgp_zoo.data.errors import WindowError
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.windows import first_target_index, lag_stack, narx_windows
from rgp_zoo.models.base import IncompatibleDataError
from rgp_zoo.models.ridge_algebra import penalties_per_output, ridge_basis

__all__ = [
    "MIN_LOO_SEQUENCES",
    "CVScores",
    "Fold",
    "HeldOut",
    "cv_errors",
    "cv_folds",
    "ranked_candidates",
    "score_candidates",
    "stacked_windows",
]

#: fewer training sequences than this: a validation split instead of leave-one-out
MIN_LOO_SEQUENCES = 3
#: models with at most this many weights (P·D) share one CV simulation layout
_SMALL_MODEL = 4096


#: candidates simulated together by :func:`_mean_rollouts` (their weights, ~0.6 MB
#: each for 20 lags of 62 channels, stay in cache for all steps; faster than
#: streaming every candidate's weights through each step: ``docs/performance.md``,
#: *Measurements behind the code*)
_CHUNK = 4


def _simulate(
    w: jax.Array, b: jax.Array, y_init: jax.Array, u_windows: jax.Array
) -> jax.Array:
    """Noise-free simulation of B candidates, each with its own history.

    Args:
        w: weights ``(B, P, D)`` (``P = L_y·D + Q``).
        b: biases ``(B, D)``.
        y_init: output histories ``(B, L_y, D)``, most recent first.
        u_windows: control windows ``(B, H, Q)`` (``Q = L_u·D_u``, may be 0).

    Returns:
        Mean paths ``(B, H, D)``.
    """
    n = w.shape[0]

    def step(hist: jax.Array, u_win: jax.Array) -> tuple[jax.Array, jax.Array]:
        x = jnp.concatenate([hist.reshape(n, -1), u_win], axis=1)  # (B, P)
        y = jnp.einsum("bp,bpd->bd", x, w) + b
        return jnp.concatenate([y[:, None], hist[:, :-1]], axis=1), y

    _, ys = jax.lax.scan(step, y_init, jnp.swapaxes(u_windows, 0, 1))
    return jnp.swapaxes(ys, 0, 1)


@jax.jit
def _mean_rollouts(
    w: jax.Array, b: jax.Array, y_init: jax.Array, u_windows: jax.Array
) -> jax.Array:
    """:func:`_simulate` in chunks of :data:`_CHUNK` candidates (B a multiple)."""
    n = w.shape[0] // _CHUNK

    def chunks(z: jax.Array) -> jax.Array:
        return z.reshape(n, _CHUNK, *z.shape[1:])

    out = jax.lax.map(
        lambda args: _simulate(*args), tuple(map(chunks, (w, b, y_init, u_windows)))
    )
    return out.reshape(-1, *out.shape[2:])


@dataclass(frozen=True)
class HeldOut:
    """One CV simulation: ``sequence`` simulated from step ``start`` for ``horizon``."""

    sequence: Sequence
    start: int
    horizon: int


@dataclass(frozen=True)
class Fold:
    """Sequences to fit on and the simulations that score the fit."""

    train: tuple[Sequence, ...]
    held_out: tuple[HeldOut, ...]


def cv_folds(
    train: SequenceBatch,
    *,
    seed_length: int,
    horizon: int | None,
    validation_fraction: float,
) -> tuple[list[Fold], bool]:
    """Leave-one-sequence-out folds, or one validation split for ``N < 3``.

    Args:
        train: the ``N`` training sequences.
        seed_length: true frames seeding each held-out simulation (the
            configuration's ``cv_seed_length``).
        horizon: cap on simulated steps (``None``: to the end of each held-out
            sequence or validation part).
        validation_fraction: the held-back tail of each sequence for ``N <``
            :data:`MIN_LOO_SEQUENCES`, in (0, 1).

    Returns:
        The folds and whether it is the validation split.

    Raises:
        ~rgp_zoo.models.base.IncompatibleDataError: a sequence too short to seed
            and score.
    """
    seed = seed_length

    def capped(steps: int) -> int:
        return steps if horizon is None else min(steps, horizon)

    seqs = list(train)
    if len(seqs) >= MIN_LOO_SEQUENCES:
        for s in seqs:
            if s.T <= seed:
                raise IncompatibleDataError(
                    f"ridge_ar's leave-one-out CV seeds each held-out sequence with "
                    f"cv_seed_length={seed} frames; sequence {s.name!r} has only "
                    f"T={s.T}"
                )
        folds = [
            Fold(
                tuple(seqs[:i] + seqs[i + 1 :]),
                (HeldOut(s, seed, capped(s.T - seed)),),
            )
            for i, s in enumerate(seqs)
        ]
        return folds, False
    fits, held = [], []
    for s in seqs:
        n_val = max(1, round(validation_fraction * s.T))
        start = s.T - n_val
        if start < seed + 1:
            raise IncompatibleDataError(
                f"ridge_ar's validation split holds back the last {n_val} of "
                f"sequence {s.name!r}'s T={s.T} steps, leaving {start} before it: "
                f"fewer than cv_seed_length + 1 = {seed + 1} to seed and fit"
            )
        fits.append(s.slice(0, start))
        held.append(HeldOut(s, start, capped(n_val)))
    return [Fold(tuple(fits), tuple(held))], True


def stacked_windows(
    seqs: tuple[Sequence, ...], lag_y: int, lag_u: int
) -> tuple[np.ndarray, np.ndarray]:
    """Stacked :func:`~rgp_zoo.data.windows.narx_windows` of ``seqs``, in float64.

    Sequences too short for the lags are skipped.

    Returns:
        Regressors ``X (n, P)`` and targets ``Y (n, D)``, ``P = L_y·D + L_u·D_u``.

    Raises:
        ~rgp_zoo.data.errors.WindowError: no sequence is long enough.
    """
    parts = [
        narx_windows(s, lag_y, lag_u)
        for s in seqs
        if first_target_index(lag_y, lag_u) < s.T
    ]
    if not parts:
        raise WindowError(
            f"no training sequence is long enough for lags L_y={lag_y}, L_u={lag_u}"
        )
    xs, ys = zip(*parts, strict=True)
    return (
        np.concatenate(xs).astype(np.float64),
        np.concatenate(ys).astype(np.float64),
    )


def _simulation_inputs(h: HeldOut, lag_y: int, lag_u: int, h_max: int):  # noqa: ANN202
    """History ``(L_y, D)``, control windows ``(h_max, Q)`` (zero-padded), truth."""
    s = h.sequence
    y_init = s.y[h.start - lag_y : h.start][::-1]
    if lag_u > 0:
        t_index = np.arange(h.start, h.start + h.horizon)
        u_win = lag_stack(np.asarray(s.u), lag_u, 0, t_index)
    else:
        u_win = np.zeros((h.horizon, 0))
    u_win = np.pad(u_win, ((0, h_max - h.horizon), (0, 0)))
    return y_init, u_win, s.y[h.start : h.start + h.horizon]


def _pad_lags(
    w: np.ndarray, lags: tuple[int, int], padded: tuple[int, int], dims: tuple[int, int]
) -> np.ndarray:
    """Weights ``(…, P, D)`` of lags ``(L_y, L_u)`` laid out for larger lags.

    Zero rows for the extra lags: the same model, in a shape shared by the grid.
    """
    (ly, lu), (ly_pad, lu_pad), (d_y, d_u) = lags, padded, dims
    if (ly, lu) == (ly_pad, lu_pad):
        return w
    lead, d = w.shape[:-2], w.shape[-1]
    return np.concatenate(
        [
            w[..., : ly * d_y, :],
            np.zeros((*lead, (ly_pad - ly) * d_y, d)),
            w[..., ly * d_y :, :],
            np.zeros((*lead, (lu_pad - lu) * d_u, d)),
        ],
        axis=-2,
    )


def _simulated_lags(
    lags: tuple[int, int], largest: tuple[int, int], dims: tuple[int, int]
) -> tuple[int, int]:
    """The lags a candidate's CV simulation is laid out for (:func:`_pad_lags`).

    Each distinct layout compiles its own simulation (~0.3 s). A small model
    (at most :data:`_SMALL_MODEL` weights at the largest lags) is simulated at the
    largest lags, one layout for the whole grid; a larger one at the next multiple
    of 4 of each lag (capped by the largest), so that a grid of 20 lags of 62
    channels compiles 5 simulations instead of 20 for ~14 % more arithmetic.
    """
    (d_y, d_u) = dims
    if (largest[0] * d_y + largest[1] * d_u) * d_y <= _SMALL_MODEL:
        return largest

    def bucket(lag: int, top: int) -> int:
        return max(lag, min(-(-lag // 4) * 4, top))

    return bucket(lags[0], largest[0]), bucket(lags[1], largest[1])


def cv_errors(
    folds: list[Fold],
    candidates: list[tuple[np.ndarray, np.ndarray]],
    lag_y: int,
    lag_u: int,
) -> np.ndarray:
    """Free-simulation MSE per output ``(J, K, D)`` of every held-out simulation.

    Args:
        folds: the CV folds.
        candidates: per fold, K models' weights ``(K, P, D)`` and biases ``(K, D)``
            (fitted on the fold's training part), laid out for these lags.
        lag_y: the output lags of the weights' layout.
        lag_u: the control lags of the weights' layout.

    Returns:
        Squared error averaged over each simulation's steps; ``+inf`` where the
        output's simulated values are not all finite.
    """
    k = candidates[0][0].shape[0]
    h_max = max(h.horizon for f in folds for h in f.held_out)
    ws, bs, inits, us, truths = [], [], [], [], []
    for fold, (w, b) in zip(folds, candidates, strict=True):
        for h in fold.held_out:
            y_init, u_win, truth = _simulation_inputs(h, lag_y, lag_u, h_max)
            ws.append(w)
            bs.append(b)
            inits.append(np.broadcast_to(y_init, (k, *y_init.shape)))
            us.append(np.broadcast_to(u_win, (k, *u_win.shape)))
            truths.append(truth)
    arrays = [np.concatenate(z) for z in (ws, bs, inits, us)]
    n = arrays[0].shape[0]
    pad = -n % _CHUNK  # repeat the last candidate to fill the last chunk
    arrays = [np.concatenate([z, np.repeat(z[-1:], pad, axis=0)]) for z in arrays]
    paths = np.asarray(_mean_rollouts(*(jnp.asarray(z) for z in arrays)))
    paths = paths[:n].reshape(len(truths), k, h_max, -1)
    errors = np.empty((len(truths), k, paths.shape[-1]))
    with np.errstate(all="ignore"):
        for j, truth in enumerate(truths):
            err = np.mean((paths[j, :, : truth.shape[0]] - truth[None]) ** 2, axis=1)
            errors[j] = np.where(np.isfinite(err), err, np.inf)
    return errors


@dataclass(frozen=True)
class CVScores:
    """The CV table of ``G`` lag pairs × ``K`` penalties, ``J`` held-out simulations.

    Attributes:
        sequence_score: free-simulation MSE ``(G, J, K)`` of each held-out
            simulation (the mean over the outputs).
        score: ``(G, K)``, the mean over the held-out simulations (``+inf`` where
            one diverged).
        lambda_per_output: per lag pair, each output's best penalty ``(G, D)``
            (``None`` unless per-output penalties were scored).
        score_per_output: ``(G,)``, the CV score of each lag pair's per-output
            combination (``None`` unless scored).
    """

    sequence_score: np.ndarray
    score: np.ndarray
    lambda_per_output: np.ndarray | None = None
    score_per_output: np.ndarray | None = None


def score_candidates(
    folds: list[Fold],
    grid: list[tuple[int, int]],
    lambdas: np.ndarray,
    dims: tuple[int, int],
    *,
    per_output: bool = False,
) -> CVScores:
    """The free-simulation CV score of every (lag pair, penalty) candidate.

    Per lag pair, each fold's training windows are decomposed once and give every
    shared penalty's weights, whose held-out simulations run as one batch. With
    ``per_output``, output ``d`` of each lag pair also takes the grid value with
    its lowest CV error (all outputs at one shared value), and the coupled
    simulation of that combination is scored (one batch for every lag pair, at
    the largest lags).

    Args:
        folds: the CV folds (:func:`cv_folds`).
        grid: the ``G`` lag pairs ``(L_y, L_u)``.
        lambdas: the penalty grid ``(K,)``.
        dims: ``(D_y, D_u)`` of the training data.
        per_output: also score one penalty per output.

    Returns:
        The CV table.
    """
    d, d_u = dims
    largest = (max(ly for ly, _ in grid), max(lu for _, lu in grid))
    shared = penalties_per_output(lambdas, d)
    table, po_lambda, po_candidates = [], [], [[] for _ in folds]
    for ly, lu in grid:
        bases = [ridge_basis(*stacked_windows(f.train, ly, lu)) for f in folds]
        sim = _simulated_lags((ly, lu), largest, (d, d_u))
        candidates = [
            (_pad_lags(w, (ly, lu), sim, (d, d_u)), b)
            for w, b, _ in (basis.weights(shared) for basis in bases)
        ]
        err = cv_errors(folds, candidates, *sim)  # (J, K, D)
        table.append(err.mean(axis=2))
        if per_output:
            # each output's best penalty with the others at the same one; the
            # coupled simulation of that combination is what is scored
            lam_d = lambdas[np.argmin(err.mean(axis=0), axis=0)]  # (D,)
            po_lambda.append(lam_d)
            for i, basis in enumerate(bases):
                w, b, _ = basis.weights(lam_d[None])
                po_candidates[i].append((_pad_lags(w, (ly, lu), largest, (d, d_u)), b))
    table = np.stack(table)  # (G, J, K)
    score = table.mean(axis=1)  # (G, K); +inf where a held-out one diverged
    if not per_output:
        return CVScores(table, score)
    # one simulation batch for every lag's combination (padded lags)
    stacked = [
        (np.concatenate([w for w, _ in c]), np.concatenate([b for _, b in c]))
        for c in po_candidates
    ]
    po_table = cv_errors(folds, stacked, *largest).mean(axis=2)  # (J, G)
    return CVScores(table, score, np.stack(po_lambda), po_table.mean(axis=0))


def ranked_candidates(score: np.ndarray, po_score: np.ndarray | None) -> np.ndarray:
    """Candidate indices by CV score, best first (the order the guard tries them).

    Index ``i < G·K`` is the shared-penalty candidate ``divmod(i, K)`` of ``score
    (G, K)``; ``G·K + g`` the per-output combination of lag ``g`` (``po_score
    (G,)``). The sort is stable, so ties keep that order: the first candidate is
    the shared argmin unless a per-output score is strictly lower, the choice
    without the guard.
    """
    keys = score.ravel()
    if po_score is not None:
        keys = np.concatenate([keys, po_score])
    return np.argsort(keys, kind="stable")
