"""The scaling plots of the page (``docs/assets/perf_scaling_{N,M}.png``)."""

from __future__ import annotations

from perf.problems import floor_flops
from perf.settings import ASSETS, N_WINDOWS, P_OUT, ROOT


def _load1(scaling: dict) -> str:
    """The 1-minute load averages at the start and end of the scaling runs."""
    a = scaling.get("load_start", "?").split()[0]
    b = scaling.get("load_end", "?").split()[0]
    return f"{a} → {b}"


def plot_scaling(scaling: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ASSETS.mkdir(parents=True, exist_ok=True)
    paths = []
    vs_n = scaling["vs_n"]
    ns = np.array([r["n"] for r in vs_n], float)
    ep = np.array([r["epoch_ms"] for r in vs_n])
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    ax.loglog(ns, ep, "o-", label="measured (analytic, M = 100)")
    k = np.median(ep / ns)
    ax.loglog(ns, k * ns, "--", color="gray", label="linear: c·N (median fit)")
    ax.set_xlabel("training windows N")
    ax.set_ylabel("time per epoch [ms]")
    ax.set_title(
        f"GP-NARX SVI: epoch time vs N\n(D_in = {scaling['d_in']}, D_out = "
        f"{P_OUT}, B = {scaling['b']}, float64, 2 shared CPU cores,\n"
        f"load avg {_load1(scaling)}; N < B runs full-batch)",
        fontsize=10,
    )
    ax.set_xticks(ns, [f"{int(n):,}" for n in ns])
    ax.minorticks_off()
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    p = ASSETS / "perf_scaling_N.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(str(p.relative_to(ROOT)))

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for est, marker in (("analytic", "o"), ("sampled_u", "s")):
        rows = [r for r in scaling["vs_m"] if r["estimator"] == est]
        ms = np.array([r["m"] for r in rows], float)
        t = np.array([r["epoch_ms"] for r in rows])
        (line,) = ax.loglog(ms, t, marker + "-", label=f"measured, {est}")
        # the FLOP model's shape, scaled to the measurement at the middle M
        fl = np.array(
            [floor_flops(scaling["d_in"], int(m), scaling["b"], P_OUT, est) for m in ms]
        )
        mid = len(ms) // 2
        ax.loglog(
            ms, fl * t[mid] / fl[mid], ":", color=line.get_color(),
            label=f"FLOP model, {est} (B·M·D + M²B + P·M³), scaled at "
            f"M = {int(ms[mid])}",
        )
    ax.set_xlabel("inducing points M")
    ax.set_ylabel("time per epoch [ms]")
    ax.set_xticks(ms, [str(int(m)) for m in ms])
    ax.minorticks_off()
    ax.set_title(
        f"GP-NARX SVI: epoch time vs M\n(N = {N_WINDOWS}, D_in = "
        f"{scaling['d_in']}, D_out = {P_OUT}, B = {scaling['b']}, float64, "
        f"2 shared CPU cores,\nload avg {_load1(scaling)})",
        fontsize=10,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    p = ASSETS / "perf_scaling_M.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(str(p.relative_to(ROOT)))
    return paths
