"""The performance page against the results it is rendered from.

What a run keeps in the results' ``history`` (``perf.store.phase_record``), that
the page's *Runs across machine phases* (``perf.page.history``) shows every run
and counts the runs that met each target, and that the page rendered from the
committed ``benchmarks/results/perf_svi.json`` states the numbers that file holds.
The checks read the page's sections, tables and numbers, not its sentences: a
rewording passes, a wrong or missing number fails.
"""

from __future__ import annotations

import json
import re

from perf.page.history import history_section
from perf.page.latent import JUDGED, WINDOW
from perf.page.render import render
from perf.settings import MOCAP, RESULTS
from perf.store import phase_record

LATENT = ("gp_narx (B = 500 windows)", *JUDGED, WINDOW)
#: a number as the page writes one (not the digits inside a name such as "f64")
NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d+)?(?:e[-+]\d+)?")


def numbers(text: str) -> list[float]:
    """The numbers written in ``text``, in order."""
    return [float(x) for x in NUMBER.findall(text)]


def as_written(value: float, fmt: str) -> float:
    """``value`` rounded as the page formats it (``fmt``, e.g. ``.1f``)."""
    return float(f"{value:{fmt}}")


def sections(page: str) -> dict[str, str]:
    """``## heading`` -> the text under it, for every section of ``page``."""
    out = {}
    for chunk in re.split(r"^## ", page, flags=re.MULTILINE)[1:]:
        heading, _, body = chunk.partition("\n")
        out[heading] = body
    return out


def section(page: str, start: str) -> str:
    """The one section of ``page`` whose heading starts with ``start``."""
    [body] = [b for h, b in sections(page).items() if h.startswith(start)]
    return body


def tables(text: str) -> list[list[list[str]]]:
    """Every Markdown table in ``text``: its rows of cells, the header row first."""
    out: list[list[list[str]]] = []
    current = None
    for line in text.splitlines():
        if not line.startswith("|"):
            current = None
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if all(set(c) <= set("-: ") for c in cells):
            continue  # the header's separator
        if current is None:
            current = []
            out.append(current)
        current.append(cells)
    return out


def around_table(text: str) -> tuple[str, str]:
    """The text of ``text`` before its first table line and after its last."""
    lines = text.splitlines()
    rows = [i for i, line in enumerate(lines) if line.startswith("|")]
    return "\n".join(lines[: rows[0]]), "\n".join(lines[rows[-1] + 1 :])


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
    rec = phase_record(rep, {"steps", "latent", "rollout"}, (80.0, 60.0), "abc")
    assert (rec["commit"], rec["gemm_f64_1024_start"], rec["gemm_f64_1024"]) == (
        "abc", 80.0, 60.0)
    # only the mocap size with the analytic estimator (D_in = 62 and sampled_u dropped)
    assert rec["steps"] == {"f64": {"median_ms": 28.0, "best_ms": 27.0},
                            "f32": {"median_ms": 14.0, "best_ms": 13.0}}
    assert rec["latent"]["latent_rgp 4.2a (gru)"]["x_narx"] == 1.9
    assert rec["rollout"] == {"median_s": 0.3, "best_s": 0.15}
    only_steps = phase_record(rep, {"steps"}, (None, 60.0), "abc")
    assert "latent" not in only_steps and "rollout" not in only_steps


def test_history_section_shows_every_run_and_counts_the_targets_met():
    runs = [((1.9, 4.0, 28.0, 14.0, 0.3), {"steps", "latent", "rollout"}),
            ((2.1, 6.0, 31.0, 16.0, 0.6), {"steps", "latent", "rollout"}),
            ((1.5, 4.5, 0.0, 0.0, 0.0), {"latent"})]
    history = [phase_record(_report(*nums), parts, (70.0, 50.0), f"c{i}")
               for i, (nums, parts) in enumerate(runs)]
    text = "\n".join(history_section({"history": history}))
    [table] = tables(text)
    header, *rows = table
    assert [row[1] for row in rows] == ["c0", "c1", "c2"]  # one row per run, in order
    assert all(len(row) == len(header) for row in rows)
    # after the commit: GEMM start and end, GP-NARX ms, x NARX of the judged rows
    # then the window kind, the slowest compile, f64 and f32 ms (best), rollout s
    # (best); the third run recorded only its latent part
    assert numbers(" ".join(rows[0][2:])) == [
        70.0, 50.0, 10.0, 1.5, 1.9, 1.5, 1.5, 9.0, 4.0, 28.0, 27.0, 14.0, 13.0,
        0.3, 0.15]
    assert numbers(" ".join(rows[1][2:])) == [
        70.0, 50.0, 10.0, 1.5, 2.1, 1.5, 1.5, 9.0, 6.0, 31.0, 30.0, 16.0, 15.0,
        0.6, 0.3]
    assert numbers(" ".join(rows[2][2:])) == [
        70.0, 50.0, 10.0, 1.5, 1.5, 1.5, 1.5, 9.0, 4.5]
    before, after = around_table(text)
    assert {50.0, 70.0} <= set(numbers(before))  # the range of the GEMM rates
    # met / runs of: latent ≤ 2x NARX, compile ≤ 5 s, f64 ≤ 30 ms, f32 ≤ 15 ms,
    # rollout ≤ 0.5 s (a run counts for the targets of the parts it recorded)
    counts = [(int(a), int(b)) for a, b in re.findall(r"(\d+) of (\d+)", after)]
    assert counts == [(2, 3), (2, 3), (1, 2), (1, 2), (1, 2)]
    assert history_section({}) == []


def test_page_states_the_committed_results():
    rep = json.loads(RESULTS.read_text())
    page = render(rep)

    [ceiling] = tables(section(page, "Matmul ceiling"))
    expected = [[as_written(v["median_gflops"], ".1f"),
                 as_written(v["best_gflops"], ".1f")]
                for shapes in rep["ceiling"].values() for v in shapes.values()]
    assert [numbers(" ".join(row[2:])) for row in ceiling[1:]] == expected

    [steps] = tables(section(page, "SVI step"))
    assert len(steps) - 1 == len(rep["steps"])
    for row, r in zip(steps[1:], rep["steps"], strict=True):
        assert numbers(row[0]) == [r["d_in"], r["m"], r["b"]]
        assert numbers(" ".join(row[1:3])) == [as_written(r["median_ms"], ".1f"),
                                               as_written(r["best_ms"], ".1f")]
        assert f"{r['compile_s']:.2f}" in row

    [targets] = tables(section(page, "Targets at the mocap size"))
    f64 = next(r for r in rep["steps"] if (r["d_in"], r["m"], r["b"]) == MOCAP
               and r["precision"] == "f64" and r["estimator"] == "analytic")
    measured = [numbers(row[1]) for row in targets[1:]]
    assert [as_written(f64["median_ms"], ".1f"), as_written(f64["best_ms"], ".1f")] in (
        measured)
    assert [as_written(rep["rollout"]["median_s"], ".3f")] in measured

    [history] = tables(section(page, "Runs across machine phases"))
    assert [row[:2] for row in history[1:]] == [[h["date"], h["commit"]]
                                                for h in rep["history"]]

    [est] = tables(section(page, "Estimator default"))
    assert [row[0] for row in est[1:]] == list(rep["estimator"])
    for row, runs in zip(est[1:], rep["estimator"].values(), strict=True):
        assert numbers(row[1]) == [as_written(x["elbo_per_obs"], ".2f") for x in runs]
        assert numbers(row[2]) == [as_written(x["mse"], ".4f") for x in runs]

    ro = rep["rollout"]
    assert {ro["paths"], ro["horizon"], ro["d"], as_written(ro["median_s"], ".3f"),
            ro["compiles_first_call"]} <= set(numbers(section(page, "Rollout")))

    remeasured = section(page, "Re-measurements")
    for up in rep["updated"]:
        assert f"`{up['command']}`" in remeasured
        assert up.get("commit", "") in remeasured

