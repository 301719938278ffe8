"""Sections on whole fits: rollout, compilations of ``fit_svi``, scaling."""

from __future__ import annotations

from perf.problems import floor_flops


def _floor_gflop(sc: dict, r: dict) -> float:
    return floor_flops(sc["d_in"], r["m"], sc["b"], 62, r["estimator"]) / 1e9


def rollout_section(report: dict) -> list[str]:
    """``## Rollout``: ``GPNARX.predict`` times and compilations."""
    ro = report.get("rollout", {})
    lines: list[str] = []
    if ro and "median_s" in ro:
        lines += [
            "## Rollout",
            "",
            f"`GPNARX.predict`, S = {ro['paths']} paths x {ro['horizon']} steps, "
            f"D = {ro['d']}, L = {ro['lags']}, M = {ro['m']} (float64): median "
            f"{ro['median_s']:.3f} s after compile (best {ro['best_s']:.3f} s), "
            f"compile {ro['compile_s']:.2f} s. Compilations: "
            f"{ro['compiles_first_call']} on the first call, "
            f"{ro['recompiles_new_seeds']} for five more seeds, "
            f"{ro['compiles_new_horizon']} for a new horizon, "
            f"{ro['recompiles_repeated_horizons']} when horizons repeat.",
            "",
        ]
    return lines


def compiles_section(report: dict) -> list[str]:
    """``## Compilations of fit_svi`` across fits."""
    lines: list[str] = []
    c = report.get("compiles")
    if c and "compiles_first_fit" in c:
        lines += [
            "## Compilations of fit_svi",
            "",
            f"A fit of {c['steps_per_fit']} steps ({c['epochs_per_fit']} epochs, "
            f"{c['stages']} stages, one freezing the noise) compiled "
            f"{c['compiles_first_fit']} XLA programs (the step and the small "
            "eager helpers); two more fits with new seeds and new data values of "
            f"the same shapes compiled {c['compiles_two_more_fits']} "
            f"(fit time {c['first_fit_s']:.2f} s first, {c['repeat_fit_s']:.2f} s "
            f"again). Step cache: {c['cache']}.",
            "",
        ]
    return lines


def scaling_section(report: dict) -> list[str]:
    """``## Scaling``: ms per epoch against N and M, plots."""
    lines: list[str] = []
    sc = report.get("scaling")
    if sc and "vs_n" in sc:
        lines += [
            "## Scaling",
            "",
            f"ms per epoch, D_in = {sc['d_in']}, B = {sc['b']}, float64 "
            f"(load {sc['load_start']} → {sc['load_end']}).",
            "",
            "![epoch time vs N](assets/perf_scaling_N.png)",
            "",
            "| N | steps/epoch | ms/step | ms/epoch |",
            "|---|---|---|---|",
        ]
        for r in sc["vs_n"]:
            lines.append(
                f"| {r['n']} | {r['steps_per_epoch']} | {r['step_ms']:.1f} | "
                f"{r['epoch_ms']:.0f} |"
            )
        lines += [
            "",
            "![epoch time vs M](assets/perf_scaling_M.png)",
            "",
            "| M | estimator | ms/step | ms/epoch | FLOP floor GFLOP |",
            "|---|---|---|---|---|",
        ]
        for r in sc["vs_m"]:
            lines.append(
                f"| {r['m']} | {r['estimator']} | {r['step_ms']:.1f} | "
                f"{r['epoch_ms']:.0f} | "
                f"{_floor_gflop(sc, r):.2f} |"
            )
        lines.append("")
    return lines
