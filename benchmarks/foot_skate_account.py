"""Where generated foot skate comes from: a measured account (issue 24).

Fits a preset on a CMU dataset with the harness's own fit and honest free
simulation (``fit_preset`` and ``simulate_honest`` of :mod:`rgp_zoo.bench.forecasting`:
the units, seed window and horizon of the suites), then measures the foot skate
(cm/s over contact steps, ground at the 5th percentile of foot height, the
harness's rule) of each test sequence's frames after the seed window, as the
median over sample paths, for

1. ``paths`` — the paths as simulated (the suites' ``foot_skate_path_median``);
2. ``paths_smoothed`` — each path low-passed over time (centred moving average
   of ``--smooth`` frames): frame-to-frame noise removed, the gait kept;
3. ``paths_recorded_root`` — each path with the recorded root translation
   (``root.tx/ty/tz``) put back: the share of root drift and root jitter;
4. ``recorded_plus_path_noise`` — the recorded frames plus Gaussian noise of
   the paths' own high-frequency spread (per channel, the sd of path − its
   smoothed self): what that noise alone does to real motion;
5. ``recorded`` — the recorded frames;

and, to tell per-step noise from phase drift, the paths' first 15 frames alone
(``paths_first_15``: the gait still in phase with the seed), a twice as wide
smoothing (``paths_smoothed_x2``) and the recorded frames with half and a quarter
of that noise. ``path_noise_sd_deg_median`` is the median over angle channels of
the noise sd (degrees).

Writes ``benchmarks/results/foot_skate_account_<preset>_<dataset>.json`` and prints
a Markdown table. Usage::

    python benchmarks/foot_skate_account.py --preset narx_mocap --dataset cmu_walk
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

import rgp_zoo
from rgp_zoo.bench.forecasting import fit_preset, simulate_honest
from rgp_zoo.bench.presets import load_preset
from rgp_zoo.bench.provenance import check_clean_output, git_commit
from rgp_zoo.data.mocap.plausibility import angle_channels, path_foot_skates
from rgp_zoo.data.registry import load_dataset
from rgp_zoo.io import atomic_write_bytes
from rgp_zoo.models import get_architecture

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = ("paths", "paths_first_15", "paths_smoothed", "paths_smoothed_x2",
            "paths_recorded_root", "recorded_plus_path_noise",
            "recorded_plus_half_noise", "recorded_plus_quarter_noise", "recorded")
ROOT_TRANSLATION = ("root.tx", "root.ty", "root.tz")


def smooth(v: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average over axis -2 (time) of ``width`` frames; the ends
    average over the frames that exist. ``(…, T, D)`` in, same shape out."""
    if width <= 1:
        return v.copy()
    kernel = np.ones(width)
    pad = width // 2
    num = np.apply_along_axis(
        lambda x: np.convolve(x, kernel, "full")[pad: pad + x.size], -2, v)
    den = np.convolve(np.ones(v.shape[-2]), kernel, "full")[pad: pad + v.shape[-2]]
    return num / den[:, None]


def account(paths: np.ndarray, truth: np.ndarray, names: tuple[str, ...],
            skeleton: object, rate: float, width: int, seed: int) -> dict[str, float]:
    """The five skates of one sequence's frames after the seed (see module doc).

    Args:
        paths: ``(S, H, D)`` simulated frames after the seed, original units.
        truth: ``(H, D)`` the recorded frames there.
    """
    rng = np.random.default_rng(seed)
    smoothed = smooth(paths, width)
    root = [names.index(n) for n in ROOT_TRANSLATION]
    rooted = paths.copy()
    rooted[..., root] = truth[:, root]
    noise_sd = np.std(paths - smoothed, axis=(0, 1))
    white = rng.standard_normal(paths.shape)

    def noisy(f: float) -> np.ndarray:
        return path_foot_skates(truth[None] + f * noise_sd * white, skeleton, rate)

    per = {
        "paths": path_foot_skates(paths, skeleton, rate),
        "paths_first_15": path_foot_skates(paths[:, :15], skeleton, rate),
        "paths_smoothed": path_foot_skates(smoothed, skeleton, rate),
        "paths_smoothed_x2": path_foot_skates(smooth(paths, 2 * width - 1),
                                              skeleton, rate),
        "paths_recorded_root": path_foot_skates(rooted, skeleton, rate),
        "recorded_plus_path_noise": noisy(1.0),
        "recorded_plus_half_noise": noisy(0.5),
        "recorded_plus_quarter_noise": noisy(0.25),
        "recorded": path_foot_skates(truth[None], skeleton, rate),
    }
    out = {k: float(np.nanmedian(v)) for k, v in per.items()}
    out["path_noise_sd_deg_median"] = float(np.median(noise_sd[angle_channels(names)]))
    return out


def main() -> None:  # noqa: D103
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--preset", default="narx_mocap")
    ap.add_argument("--dataset", default="cmu_walk")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--paths", type=int, default=50)
    ap.add_argument("--horizon", type=int, default=100,
                    help="simulated frames after the seed (the ci suite's 100)")
    ap.add_argument("--smooth", type=int, default=5,
                    help="moving-average width, frames (5 = 0.17 s at 30 Hz)")
    ap.add_argument("--allow-dirty", action="store_true")
    args = ap.parse_args()
    rgp_zoo.enable_x64()
    out = ROOT / "benchmarks" / "results" / (
        f"foot_skate_account_{args.preset}_{args.dataset}.json")
    check_clean_output(out.parent, allow_dirty=args.allow_dirty)
    ds = load_dataset(args.dataset, data_dir=args.data)
    if ds.skeleton is None or not ds.frame_rate:
        raise SystemExit(f"{args.dataset} has no skeleton or frame rate: no foot skate")
    preset = load_preset(args.preset)
    arch = get_architecture(preset.architecture)
    fitted, *_ = fit_preset(arch, preset, ds.train, train_config=preset.train_config(),
                            seed=args.seed)
    sims = simulate_honest(arch, fitted, preset, ds.train, ds.test, seed=args.seed,
                           num_paths=args.paths, horizon=args.horizon)
    L = preset.protocol.seed_length
    names = tuple(ds.test[0].y_names)
    rows = {}
    for i, (seq, (paths, truth, _, _)) in enumerate(zip(ds.test, sims, strict=True)):
        rows[seq.name] = account(paths[:, L:], truth[L:], names, ds.skeleton,
                                 float(ds.frame_rate), args.smooth, args.seed + i)
    mean = {k: float(np.mean([r[k] for r in rows.values()]))
            for k in (*VARIANTS, "path_noise_sd_deg_median")}
    result = {
        "what": "foot skate of free simulations, decomposed (issue 24)",
        "preset": args.preset, "dataset": args.dataset, "seed": args.seed,
        "paths": args.paths, "horizon": args.horizon, "smooth_frames": args.smooth,
        "frame_rate": float(ds.frame_rate), "per_sequence": rows, "mean": mean,
        "command": "python benchmarks/foot_skate_account.py "
                   + " ".join(map(shlex.quote, sys.argv[1:])),
        "commit": git_commit(),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    atomic_write_bytes(out, (json.dumps(result, indent=2) + "\n").encode())
    print("| sequence | " + " | ".join(VARIANTS) + " |")
    print("|---|" + "---:|" * len(VARIANTS))
    for name, r in [*rows.items(), ("mean", mean)]:
        print(f"| {name} | " + " | ".join(f"{r[k]:.1f}" for k in VARIANTS) + " |")


if __name__ == "__main__":
    main()
