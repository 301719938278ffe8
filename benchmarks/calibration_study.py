"""Calibration of GP-NARX free simulation on CMU walking and jogging (issue 7).

Under the honest protocol (each test sequence normalised with the *training*
statistics, 20 true seed frames, scores over the simulated frames only) this
fits a GP-NARX preset and reports, per test sequence, the 90 % interval coverage
and the calibration error (mean |coverage − level| over 0.5, 0.8, 0.9, 0.95),
then separates the usual suspects:

* **noise level** — the learned noise variance σ² (median over outputs) against
  the teacher-forced one-step squared error of the posterior mean, and the 90 %
  coverage of the *one-step* predictive ``q(f(x_t)) + σ²`` at the true windows;
  good one-step coverage with poor free-simulation coverage rules out "σ² learned
  too small" as the main cause;
* **correlation of f across steps** — three samplers of the same fitted model:
  ``path u`` (the default: each path draws ``u ~ q(u)`` once, then ``f | u`` per
  step), ``step u`` (u redrawn at every step, i.e. per-step marginal sampling
  that ignores the correlation of f across steps) and ``mean u`` (u fixed at its
  posterior mean: only the conditional and noise spread remain);
* **coverage against horizon** — steps 1–10, 11–30, 31–100 and > 100 after the
  seed, to see whether under-coverage grows with the rollout;
* **normalisation** — coverage of the same model under the thesis convention
  (each test sequence normalised with its own statistics);
* **a fix, cross-validated** — a spread factor ``c`` (paths rescaled about their
  mean, ``ŷ + c (y_s − ŷ)``) fitted by leave-one-sequence-out on the *training*
  sequences (fit on three, free-simulate the fourth) to give 90 % coverage there,
  then applied unchanged to the test sequences (``rgp_zoo.metrics.recalibration``;
  ``Prediction.with_spread(c)`` applies it to any forecast).

Writes ``benchmarks/results/calibration_study.json`` and ``docs/calibration.md``.

    python benchmarks/calibration_study.py --data-dir ../shared/data [--preset narx_mocap]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "calibration_study.json"
DOC = ROOT / "docs" / "calibration.md"
LEVELS = (0.5, 0.8, 0.9, 0.95)
HORIZON_BINS = ((1, 10), (11, 30), (31, 100), (101, 10**6))
SAMPLERS = ("path u", "step u", "mean u")


def coverage(samples: np.ndarray, truth: np.ndarray, level: float = 0.9) -> float:
    """Central-interval coverage of ``truth (T, D)`` under ``samples (S, T, D)``."""
    from rgp_zoo.metrics.calibration import interval_coverage

    return interval_coverage(samples, truth, (level,))[level]


def simulate(fitted, seq, sampler: str, num_paths: int, seed: int) -> np.ndarray:  # noqa: ANN001
    """Simulated part ``(S, H, D)`` of a free simulation with the named sampler.

    ``path u`` is the model's own forecast (``fitted.predict``, GP-NARX's forecast
    mode); ``step u`` and ``mean u`` are the two diagnostic alternatives, written
    here on the same layer posterior and rollout.
    """
    from rgp_zoo.gp.posterior import layer_posterior
    from rgp_zoo.infer.rollout import control_windows, narx_rollout

    cfg, L = fitted.config, 20
    if sampler == "path u":
        pred = fitted.predict(seq, seed_length=L, horizon=seq.T - L,
                              num_paths=num_paths, seed=seed)
        return pred.samples[:, L:]
    if sampler not in SAMPLERS:
        raise ValueError(f"unknown sampler {sampler!r}; valid: {list(SAMPLERS)}")
    P = seq.D_y
    post = layer_posterior(fitted.params, "f", P, cfg.gp)
    noise = jnp.asarray(fitted.params["noise"]) + cfg.min_noise
    u_win = jnp.asarray(control_windows(seq, cfg.lag_u, L, seq.T - L))
    seed_y = jnp.asarray(seq.y[L - cfg.lag_y : L])
    k_roll = jax.random.split(jax.random.PRNGKey(seed))[1]
    a_mean = post.alpha(post.q.loc)  # (P, M), α of q's mean
    alpha = jnp.broadcast_to(a_mean, (num_paths,) + a_mean.shape)

    def step(x, k, t):  # noqa: ANN001, ANN202
        if sampler == "step u":
            k, k_u = jax.random.split(k)
            a = post.sample_alpha(k_u, num_paths)
        else:
            a = alpha
        mean, var = post.f_given_u(x, a)
        return mean + jnp.sqrt(var + noise) * jax.random.normal(k, mean.shape, mean.dtype)

    return np.asarray(jax.jit(lambda key: narx_rollout(step, seed_y, u_win, key, num_paths))(k_roll))


def one_step(fitted, seq, num_draws: int = 200, seed: int = 0) -> dict[str, float]:  # noqa: ANN001
    """Teacher-forced one-step predictive at the true windows of ``seq``."""
    from rgp_zoo.data.windows import narx_windows
    from rgp_zoo.gp.posterior import layer_posterior

    cfg = fitted.config
    X, Y = narx_windows(seq, cfg.lag_y, cfg.lag_u)
    post = layer_posterior(fitted.params, "f", seq.D_y, cfg.gp)
    noise = np.asarray(fitted.params["noise"]) + cfg.min_noise
    k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
    alpha = post.sample_alpha(k1, num_draws)  # (S, P, M)

    def per_window(x):  # noqa: ANN001, ANN202
        mean, var = post.f_given_u(jnp.broadcast_to(x, (num_draws, x.shape[-1])), alpha)
        return mean, var

    mean, var = jax.lax.map(per_window, jnp.asarray(X))  # (N, S, P)
    mean, var = np.asarray(mean), np.asarray(var)
    eps = np.asarray(jax.random.normal(k2, mean.shape, mean.dtype))
    draws = mean + np.sqrt(var + noise) * eps  # (N, S, P)
    mu = mean.mean(axis=1)
    return {
        "noise_var_median": float(np.median(noise)),
        "one_step_mse": float(np.mean((mu - Y) ** 2)),
        "one_step_coverage_90": coverage(np.swapaxes(draws, 0, 1), Y),
    }


def horizon_coverage(samples: np.ndarray, truth: np.ndarray) -> list[float]:
    """90 % coverage per bin of steps after the seed (NaN for an empty bin)."""
    out = []
    for lo, hi in HORIZON_BINS:
        sl = slice(lo - 1, min(hi, truth.shape[0]))
        out.append(coverage(samples[:, sl], truth[sl]) if sl.start < truth.shape[0] else float("nan"))
    return out


def fit(arch, preset, train, seed: int):  # noqa: ANN001, ANN201
    """Fit ``preset`` on ``train`` (original units) as the harness does
    (:func:`rgp_zoo.bench.forecasting.fit_preset`: its delay, normalisation and
    training schedule)."""
    from rgp_zoo.bench.forecasting import fit_preset

    fitted, *_ = fit_preset(arch, preset, train, train_config=preset.train_config(),
                            seed=seed)
    return fitted


def spread_factor(arch, preset, train, seed: int, num_paths: int) -> tuple[float, list[dict]]:  # noqa: ANN001
    """Leave-one-training-sequence-out spread factor giving 90 % coverage."""
    from rgp_zoo.bench.protocol import honest_normaliser
    from rgp_zoo.data import SequenceBatch
    from rgp_zoo.metrics.recalibration import fit_spread_factor

    p = preset.protocol
    held: list[tuple[np.ndarray, np.ndarray]] = []
    folds = []
    for k in range(len(train)):
        rest = SequenceBatch([s for i, s in enumerate(train) if i != k])
        fitted = fit(arch, preset, rest, seed)
        seq = honest_normaliser(rest, p.normalisation, p.normalise_u).transform(train[k])
        sim = simulate(fitted, seq, "path u", num_paths, seed + 100 + k)
        truth = seq.y[20:]
        held.append((sim, truth))
        folds.append({"held_out": seq.name, "coverage_90": coverage(sim, truth)})
    return fit_spread_factor(held, level=0.9), folds


def study(dataset: str, preset_name: str, data_dir: str, seed: int, num_paths: int) -> dict:
    """Every diagnostic for one dataset (see the module docstring)."""
    from rgp_zoo.bench.presets import load_preset
    from rgp_zoo.bench.protocol import honest_normaliser
    from rgp_zoo.data.normalise import fit_normalisers
    from rgp_zoo.data.registry import load_dataset
    from rgp_zoo.metrics.calibration import calibration_error, interval_coverage
    from rgp_zoo.metrics.recalibration import rescale_spread
    from rgp_zoo.models import get_architecture

    preset = load_preset(preset_name)
    if preset.architecture != "gp_narx":
        raise SystemExit(
            f"calibration_study diagnoses GP-NARX rollouts; preset {preset_name!r} is "
            f"a {preset.architecture!r}"
        )
    arch = get_architecture("gp_narx")
    ds = load_dataset(dataset, data_dir=data_dir)
    p = preset.protocol
    t0 = time.perf_counter()
    fitted = fit(arch, preset, ds.train, seed)
    fit_s = time.perf_counter() - t0
    honest = honest_normaliser(ds.train, p.normalisation, p.normalise_u)
    own = fit_normalisers(ds.test, p.normalisation, reference=ds.train, normalise_u=p.normalise_u)
    t0 = time.perf_counter()
    c, folds = spread_factor(arch, preset, ds.train, seed, num_paths)
    cv_s = time.perf_counter() - t0
    rows = []
    for i, raw in enumerate(ds.test):
        seq = honest.transform(raw)
        truth = seq.y[20:]
        sims = {s: simulate(fitted, seq, s, num_paths, seed + 1 + i) for s in SAMPLERS}
        cov = interval_coverage(sims["path u"], truth, LEVELS)
        cov_c = interval_coverage(rescale_spread(sims["path u"], c), truth, LEVELS)
        seq_own = own[i].transform(raw)
        sim_own = simulate(fitted, seq_own, "path u", num_paths, seed + 1 + i)
        rows.append({
            "sequence": raw.name,
            "frames": int(truth.shape[0]),
            "mse": float(np.mean((sims["path u"].mean(0) - truth) ** 2)),
            "coverage_90": cov[0.9],
            "calibration_error": calibration_error(cov),
            **{f"coverage_90 {s}": coverage(sims[s], truth) for s in SAMPLERS[1:]},
            "coverage_90 by horizon": horizon_coverage(sims["path u"], truth),
            "coverage_90 own normalisation": coverage(sim_own, seq_own.y[20:]),
            "coverage_90 spread c": cov_c[0.9],
            "calibration_error spread c": calibration_error(cov_c),
            **one_step(fitted, seq, seed=seed + 1 + i),
        })
    return {
        "dataset": dataset, "preset": preset_name, "seed": seed, "num_paths": num_paths,
        "fit_seconds": fit_s, "cv_seconds": cv_s, "spread_factor": c, "cv_folds": folds,
        "rows": rows,
    }


#: the harness's recalibration (rgp_zoo.bench.calibration), appended to the page
HARNESS_SECTION = r"""## Calibration inside the harness

The study above fits its factor outside the harness, for one preset and seed. A
suite can ask the harness to recalibrate **every probabilistic task**, on that
task's training data only, and to store the calibrated scores beside the raw
ones (`rgp_zoo.bench.calibration`):

```toml
calibration = "auto"          # or "tail", "loo"; absent: no calibration
calibration_fraction = 0.3    # "tail" and "auto" (default 0.3)
```

Both keys enter the task hash only when set, so suites without them keep their
hashes and results.

**Calibration forecasts.** `"tail"`: each training sequence of $T$ frames is cut
into a head of $T-n$ frames and a tail of $n = \max(\lceil fT\rceil, L+5)$ ($f$ the
fraction, $L$ the seed length); a sequence whose head or tail would be shorter
than $L+5$ frames gives no tail and is kept whole in the fit; if no sequence
gives a tail the task fails with an error that says so. The preset is fitted on
the heads with the task's training budget, fit seed and restarts, and every tail
is free-simulated from its first $L$ frames exactly as a test sequence is scored
(the heads' statistics, the suite's `num_paths` and `horizon`). `"loo"`: for each
of the $N \ge 2$ training sequences, the preset is fitted on the other $N-1$ and
that sequence is simulated from its first $L$ frames. Use `"loo"` where the
training sequences are too short for a tail (CMU running: 40–44 frames with
$L = 20$), `"tail"` where there is one training record (the system
identification sets); `"auto"` does both, per task: `"loo"` where the training
split has at least two sequences, else `"tail"` (each record names the method
it used). The `ci`, `sysid` and `cross_subject` suites run with `"auto"`; their
result pages show the raw and recalibrated scores side by side and a
`calibration.png` with the reliability diagram (raw and with $s$) and the 90 %
coverage against horizon (raw and with $s_h$) of every recalibrated preset
({doc}`results/ci`: GP-NARX on CMU walking 0.716 raw, 0.859 calibrated, with
$s = 1.45$ from leaving one training walk out). Per architecture and dataset, from
the committed runs (solid raw, dashed recalibrated):

![ci suite: reliability raw and recalibrated, and 90 % coverage against horizon, per preset on CMU walking, running and the gas furnace](results/ci/calibration.png)

![sysid suite: reliability raw and recalibrated, and 90 % coverage against horizon, per architecture on the eight records](results/sysid/calibration.png)

![cross_subject suite: reliability raw and recalibrated, and 90 % coverage against horizon, trained on subject 35, tested on 35 and 02](results/cross_subject/calibration.png)

**Factors.** Rescaling the $S$ paths about their mean,
$\tilde y_{s,t} = \bar y_t + c\,(y_{s,t} - \bar y_t)$, moves every sample quantile
to $\bar y_t + c\,(q_t - \bar y_t)$, so the set of $c$ under which a true value is
inside the central interval of level $l$ is an interval $[c_{lo}, c_{hi}]$, and
the coverage of the calibration forecasts at any $c$ is exact without
re-simulating. Over the channels that move in training, in the honest units:

* the **single factor** $s$ minimises the calibration error of the calibration
  forecasts, $\frac1K\sum_l |\mathrm{cov}_l(s) - l|$ over the suite's levels,
  where $\mathrm{cov}_l$ is the mean over calibration sequences of each one's
  coverage (as a task's coverage is the mean over its test sequences), searched
  on 4001 factors evenly spaced in $\log c$ from 0.02 to 50; where a range of
  factors ties, the middle one;
* the **per-step factor** $s_h$ ($h = 1, 2, \dots$ steps after the seed): the same
  criterion in bins of consecutive steps holding at least 200 values each, a
  weighted isotonic fit of $\log s$ over the bins (rising or falling, whichever
  fits better), linear between bin centres and flat before the first and beyond
  the last: steps past the longest calibration forecast take its factor.

**Applied unchanged to the test forecasts.** Each test sequence's honest paths are
rescaled by $s$ (resp. $s_h$) about their mean and rescored by the one scoring
path (`score_paths`); the mean path, so every MSE, is unchanged, and rescaling
commutes with the affine normalisation. Point forecasts (one path, no spread:
`zero_velocity`) are not calibrated: every calibrated score is NaN and no
calibration fit runs.

**Stored** (`results.nc`, dims `preset × dataset × seed`): `coverage_cal(level)`,
`calibration_error_cal`, `nlpd_cal`, `crps_cal` (with $s$), `coverage_cal_h(level)`,
`calibration_error_cal_h`, `nlpd_cal_h`, `crps_cal_h` (with $s_h$), each also per
test sequence (`*_seq`); `spread_factor`, `spread_factor_h(horizon)` (the factor
applied at each test step); `coverage_per_step`, `coverage_cal_per_step`,
`coverage_cal_h_per_step` `(horizon, level)`; `calibration_seconds`, the wall
time of the calibration fits and simulations. The raw `coverage`,
`calibration_error`, `nlpd` and `crps` keep their meaning and values. Each task
record also lists its calibration sequences and their coverage before and after.
"""


def render(report: dict) -> str:
    """``docs/calibration.md`` from the JSON report."""
    lines = [
        "<!-- generated by benchmarks/calibration_study.py; do not edit by hand -->",
        "",
        "# Calibration of free simulation",
        "",
        f"Command: `{report['command']}` — {report['machine']}, {report['date']}, "
        f"{report['wall_s']:.0f} s.",
        "",
        "Honest protocol: each test sequence normalised with the training statistics, "
        "20 true seed frames, the simulated frames scored (every frame to the end of "
        f"the sequence). Preset `{report['studies'][0]['preset']}` (GP-NARX, the best "
        "zoo model on CMU walking under the honest protocol in the `ci` suite), "
        f"seed {report['studies'][0]['seed']}, {report['studies'][0]['num_paths']} "
        "paths. *cal. err.* is the mean |coverage − level| over levels 0.5, 0.8, "
        "0.9, 0.95. The aim is 90 % coverage within 0.85–0.95.",
        "",
    ]
    for st in report["studies"]:
        lines += [
            f"## {st['dataset']}",
            "",
            f"Fit {st['fit_seconds']:.0f} s; spread factor c = {st['spread_factor']:.2f} "
            f"from leave-one-out on the training sequences "
            f"({st['cv_seconds']:.0f} s; held-out 90 % coverage before rescaling: "
            + ", ".join(f"{f['held_out']} {f['coverage_90']:.2f}" for f in st["cv_folds"])
            + ").",
            "",
            "| sequence | frames | MSE | cov. 90 % | cal. err. | cov. 90 %, u per step "
            "| cov. 90 %, mean u | cov. 90 %, own normalisation | one-step cov. 90 % "
            "| σ² (median) | one-step MSE | cov. 90 % × c | cal. err. × c |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in st["rows"]:
            lines.append(
                f"| {r['sequence']} | {r['frames']} | {r['mse']:.3f} | "
                f"{r['coverage_90']:.3f} | {r['calibration_error']:.3f} | "
                f"{r['coverage_90 step u']:.3f} | {r['coverage_90 mean u']:.3f} | "
                f"{r['coverage_90 own normalisation']:.3f} | "
                f"{r['one_step_coverage_90']:.3f} | {r['noise_var_median']:.2e} | "
                f"{r['one_step_mse']:.2e} | {r['coverage_90 spread c']:.3f} | "
                f"{r['calibration_error spread c']:.3f} |"
            )
        bins = ", ".join(f"{lo}–{hi if hi < 10**6 else 'end'}" for lo, hi in HORIZON_BINS)
        lines += ["", f"90 % coverage by steps after the seed ({bins}):", ""]
        for r in st["rows"]:
            lines.append(
                f"- {r['sequence']}: "
                + ", ".join("—" if not np.isfinite(v) else f"{v:.2f}" for v in r["coverage_90 by horizon"])
            )
        lines.append("")
    return "\n".join(lines) + HARNESS_SECTION


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--preset", default="narx_mocap")
    ap.add_argument("--datasets", default="cmu_walk,cmu_run")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--num-paths", type=int, default=100)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    from rgp_zoo.runtime import tune_allocator
    tune_allocator()  # program entry: keep freed buffers (docs/performance.md)
    t0 = time.perf_counter()
    studies = [
        study(d, args.preset, args.data_dir, args.seed, args.num_paths)
        for d in args.datasets.split(",")
    ]
    report = {
        "command": "python benchmarks/calibration_study.py "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        "machine": f"{platform.node()}, {platform.processor() or platform.machine()}, "
        f"jax {jax.__version__}, float64",
        "date": time.strftime("%Y-%m-%d"),
        "wall_s": time.perf_counter() - t0,
        "studies": studies,
    }
    text = render(report)
    print(text)
    if not args.no_write:
        from rgp_zoo.io import atomic_write_bytes

        atomic_write_bytes(RESULTS, json.dumps(report, indent=1).encode())
        atomic_write_bytes(DOC, text.encode())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
