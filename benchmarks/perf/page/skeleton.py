"""``## Skeleton GP-NARX (thesis V1, V3)``: stacks against the looped layout."""

from __future__ import annotations

from perf_skeleton import skeleton_table


def skeleton_section(report: dict) -> list[str]:
    """The skeleton table and the default layout's targets."""
    lines: list[str] = []
    sk = report.get("skeleton", {})
    if sk.get("rows"):
        sz = sk.get("sizes", {})
        lines += [
            "## Skeleton GP-NARX (thesis V1, V3)",
            "",
            f"{sz.get('joints')} joint layers ({sz.get('d_y')} channels in joints of "
            f"6, 3, 2 and 1 dofs as in the CMU skeleton), lags {sz.get('lags')}, M = "
            f"{sz.get('m')}, mean-field q(u), analytic estimator, full batch of "
            f"{sz.get('windows')} windows, float64; load {sk.get('load', '?')}. "
            "*N stacks*: `SkeletonNARX` with `Config.stacks = N` (the joints "
            "split into at most N stacks of similar widths by "
            "`rgp_zoo.gp.stack.partition_layers`, each evaluated as one zero-padded, "
            "masked stack of layers); *looped*: the layout the stacks replaced, a "
            "Python loop of per-joint GP-NARX layers (`LoopedSkeleton` in "
            "`benchmarks/perf_skeleton.py`). All steps are timed in one process on "
            "the same data in interleaved rounds (speed-up: median over rounds of "
            "looped ms over the row's ms). *compile s*: the first step less a "
            "median step (trace and XLA compile); *XLA s* and *fusions*: the lowered "
            "step compiled ahead of time; *prepare s*: `prepare_svi` before the first "
            "step (initialisation; it runs NumPyro's `SVI.init` as one jitted "
            "program: eagerly, `SVI.init` compiled every operation on its own, 368 "
            "small XLA programs and 15.9 s for V1 at 3 stacks, 1.5 s jitted). The "
            "ELBOs at the same parameters "
            "agree to the relative difference shown. One stack compiles fastest but "
            "pads every joint to the widest (120 inputs, 6 outputs) and runs as a "
            "few large batched products on one thread; a few stacks pad less and "
            "run side by side on both cores. The default, 3, is the fewest stacks "
            "whose steps are as fast as the loop's.",
            "",
            skeleton_table(sk["rows"]),
            "",
        ]
        default = [r for r in sk["rows"] if "(default)" in r["label"]]
        if default:
            worst = max(r["compile_s"] for r in default)
            lines += [
                "Default layout: compile ≤ 5 s: slowest "
                f"{worst:.1f} s (**{'met' if worst <= 5.0 else 'not met'}**); step "
                + ", ".join(f"{r['label'].split()[0]} {r['speedup']:.2f}x"
                            for r in default)
                + " the loop's speed (above 1: faster).",
                "",
            ]
    return lines
