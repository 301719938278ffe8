"""Milliseconds per SVI step of the skeleton GP-NARX (thesis V1/V3): looped vs stacked.

The fully observed thesis variants are 29 GP-NARX layers, one per CMU joint.
``SkeletonNARX.model`` is a Python loop of per-joint GP-NARX layers (the default);
the alternative timed here evaluates the joints with equal output counts as one
stack (:func:`stacked_layers.stacked_sparse_gp_model`, beside this file). Both steps are built
by :func:`rgp_zoo.infer.fit.prepare_svi` and timed in this process on the same
data and parameters; their ELBOs at the initial parameters must agree to 1e-10
(relative), so the comparison is of one computation.

Thesis sizes: 62 channels in 29 joints of 6 (root), 3 (ten joints), 2 (eight) and
1 (ten) dofs as in the CMU skeleton, a chain hierarchy, lags 20, M = 100, mean-field
q(u), analytic estimator, full batch of 328 windows (CMU walk's four training
sequences), float64. Data are synthetic smooth sequences of those shapes.

    python benchmarks/perf_skeleton.py [--reps 30]

``benchmarks/perf_svi.py`` runs :func:`measure` as its ``skeleton`` part.
"""

from __future__ import annotations

import argparse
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


def _stacked():  # noqa: ANN202
    """The alternative: joints of equal output count as one stack of layers."""
    import jax.numpy as jnp
    import numpyro

    from stacked_layers import stacked_sparse_gp_model
    from rgp_zoo.gp.likelihoods import gaussian_expected_log_lik, noise_variance
    from rgp_zoo.models import narx_skeleton as sk

    def groups(batch):  # noqa: ANN001, ANN202
        out: dict[int, list[str]] = {}
        for joint in sk._joint_names(batch):
            out.setdefault(batch[f"Y/{joint}"].shape[-1], []).append(joint)
        return out

    class StackedSkeleton(sk.SkeletonNARX):
        def model(self, batch, *, config, n_total):  # noqa: ANN001, ANN202, D102
            for P, members in groups(batch).items():
                mean, var_sum = stacked_sparse_gp_model(
                    [batch[f"X/{j}"] for j in members],
                    [f"joint/{j}/f" for j in members], d_out=P, config=config.gp,
                )
                noise = []
                for j in members:
                    with numpyro.handlers.scope(prefix=f"joint/{j}"):
                        noise.append(noise_variance("noise", P, config.init_noise,
                                                    config.min_noise))
                noise = jnp.stack(noise)
                Y = jnp.stack([batch[f"Y/{j}"].T for j in members])
                ell = gaussian_expected_log_lik(Y, mean, 0.0, noise[..., None])
                with numpyro.handlers.scale(scale=n_total / Y.shape[-1]):
                    numpyro.factor(f"joints_p{P}/ell",
                                   jnp.sum(ell) - 0.5 * jnp.sum(var_sum / noise))

        def guide(self, batch, *, config, n_total):  # noqa: ANN001, ANN202, D102
            jc = sk._joint_config(config)
            for joint in (j for m in groups(batch).values() for j in m):
                with numpyro.handlers.scope(prefix=f"joint/{joint}"):
                    sk._NARX.guide(sk._joint_batch(batch, joint), config=jc,
                                   n_total=n_total)

    return StackedSkeleton()


def _timed_steps(arch, data, cfg, reps: int) -> dict:  # noqa: ANN001
    import jax.numpy as jnp

    from rgp_zoo.infer.config import Stage, TrainConfig
    from rgp_zoo.infer.fit import clear_step_cache, prepare_svi

    clear_step_cache()
    setup = prepare_svi(arch, data, cfg, TrainConfig(stages=(Stage(steps=1, learning_rate=1e-3),)), seed=0)
    mask = setup.freeze_mask()
    up, st = setup.state, setup.opt_state
    key, idx = jax.random.PRNGKey(0), jnp.zeros((0,), jnp.int32)
    elbo = float(setup.elbo.loss(key, setup.constrain(up), arch.model, arch.guide,
                                 setup.data, config=cfg, n_total=setup.n_total))
    t0 = time.perf_counter()
    up, st, loss = setup.step(up, st, key, setup.data, idx, 1e-3, mask,
                              setup.transforms)
    loss.block_until_ready()
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        up, st, loss = setup.step(up, st, key, setup.data, idx, 1e-3, mask,
                                  setup.transforms)
        loss.block_until_ready()
        times.append(time.perf_counter() - t0)
    return {"ms_step": 1e3 * float(np.median(times)),
            "ms_step_min": 1e3 * float(np.min(times)), "compile_s": compile_s,
            "elbo0": elbo}


def measure(reps: int = 30) -> list[dict]:
    """Stacked and looped steps for V1 and V3 couplings, interleaved per variant.

    Returns one dict per (variant, implementation): ``label``, ``ms_step``,
    ``ms_step_min``, ``compile_s``, ``speedup`` (looped ms over stacked ms, on the
    stacked row) and ``elbo_rel_diff`` (stacked vs looped ELBO at the same params).
    """
    from rgp_zoo.models import get_architecture
    from rgp_zoo.models.narx_skeleton import DEFAULT_GP, Config

    train = _data()
    looped, stacked = get_architecture("gp_narx_skeleton"), _stacked()
    rows = []
    for variant, coupling, lag_u in (("V1", "independent", 0),
                                     ("V3", "parent_and_root", LAG)):
        cfg = Config(lag_y=LAG, lag_u=lag_u, coupling=coupling, hierarchy="chain",
                     gp=DEFAULT_GP)
        data = stacked.training_data(train, cfg)
        ref = _timed_steps(looped, data, cfg, reps)
        new = _timed_steps(stacked, data, cfg, reps)
        rel = abs(new["elbo0"] - ref["elbo0"]) / abs(ref["elbo0"])
        rows.append({"label": f"{variant} looped (default)", **ref})
        rows.append({"label": f"{variant} stacked", **new,
                     "speedup": ref["ms_step"] / new["ms_step"], "elbo_rel_diff": rel})
    return rows


def skeleton_table(rows: list[dict]) -> str:
    """Markdown table of :func:`measure`'s rows."""
    lines = [
        "| configuration | ms/step (median) | ms/step (min) | compile s | speed-up "
        "| ELBO rel. diff |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        sp = f"{r['speedup']:.2f}x" if "speedup" in r else ""
        diff = f"{r['elbo_rel_diff']:.1e}" if "elbo_rel_diff" in r else ""
        lines.append(
            f"| {r['label']} | {r['ms_step']:.1f} | {r['ms_step_min']:.1f} | "
            f"{r['compile_s']:.1f} | {sp} | {diff} |"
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
