"""Counting XLA compilations and timing blocking calls, interleaved."""

from __future__ import annotations

import time


class CompileCounter:
    """Counts XLA backend compilations (``jax.monitoring`` events) in this process."""

    EVENT = "/jax/core/compile/backend_compile_duration"

    def __init__(self) -> None:
        import jax.monitoring

        self.count = 0
        jax.monitoring.register_event_duration_secs_listener(self._on_event)

    def _on_event(self, event: str, duration: float, **_: object) -> None:
        if event == self.EVENT:
            self.count += 1


def time_calls(fns: dict, reps: int) -> dict[str, list[float]]:
    """Call each ``fn()`` (which blocks) ``reps`` times, interleaved; seconds."""
    times = {k: [] for k in fns}
    for _ in range(reps):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return times


def blocking(f, *args) -> None:  # noqa: ANN001
    f(*args).block_until_ready()


def timed(fn, *args) -> float:  # noqa: ANN001
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0
