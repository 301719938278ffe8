"""The ``rollout`` part: ``GPNARX.predict`` time and its compilations."""

from __future__ import annotations

import statistics
import time

from perf.environment import load_average, set_precision
from perf.options import RunOptions
from perf.problems import narx_config, synthetic_windows
from perf.runner import run_worker
from perf.settings import P_OUT
from perf.timing import CompileCounter, timed


def work_rollout(task: dict) -> dict:
    """``GPNARX.predict`` time and compile counts across seeds and horizons."""
    import jax
    import numpy as np

    set_precision("f64")
    from rgp_zoo.data.sequence import Sequence
    from rgp_zoo.infer.config import TrainConfig
    from rgp_zoo.infer.svi_setup import prepare_svi
    from rgp_zoo.models.base import FittedModel
    from rgp_zoo.models.gp_narx import GPNARX

    counter = CompileCounter()
    S, H, D, L, M = 100, 300, P_OUT, 20, 100
    arch = GPNARX()
    X, Y = synthetic_windows(2000, L * D, D, np.float64)
    config = narx_config(L * D, M, "analytic")
    setup = prepare_svi(arch, {"X": X, "Y": Y}, config, TrainConfig(batch_size=256))
    params = {k: np.asarray(v) for k, v in setup.constrain(setup.state).items()}
    rng = np.random.default_rng(0)
    params["f/q_loc"] = 0.3 * rng.standard_normal(params["f/q_loc"].shape)
    fitted = FittedModel(architecture="gp_narx", config=config, params=params)
    seq = Sequence(
        y=0.5 * np.sin(np.linspace(0, 30, 20 + H))[:, None] * np.ones((1, D))
        + 0.01 * rng.standard_normal((20 + H, D)),
        name="rollout",
    )

    def run(seed: int, horizon: int = H) -> None:
        arch.predict(
            fitted, seq, seed_length=20, horizon=horizon, num_paths=S, seed=seed
        )

    c0 = counter.count
    t0 = time.perf_counter()
    run(0)
    first = time.perf_counter() - t0
    compiles_first = counter.count - c0
    c1 = counter.count
    ts = [timed(run, s) for s in range(1, 6)]
    seeds_recompiles = counter.count - c1
    c2 = counter.count
    timed(run, 9, 150)
    horizon_compiles = counter.count - c2
    c3 = counter.count
    timed(run, 10, 150)
    timed(run, 11, 300)
    repeat_recompiles = counter.count - c3
    med = statistics.median(ts)
    jax.clear_caches()
    return {
        "paths": S,
        "horizon": H,
        "d": D,
        "lags": L,
        "m": M,
        "median_s": med,
        "best_s": min(ts),
        "first_call_s": first,
        "compile_s": max(first - med, 0.0),
        "compiles_first_call": compiles_first,
        "recompiles_new_seeds": seeds_recompiles,
        "compiles_new_horizon": horizon_compiles,
        "recompiles_repeated_horizons": repeat_recompiles,
        "load": load_average(),
    }


def measure_rollout(report: dict, opts: RunOptions) -> None:
    """Run the rollout worker into ``report`` and print its times and compiles."""
    r = run_worker("rollout", {}, 300, opts.env)
    report["rollout"] = r.get("result", r)
    ro = report["rollout"]
    if r["status"] == "ok":
        print(
            f"\nrollout S={ro['paths']} T={ro['horizon']} D={ro['d']} "
            f"L={ro['lags']} M={ro['m']}: median {ro['median_s']:.3f} s after "
            "compile (best "
            f"{ro['best_s']:.3f}), compile {ro['compile_s']:.2f} s; compilations: "
            f"first call {ro['compiles_first_call']}, new seeds "
            f"{ro['recompiles_new_seeds']}, a new horizon "
            f"{ro['compiles_new_horizon']}, repeated horizons "
            f"{ro['recompiles_repeated_horizons']}"
        )
