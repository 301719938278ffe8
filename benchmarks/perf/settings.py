"""Paths, problem sizes and part names shared by the performance scripts."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: the entry point that the worker subprocesses run (``--worker KIND TASK``)
SCRIPT = ROOT / "benchmarks" / "perf_svi.py"
RESULTS = ROOT / "benchmarks" / "results" / "perf_svi.json"
#: written by ``benchmarks/profile_suite.py --json`` (rendered when present)
SUITE_PROFILE = ROOT / "benchmarks" / "results" / "suite_profile.json"
#: written by ``benchmarks/test_timing.py --json`` (rendered when present)
TEST_TIMING = ROOT / "benchmarks" / "results" / "test_timing.json"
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


MOCAP = (1240, 100, 1024)
