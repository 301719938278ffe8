"""The ``compile_profiles`` part: each step under every XLA compile profile."""

from __future__ import annotations

from perf.environment import set_precision
from perf.options import RunOptions
from perf.problems import narx_config, synthetic_windows
from perf.runner import failure_line, run_worker
from perf.settings import MOCAP, N_WINDOWS, P_OUT
from perf.tables import compile_profiles_table
from rgp_zoo.runtime import COMPILE_PROFILES

PROFILE_ROWS = (
    "gp_narx (B = 500 windows)",
    "latent_rgp 4.2a (gru)",
    "latent_rgp 4.2a (window)",
    "gp_ssm D_x=64",
)


PROFILE_ROUNDS, PROFILE_STEPS = 8, 15


def compiler_options(flags: tuple[str, ...]) -> dict:
    """``--name=value`` flags as ``Lowered.compile(compiler_options=...)``."""
    out = {}
    for flag in flags:
        name, value = flag.lstrip("-").split("=", 1)
        number = int(value) if value.isdigit() else value
        out[name] = {"true": True, "false": False}.get(value, number)
    return out


def work_compile_profiles(task: dict) -> dict:
    """Each configuration's step compiled under every :data:`COMPILE_PROFILES` entry.

    Runs with ``XLA_FLAGS`` empty, so a profile's options (passed to the AOT
    compile) are the only difference; one lowering per configuration, then per
    profile the XLA compile seconds and fused kernels, then interleaved rounds of
    steps from the same initial state (``x xla``: per-round median of the
    profile's ms/step over the ``xla`` profile's).
    """
    import dataclasses

    import jax
    import jax.numpy as jnp
    import numpy as np

    set_precision("f64")
    from perf_latent import (  # noqa: PLC0415
        D_U,
        D_Y,
        _data,
        _interleaved_ms,
        lowered_step,
        prepared,
        timed_compile,
    )

    from rgp_zoo.infer.config import TrainConfig
    from rgp_zoo.infer.svi_setup import prepare_svi
    from rgp_zoo.models import get_architecture

    X, Y = synthetic_windows(N_WINDOWS, MOCAP[0], P_OUT, np.float64)
    setups = {"gp_narx mocap (B = 1024)": prepare_svi(
        get_architecture("gp_narx"), {"X": X, "Y": Y},
        narx_config(MOCAP[0], MOCAP[1], "analytic"), TrainConfig(batch_size=MOCAP[2]),
        seed=0)}
    train = _data(4, 300, D_Y, D_U)
    setups.update({label: prepared(label, train) for label in PROFILE_ROWS})
    rows = []
    for label, s in setups.items():
        lowered = lowered_step(s)
        init = jax.tree.map(np.asarray, (s.state, s.opt_state))
        runs, res = {}, {}
        for profile, flags in COMPILE_PROFILES.items():
            step, res[profile] = timed_compile(lowered, compiler_options(flags))
            res[profile].pop("loops")
            up, opt = jax.tree.map(jnp.asarray, init)  # each run donates its own copy
            runs[profile] = dataclasses.replace(s, step=step, state=up, opt_state=opt)
        ms, losses = _interleaved_ms(runs, PROFILE_ROUNDS, PROFILE_STEPS)
        ref = np.asarray(ms["xla"])
        for profile, r in res.items():
            r["loss"] = losses[profile]
            r["ms_step"] = float(np.median(ms[profile]))
            r["x_xla"] = float(np.median(np.asarray(ms[profile]) / ref))
        rows.append({"label": label, "profiles": res})
        del runs
    return {"rows": rows, "profiles": {k: list(v) for k, v in COMPILE_PROFILES.items()}}


def measure_compile_profiles(report: dict, opts: RunOptions) -> None:
    """Run the compile-profiles worker into ``report`` and print its table."""
    # the profiles' options are passed to each compile: XLA_FLAGS must not add to them
    r = run_worker("compile_profiles", {}, 900, dict(opts.env, XLA_FLAGS=""))
    report["compile_profiles"] = r.get("result", r)
    if r["status"] == "ok":
        print("\ncompile profiles (XLA compile and step, same process), float64:\n"
              + compile_profiles_table(report["compile_profiles"]))
    else:
        print(failure_line("compile_profiles", r))
