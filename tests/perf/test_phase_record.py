"""The performance page's record of runs (``benchmarks/perf_svi.py`` ``phase_record``,
``benchmarks/perf_doc.py`` *Runs across machine phases*): what a run keeps, and
that the page counts the runs that met each target correctly."""

from __future__ import annotations

from perf import store as perf_svi
from perf.page.history import history_section
from perf.page.latent import JUDGED

LATENT = ("gp_narx (B = 500 windows)", *JUDGED, "latent_rgp 4.2a (window)")


def _report(x_judged: float, compile_s: float, f64_ms: float, f32_ms: float,
            rollout_s: float) -> dict:
    """A results report with one latent table, the mocap steps and a rollout."""
    steps = [{"d_in": d, "m": 100, "b": 1024, "precision": p, "estimator": "analytic",
              "median_ms": ms, "best_ms": ms - 1.0}
             for p, ms in (("f64", f64_ms), ("f32", f32_ms)) for d in (62, 1240)]
    steps.append({"d_in": 1240, "m": 100, "b": 1024, "precision": "f64",
                  "estimator": "sampled_u", "median_ms": 1.0, "best_ms": 1.0})
    rows = [{"label": label, "ms_step": 10.0, "compile_s": 1.0,
             "x_narx": 1.0 if label.startswith("gp_narx") else 1.5} for label in LATENT]
    rows[2]["x_narx"] = x_judged  # a judged row (4.2a gru)
    rows[1]["compile_s"] = compile_s
    rows[-1]["x_narx"] = 9.0  # the window kind is reported, not judged
    return {"load_start": "0.1 0.2 0.3", "steps": steps, "latent": {"rows": rows},
            "rollout": {"median_s": rollout_s, "best_s": rollout_s / 2}}


def test_phase_record_keeps_the_headline_numbers_of_the_measured_parts():
    rep = _report(1.9, 4.0, 28.0, 14.0, 0.3)
    rec = perf_svi.phase_record(rep, {"steps", "latent", "rollout"}, (80.0, 60.0), "abc")
    assert (rec["commit"], rec["gemm_f64_1024_start"], rec["gemm_f64_1024"]) == (
        "abc", 80.0, 60.0)
    # only the mocap size with the analytic estimator (D_in = 62 and sampled_u dropped)
    assert rec["steps"] == {"f64": {"median_ms": 28.0, "best_ms": 27.0},
                            "f32": {"median_ms": 14.0, "best_ms": 13.0}}
    assert rec["latent"]["latent_rgp 4.2a (gru)"]["x_narx"] == 1.9
    assert rec["rollout"] == {"median_s": 0.3, "best_s": 0.15}
    only_steps = perf_svi.phase_record(rep, {"steps"}, (None, 60.0), "abc")
    assert "latent" not in only_steps and "rollout" not in only_steps


def test_history_section_counts_the_runs_that_met_each_target():
    runs = [((1.9, 4.0, 28.0, 14.0, 0.3), {"steps", "latent", "rollout"}),
            ((2.1, 6.0, 31.0, 16.0, 0.6), {"steps", "latent", "rollout"}),
            ((1.5, 4.5, 0.0, 0.0, 0.0), {"latent"})]
    history = [perf_svi.phase_record(_report(*nums), parts, (70.0, 50.0), f"c{i}")
               for i, (nums, parts) in enumerate(runs)]
    text = "\n".join(history_section({"history": history}))
    assert ("latent ≤ 2x NARX (the judged rows) in 2 of 3 runs, first-step compile "
            "≤ 5 s in 2 of 3; mocap f64 ≤ 30 ms in 1 of 2, f32 ≤ 15 ms in 1 of 2; "
            "rollout ≤ 0.5 s in 1 of 2.") in text
    assert "50–70 GFLOP/s" in text
    row = next(line for line in text.splitlines() if "| c0 " in line)
    assert "1.50 / 1.90 / 1.50 / 1.50 / 9.00" in row  # judged rows, then the window
    assert "28.0 (27.0)" in row and "0.300 (0.150)" in row
    assert history_section({}) == []
