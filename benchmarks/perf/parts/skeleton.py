"""The ``skeleton`` part, measured by ``perf_skeleton.py``."""

from __future__ import annotations

from perf.environment import load_average, set_precision
from perf.options import RunOptions
from perf.runner import failure_line, run_worker


def work_skeleton(task: dict) -> dict:
    from perf_skeleton import measure  # noqa: PLC0415 - a sibling script

    set_precision("f64")
    return {"rows": measure(task["reps"])}


def measure_skeleton(report: dict, opts: RunOptions) -> None:
    """Run the skeleton worker into ``report`` (sizes, load) and print its table."""
    reps = 10 if opts.mode == "quick" else 30
    r = run_worker("skeleton", {"reps": reps}, 900, opts.env)
    report["skeleton"] = r.get("result", r)
    if r["status"] == "ok":
        from perf_skeleton import SIZES, skeleton_table  # noqa: PLC0415

        report["skeleton"]["sizes"] = SIZES
        report["skeleton"]["load"] = load_average()
        print(
            f"\nskeleton GP-NARX at thesis sizes ({SIZES}), float64:\n"
            + skeleton_table(report["skeleton"]["rows"])
        )
    else:
        print(failure_line("skeleton", r))
