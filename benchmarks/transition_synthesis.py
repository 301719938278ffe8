"""Walk → run transition synthesis with the mixed model (thesis Fig. 4.19).

Trains the mixed multi-motion model on ``cmu_walk_run`` (root-delta + class
controls; per-class normalisation, or ``--normalisation global`` as the thesis's
latent mixed model), seeds with the first 20 frames of a walking test sequence,
switches the class control to running at ``--switch`` over ``--blend`` frames, and
writes

* ``docs/assets/transition_<tag>_strip.png`` — real walking then real running (top)
  against the synthesised transition (bottom), each panel titled with its phase
  (seed / walk / blend / run);
* ``docs/assets/transition_<tag>.gif`` — the synthesised motion;
* ``benchmarks/results/transition_<tag>.json`` — the controllability measure.

One run switches the class *and* feeds the recorded running root motion (test
sequences included), so it cannot say which input moved the gait; the measured
answer is benchmarks/transition_ablation.py (each input switched alone, 3 seeds,
training data only), which reuses this script's training and options.

The base is GP-NARX (``--base gp_narx``) or the latent RGP (``--base latent_rgp``);
``--control-to-emission`` feeds the control (root delta + class) to the latent
model's observation layer g as well as to its latent layer, the fix the thesis
proposes for a class control that is too weak in the latent model.

**Controllability.** The stride frequency (peak of the hip-flexion periodogram,
``lfemur.rx`` + ``rfemur.rx``, 0.3–3 Hz) of the synthesised motion after the blend,
placed on the scale from real walking (0) to real running (1):
``c = (f_gen − f_walk) / (f_run − f_walk)``.

Usage::

    python benchmarks/transition_synthesis.py --data ../shared/data --tag narx \
        --base gp_narx --base-config '{"lag_y": 20, "lag_u": 20, "gp": {"num_inducing": 80}}'
    python benchmarks/transition_synthesis.py --tag latent --base latent_rgp \
        --normalisation global --steps 600 --lr 0.01
    python benchmarks/transition_synthesis.py --tag latent_obsctl --base latent_rgp \
        --control-to-emission --normalisation global --steps 600 --lr 0.01
"""

from __future__ import annotations

import argparse
import json
import os
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

import rgp_zoo
from rgp_zoo.bench.provenance import git_commit
from rgp_zoo.data.mocap.plausibility import HIP_FLEXION, hip_swing
from rgp_zoo.data.normalise import fit_normalisers, normalise_batch
from rgp_zoo.data.registry import load_dataset
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.models import get_architecture
from rgp_zoo.models.mixed import (
    Config,
    controllability,
    stride_frequency,
    synthesise_transition,
)

ROOT = Path(__file__).resolve().parents[1]

BASE_CONFIGS = {
    "gp_narx": {"lag_y": 20, "lag_u": 20, "gp": {"num_inducing": 80}},
    # the latent_v1 preset's configuration, which trains well on CMU walking
    # (analytic estimator, small initial noises), with D_h = 2 and M = 60; the
    # recognition kind is pinned so the result does not follow the default
    "latent_rgp": {
        "latent_dim": 2, "lag_h": 20, "lag_y": 20, "lag_u": 20,
        "subsequence_length": None,
        "transition": {"num_inducing": 60, "estimator": "analytic"},
        "emission": {"num_inducing": 60, "estimator": "analytic"},
        "recognition": {"kind": "gru", "hidden": [200, 200]},
        "encoder": {"hidden": [200, 200]},
        "init_noise_h": 1e-3, "init_noise_y": 1e-2,
    },
}
PHASE_COLOURS = {"seed": "0.4", "walk": "tab:green", "blend": "tab:orange",
                 "run": "tab:purple"}


def train_config(steps: int, lr: float | None) -> TrainConfig:
    """The staged schedule: 0.05 / 0.02 (noise frozen) / 0.01 over a fifth, a fifth
    and the rest of ``steps``; with ``lr``, half the steps at ``lr`` and half at
    ``lr / 4`` (the latent_v1 preset's schedule)."""
    s = steps
    if lr is None:
        stages = (
            Stage(steps=s // 5, learning_rate=0.05),
            Stage(steps=s // 5, learning_rate=0.02, freeze=("noise",)),
            Stage(steps=s - 2 * (s // 5), learning_rate=0.01),
        )
    else:
        stages = (Stage(steps=s // 2, learning_rate=lr),
                  Stage(steps=s - s // 2, learning_rate=lr / 4))
    return TrainConfig(stages=stages)


def base_config_from_args(args: argparse.Namespace) -> dict:
    """The base's config: ``--base-config`` JSON or :data:`BASE_CONFIGS`, with
    ``--control-to-emission`` applied (latent RGP only)."""
    if args.base not in BASE_CONFIGS and args.base_config is None:
        raise SystemExit(f"--base {args.base} needs --base-config")
    base_config = (json.loads(args.base_config) if args.base_config is not None
                   else dict(BASE_CONFIGS[args.base]))
    if args.control_to_emission:
        if args.base != "latent_rgp":
            raise SystemExit("--control-to-emission is an option of --base latent_rgp")
        base_config["control_to_emission"] = True
    return base_config


def fit_mixed(
    ds: Any, args: argparse.Namespace, base_config: dict, seed: int
) -> tuple[Any, dict[str, Any], float]:
    """Train the mixed model on the dataset's training sequences.

    Returns:
        ``(fitted model, class -> the normaliser of its training sequences, fit
        seconds)``.
    """
    norms_train = fit_normalisers(ds.train, args.normalisation, normalise_u=False)
    train = normalise_batch(ds.train, norms_train)
    by_class = {s.label: n for s, n in zip(ds.train, norms_train, strict=True)}
    cfg = Config(base=args.base, base_config=base_config, classes=("walk", "run"))
    t0 = time.perf_counter()
    fitted = fit_model(get_architecture("mixed"), train, cfg,
                       train_config(args.steps, args.lr), seed=seed)
    return fitted, by_class, time.perf_counter() - t0


def add_model_arguments(ap: argparse.ArgumentParser) -> None:
    """The options that say which mixed model is trained and how it is switched
    (shared with benchmarks/transition_ablation.py)."""
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--base", default="gp_narx")
    ap.add_argument("--base-config", default=None,
                    help="the base's config as JSON (default: BASE_CONFIGS[base])")
    ap.add_argument("--control-to-emission", action="store_true",
                    help="latent_rgp: the control enters the observation layer too")
    ap.add_argument("--normalisation", choices=("per_class", "global"),
                    default="per_class")
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--lr", type=float, default=None,
                    help="two stages, half the steps at LR and half at LR/4 "
                    "(the latent_v1 preset's schedule); default: the staged GP-NARX "
                    "schedule 0.05 / 0.02 (noise frozen) / 0.01")
    ap.add_argument("--switch", type=int, default=60)
    ap.add_argument("--blend", type=int, default=15)
    ap.add_argument("--horizon", type=int, default=200)


def frame_phases(T: int, switch: int, blend: int, seed_length: int = 20) -> list[str]:
    """Phase of each synthesised frame: the true seed, walk, blend, run."""
    out = []
    for t in range(T):
        if t < seed_length:
            out.append("seed")
        elif t < switch:
            out.append("walk")
        elif t < switch + blend:
            out.append("blend")
        else:
            out.append("run")
    return out


def _command(args: argparse.Namespace, defaults: argparse.Namespace) -> str:
    """The command line that reproduces this run (options that differ from
    their defaults, plus the tag and seed)."""
    parts = ["python benchmarks/transition_synthesis.py"]
    for k, v in vars(args).items():
        if k == "data" or (v == getattr(defaults, k) and k not in ("tag", "seed")):
            continue
        flag = "--" + k.replace("_", "-")
        if isinstance(v, bool):
            parts.append(flag)
        elif k == "base_config":
            parts.append(f"{flag} '{v}'")
        else:
            parts.append(f"{flag} {v}")
    return " ".join(parts)


def main() -> None:  # noqa: D103
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_model_arguments(ap)
    ap.add_argument("--tag", default="narx")
    ap.add_argument("--paths", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    defaults = ap.parse_args([])
    rgp_zoo.enable_x64()
    from rgp_zoo.runtime import tune_allocator
    tune_allocator()  # program entry: keep freed buffers (docs/performance.md)
    base_config = base_config_from_args(args)

    ds = load_dataset("cmu_walk_run", data_dir=args.data)
    load0 = os.getloadavg()[0]  # the machine is shared: context for fit_seconds
    fitted, by_class, fit_s = fit_mixed(ds, args, base_config, args.seed)
    load1 = os.getloadavg()[0]

    walk_test = [x for x in ds.test if x.label == "walk"]
    run_all = [x for x in (*ds.train, *ds.test) if x.label == "run"]
    T = 20 + args.horizon
    controls = np.concatenate([walk_test[0].u[: args.switch],
                               *[r.u for r in run_all]])[:T]
    if controls.shape[0] < T:
        raise SystemExit(f"not enough control frames for T={T}")
    t0 = time.perf_counter()
    pred, _ = synthesise_transition(
        fitted, by_class["walk"].transform(walk_test[0]), end_class="run",
        switch=args.switch, blend=args.blend, horizon=args.horizon,
        controls=controls, normalisers=by_class, num_paths=args.paths, seed=args.seed,
    )
    pred_s = time.perf_counter() - t0
    result = {
        "base": args.base, "base_config": base_config,
        "control_to_emission": bool(base_config.get("control_to_emission", False)),
        "normalisation": args.normalisation, "seed": args.seed,
        "steps": args.steps, "lr": args.lr, "fit_seconds": round(fit_s, 1),
        "compile_seconds": round(float(fitted.compile_seconds), 1),
        "load_average_1min_before_after_fit": [round(load0, 1), round(load1, 1)],
        "final_elbo_per_obs": round(float(fitted.final_elbo_per_obs), 4),
        "synthesis_seconds": round(pred_s, 2), "switch": args.switch,
        "blend": args.blend, "horizon": args.horizon, "paths": args.paths,
        **_gait_measures(pred.samples, walk_test, run_all, ds, args),
        "command": _command(args, defaults),
        "commit": git_commit(),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    out = ROOT / "benchmarks" / "results" / f"transition_{args.tag}.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    _write_assets(pred.samples[0], walk_test[0], run_all, ds, args,
                  result["control_to_emission"])


def _gait_measures(samples, walk_test, run_all, ds, args) -> dict:  # noqa: ANN001
    """Stride frequency, controllability and hip swing of the synthesised paths
    ``(S, T, D)`` after the blend, beside the recorded walks and runs."""
    names = ds.train[0].y_names
    hips = tuple(names.index(n) for n in HIP_FLEXION)
    rate = ds.frame_rate
    f_walk = float(np.mean([stride_frequency(x.y, rate, hips) for x in walk_test]))
    f_run = float(np.mean([stride_frequency(x.y, rate, hips) for x in run_all]))
    after = args.switch + args.blend
    f_gen_paths = [stride_frequency(p[after:], rate, hips) for p in samples]
    f_gen_before = [stride_frequency(p[20:args.switch], rate, hips) for p in samples]

    return {
        "stride_hz_real_walk": round(f_walk, 3), "stride_hz_real_run": round(f_run, 3),
        "stride_hz_generated_before_switch_median": round(float(np.median(f_gen_before)), 3),
        "stride_hz_generated_after_blend_median": round(float(np.median(f_gen_paths)), 3),
        "controllability_median": round(
            controllability(float(np.median(f_gen_paths)), f_walk, f_run), 3),
        # a stride frequency means little without a stride: the hip swing beside it
        "hip_flexion_sd_deg_real_walk": round(
            float(np.mean([hip_swing(x.y, names) for x in walk_test])), 2),
        "hip_flexion_sd_deg_real_run": round(
            float(np.mean([hip_swing(x.y, names) for x in run_all])), 2),
        "hip_flexion_sd_deg_generated_after_blend_median": round(
            float(np.median(hip_swing(samples[:, after:], names))), 2),
        "stride_hz_generated_after_blend_iqr": [
            round(float(q), 3) for q in np.percentile(f_gen_paths, [25, 75])],
    }


def _write_assets(path, seed_raw, run_all, ds, args, obs_control: bool) -> None:  # noqa: ANN001
    """The strip (real walk then real run above, the synthesised path ``(T, D)``
    below) and the GIF of the synthesised path, into ``docs/assets``."""
    from rgp_zoo.viz.skeleton import animate_gif, frame_strip

    skel, rate = ds.skeleton, ds.frame_rate
    T, after = path.shape[0], args.switch + args.blend
    real = np.concatenate([seed_raw.y[: args.switch], *[r.y for r in run_all]])[:T]
    assets = ROOT / "docs" / "assets"
    phases = frame_phases(T, args.switch, args.blend)
    real_phases = ["seed" if t < 20 else ("walk" if t < args.switch else "run")
                   for t in range(T)]
    # frames: seed, walk, every few frames across the blend, then the run
    frames = sorted({0, 19, 40, args.switch - 1, args.switch + args.blend // 3,
                     args.switch + 2 * args.blend // 3, after, after + 40, after + 90,
                     T - 1})
    ctl = " + obs-layer control" if obs_control else ""
    frame_strip(assets / f"transition_{args.tag}_strip.png", skel,
                skel.forward_kinematics(real), skel.forward_kinematics(path),
                frame_rate=rate, frames=[f for f in frames if 0 <= f < T],
                labels=(f"real: walk test seq. {seed_raw.name} to frame {args.switch}, "
                        "then the real running sequences (no blend)",
                        f"synthesised, {args.base}{ctl}: seeded with 20 real walk "
                        f"frames, class control walk to run blended over frames "
                        f"{args.switch}-{after - 1} (one sample path)"),
                notes=(real_phases, phases), note_colours=PHASE_COLOURS)
    animate_gif(assets / f"transition_{args.tag}.gif", skel, skel.forward_kinematics(path),
                fps=rate, title=f"walk -> run ({args.base}{ctl})", notes=phases)


if __name__ == "__main__":
    main()
