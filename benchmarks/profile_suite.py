"""Where a suite's time goes: task wall time by preset and phase, from its results.

Reads a results folder's ``results.nc`` (no model is run) and splits each finished
task's wall time into

* ``compile`` — the first SVI step, which compiles (``compile_seconds``);
* ``steps`` — the other SVI steps and the fit's host work (``fit_seconds`` minus
  ``compile``);
* ``predict+score`` — free simulation of the test sequences and their scores
  (``predict_seconds``);
* ``other`` — the rest of the task (data normalisation, initialisation outside the
  fit, plausibility scoring, the record): ``wall_seconds`` minus the three above.

Prints a Markdown table (one row per preset, summed over datasets and seeds, with
the share of the suite's task time) and, with ``--json``, writes it for
``docs/performance.md`` (``benchmarks/perf_doc.py`` renders the file when present).

    python benchmarks/profile_suite.py benchmarks/results/thesis \
        --json benchmarks/results/suite_profile.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

PHASES = ("compile", "steps", "predict+score", "other")

#: (W, g) pairs of the plateau-rule analysis (:func:`plateau_kept`)
PLATEAU_RULES = ((100, 1e-3), (200, 1e-3), (200, 3e-3))


def plateau_stop(trace: np.ndarray, window: int, gain: float, every: int = 50) -> int:
    """Steps a smoothed-ELBO plateau rule would run on an ELBO/obs trace.

    The rule stops at the first check (every ``every`` steps, from ``2 window``
    on) where the mean of the last ``window`` values exceeds the mean of the
    ``window`` before by less than ``gain``; it runs the whole trace otherwise.
    """
    n = len(trace)
    for i in range(2 * window, n + 1, every):
        if (
            trace[i - window : i].mean() - trace[i - 2 * window : i - window].mean()
            < gain
        ):
            return i
    return n


def plateau_kept(ds, rules=PLATEAU_RULES) -> list[dict]:  # noqa: ANN001
    """Share of the SVI steps each plateau rule keeps, over the stored traces.

    Traces of at least 300 logged steps only (closed-form fits have one value).
    """
    tr = ds["elbo_trace"].values
    out = []
    for window, gain in rules:
        used = total = 0
        by_preset: dict[str, list[float]] = {}
        for pi, p in enumerate(str(x) for x in ds["preset"].values):
            for t in tr[pi].reshape(-1, tr.shape[-1]):
                t = t[np.isfinite(t)]
                if len(t) < 300:
                    continue
                s = plateau_stop(t, window, gain)
                used, total = used + s, total + len(t)
                by_preset.setdefault(p, []).append(s / len(t))
        out.append(
            {
                "window": window,
                "gain": gain,
                "kept": used / total if total else 1.0,
                "by_preset": {k: float(np.mean(v)) for k, v in by_preset.items()},
            }
        )
    return out


def _ok(ds, var: str) -> np.ndarray:  # noqa: ANN001
    """``var`` on (preset, dataset, seed) with NaN where the task did not finish."""
    v = ds[var].values.astype(float)
    return np.where(ds["status"].values == "ok", v, np.nan)


def profile(folder: str | Path) -> dict:
    """Phase seconds by preset of the suite stored in ``folder``.

    Returns:
        ``{"suite", "commit", "rows": [{"preset", "tasks", "steps_per_task",
        "seconds_per_step", "compile", "steps", "predict+score", "other", "total",
        "share"}], "total_seconds", "tasks"}``; seconds summed over datasets and seeds.
    """
    from rgp_zoo.bench.store import read_results

    ds = read_results(Path(folder))
    wall = _ok(ds, "wall_seconds")
    fit = np.nan_to_num(_ok(ds, "fit_seconds"))
    comp = np.nan_to_num(_ok(ds, "compile_seconds"))
    pred = np.nan_to_num(_ok(ds, "predict_seconds"))
    done = np.isfinite(wall)
    steps_run = np.sum(np.isfinite(ds["elbo_trace"].values), axis=-1)  # (P, D, S)
    total_all = float(np.nansum(wall))
    rows = []
    for i, p in enumerate(str(x) for x in ds["preset"].values):
        m = done[i]
        if not m.any():
            continue
        phases = {
            "compile": float(comp[i][m].sum()),
            "steps": float((fit[i] - comp[i])[m].sum()),
            "predict+score": float(pred[i][m].sum()),
        }
        total = float(wall[i][m].sum())
        phases["other"] = total - sum(phases.values())
        n_steps = steps_run[i][m]
        svi = n_steps > 1
        rows.append(
            {
                "preset": p,
                "tasks": int(m.sum()),
                "steps_per_task": float(np.mean(n_steps[svi])) if svi.any() else 0.0,
                "seconds_per_step": (
                    phases["steps"] / float(n_steps[svi].sum()) if svi.any() else None
                ),
                **phases,
                "total": total,
                "share": total / total_all if total_all else float("nan"),
            }
        )
    rows.sort(key=lambda r: -r["total"])
    return {
        "suite": str(ds.attrs.get("suite", "")),
        "commit": str(ds.attrs.get("commit", "")),
        "created": str(ds.attrs.get("created", "")),
        "machine": str(ds.attrs.get("machine", "")),
        "rows": rows,
        "tasks": int(done.sum()),
        "total_seconds": total_all,
        "plateau": plateau_kept(ds),
    }


def markdown(prof: dict) -> str:
    """The profile as a Markdown table (seconds, and each preset's share)."""
    head = (
        "| preset | tasks | steps/task | ms/step | compile s | steps s | "
        "predict+score s | other s | total s | share |"
    )
    out = [head, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in prof["rows"]:
        ms = f"{1e3 * r['seconds_per_step']:.0f}" if r["seconds_per_step"] else "—"
        out.append(
            f"| {r['preset']} | {r['tasks']} | {r['steps_per_task']:.0f} | {ms} | "
            + " | ".join(f"{r[k]:.0f}" for k in PHASES)
            + f" | {r['total']:.0f} | {100 * r['share']:.1f} % |"
        )
    sums = {k: sum(r[k] for r in prof["rows"]) for k in PHASES}
    out.append(
        f"| **all** | {prof['tasks']} | | | "
        + " | ".join(f"{sums[k]:.0f}" for k in PHASES)
        + f" | {prof['total_seconds']:.0f} | 100 % |"
    )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", help="a results folder holding results.nc")
    ap.add_argument("--json", type=Path, help="also write the profile here")
    args = ap.parse_args(argv)
    prof = profile(args.folder)
    print(
        f"Suite {prof['suite']} at {prof['commit']} ({prof['created']}): "
        f"{prof['tasks']} tasks, {prof['total_seconds']:.0f} s of task wall time"
    )
    print(markdown(prof))
    for p in prof["plateau"]:
        print(
            f"plateau rule W={p['window']} g={p['gain']:g}: keeps "
            f"{100 * p['kept']:.0f} % of the SVI steps"
        )
    if args.json:
        from rgp_zoo.io import atomic_write_bytes

        atomic_write_bytes(args.json, (json.dumps(prof, indent=1) + "\n").encode())
    return 0


if __name__ == "__main__":
    sys.exit(main())
