"""The measured problems: step configurations, their FLOP floor, synthetic data."""

from __future__ import annotations

from perf.settings import MOCAP, P_OUT


def step_config(d_in, m, b, precision, estimator="analytic", share_kernel=True):
    return {
        "d_in": d_in,
        "m": m,
        "b": b,
        "precision": precision,
        "estimator": estimator,
        "share_kernel": share_kernel,
    }


def step_grid(mode: str) -> list[dict]:
    """The step configurations of a run mode (``quick``, ``standard``, ``full``)."""
    out = []
    if mode == "full":
        for prec in ("f64", "f32"):
            for d_in in (62, 310, 1240):
                for m in (50, 100, 200):
                    for b in (256, 1024):
                        out.append(step_config(d_in, m, b, prec))
    elif mode == "standard":
        for prec in ("f64", "f32"):
            for d_in in (62, 310, 1240):
                out.append(step_config(d_in, 100, 1024, prec))
        out += [
            step_config(1240, 50, 1024, "f64"),
            step_config(1240, 200, 1024, "f64"),
            step_config(1240, 100, 256, "f64"),
        ]
    else:
        out += [step_config(*MOCAP, "f64"), step_config(*MOCAP, "f32")]
    # the other estimator at the mocap size, for the default's justification
    out += [
        step_config(*MOCAP, "f64", "sampled_u"),
        step_config(*MOCAP, "f32", "sampled_u"),
    ]
    return out


def floor_flops(
    d_in: int, m: int, b: int, p: int = P_OUT, estimator: str = "analytic"
) -> float:
    """Dense FLOPs one step cannot avoid (forward + reverse), shared kernel and Z.

    GEMMs count ``2mnk``. ``K_zx``: the cross product ``2BMD`` forward and one more
    ``2BMD`` for the cotangent of the (scaled) inducing inputs; ``K_zz`` the same at
    ``M x M``; ``A = L_z^{-1} K_zx`` ``M^2 B`` forward and ``3 M^2 B`` reverse;
    Cholesky ``M^3/3`` and ``M^3`` reverse; the mean ``2PMB`` and ``4PMB`` reverse.
    ``analytic`` adds ``G = A A^T`` (``2M^2 B``, ``2M^2 B`` reverse) and
    ``sum_p tr(F_p^T G F_p)`` (``2PM^3``, ``2PM^3`` reverse for ``dG``; ``dF``
    reuses ``G F``). ``sampled_u`` adds only ``O(PM^2)``. Elementwise work (exp,
    softplus, Adam) is memory-bound and not counted.
    """
    f = 4.0 * b * m * d_in + 4.0 * m * m * d_in + 4.0 * m * m * b
    f += 4.0 / 3.0 * m**3 + 6.0 * p * m * b
    if estimator == "analytic":
        f += 4.0 * m * m * b + 4.0 * p * m**3
    else:
        f += 4.0 * p * m * m
    return f


def synthetic_windows(n: int, d_in: int, p: int, dtype, seed: int = 0):  # noqa: ANN001, ANN201
    """Random stand-in windows ``X (n, d_in)`` and targets ``Y (n, p)``."""
    import numpy as np

    rng = np.random.default_rng(seed)
    X = rng.standard_normal((n, d_in)).astype(dtype)
    Y = (
        0.5 * np.tanh(X[:, :p] if d_in >= p else X[:, :1])
        + 0.1 * rng.standard_normal((n, p))
    ).astype(dtype)
    return X, Y


def narx_config(d_in: int, m: int, estimator: str, share_kernel: bool = True):  # noqa: ANN201
    from rgp_zoo.gp.layer import SparseGPConfig
    from rgp_zoo.models.gp_narx import Config

    return Config(
        lag_y=max(1, d_in // P_OUT),
        gp=SparseGPConfig(
            num_inducing=m, estimator=estimator, share_kernel=share_kernel
        ),
    )
