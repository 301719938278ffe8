"""Which recognition network should the latent RGP use by default? (measurement)

Fits the latent RGP with each recognition kind (``control`` = the thesis's MLP on
``[h̄_{t−1}, ū_t]``, ``window`` = MLP also reading ``y_t … y_{t+W−1}``, ``gru`` =
a backward GRU over the subsequence) on the thesis sine and the toy control
system, and prints the final ELBO per observation and the free-simulation MSE
(mean of 100 paths, seed 20 frames excluded, averaged over the test sequences).

    python benchmarks/recognition_choice.py [--seeds 2] [--steps 800]
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--steps", type=int, default=800)
    parser.add_argument("--kinds", default="control,window,gru")
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)
    from rgp_zoo.runtime import tune_allocator
    tune_allocator()  # program entry: keep freed buffers (docs/performance.md)

    from rgp_zoo.data import toy
    from rgp_zoo.gp.layer import SparseGPConfig
    from rgp_zoo.infer import fit_model
    from rgp_zoo.infer.config import Stage, TrainConfig
    from rgp_zoo.models import get_architecture
    from rgp_zoo.models.latent_rgp import Config
    from rgp_zoo.models.recognition import EncoderConfig, RecognitionConfig

    arch = get_architecture("latent_rgp")
    half = args.steps // 2
    train_config = TrainConfig(
        stages=(
            Stage(steps=half, learning_rate=0.02),
            Stage(steps=args.steps - half, learning_rate=0.005),
        ),
        batch_size=16,
    )
    gp = SparseGPConfig(num_inducing=15, estimator="analytic")
    small = {"hidden": (32, 32)}
    setups = {
        # Fig. 4.2a and 4.2b on the sine; 4.2a with a control on the toy system
        "sine 4.2a": (toy.sine, dict(lag_h=10, lag_y=10, lag_u=0)),
        "sine 4.2b": (toy.sine, dict(lag_h=10, lag_u=0, observation_history=False)),
        "toy_control 4.2a": (
            toy.toy_control,
            dict(latent_dim=2, lag_h=5, lag_y=5, lag_u=5),
        ),
    }
    print(
        f"{'data':<18} {'kind':<8} {'ELBO/obs':>10} {'MSE':>10} {'fit s':>7}  "
        f"(mean over {args.seeds} seeds; per seed MSE)"
    )
    for label, (make, kw) in setups.items():
        train, test = make(0)
        for kind in args.kinds.split(","):
            cfg = Config(
                subsequence_length=20,
                subsequence_stride=1,
                transition=gp,
                emission=gp,
                init_noise_h=1e-3,
                init_noise_y=1e-3,
                recognition=RecognitionConfig(kind=kind, **small),
                encoder=EncoderConfig(**small),
                **kw,
            )
            elbos, mses, secs = [], [], []
            for seed in range(args.seeds):
                t0 = time.perf_counter()
                fitted = fit_model(arch, train, cfg, train_config, seed=seed)
                secs.append(time.perf_counter() - t0)
                elbos.append(fitted.final_elbo_per_obs)
                per_seq = []
                for i, seq in enumerate(test):
                    pred = fitted.predict(
                        seq, seed_length=20, num_paths=100, seed=1 + i
                    )
                    per_seq.append(np.mean((pred.mean[20:] - seq.y[20:]) ** 2))
                mses.append(float(np.mean(per_seq)))
            print(
                f"{label:<18} {kind:<8} {np.mean(elbos):>10.3f} {np.mean(mses):>10.4f} "
                f"{np.mean(secs):>7.1f}  {[round(m, 4) for m in mses]}",
                flush=True,
            )


if __name__ == "__main__":
    main()
