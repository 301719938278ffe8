"""The ``allocator`` part: the mocap steps under glibc's defaults and tuned."""

from __future__ import annotations

import os
import statistics

from perf.environment import load_average
from perf.options import RunOptions
from perf.problems import step_config
from perf.runner import run_steps_worker
from perf.settings import MOCAP
from perf.tables import allocator_table

ALLOCATOR_ROUNDS = 2


def default_allocator_env(env: dict) -> dict:
    """``env`` with glibc's malloc left at its defaults (for the comparison runs)."""
    from rgp_zoo.runtime import GLIBC_MALLOC_VARIABLES, OPT_OUT

    for key in GLIBC_MALLOC_VARIABLES:
        env.pop(key, None)
    env[OPT_OUT] = "default"
    return env


def allocator_comparison(reps: int) -> dict:
    """Mocap-size steps under glibc's defaults and tuned, alternated in subprocesses."""
    from rgp_zoo.runtime import OPT_OUT, TUNED_MALLOC_ENV

    default_env = default_allocator_env(dict(os.environ))
    tuned_env = {k: v for k, v in default_env.items() if k != OPT_OUT}
    tuned_env.update(TUNED_MALLOC_ENV)
    envs = {"default": default_env, "tuned": tuned_env}
    configs = [
        step_config(*MOCAP, "f64"),
        step_config(*MOCAP, "f64", "sampled_u"),
        step_config(*MOCAP, "f32"),
    ]
    runs: dict[str, list[dict]] = {"default": [], "tuned": []}
    for _ in range(ALLOCATOR_ROUNDS):
        for setting, env in envs.items():
            for prec in ("f64", "f32"):
                task = {
                    "precision": prec,
                    "configs": [c for c in configs if c["precision"] == prec],
                    "reps": reps,
                }
                r = run_steps_worker(task, env, 600)
                if r["status"] == "ok":
                    runs[setting] += r["result"]
    rows = []
    for cfg in configs:
        key = (cfg["precision"], cfg["estimator"])
        med = {
            s: [
                x["median_ms"]
                for x in runs[s]
                if (x["precision"], x["estimator"]) == key
            ]
            for s in runs
        }
        if not (med["default"] and med["tuned"]):
            continue
        d, t = statistics.median(med["default"]), statistics.median(med["tuned"])
        rows.append({"precision": cfg["precision"], "estimator": cfg["estimator"],
                     "default_ms": d, "tuned_ms": t, "runs": len(med["tuned"]),
                     "speedup": d / t})
    return {"rows": rows, "rounds": ALLOCATOR_ROUNDS, "load": load_average(),
            "tuned_env": TUNED_MALLOC_ENV}


def measure_allocator(report: dict, opts: RunOptions) -> None:
    """Run :func:`allocator_comparison` into ``report`` and print its table."""
    report["allocator"] = allocator_comparison(min(opts.reps, 10))
    print("\nallocator (mocap-size steps, one subprocess per run, alternated):")
    print(allocator_table(report["allocator"]))
