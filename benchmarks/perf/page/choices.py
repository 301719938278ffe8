"""Sections on the step's settings: allocator, estimator default, per-output kernels."""

from __future__ import annotations

from perf.page.format import mocap_row
from perf.page.notes import HANG_NOTE
from perf.settings import SCHEDULER_FIX
from perf.tables import allocator_table


def allocator_section(report: dict) -> list[str]:
    """``## Allocator``: glibc's defaults against tuned."""
    lines: list[str] = []
    alloc = report.get("allocator")
    if isinstance(alloc, dict) and alloc.get("rows"):
        env = ", ".join(f"`{k}={v}`" for k, v in alloc.get("tuned_env", {}).items())
        lines += [
            "## Allocator",
            "",
            "XLA on CPU allocates each intermediate of a step with `malloc`. Under "
            "glibc's defaults the megabyte buffers of the mocap step are unmapped or "
            "trimmed back to the OS when freed, so every step page-faults on each "
            "4 KiB page it writes again (seen in an XLA profile as elementwise "
            "fusions and copies running at 1-3 GB/s). `rgp_zoo.tune_allocator()` "
            f"({env}, via `mallopt` and the environment) keeps them mapped; the CLI, "
            "the test session and the benchmark scripts call it at program entry, "
            "and a user's own program should too (`RGP_ZOO_MALLOC=default` opts out; "
            "the cost is that memory freed after a peak stays resident). Each run "
            f"below is its own subprocess, alternated {alloc['rounds']} times "
            f"(median of the runs' medians; load {alloc['load']}); every other table "
            "on this page runs tuned.",
            "",
            allocator_table(alloc),
            "",
        ]
    return lines


def estimator_section(report: dict) -> list[str]:
    """``## Estimator default``: step times and the thesis sine."""
    rows = report["steps"]
    f64 = mocap_row(rows, "f64", "analytic")
    su = mocap_row(rows, "f64", "sampled_u")
    lines: list[str] = []
    lines += ["## Estimator default", ""]
    if f64 and su:
        lines.append(
            f"Step time at the mocap size (float64): analytic {f64['median_ms']:.1f} "
            f"ms (best {f64['best_ms']:.1f}), sampled_u {su['median_ms']:.1f} ms "
            f"(best {su['best_ms']:.1f}); the analytic estimator's extra is its "
            "`P·M³` variance term (see the M scaling below)."
        )
    est = report.get("estimator")
    if isinstance(est, dict) and est:
        lines += [
            "",
            "Thesis sine (M = 20, Adam at 0.03, seeds 0-3; sampled_u also at twice "
            "the steps, more than its step-time advantage):",
            "",
            "| estimator | ELBO/obs per seed | MSE per seed |",
            "|---|---|---|",
        ]
        for name, rs in est.items():
            lines.append(
                f"| {name} | "
                + ", ".join(f"{x['elbo_per_obs']:.2f}" for x in rs)
                + " | "
                + ", ".join(f"{x['mse']:.4f}" for x in rs)
                + " |"
            )
    lines += [
        "",
        "GP-NARX defaults to `analytic`: its expected log-likelihood is exact in "
        "q(u), so the gradient carries no Monte Carlo noise from u; it reaches a "
        "better bound and forecast in every seed than `sampled_u` does with twice "
        "the steps. Summing the variance terms over the batch before they meet q(u) "
        "(`conditional(..., summed_var=True)`) makes it `O(M²B + PM³)` instead of "
        "`O(PM²B)`. `SparseGPConfig`'s own default stays `sampled_u`, the estimator "
        "every layer supports (GP-SSM samples f inside its rollout and rejects "
        "`analytic`).",
        "",
    ]
    return lines


def per_output_section(report: dict) -> list[str]:
    """``## Per-output kernels``: the runs under each setting."""
    lines: list[str] = []
    po = report.get("per_output")
    if po:
        lines += [
            "## Per-output kernels (the jaxlib 0.10.2 hazard)",
            "",
            "One ARD kernel per output (a vmap of 62 Choleskys), D_in = 310, "
            "M = 100, B = 1024, float64, each run a subprocess with a wall-clock "
            "limit:",
            "",
            "| OPENBLAS_NUM_THREADS | XLA_FLAGS | status | "
            "ms/step | compile s | wall s |",
            "|---|---|---|---|---|---|",
        ]
        for r in po:
            res = r.get("result") or [{}]
            res = res[0] if isinstance(res, list) and res else {}
            lines.append(
                f"| {r['openblas_threads']} | `{r.get('xla_flags', '')}` | "
                f"{r['status']} | "
                + (
                    f"{res['median_ms']:.1f} | {res['compile_s']:.2f}"
                    if res
                    else "- | -"
                )
                + f" | {r['wall_s']:.0f} |"
            )
        lines += [
            "",
            "The hang is not OpenBLAS's threading: the smallest reproducer is "
            "`jax.grad` of `sum(solve_triangular(cholesky(K), R)**2)` with `K` "
            "`(62, 100, 100)` and `R` `(62, 100, 1024)`, jitted and called "
            "repeatedly (the first call returns; a later one never does), under "
            "either OpenBLAS setting and with XLA's Eigen pool at one thread; "
            "batch 2 runs, as does the same program pinned to one core "
            "(`taskset -c 0`) or with XLA's concurrency-optimised scheduler off "
            f"(`XLA_FLAGS={SCHEDULER_FIX}`, set before JAX starts). Shared "
            "kernels and Z (the default) factorise one matrix and are not "
            "affected.",
            "",
        ] + HANG_NOTE
    return lines
