"""Latent RGP (D_h = 1) on CMU walking against the thesis's latent "Variation One".

Protocol of the reference thesis (Table 4.1): each sequence normalised with its own
statistics (outputs and root-delta controls), the model seeded with the first 20
true frames of each test sequence, 100 free-simulated paths, and the MSE of the
mean path over *all* frames and channels, seed frames included.

Thesis latent V1 per test sequence (05–08): 0.337, 0.245, 0.308, 0.311.

    python benchmarks/cmu_walk_latent.py [--data-dir ../shared/data] [--steps 600]
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

THESIS_V1 = (0.337, 0.245, 0.308, 0.311)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", default="/work/shared/data")
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--lr", type=float, default=0.01)
    parser.add_argument("--num-inducing", type=int, default=50)
    parser.add_argument("--lag", type=int, default=20)
    parser.add_argument(
        "--kind", default=None, help="recognition kind (default: config's)"
    )
    parser.add_argument("--hidden", default="200,200")
    parser.add_argument(
        "--subsequence",
        type=int,
        default=0,
        help="subsequence length (0: whole sequences)",
    )
    parser.add_argument("--stride", type=int, default=0)
    parser.add_argument("--batch", type=int, default=0)
    parser.add_argument("--no-control", action="store_true")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)
    from rgp_zoo.runtime import tune_allocator
    tune_allocator()  # program entry: keep freed buffers (docs/performance.md)

    from rgp_zoo.data.normalise import fit_normalisers, normalise_batch
    from rgp_zoo.data.registry import load_dataset
    from rgp_zoo.gp.layer import SparseGPConfig
    from rgp_zoo.infer import fit_model
    from rgp_zoo.infer.config import Stage, TrainConfig
    from rgp_zoo.models import get_architecture
    from rgp_zoo.models.latent_rgp import Config
    from rgp_zoo.models.recognition import EncoderConfig, RecognitionConfig

    ds = load_dataset("cmu_walk", data_dir=args.data_dir)
    train = normalise_batch(ds.train, fit_normalisers(ds.train, "per_sequence"))
    test = normalise_batch(ds.test, fit_normalisers(ds.test, "per_sequence"))
    hidden = tuple(int(h) for h in args.hidden.split(",") if h)
    rec = {"hidden": hidden} | ({"kind": args.kind} if args.kind else {})
    gp = SparseGPConfig(num_inducing=args.num_inducing, estimator="analytic")
    lag_u = 0 if args.no_control else args.lag
    cfg = Config(
        latent_dim=1,
        lag_h=args.lag,
        lag_y=args.lag,
        lag_u=lag_u,
        subsequence_length=args.subsequence or None,
        subsequence_stride=args.stride or None,
        transition=gp,
        emission=gp,
        recognition=RecognitionConfig(**rec),
        encoder=EncoderConfig(hidden=hidden),
        init_noise_h=1e-3,
        init_noise_y=1e-2,
    )
    half = args.steps // 2
    train_config = TrainConfig(
        stages=(
            Stage(steps=half, learning_rate=args.lr),
            Stage(steps=args.steps - half, learning_rate=args.lr / 4),
        ),
        batch_size=args.batch or None,
    )
    arch = get_architecture("latent_rgp")
    t0 = time.perf_counter()
    fitted = fit_model(arch, train, cfg, train_config, seed=args.seed)
    fit_s = time.perf_counter() - t0
    print(f"# latent_rgp D_h=1 on cmu_walk: {args}")
    print(
        f"# fit {fit_s:.1f} s (compile {fitted.compile_seconds:.1f} s), final ELBO/obs "
        f"{fitted.final_elbo_per_obs:.3f}"
    )
    print("| sequence | MSE (thesis conv.) | thesis latent V1 |")
    print("|---|---|---|")
    mses = []
    for i, seq in enumerate(test):
        pred = fitted.predict(seq, seed_length=20, num_paths=100, seed=1 + i)
        mse = float(np.mean((pred.mean - seq.y) ** 2))  # all frames, seed included
        mses.append(mse)
        print(f"| {seq.name} | {mse:.3f} | {THESIS_V1[i]:.3f} |")
    print(f"| mean | {np.mean(mses):.3f} | {np.mean(THESIS_V1):.3f} |")


if __name__ == "__main__":
    main()
