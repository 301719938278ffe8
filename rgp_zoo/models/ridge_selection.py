r"""Choosing a ridge AR/ARX model from its CV table, under an optional stability guard.

The (lag pair, penalty) candidates scored by
:func:`~rgp_zoo.models.ridge_cv.score_candidates` are taken in order of CV score,
best first, and each is refitted on all training sequences (one primal
eigendecomposition per lag pair, :func:`~rgp_zoo.models.ridge_algebra.ridge_basis`).
Without the guard the first is the model; with it, the first whose companion matrix
(:func:`~rgp_zoo.models.ridge_algebra.companion_matrix`) has spectral radius at most
``1 +`` :data:`~rgp_zoo.models.ridge_algebra.STABILITY_TOLERANCE`, the
better-scoring unstable ones recorded as :class:`Rejected`. Why the CV alone cannot
see a slowly growing mode: :mod:`rgp_zoo.models.ridge_ar`.

Cost: per lag pair tried ``O(n P^2 + P^3)``; per candidate tried ``O(P^2 D)`` for
the weights and one spectral radius.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rgp_zoo.data.sequence import SequenceBatch
from rgp_zoo.models.ridge_algebra import (
    STABILITY_TOLERANCE,
    RidgeBasis,
    penalties_per_output,
    ridge_basis,
    spectral_radius,
)
from rgp_zoo.models.ridge_cv import CVScores, ranked_candidates, stacked_windows

__all__ = ["Rejected", "Selection", "select_candidate"]


@dataclass(frozen=True)
class Rejected:
    """A better-scoring candidate the stability guard rejected.

    Attributes:
        lag_y, lag_u: its lags.
        per_output: whether it is a per-output combination.
        lam: its penalties ``(D,)``.
        radius: the spectral radius of its refit (``> 1 + STABILITY_TOLERANCE``).
        cv_score: its CV score.
    """

    lag_y: int
    lag_u: int
    per_output: bool
    lam: np.ndarray
    radius: float
    cv_score: float


@dataclass(frozen=True)
class Selection:
    """The chosen candidate, refitted on all training sequences.

    Attributes:
        lag_y, lag_u: its lags.
        lam: its penalties ``(D,)``.
        per_output: whether it is a per-output combination.
        radius: its spectral radius.
        x, y: the training windows ``(n, P)``, ``(n, D)`` at its lags.
        basis: their primal basis (the posterior needs all of ``V``).
        w, b, dof: its weights ``(P, D)``, bias ``(D,)`` and degrees of freedom
            ``(D,)``.
        rejected: the better-scoring candidates the guard rejected, best first.
    """

    lag_y: int
    lag_u: int
    lam: np.ndarray
    per_output: bool
    radius: float
    x: np.ndarray
    y: np.ndarray
    basis: RidgeBasis
    w: np.ndarray
    b: np.ndarray
    dof: np.ndarray
    rejected: list[Rejected]


def select_candidate(
    train: SequenceBatch,
    grid: list[tuple[int, int]],
    lambdas: np.ndarray,
    cv: CVScores,
    *,
    stability_guard: bool,
) -> Selection:
    """The best CV score, or with the guard the best whose refit is stable.

    Candidates are taken in :func:`~rgp_zoo.models.ridge_cv.ranked_candidates`
    order and refitted on all of ``train`` (one basis per lag pair); without
    ``stability_guard`` the first is the choice, with it the first whose spectral
    radius is within :data:`~rgp_zoo.models.ridge_algebra.STABILITY_TOLERANCE`.

    Args:
        train: the training sequences.
        grid: the ``G`` lag pairs ``(L_y, L_u)`` of the CV table.
        lambdas: the penalty grid ``(K,)``.
        cv: the CV table of ``grid`` × ``lambdas``
            (:func:`~rgp_zoo.models.ridge_cv.score_candidates`).
        stability_guard: skip candidates whose refit is unstable.

    Returns:
        The choice and the candidates the guard rejected on the way.

    Raises:
        FloatingPointError: no finite (and, with the guard, stable) candidate.
    """
    d = train.D_y
    shared = penalties_per_output(lambdas, d)
    score, po_score = cv.score, cv.score_per_output
    n_shared = score.size
    rejected: list[Rejected] = []
    cache = None
    for i in ranked_candidates(score, po_score):
        g, k = divmod(i, lambdas.size) if i < n_shared else (i - n_shared, -1)
        best = float(score[g, k] if k >= 0 else po_score[g])
        if not math.isfinite(best):
            break
        lag_y, lag_u = grid[g]
        if cache is None or cache[0] != g:
            cache = None  # the previous lag's windows and basis are freed first
            x, y = stacked_windows(tuple(train), lag_y, lag_u)
            basis = ridge_basis(x, y, primal=True)  # the posterior needs all V
            cache = (g, x, y, basis)
        _, x, y, basis = cache
        lam = shared[k] if k >= 0 else cv.lambda_per_output[g]
        w, b, dof = basis.weights(np.asarray(lam)[None])
        radius = spectral_radius(w[0], lag_y, d)
        if not stability_guard or radius <= 1.0 + STABILITY_TOLERANCE:
            return Selection(
                lag_y=lag_y,
                lag_u=lag_u,
                lam=lam,
                per_output=k < 0,
                radius=radius,
                x=x,
                y=y,
                basis=basis,
                w=w[0],
                b=b[0],
                dof=dof[0],
                rejected=rejected,
            )
        rejected.append(Rejected(lag_y, lag_u, k < 0, lam, radius, best))
    stable = (
        f" and stable (spectral radius <= 1 + {STABILITY_TOLERANCE:g}) when "
        f"refitted on all training sequences ({len(rejected)} unstable)"
        if stability_guard
        else ""
    )
    raise FloatingPointError(
        f"ridge_ar: no (lag, λ) candidate is finite in its CV simulation"
        f"{stable}; lags {grid}, λ in [{lambdas[0]:g}, {lambdas[-1]:g}]"
    )
