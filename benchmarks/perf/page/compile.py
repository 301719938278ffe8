"""The compile sections: compile anatomy, compile options, compile cache."""

from __future__ import annotations

import statistics

from perf_latent import ANATOMY_ROUNDS, ANATOMY_STEPS, anatomy_table

from perf.page.format import PACKED_LIMIT, span
from perf.parts.compile_profiles import PROFILE_ROUNDS, PROFILE_STEPS
from perf.tables import compile_cache_table, compile_profiles_table


def anatomy_section(report: dict) -> list[str]:
    """``## Compile anatomy``: where a step's compile time goes."""
    lines: list[str] = []
    anatomy = report.get("compile_anatomy", {})
    if anatomy.get("rows"):
        lines += [
            "## Compile anatomy",
            "",
            "Where the compile time of a step goes: the same configurations, each "
            "program compiled ahead of time from the same inputs — the loss alone, "
            "the loss and its gradient, the whole step as `fit_svi` runs it "
            "(gradient and Adam over the packed parameters: the arrays of at most "
            f"{PACKED_LIMIT} elements in one vector, the rest on their own; "
            "*parameter arrays (packed)* counts both) and the same step with nothing "
            "packed (`prepare_svi(..., max_packed_size=0)`: Adam over every array on "
            "its own). Only XLA's compile is timed (trace and lowering are not). "
            "*fusions* are the fused kernels of the optimised program, *loops* its "
            "while loops (scans, and on CPU every threefry random draw is a loop); "
            f"*ms/step packed / unpacked*: the two steps in {ANATOMY_ROUNDS} "
            f"interleaved rounds of {ANATOMY_STEPS} steps, median of the per-round "
            "ratios. "
            "`python benchmarks/perf_latent.py --anatomy` prints it alone.",
            "",
            anatomy_table(anatomy["rows"]),
            "",
            anatomy_summary(anatomy["rows"]),
            "",
        ]
    return lines


def anatomy_summary(rows: list[dict]) -> str:
    """What the compile-anatomy table says about the 5 s compile target."""
    per = [1000.0 * r["step"]["compile_s"] / max(r["step"]["fusions"], 1) for r in rows]
    budget = int(5000.0 / statistics.median(per))
    latent = [r for r in rows if r["label"].startswith("latent")] or rows
    loss = [r["loss"]["fusions"] for r in latent]
    grad = [r["loss + grad"]["fusions"] - r["loss"]["fusions"] for r in latent]
    rest = [r["step"]["fusions"] - r["loss + grad"]["fusions"] for r in latent]
    out = (
        f"XLA's compile time grows with the fused kernels it compiles: "
        f"{min(per):.0f}–{max(per):.0f} ms per fusion on this machine (a kernel "
        f"repeated verbatim, such as the threefry loop of two random draws of one "
        f"shape, is compiled once and costs little the second time), so a 5 s "
        f"compile allows about {budget} of them. The latent rows' loss alone has "
        f"{min(loss)}–{max(loss)}, its gradient adds {min(grad)}–{max(grad)}, and "
        f"the rest of the step (minibatch gather, Adam, freeze mask) "
        f"{min(rest)}–{max(rest)}."
    )
    if not all("unpacked step" in r for r in rows):
        return out
    saved = [r["unpacked step"]["fusions"] - r["step"]["fusions"] for r in latent]
    seconds = [r["unpacked step"]["compile_s"] - r["step"]["compile_s"] for r in latent]
    per_array = [(r["unpacked step"]["fusions"] - r["loss + grad"]["fusions"])
                 / r["leaves"] for r in latent]
    arrays = [f"{r['leaves']}" for r in latent]
    packed = [f"{r['step_arrays']}" for r in latent]
    return out + (
        f" Unpacked, the optimiser costs {span(per_array, '.1f')} fused kernels per "
        f"parameter array; packing the arrays of at most {PACKED_LIMIT} elements "
        f"into one vector (`rgp_zoo._fast.packing`; the latent rows' "
        f"{'/'.join(arrays)} arrays become {'/'.join(packed)}) saves them "
        f"{span(saved, 'd')} kernels and {span(seconds, '.1f')} s of compile, and "
        f"the packed steps of all rows run in "
        f"{span([r['packed_x'] for r in rows], '.2f')}x the unpacked ones' time."
    )


def compile_options_section(report: dict) -> list[str]:
    """``## Compile options``: each step under every compile profile."""
    lines: list[str] = []
    cp = report.get("compile_profiles", {})
    if cp.get("rows"):
        flags = "; ".join(f"`{name}`: " + (" ".join(f"`{f}`" for f in fl) or "none")
                          for name, fl in cp["profiles"].items())
        lines += [
            "## Compile options",
            "",
            "Each step lowered once and compiled under every profile of "
            "`rgp_zoo.runtime.COMPILE_PROFILES` (options: " + flags + ") in one "
            "process with `XLA_FLAGS` empty; then the compiled steps are run from the "
            f"same initial state in {PROFILE_ROUNDS} interleaved rounds of "
            f"{PROFILE_STEPS} steps (*x xla*: median over rounds of the profile's "
            "ms/step over the `xla` profile's). `python -m rgp_zoo.bench run` and this "
            "benchmark use `balanced` (`--compile-profile` chooses), the test session "
            "`fast-compile`; a library user's own program keeps XLA's defaults unless "
            "it calls `rgp_zoo.set_compile_profile()` at program entry.",
            "",
            compile_profiles_table(cp),
            "",
            profiles_summary(cp["rows"]),
            "",
        ]
    return lines


def profiles_summary(rows: list[dict]) -> str:
    """What the compile-profile table says, in ranges over its configurations."""
    out = []
    for profile in rows[0]["profiles"]:
        if profile == "xla":
            continue
        compile_x = [r["profiles"][profile]["compile_s"]
                     / r["profiles"]["xla"]["compile_s"] for r in rows]
        step_x = [r["profiles"][profile]["x_xla"] for r in rows]
        out.append(f"`{profile}` compiles in {span(compile_x, '.2f')}x the time of "
                   f"XLA's defaults and steps in {span(step_x, '.2f')}x")
    slow = max(r["profiles"]["fast-compile"]["compile_s"] for r in rows
               if "fast-compile" in r["profiles"])
    return ("; ".join(out) + f". The slowest step compiles in {slow:.1f} s under "
            "`fast-compile`. Losses after the timed steps agree across profiles to "
            + _loss_agreement(rows) + ".")


def _loss_agreement(rows: list[dict]) -> str:
    worst = max(
        abs(p["loss"] - r["profiles"]["xla"]["loss"])
        / abs(r["profiles"]["xla"]["loss"])
        for r in rows for p in r["profiles"].values()
    )
    return f"{worst:.1e} relative" if worst > 0 else "every digit"


def compile_cache_section(report: dict) -> list[str]:
    """``## Compile cache``: first steps with an empty and a filled cache."""
    lines: list[str] = []
    cc = report.get("compile_cache", {})
    if cc.get("status") == "ok":
        lines += [
            "## Compile cache",
            "",
            "The first step of a fit (trace and XLA compile) in two fresh processes "
            "that share one empty persistent cache (`rgp_zoo.enable_compilation_cache"
            "()`, which `python -m rgp_zoo.bench run` calls, so its worker processes "
            "compile each distinct step once per machine; `RGP_ZOO_COMPILE_CACHE=off` "
            "disables it): the first process fills the cache, the second loads from "
            "it. The other tables on this page are measured without the cache.",
            "",
            compile_cache_table(cc),
            "",
        ]
    return lines
