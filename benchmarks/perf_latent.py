"""Milliseconds per SVI step and compile time of the latent RGP and GP-SSM.

Thesis sizes: 62 outputs (and the 6 root-delta controls of the mocap loaders),
lags 20, M = 100 inducing points, D_h = 2, minibatches of 10 subsequences of 50
steps, recognition MLP [200, 200]. GP-SSM (C = [I 0]) needs D_x ≥ 62: it runs
with D_x = 64 (the 62 outputs and 2 free states). Data are synthetic smooth
sequences of the right shapes (timings do not depend on the values).

Each configuration is fitted once through :func:`rgp_zoo.infer.fit.fit_svi` with
the compiled-step cache cleared; the first step's wall time is the compile time
(``FittedModel.compile_seconds``); ``init s`` is the rest of the fit before the
first step (data windows, parameter initialisation, NumPyro's ``SVI.init`` as
one jitted program). The per-step times come afterwards, from the cached compiled
steps timed in interleaved rounds of 20 steps per row (6 rounds): the shared
machines drift over minutes, so only rows timed side by side are comparable.

A GP-NARX row at equal M and batch (the same 62 outputs, lags 20 for y and u,
B = 10 × 50 = 500 windows per step) is the reference of issue 6's "within 2× of
GP-NARX" target: *x NARX* = ms/step over the GP-NARX row's.

    python benchmarks/perf_latent.py [--steps 200] [--float32] [--anatomy]

``--anatomy`` prints :func:`compile_anatomy` instead: XLA compile seconds, fused
kernels and loops of each row's loss, loss + gradient and whole step.

``benchmarks/perf_svi.py`` runs :func:`measure` as its ``latent`` part and
:func:`compile_anatomy` as its ``compile_anatomy`` part, so the
numbers land in ``benchmarks/results/perf_svi.json`` and ``docs/performance.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np


def _data(n_seq: int, T: int, d_y: int, d_u: int, seed: int = 0):
    from rgp_zoo.data import Sequence, SequenceBatch

    rng = np.random.default_rng(seed)
    t = np.arange(T)[:, None]
    seqs = []
    for i in range(n_seq):
        freq = rng.uniform(0.02, 0.1, size=(1, d_y + d_u))
        phase = rng.uniform(0, 2 * np.pi, size=(1, d_y + d_u))
        x = np.sin(2 * np.pi * freq * t + phase) + 0.05 * rng.standard_normal(
            (T, d_y + d_u)
        )
        seqs.append(Sequence(x[:, :d_y], x[:, d_y:], name=f"synthetic{i}"))
    return SequenceBatch(seqs)


def _time_fit(arch, train, config, steps: int, batch_size: int) -> dict[str, float]:
    from rgp_zoo.infer import fit as fit_module
    from rgp_zoo.infer.config import Stage, TrainConfig
    from rgp_zoo.infer.svi_setup import clear_step_cache

    clear_step_cache()
    marks: list[float] = []
    seen: set[int] = set()

    def callback(step: int, elbo: float) -> None:
        chunk = step // 50
        if chunk not in seen:  # first call of a chunk = its end on the host
            seen.add(chunk)
            marks.append(time.perf_counter())

    t0 = time.perf_counter()
    fitted = fit_module.fit_svi(
        arch,
        train,
        config,
        TrainConfig(
            stages=(Stage(steps=steps, learning_rate=1e-3),), batch_size=batch_size
        ),
        callback=callback,
    )
    total = time.perf_counter() - t0
    per_step = np.diff(marks) / 50.0 if len(marks) > 1 else np.array([np.nan])
    first_chunk = marks[0] - t0 if marks else total
    steps_s = float(np.median(per_step)) * steps
    return {
        "ms_step": 1000.0 * float(np.median(per_step)),
        "ms_step_min": 1000.0 * float(np.min(per_step)),
        "compile_s": fitted.compile_seconds,
        "init_s": max(
            first_chunk - fitted.compile_seconds - 49 * float(np.median(per_step)), 0.0
        ),
        "total_s": total,
        "chunks": len(per_step),
        "steps_s": steps_s,
    }


D_Y, D_U, LAG, M, D_H, T_SUB, B = 62, 6, 20, 100, 2, 50, 10
SIZES = {"d_y": D_Y, "d_u": D_U, "lags": LAG, "m": M, "d_h": D_H, "t_sub": T_SUB, "b": B}
NARX_LABEL = "gp_narx (B = 500 windows)"


def configurations() -> dict[str, tuple[str, object, int]]:
    """Row label -> (architecture, config, batch size) at the thesis sizes."""
    from rgp_zoo.gp.layer import SparseGPConfig
    from rgp_zoo.models.gp_narx import Config as NARXConfig
    from rgp_zoo.models.gp_ssm import Config as SSMConfig
    from rgp_zoo.models.latent_rgp import Config as LatentConfig
    from rgp_zoo.models.recognition import EncoderConfig, RecognitionConfig

    gp = SparseGPConfig(num_inducing=M)
    rows: dict[str, tuple[str, object, int]] = {
        NARX_LABEL: (
            "gp_narx",
            NARXConfig(lag_y=LAG, lag_u=LAG, gp=SparseGPConfig(num_inducing=M)),
            B * T_SUB,
        )
    }
    for kind in ("control", "window", "gru"):
        rows[f"latent_rgp 4.2a ({kind})"] = (
            "latent_rgp",
            LatentConfig(
                latent_dim=D_H,
                lag_h=LAG,
                lag_y=LAG,
                lag_u=LAG,
                subsequence_length=T_SUB,
                transition=gp,
                emission=gp,
                recognition=RecognitionConfig(kind=kind),
            ),
            B,
        )
    rows["latent_rgp 4.2b (gru)"] = (
        "latent_rgp",
        LatentConfig(
            latent_dim=D_H,
            lag_h=LAG,
            lag_u=LAG,
            observation_history=False,
            subsequence_length=T_SUB,
            transition=gp,
            emission=gp,
            recognition=RecognitionConfig(kind="gru"),
        ),
        B,
    )
    rows["gp_ssm D_x=64"] = (
        "gp_ssm",
        SSMConfig(
            latent_dim=D_Y + 2,
            use_control=True,
            subsequence_length=T_SUB,
            gp=gp,
            encoder=EncoderConfig(window=10),
        ),
        B,
    )
    return rows


ROUNDS, STEPS_PER_ROUND = 6, 20


def prepared(label: str, train, **options):  # noqa: ANN001, ANN003, ANN201
    """:func:`~rgp_zoo.infer.svi_setup.prepare_svi` of configuration ``label`` on
    ``train`` (``options``: its keyword options, e.g. ``max_packed_size``)."""
    from rgp_zoo.infer.config import TrainConfig
    from rgp_zoo.infer.svi_setup import prepare_svi
    from rgp_zoo.models import get_architecture

    name, cfg, batch = configurations()[label]
    arch = get_architecture(name)
    return prepare_svi(arch, arch.training_data(train, cfg), cfg,
                       TrainConfig(batch_size=batch), seed=0, **options)


def _interleaved_ms(
    setups: dict[str, object], rounds: int, steps: int
) -> tuple[dict[str, list[float]], dict[str, float]]:
    """ms per step of each prepared step, in rounds that alternate the rows, and
    each row's loss after its last step.

    The machines are shared and their speed drifts over minutes, so rows timed one
    after another are not comparable; within a round every row sees the same
    conditions, and the per-round ratios are what ``x NARX`` reports. Every row
    steps through the same keys and minibatch schedule from its setup's state
    (which the step donates).
    """
    from rgp_zoo.infer.minibatch import batch_schedule

    state = {}
    for label, setup in setups.items():
        sched = batch_schedule(setup.n_total, setup.batch_size, rounds * steps, 1)
        keys = np.asarray(jax.random.split(jax.random.PRNGKey(1), rounds * steps))
        # no frozen sites, the mask fit_svi builds, so the cached step is reused
        state[label] = [setup.state, setup.opt_state, sched, keys, setup.freeze_mask()]
    out: dict[str, list[float]] = {label: [] for label in setups}
    losses: dict[str, float] = {}
    for r in range(rounds):
        for label, setup in setups.items():
            up, opt, sched, keys, mask = state[label]
            t0 = time.perf_counter()
            for i in range(r * steps, (r + 1) * steps):
                up, opt, loss = setup.step(up, opt, keys[i], setup.data, sched[i], 1e-3,
                                           mask, setup.transforms)
            loss.block_until_ready()
            out[label].append(1000.0 * (time.perf_counter() - t0) / steps)
            state[label][:2] = [up, opt]
            losses[label] = float(loss)
    return out, losses


def measure(steps: int = 200, only: tuple[str, ...] = ()) -> list[dict]:
    """Time every configuration (or those in ``only``) in this process.

    Each row is first fitted once through :func:`~rgp_zoo.infer.fit.fit_svi` for
    its compile and set-up times (``steps`` steps); then the compiled steps (from
    the step cache: nothing recompiles) are timed in interleaved rounds
    (:func:`_interleaved_ms`). Returns one dict per row: ``label``, ``ms_step``
    (median over rounds), ``ms_step_min``, ``compile_s``, ``init_s``, ``x_narx``
    (median over rounds of the row's ms/step over the GP-NARX row's in that round).
    """
    from rgp_zoo.models import get_architecture

    train = _data(4, 300, D_Y, D_U)
    out, setups = [], {}
    for label, (name, cfg, batch) in configurations().items():
        if only and label not in only and label != NARX_LABEL:
            continue
        res = _time_fit(get_architecture(name), train, cfg, steps, batch)
        setups[label] = prepared(label, train)
        out.append({"label": label, **res, "fit_ms_step": res["ms_step"]})
    rounds, _ = _interleaved_ms(setups, ROUNDS, STEPS_PER_ROUND)
    ref = np.asarray(rounds[NARX_LABEL])
    for r in out:
        ms = np.asarray(rounds[r["label"]])
        r["ms_step"], r["ms_step_min"] = float(np.median(ms)), float(np.min(ms))
        r["x_narx"] = float(np.median(ms / ref))
        r["rounds"] = len(ms)
    return out


def timed_compile(lowered, options: dict | None = None):  # noqa: ANN001, ANN201
    """The executable of ``lowered`` (XLA ``compiler_options``: ``options``) and its
    XLA compile seconds, fused kernels and while loops."""
    jax.clear_caches()  # an executable compiled earlier in this process is reused
    t0 = time.perf_counter()
    compiled = lowered.compile(compiler_options=options)
    seconds = time.perf_counter() - t0
    hlo = compiled.as_text()
    return compiled, {"compile_s": seconds, "fusions": hlo.count(" fusion("),
                      "loops": hlo.count(" while(")}


def lowered_step(setup):  # noqa: ANN001, ANN201
    """``setup.step`` traced and lowered (not compiled) for its first minibatch, with
    nothing frozen: what the AOT comparisons compile."""
    from rgp_zoo.infer.minibatch import batch_schedule

    idx = batch_schedule(setup.n_total, setup.batch_size, 1, 1)[0]
    return setup.step.trace(setup.state, setup.opt_state, jax.random.PRNGKey(0),
                            setup.data, idx, 1e-3, setup.freeze_mask(),
                            setup.transforms).lower()


def _xla_compile(fn, *args) -> dict[str, float]:  # noqa: ANN001
    """:func:`timed_compile`'s numbers for ``jit(fn)`` (traced and lowered first,
    not timed)."""
    return timed_compile(jax.jit(fn).trace(*args).lower())[1]


ANATOMY_PARTS = ("loss", "loss + grad", "step", "unpacked step")
ANATOMY_ROUNDS, ANATOMY_STEPS = 6, 10


def compile_anatomy(only: tuple[str, ...] = ()) -> list[dict]:
    """Where a step's compile time goes, per configuration (or those in ``only``).

    Four programs are compiled ahead of time from the same inputs: the loss
    (:func:`~rgp_zoo.infer.svi_setup.svi_loss`) alone, the loss and its gradient, the
    whole step (gradient and Adam over the packed parameter state,
    :mod:`rgp_zoo._fast.packing`) and the same step with nothing packed (Adam
    over every parameter array on its own). Only the XLA compile is timed (the
    trace and lowering before it are not). Then the two steps run in interleaved
    rounds (:func:`_interleaved_ms`). Returns one dict per row: ``label``,
    ``leaves`` (parameter arrays), ``step_arrays`` (arrays of the packed state),
    ``packed_x`` (median over rounds of the packed step's ms over the unpacked
    one's), and per program ``compile_s``, ``fusions`` (fused kernels of the
    optimised program) and ``loops`` (its while loops: scans, and on CPU every
    threefry random draw).
    """
    from numpyro.infer import TraceMeanField_ELBO

    from rgp_zoo.infer.minibatch import batch_schedule
    from rgp_zoo.infer.svi_setup import svi_loss
    from rgp_zoo.models import get_architecture

    train = _data(4, 300, D_Y, D_U)
    out = []
    for label, (name, cfg, _) in configurations().items():
        if only and label not in only:
            continue
        arch = get_architecture(name)
        setup = prepared(label, train)
        idx = batch_schedule(setup.n_total, setup.batch_size, 1, 1)[0]
        minibatch = {k: jnp.take(v, idx, axis=0) for k, v in setup.data.items()}
        loss = svi_loss(arch, cfg, setup.n_total, TraceMeanField_ELBO())
        key = jax.random.PRNGKey(0)
        uparams = setup.unpack(setup.state)
        loss_args = (uparams, key, minibatch, setup.transforms)
        row = {"label": label, "leaves": len(jax.tree.leaves(uparams)),
               "step_arrays": len(setup.state)}
        row["loss"] = _xla_compile(loss, *loss_args)
        row["loss + grad"] = _xla_compile(jax.value_and_grad(loss), *loss_args)
        runs = {"step": setup, "unpacked step": prepared(label, train, max_packed_size=0)}
        for part, s in runs.items():
            compiled, row[part] = timed_compile(lowered_step(s))
            runs[part] = dataclasses.replace(s, step=compiled)
        ms, _ = _interleaved_ms(runs, ANATOMY_ROUNDS, ANATOMY_STEPS)
        row["packed_x"] = float(np.median(np.asarray(ms["step"])
                                          / np.asarray(ms["unpacked step"])))
        out.append(row)
    return out


def anatomy_table(rows: list[dict]) -> str:
    """Markdown table of :func:`compile_anatomy`'s rows."""
    parts = [p for p in ANATOMY_PARTS if all(p in r for r in rows)]
    head = " | ".join(f"{p}: compile s / fusions / loops" for p in parts)
    ratio = all("packed_x" in r for r in rows)
    lines = [f"| configuration | parameter arrays (packed) | {head} "
             + ("| ms/step packed / unpacked " if ratio else "")
             + "| ms per fusion (step) |",
             "|---|---|" + "---|" * (len(parts) + ratio) + "---|"]
    for r in rows:
        cells = " | ".join(
            f"{r[p]['compile_s']:.1f} / {r[p]['fusions']} / {r[p]['loops']}"
            for p in parts
        )
        if ratio:
            cells += f" | {r['packed_x']:.2f}"
        per = 1000.0 * r["step"]["compile_s"] / max(r["step"]["fusions"], 1)
        arrays = f"{r['leaves']} ({r['step_arrays']})" if "step_arrays" in r else \
            str(r["leaves"])
        lines.append(f"| {r['label']} | {arrays} | {cells} | {per:.0f} |")
    return "\n".join(lines)


def latent_table(rows: list[dict]) -> str:
    """Markdown table of :func:`measure`'s rows."""
    lines = [
        "| configuration | ms/step (median) | ms/step (min) | x NARX | compile s "
        "| init s |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['label']} | {r['ms_step']:.1f} | {r['ms_step_min']:.1f} | "
            f"{r['x_narx']:.2f} | {r['compile_s']:.1f} | {r['init_s']:.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--steps",
        type=int,
        default=200,
        help="SVI steps per configuration (chunks of 50)",
    )
    parser.add_argument("--float32", action="store_true", help="time in float32")
    parser.add_argument("--only", default="", help="comma-separated row labels")
    parser.add_argument("--anatomy", action="store_true",
                        help="where compile time goes (compile_anatomy) instead")
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", not args.float32)
    from rgp_zoo.runtime import tune_allocator
    tune_allocator()  # program entry: keep freed buffers (docs/performance.md)
    only = tuple(s.strip() for s in args.only.split(",") if s.strip())
    device = jax.devices()[0]
    print(
        f"# rgp_zoo perf_latent: {platform.node()} · {device.platform} "
        f"({device.device_kind}) · jax {jax.__version__} · "
        f"{'float32' if args.float32 else 'float64'} · {args.steps} steps/config"
    )
    print(
        f"# sizes: D_y={D_Y}, D_u={D_U}, lags={LAG}, M={M}, D_h={D_H}, "
        f"B={B} subsequences of {T_SUB}"
    )
    if args.anatomy:
        print(anatomy_table(compile_anatomy(only)), flush=True)
    else:
        print(latent_table(measure(args.steps, only)), flush=True)


if __name__ == "__main__":
    main()
