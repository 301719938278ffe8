"""The ``steps`` part: rgp_zoo's SVI step against the plain-JAX step."""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable

from perf.environment import load_average, set_precision
from perf.options import RunOptions
from perf.plain_step import make_plain_step, plain_loss, plain_params_from, plain_tx
from perf.problems import floor_flops, narx_config, step_grid, synthetic_windows
from perf.runner import run_worker
from perf.settings import N_WINDOWS, P_OUT
from perf.tables import step_table
from perf.timing import CompileCounter, time_calls


def work_steps(task: dict) -> list[dict]:
    """rgp_zoo's step vs the plain step for each config (one precision)."""
    import numpy as np

    set_precision(task["precision"])
    from rgp_zoo.models.gp_narx import GPNARX

    counter = CompileCounter()
    arch = GPNARX()
    dtype = np.float64 if task["precision"] == "f64" else np.float32
    return [_step_row(cfg, arch, dtype, task["reps"], counter)
            for cfg in task["configs"]]


def _step_row(cfg: dict, arch, dtype, reps: int, counter: CompileCounter) -> dict:  # noqa: ANN001
    """One configuration: its first step, then rgp_zoo's and the plain step timed
    interleaved (``reps`` each), and their ELBOs at identical parameters."""
    import jax
    import numpy as np

    from rgp_zoo.infer.config import TrainConfig
    from rgp_zoo.infer.svi_setup import prepare_svi

    d_in, m, b, est = cfg["d_in"], cfg["m"], cfg["b"], cfg["estimator"]
    X, Y = synthetic_windows(N_WINDOWS, d_in, P_OUT, dtype)
    config = narx_config(d_in, m, est, cfg["share_kernel"])
    tc = TrainConfig(batch_size=b)
    setup = prepare_svi(arch, {"X": X, "Y": Y}, config, tc, seed=0)
    idx, keys = _batches(b)
    mask = setup.freeze_mask()
    # the step donates its state: keep a copy of the initial parameters
    params0 = jax.tree.map(np.array, setup.constrain(setup.state))
    st = {"np": [setup.state, setup.opt_state], "i": 0}
    np_step = _rgp_zoo_step(setup, st, idx, keys, mask)

    c0 = counter.count
    t0 = time.perf_counter()
    np_step()
    first_np = time.perf_counter() - t0
    row = dict(cfg, n=N_WINDOWS, p=P_OUT)
    row["compiles_first_step"] = counter.count - c0
    fns = {"rgp_zoo": np_step}
    if cfg["share_kernel"]:
        plain_step = _plain_step(setup, st, params0, config, est, idx, keys)
        t0 = time.perf_counter()
        plain_step()
        row["compile_plain_s"] = time.perf_counter() - t0
        fns["plain"] = plain_step
        row["elbo_check"] = elbo_check(setup, params0, config, arch, X, Y, b, est)
    c1 = counter.count
    times = time_calls(fns, reps)
    row["recompiles_during_timing"] = counter.count - c1
    _add_times(row, times, first_np)
    row["load"] = load_average()
    print(
        f"  step {cfg}: {row['median_ms']:.1f} ms "
        f"(plain {row.get('plain_median_ms', float('nan')):.1f})",
        file=sys.stderr,
        flush=True,
    )
    return row


def _batches(b: int) -> tuple[list, object]:
    """The 8 minibatches (window indices) and keys the timed steps cycle through."""
    import jax
    import numpy as np

    rng = np.random.default_rng(1)
    idx = [rng.permutation(N_WINDOWS)[:b].astype(np.int32) for _ in range(8)]
    keys = np.asarray(jax.random.split(jax.random.PRNGKey(2), 8))
    return idx, keys


def _rgp_zoo_step(setup, st: dict, idx: list, keys, mask) -> Callable[[], None]:  # noqa: ANN001
    """rgp_zoo's step as a blocking call; it advances ``st`` (state, step count)."""

    def np_step():
        i = st["i"] = st["i"] + 1
        up, os_, loss = setup.step(
            st["np"][0],
            st["np"][1],
            keys[i % 8],
            setup.data,
            idx[i % 8],
            0.01,
            mask,
            setup.transforms,
        )
        loss.block_until_ready()
        st["np"] = [up, os_]

    return np_step


def _plain_step(setup, st: dict, params0: dict, config, est: str, idx: list, keys  # noqa: ANN001
                ) -> Callable[[], None]:
    """The plain step from the same parameters as a blocking call, on the batch
    and key of rgp_zoo's latest step (``st``)."""
    plain = make_plain_step(
        est, N_WINDOWS, config.min_noise, config.gp.jitter, plain_tx()
    )
    pp = plain_params_from(params0, config.min_noise)
    ps = {"p": [pp, plain_tx().init(pp)]}
    Xd, Yd = setup.data["X"], setup.data["Y"]

    def plain_step():
        i = st["i"]
        p, o, loss = plain(
            ps["p"][0], ps["p"][1], keys[i % 8], Xd, Yd, idx[i % 8], 0.01
        )
        loss.block_until_ready()
        ps["p"] = [p, o]

    return plain_step


def _add_times(row: dict, times: dict[str, list[float]], first_np: float) -> None:
    """The timing columns of ``row`` from the interleaved ``times`` (seconds) and
    the first step's ``first_np``; the FLOP floor of its configuration."""
    med = statistics.median(times["rgp_zoo"])
    row["median_ms"] = 1e3 * med
    row["best_ms"] = 1e3 * min(times["rgp_zoo"])
    row["compile_s"] = max(first_np - med, 0.0)
    row["floor_gflop"] = (
        floor_flops(row["d_in"], row["m"], row["b"], P_OUT, row["estimator"]) / 1e9
    )
    if "plain" in times:
        row["plain_median_ms"] = 1e3 * statistics.median(times["plain"])
        row["peer_ratio"] = statistics.median(
            a / p for a, p in zip(times["rgp_zoo"], times["plain"], strict=True)
        )


def elbo_check(setup, params, config, arch, X, Y, b, est) -> dict:  # noqa: ANN001
    """rgp_zoo's loss and the plain loss at identical parameters and inputs."""
    from functools import partial

    import jax
    import jax.numpy as jnp
    from numpyro import handlers

    # move the parameters off their initial values so that every term matters
    key = jax.random.PRNGKey(7)
    params = {k: jnp.asarray(v) for k, v in params.items()}
    params["f/q_loc"] = 0.3 * jax.random.normal(
        key, params["f/q_loc"].shape, params["f/q_loc"].dtype
    )
    L = params["f/q_scale_tril"]
    params["f/q_scale_tril"] = L + 0.01 * jnp.tril(
        jax.random.normal(key, L.shape, L.dtype), -1
    )
    batch = {"X": jnp.asarray(X[:b]), "Y": jnp.asarray(Y[:b])}
    eps = jax.random.normal(
        jax.random.PRNGKey(8), params["f/q_loc"].shape, params["f/q_loc"].dtype
    )
    u = params["f/q_loc"] + jnp.einsum("pmk,pk->pm", params["f/q_scale_tril"], eps)
    guide = handlers.substitute(arch.guide, data={"f/u": u})
    ours = setup.elbo.loss(
        jax.random.PRNGKey(0),
        params,
        arch.model,
        guide,
        batch,
        config=config,
        n_total=setup.n_total,
    )
    pp = plain_params_from(params, config.min_noise)
    theirs = partial(
        plain_loss,
        n_total=setup.n_total,
        estimator=est,
        min_noise=config.min_noise,
        jitter=config.gp.jitter,
    )(pp, eps, batch["X"], batch["Y"])
    ours, theirs = float(ours), float(theirs)
    return {
        "rgp_zoo": ours,
        "plain": theirs,
        "rel_diff": abs(ours - theirs) / abs(theirs),
    }


def measure_steps(report: dict, opts: RunOptions) -> None:
    """Run the step workers (one per precision) and print the step table.

    The table needs this run's ``ceiling`` in ``report``.
    """
    grid = step_grid(opts.mode)
    report["steps"] = []
    for prec in ("f64", "f32"):
        cfgs = [c for c in grid if c["precision"] == prec]
        task = {"precision": prec, "configs": cfgs, "reps": opts.reps}
        r = run_worker("steps", task, 600)
        if r["status"] != "ok":
            print(f"step worker {prec} {r['status']}: {r.get('stderr_tail', '')}")
            continue
        report["steps"] += r["result"]
    print(
        "\nSVI step (GP-NARX, N = 5000 windows, D_out = 62; load "
        f"{load_average()}; threads {report['threads']}):"
    )
    print(step_table(report["steps"], report["ceiling"]))
