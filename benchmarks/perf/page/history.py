"""``## Runs across machine phases``: every recorded run's headline numbers."""

from __future__ import annotations

from perf_latent import NARX_LABEL

from perf.page.latent import JUDGED, WINDOW
from perf.tables import fmt_table


def history_section(report: dict) -> list[str]:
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
            judged = max(lat[k]["x_narx"] for k in JUDGED if k in lat)
            lat_runs.append((judged <= 2, slow <= 5))
        st = h.get("steps", {})
        if "f64" in st and "f32" in st:
            step_runs.append(
                (st["f64"]["median_ms"] <= 30, st["f32"]["median_ms"] <= 15)
            )
        roll = h.get("rollout")
        if roll:
            roll_runs.append((roll["median_s"] <= 0.5,))
        narx = lat.get(NARX_LABEL)
        x = " / ".join(f"{lat[k]['x_narx']:.2f}" if k in lat else "—"
                       for k in (*JUDGED, WINDOW))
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

    rates = [r for h in hist
             for r in (h.get("gemm_f64_1024_start"), h.get("gemm_f64_1024")) if r]
    return [
        "## Runs across machine phases",
        "",
        "The shared machines run in fast and slow phases: over these runs the f64 GEMM "
        f"rate at 1024^3 read {min(rates):.0f}–{max(rates):.0f} GFLOP/s, and the "
        "ratios move with it too. Every run of `perf_svi.py` that measures the "
        "`latent`, `steps` or `rollout` part appends its headline numbers to the "
        "results' "
        "`history` (the GEMM rate is measured before the run, or taken from its "
        "matmul-ceiling part, and after it; `+` marks a commit with uncommitted "
        "changes; rows without a start rate were recorded before `history` existed, "
        "at the time their results were committed); the other tables on this page "
        "show the latest run of each part.",
        "",
        fmt_table(head, rows),
        "",
        f"Targets met, run by run: latent ≤ 2x NARX (the judged rows) in "
        f"{count(lat_runs, 0)} runs, first-step compile ≤ 5 s in {count(lat_runs, 1)}; "
        f"mocap f64 ≤ 30 ms in {count(step_runs, 0)}, f32 ≤ 15 ms in "
        f"{count(step_runs, 1)}; rollout ≤ 0.5 s in {count(roll_runs, 0)}.",
        "",
    ]
