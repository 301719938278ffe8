r"""Ridge regression in closed form for every penalty, and the stability of a linear AR.

The algebra behind :class:`~rgp_zoo.models.ridge_ar.RidgeAR`, written once:

* **the penalty path.** The bias is unpenalised, so the ridge solution is the one
  on centred data, :math:`W(\lambda) = (X_c^\top X_c + \lambda I)^{-1}X_c^\top Y_c`,
  :math:`b = \bar y - W^\top\bar x`. One eigendecomposition of the smaller Gram
  matrix (:class:`RidgeBasis`, from :func:`ridge_basis`) gives :math:`W(\lambda)`
  for every :math:`\lambda` at once, and the effective degrees of freedom
  :math:`\nu = 1 + \sum_i e_i/(e_i+\lambda)`; :func:`ridge_path` is the one-call
  form.
* **stability.** A fitted AR/ARX simulates boundedly iff the eigenvalues of its
  :func:`companion_matrix` lie inside the unit circle; :func:`spectral_radius`
  computes their largest modulus (dense, or by Arnoldi for large state spaces), and
  a chosen model may exceed 1 by at most :data:`STABILITY_TOLERANCE`.

Cost: a basis ``O(n P min(n, P))`` for ``n`` windows of ``P`` regressors, then
``O(K P r D)`` for ``K`` penalties (``r = min(n, P)``); a spectral radius ``O((L_y
D)^3)`` dense up to 256 states, else ``O(L_y D^2)`` per Arnoldi product.

References: Hoerl & Kennard (1970) for ridge regression.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "STABILITY_TOLERANCE",
    "RidgeBasis",
    "companion_matrix",
    "penalties_per_output",
    "ridge_basis",
    "ridge_path",
    "spectral_radius",
]

# ------------------------------------------------------------------ penalty path


@dataclass(frozen=True)
class RidgeBasis:
    """What ridge needs for any penalty: ``W(λ) = M diag(1/(e+λ)) B``.

    Attributes:
        x_mean: ``x̄ (P,)``.
        y_mean: ``ȳ (D,)``.
        e: eigenvalues ``(r,)`` of the decomposed Gram matrix (``>= 0``).
        m: ``(P, r)``.
        b: ``(r, D)``.
    """

    x_mean: np.ndarray
    y_mean: np.ndarray
    e: np.ndarray
    m: np.ndarray
    b: np.ndarray

    def weights(self, lambdas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``W (K, P, D)``, ``b (K, D)``, ``ν (K, D)`` for penalties ``(K, D)``."""
        inv = 1.0 / (self.e[None, :, None] + lambdas[:, None, :])  # (K, r, D)
        w = np.matmul(self.m[None], inv * self.b[None])  # (K, P, D), BLAS
        bias = self.y_mean[None, :] - np.matmul(self.x_mean, w)
        dof = 1.0 + np.sum(self.e[None, :, None] * inv, axis=1)
        return w, bias, dof


def ridge_basis(x: np.ndarray, y: np.ndarray, *, primal: bool = False) -> RidgeBasis:
    """One eigendecomposition that gives the centred ridge solution for any λ.

    With ``X_c = X − x̄`` and ``Y_c = Y − ȳ``, decompose the smaller Gram matrix:
    for ``n <= P`` the kernel ``X_c X_cᵀ = U diag(e) Uᵀ`` (dual form, ``W(λ) =
    X_cᵀ U diag(1/(e+λ)) Uᵀ Y_c``), otherwise (or with ``primal``) ``X_cᵀ X_c =
    V diag(e) Vᵀ`` (``W(λ) = V diag(1/(e+λ)) Vᵀ X_cᵀ Y_c``). Neither divides by a
    singular value, so rank-deficient designs (constant channels, collinear lags)
    are exact for every ``λ > 0``.
    """
    x_mean, y_mean = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - x_mean, y - y_mean
    if xc.shape[0] <= xc.shape[1] and not primal:
        e, u = np.linalg.eigh(xc @ xc.T)
        m, b = xc.T @ u, u.T @ yc
    else:
        e, m = np.linalg.eigh(xc.T @ xc)
        b = m.T @ (xc.T @ yc)
    return RidgeBasis(x_mean, y_mean, np.maximum(e, 0.0), m, b)


def penalties_per_output(lambdas: np.ndarray, d: int) -> np.ndarray:
    """Penalties ``(K, D)``: a grid ``(K,)`` shared by the ``d`` outputs, or as given.

    Args:
        lambdas: ``(K,)`` (each value for every output) or ``(K, D)``.
        d: the number of outputs ``D``.

    Returns:
        ``(K, D)`` (a broadcast view for a ``(K,)`` grid).
    """
    lam = np.asarray(lambdas, dtype=float)
    return np.broadcast_to(lam[:, None], (lam.shape[0], d)) if lam.ndim == 1 else lam


def ridge_path(
    x: np.ndarray, y: np.ndarray, lambdas: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ridge weights with an unpenalised bias for every penalty, from one eigh.

    Centring removes the bias from the penalty: ``W(λ) = (X_cᵀX_c + λI)⁻¹X_cᵀY_c``
    (computed as in :func:`ridge_basis`) and ``b(λ) = ȳ − x̄ᵀW(λ)`` minimise
    ``‖Y − XW − 1bᵀ‖² + λ‖W‖²`` (column ``d`` with its own ``λ_d`` when
    ``lambdas`` is ``(K, D)``).

    Args:
        x: regressors ``(n, P)`` (no bias column).
        y: targets ``(n, D)``.
        lambdas: penalties ``(K,)`` shared by the outputs, or ``(K, D)``; > 0.

    Returns:
        ``W (K, P, D)``, ``b (K, D)`` and the effective degrees of freedom
        ``ν (K, D) = 1 + Σ e/(e + λ)`` (trace of the hat matrix, bias included).
    """
    return ridge_basis(x, y).weights(penalties_per_output(lambdas, y.shape[1]))


# ------------------------------------------------------------------ stability

#: a chosen model's companion matrix may have spectral radius up to 1 + this: a
#: sine (or a walking cycle) needs roots on the unit circle, which a fit puts a
#: hair either side; a mode of radius 1.001 grows at most e-fold in 1000 steps
STABILITY_TOLERANCE = 1e-3
#: companion matrices up to this size get a dense eigendecomposition; larger ones
#: (20 lags of 62 channels: 1240) the few largest eigenvalues by Arnoldi
_DENSE_EIG = 256


def companion_matrix(w: np.ndarray, lag_y: int, d_y: int) -> np.ndarray:
    r"""The companion matrix of the autoregressive part of a linear AR/ARX model.

    The outputs follow ``y_t = Σ_l A_lᵀ y_{t−l} + (control and bias terms)`` with
    ``A_l = w[(l−1)·D_y : l·D_y]``; in the state ``s_t = [y_t, y_{t−1}, …,
    y_{t−L_y+1}]`` that is ``s_t = C s_{t−1} + …`` with

    .. math::

        C = \begin{bmatrix} A_1^\top & A_2^\top & \cdots & A_{L_y}^\top\\
        I & & & 0\\ & \ddots & & \vdots\\ & & I & 0\end{bmatrix}.

    The free simulation is bounded for bounded controls iff every eigenvalue of
    ``C`` lies inside the unit circle.

    Args:
        w: weights ``(P, D_y)`` with the output lags first, most recent first, as
            :func:`~rgp_zoo.data.windows.narx_windows` lays them out (the control
            rows and a bias row after them, if any, are ignored).
        lag_y: ``L_y >= 1``.
        d_y: ``D_y``.

    Returns:
        ``C (L_y·D_y, L_y·D_y)``.
    """
    n = lag_y * d_y
    c = np.zeros((n, n), dtype=np.result_type(w, np.float64))
    c[:d_y] = np.asarray(w)[:n].T
    c[d_y:, : n - d_y] = np.eye(n - d_y)
    return c


def spectral_radius(w: np.ndarray, lag_y: int, d_y: int) -> float:
    """Largest eigenvalue modulus of :func:`companion_matrix` ``(w, lag_y, d_y)``.

    Dense (``numpy.linalg.eigvals``) up to :data:`_DENSE_EIG` states; above, the
    six largest-modulus eigenvalues by implicitly restarted Arnoldi (ARPACK,
    ``scipy.sparse.linalg.eigs``) on the companion map ``s ↦ [Wᵀs, s_{:−D}]``,
    ``O(L_y D_y²)`` per product instead of ``O((L_y D_y)³)`` (a 1240-state
    eigendecomposition is seconds, the Arnoldi a fraction of one), with a fixed
    start vector (deterministic) and the dense solve if it does not converge.

    Args:
        w: weights ``(P, D_y)`` as for :func:`companion_matrix`.
        lag_y: ``L_y >= 1``.
        d_y: ``D_y``.

    Returns:
        ``max |eig(C)|``.
    """
    n = lag_y * d_y
    if n <= _DENSE_EIG:
        return float(np.max(np.abs(np.linalg.eigvals(companion_matrix(w, lag_y, d_y)))))
    from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigs

    a = np.asarray(w, dtype=np.float64)[:n]  # (n, D)

    def step(s: np.ndarray) -> np.ndarray:
        s = s.reshape(n)
        return np.concatenate([a.T @ s, s[: n - d_y]])

    v0 = np.random.default_rng(0).standard_normal(n)
    try:
        vals = eigs(
            LinearOperator((n, n), matvec=step, dtype=np.float64),
            k=6,
            which="LM",
            ncv=min(n - 1, 64),
            tol=1e-10,
            v0=v0,
            maxiter=50 * n,
            return_eigenvectors=False,
        )
    except ArpackNoConvergence:
        vals = np.linalg.eigvals(companion_matrix(w, lag_y, d_y))
    return float(np.max(np.abs(vals)))
