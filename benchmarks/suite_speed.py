"""Old-vs-new speed of a fixed subset of the thesis suite, timed in alternation.

Absolute times on the shared 2-core machines move by 1.5-2x within an hour, so a
speed claim is a ratio measured side by side: this script checks out ``--old`` (a
commit) into a temporary git worktree and runs the same small suite — one preset
per architecture of the thesis suite, one seed, written to a temporary TOML — with
the old and the current code in alternation (old, new, old, new, …), each run into
a fresh results folder with ``python -m rgp_zoo.bench run``. It prints each run's
wall time, the median new/old ratio, and every task's MSE under both codes, so
that "same work" is checked beside "faster" (an SVI fit is reproducible for a
seed, so equal code gives equal scores; changed code must stay within the seed
spread of ``benchmarks/results/thesis``).

    python benchmarks/suite_speed.py --old 726955b --data-dir ../shared/data
    python benchmarks/suite_speed.py --old HEAD~5 --steps-factor 0.1 --rounds 1

``--steps-factor`` scales every preset's SVI steps (the suite's ``[train]``
budget) for a cheaper check; the ratio then weighs compilation and prediction
more than a full run does. Needs the CMU files of subjects 35 (walk, run) and the
data folder of the thesis suite; the GEMM rate of the machine is measured before
and after, to show how loaded it was.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: one preset per architecture of the thesis suite, on the data it is run on there
SUBSET: tuple[tuple[str, str], ...] = (
    ("fo_v1", "cmu_walk"),  # gp_narx_skeleton
    ("latent_v1", "cmu_walk"),  # latent_rgp
    ("latent_v3", "cmu_walk_run"),  # latent_rgp with the class/control inputs (mixed)
    ("gru_mocap", "cmu_walk"),  # gru
    ("linear_ar_mocap", "cmu_walk"),  # linear_ar
    ("zero_velocity", "cmu_walk"),  # zero_velocity
)


def suite_toml(pairs: tuple[tuple[str, str], ...], steps_factor: float) -> str:
    """A one-seed suite of ``pairs`` with the thesis suite's evaluation settings."""
    grids = "\n".join(
        f'[[grid]]\npresets = ["{p}"]\ndatasets = ["{d}"]\n' for p, d in pairs
    )
    budget = f"[train]\nsteps_factor = {steps_factor}\n" if steps_factor != 1 else ""
    return (
        'name = "speed_subset"\n'
        'description = "benchmarks/suite_speed.py: one preset per architecture"\n'
        "seeds = 1\nnum_paths = 100\n"
        'metrics = ["mse", "mse_thesis", "nlpd", "fit_seconds"]\n'
        "task_timeout_s = 3600\n" + budget + "\n" + grids
    )


def gemm_gflops(n: int = 1024, repeats: int = 5) -> float:
    """Median float64 GEMM rate of this machine now (numpy), GFLOP/s."""
    import numpy as np

    a = np.random.default_rng(0).standard_normal((n, n))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        a @ a
        times.append(time.perf_counter() - t)
    return 2 * n**3 / statistics.median(times) / 1e9


def run_once(tree: Path, suite: Path, out: Path, data_dir: str) -> float:
    """Wall seconds of one suite run with the code in ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [
        sys.executable,
        "-m",
        "rgp_zoo.bench",
        "run",
        "--suite",
        str(suite),
        "--out",
        str(out),
        "--data-dir",
        data_dir,
        "--no-progress",
        "--allow-dirty",
        "--keep-going",
    ]
    t = time.perf_counter()
    proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if proc.returncode != 0:
        raise RuntimeError(
            f"{tree}: {' '.join(cmd)} exited {proc.returncode}:\n"
            f"{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
        )
    return wall


def task_scores(out: Path) -> dict[str, float]:
    """``preset/dataset`` → MSE of a finished run."""
    scores = {}
    for rec in sorted((out / "tasks").glob("*.json")):
        r = json.loads(rec.read_text())
        k = r["key"]
        scores[f"{k['preset']}/{k['dataset']}"] = r.get("metrics", {}).get(
            "mse", float("nan")
        )
    return scores


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", required=True, help="the commit to compare against")
    ap.add_argument("--rounds", type=int, default=2, help="old/new pairs (default 2)")
    ap.add_argument(
        "--steps-factor",
        type=float,
        default=1.0,
        help="scale every preset's SVI steps (default 1: full budgets)",
    )
    ap.add_argument("--data-dir", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument(
        "--only",
        default=None,
        help="comma-separated preset/dataset pairs instead of the subset",
    )
    args = ap.parse_args(argv)
    pairs = SUBSET
    if args.only:
        pairs = tuple(tuple(x.split("/", 1)) for x in args.only.split(","))  # type: ignore[misc]
    old_commit = subprocess.run(
        ["git", "rev-parse", args.old],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="rgp_zoo_speed_") as tmp:
        tmp_path = Path(tmp)
        old_tree = tmp_path / "old"
        subprocess.run(
            ["git", "worktree", "add", "--detach", str(old_tree), old_commit],
            cwd=ROOT,
            check=True,
            capture_output=True,
        )
        try:
            suite = tmp_path / "speed_subset.toml"
            suite.write_text(suite_toml(pairs, args.steps_factor))
            rate0 = gemm_gflops()
            times: dict[str, list[float]] = {"old": [], "new": []}
            scores: dict[str, dict[str, float]] = {}
            for r in range(args.rounds):
                for which, tree in (("old", old_tree), ("new", ROOT)):
                    out = tmp_path / f"{which}{r}"
                    times[which].append(run_once(tree, suite, out, args.data_dir))
                    scores[which] = task_scores(out)
                    print(f"round {r} {which}: {times[which][-1]:.1f} s", flush=True)
            rate1 = gemm_gflops()
        finally:
            subprocess.run(
                ["git", "worktree", "remove", "--force", str(old_tree)],
                cwd=ROOT,
                capture_output=True,
            )
    ratios = [n / o for o, n in zip(times["old"], times["new"], strict=True)]
    print(
        f"\nold {old_commit[:12]} vs new (this tree), {len(pairs)} tasks, "
        f"steps factor {args.steps_factor:g}; f64 GEMM {rate0:.1f} → {rate1:.1f} "
        f"GFLOP/s"
    )
    print("| round | old s | new s | new/old |\n|---:|---:|---:|---:|")
    for r, (o, n) in enumerate(zip(times["old"], times["new"], strict=True)):
        print(f"| {r} | {o:.1f} | {n:.1f} | {n / o:.3f} |")
    print(
        f"\nmedian new/old {statistics.median(ratios):.3f} "
        f"(speed-up {1 / statistics.median(ratios):.2f}x)"
    )
    print("\n| task | MSE old | MSE new |\n|---|---:|---:|")
    for k in sorted(scores["old"]):
        new = scores["new"].get(k, float("nan"))
        print(f"| {k} | {scores['old'][k]:.4f} | {new:.4f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
