"""Free simulation of autoregressive models with ``lax.scan``.

Every NARX-type model (GP-NARX, linear AR, …) predicts ``y_t`` from the input
window ``x_t = [y_{t−1} … y_{t−L_y}, u_t … u_{t−L_u+1}]``. :func:`narx_rollout`
feeds each path's own samples back into its window, one ``scan`` step per time
step, vectorised over the S paths.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from rgp_zoo.data.errors import WindowError
from rgp_zoo.data.sequence import Sequence
from rgp_zoo.data.windows import lag_stack

__all__ = ["check_seed_window", "control_windows", "narx_rollout"]

StepFn = Callable[[jax.Array, jax.Array, jax.Array], jax.Array]


def check_seed_window(
    sequence: Sequence,
    seed_length: int,
    horizon: int | None,
    min_seed: int,
    *,
    num_paths: int = 1,
    uses_control: bool | None = None,
) -> int:
    """Validate a forecast request and return the horizon ``H``.

    Args:
        sequence: the test sequence.
        seed_length: true frames given to the model.
        horizon: simulated steps, or ``None`` for ``T − seed_length``.
        min_seed: frames of history the model needs (its lags).
        num_paths: S, the requested sample paths (≥ 1).
        uses_control: whether the sequence's controls drive the simulation
            (default: whether it has any); then the horizon must end within them.

    Raises:
        WindowError: seed not an integer, shorter than the model's history, longer
            than the sequence, nothing left to forecast, a bad horizon, or a
            horizon running past the controls.
        ValueError: ``num_paths < 1``.
    """
    if isinstance(seed_length, bool) or int(seed_length) != seed_length:
        raise WindowError(f"seed_length must be an integer, got {seed_length!r}")
    if int(num_paths) < 1:
        raise ValueError(f"num_paths must be >= 1, got {num_paths}")
    name, t = sequence.name, sequence.T
    if seed_length > t:
        raise WindowError(
            f"seed window of {seed_length} frames is longer than sequence {name!r} "
            f"(T={t})"
        )
    if seed_length < min_seed:
        raise WindowError(
            f"seed window of {seed_length} frames is shorter than the model's history "
            f"of {min_seed} frames: it needs at least {min_seed} true frames (its "
            f"lags) to start simulating (sequence {name!r})"
        )
    if horizon is None:
        horizon = t - seed_length
        if horizon < 1:
            raise WindowError(
                f"seed window of {seed_length} frames covers all of sequence "
                f"{name!r} (T={t}); no step is left to forecast — pass horizon= or "
                "a shorter seed"
            )
    if isinstance(horizon, bool) or int(horizon) != horizon or horizon < 1:
        raise WindowError(f"horizon must be an integer >= 1, got {horizon!r}")
    horizon = int(horizon)
    if uses_control is None:
        uses_control = sequence.has_control
    if uses_control and seed_length + horizon > t:
        raise WindowError(
            f"seed {seed_length} + horizon {horizon} = {seed_length + horizon} steps "
            f"exceed sequence {name!r} (T={t}), whose controls drive the simulation"
        )
    return horizon


def control_windows(
    sequence: Sequence, lag_u: int, seed_length: int, horizon: int
) -> np.ndarray:
    """Control windows ``ū_t`` for the forecast steps, ``(H, L_u·D_u)``."""
    t_index = np.arange(seed_length, seed_length + horizon)
    if lag_u == 0 or not sequence.has_control:
        return np.zeros((horizon, 0), dtype=sequence.y.dtype)
    if seed_length < lag_u - 1:
        raise WindowError(
            f"seed window of {seed_length} frames is too short for control lag "
            f"L_u={lag_u} (sequence {sequence.name!r})"
        )
    return lag_stack(sequence.u, lag_u, 0, t_index)


def narx_rollout(
    step: StepFn,
    seed_y: jax.Array,
    u_windows: jax.Array,
    key: jax.Array,
    num_paths: int,
) -> jax.Array:
    """Simulate ``num_paths`` paths of a NARX model.

    Args:
        step: ``(x (S, D_in), t_key, t) -> y (S, D_y)``: one draw of ``y_t`` per path
            given its input window (the model's sampling of f and noise).
        seed_y: the last ``L_y`` true frames, oldest first, ``(L_y, D_y)``.
        u_windows: ``(H, L_u·D_u)`` control windows per forecast step.
        key: PRNG key.
        num_paths: S.

    Returns:
        Simulated outputs ``(S, H, D_y)``.
    """
    L, D = seed_y.shape
    window = jnp.broadcast_to(seed_y[::-1].reshape(1, L * D), (num_paths, L * D))
    horizon = u_windows.shape[0]
    keys = jax.random.split(key, horizon)

    def body(window, inputs):  # noqa: ANN001, ANN202
        u_t, k, t = inputs
        x = jnp.concatenate(
            [window, jnp.broadcast_to(u_t, (num_paths, u_t.shape[-1]))], axis=-1
        )
        y = step(x, k, t)
        window = jnp.concatenate([y, window[:, : (L - 1) * D]], axis=-1) if L else window
        return window, y

    _, ys = jax.lax.scan(body, window, (u_windows, keys, jnp.arange(horizon)))
    return jnp.swapaxes(ys, 0, 1)
