"""``benchmarks/profile_suite.py``: a suite's task time split by phase, and the
plateau rule that measures how much a convergence rule could save."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import profile_suite
import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_plateau_rule_stops_at_the_first_flat_window() -> None:
    # rises 0.01 per step for 400 steps, then flat: the first check whose last 100
    # steps gain under 1e-3 on the 100 before is the first multiple of 50 with
    # both windows past step 400, i.e. 600
    trace = np.concatenate([np.arange(400) * 0.01, np.full(600, 4.0)])
    assert profile_suite.plateau_stop(trace, 100, 1e-3) == 600
    # still rising at the end: the rule runs the whole trace
    assert profile_suite.plateau_stop(np.arange(1000) * 1e-3, 100, 1e-3) == 1000
    # never before two windows
    assert profile_suite.plateau_stop(np.zeros(1000), 100, 1e-3) == 200


@pytest.mark.skipif(
    not (ROOT / "benchmarks/results/thesis/results.nc").exists(),
    reason="no committed thesis results",
)
def test_phases_add_up_to_the_task_wall_time() -> None:
    from rgp_zoo.bench.store import read_results

    folder = ROOT / "benchmarks/results/thesis"
    prof = profile_suite.profile(folder)
    ds = read_results(folder)
    ok = ds["status"].values == "ok"
    assert prof["tasks"] == int(ok.sum())
    assert prof["total_seconds"] == pytest.approx(
        float(np.nansum(np.where(ok, ds["wall_seconds"].values, np.nan)))
    )
    for r in prof["rows"]:
        assert sum(r[k] for k in profile_suite.PHASES) == pytest.approx(r["total"])
        assert r["compile"] >= 0 and r["steps"] >= 0 and r["predict+score"] >= 0
    assert sum(r["share"] for r in prof["rows"]) == pytest.approx(1.0)
    assert "| **all** |" in profile_suite.markdown(prof)
    kept = {(p["window"], p["gain"]): p["kept"] for p in prof["plateau"]}
    assert all(0 < v <= 1 for v in kept.values())
