"""One run of ``perf_svi.py``: the parts in order, then the results and the page.

:func:`run` resolves the command line (:func:`options_from`), sets up the
environment the worker subprocesses inherit (:func:`configure_workers`), measures
each part that is not skipped through its ``measure_*`` function in
:data:`MEASURE` (which prints its summary), and :func:`finish` records the run in
the results file and renders the page.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable

from perf.environment import git_commit, load_average, machine, thread_settings
from perf.options import RunOptions
from perf.page.render import write_doc
from perf.parts.allocator import default_allocator_env, measure_allocator
from perf.parts.ceiling import measure_ceiling
from perf.parts.compile_cache import measure_compile_cache
from perf.parts.compile_profiles import measure_compile_profiles
from perf.parts.compiles import measure_compiles
from perf.parts.estimator import measure_estimator
from perf.parts.latent import measure_compile_anatomy, measure_latent
from perf.parts.peer import measure_peer
from perf.parts.per_output import measure_per_output
from perf.parts.precision import measure_precision
from perf.parts.rollout import measure_rollout
from perf.parts.scaling import measure_scaling
from perf.parts.skeleton import measure_skeleton
from perf.parts.steps import measure_steps
from perf.runner import gemm_rate
from perf.settings import DOC, PARTS, RESULTS, ROOT
from perf.store import (
    RECORDED_PARTS,
    merge_update,
    phase_record,
    read_results,
    write_results,
)

#: part -> the function that measures it into the report and prints it, in the
#: order of a run (:data:`perf.settings.PARTS`)
MEASURE: dict[str, Callable[[dict, RunOptions], None]] = {
    "ceiling": measure_ceiling,
    "steps": measure_steps,
    "allocator": measure_allocator,
    "per_output": measure_per_output,
    "rollout": measure_rollout,
    "compiles": measure_compiles,
    "estimator": measure_estimator,
    "scaling": measure_scaling,
    "precision": measure_precision,
    "latent": measure_latent,
    "compile_anatomy": measure_compile_anatomy,
    "compile_profiles": measure_compile_profiles,
    "compile_cache": measure_compile_cache,
    "skeleton": measure_skeleton,
    "peer": measure_peer,
}
#: the parts ``--quick`` leaves out (they stay in the results' ``measured`` set)
NOT_QUICK = frozenset({"per_output", "estimator", "scaling"})


def options_from(args: argparse.Namespace) -> RunOptions:
    """The run ``perf_svi.py``'s parsed command line asks for."""
    skip = set(filter(None, args.skip.split(",")))
    if args.update:
        skip |= set(PARTS) - set(args.update.split(","))
        if "steps" not in skip and "ceiling" in skip:
            skip.discard("ceiling")  # the step table needs this run's ceiling
    env = {"JAX_PLATFORMS": "cpu"}
    if args.blas_threads != "default":
        env["OPENBLAS_NUM_THREADS"] = args.blas_threads
    return RunOptions(
        mode="quick" if args.quick else "full" if args.full else "standard",
        reps=args.reps or 15,
        skip=frozenset(skip),
        env=env,
        update=bool(args.update),
        no_write=args.no_write,
    )


def configure_workers(args: argparse.Namespace, env: dict[str, str]) -> None:
    """Set the environment the workers inherit: ``env``, threads, XLA, allocator."""
    os.environ.update(env)
    if args.blas_threads == "default":
        os.environ.pop("OPENBLAS_NUM_THREADS", None)
    import rgp_zoo

    rgp_zoo.set_compile_profile(args.compile_profile)  # XLA_FLAGS the workers inherit
    if args.allocator == "tuned":
        rgp_zoo.tune_allocator()  # sets the glibc variables the workers inherit
    else:
        default_allocator_env(os.environ)


def start_report(opts: RunOptions, argv: list[str] | None) -> dict:
    """The report's header: mode, command, machine, threads, load at the start."""
    return {
        "mode": opts.mode,
        "command": "python benchmarks/perf_svi.py"
        + (" " + " ".join(argv if argv is not None else sys.argv[1:])).rstrip(),
        "machine": machine(),
        "threads": thread_settings(),
        "load_start": load_average(),
    }


def measure_parts(report: dict, opts: RunOptions) -> None:
    """Measure every part ``opts`` does not skip into ``report``, in order."""
    for part in PARTS:
        if part in opts.skip or (opts.mode == "quick" and part in NOT_QUICK):
            continue
        MEASURE[part](report, opts)


def finish(report: dict, opts: RunOptions, gemm_start: float | None) -> dict:
    """Record the run (history, ``--update`` merge) and write results and page.

    Returns:
        The report as written (with ``--update``: the merged results).
    """
    measured = set(PARTS) - opts.skip
    recorded = bool(measured & set(RECORDED_PARTS))
    gemm = gemm_rate() if recorded or opts.update else None
    commit = git_commit()
    previous = read_results(RESULTS)
    # every run's headline numbers stay in the results (phase_record)
    history = previous.get("history", [])
    if recorded:
        history = history + [phase_record(report, measured, (gemm_start, gemm), commit)]
    report["history"] = history
    if opts.update:
        report = merge_update(previous, report, measured, gemm, commit)
    if not opts.no_write:
        write_results(report, RESULTS)
        write_doc(report, DOC)
        print(f"wrote {RESULTS.relative_to(ROOT)} and {DOC.relative_to(ROOT)}")
    return report


def run(args: argparse.Namespace, argv: list[str] | None) -> int:
    """Measure the parts ``args`` asks for, print them, write results and page."""
    opts = options_from(args)
    configure_workers(args, opts.env)
    t_start = time.perf_counter()
    report = start_report(opts, argv)
    # the machine's speed as the run starts (phase_record; the end's is measured too)
    gemm_start = gemm_rate() if set(RECORDED_PARTS) - opts.skip else None
    print(
        f"machine: {report['machine']}\nthreads: {report['threads']}\nload: "
        f"{report['load_start']}",
        flush=True,
    )
    measure_parts(report, opts)
    report["load_end"] = load_average()
    report["wall_s"] = time.perf_counter() - t_start
    print(f"\ntotal {report['wall_s']:.0f} s; load at end {report['load_end']}")
    finish(report, opts, gemm_start)
    return 0
