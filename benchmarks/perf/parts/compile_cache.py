"""The ``compile_cache`` part: first steps of fresh processes sharing a cache."""

from __future__ import annotations

from perf.environment import set_precision
from perf.options import RunOptions
from perf.runner import run_worker
from perf.tables import compile_cache_table

CACHE_ROWS = ("gp_narx (B = 500 windows)", "latent_rgp 4.2a (gru)", "gp_ssm D_x=64")


def work_cache_fit(task: dict) -> dict:
    """Fit the rows once with the persistent compile cache at ``task['dir']``."""
    from perf_latent import D_U, D_Y, _data, _time_fit, configurations  # noqa: PLC0415

    import rgp_zoo
    from rgp_zoo.models import get_architecture

    set_precision("f64")
    rgp_zoo.enable_compilation_cache(task["dir"])
    train = _data(4, 300, D_Y, D_U)
    out = {}
    for label in CACHE_ROWS:
        name, cfg, batch = configurations()[label]
        fit = _time_fit(get_architecture(name), train, cfg, 50, batch)
        out[label] = fit["compile_s"]
    return out


def compile_cache_comparison() -> dict:
    """First-step seconds of fresh processes: empty cache, then the filled one."""
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        runs = [run_worker("cache_fit", {"dir": folder}, 600) for _ in range(2)]
    if any(r["status"] != "ok" for r in runs):
        return {"status": "failed", "runs": runs}
    cold, warm = (r["result"] for r in runs)
    return {"status": "ok", "rows": [
        {"label": k, "cold_s": cold[k], "warm_s": warm[k]} for k in CACHE_ROWS
    ]}


def measure_compile_cache(report: dict, opts: RunOptions) -> None:
    """Run :func:`compile_cache_comparison` into ``report`` and print its table."""
    report["compile_cache"] = compile_cache_comparison()
    if report["compile_cache"]["status"] == "ok":
        print("\ncompile cache (fresh processes, first step incl. compile):")
        print(compile_cache_table(report["compile_cache"]))
