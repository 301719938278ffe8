"""``## Test suite``, from ``benchmarks/test_timing.py``'s JSON."""

from __future__ import annotations

import json
from pathlib import Path

from perf.settings import TEST_TIMING


def _runs(entry: dict, side: str) -> str:
    return ", ".join(f"{r['wall_s']:.0f} s wall / {r['cpu_s']:.0f} s CPU"
                     + ("" if r["exit"] == 0 else f" (exit {r['exit']})")
                     for r in entry["runs"][side])


def _load(triple: list[float]) -> str:
    return " ".join(f"{x:.2f}" for x in triple)


def _measurement(entry: dict) -> list[str]:
    args = entry["new_args"]
    command = f"`python -m pytest {args}`" if args else (
        "`python -m pytest` (the README command)")
    wall, cpu = entry["median_wall_s"], entry["median_cpu_s"]
    return [
        f"- {command}: old `{entry['old']}` {_runs(entry, 'old')}; new "
        f"`{entry['new']}` {_runs(entry, 'new')} (its cache held "
        f"{entry['cached_programs_before']} programs before the first run). "
        f"Median old/new: wall {wall['old'] / wall['new']:.2f}x, CPU "
        f"{cpu['old'] / cpu['new']:.2f}x. Load {_load(entry['load_before'])} "
        f"before, {_load(entry['load_after'])} after; `{entry['command']}`, "
        f"{entry['created']}.",
    ]


def _slowest(entry: dict) -> list[str]:
    rows = entry.get("slowest") or []
    if not rows:
        return []
    return [
        "",
        f"The {len(rows)} slowest tests of the new side's last run "
        "(setup, call and teardown; one worker of two):",
        "",
        "| test | s |",
        "|---|---:|",
        *[f"| `{r['test']}` | {r['seconds']:.1f} |" for r in rows],
    ]


def unit_tests_section(path: Path = TEST_TIMING) -> list[str]:
    """``## Test suite`` (nothing when the file is absent)."""
    if not path.exists():
        return []
    entries = json.loads(path.read_text())
    out = [
        "## Test suite",
        "",
        "The test suite at a commit against an older one, run in alternation "
        "(`benchmarks/test_timing.py`; wall time moves with the shared machines' "
        "load, CPU time, user + sys of pytest and its workers, much less). "
        "Compiling is most of a test's time (87 of 96 s of "
        "tests/models/test_latent_rgp.py and tests/gp/test_core.py, "
        "`jax.monitoring`), so the tests keep the programs that take 0.1 s or "
        "more to compile in `.jax_cache/tests` of the checkout "
        "(tests/conftest.py; `RGP_ZOO_TEST_COMPILE_CACHE=off` compiles afresh): "
        "a fresh clone compiles everything, a later run loads what it can. "
        "Tracing and lowering to MLIR, about a third of the compile time, "
        "happen on every run.",
        "",
    ]
    for entry in entries:
        out += _measurement(entry)
    for entry in entries:
        out += _slowest(entry)
    return [*out, ""]
