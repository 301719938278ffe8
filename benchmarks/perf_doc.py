"""Render ``docs/performance.md`` from ``benchmarks/results/perf_svi.json``.

``python benchmarks/perf_doc.py`` re-renders the page from the committed results
without running anything; ``perf_svi.py`` calls :func:`write_doc` after a run.
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: written by ``benchmarks/profile_suite.py --json`` (rendered when present)
SUITE_PROFILE = ROOT / "benchmarks" / "results" / "suite_profile.json"
sys.path.insert(0, str(Path(__file__).resolve().parent))

from perf_latent import NARX_LABEL  # noqa: E402
from perf_svi import (  # noqa: E402
    PROFILE_ROUNDS,
    PROFILE_STEPS,
    SCHEDULER_FIX,
    _fmt_table,
    allocator_table,
    floor_flops,
    step_table,
)

from rgp_zoo._fast.packing import PACK_MAX_SIZE  # noqa: E402

#: the packing limit as the page writes it ("64 Ki")
_PACKED_LIMIT = f"{PACK_MAX_SIZE // 1024} Ki"


def _updated_line(report: dict) -> str:
    ups = report.get("updated") or []
    ups = [ups] if isinstance(ups, dict) else ups
    ceiling = report.get("ceiling", {}).get("f64", {}).get("1024^3", {})

    def speed(up: dict) -> str:
        rate = up.get("gemm_f64_1024")
        if rate is None or not ceiling:
            return ""
        return (f"; f64 GEMM 1024^3 {rate:.1f} GFLOP/s, against "
                f"{ceiling['median_gflops']:.1f} in the matmul ceiling below")

    lines = [
        f"Re-measured afterwards with `{up['command']}`"
        + (f" at commit {up['commit']}" if up.get("commit") else "")
        + f": {', '.join(up['parts'])} (load {up['load_start']} → {up['load_end']}"
        f"{speed(up)})."
        for up in ups
    ]
    return "\n\n".join(lines) + "\n" if lines else ""


def _floor_gflop(sc: dict, r: dict) -> float:
    return floor_flops(sc["d_in"], r["m"], sc["b"], 62, r["estimator"]) / 1e9


def _threads_line(t: dict) -> str:
    return ", ".join(f"`{k}={v}`" for k, v in t.items())


def _span(values: list[float], fmt: str) -> str:
    """``min–max`` of ``values``, each formatted with ``fmt``."""
    return f"{min(values):{fmt}}–{max(values):{fmt}}"


def _anatomy_summary(rows: list[dict]) -> str:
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
        f" Unpacked, the optimiser costs {_span(per_array, '.1f')} fused kernels per "
        f"parameter array; packing the arrays of at most {_PACKED_LIMIT} elements "
        f"into one vector (`rgp_zoo._fast.packing`; the latent rows' "
        f"{'/'.join(arrays)} arrays become {'/'.join(packed)}) saves them "
        f"{_span(saved, 'd')} kernels and {_span(seconds, '.1f')} s of compile, and "
        f"the packed steps of all rows run in "
        f"{_span([r['packed_x'] for r in rows], '.2f')}x the unpacked ones' time."
    )


def _profiles_summary(rows: list[dict]) -> str:
    """What the compile-profile table says, in ranges over its configurations."""
    out = []
    for profile in rows[0]["profiles"]:
        if profile == "xla":
            continue
        compile_x = [r["profiles"][profile]["compile_s"] / r["profiles"]["xla"]["compile_s"]
                     for r in rows]
        step_x = [r["profiles"][profile]["x_xla"] for r in rows]
        out.append(f"`{profile}` compiles in {_span(compile_x, '.2f')}x the time of "
                   f"XLA's defaults and steps in {_span(step_x, '.2f')}x")
    slow = max(r["profiles"]["fast-compile"]["compile_s"] for r in rows
               if "fast-compile" in r["profiles"])
    return ("; ".join(out) + f". The slowest step compiles in {slow:.1f} s under "
            "`fast-compile`. Losses after the timed steps agree across profiles to "
            + _loss_agreement(rows) + ".")


def _loss_agreement(rows: list[dict]) -> str:
    worst = max(
        abs(p["loss"] - r["profiles"]["xla"]["loss"]) / abs(r["profiles"]["xla"]["loss"])
        for r in rows for p in r["profiles"].values()
    )
    return f"{worst:.1e} relative" if worst > 0 else "every digit"


def _part_gemm_rate(report: dict, part: str) -> float | None:
    """The f64 GEMM rate (GFLOP/s, 1024^3) of the run that last measured ``part``:
    its ``--update`` entry's, else the matmul ceiling's median."""
    ups = report.get("updated") or []
    ups = [ups] if isinstance(ups, dict) else ups
    for up in reversed(ups):
        if part in up.get("parts", ()) and up.get("gemm_f64_1024"):
            return float(up["gemm_f64_1024"])
    ceiling = report.get("ceiling", {}).get("f64", {}).get("1024^3", {})
    return ceiling.get("median_gflops")


#: the latent rows judged against the 2x target (the ``window`` kind is reported
#: beside them, see :func:`_latent_targets`)
_CONTROL, _WINDOW = "latent_rgp 4.2a (control)", "latent_rgp 4.2a (window)"
_JUDGED = (_CONTROL, "latent_rgp 4.2a (gru)", "latent_rgp 4.2b (gru)", "gp_ssm D_x=64")


def _history_section(report: dict) -> list[str]:
    """Every recorded run's headline numbers (``history``, see ``phase_record`` in
    ``perf_svi.py``) with the machine's GEMM rate at its start and end, and how
    many runs met each target."""
    hist = report.get("history") or []
    if not hist:
        return []

    def rate(h: dict) -> str:
        a, b = h.get("gemm_f64_1024_start"), h.get("gemm_f64_1024")
        fa = f"{a:.1f}" if a else "—"
        return f"{fa} → {b:.1f}" if b else fa

    def ms(h: dict, prec: str) -> str:
        r = h.get("steps", {}).get(prec)
        return f"{r['median_ms']:.1f} ({r['best_ms']:.1f})" if r else "—"

    rows, lat_runs, step_runs, roll_runs = [], [], [], []
    for h in hist:
        lat = h.get("latent", {})
        slow = max((v["compile_s"] for v in lat.values()), default=None)
        if lat:
            judged = max(lat[k]["x_narx"] for k in _JUDGED if k in lat)
            lat_runs.append((judged <= 2, slow <= 5))
        st = h.get("steps", {})
        if "f64" in st and "f32" in st:
            step_runs.append((st["f64"]["median_ms"] <= 30, st["f32"]["median_ms"] <= 15))
        roll = h.get("rollout")
        if roll:
            roll_runs.append((roll["median_s"] <= 0.5,))
        narx = lat.get(NARX_LABEL)
        x = " / ".join(f"{lat[k]['x_narx']:.2f}" if k in lat else "—"
                       for k in (*_JUDGED, _WINDOW))
        rows.append([
            h["date"], h["commit"], rate(h),
            f"{narx['ms_step']:.1f}" if narx else "—",
            x if lat else "—",
            f"{slow:.1f}" if lat else "—",
            ms(h, "f64"), ms(h, "f32"),
            f"{roll['median_s']:.3f} ({roll['best_s']:.3f})" if roll else "—",
        ])
    head = ["run (UTC)", "commit", "f64 GEMM 1024^3 GFLOP/s, start → end",
            "GP-NARX B = 500 ms", "x NARX: 4.2a control / 4.2a gru / 4.2b gru / GP-SSM "
            "(4.2a window)", "slowest first-step compile s",
            "mocap f64 ms (best)", "mocap f32 ms (best)", "rollout s (best)"]

    def count(runs: list, i: int) -> str:
        return f"{sum(r[i] for r in runs)} of {len(runs)}"

    rates = [r for h in hist for r in (h.get("gemm_f64_1024_start"), h.get("gemm_f64_1024"))
             if r]
    return [
        "## Runs across machine phases",
        "",
        "The shared machines run in fast and slow phases: over these runs the f64 GEMM "
        f"rate at 1024^3 read {min(rates):.0f}–{max(rates):.0f} GFLOP/s, and the "
        "ratios move with it too. Every run of `perf_svi.py` that measures the "
        "`latent`, `steps` or `rollout` part appends its headline numbers to the results' "
        "`history` (the GEMM rate is measured before the run, or taken from its "
        "matmul-ceiling part, and after it; `+` marks a commit with uncommitted "
        "changes; rows without a start rate were recorded before `history` existed, "
        "at the time their results were committed); the other tables on this page "
        "show the latest run of each part.",
        "",
        _fmt_table(head, rows),
        "",
        f"Targets met, run by run: latent ≤ 2x NARX (the judged rows) in "
        f"{count(lat_runs, 0)} runs, first-step compile ≤ 5 s in {count(lat_runs, 1)}; "
        f"mocap f64 ≤ 30 ms in {count(step_runs, 0)}, f32 ≤ 15 ms in "
        f"{count(step_runs, 1)}; rollout ≤ 0.5 s in {count(roll_runs, 0)}.",
        "",
    ]


def _aot_compiles(report: dict) -> tuple[str, float]:
    """The XLA compiles of the latent and GP-SSM steps in the compile-anatomy and
    compile-options tables (the same programs, timed in other minutes): a sentence
    and the slowest (NaN without those tables)."""
    times = [r["step"]["compile_s"] for r in report.get("compile_anatomy", {}).get("rows", [])
             if r["label"].startswith(("latent", "gp_ssm"))]
    times += [r["profiles"]["balanced"]["compile_s"]
              for r in report.get("compile_profiles", {}).get("rows", [])
              if r["label"].startswith(("latent", "gp_ssm")) and "balanced" in r["profiles"]]
    if not times:
        return "", float("nan")
    text = (f" The same steps' XLA compiles in the compile-anatomy and compile-options "
            f"tables below (`balanced`, timed in other minutes) take "
            f"{min(times):.1f}–{max(times):.1f} s")
    if max(times) <= 5.0:
        return text + ", also within 5 s.", max(times)
    return text + (": compile time is not a ratio, and on the shared machines it moves "
                   "with their speed, so the 5 s target holds in their fast phases "
                   "and is exceeded in slow ones."), max(times)


def _latent_targets(report: dict) -> str:
    """The ≤ 2x NARX and ≤ 5 s judgements of the latent table.

    The thesis's recognition (``control``), the default (``gru``), Fig. 4.2b and
    GP-SSM are judged; the ``window`` kind is reported beside them with the work its
    feature columns add (computed from the sizes and this run's GEMM rate).
    """
    from rgp_zoo.models.recognition import RecognitionConfig  # noqa: PLC0415

    lat = report["latent"]
    rows = {r["label"]: r for r in lat["rows"]}
    narx = rows.get(NARX_LABEL)
    judged = {k: r for k, r in rows.items() if k in _JUDGED}
    worst = max((r["x_narx"] for r in judged.values()), default=float("nan"))
    slow = max((r["compile_s"] for r in rows.values()), default=float("nan"))
    aot_text, aot_slow = _aot_compiles(report)
    if slow <= 5 and aot_slow > 5:
        compile_status = "met here; **not met** by the compiles below"
    else:
        compile_status = _target(slow <= 5)
    text = (
        "Target ≤ 2x NARX, judged on the thesis's recognition (`control`: the MLP on "
        "[h̄, ū]), the default (`gru`), Fig. 4.2b and GP-SSM: worst "
        f"{worst:.2f}x ({_target(worst <= 2)}); compile ≤ 5 s: slowest first step "
        f"{slow:.1f} s ({compile_status})" + _cached_first_step(report) + "."
        + aot_text
    )
    window, control = rows.get(_WINDOW), rows.get(_CONTROL)
    rate = _part_gemm_rate(report, "latent")
    if window and control and narx and rate:
        sz = lat.get("sizes", {})
        rec = RecognitionConfig(kind="window")
        width = rec.window * (sz["d_y"] + 1)
        # the first layer's product with the features and its weight gradient
        flop = 2 * 2 * sz["b"] * sz["t_sub"] * width * rec.hidden[0]
        ms = 1000.0 * flop / (rate * 1e9)
        extra = ms / narx["ms_step"]
        text += (
            f" The `window` kind (an option: neither the thesis's nor the default) "
            f"reads {window['x_narx']:.2f}x: its first layer also multiplies the "
            f"W·(D_y + 1) = {width} feature columns of every step, {flop / 1e9:.2f} "
            f"GFLOP more per step than `control` (the product and its weight "
            f"gradient; the features need no gradient), {ms:.1f} ms at this run's "
            f"f64 GEMM rate of {rate:.1f} GFLOP/s, {extra:.2f}x the GP-NARX step: "
            f"`control`'s {control['x_narx']:.2f}x plus that is "
            f"{control['x_narx'] + extra:.2f}x."
        )
    return text


def _cached_first_step(report: dict) -> str:
    cc = report.get("compile_cache", {})
    if cc.get("status") != "ok":
        return ""
    warm = max(r["warm_s"] for r in cc["rows"])
    return (f"; from the persistent compile cache (below) the slowest first step "
            f"takes {warm:.1f} s")


def _target(ok: bool) -> str:
    return "met" if ok else "**not met**"


def _mocap(rows: list[dict], prec: str, est: str) -> dict | None:
    for r in rows:
        if (r["precision"], r["d_in"], r["m"], r["b"], r["estimator"]) == (
            prec,
            1240,
            100,
            1024,
            est,
        ) and r["share_kernel"]:
            return r
    return None


#: hand-written: the switch in front of the CPU tuning (rgp_zoo._fast)
_CPU_TUNING = [
    "## The CPU tuning switch",
    "",
    "Everything on this page that was written only to make CPU steps faster lives "
    "in `rgp_zoo._fast`, behind one switch: `RGP_ZOO_FAST=1` (the default, and "
    "what every table here and every committed result ran) selects the tuned "
    "pieces, `RGP_ZOO_FAST=0` the plain reference path beside each (JAX's own "
    "reverse passes for the hand-written VJPs, NumPyro's Cholesky transform, "
    "`jax.random.normal`, NumPyro's key split per site, no parameter packing, no "
    "step or initialisation cache, no `mallopt` and no BLAS thread setting). "
    "Values agree on both paths and gradients to rounding "
    "(`tests/fast/test_equivalence.py`); the key pool's draws are another, "
    "equally valid stream. The module docstrings of `rgp_zoo._fast` give the "
    "measurements behind each piece.",
    "",
]

#: hand-written: measurements quoted from the library's docstrings, once
_CODE_MEASUREMENTS = [
    "## Measurements behind the code",
    "",
    "Numbers measured once on the 2-core machines when the library took its "
    "present shape, kept here rather than in its docstrings (the CPU tuning's "
    "own are in the module docstrings of `rgp_zoo._fast`):",
    "",
    "- `rgp_zoo.gp.stack`: a Python loop over the skeleton GP-NARX's 29 CMU "
    "joints compiled 2666 fused kernels in 11-16 s of XLA compile; a stack is "
    "one layer's operations whatever the number of layers (about 100 fused "
    "kernels). The loop of per-joint layers took 11.7-13.6 s to compile at the "
    "thesis sizes (M = 100, L = 20, 328 windows, float64).",
    "- `rgp_zoo.models.latent_rgp` windows: building the lagged windows as one "
    "operation instead of `lags` slices and a concatenation removed, with their "
    "transposes, 125 of the 900 fused kernels of the latent RGP's step and about "
    "2 s of its compile time.",
    "- `rgp_zoo.models.ridge_ar`: simulating 4 candidates together, whose "
    "weights (about 0.6 MB each for 20 lags of 62 channels) stay in cache for "
    "all steps, ran 2.5x faster than streaming every candidate's weights "
    "through each step.",
    "",
]

#: hand-written: the note on the jaxlib hang (rgp_zoo._fast.hazards)
_HANG_NOTE = [
    "The GP layer warns when it traces a batch of more than two Choleskys on "
    "jaxlib 0.10 without that flag (`rgp_zoo._fast.hazards`). The standalone "
    "reproducer is `python benchmarks/repro_batched_cholesky_hang.py` (exit 3 "
    "when a call hangs; `ok` with the flag). No upstream report of the hang was "
    "found in JAX's tracker (https://github.com/jax-ml/jax/issues); that "
    "reproducer is what one would carry.",
    "",
]


def render(report: dict) -> str:
    m = report["machine"]
    lines = [
        "# Performance",
        "",
        "<!-- generated by benchmarks/perf_svi.py from "
        "benchmarks/results/perf_svi.json;"
        " do not edit -->",
        "",
        f"Command: `{report['command']}` (mode `{report['mode']}`, "
        f"{report['wall_s']:.0f} s wall).",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores, {m['memory']}, {m['os']}, "
        f"Python {m['python']}; "
        + ", ".join(f"{k} {v}" for k, v in m["versions"].items())
        + ".",
        "",
        f"Threads: {_threads_line(report['threads'])}. Load average (1/5/15 min) "
        f"{report['load_start']} at the start, {report['load_end']} at the end: the "
        "machines are shared, so absolute times move with the load; every ratio "
        "below is measured in one process with the steps interleaved.",
        "",
    ]
    lines += _CPU_TUNING + _CODE_MEASUREMENTS
    lines += suite_profile_section()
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

    f64 = _mocap(rows, "f64", "analytic")
    f32 = _mocap(rows, "f32", "analytic")
    su = _mocap(rows, "f64", "sampled_u")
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
            f"{f64['best_ms']:.1f}) | {_target(f64['median_ms'] <= 30)} |"
        )
        lines.append(
            f"| within 1.2x of plain JAX | {f64['peer_ratio']:.2f}x | "
            f"{_target(f64['peer_ratio'] <= 1.2)} |"
        )
        lines.append(
            f"| compile ≤ 5 s | {f64['compile_s']:.2f} s | "
            f"{_target(f64['compile_s'] <= 5)} |"
        )
    if f32:
        lines.append(
            f"| float32 step ≤ 15 ms | {f32['median_ms']:.1f} ms (best "
            f"{f32['best_ms']:.1f}) | {_target(f32['median_ms'] <= 15)} |"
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
                f"{_target(r['median_ms'] <= factor * floor_ms)} |"
            )
    if ro and "median_s" in ro:
        lines.append(
            f"| rollout 100 x 300 x 62 ≤ 0.5 s | {ro['median_s']:.3f} s | "
            f"{_target(ro['median_s'] <= 0.5)} |"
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

    lines += _history_section(report)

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
        ] + _HANG_NOTE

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

    lat = report.get("latent", {})
    if lat.get("rows"):
        from perf_latent import latent_table  # noqa: PLC0415

        sz = lat.get("sizes", {})
        lines += [
            "## Latent RGP and GP-SSM",
            "",
            f"Thesis sizes: D_y = {sz.get('d_y')}, D_u = {sz.get('d_u')}, lags "
            f"{sz.get('lags')}, M = {sz.get('m')}, D_h = {sz.get('d_h')}, minibatches of "
            f"{sz.get('b')} subsequences of {sz.get('t_sub')} steps, float64. Each row "
            "is fitted once through `fit_svi` with the step cache cleared (*compile s*: "
            "its first step; *init s*: the set-up before it — windows, parameter "
            "init, NumPyro's `SVI.init` as one jitted program); then the cached compiled steps of all rows are "
            "timed in interleaved rounds of 20 steps (ms/step: median and minimum "
            "over the rounds). *x NARX* is the median over rounds of the row's step "
            "time over GP-NARX's in the same round, at equal M and batch (500 "
            "windows).",
            "",
            latent_table(lat["rows"]),
            "",
            _latent_targets(report),
            "",
        ]

    anatomy = report.get("compile_anatomy", {})
    if anatomy.get("rows"):
        from perf_latent import ANATOMY_ROUNDS, ANATOMY_STEPS, anatomy_table  # noqa: PLC0415

        lines += [
            "## Compile anatomy",
            "",
            "Where the compile time of a step goes: the same configurations, each "
            "program compiled ahead of time from the same inputs — the loss alone, "
            "the loss and its gradient, the whole step as `fit_svi` runs it "
            "(gradient and Adam over the packed parameters: the arrays of at most "
            f"{_PACKED_LIMIT} elements in one vector, the rest on their own; "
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
            _anatomy_summary(anatomy["rows"]),
            "",
        ]

    cp = report.get("compile_profiles", {})
    if cp.get("rows"):
        from perf_svi import compile_profiles_table  # noqa: PLC0415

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
            _profiles_summary(cp["rows"]),
            "",
        ]

    cc = report.get("compile_cache", {})
    if cc.get("status") == "ok":
        from perf_svi import compile_cache_table  # noqa: PLC0415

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

    sk = report.get("skeleton", {})
    if sk.get("rows"):
        from perf_skeleton import skeleton_table  # noqa: PLC0415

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

    pr = report.get("peer", {})
    lines += ["## Peer: GPJax", ""]
    if pr.get("status") == "ok":
        from perf_peer import peer_table  # noqa: PLC0415

        lines += [peer_table(pr["result"]), ""]
    else:
        lines += [f"Skipped: {pr.get('reason') or pr.get('status', 'not run')}.", ""]
    prec = report.get("precision")
    if prec:
        lines += ["## Float32 kernel matrices", "", prec, ""]
    updated = _updated_line(report)
    if updated:
        lines += [
            "## Re-measurements",
            "",
            "Parts measured again after the run above (each line names the parts, "
            "the command and the load before and after):",
            "",
            updated,
        ]
    return "\n".join(lines)


def _plateau_lines(plateau: list[dict]) -> list[str]:
    def early(by_preset: dict[str, float]) -> str:
        cut = [f"{k} {100 * v:.0f} %" for k, v in by_preset.items() if v < 0.995]
        return ", ".join(cut) or "none"

    return [
        "A convergence rule cannot shorten these fits much: a smoothed-ELBO "
        "plateau rule (stop when the mean ELBO/obs of the last W steps exceeds "
        "that of the W before by less than g, checked every 50 steps after "
        "2 W), run over the committed ELBO traces, keeps this share of the "
        "SVI steps:",
        "",
        "| W | g (nats/obs) | steps kept | presets it would stop early |",
        "|---:|---:|---:|---|",
        *[
            f"| {p['window']} | {p['gain']:g} | {100 * p['kept']:.0f} % | "
            f"{early(p['by_preset'])} |"
            for p in plateau
        ],
        "",
    ]


def suite_profile_section(path: Path = SUITE_PROFILE) -> list[str]:
    """``## Where a suite's time goes`` from ``benchmarks/profile_suite.py``'s JSON
    (nothing when the file is absent)."""
    if not path.exists():
        return []
    import profile_suite

    prof = json.loads(path.read_text())
    steps = sum(r["steps"] for r in prof["rows"])
    fo = sum(r["total"] for r in prof["rows"] if r["preset"].startswith("fo_"))
    total = prof["total_seconds"] or float("nan")
    out = [
        "## Where a suite's time goes",
        "",
        f"Task wall time of the committed `{prof['suite']}` suite by preset and "
        f"phase ({prof['tasks']} tasks, {total:.0f} s, results of commit "
        f"`{prof['commit'][:12]}`, created {prof['created']}; "
        f"`python benchmarks/profile_suite.py benchmarks/results/{prof['suite']} "
        f"--json {path.relative_to(ROOT)}`). SVI steps are "
        f"{100 * steps / total:.0f} % of it and the fully observed skeleton "
        f"presets {100 * fo / total:.0f} %; compilation, prediction and scoring "
        "are small beside them.",
        "",
        profile_suite.markdown(prof),
        "",
    ]
    return out + (_plateau_lines(prof["plateau"]) if prof.get("plateau") else [])


def write_doc(report: dict, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render(report))


if __name__ == "__main__":
    rep = json.loads((ROOT / "benchmarks" / "results" / "perf_svi.json").read_text())
    write_doc(rep, ROOT / "docs" / "performance.md")
