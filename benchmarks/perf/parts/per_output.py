"""The ``per_output`` part: one ARD kernel per output, the jaxlib 0.10.2 hazard.

The step with a vmap of 62 Choleskys, each run a subprocess with a wall-clock
limit, under both OpenBLAS settings and with XLA's concurrency-optimised
scheduler off (:data:`perf.settings.SCHEDULER_FIX`).
"""

from __future__ import annotations

import os

from perf.options import RunOptions
from perf.problems import step_config
from perf.runner import run_steps_worker
from perf.settings import PER_OUTPUT_LIMIT_S, SCHEDULER_FIX


def per_output_runs(env: dict[str, str]) -> list[dict]:
    """The per-output step under each thread and scheduler setting (run records)."""
    runs = []
    cfg = step_config(310, 100, 1024, "f64", "analytic", share_kernel=False)
    task = {"precision": "f64", "configs": [cfg], "reps": 5}
    for blas, xla in (("1", ""), ("default", ""), ("1", SCHEDULER_FIX)):
        sub_env = dict(os.environ, **env)
        if blas == "default":
            sub_env.pop("OPENBLAS_NUM_THREADS", None)
        if xla:
            sub_env["XLA_FLAGS"] = (
                sub_env.get("XLA_FLAGS", "") + " " + xla
            ).strip()
        r = run_steps_worker(task, sub_env, PER_OUTPUT_LIMIT_S)
        r["openblas_threads"] = blas
        r["xla_flags"] = sub_env.get("XLA_FLAGS", "").strip() or "(unset)"
        runs.append(r)
    return runs


def measure_per_output(report: dict, opts: RunOptions) -> None:
    """Run :func:`per_output_runs` into ``report`` and print each run's outcome."""
    report["per_output"] = per_output_runs(opts.env)
    print(
        "\nper-output ARD kernels (vmap of 62 Choleskys), D_in=310 M=100 B=1024, "
        f"{PER_OUTPUT_LIMIT_S} s limit per run:"
    )
    for r in report["per_output"]:
        res = r.get("result", [{}])
        res = res[0] if isinstance(res, list) and res else {}
        print(
            f"  OPENBLAS_NUM_THREADS={r['openblas_threads']} XLA_FLAGS="
            f"{r['xla_flags']}: {r['status']}"
            + (
                f", {res['median_ms']:.1f} ms/step, "
                f"compile {res['compile_s']:.1f} s"
                if res
                else f" after {r['wall_s']:.0f} s"
            )
        )
