"""The skeleton GP-NARX step (thesis V1/V3): the library's layer stack vs a loop.

The fully observed thesis variants are 29 GP-NARX layers, one per CMU joint.
``SkeletonNARX.model`` evaluates them as one stack of padded layers
(:mod:`rgp_zoo.gp.stack`, the default since it compiles in a tenth of the time);
the reference timed here is the layout it replaced, a Python loop of per-joint
GP-NARX layers (:class:`LoopedSkeleton`). Both steps are built by
:func:`rgp_zoo.infer.svi_setup.prepare_svi` and timed in this process on the same
data; their ELBOs at the same parameters must agree to 1e-10 (relative), so the
comparison is of one computation. *compile s* is the first step less a median
step (trace and XLA compile); *XLA s* and *fusions* come from compiling the
lowered step ahead of time.

Thesis sizes: 62 channels in 29 joints of 6 (root), 3 (ten joints), 2 (eight) and
1 (ten) dofs as in the CMU skeleton, a chain hierarchy, lags 20, M = 100, mean-field
q(u), analytic estimator, full batch of 328 windows (CMU walk's four training
sequences), float64. Data are synthetic smooth sequences of those shapes.

    python benchmarks/perf_skeleton.py [--reps 30]

``benchmarks/perf_svi.py`` runs :func:`measure` as its ``skeleton`` part.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax
import numpy as np

#: dofs per joint, CMU order of sizes: 1 joint of 6, 10 of 3, 8 of 2, 10 of 1
JOINT_DOFS = (6,) + (3,) * 10 + (2,) * 8 + (1,) * 10
LAG, M, WINDOWS_PER_SEQ, N_SEQ = 20, 100, 82, 4  # 4 x 82 = 328 windows
SIZES = {"joints": len(JOINT_DOFS), "d_y": sum(JOINT_DOFS), "lags": LAG, "m": M,
         "windows": WINDOWS_PER_SEQ * N_SEQ}


def _data():  # noqa: ANN202
    from rgp_zoo.data import Sequence, SequenceBatch

    names = tuple(
        f"j{j:02d}.d{k}" for j, dofs in enumerate(JOINT_DOFS) for k in range(dofs)
    )
    rng = np.random.default_rng(0)
    T = WINDOWS_PER_SEQ + LAG
    t = np.arange(T)[:, None]
    seqs = []
    for i in range(N_SEQ):
        freq = rng.uniform(0.02, 0.1, size=(1, len(names) + 6))
        x = np.sin(2 * np.pi * freq * t + rng.uniform(0, 6.3, size=freq.shape))
        x = x + 0.05 * rng.standard_normal(x.shape)
        seqs.append(Sequence(x[:, : len(names)], x[:, len(names):], name=f"s{i}",
                             y_names=names))
    return SequenceBatch(seqs)


class _Looped:
    """Mixin: the per-joint layout the stack replaced (reference for timing only).

    Training data ``X/<joint>``, ``Y/<joint>`` and sites ``joint/<joint>/...``:
    each joint is :class:`rgp_zoo.models.gp_narx.GPNARX`'s model and guide under
    ``scope(prefix=f"joint/{joint}")``.
    """

    def training_data(self, train, config):  # noqa: ANN001, ANN201, D102
        data = super().training_data(train, config)
        st = self.structure(train[0].y_names, config)
        out = {}
        for j, joint in enumerate(st.names):
            out[f"X/{joint}"], out[f"Y/{joint}"] = self.joint_windows(data, j)
        return out

    def batch_axis(self, name):  # noqa: ANN001, ANN201, D102 - windows first
        return 0

    @staticmethod
    def _joints(batch):  # noqa: ANN001, ANN205
        return [k[2:] for k in batch if k.startswith("X/")]

    def n_obs(self, data, config):  # noqa: ANN001, ANN201, D102
        return int(sum(v.size for k, v in data.items() if k.startswith("Y/")))

    def init_params(self, data, config, seed):  # noqa: ANN001, ANN201, D102
        from rgp_zoo.models import narx_skeleton as sk

        init = {}
        for joint in self._joints(data):
            sub = sk._NARX.init_params(
                {"X": data[f"X/{joint}"], "Y": data[f"Y/{joint}"]},
                sk._joint_config(config), seed)
            init.update({f"joint/{joint}/{k}": v for k, v in sub.items()})
        return init

    def _each(self, method, batch, config, n_total):  # noqa: ANN001, ANN202
        import numpyro

        from rgp_zoo.models import narx_skeleton as sk

        for joint in self._joints(batch):
            with numpyro.handlers.scope(prefix=f"joint/{joint}"):
                getattr(sk._NARX, method)(
                    {"X": batch[f"X/{joint}"], "Y": batch[f"Y/{joint}"]},
                    config=sk._joint_config(config), n_total=n_total)

    def model(self, batch, *, config, n_total):  # noqa: ANN001, ANN201, D102
        self._each("model", batch, config, n_total)

    def guide(self, batch, *, config, n_total):  # noqa: ANN001, ANN201, D102
        self._each("guide", batch, config, n_total)


def _looped():  # noqa: ANN202
    from rgp_zoo.models.narx_skeleton import SkeletonNARX

    class LoopedSkeleton(_Looped, SkeletonNARX):
        """The per-joint loop of GP-NARX layers."""

    return LoopedSkeleton()


ROUNDS = 6
#: the stack counts timed (``Config.stacks``)
STACKS = (1, 2, 3, 4)


def _prepared(arch, data, cfg):  # noqa: ANN001, ANN202
    """The step of ``arch`` on ``data``, compiled: (setup, run, first-step seconds,
    prepare seconds, AOT stats of the lowered step, initial constrained params)."""
    import jax.numpy as jnp
    from perf_latent import lowered_step, timed_compile

    from rgp_zoo.infer.config import Stage, TrainConfig
    from rgp_zoo.infer.svi_setup import clear_step_cache, prepare_svi

    clear_step_cache()
    t0 = time.perf_counter()
    setup = prepare_svi(arch, data, cfg,
                        TrainConfig(stages=(Stage(steps=1, learning_rate=1e-3),)), seed=0)
    prepare_s = time.perf_counter() - t0
    # host copies: the step donates the state's buffers
    init = {k: np.asarray(v) for k, v in setup.constrain(setup.state).items()}
    aot = timed_compile(lowered_step(setup))[1]
    mask = setup.freeze_mask()
    key, idx = jax.random.PRNGKey(0), jnp.zeros((0,), jnp.int32)
    state = [setup.state, setup.opt_state]

    def run(steps: int) -> float:
        t0 = time.perf_counter()
        for _ in range(steps):
            state[0], state[1], loss = setup.step(state[0], state[1], key, setup.data,
                                                  idx, 1e-3, mask, setup.transforms)
        loss.block_until_ready()
        return (time.perf_counter() - t0) / steps

    jax.clear_caches()  # the AOT compile above must not serve the first call
    first = run(1)
    return setup, run, first, prepare_s, aot, init


def measure(reps: int = 30) -> list[dict]:
    """The stacked (library) and looped (reference) steps for V1 and V3 couplings.

    Each step is compiled (first call timed) and then run in :data:`ROUNDS`
    interleaved rounds of ``reps // ROUNDS`` steps. Returns one dict per
    (variant, implementation): ``label``, ``ms_step`` / ``ms_step_min`` (median /
    minimum over rounds), ``compile_s`` (first step less the median step),
    ``prepare_s`` (the eager set-up: first trace, initialisation), ``xla_s`` and
    ``fusions`` (AOT compile of the lowered step), and on the stacked row
    ``speedup`` (median over rounds of looped over stacked ms) and
    ``elbo_rel_diff`` (the two ELBOs at the stack's initial parameters).
    """
    from rgp_zoo.models import get_architecture
    from rgp_zoo.models.narx_skeleton import DEFAULT_GP, Config

    train = _data()
    stacked, looped = get_architecture("gp_narx_skeleton"), _looped()
    st = stacked.structure(train[0].y_names, Config(gp=DEFAULT_GP, hierarchy="chain"))
    default_stacks = Config().stacks
    rows = []
    for variant, coupling, lag_u in (("V1", "independent", 0),
                                     ("V3", "parent_and_root", LAG)):
        cfg = Config(lag_y=LAG, lag_u=lag_u, coupling=coupling, hierarchy="chain",
                     gp=DEFAULT_GP)
        out = {}
        for name, arch, c in (
            *((f"{k} stack{'s' if k > 1 else ''}", stacked,
               dataclasses.replace(cfg, stacks=k)) for k in STACKS),
            ("looped", looped, cfg),
        ):
            data = arch.training_data(train, c)
            setup, run, first, prepare_s, aot, init = _prepared(arch, data, c)
            out[name] = {"setup": setup, "run": run, "arch": arch, "init": init,
                         "first": first, "prepare_s": prepare_s, "aot": aot, "ms": [],
                         "config": c}
        per_round = max(reps // ROUNDS, 1)
        for _ in range(ROUNDS):
            for r in out.values():
                r["ms"].append(1e3 * r["run"](per_round))
        # the two ELBOs at the stack's initial parameters, in each one's layout
        # the ELBOs at the one-stack initial parameters, in each one's layout
        key = jax.random.PRNGKey(0)
        d_u = train[0].D_u if cfg.uses_control else 0
        one = out["1 stack"]
        joints = stacked.joint_params(one["init"], st, one["config"], d_u)
        elbo = {}
        for name, r in out.items():
            if name == "looped":
                p = {f"joint/{b}/{k}": v for b, view in joints.items()
                     for k, v in view.items()}
            else:
                p = stacked.stack_joint_params(joints, st, r["config"], d_u)
            elbo[name] = float(r["setup"].elbo.loss(
                key, p, r["arch"].model, r["arch"].guide, r["setup"].data,
                config=r["config"], n_total=r["setup"].n_total))
        for name, r in out.items():
            ms = np.asarray(r["ms"])
            default = name != "looped" and r["config"].stacks == default_stacks
            row = {"label": f"{variant} {name}" + (" (default)" if default else ""),
                   "ms_step": float(np.median(ms)), "ms_step_min": float(np.min(ms)),
                   "compile_s": r["first"] - float(np.median(ms)) / 1e3,
                   "prepare_s": r["prepare_s"], "xla_s": r["aot"]["compile_s"],
                   "fusions": r["aot"]["fusions"], "elbo0": elbo[name]}
            if name != "looped":
                row["speedup"] = float(np.median(np.asarray(out["looped"]["ms"]) / ms))
                row["elbo_rel_diff"] = abs(elbo[name] - elbo["looped"]) / abs(
                    elbo["looped"])
            rows.append(row)
    return rows


def skeleton_table(rows: list[dict]) -> str:
    """Markdown table of :func:`measure`'s rows."""
    lines = [
        "| configuration | ms/step (median) | ms/step (min) | compile s | XLA s "
        "| fusions | prepare s | speed-up | ELBO rel. diff |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        sp = f"{r['speedup']:.2f}x" if "speedup" in r else ""
        diff = f"{r['elbo_rel_diff']:.1e}" if "elbo_rel_diff" in r else ""
        lines.append(
            f"| {r['label']} | {r['ms_step']:.1f} | {r['ms_step_min']:.1f} | "
            f"{r['compile_s']:.1f} | {r['xla_s']:.1f} | {r['fusions']} | "
            f"{r['prepare_s']:.1f} | {sp} | {diff} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=30, help="timed steps per row")
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", True)
    from rgp_zoo.runtime import tune_allocator
    tune_allocator()  # program entry: keep freed buffers (docs/performance.md)
    rows = measure(args.reps)
    print(f"skeleton GP-NARX at thesis sizes ({SIZES}), float64:")
    print(skeleton_table(rows))
    bad = [r for r in rows if r.get("elbo_rel_diff", 0.0) > 1e-10]
    if bad:
        raise SystemExit(f"stacked and looped ELBOs differ: {bad}")


if __name__ == "__main__":
    main()
