"""The ``latent`` and ``compile_anatomy`` parts, measured by ``perf_latent.py``."""

from __future__ import annotations

from perf.environment import set_precision
from perf.options import RunOptions
from perf.runner import failure_line, run_worker


def work_latent(task: dict) -> dict:
    from perf_latent import measure  # noqa: PLC0415 - a sibling script

    set_precision("f64")
    return {"rows": measure(task["steps"])}


def work_compile_anatomy(task: dict) -> dict:
    from perf_latent import compile_anatomy  # noqa: PLC0415 - a sibling script

    set_precision("f64")
    return {"rows": compile_anatomy()}


def measure_latent(report: dict, opts: RunOptions) -> None:
    """Run the latent worker into ``report`` (with the sizes) and print its table."""
    steps = 100 if opts.mode == "quick" else 200
    r = run_worker("latent", {"steps": steps}, 900, opts.env)
    report["latent"] = r.get("result", r)
    if r["status"] == "ok":
        from perf_latent import SIZES, latent_table  # noqa: PLC0415

        report["latent"]["sizes"] = SIZES
        print(
            f"\nlatent RGP and GP-SSM at thesis sizes ({SIZES}), float64:\n"
            + latent_table(report["latent"]["rows"])
        )
    else:
        print(failure_line("latent", r))


def measure_compile_anatomy(report: dict, opts: RunOptions) -> None:
    """Run the compile-anatomy worker into ``report`` and print its table."""
    r = run_worker("compile_anatomy", {}, 900, opts.env)
    report["compile_anatomy"] = r.get("result", r)
    if r["status"] == "ok":
        from perf_latent import anatomy_table  # noqa: PLC0415

        print("\ncompile anatomy (XLA compile only), float64:\n"
              + anatomy_table(report["compile_anatomy"]["rows"]))
    else:
        print(failure_line("compile_anatomy", r))
