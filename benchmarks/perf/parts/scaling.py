"""The ``scaling`` part: ms per epoch against N and against M."""

from __future__ import annotations

import statistics
import sys

from perf.environment import load_average, set_precision
from perf.options import RunOptions
from perf.plots import plot_scaling
from perf.problems import narx_config, synthetic_windows
from perf.runner import run_worker
from perf.settings import N_WINDOWS, P_OUT
from perf.timing import timed


def work_scaling(task: dict) -> dict:
    """ms per epoch against N (fixed M) and against M (fixed N)."""
    import jax
    import numpy as np

    set_precision("f64")
    from rgp_zoo.infer.config import TrainConfig
    from rgp_zoo.infer.svi_setup import prepare_svi
    from rgp_zoo.models.gp_narx import GPNARX

    arch = GPNARX()
    d_in, b = 1240, 1024

    def epoch_ms(n: int, m: int, est: str, reps: int) -> dict:
        X, Y = synthetic_windows(n, d_in, P_OUT, np.float64)
        setup = prepare_svi(
            arch, {"X": X, "Y": Y}, narx_config(d_in, m, est), TrainConfig(batch_size=b)
        )
        rng = np.random.default_rng(0)
        mask = setup.freeze_mask()
        key = np.asarray(jax.random.PRNGKey(0))
        steps_per_epoch = max(n // b, 1)
        state = [setup.state, setup.opt_state]

        def epoch(steps: int) -> None:
            perm = rng.permutation(n)
            loss = None
            for s in range(steps):
                idx = perm[s * b : (s + 1) * b].astype(np.int32)
                state[0], state[1], loss = setup.step(
                    state[0],
                    state[1],
                    key,
                    setup.data,
                    idx,
                    0.01,
                    mask,
                    setup.transforms,
                )
            loss.block_until_ready()

        epoch(1)  # compile
        per_step = [timed(epoch, 1) for _ in range(reps)]
        med = statistics.median(per_step)
        # time whole epochs when short, else extrapolate the median step
        if steps_per_epoch <= 12:
            ep = statistics.median(timed(epoch, steps_per_epoch) for _ in range(3))
            measured = True
        else:
            ep = timed(epoch, steps_per_epoch)
            measured = True
        return {
            "n": n,
            "m": m,
            "estimator": est,
            "steps_per_epoch": steps_per_epoch,
            "step_ms": 1e3 * med,
            "epoch_ms": 1e3 * ep,
            "epoch_measured": measured,
        }

    out = {"vs_n": [], "vs_m": [], "d_in": d_in, "b": b, "load_start": load_average()}
    for n in task["ns"]:
        out["vs_n"].append(epoch_ms(n, 100, "analytic", 5))
        print(
            f"  scaling N={n}: {out['vs_n'][-1]['epoch_ms']:.0f} ms/epoch",
            file=sys.stderr,
            flush=True,
        )
    for est in ("analytic", "sampled_u"):
        for m in task["ms"]:
            out["vs_m"].append(epoch_ms(N_WINDOWS, m, est, 5))
            print(
                f"  scaling M={m} {est}: {out['vs_m'][-1]['epoch_ms']:.0f} ms/epoch",
                file=sys.stderr,
                flush=True,
            )
    out["load_end"] = load_average()
    return out


def measure_scaling(report: dict, opts: RunOptions) -> None:
    """Run the scaling worker into ``report``; unless ``--no-write``, plot and print."""
    task = {"ns": [1000, 3000, 10000, 30000, 100000], "ms": [25, 50, 100, 200, 400]}
    r = run_worker("scaling", task, 600, opts.env)
    report["scaling"] = r.get("result", r)
    if r["status"] == "ok" and not opts.no_write:
        report["plots"] = plot_scaling(report["scaling"])
        print(
            "\nscaling: "
            + ", ".join(
                f"N={x['n']}: {x['epoch_ms']:.0f} ms/epoch"
                for x in report["scaling"]["vs_n"]
            )
        )
        print(
            "         "
            + ", ".join(
                f"M={x['m']} {x['estimator']}: {x['epoch_ms']:.0f}"
                for x in report["scaling"]["vs_m"]
            )
        )
