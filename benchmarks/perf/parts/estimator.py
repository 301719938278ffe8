"""The ``estimator`` part: ``analytic`` against ``sampled_u`` on the thesis sine."""

from __future__ import annotations

from perf.environment import set_precision
from perf.options import RunOptions
from perf.runner import run_worker


def work_estimator(task: dict) -> dict:
    """Final ELBO/obs and sine MSE of both estimators (4 seeds)."""
    import numpy as np

    set_precision("f64")
    from rgp_zoo.data import toy
    from rgp_zoo.gp.layer import SparseGPConfig
    from rgp_zoo.infer import fit_model
    from rgp_zoo.infer.config import Stage, TrainConfig
    from rgp_zoo.models.gp_narx import GPNARX, Config

    arch = GPNARX()
    out = {}
    # sampled_u also at twice the steps: more than the step-time ratio at the
    # mocap size, so the comparison is at (better than) equal wall time for it
    for est, steps in (("analytic", 600), ("sampled_u", 600), ("sampled_u", 1200)):
        tc = TrainConfig(stages=(Stage(steps=steps, learning_rate=0.03),))
        rows = []
        for seed in range(task.get("seeds", 4)):
            train, test = toy.sine(0)
            cfg = Config(lag_y=20, gp=SparseGPConfig(num_inducing=20, estimator=est))
            f = fit_model(arch, train, cfg, tc, seed=seed)
            seq = test[0]
            pred = f.predict(seq, seed_length=20, num_paths=100, seed=1)
            rows.append(
                {
                    "seed": seed,
                    "elbo_per_obs": f.final_elbo_per_obs,
                    "mse": float(np.mean((pred.mean[20:] - seq.y[20:]) ** 2)),
                    "fit_s": f.fit_seconds,
                }
            )
        out[f"{est}, {steps} steps"] = rows
    return out


def measure_estimator(report: dict, opts: RunOptions) -> None:
    """Run the estimator worker (4 seeds) into ``report`` and print its scores."""
    r = run_worker("estimator", {"seeds": 4}, 400, opts.env)
    report["estimator"] = r.get("result", r)
    if r["status"] == "ok":
        print("\nestimator at equal steps (thesis sine, M=20, 600 Adam steps):")
        for est, rows in report["estimator"].items():
            print(
                f"  {est}: ELBO/obs "
                + ", ".join(f"{x['elbo_per_obs']:.2f}" for x in rows)
                + "; MSE "
                + ", ".join(f"{x['mse']:.4f}" for x in rows)
            )
