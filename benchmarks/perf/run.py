"""One run of ``perf_svi.py``: the parts in order, then the results and the page."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from perf.environment import git_commit, load_average, machine, thread_settings
from perf.page.render import write_doc
from perf.parts.allocator import allocator_comparison, default_allocator_env
from perf.parts.compile_cache import compile_cache_comparison
from perf.plots import plot_scaling
from perf.problems import step_config, step_grid
from perf.runner import gemm_rate, run_steps_worker, run_worker
from perf.settings import (
    DOC,
    PARTS,
    PER_OUTPUT_LIMIT_S,
    RESULTS,
    ROOT,
    SCHEDULER_FIX,
)
from perf.store import RECORDED_PARTS, phase_record
from perf.tables import (
    allocator_table,
    compile_cache_table,
    compile_profiles_table,
    peer_table,
    step_table,
)


def run(args: argparse.Namespace, argv: list[str] | None) -> int:
    """Measure the parts ``args`` asks for, print them, write results and page."""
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
        default_allocator_env(os.environ)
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
    gemm_start = gemm_rate() if set(RECORDED_PARTS) - skip else None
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
        cfg = step_config(310, 100, 1024, "f64", "analytic", share_kernel=False)
        task = {"precision": "f64", "configs": [cfg], "reps": 5}
        for blas, xla in (("1", ""), ("default", ""), ("1", SCHEDULER_FIX)):
            sub_env = dict(os.environ, **env)
            if blas == "default":
                sub_env.pop("OPENBLAS_NUM_THREADS", None)
            if xla:
                sub_env["XLA_FLAGS"] = (
                    sub_env.get("XLA_FLAGS", "") + " " + xla
                ).strip()
            r = run_steps_worker(task, sub_env, PER_OUTPUT_LIMIT_S)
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
                print("\n" + peer_table(r["result"]))
            else:
                print(f"\npeer: {r['status']}: {r.get('stderr_tail', '')[-800:]}")

    report["load_end"] = load_average()
    report["wall_s"] = time.perf_counter() - t_start
    print(f"\ntotal {report['wall_s']:.0f} s; load at end {report['load_end']}")
    measured = set(PARTS) - skip
    recorded = bool(measured & set(RECORDED_PARTS))
    gemm = gemm_rate() if recorded or args.update else None
    commit = git_commit()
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
        write_doc(report, DOC)
        print(f"wrote {RESULTS.relative_to(ROOT)} and {DOC.relative_to(ROOT)}")
    return 0
