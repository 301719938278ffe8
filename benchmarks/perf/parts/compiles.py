"""The ``compiles`` part: XLA compilations of ``fit_svi`` across fits."""

from __future__ import annotations

import time

from perf.environment import set_precision
from perf.options import RunOptions
from perf.problems import narx_config
from perf.runner import run_worker
from perf.timing import CompileCounter


def work_compiles(task: dict) -> dict:
    """Compilations of fit_svi across steps, epochs, stages, seeds and repeat fits."""
    import numpy as np

    set_precision("f64")
    from rgp_zoo.data.sequence import Sequence, SequenceBatch
    from rgp_zoo.infer import fit_model
    from rgp_zoo.infer.config import Stage, TrainConfig
    from rgp_zoo.infer.svi_setup import step_cache_info
    from rgp_zoo.models.gp_narx import GPNARX

    counter = CompileCounter()
    arch = GPNARX()
    rng = np.random.default_rng(0)

    def data(seed: int) -> SequenceBatch:
        r = np.random.default_rng(seed)
        return SequenceBatch(
            [
                Sequence(
                    y=np.sin(np.linspace(0, 40, 700))[:, None]
                    + 0.05 * r.standard_normal((700, 4)),
                    name=f"s{seed}",
                )
            ]
        )

    del rng
    config = narx_config(4 * 5, 20, "analytic")  # lag 5 x 4 outputs (small, fast)
    config = type(config)(lag_y=5, gp=config.gp)
    # 3 stages (one freezes the noise), 12 epochs of 4 steps
    tc = TrainConfig(
        stages=(
            Stage(steps=16, learning_rate=0.02),
            Stage(steps=16, learning_rate=0.01, freeze=("noise",)),
            Stage(steps=16, learning_rate=0.005),
        ),
        batch_size=160,
    )
    c0 = counter.count
    t0 = time.perf_counter()
    first = fit_model(arch, data(0), config, tc, seed=0)
    t_first = time.perf_counter() - t0
    first_fit = counter.count - c0
    c1 = counter.count
    t0 = time.perf_counter()
    fit_model(arch, data(0), config, tc, seed=1)
    fit_model(arch, data(5), config, tc, seed=2)  # other data values, same shapes
    t_again = (time.perf_counter() - t0) / 2
    refits = counter.count - c1
    return {
        "steps_per_fit": tc.total_steps,
        "epochs_per_fit": tc.total_steps // 4,
        "stages": len(tc.stages),
        "compiles_first_fit": first_fit,
        "compiles_two_more_fits": refits,
        "first_fit_s": t_first,
        "repeat_fit_s": t_again,
        "first_fit_compile_s": first.compile_seconds,
        "cache": step_cache_info(),
    }


def measure_compiles(report: dict, opts: RunOptions) -> None:
    """Run the compile-count worker into ``report`` and print its counts."""
    r = run_worker("compiles", {}, 300, opts.env)
    report["compiles"] = r.get("result", r)
    c = report["compiles"]
    if r["status"] == "ok":
        print(
            f"\ncompilations: first fit ({c['steps_per_fit']} steps, "
            f"{c['epochs_per_fit']} epochs, {c['stages']} stages) "
            f"{c['compiles_first_fit']}; two more fits (new seeds, new data "
            f"values, same shapes) {c['compiles_two_more_fits']}; fit time "
            f"{c['first_fit_s']:.2f} s first, {c['repeat_fit_s']:.2f} s again; "
            f"step cache {c['cache']}"
        )
