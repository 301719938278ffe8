"""Known-answer data shared by the linear baselines' tests."""

from __future__ import annotations

import numpy as np

from rgp_zoo.data.sequence import Sequence

A = np.array([[0.7, 0.2], [-0.1, 0.8]])
B = np.array([[0.5], [0.3]])


def linear_control(seed: int, t: int, noise: float = 0.1) -> Sequence:
    """y_t = A y_{t-1} + B u_t + noise·ε: an ARX(1, 1) system, ``(t, 2)`` outputs."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((t, 1))
    y = np.zeros((t, 2))
    for i in range(1, t):
        y[i] = A @ y[i - 1] + B @ u[i] + noise * rng.standard_normal(2)
    return Sequence(y, u, name=f"lin_{seed}")
