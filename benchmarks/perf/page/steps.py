"""The step's sections: matmul ceiling, SVI step, targets at the mocap size."""

from __future__ import annotations

from perf.page.format import mocap_row, target
from perf.problems import floor_flops
from perf.tables import step_table


def ceiling_section(report: dict) -> list[str]:
    """``## Matmul ceiling``: GEMM GFLOP/s per precision and shape."""
    lines: list[str] = []
    ceil = report["ceiling"]
    lines += [
        "## Matmul ceiling",
        "",
        "| precision | shape | median GFLOP/s | best GFLOP/s |",
        "|---|---|---|---|",
    ]
    for prec, shapes in ceil.items():
        for shape, v in shapes.items():
            lines.append(
                f"| {prec} | {shape} | {v['median_gflops']:.1f} | "
                f"{v['best_gflops']:.1f} |"
            )
    lines += [
        "",
        "The step's GFLOP/s column divides the FLOP floor by the median "
        "step time; `x ceil` divides that by the median GEMM rate at the "
        "`B x D_in x M` shape of the same precision.",
        "",
    ]
    return lines


def step_section(report: dict) -> list[str]:
    """``## SVI step``: the step table and the compilations while timing."""
    ceil = report["ceiling"]
    lines: list[str] = []
    rows = report["steps"]
    lines += [
        "## SVI step",
        "",
        "GP-NARX, N = 5000 windows, D_out = 62, shared ARD-RBF kernel and Z, whitened "
        "full-Cholesky q(u), Adam with gradient clipping: the exact step `fit_svi` "
        "runs (`prepare_svi`). *plain ms* is the hand-written plain-JAX SVGP step of "
        "the same estimator (`plain_loss` in the script); *peer ratio* = rgp_zoo / "
        "plain, the median of per-repeat ratios; *ELBO rel. diff* compares the two "
        "losses at identical parameters and inputs. *compile s* is the first call "
        "less one median step (trace + compile). With full q(u) the `P·M³` "
        "variance term goes through `rgp_zoo.gp.linalg.quadratic_traces` (one "
        "product forward, one more in its hand-written reverse pass); the plain "
        "step keeps the einsum an expert would write, whose autodiff takes three "
        "products and three strided copies of the factors, which is why the peer "
        "ratio of the analytic rows is below 1.",
        "",
        step_table(rows, ceil),
        "",
    ]
    recompiles = sum(r.get("recompiles_during_timing", 0) for r in rows)
    lines += [f"Compilations while timing all rows: {recompiles}.", ""]
    return lines


def targets_section(report: dict) -> list[str]:
    """``## Targets at the mocap size`` and the FLOP floor of the step."""
    ceil = report["ceiling"]
    rows = report["steps"]
    lines: list[str] = []
    f64 = mocap_row(rows, "f64", "analytic")
    f32 = mocap_row(rows, "f32", "analytic")
    ro = report.get("rollout", {})
    lines += [
        "## Targets at the mocap size (D_in = 1240, M = 100, B = 1024)",
        "",
        "| target | measured | status |",
        "|---|---|---|",
    ]
    if f64:
        lines.append(
            f"| float64 step ≤ 30 ms | {f64['median_ms']:.1f} ms (best "
            f"{f64['best_ms']:.1f}) | {target(f64['median_ms'] <= 30)} |"
        )
        lines.append(
            f"| within 1.2x of plain JAX | {f64['peer_ratio']:.2f}x | "
            f"{target(f64['peer_ratio'] <= 1.2)} |"
        )
        lines.append(
            f"| compile ≤ 5 s | {f64['compile_s']:.2f} s | "
            f"{target(f64['compile_s'] <= 5)} |"
        )
    if f32:
        lines.append(
            f"| float32 step ≤ 15 ms | {f32['median_ms']:.1f} ms (best "
            f"{f32['best_ms']:.1f}) | {target(f32['median_ms'] <= 15)} |"
        )
    if f64 and f32:
        # the issue's caps over its floor at the matmul rates it quotes
        for prec, r, cap, issue_rate in (("float64", f64, 30, 100.0),
                                         ("float32", f32, 15, 220.0)):
            factor = cap / (r["floor_gflop"] / issue_rate * 1e3)
            # the faster of the measured GEMM shapes (the stricter floor)
            rate = max(v["median_gflops"] for v in ceil[prec[0] + prec[-2:]].values())
            floor_ms = 1e3 * r["floor_gflop"] / rate
            lines.append(
                f"| {prec} step ≤ {cap} ms, scaled to this machine ({cap} ms is "
                f"{factor:.1f}x the floor at the issue's {issue_rate:.0f} GFLOP/s; "
                f"here {factor:.1f}x floor = {factor * floor_ms:.1f} ms) | "
                f"{r['median_ms'] / floor_ms:.2f}x floor | "
                f"{target(r['median_ms'] <= factor * floor_ms)} |"
            )
    if ro and "median_s" in ro:
        lines.append(
            f"| rollout 100 x 300 x 62 ≤ 0.5 s | {ro['median_s']:.3f} s | "
            f"{target(ro['median_s'] <= 0.5)} |"
        )
    lines.append("")
    if f64:
        floor_ms = (
            1e3
            * floor_flops(1240, 100, 1024)
            / (ceil["f64"]["B x D_in x M (1024x1240x100)"]["median_gflops"] * 1e9)
        )
        lines += [
            f"FLOP floor of the float64 mocap step: "
            f"{f64['floor_gflop']:.3f} GFLOP = {floor_ms:.1f} ms at the "
            "measured matmul rate (see `floor_flops` for what is counted).",
            "",
        ]
    return lines
