"""``## Where a suite's time goes``, from ``benchmarks/profile_suite.py``'s JSON."""

from __future__ import annotations

import json
from pathlib import Path

import profile_suite

from perf.settings import ROOT, SUITE_PROFILE


def _plateau_lines(plateau: list[dict]) -> list[str]:
    def early(by_preset: dict[str, float]) -> str:
        cut = [f"{k} {100 * v:.0f} %" for k, v in by_preset.items() if v < 0.995]
        return ", ".join(cut) or "none"

    return [
        "A convergence rule cannot shorten these fits much: a smoothed-ELBO "
        "plateau rule (stop when the mean ELBO/obs of the last W steps exceeds "
        "that of the W before by less than g, checked every 50 steps after "
        "2 W), run over the committed ELBO traces, keeps this share of the "
        "SVI steps:",
        "",
        "| W | g (nats/obs) | steps kept | presets it would stop early |",
        "|---:|---:|---:|---|",
        *[
            f"| {p['window']} | {p['gain']:g} | {100 * p['kept']:.0f} % | "
            f"{early(p['by_preset'])} |"
            for p in plateau
        ],
        "",
    ]


def suite_profile_section(path: Path = SUITE_PROFILE) -> list[str]:
    """``## Where a suite's time goes`` from ``benchmarks/profile_suite.py``'s JSON
    (nothing when the file is absent)."""
    if not path.exists():
        return []

    prof = json.loads(path.read_text())
    steps = sum(r["steps"] for r in prof["rows"])
    fo = sum(r["total"] for r in prof["rows"] if r["preset"].startswith("fo_"))
    total = prof["total_seconds"] or float("nan")
    out = [
        "## Where a suite's time goes",
        "",
        f"Task wall time of the committed `{prof['suite']}` suite by preset and "
        f"phase ({prof['tasks']} tasks, {total:.0f} s, results of commit "
        f"`{prof['commit'][:12]}`, created {prof['created']}; "
        f"`python benchmarks/profile_suite.py benchmarks/results/{prof['suite']} "
        f"--json {path.relative_to(ROOT)}`). SVI steps are "
        f"{100 * steps / total:.0f} % of it and the fully observed skeleton "
        f"presets {100 * fo / total:.0f} %; compilation, prediction and scoring "
        "are small beside them.",
        "",
        profile_suite.markdown(prof),
        "",
    ]
    return out + (_plateau_lines(prof["plateau"]) if prof.get("plateau") else [])
