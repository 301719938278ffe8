"""The ``ceiling`` part: GEMM GFLOP/s of this machine at the step's shapes."""

from __future__ import annotations

import statistics
from functools import partial

from perf.environment import set_precision
from perf.options import RunOptions
from perf.runner import run_worker
from perf.timing import blocking, time_calls


def work_ceiling(task: dict) -> dict:
    """GEMM GFLOP/s at the step's dominant shape and at 1024^3."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    set_precision(task["precision"])
    dt = jnp.float64 if task["precision"] == "f64" else jnp.float32
    out = {}
    for name, (m, k, n) in {
        "B x D_in x M (1024x1240x100)": (1024, 1240, 100),
        "1024^3": (1024, 1024, 1024),
    }.items():
        a = jnp.asarray(np.random.default_rng(0).random((m, k)), dt)
        b = jnp.asarray(np.random.default_rng(1).random((k, n)), dt)
        f = jax.jit(lambda a, b: a @ b)
        f(a, b).block_until_ready()
        ts = time_calls({"mm": partial(blocking, f, a, b)}, 40)["mm"]
        out[name] = {
            "median_gflops": 2 * m * k * n / statistics.median(ts) / 1e9,
            "best_gflops": 2 * m * k * n / min(ts) / 1e9,
        }
    return out


def measure_ceiling(report: dict, opts: RunOptions) -> None:
    """Run the ceiling workers (both precisions) into ``report`` and print them."""
    report["ceiling"] = {}
    for prec in ("f64", "f32"):
        r = run_worker("ceiling", {"precision": prec}, 300)
        report["ceiling"][prec] = r.get("result", r)
    print("\nmatmul ceiling (GFLOP/s, median / best of 40):")
    for prec, r in report["ceiling"].items():
        for shape, v in r.items():
            print(
                f"  {prec} {shape}: {v['median_gflops']:.1f} / "
                f"{v['best_gflops']:.1f}"
            )
