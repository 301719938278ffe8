"""The results file's record of runs: the headline numbers every run keeps."""

from __future__ import annotations

import time

from perf.settings import MOCAP

#: the parts whose headline numbers :func:`phase_record` keeps for every run
RECORDED_PARTS = ("latent", "steps", "rollout")


def phase_record(
    report: dict, parts: set[str], gemm: tuple[float | None, float | None], commit: str
) -> dict:
    """The headline numbers of one run's ``latent``, ``steps`` and ``rollout``
    parts, kept in the results' ``history``: the shared machines run in fast and
    slow phases (the f64 GEMM rate moves by 2x within an hour), and a target that
    holds in one phase can fail in the next, so the page shows every recorded run
    beside its GEMM rates ``gemm`` (GFLOP/s at 1024^3, f64, median) at the start
    and the end of the run.
    """
    rec: dict = {"commit": commit, "date": time.strftime("%Y-%m-%d %H:%M"),
                 "gemm_f64_1024_start": gemm[0], "gemm_f64_1024": gemm[1],
                 "load_start": report.get("load_start")}
    if "latent" in parts and report.get("latent", {}).get("rows"):
        rec["latent"] = {r["label"]: {"ms_step": r["ms_step"], "x_narx": r["x_narx"],
                                      "compile_s": r["compile_s"]}
                         for r in report["latent"]["rows"]}
    if "steps" in parts and isinstance(report.get("steps"), list):
        rec["steps"] = {r["precision"]: {"median_ms": r["median_ms"],
                                         "best_ms": r["best_ms"]}
                        for r in report["steps"]
                        if (r["d_in"], r["m"], r["b"]) == MOCAP
                        and r["estimator"] == "analytic" and "median_ms" in r}
    if "rollout" in parts and "median_s" in report.get("rollout", {}):
        rec["rollout"] = {"median_s": report["rollout"]["median_s"],
                          "best_s": report["rollout"]["best_s"]}
    return rec
