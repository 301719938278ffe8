"""Walk → run transition ablations: does the class label alone change the gait?

For each seed, trains the mixed model on ``cmu_walk_run``'s training sequences
(the model of benchmarks/transition_synthesis.py), then synthesises from each
training walk's first 20 frames under the four ablations of
:mod:`rgp_zoo.models.transition_ablation` — switch nothing, the class alone, the
root-delta control alone, or both — from the same fitted model. No test sequence
is used: the seeds, the walking and running control streams and the real-motion
references all come from the training sequences.

After the blend each sample path is measured (stride frequency, hip swing, joint
angular speed, foot skate with the ground at the 5th percentile of foot heights)
and placed on the walk → run scale ``c = (x − x_walk) / (x_run − x_walk)`` of the
recorded training walks and runs (0: still walking, 1: running). Per seed the
median over paths is kept; the summary gives the mean and standard deviation of
those medians over seeds, and the class label alone is said to change the gait
when, at every seed, the class ablation's median stride controllability exceeds
the reference's (nothing switched) by at least :data:`GAIT_CHANGE` (a fifth of
the walk → run distance).

Writes

* ``benchmarks/results/transition_ablation_<tag>/seed<k>.json`` — one per seed,
  written atomically as it finishes; a rerun with the same settings reuses it;
* ``benchmarks/results/transition_ablation_<tag>.json`` — the summary;
* ``docs/assets/transition_ablation_<tag>.png`` — stride frequency and hip swing
  per ablation against real walking and running, and one path's hip flexion;
* ``docs/assets/transition_ablation_<tag>_<ablation>.gif`` — seed 0's first path
  for the class, control and both ablations (``--gifs``).

Usage (the committed runs)::

    python benchmarks/transition_ablation.py --tag narx --gifs
    python benchmarks/transition_ablation.py --tag narx_global --normalisation global
    python benchmarks/transition_ablation.py --tag latent --base latent_rgp \
        --normalisation global --steps 600 --lr 0.01
    python benchmarks/transition_ablation.py --tag latent_obsctl --base latent_rgp \
        --control-to-emission --normalisation global --steps 600 --lr 0.01
    python benchmarks/transition_ablation.py table narx narx_global latent latent_obsctl
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from transition_synthesis import (
    PHASE_COLOURS,
    add_model_arguments,
    base_config_from_args,
    fit_mixed,
    frame_phases,
)

import rgp_zoo
from rgp_zoo.bench.provenance import check_clean_output, git_commit
from rgp_zoo.data.mocap.plausibility import HIP_FLEXION
from rgp_zoo.data.registry import load_dataset
from rgp_zoo.io import atomic_write_bytes, atomic_write_with
from rgp_zoo.models.mixed import synthesise_transition
from rgp_zoo.models.transition_ablation import (
    ABLATIONS,
    MOTION_STATISTICS,
    ablation_inputs,
    control_stream,
    motion_statistics,
)

ROOT = Path(__file__).resolve().parents[1]
SEED_LENGTH = 20
GAIT_CHANGE = 0.2
GIF_ABLATIONS = ("class", "control", "both")
SETTINGS = ("base", "base_config", "normalisation", "steps", "lr", "switch", "blend",
            "horizon", "paths")


def _write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2) + "\n").encode())


def _write_traces(path: Path, traces: dict[str, np.ndarray]) -> None:
    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(
                fh, **{k: v.astype(np.float32) for k, v in traces.items()})

    atomic_write_with(path, write)


def _scale(value: np.ndarray, walk: float, run: float) -> np.ndarray:
    """The walk → run scale: 0 at the real walks' value, 1 at the real runs'."""
    return (np.asarray(value, float) - walk) / (run - walk)


def _references(ds: Any) -> dict[str, dict[str, float]]:
    """Per class, the mean over its training sequences of each motion statistic."""
    names = ds.train[0].y_names
    out = {}
    for label in ("walk", "run"):
        seqs = [s for s in ds.train if s.label == label]
        stats = [motion_statistics(s.y[None], names, ds.skeleton, ds.frame_rate)
                 for s in seqs]
        out[label] = {k: float(np.nanmean([st[k][0] for st in stats]))
                      for k in MOTION_STATISTICS}
    return out


def _summarise(values: np.ndarray) -> dict[str, float]:
    v = np.asarray(values, float)
    q25, q50, q75 = np.nanpercentile(v, [25, 50, 75])
    return {"median": float(q50), "q25": float(q25), "q75": float(q75)}


def run_seed(ds: Any, args: argparse.Namespace, base_config: dict, seed: int,
             refs: dict[str, dict[str, float]]) -> tuple[dict, dict]:
    """Fit one seed's model and run every ablation from every training walk.

    Returns:
        ``(record, traces)``: the JSON record (per ablation, the median and
        quartiles over paths of each statistic and its walk → run scale) and, per
        ablation, the first sample path ``(T, D)`` from the first training walk
        (the plots and GIFs use seed 0's).
    """
    fitted, by_class, fit_s = fit_mixed(ds, args, base_config, seed)
    walks = [s for s in ds.train if s.label == "walk"]
    runs = [s for s in ds.train if s.label == "run"]
    names = ds.train[0].y_names
    T = SEED_LENGTH + args.horizon
    after = args.switch + args.blend
    run_stream = control_stream([r.u for r in runs], T - args.switch)
    record = {"seed": seed, "fit_seconds": round(fit_s, 1),
              "final_elbo_per_obs": round(float(fitted.final_elbo_per_obs), 4),
              "ablations": {}}
    traces = {}
    for ablation in ABLATIONS:
        pooled: dict[str, list[np.ndarray]] = {k: [] for k in MOTION_STATISTICS}
        for j, walk in enumerate(walks):
            ordered = walks[j:] + walks[:j]  # the seed's own walk first
            walk_stream = control_stream([w.u for w in ordered], T)
            end, controls = ablation_inputs(
                ablation, walk_controls=walk_stream, run_controls=run_stream,
                switch=args.switch, length=T)
            pred, _ = synthesise_transition(
                fitted, by_class["walk"].transform(walk), end_class=end,
                switch=args.switch, blend=args.blend, horizon=args.horizon,
                seed_length=SEED_LENGTH, controls=controls, normalisers=by_class,
                num_paths=args.paths, seed=1000 * seed + j,
            )
            stats = motion_statistics(pred.samples, names, ds.skeleton,
                                      ds.frame_rate, first=after)
            for k in MOTION_STATISTICS:
                pooled[k].append(stats[k])
            if j == 0:
                traces[ablation] = pred.samples[0]
        entry = {}
        for k in MOTION_STATISTICS:
            v = np.concatenate(pooled[k])
            entry[k] = _summarise(v)
            entry[f"{k}_walk_to_run"] = _summarise(
                _scale(v, refs["walk"][k], refs["run"][k]))
        entry["paths"] = int(sum(len(p) for p in pooled["stride_hz"]))
        record["ablations"][ablation] = entry
    return record, traces


def summarise_seeds(records: list[dict]) -> dict[str, Any]:
    """Mean and sd over seeds of the per-seed medians, and the class verdict."""
    out: dict[str, Any] = {}
    for ablation in ABLATIONS:
        out[ablation] = {}
        for key in records[0]["ablations"][ablation]:
            if key == "paths":
                continue
            med = [r["ablations"][ablation][key]["median"] for r in records]
            out[ablation][key] = {"mean": round(float(np.mean(med)), 4),
                                  "sd": round(float(np.std(med, ddof=1)), 4)
                                  if len(med) > 1 else None,
                                  "per_seed": [round(float(m), 4) for m in med]}
    shift = [r["ablations"]["class"]["stride_hz_walk_to_run"]["median"]
             - r["ablations"]["neither"]["stride_hz_walk_to_run"]["median"]
             for r in records]
    out["class_alone_changes_the_gait"] = {
        "rule": f"class − neither median stride walk→run scale >= {GAIT_CHANGE} at "
                "every seed",
        "shift_per_seed": [round(float(s), 4) for s in shift],
        "verdict": bool(min(shift) >= GAIT_CHANGE),
    }
    return out


def plot(path: Path, summary: dict, refs: dict, traces: dict, args: argparse.Namespace,
         rate: float, names: tuple[str, ...], title: str) -> None:
    """Stride frequency and hip swing per ablation (seed medians), and traces."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.3),
                             gridspec_kw={"width_ratios": [1, 1, 1.6]})
    labels = list(ABLATIONS)
    for ax, key, unit in ((axes[0], "stride_hz", "stride frequency (Hz)"),
                          (axes[1], "hip_swing_deg", "hip swing (deg, sd of flexion)")):
        for i, a in enumerate(labels):
            pts = summary[a][key]["per_seed"]
            ax.scatter([i] * len(pts), pts, color="tab:blue", zorder=3,
                       label="one seed (median over paths)" if i == 0 else None)
            ax.errorbar(i + 0.15, summary[a][key]["mean"],
                        yerr=summary[a][key]["sd"] or 0, fmt="D", color="k",
                        capsize=4, label="mean ± sd over seeds" if i == 0 else None)
        ax.axhline(refs["walk"][key], color="tab:green", ls="--",
                   label="real walking (training)")
        ax.axhline(refs["run"][key], color="tab:purple", ls="--",
                   label="real running (training)")
        ax.set_xticks(range(len(labels)),
                      [f"{a}\nswitched" if a != "neither" else "nothing\nswitched"
                       for a in labels])
        ax.set_ylabel(unit)
        ax.set_title(f"{unit.split(' (')[0]} after the blend")
        ax.legend(fontsize=7, loc="best")
    ax = axes[2]
    t = np.arange(next(iter(traces.values())).shape[0]) / rate
    hips = [names.index(h) for h in HIP_FLEXION]
    colours = ("0.5", "tab:orange", "tab:red", "tab:purple")
    for a, c in zip(labels, colours, strict=True):
        ax.plot(t, traces[a][:, hips[0]], color=c, lw=1.2, label=f"{a} switched"
                if a != "neither" else "nothing switched")
    ax.axvspan(0, SEED_LENGTH / rate, color=PHASE_COLOURS["seed"], alpha=0.15,
               label="seed (real frames)")
    ax.axvspan(args.switch / rate, (args.switch + args.blend) / rate,
               color=PHASE_COLOURS["blend"], alpha=0.2, label="blend")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{HIP_FLEXION[0]} (deg)")
    ax.set_title("left hip flexion, seed 0, one sample path each")
    ax.legend(fontsize=7, ncol=2, loc="lower left")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


TABLE_COLUMNS = (
    ("stride_hz", "stride (Hz)", 3),
    ("stride_hz_walk_to_run", "stride, walk→run", 2),
    ("hip_swing_deg", "hip swing (°)", 1),
    ("hip_swing_deg_walk_to_run", "hip swing, walk→run", 2),
    ("joint_speed_deg_per_frame", "joint speed (°/frame)", 2),
    ("foot_skate_cm_s", "foot skate (cm/s)", 1),
)


def markdown_table(tags: list[str], results: Path) -> str:
    """One Markdown table of the committed summaries of ``tags``: a row per base
    and ablation, each cell the mean ± sd over seeds of the per-seed medians."""
    head = ["model", "switched", *[c[1] for c in TABLE_COLUMNS], "class alone?"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    refs = None
    for tag in tags:
        d = json.loads((results / f"transition_ablation_{tag}.json").read_text())
        refs = refs or d["references"]
        st = d["settings"]
        ctl = ", control into g" if st["base_config"].get("control_to_emission") else ""
        model = f"`{tag}`: {st['base']}, {st['normalisation']}{ctl}"
        verdict = d["summary"]["class_alone_changes_the_gait"]
        for a in ABLATIONS:
            row = d["summary"][a]
            cells = [f"{row[k]['mean']:.{n}f} ± {row[k]['sd']:.{n}f}"
                     for k, _, n in TABLE_COLUMNS]
            said = ("yes" if verdict["verdict"] else "no") if a == "class" else ""
            lines.append(f"| {model if a == 'neither' else ''} | {a} | "
                         + " | ".join(cells) + f" | {said} |")
    for label in ("walk", "run"):
        cells = [f"{refs[label][k]:.{n}f}" if "walk_to_run" not in k
                 else ("0" if label == "walk" else "1") for k, _, n in TABLE_COLUMNS]
        lines.append(f"| recorded {label}s (training) | | " + " | ".join(cells)
                     + " | |")
    return "\n".join(lines)


def main() -> None:  # noqa: D103
    if sys.argv[1:2] == ["table"]:
        print(markdown_table(sys.argv[2:], ROOT / "benchmarks" / "results"))
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_model_arguments(ap)
    ap.add_argument("--tag", default="narx")
    ap.add_argument("--paths", type=int, default=25,
                    help="sample paths per seed window (4 training walks)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--gifs", action="store_true",
                    help="write seed 0's class/control/both GIFs")
    ap.add_argument("--results", default=str(ROOT / "benchmarks" / "results"),
                    help="folder of the JSON records (default: the committed ones)")
    ap.add_argument("--assets", default=str(ROOT / "docs" / "assets"),
                    help="folder of the plot and GIFs (default: the docs')")
    ap.add_argument("--allow-dirty", action="store_true",
                    help="write from a tree with uncommitted changes (scratch)")
    args = ap.parse_args()
    if len(args.seeds) < 1:
        raise SystemExit("--seeds needs at least one seed")
    rgp_zoo.enable_x64()
    from rgp_zoo.runtime import tune_allocator
    tune_allocator()  # program entry: keep freed buffers (docs/performance.md)
    results = Path(args.results)
    check_clean_output(results, allow_dirty=args.allow_dirty)
    base_config = base_config_from_args(args)
    settings = {k: getattr(args, k) for k in SETTINGS} | {"base_config": base_config}
    ds = load_dataset("cmu_walk_run", data_dir=args.data)
    refs = _references(ds)
    seed_dir = results / f"transition_ablation_{args.tag}"
    records = []
    for seed in args.seeds:
        f = seed_dir / f"seed{seed}.json"
        f_traces = seed_dir / f"seed{seed}_paths.npz"
        if (f.exists() and f_traces.exists()
                and json.loads(f.read_text()).get("settings") == settings):
            records.append(json.loads(f.read_text()))
            print(f"seed {seed}: reused {f}", flush=True)
            continue
        record, traces = run_seed(ds, args, base_config, seed, refs)
        record |= {"settings": settings, "commit": git_commit()}
        _write_traces(f_traces, traces)
        _write_json(f, record)
        records.append(record)
        print(f"seed {seed}: fit {record['fit_seconds']} s, written {f}", flush=True)
    with np.load(seed_dir / f"seed{args.seeds[0]}_paths.npz") as z:
        traces0 = {a: z[a] for a in ABLATIONS}
    summary = summarise_seeds(records)
    out = {
        "what": "walk -> run transition ablations of the mixed model (issue 24)",
        "settings": settings, "seeds": args.seeds, "references": refs,
        "summary": summary,
        "command": "python benchmarks/transition_ablation.py "
                   + " ".join(map(shlex.quote, sys.argv[1:])),
        "commit": git_commit(),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    _write_json(results / f"transition_ablation_{args.tag}.json", out)
    print(json.dumps(summary, indent=1))
    names = ds.train[0].y_names
    title = (f"mixed {args.base} ({args.normalisation} normalisation), "
             f"{len(records)} seeds x {4 * args.paths} paths; seeds and controls "
             "from training sequences only")
    assets = Path(args.assets)
    plot(assets / f"transition_ablation_{args.tag}.png", summary, refs, traces0, args,
         ds.frame_rate, names, title)
    if args.gifs:
        from rgp_zoo.viz.skeleton import animate_gif

        for a in GIF_ABLATIONS:
            animate_gif(assets / f"transition_ablation_{args.tag}_{a}.gif", ds.skeleton,
                        ds.skeleton.forward_kinematics(traces0[a]), fps=ds.frame_rate,
                        title=f"walk -> run, {a} switched ({args.base})",
                        notes=frame_phases(traces0[a].shape[0], args.switch,
                                           args.blend, SEED_LENGTH))


if __name__ == "__main__":
    main()
