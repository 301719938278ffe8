"""The Markdown tables of the parts, shared by the console summary and the page."""

from __future__ import annotations


def fmt_table(headers: list[str], rows: list[list[str]]) -> str:
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
        for i, h in enumerate(headers)
    ]
    line = (
        "| "
        + " | ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True))
        + " |"
    )
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    body = [
        "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |"
        for r in rows
    ]
    return "\n".join([line, sep, *body])


def step_table(rows: list[dict], ceiling: dict) -> str:
    headers = [
        "config",
        "median ms/step",
        "best ms",
        "steps/s",
        "compile s",
        "GFLOP/s",
        "x ceil",
        "peer ratio",
        "plain ms",
        "ELBO rel. diff",
    ]
    out = []
    for r in rows:
        ceil = ceiling[r["precision"]]["B x D_in x M (1024x1240x100)"]["median_gflops"]
        gf = r["floor_gflop"] / (r["median_ms"] / 1e3)
        name = (
            f"{r['precision']} D_in={r['d_in']} M={r['m']} B={r['b']} "
            f"{r['estimator']}" + ("" if r["share_kernel"] else " per-output")
        )
        chk = r.get("elbo_check", {}).get("rel_diff")
        out.append(
            [
                name,
                f"{r['median_ms']:.1f}",
                f"{r['best_ms']:.1f}",
                f"{1e3 / r['median_ms']:.1f}",
                f"{r['compile_s']:.2f}",
                f"{gf:.1f}",
                f"{gf / ceil:.2f}",
                f"{r['peer_ratio']:.2f}" if "peer_ratio" in r else "-",
                f"{r['plain_median_ms']:.1f}" if "plain_median_ms" in r else "-",
                f"{chk:.1e}" if chk is not None else "-",
            ]
        )
    return fmt_table(headers, out)


def allocator_table(res: dict) -> str:
    """Markdown table of :func:`allocator_comparison`."""
    return fmt_table(
        ["config", "default ms/step", "tuned ms/step", "speed-up"],
        [
            [f"{r['precision']} D_in=1240 M=100 B=1024 {r['estimator']}",
             f"{r['default_ms']:.1f}", f"{r['tuned_ms']:.1f}", f"{r['speedup']:.2f}x"]
            for r in res["rows"]
        ],
    )


def compile_profiles_table(res: dict) -> str:
    """Markdown table of :func:`work_compile_profiles`."""
    profiles = list(res["profiles"])
    head = ["configuration"] + [f"{p}: compile s / fusions / ms per step / x xla"
                                for p in profiles]
    lines = []
    for row in res["rows"]:
        cells = [row["label"]]
        for p in profiles:
            r = row["profiles"][p]
            cells.append(f"{r['compile_s']:.1f} / {r['fusions']} / "
                         f"{r['ms_step']:.1f} / "
                         f"{r['x_xla']:.2f}")
        lines.append(cells)
    return fmt_table(head, lines)


def compile_cache_table(res: dict) -> str:
    """Markdown table of :func:`compile_cache_comparison`."""
    return fmt_table(
        ["configuration", "first step, empty cache (s)", "first step, cached (s)"],
        [[r["label"], f"{r['cold_s']:.2f}", f"{r['warm_s']:.2f}"] for r in res["rows"]],
    )


def peer_table(result: dict) -> str:
    lines = [
        f"GPJax {result['gpjax']} vs the plain-JAX step (float64, N = 5000, "
        "D_in = 1240, M = 100, B = 1024, same clip + Adam; ELBO/obs on one "
        "minibatch after the timed steps):",
        "",
        "| outputs | GPJax ms/step | plain ms/step | GPJax / plain | "
        "ELBO rel. diff at identical params (raw / jitter term removed) | "
        "ELBO/obs GPJax | ELBO/obs plain |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        if "error" in r:
            lines.append(
                f"| {r['outputs']} | failed: {r['error']} | | | "
                f"{r['elbo_rel_diff']:.1e} | | |"
            )
            continue
        lines.append(
            f"| {r['outputs']} | {r['gpjax_ms']:.1f} | {r['plain_ms']:.1f} | "
            f"{r['ratio']:.1f} | {r['elbo_rel_diff_raw']:.1e} / "
            f"{r['elbo_rel_diff']:.1e} | "
            f"{r['final_elbo_per_obs_gpjax']:.4f} | "
            f"{r['final_elbo_per_obs_plain']:.4f} |"
        )
    return "\n".join(lines)
