"""The results' ``updated`` entries: the re-measurements section and GEMM rates."""

from __future__ import annotations


def updated_lines(report: dict) -> str:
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


def part_gemm_rate(report: dict, part: str) -> float | None:
    """The f64 GEMM rate (GFLOP/s, 1024^3) of the run that last measured ``part``:
    its ``--update`` entry's, else the matmul ceiling's median."""
    ups = report.get("updated") or []
    ups = [ups] if isinstance(ups, dict) else ups
    for up in reversed(ups):
        if part in up.get("parts", ()) and up.get("gemm_f64_1024"):
            return float(up["gemm_f64_1024"])
    ceiling = report.get("ceiling", {}).get("f64", {}).get("1024^3", {})
    return ceiling.get("median_gflops")


def remeasured_section(report: dict) -> list[str]:
    """``## Re-measurements``: one line per ``--update`` entry."""
    lines: list[str] = []
    updated = updated_lines(report)
    if updated:
        lines += [
            "## Re-measurements",
            "",
            "Parts measured again after the run above (each line names the parts, "
            "the command and the load before and after):",
            "",
            updated,
        ]
    return lines
