"""``## Latent RGP and GP-SSM``: the latent table and its targets."""

from __future__ import annotations

from perf_latent import NARX_LABEL, latent_table

from perf.page.format import target
from perf.page.remeasured import part_gemm_rate

#: the latent rows judged against the 2x target (the ``window`` kind is reported
#: beside them, see :func:`latent_targets`)
CONTROL, WINDOW = "latent_rgp 4.2a (control)", "latent_rgp 4.2a (window)"
JUDGED = (CONTROL, "latent_rgp 4.2a (gru)", "latent_rgp 4.2b (gru)", "gp_ssm D_x=64")


def latent_section(report: dict) -> list[str]:
    """The latent table, with the sizes, and its judgement."""
    lines: list[str] = []
    lat = report.get("latent", {})
    if lat.get("rows"):
        sz = lat.get("sizes", {})
        lines += [
            "## Latent RGP and GP-SSM",
            "",
            f"Thesis sizes: D_y = {sz.get('d_y')}, D_u = {sz.get('d_u')}, lags "
            f"{sz.get('lags')}, M = {sz.get('m')}, D_h = {sz.get('d_h')}, "
            f"minibatches of {sz.get('b')} subsequences of {sz.get('t_sub')} steps, "
            "float64. Each row is fitted once through `fit_svi` with the step cache "
            "cleared (*compile s*: its first step; *init s*: the set-up before it — "
            "windows, parameter init, NumPyro's `SVI.init` as one jitted program); "
            "then the cached compiled steps of all rows are "
            "timed in interleaved rounds of 20 steps (ms/step: median and minimum "
            "over the rounds). *x NARX* is the median over rounds of the row's step "
            "time over GP-NARX's in the same round, at equal M and batch (500 "
            "windows).",
            "",
            latent_table(lat["rows"]),
            "",
            latent_targets(report),
            "",
        ]
    return lines


def _aot_compiles(report: dict) -> tuple[str, float]:
    """The XLA compiles of the latent and GP-SSM steps in the compile-anatomy and
    compile-options tables (the same programs, timed in other minutes): a sentence
    and the slowest (NaN without those tables)."""
    anatomy = report.get("compile_anatomy", {}).get("rows", [])
    times = [r["step"]["compile_s"] for r in anatomy
             if r["label"].startswith(("latent", "gp_ssm"))]
    times += [r["profiles"]["balanced"]["compile_s"]
              for r in report.get("compile_profiles", {}).get("rows", [])
              if r["label"].startswith(("latent", "gp_ssm"))
              and "balanced" in r["profiles"]]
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


def latent_targets(report: dict) -> str:
    """The ≤ 2x NARX and ≤ 5 s judgements of the latent table.

    The thesis's recognition (``control``, also the default), ``gru``, Fig. 4.2b
    and GP-SSM are judged; the ``window`` kind is reported beside them with the work its
    feature columns add (computed from the sizes and this run's GEMM rate).
    """
    from rgp_zoo.models.recognition import RecognitionConfig  # noqa: PLC0415

    lat = report["latent"]
    rows = {r["label"]: r for r in lat["rows"]}
    narx = rows.get(NARX_LABEL)
    judged = {k: r for k, r in rows.items() if k in JUDGED}
    worst = max((r["x_narx"] for r in judged.values()), default=float("nan"))
    slow = max((r["compile_s"] for r in rows.values()), default=float("nan"))
    aot_text, aot_slow = _aot_compiles(report)
    if slow <= 5 and aot_slow > 5:
        compile_status = "met here; **not met** by the compiles below"
    else:
        compile_status = target(slow <= 5)
    text = (
        "Target ≤ 2x NARX, judged on the thesis's recognition and the default "
        "(`control`: the MLP on [h̄, ū]), `gru`, Fig. 4.2b and GP-SSM: worst "
        f"{worst:.2f}x ({target(worst <= 2)}); compile ≤ 5 s: slowest first step "
        f"{slow:.1f} s ({compile_status})" + _cached_first_step(report) + "."
        + aot_text
    )
    window, control = rows.get(WINDOW), rows.get(CONTROL)
    rate = part_gemm_rate(report, "latent")
    if window and control and narx and rate:
        sz = lat.get("sizes", {})
        rec = RecognitionConfig(kind="window")
        width = rec.window * (sz["d_y"] + 1)
        # the first layer's product with the features and its weight gradient
        flop = 2 * 2 * sz["b"] * sz["t_sub"] * width * rec.hidden[0]
        ms = 1000.0 * flop / (rate * 1e9)
        extra = ms / narx["ms_step"]
        text += (
            f" The `window` kind (an option: neither the thesis's nor judged) "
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
