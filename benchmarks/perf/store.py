"""The results file (``benchmarks/results/perf_svi.json``): read, merge, write.

A run's report replaces the file, or with ``--update`` only the parts it
re-measured do (:func:`merge_update`); either way the file keeps every run's
headline numbers in its ``history`` (:func:`phase_record`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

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


def read_results(path: Path) -> dict:
    """The report in the results file at ``path`` (``{}`` when there is none)."""
    return json.loads(path.read_text()) if path.exists() else {}


def write_results(report: dict, path: Path) -> None:
    """Write ``report`` as the results file at ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=1, default=str))


def merge_update(
    previous: dict, report: dict, measured: set[str], gemm: float | None, commit: str
) -> dict:
    """``previous`` with the ``measured`` parts of ``report`` (``--update``).

    Re-measure only the named parts and keep the rest of the committed results;
    ``updated`` keeps one entry per re-measured part: the latest command that
    measured it, with its load, its GEMM rate ``gemm`` and ``commit``.
    ``previous`` is changed in place and returned.
    """
    old_report = previous
    old_report["history"] = report["history"]
    for part in measured:
        if part in report:
            old_report[part] = report[part]
    updates = old_report.get("updated") or []
    updates = [updates] if isinstance(updates, dict) else updates
    entry = {
        "parts": sorted(measured),
        "command": report["command"],
        "load_start": report["load_start"],
        "load_end": report["load_end"],
        # the shared machines' speed drifts by up to 2x over days: the GEMM
        # rate of this run, to set against the ceiling table's
        "gemm_f64_1024": gemm,
        "commit": commit,
    }
    for up in updates:
        up["parts"] = [x for x in up["parts"] if x not in measured]
    old_report["updated"] = [up for up in updates if up["parts"]] + [entry]
    if "plots" in report:
        old_report["plots"] = report["plots"]
    return old_report
