"""Performance of the GP-NARX SVI step, its rollout and its scaling (issues 2 and 6).

Run from the repository root::

    python benchmarks/perf_svi.py            # the standard tables (~6 min on 2 cores)
    python benchmarks/perf_svi.py --quick    # the mocap-size rows only (~2 min)
    python benchmarks/perf_svi.py --full     # the whole D_in x M x B x dtype grid

It prints one table per part and writes ``benchmarks/results/perf_svi.json`` (the
raw numbers), ``docs/performance.md`` (generated from that file: never edit it by
hand) and, unless ``--quick``, the scaling plots ``docs/assets/perf_scaling_N.png``
and ``docs/assets/perf_scaling_M.png``.

What is measured (all on CPU, medians of repeats; the machines are shared, so every
table records the load average and the thread settings, and every comparison is a
ratio measured in the same process, steps interleaved):

* **step** - one SVI step of rgp_zoo's NumPyro GP-NARX (``prepare_svi``: the exact
  step ``fit_svi`` runs: minibatch gather, ELBO, gradient, clipping, Adam) next to
  :func:`plain_loss`, a hand-written plain-JAX SVGP step of the same estimator,
  parameterisation and optimiser (the expert's baseline; "peer ratio" = rgp_zoo /
  plain, paired per repeat). GFLOP/s is :func:`floor_flops` / median time; "x ceil"
  is that rate over the measured matmul rate of the same precision.
* **allocator** - the mocap-size steps with glibc's default heap settings against
  :func:`rgp_zoo.tune_allocator` (freed buffers stay mapped), each in its own
  subprocess, alternated twice (the other tables run tuned unless
  ``--allocator default``).
* **ceiling** - GEMM GFLOP/s of this machine at the step's dominant shape.
* **rollout** - ``GPNARX.predict`` for S = 100 paths x 300 steps, D = 62, L = 20,
  M = 100, after compile.
* **compiles** - XLA compilations counted with ``jax.monitoring`` across steps,
  epochs, seeds, repeated fits and rollouts of the same shapes.
* **per-output kernels** - the step with one ARD kernel per output (vmap of 62
  Choleskys), which deadlocked jaxlib 0.10.2 on default threading (issue 2): each
  run is a subprocess with a wall-clock limit, under both OpenBLAS settings.
* **estimator** - ``analytic`` vs ``sampled_u`` at equal steps on the thesis sine.
* **scaling** - ms per epoch against N and against M.
* **latent** - ms per SVI step and compile time of the latent RGP (D_h = 2) and
  GP-SSM at thesis sizes next to GP-NARX at equal M and batch
  (``benchmarks/perf_latent.py``).
* **compile_profiles** - each step compiled under every
  :data:`rgp_zoo.runtime.COMPILE_PROFILES` entry in one process (XLA compile
  seconds, fused kernels, ms per step interleaved, ratio to XLA's defaults); the
  other parts run under ``--compile-profile`` (default ``balanced``, the CLI's).
* **compile_cache** - the first step (trace + compile) of GP-NARX, latent RGP and
  GP-SSM fits in two fresh processes sharing an empty persistent compile cache
  (:func:`rgp_zoo.enable_compilation_cache`): the first fills it, the second loads.
* **peer** - GPJax's SVGP on the same problems when ``gpjax`` is importable
  (``pip install .[peer]``), with an ELBO agreement check at identical parameters.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from functools import partial
from pathlib import Path

from rgp_zoo.runtime import COMPILE_PROFILES

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "perf_svi.json"
DOC = ROOT / "docs" / "performance.md"
ASSETS = ROOT / "docs" / "assets"
P_OUT = 62  # D_out: mocap channels
# jaxlib 0.10.2 hangs in the reverse pass of batched (per-output) Cholesky and
# triangular solves when XLA's concurrency-optimised scheduler runs the LAPACK
# calls side by side; this flag (set before the backend starts) avoids it
SCHEDULER_FIX = "--xla_cpu_enable_concurrency_optimized_scheduler=false"
PER_OUTPUT_LIMIT_S = 75
PARTS = (
    "ceiling",
    "steps",
    "allocator",
    "per_output",
    "rollout",
    "compiles",
    "estimator",
    "scaling",
    "precision",
    "latent",
    "compile_anatomy",
    "compile_profiles",
    "compile_cache",
    "skeleton",
    "peer",
)
N_WINDOWS = 5000

# ----------------------------------------------------------------------------- grids


def _cfg(d_in, m, b, precision, estimator="analytic", share_kernel=True):
    return {
        "d_in": d_in,
        "m": m,
        "b": b,
        "precision": precision,
        "estimator": estimator,
        "share_kernel": share_kernel,
    }


MOCAP = (1240, 100, 1024)


def step_grid(mode: str) -> list[dict]:
    """The step configurations of a run mode (``quick``, ``standard``, ``full``)."""
    out = []
    if mode == "full":
        for prec in ("f64", "f32"):
            for d_in in (62, 310, 1240):
                for m in (50, 100, 200):
                    for b in (256, 1024):
                        out.append(_cfg(d_in, m, b, prec))
    elif mode == "standard":
        for prec in ("f64", "f32"):
            for d_in in (62, 310, 1240):
                out.append(_cfg(d_in, 100, 1024, prec))
        out += [
            _cfg(1240, 50, 1024, "f64"),
            _cfg(1240, 200, 1024, "f64"),
            _cfg(1240, 100, 256, "f64"),
        ]
    else:
        out += [_cfg(*MOCAP, "f64"), _cfg(*MOCAP, "f32")]
    # the other estimator at the mocap size, for the default's justification
    out += [_cfg(*MOCAP, "f64", "sampled_u"), _cfg(*MOCAP, "f32", "sampled_u")]
    return out


# ----------------------------------------------------------------------- FLOP model


def floor_flops(
    d_in: int, m: int, b: int, p: int = P_OUT, estimator: str = "analytic"
) -> float:
    """Dense FLOPs one step cannot avoid (forward + reverse), shared kernel and Z.

    GEMMs count ``2mnk``. ``K_zx``: the cross product ``2BMD`` forward and one more
    ``2BMD`` for the cotangent of the (scaled) inducing inputs; ``K_zz`` the same at
    ``M x M``; ``A = L_z^{-1} K_zx`` ``M^2 B`` forward and ``3 M^2 B`` reverse;
    Cholesky ``M^3/3`` and ``M^3`` reverse; the mean ``2PMB`` and ``4PMB`` reverse.
    ``analytic`` adds ``G = A A^T`` (``2M^2 B``, ``2M^2 B`` reverse) and
    ``sum_p tr(F_p^T G F_p)`` (``2PM^3``, ``2PM^3`` reverse for ``dG``; ``dF``
    reuses ``G F``). ``sampled_u`` adds only ``O(PM^2)``. Elementwise work (exp,
    softplus, Adam) is memory-bound and not counted.
    """
    f = 4.0 * b * m * d_in + 4.0 * m * m * d_in + 4.0 * m * m * b
    f += 4.0 / 3.0 * m**3 + 6.0 * p * m * b
    if estimator == "analytic":
        f += 4.0 * m * m * b + 4.0 * p * m**3
    else:
        f += 4.0 * p * m * m
    return f


# ----------------------------------------------------------------- environment


def thread_settings() -> dict[str, str]:
    """Thread and allocator environment of this process (recorded with every table)."""
    from rgp_zoo.runtime import TUNED_MALLOC_ENV

    keys = (
        "XLA_FLAGS",
        "OPENBLAS_NUM_THREADS",
        "OMP_NUM_THREADS",
        "MKL_NUM_THREADS",
        "JAX_PLATFORMS",
        "JAX_ENABLE_X64",
        *TUNED_MALLOC_ENV,
    )
    out = {k: os.environ.get(k, "(unset)") for k in keys}
    try:
        out["affinity"] = str(len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        out["affinity"] = "n/a"
    return out


def machine() -> dict[str, object]:
    """CPU, cores, memory, OS and package versions."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = "unknown"
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = f"{int(line.split()[1]) / 2**20:.1f} GiB"
    except OSError:
        pass
    from importlib import metadata

    versions = {}
    for name in ("jax", "jaxlib", "numpyro", "optax", "numpy", "scipy", "gpjax"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "memory": mem,
        "os": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "versions": versions,
    }


def load_average() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


class CompileCounter:
    """Counts XLA backend compilations (``jax.monitoring`` events) in this process."""

    EVENT = "/jax/core/compile/backend_compile_duration"

    def __init__(self) -> None:
        import jax.monitoring

        self.count = 0
        jax.monitoring.register_event_duration_secs_listener(self._on_event)

    def _on_event(self, event: str, duration: float, **_: object) -> None:
        if event == self.EVENT:
            self.count += 1


# ---------------------------------------------------------------- the plain step


def plain_loss(p, eps, Xb, Yb, *, n_total, estimator, min_noise, jitter):  # noqa: ANN001, ANN201
    """Negative ELBO of a P-output SVGP, written out in plain JAX (the baseline).

    Shared ARD-RBF kernel and Z, whitened q(v_p) = N(m_p, L_p L_p^T), Gaussian
    noise per output; the same estimator, parameterisation (exp for positives,
    softplus diagonal for L) and minibatch scaling as rgp_zoo's GP-NARX. ``eps``
    ``(P, M)`` is the standard-normal draw of ``sampled_u`` (unused by ``analytic``).
    """
    import jax
    import jax.numpy as jnp

    ls = jnp.exp(p["log_ls"])
    var = jnp.exp(p["log_var"])
    noise = jnp.exp(p["log_noise"]) + min_noise
    Z, m, raw = p["Z"], p["q_loc"], p["q_tril_raw"]
    M, B = Z.shape[0], Xb.shape[0]
    w = 1.0 / (ls * ls)
    zw = Z * w  # scale the small operand only: the gradient needs G @ X, not X / ls

    def sqdist(Xa):  # (M, n)
        d2 = (
            jnp.sum(Z * zw, -1)[:, None]
            + jnp.sum(Xa * Xa * w, -1)[None, :]
            - 2.0 * zw @ Xa.T
        )
        return jnp.maximum(d2, 0.0)

    Kzz = var * jnp.exp(-0.5 * sqdist(Z))
    Kzz = Kzz + jitter * var * jnp.eye(M, dtype=Kzz.dtype)
    Lz = jnp.linalg.cholesky(Kzz)
    A = jax.scipy.linalg.solve_triangular(
        Lz, var * jnp.exp(-0.5 * sqdist(Xb)), lower=True
    )  # (M, B)
    diag = jnp.diagonal(raw, axis1=-2, axis2=-1)
    L = jnp.tril(raw, -1) + jax.nn.softplus(diag)[..., None] * jnp.eye(
        M, dtype=raw.dtype
    )
    base = B * var - jnp.sum(A * A)  # sum_n (k_xx - a_n^T a_n)
    if estimator == "analytic":
        mean = m @ A
        GL = jnp.einsum("mn,pnk->pmk", A @ A.T, L)
        var_sum = base + jnp.sum(L * GL, axis=(1, 2))  # tr(L^T G L) per output
    else:
        mean = (m + jnp.einsum("pmk,pk->pm", L, eps)) @ A
        var_sum = base
    r = Yb.T - mean
    ell = -0.5 * (
        B * jnp.sum(jnp.log(2.0 * jnp.pi * noise))
        + jnp.sum(jnp.sum(r * r, 1) / noise)
        + jnp.sum(var_sum / noise)
    )
    kl = 0.5 * (
        jnp.sum(L * L)
        + jnp.sum(m * m)
        - m.size
        - 2.0 * jnp.sum(jnp.log(jnp.diagonal(L, axis1=-2, axis2=-1)))
    )
    return -(n_total / B * ell - kl)


def plain_params_from(constrained: dict, min_noise: float) -> dict:
    """Plain-step parameters equal to rgp_zoo's constrained GP-NARX parameters."""
    import jax.numpy as jnp
    import numpy as np

    L = jnp.asarray(constrained["f/q_scale_tril"])
    d = jnp.diagonal(L, axis1=-2, axis2=-1)
    d_raw = d + jnp.log(-jnp.expm1(-d))  # softplus^-1
    raw = jnp.tril(L, -1) + d_raw[..., None] * jnp.eye(L.shape[-1], dtype=L.dtype)
    del min_noise
    return {
        "log_ls": jnp.log(jnp.asarray(constrained["f/kernel/lengthscale"])),
        "log_var": jnp.log(jnp.asarray(constrained["f/kernel/variance"])),
        "log_noise": jnp.log(jnp.asarray(constrained["noise"])),
        "Z": jnp.asarray(constrained["f/Z"]),
        "q_loc": jnp.asarray(constrained["f/q_loc"]),
        "q_tril_raw": raw.astype(np.asarray(L).dtype),
    }


def make_plain_step(estimator: str, n_total: int, min_noise: float, jitter: float, tx):  # noqa: ANN001, ANN201
    """The jitted plain-JAX step: gather, loss, gradient, the same optax chain."""
    from functools import partial

    import jax
    import jax.numpy as jnp

    def step(p, opt_state, key, X, Y, idx, lr):  # noqa: ANN001, ANN202
        Xb = jnp.take(X, idx, axis=0, mode="clip")
        Yb = jnp.take(Y, idx, axis=0, mode="clip")
        eps = jax.random.normal(key, p["q_loc"].shape, dtype=X.dtype)
        loss, g = jax.value_and_grad(
            partial(
                plain_loss,
                n_total=n_total,
                estimator=estimator,
                min_noise=min_noise,
                jitter=jitter,
            )
        )(p, eps, Xb, Yb)
        upd, opt_state = tx.update(g, opt_state, p)
        return jax.tree.map(lambda a, u: a - lr * u, p, upd), opt_state, loss

    return jax.jit(step, donate_argnums=(0, 1))


# ------------------------------------------------------------- problem builders


def synthetic_windows(n: int, d_in: int, p: int, dtype, seed: int = 0):  # noqa: ANN001, ANN201
    """Random stand-in windows ``X (n, d_in)`` and targets ``Y (n, p)``."""
    import numpy as np

    rng = np.random.default_rng(seed)
    X = rng.standard_normal((n, d_in)).astype(dtype)
    Y = (
        0.5 * np.tanh(X[:, :p] if d_in >= p else X[:, :1])
        + 0.1 * rng.standard_normal((n, p))
    ).astype(dtype)
    return X, Y


def narx_config(d_in: int, m: int, estimator: str, share_kernel: bool = True):  # noqa: ANN201
    from rgp_zoo.gp.layer import SparseGPConfig
    from rgp_zoo.models.gp_narx import Config

    return Config(
        lag_y=max(1, d_in // P_OUT),
        gp=SparseGPConfig(
            num_inducing=m, estimator=estimator, share_kernel=share_kernel
        ),
    )


def _time_calls(fns: dict, reps: int) -> dict[str, list[float]]:
    """Call each ``fn()`` (which blocks) ``reps`` times, interleaved; seconds."""
    times = {k: [] for k in fns}
    for _ in range(reps):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return times


# --------------------------------------------------------------------- workers


def _blocking(f, *args) -> None:  # noqa: ANN001
    f(*args).block_until_ready()


def _set_precision(precision: str) -> None:
    import jax

    jax.config.update("jax_enable_x64", precision == "f64")


def work_ceiling(task: dict) -> dict:
    """GEMM GFLOP/s at the step's dominant shape and at 1024^3."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    _set_precision(task["precision"])
    dt = jnp.float64 if task["precision"] == "f64" else jnp.float32
    out = {}
    for name, (m, k, n) in {
        "B x D_in x M (1024x1240x100)": (1024, 1240, 100),
        "1024^3": (1024, 1024, 1024),
    }.items():
        a = jnp.asarray(np.random.default_rng(0).random((m, k)), dt)
        b = jnp.asarray(np.random.default_rng(1).random((k, n)), dt)
        f = jax.jit(lambda a, b: a @ b)
        f(a, b).block_until_ready()
        ts = _time_calls({"mm": partial(_blocking, f, a, b)}, 40)["mm"]
        out[name] = {
            "median_gflops": 2 * m * k * n / statistics.median(ts) / 1e9,
            "best_gflops": 2 * m * k * n / min(ts) / 1e9,
        }
    return out


def _commit() -> str:
    """The checked-out commit (short hash; ``+`` if the tree has changes)."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True,
                              text=True).stdout.strip()

    head = git("rev-parse", "--short", "HEAD")
    return head + ("+" if git("status", "--porcelain", "--untracked-files=no") else "")


def _gemm_rate() -> float | None:
    """Median f64 GFLOP/s of a 1024^3 product now (a :func:`work_ceiling` worker)."""
    r = run_worker("ceiling", {"precision": "f64"}, 300).get("result")
    return r["1024^3"]["median_gflops"] if isinstance(r, dict) else None


#: the parts whose headline numbers :func:`phase_record` keeps for every run
RECORDED_PARTS = ("latent", "steps", "rollout")


def phase_record(
    report: dict, parts: set[str], gemm: tuple[float | None, float | None], commit: str
) -> dict:
    """The headline numbers of one run's ``latent``, ``steps`` and ``rollout``
    parts, kept in the results' ``history``: the shared machines run in fast and
    slow phases (the f64 GEMM rate moves by 2x within an hour), and a target that
    holds in one phase can fail in the next, so the page shows every recorded run
    beside its GEMM rates ``gemm`` (GFLOP/s at 1024^3, f64, median) at the start
    and the end of the run.
    """
    rec: dict = {"commit": commit, "date": time.strftime("%Y-%m-%d %H:%M"),
                 "gemm_f64_1024_start": gemm[0], "gemm_f64_1024": gemm[1],
                 "load_start": report.get("load_start")}
    if "latent" in parts and report.get("latent", {}).get("rows"):
        rec["latent"] = {r["label"]: {"ms_step": r["ms_step"], "x_narx": r["x_narx"],
                                      "compile_s": r["compile_s"]}
                         for r in report["latent"]["rows"]}
    if "steps" in parts and isinstance(report.get("steps"), list):
        rec["steps"] = {r["precision"]: {"median_ms": r["median_ms"], "best_ms": r["best_ms"]}
                        for r in report["steps"]
                        if (r["d_in"], r["m"], r["b"]) == MOCAP
                        and r["estimator"] == "analytic" and "median_ms" in r}
    if "rollout" in parts and "median_s" in report.get("rollout", {}):
        rec["rollout"] = {"median_s": report["rollout"]["median_s"],
                          "best_s": report["rollout"]["best_s"]}
    return rec


def work_steps(task: dict) -> list[dict]:
    """rgp_zoo's step vs the plain step for each config (one precision)."""
    import jax
    import numpy as np

    _set_precision(task["precision"])
    from rgp_zoo.infer.config import TrainConfig
    from rgp_zoo.infer.fit import prepare_svi
    from rgp_zoo.models.gp_narx import GPNARX

    counter = CompileCounter()
    arch = GPNARX()
    dtype = np.float64 if task["precision"] == "f64" else np.float32
    reps = task["reps"]

    def one(cfg: dict) -> dict:
        d_in, m, b, est = cfg["d_in"], cfg["m"], cfg["b"], cfg["estimator"]
        X, Y = synthetic_windows(N_WINDOWS, d_in, P_OUT, dtype)
        config = narx_config(d_in, m, est, cfg["share_kernel"])
        tc = TrainConfig(batch_size=b)
        setup = prepare_svi(arch, {"X": X, "Y": Y}, config, tc, seed=0)
        rng = np.random.default_rng(1)
        idx = [rng.permutation(N_WINDOWS)[:b].astype(np.int32) for _ in range(8)]
        keys = np.asarray(jax.random.split(jax.random.PRNGKey(2), 8))
        mask = setup.freeze_mask()
        # the step donates its state: keep a copy of the initial parameters
        params0 = jax.tree.map(np.array, setup.constrain(setup.state))
        st = {"np": [setup.state, setup.opt_state], "i": 0}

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

        c0 = counter.count
        t0 = time.perf_counter()
        np_step()
        first_np = time.perf_counter() - t0
        row = dict(cfg, n=N_WINDOWS, p=P_OUT)
        row["compiles_first_step"] = counter.count - c0
        fns = {"rgp_zoo": np_step}
        if cfg["share_kernel"]:
            plain = make_plain_step(
                est, N_WINDOWS, config.min_noise, config.gp.jitter, _plain_tx()
            )
            pp = plain_params_from(params0, config.min_noise)
            ps = {"p": [pp, _plain_tx().init(pp)]}
            Xd, Yd = setup.data["X"], setup.data["Y"]

            def plain_step():
                i = st["i"]
                p, o, loss = plain(
                    ps["p"][0], ps["p"][1], keys[i % 8], Xd, Yd, idx[i % 8], 0.01
                )
                loss.block_until_ready()
                ps["p"] = [p, o]

            t0 = time.perf_counter()
            plain_step()
            row["compile_plain_s"] = time.perf_counter() - t0
            fns["plain"] = plain_step
            row["elbo_check"] = _elbo_check(setup, params0, config, arch, X, Y, b, est)
        c1 = counter.count
        times = _time_calls(fns, reps)
        row["recompiles_during_timing"] = counter.count - c1
        med = statistics.median(times["rgp_zoo"])
        row["median_ms"] = 1e3 * med
        row["best_ms"] = 1e3 * min(times["rgp_zoo"])
        row["compile_s"] = max(first_np - med, 0.0)
        row["floor_gflop"] = floor_flops(d_in, m, b, P_OUT, est) / 1e9
        if "plain" in times:
            row["plain_median_ms"] = 1e3 * statistics.median(times["plain"])
            row["peer_ratio"] = statistics.median(
                a / p for a, p in zip(times["rgp_zoo"], times["plain"], strict=True)
            )
        row["load"] = load_average()
        print(
            f"  step {cfg}: {row['median_ms']:.1f} ms "
            f"(plain {row.get('plain_median_ms', float('nan')):.1f})",
            file=sys.stderr,
            flush=True,
        )
        return row

    results = [one(cfg) for cfg in task["configs"]]
    return results


def _plain_tx():  # noqa: ANN202
    import optax

    return optax.chain(optax.clip_by_global_norm(100.0), optax.scale_by_adam())


def _elbo_check(setup, params, config, arch, X, Y, b, est) -> dict:  # noqa: ANN001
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


def work_rollout(task: dict) -> dict:
    """``GPNARX.predict`` time and compile counts across seeds and horizons."""
    import jax
    import numpy as np

    _set_precision("f64")
    from rgp_zoo.data.sequence import Sequence
    from rgp_zoo.infer.config import TrainConfig
    from rgp_zoo.infer.fit import prepare_svi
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
    ts = [_timed(run, s) for s in range(1, 6)]
    seeds_recompiles = counter.count - c1
    c2 = counter.count
    _timed(run, 9, 150)
    horizon_compiles = counter.count - c2
    c3 = counter.count
    _timed(run, 10, 150)
    _timed(run, 11, 300)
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


def _timed(fn, *args) -> float:  # noqa: ANN001
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


def work_compiles(task: dict) -> dict:
    """Compilations of fit_svi across steps, epochs, stages, seeds and repeat fits."""
    import numpy as np

    _set_precision("f64")
    from rgp_zoo.data.sequence import Sequence, SequenceBatch
    from rgp_zoo.infer import fit_model
    from rgp_zoo.infer.config import Stage, TrainConfig
    from rgp_zoo.infer.fit import step_cache_info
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


def work_estimator(task: dict) -> dict:
    """Final ELBO/obs and sine MSE of both estimators (4 seeds)."""
    import numpy as np

    _set_precision("f64")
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


def work_scaling(task: dict) -> dict:
    """ms per epoch against N (fixed M) and against M (fixed N)."""
    import jax
    import numpy as np

    _set_precision("f64")
    from rgp_zoo.infer.config import TrainConfig
    from rgp_zoo.infer.fit import prepare_svi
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
        per_step = [_timed(epoch, 1) for _ in range(reps)]
        med = statistics.median(per_step)
        # time whole epochs when short, else extrapolate the median step
        if steps_per_epoch <= 12:
            ep = statistics.median(_timed(epoch, steps_per_epoch) for _ in range(3))
            measured = True
        else:
            ep = _timed(epoch, steps_per_epoch)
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


def work_precision(task: dict) -> dict:
    """Collapse-to-exact ELBO with the kernel matrices built in float32.

    Z = X and q(v) the exact posterior, so the float64 bound equals the exact log
    marginal likelihood; here ``K_zz``, ``K_zx`` are evaluated on float32 inputs
    and cast back (the float64 Cholesky, conditional and ELBO accumulate the rest).
    """
    import jax
    import jax.numpy as jnp
    import numpy as np

    _set_precision("f64")
    import numpyro.distributions as dist

    from rgp_zoo.gp.conditional import conditional
    from rgp_zoo.gp.inducing import InducingPosterior, kl_to_prior
    from rgp_zoo.gp.kernels import get_kernel
    from rgp_zoo.gp.likelihoods import gaussian_expected_log_lik
    from rgp_zoo.gp.linalg import cholesky

    out = []
    k = get_kernel("rbf")
    for n, d, jit in ((15, 2, 1e-10), (200, 20, 1e-8)):
        rng = np.random.default_rng(0)
        X = jnp.asarray(rng.normal(size=(n, d)))
        y = jnp.asarray(
            np.sin(X @ rng.normal(size=d) / np.sqrt(d)) + 0.1 * rng.normal(size=n)
        )
        var, ls, noise = 0.7, jnp.full(d, 0.9 * np.sqrt(d)), 0.05
        exact = float(
            dist.MultivariateNormal(
                jnp.zeros(n), k(X, X, var, ls) + noise * jnp.eye(n)
            ).log_prob(y)
        )
        row = {"n": n, "d": d, "jitter": jit}
        for name, kdt in (("float64", jnp.float64), ("float32 kernel", jnp.float32)):
            Xk = X.astype(kdt)
            K = k(Xk, Xk, jnp.asarray(var, kdt), ls.astype(kdt)).astype(jnp.float64)
            K = 0.5 * (K + K.T)
            Lz = cholesky(K[None], jit)
            prec = jnp.eye(n) + Lz[0].T @ Lz[0] / noise
            S = jnp.linalg.inv(prec)
            m = S @ Lz[0].T @ y / noise
            L = jnp.linalg.cholesky(0.5 * (S + S.T))
            q = InducingPosterior(m[None], L[None], None, factor_is_tril=True)
            mean, v = conditional(
                K[None], jnp.diag(K)[None], Lz, q.loc, q.cov_factor, whiten=True
            )
            elbo = float(
                jnp.sum(gaussian_expected_log_lik(y[None], mean, v, noise))
                - jnp.sum(kl_to_prior(q, None))
            )
            row[name] = abs(elbo - exact) / abs(exact)
        out.append(row)
    jax.clear_caches()
    return {"rows": out}


PROFILE_ROWS = (
    "gp_narx (B = 500 windows)",
    "latent_rgp 4.2a (gru)",
    "latent_rgp 4.2a (window)",
    "gp_ssm D_x=64",
)
PROFILE_ROUNDS, PROFILE_STEPS = 8, 15


def _compiler_options(flags: tuple[str, ...]) -> dict:
    """``--name=value`` flags as ``Lowered.compile(compiler_options=...)``."""
    out = {}
    for flag in flags:
        name, value = flag.lstrip("-").split("=", 1)
        out[name] = {"true": True, "false": False}.get(value, int(value) if value.isdigit() else value)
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

    _set_precision("f64")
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
    from rgp_zoo.infer.fit import prepare_svi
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
            step, res[profile] = timed_compile(lowered, _compiler_options(flags))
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


def compile_profiles_table(res: dict) -> str:
    """Markdown table of :func:`work_compile_profiles`."""
    profiles = list(res["profiles"])
    head = ["configuration"] + [f"{p}: compile s / fusions / ms per step / x xla"
                                for p in profiles]
    lines = []
    for row in res["rows"]:
        cells = [row["label"]]
        for p in profiles:
            r = row["profiles"][p]
            cells.append(f"{r['compile_s']:.1f} / {r['fusions']} / {r['ms_step']:.1f} / "
                         f"{r['x_xla']:.2f}")
        lines.append(cells)
    return _fmt_table(head, lines)


WORKERS = {
    "ceiling": work_ceiling,
    "compile_profiles": work_compile_profiles,
    "precision": work_precision,
    "steps": work_steps,
    "rollout": work_rollout,
    "compiles": work_compiles,
    "estimator": work_estimator,
    "scaling": work_scaling,
}


def _peer_worker(task: dict) -> dict:
    from perf_peer import work_peer  # noqa: PLC0415 - optional, beside this file

    return work_peer(task)


WORKERS["peer"] = _peer_worker


def _latent_worker(task: dict) -> dict:
    from perf_latent import measure  # noqa: PLC0415 - beside this file

    _set_precision("f64")
    return {"rows": measure(task["steps"])}


WORKERS["latent"] = _latent_worker


def _anatomy_worker(task: dict) -> dict:
    from perf_latent import compile_anatomy  # noqa: PLC0415 - beside this file

    _set_precision("f64")
    return {"rows": compile_anatomy()}


WORKERS["compile_anatomy"] = _anatomy_worker

CACHE_ROWS = ("gp_narx (B = 500 windows)", "latent_rgp 4.2a (gru)", "gp_ssm D_x=64")


def _cache_worker(task: dict) -> dict:
    """Fit the rows once with the persistent compile cache at ``task['dir']``."""
    from perf_latent import D_U, D_Y, _data, _time_fit, configurations  # noqa: PLC0415

    import rgp_zoo
    from rgp_zoo.models import get_architecture

    _set_precision("f64")
    rgp_zoo.enable_compilation_cache(task["dir"])
    train = _data(4, 300, D_Y, D_U)
    out = {}
    for label in CACHE_ROWS:
        name, cfg, batch = configurations()[label]
        out[label] = _time_fit(get_architecture(name), train, cfg, 50, batch)["compile_s"]
    return out


WORKERS["cache_fit"] = _cache_worker


def compile_cache_comparison() -> dict:
    """First-step seconds of fresh processes: empty cache, then the filled one."""
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        runs = [run_worker("cache_fit", {"dir": folder}, 600) for _ in range(2)]
    if any(r["status"] != "ok" for r in runs):
        return {"status": "failed", "runs": runs}
    cold, warm = (r["result"] for r in runs)
    return {"status": "ok", "rows": [
        {"label": k, "cold_s": cold[k], "warm_s": warm[k]} for k in CACHE_ROWS
    ]}


def compile_cache_table(res: dict) -> str:
    """Markdown table of :func:`compile_cache_comparison`."""
    return _fmt_table(
        ["configuration", "first step, empty cache (s)", "first step, cached (s)"],
        [[r["label"], f"{r['cold_s']:.2f}", f"{r['warm_s']:.2f}"] for r in res["rows"]],
    )


def _skeleton_worker(task: dict) -> dict:
    from perf_skeleton import measure  # noqa: PLC0415 - beside this file

    _set_precision("f64")
    return {"rows": measure(task["reps"])}


WORKERS["skeleton"] = _skeleton_worker


# ------------------------------------------------------------------ orchestration


def run_worker(kind: str, task: dict, timeout: float, env: dict | None = None) -> dict:
    """Run one worker in a subprocess with a wall-clock limit."""
    cmd = [
        sys.executable,
        str(Path(__file__).resolve()),
        "--worker",
        kind,
        json.dumps(task),
    ]
    full_env = dict(os.environ, **(env or {}))
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=timeout, env=full_env, cwd=ROOT
        )
    except subprocess.TimeoutExpired as e:
        return {
            "status": "timeout",
            "wall_s": time.perf_counter() - t0,
            "timeout_s": timeout,
            "stderr_tail": (e.stderr or b"")[-2000:].decode(errors="replace")
            if isinstance(e.stderr, bytes)
            else str(e.stderr or "")[-2000:],
        }
    sys.stderr.write(proc.stderr[-4000:] if proc.returncode else "")
    if proc.returncode != 0:
        return {
            "status": "failed",
            "returncode": proc.returncode,
            "wall_s": time.perf_counter() - t0,
            "stderr_tail": proc.stderr[-2000:],
        }
    last = proc.stdout.strip().splitlines()[-1]
    return {
        "status": "ok",
        "wall_s": time.perf_counter() - t0,
        "result": json.loads(last),
        "threads": task.get("_threads"),
    }


ALLOCATOR_ROUNDS = 2


def _default_allocator_env(env: dict) -> dict:
    """``env`` with glibc's malloc left at its defaults (for the comparison runs)."""
    from rgp_zoo.runtime import GLIBC_MALLOC_VARIABLES, OPT_OUT

    for key in GLIBC_MALLOC_VARIABLES:
        env.pop(key, None)
    env[OPT_OUT] = "default"
    return env


def allocator_comparison(reps: int) -> dict:
    """Mocap-size steps under glibc's defaults and tuned, alternated in subprocesses."""
    from rgp_zoo.runtime import OPT_OUT, TUNED_MALLOC_ENV

    default_env = _default_allocator_env(dict(os.environ))
    tuned_env = {k: v for k, v in default_env.items() if k != OPT_OUT}
    tuned_env.update(TUNED_MALLOC_ENV)
    envs = {"default": default_env, "tuned": tuned_env}
    configs = [
        _cfg(*MOCAP, "f64"),
        _cfg(*MOCAP, "f64", "sampled_u"),
        _cfg(*MOCAP, "f32"),
    ]
    runs: dict[str, list[dict]] = {"default": [], "tuned": []}
    for _ in range(ALLOCATOR_ROUNDS):
        for setting, env in envs.items():
            for prec in ("f64", "f32"):
                task = {
                    "precision": prec,
                    "configs": [c for c in configs if c["precision"] == prec],
                    "reps": reps,
                }
                r = _run_with_env(task, env, 600)
                if r["status"] == "ok":
                    runs[setting] += r["result"]
    rows = []
    for cfg in configs:
        key = (cfg["precision"], cfg["estimator"])
        med = {
            s: [
                x["median_ms"]
                for x in runs[s]
                if (x["precision"], x["estimator"]) == key
            ]
            for s in runs
        }
        if not (med["default"] and med["tuned"]):
            continue
        d, t = statistics.median(med["default"]), statistics.median(med["tuned"])
        rows.append({"precision": cfg["precision"], "estimator": cfg["estimator"],
                     "default_ms": d, "tuned_ms": t, "runs": len(med["tuned"]),
                     "speedup": d / t})
    return {"rows": rows, "rounds": ALLOCATOR_ROUNDS, "load": load_average(),
            "tuned_env": TUNED_MALLOC_ENV}


def allocator_table(res: dict) -> str:
    """Markdown table of :func:`allocator_comparison`."""
    return _fmt_table(
        ["config", "default ms/step", "tuned ms/step", "speed-up"],
        [
            [f"{r['precision']} D_in=1240 M=100 B=1024 {r['estimator']}",
             f"{r['default_ms']:.1f}", f"{r['tuned_ms']:.1f}", f"{r['speedup']:.2f}x"]
            for r in res["rows"]
        ],
    )


def _fmt_table(headers: list[str], rows: list[list[str]]) -> str:
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
        for i, h in enumerate(headers)
    ]
    line = (
        "| "
        + " | ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True))
        + " |"
    )
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    body = [
        "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |"
        for r in rows
    ]
    return "\n".join([line, sep, *body])


def step_table(rows: list[dict], ceiling: dict) -> str:
    headers = [
        "config",
        "median ms/step",
        "best ms",
        "steps/s",
        "compile s",
        "GFLOP/s",
        "x ceil",
        "peer ratio",
        "plain ms",
        "ELBO rel. diff",
    ]
    out = []
    for r in rows:
        ceil = ceiling[r["precision"]]["B x D_in x M (1024x1240x100)"]["median_gflops"]
        gf = r["floor_gflop"] / (r["median_ms"] / 1e3)
        name = (
            f"{r['precision']} D_in={r['d_in']} M={r['m']} B={r['b']} "
            f"{r['estimator']}" + ("" if r["share_kernel"] else " per-output")
        )
        chk = r.get("elbo_check", {}).get("rel_diff")
        out.append(
            [
                name,
                f"{r['median_ms']:.1f}",
                f"{r['best_ms']:.1f}",
                f"{1e3 / r['median_ms']:.1f}",
                f"{r['compile_s']:.2f}",
                f"{gf:.1f}",
                f"{gf / ceil:.2f}",
                f"{r['peer_ratio']:.2f}" if "peer_ratio" in r else "-",
                f"{r['plain_median_ms']:.1f}" if "plain_median_ms" in r else "-",
                f"{chk:.1e}" if chk is not None else "-",
            ]
        )
    return _fmt_table(headers, out)


def _load1(scaling: dict) -> str:
    """The 1-minute load averages at the start and end of the scaling runs."""
    a = scaling.get("load_start", "?").split()[0]
    b = scaling.get("load_end", "?").split()[0]
    return f"{a} → {b}"


def plot_scaling(scaling: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ASSETS.mkdir(parents=True, exist_ok=True)
    paths = []
    vs_n = scaling["vs_n"]
    ns = np.array([r["n"] for r in vs_n], float)
    ep = np.array([r["epoch_ms"] for r in vs_n])
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    ax.loglog(ns, ep, "o-", label="measured (analytic, M = 100)")
    k = np.median(ep / ns)
    ax.loglog(ns, k * ns, "--", color="gray", label="linear: c·N (median fit)")
    ax.set_xlabel("training windows N")
    ax.set_ylabel("time per epoch [ms]")
    ax.set_title(
        f"GP-NARX SVI: epoch time vs N\n(D_in = {scaling['d_in']}, D_out = "
        f"{P_OUT}, B = {scaling['b']}, float64, 2 shared CPU cores,\n"
        f"load avg {_load1(scaling)}; N < B runs full-batch)",
        fontsize=10,
    )
    ax.set_xticks(ns, [f"{int(n):,}" for n in ns])
    ax.minorticks_off()
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    p = ASSETS / "perf_scaling_N.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(str(p.relative_to(ROOT)))

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for est, marker in (("analytic", "o"), ("sampled_u", "s")):
        rows = [r for r in scaling["vs_m"] if r["estimator"] == est]
        ms = np.array([r["m"] for r in rows], float)
        t = np.array([r["epoch_ms"] for r in rows])
        (line,) = ax.loglog(ms, t, marker + "-", label=f"measured, {est}")
        # the FLOP model's shape, scaled to the measurement at the middle M
        fl = np.array(
            [floor_flops(scaling["d_in"], int(m), scaling["b"], P_OUT, est) for m in ms]
        )
        mid = len(ms) // 2
        ax.loglog(
            ms, fl * t[mid] / fl[mid], ":", color=line.get_color(),
            label=f"FLOP model, {est} (B·M·D + M²B + P·M³), scaled at "
            f"M = {int(ms[mid])}",
        )
    ax.set_xlabel("inducing points M")
    ax.set_ylabel("time per epoch [ms]")
    ax.set_xticks(ms, [str(int(m)) for m in ms])
    ax.minorticks_off()
    ax.set_title(
        f"GP-NARX SVI: epoch time vs M\n(N = {N_WINDOWS}, D_in = "
        f"{scaling['d_in']}, D_out = {P_OUT}, B = {scaling['b']}, float64, "
        f"2 shared CPU cores,\nload avg {_load1(scaling)})",
        fontsize=10,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    p = ASSETS / "perf_scaling_M.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(str(p.relative_to(ROOT)))
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="mocap-size rows only")
    g.add_argument("--full", action="store_true", help="the whole config grid")
    ap.add_argument("--reps", type=int, default=None, help="timed steps per config")
    ap.add_argument(
        "--blas-threads",
        default="1",
        help="OPENBLAS_NUM_THREADS for the workers ('default' = unset)",
    )
    ap.add_argument(
        "--allocator",
        choices=("tuned", "default"),
        default="tuned",
        help="glibc heap settings for the workers: rgp_zoo.tune_allocator() or "
        "the C library's defaults",
    )
    ap.add_argument(
        "--compile-profile",
        choices=sorted(COMPILE_PROFILES),
        default="balanced",
        help="XLA compile profile of the workers (rgp_zoo.set_compile_profile; "
        "the CLI's default)",
    )
    ap.add_argument("--skip", default="", help="comma list of parts to skip")
    ap.add_argument(
        "--update",
        default="",
        help="comma list of parts to re-measure into the existing results file "
        f"(parts: {', '.join(PARTS)})",
    )
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("task", nargs="?", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(WORKERS[args.worker](json.loads(args.task))))
        return 0
    mode = "quick" if args.quick else "full" if args.full else "standard"
    reps = args.reps or 15
    skip = set(filter(None, args.skip.split(",")))
    if args.update:
        skip |= set(PARTS) - set(args.update.split(","))
        if "steps" not in skip and "ceiling" in skip:
            skip.discard("ceiling")  # the step table needs this run's ceiling
    env = {"JAX_PLATFORMS": "cpu"}
    if args.blas_threads != "default":
        env["OPENBLAS_NUM_THREADS"] = args.blas_threads
    os.environ.update(env)
    if args.blas_threads == "default":
        os.environ.pop("OPENBLAS_NUM_THREADS", None)
    import rgp_zoo

    rgp_zoo.set_compile_profile(args.compile_profile)  # XLA_FLAGS the workers inherit
    if args.allocator == "tuned":
        rgp_zoo.tune_allocator()  # sets the glibc variables the workers inherit
    else:
        _default_allocator_env(os.environ)
    threads = thread_settings()
    t_start = time.perf_counter()
    report = {
        "mode": mode,
        "command": "python benchmarks/perf_svi.py"
        + (" " + " ".join(argv if argv is not None else sys.argv[1:])).rstrip(),
        "machine": machine(),
        "threads": threads,
        "load_start": load_average(),
    }
    # the machine's speed as the run starts (phase_record; the end's is measured too)
    gemm_start = _gemm_rate() if set(RECORDED_PARTS) - skip else None
    print(
        f"machine: {report['machine']}\nthreads: {threads}\nload: "
        f"{report['load_start']}",
        flush=True,
    )

    if "ceiling" not in skip:
        report["ceiling"] = {}
        for prec in ("f64", "f32"):
            r = run_worker("ceiling", {"precision": prec}, 300)
            report["ceiling"][prec] = r.get("result", r)
        print("\nmatmul ceiling (GFLOP/s, median / best of 40):")
        for prec, r in report["ceiling"].items():
            for shape, v in r.items():
                print(
                    f"  {prec} {shape}: {v['median_gflops']:.1f} / "
                    f"{v['best_gflops']:.1f}"
                )

    if "steps" not in skip:
        grid = step_grid(mode)
        report["steps"] = []
        for prec in ("f64", "f32"):
            cfgs = [c for c in grid if c["precision"] == prec]
            task = {"precision": prec, "configs": cfgs, "reps": reps}
            r = run_worker("steps", task, 600)
            if r["status"] != "ok":
                print(f"step worker {prec} {r['status']}: {r.get('stderr_tail', '')}")
                continue
            report["steps"] += r["result"]
        print(
            "\nSVI step (GP-NARX, N = 5000 windows, D_out = 62; load "
            f"{load_average()}; threads {threads}):"
        )
        print(step_table(report["steps"], report["ceiling"]))

    if "allocator" not in skip:
        report["allocator"] = allocator_comparison(min(reps, 10))
        print("\nallocator (mocap-size steps, one subprocess per run, alternated):")
        print(allocator_table(report["allocator"]))

    if "per_output" not in skip and mode != "quick":
        report["per_output"] = []
        cfg = _cfg(310, 100, 1024, "f64", "analytic", share_kernel=False)
        task = {"precision": "f64", "configs": [cfg], "reps": 5}
        for blas, xla in (("1", ""), ("default", ""), ("1", SCHEDULER_FIX)):
            sub_env = dict(os.environ, **env)
            if blas == "default":
                sub_env.pop("OPENBLAS_NUM_THREADS", None)
            if xla:
                sub_env["XLA_FLAGS"] = (
                    sub_env.get("XLA_FLAGS", "") + " " + xla
                ).strip()
            r = _run_with_env(task, sub_env, PER_OUTPUT_LIMIT_S)
            r["openblas_threads"] = blas
            r["xla_flags"] = sub_env.get("XLA_FLAGS", "").strip() or "(unset)"
            report["per_output"].append(r)
        print(
            "\nper-output ARD kernels (vmap of 62 Choleskys), D_in=310 M=100 B=1024, "
            f"{PER_OUTPUT_LIMIT_S} s limit per run:"
        )
        for r in report["per_output"]:
            res = r.get("result", [{}])
            res = res[0] if isinstance(res, list) and res else {}
            print(
                f"  OPENBLAS_NUM_THREADS={r['openblas_threads']} XLA_FLAGS="
                f"{r['xla_flags']}: {r['status']}"
                + (
                    f", {res['median_ms']:.1f} ms/step, "
                    f"compile {res['compile_s']:.1f} s"
                    if res
                    else f" after {r['wall_s']:.0f} s"
                )
            )

    if "rollout" not in skip:
        r = run_worker("rollout", {}, 300, env)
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

    if "compiles" not in skip:
        r = run_worker("compiles", {}, 300, env)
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

    if "estimator" not in skip and mode != "quick":
        r = run_worker("estimator", {"seeds": 4}, 400, env)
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

    if "scaling" not in skip and mode != "quick":
        task = {"ns": [1000, 3000, 10000, 30000, 100000], "ms": [25, 50, 100, 200, 400]}
        r = run_worker("scaling", task, 600, env)
        report["scaling"] = r.get("result", r)
        if r["status"] == "ok" and not args.no_write:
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

    if "precision" not in skip:
        r = run_worker("precision", {}, 120, env)
        if r["status"] == "ok":
            rows = r["result"]["rows"]
            txt = (
                "Collapse-to-exact (Z = X, q = exact posterior) relative error of "
                "the ELBO against the exact log marginal likelihood, kernel "
                "matrices built in float64 vs float32 (then cast; Cholesky, "
                "conditional and ELBO in float64): "
                + "; ".join(
                    f"N={x['n']}, D={x['d']}: {x['float64']:.1e} vs "
                    f"{x['float32 kernel']:.1e}"
                    for x in rows
                )
                + "."
            )
            report["precision"] = txt
            print("\n" + txt)

    if "latent" not in skip:
        r = run_worker("latent", {"steps": 100 if mode == "quick" else 200}, 900, env)
        report["latent"] = r.get("result", r)
        if r["status"] == "ok":
            from perf_latent import SIZES, latent_table  # noqa: PLC0415

            report["latent"]["sizes"] = SIZES
            print(
                f"\nlatent RGP and GP-SSM at thesis sizes ({SIZES}), float64:\n"
                + latent_table(report["latent"]["rows"])
            )
        else:
            print(f"\nlatent: {r['status']}: {r.get('stderr_tail', '')[-800:]}")

    if "compile_anatomy" not in skip:
        r = run_worker("compile_anatomy", {}, 900, env)
        report["compile_anatomy"] = r.get("result", r)
        if r["status"] == "ok":
            from perf_latent import anatomy_table  # noqa: PLC0415

            print("\ncompile anatomy (XLA compile only), float64:\n"
                  + anatomy_table(report["compile_anatomy"]["rows"]))
        else:
            print(f"\ncompile_anatomy: {r['status']}: {r.get('stderr_tail', '')[-800:]}")

    if "compile_profiles" not in skip:
        # the profiles' options are passed to each compile: XLA_FLAGS must not add to them
        r = run_worker("compile_profiles", {}, 900, dict(env, XLA_FLAGS=""))
        report["compile_profiles"] = r.get("result", r)
        if r["status"] == "ok":
            print("\ncompile profiles (XLA compile and step, same process), float64:\n"
                  + compile_profiles_table(report["compile_profiles"]))
        else:
            print(f"\ncompile_profiles: {r['status']}: {r.get('stderr_tail', '')[-800:]}")

    if "compile_cache" not in skip:
        report["compile_cache"] = compile_cache_comparison()
        if report["compile_cache"]["status"] == "ok":
            print("\ncompile cache (fresh processes, first step incl. compile):")
            print(compile_cache_table(report["compile_cache"]))

    if "skeleton" not in skip:
        r = run_worker("skeleton", {"reps": 10 if mode == "quick" else 30}, 900, env)
        report["skeleton"] = r.get("result", r)
        if r["status"] == "ok":
            from perf_skeleton import SIZES, skeleton_table  # noqa: PLC0415

            report["skeleton"]["sizes"] = SIZES
            report["skeleton"]["load"] = load_average()
            print(
                f"\nskeleton GP-NARX at thesis sizes ({SIZES}), float64:\n"
                + skeleton_table(report["skeleton"]["rows"])
            )
        else:
            print(f"\nskeleton: {r['status']}: {r.get('stderr_tail', '')[-800:]}")

    if "peer" not in skip:
        try:
            import importlib.util

            have = importlib.util.find_spec("gpjax") is not None
        except (ImportError, ValueError):
            have = False
        if not have:
            report["peer"] = {
                "status": "skipped",
                "reason": "gpjax is not installed (pip install .[peer])",
            }
            print("\npeer: skipped - gpjax is not installed (pip install '.[peer]')")
        else:
            r = run_worker("peer", {"reps": 5 if mode == "quick" else 8}, 600, env)
            report["peer"] = r
            if r["status"] == "ok":
                from perf_peer import peer_table  # noqa: PLC0415

                print("\n" + peer_table(r["result"]))
            else:
                print(f"\npeer: {r['status']}: {r.get('stderr_tail', '')[-800:]}")

    report["load_end"] = load_average()
    report["wall_s"] = time.perf_counter() - t_start
    print(f"\ntotal {report['wall_s']:.0f} s; load at end {report['load_end']}")
    measured = set(PARTS) - skip
    recorded = bool(measured & set(RECORDED_PARTS))
    gemm = _gemm_rate() if recorded or args.update else None
    commit = _commit()
    previous = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    # every run's headline numbers stay in the results (phase_record)
    history = previous.get("history", [])
    if recorded:
        history = history + [phase_record(report, measured, (gemm_start, gemm), commit)]
    report["history"] = history
    if args.update:
        # re-measure only the named parts; keep the rest of the committed results
        old_report = previous
        old_report["history"] = history
        for part in measured:
            if part in report:
                old_report[part] = report[part]
        # one entry per re-measured part: the latest command that measured it
        updates = old_report.get("updated") or []
        updates = [updates] if isinstance(updates, dict) else updates
        entry = {
            "parts": sorted(measured),
            "command": report["command"],
            "load_start": report["load_start"],
            "load_end": report["load_end"],
            # the shared machines' speed drifts by up to 2x over days: the GEMM
            # rate of this run, to set against the ceiling table's
            "gemm_f64_1024": gemm,
            "commit": commit,
        }
        for up in updates:
            up["parts"] = [x for x in up["parts"] if x not in measured]
        old_report["updated"] = [up for up in updates if up["parts"]] + [entry]
        if "plots" in report:
            old_report["plots"] = report["plots"]
        report = old_report
    if not args.no_write:
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(json.dumps(report, indent=1, default=str))
        from perf_doc import write_doc  # noqa: PLC0415

        write_doc(report, DOC)
        print(f"wrote {RESULTS.relative_to(ROOT)} and {DOC.relative_to(ROOT)}")
    return 0


def _run_with_env(task: dict, env: dict, timeout: float) -> dict:
    cmd = [
        sys.executable,
        str(Path(__file__).resolve()),
        "--worker",
        "steps",
        json.dumps(task),
    ]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT
        )
    except subprocess.TimeoutExpired:
        return {"status": "timeout (killed)", "wall_s": time.perf_counter() - t0}
    if proc.returncode != 0:
        return {
            "status": "failed",
            "wall_s": time.perf_counter() - t0,
            "stderr_tail": proc.stderr[-1500:],
        }
    return {
        "status": "ok",
        "wall_s": time.perf_counter() - t0,
        "result": json.loads(proc.stdout.strip().splitlines()[-1]),
    }


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.exit(main())
