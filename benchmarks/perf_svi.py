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
  :func:`perf.plain_step.plain_loss`, a hand-written plain-JAX SVGP step of the
  same estimator, parameterisation and optimiser (the expert's baseline; "peer
  ratio" = rgp_zoo / plain, paired per repeat). GFLOP/s is
  :func:`perf.problems.floor_flops` / median time; "x ceil" is that rate over the
  measured matmul rate of the same precision.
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

The pieces live in the package ``benchmarks/perf/`` (one module per part in
``perf/parts/``, the page in ``perf/page/``); this script is its command line.
"""

from __future__ import annotations

import argparse
import json
import sys

from perf.settings import PARTS

from rgp_zoo.runtime import COMPILE_PROFILES


def build_parser() -> argparse.ArgumentParser:
    """The command line of this script (``--worker`` is its subprocesses' own)."""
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
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run a worker (``--worker KIND TASK``) or measure and write the parts."""
    args = build_parser().parse_args(argv)
    # a worker process imports only its parts (a run imports the page too)
    if args.worker:
        from perf.workers import WORKERS

        print(json.dumps(WORKERS[args.worker](json.loads(args.task))))
        return 0
    from perf.run import run

    return run(args, argv)


if __name__ == "__main__":
    sys.exit(main())
