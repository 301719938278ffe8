"""Thesis Table 4.1, fully observed rows: skeleton GP-NARX V1–V3 on CMU walking.

Protocol of the reference thesis (Wang 2018), reconstructed from its notebooks:
per-sequence normalisation ``(x − mean)/(std + 1e-5)`` of every train and test
sequence (the root-delta control ``u`` already comes from the per-sequence
normalised root, eq. 4.2, and is not normalised again), 20 output and control lags,
M = 100 inducing points, full-batch staged learning rates (thesis: 500 steps at 0.2,
500 at 0.1 with the noise frozen, 1500 at 0.05), 20 true seed frames, 100
free-simulation paths, and the MSE of the path mean over *all* frames × 62 channels,
seed frames included, in normalised units.

Two departures, both options: the schedule is shortened by ``--scale`` (default
0.2: 100/100/300 steps) so the three variants fit in minutes on 2 shared CPU cores,
and the learning rates are the thesis's × ``--lr-factor`` (default 0.1: 0.02/0.01/
0.005). At the thesis's own rates Adam drives the coupled variants (V2, V3) into the
all-noise optimum within the first stage — kernel variance → 0, noise → 1, the
forecast the normalised mean (MSE ≈ 0.70) — while V1 trains either way. Usage::

    python benchmarks/thesis_narx.py [--scale 0.2] [--lr-factor 0.1] [--json out.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import jax
import numpy as np

THESIS = {
    "V1": (0.458, 0.432, 0.405, 0.443),
    "V2": (0.366, 0.274, 0.280, 0.357),
    "V3": (0.408, 0.269, 0.298, 0.357),
}
COUPLING = {"V1": "independent", "V2": "parent", "V3": "parent_and_root"}
THESIS_STAGES = ((500, 0.2, ()), (500, 0.1, ("noise",)), (1500, 0.05, ()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", default="../shared/data")
    parser.add_argument(
        "--scale",
        type=float,
        default=0.2,
        help="fraction of the thesis's 500/500/1500 steps",
    )
    parser.add_argument(
        "--lr-factor",
        type=float,
        default=0.1,
        help="multiply the thesis's learning rates (0.2/0.1/0.05); at 1 the V2/V3 "
        "GPs collapse to pure noise in the first stage",
    )
    parser.add_argument("--inducing", type=int, default=100)
    parser.add_argument("--paths", type=int, default=100)
    parser.add_argument("--variants", default="V1,V2,V3")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()

    jax.config.update("jax_enable_x64", True)  # program entry (STYLE §3)
    from rgp_zoo.runtime import tune_allocator
    tune_allocator()  # program entry: keep freed buffers (docs/performance.md)
    from rgp_zoo.data.normalise import fit_normalisers, normalise_batch
    from rgp_zoo.data.registry import load_dataset
    from rgp_zoo.infer import fit_model
    from rgp_zoo.infer.config import Stage, TrainConfig
    from rgp_zoo.metrics.point import mse
    from rgp_zoo.models import get_architecture
    from rgp_zoo.models.narx_skeleton import DEFAULT_GP

    ds = load_dataset("cmu_walk", data_dir=args.data_dir)

    def per_sequence(batch):  # noqa: ANN001, ANN202
        return normalise_batch(
            batch, fit_normalisers(batch, "per_sequence", normalise_u=False)
        )

    train, test = per_sequence(ds.train), per_sequence(ds.test)
    stages = tuple(
        Stage(
            steps=max(1, round(n * args.scale)),
            learning_rate=lr * args.lr_factor,
            freeze=fr,
        )
        for n, lr, fr in THESIS_STAGES
    )
    tc = TrainConfig(stages=stages)
    arch = get_architecture("gp_narx_skeleton")
    gp = dataclasses.replace(DEFAULT_GP, num_inducing=args.inducing)
    print(
        f"cmu_walk: train {train.lengths.tolist()}, test {test.lengths.tolist()} "
        "frames; "
        f"M={args.inducing}, lags 20, stages "
        f"{[(s.steps, s.learning_rate, s.freeze) for s in stages]}, "
        f"{args.paths} paths, seed 20 frames",
        flush=True,
    )

    zero = [mse(np.concatenate([s.y[:20], np.zeros_like(s.y[20:])]), s.y) for s in test]
    rows: dict[str, dict] = {}
    for name in args.variants.split(","):
        cfg = arch.Config(
            lag_y=20, lag_u=0 if name == "V1" else 20, coupling=COUPLING[name], gp=gp
        )
        t0 = time.perf_counter()
        fitted = fit_model(arch, train, cfg, tc, seed=args.seed)
        t_fit = time.perf_counter() - t0
        scores = []
        for i, seq in enumerate(test):
            pred = fitted.predict(seq, seed_length=20, num_paths=args.paths, seed=i)
            scores.append(mse(pred.mean, seq.y))
        wall = time.perf_counter() - t0
        rows[name] = {
            "mse": scores,
            "thesis": list(THESIS[name]),
            "fit_seconds": t_fit,
            "compile_seconds": fitted.compile_seconds,
            "wall_seconds": wall,
            "final_elbo_per_obs": fitted.final_elbo_per_obs,
        }
        print(
            f"{name}: fit {t_fit:.0f} s (first step {fitted.compile_seconds:.1f} s), "
            f"predict {wall - t_fit:.0f} s, ELBO/obs {fitted.final_elbo_per_obs:.3f}, "
            f"MSE {' '.join(f'{m:.3f}' for m in scores)}",
            flush=True,
        )

    print(
        "\nMSE per test sequence (walk 05-08), normalised units, seed frames "
        "included; thesis values in brackets"
    )
    print(
        f"{'variant':8s}"
        + "".join(f"{'seq ' + str(i + 1):>16s}" for i in range(4))
        + f"{'mean':>16s}{'wall':>8s}"
    )
    for name, r in rows.items():
        cells = "".join(
            f"{m:8.3f} ({t:.3f})" for m, t in zip(r["mse"], r["thesis"], strict=True)
        )
        print(
            f"{name:8s}{cells}{np.mean(r['mse']):8.3f} ({np.mean(r['thesis']):.3f})"
            f"{r['wall_seconds']:7.0f}s"
        )
    print(
        f"{'zero':8s}"
        + "".join(f"{z:8.3f}        " for z in zero)
        + "   (normalised mean after the seed; issue 7: 0.700 0.708 0.683 0.694)"
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {
                    "protocol": "thesis",
                    "scale": args.scale,
                    "lr_factor": args.lr_factor,
                    "stages": [
                        [st.steps, st.learning_rate, list(st.freeze)] for st in stages
                    ],
                    "seed": args.seed,
                    "num_inducing": args.inducing,
                    "paths": args.paths,
                    "variants": rows,
                    "zero": zero,
                },
                fh,
                indent=2,
            )


if __name__ == "__main__":
    main()
