"""Test session set-up: float64 and CPU, switched on at session start (not import)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import rgp_zoo
from rgp_zoo.data import toy
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.models import get_architecture

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# the CLI's persistent compile cache would write into the user's home from tests
# (tests/test_runtime.py checks it in subprocesses with their own folders)
os.environ.setdefault("RGP_ZOO_COMPILE_CACHE", "off")


def pytest_configure(config: pytest.Config) -> None:  # noqa: D103
    import jax

    jax.config.update("jax_enable_x64", True)
    # one OpenBLAS thread for jaxlib's LAPACK calls, set before the first
    # factorisation loads the library (see rgp_zoo.limit_blas_threads)
    rgp_zoo.limit_blas_threads(1)
    rgp_zoo.tune_allocator()  # freed buffers stay mapped (rgp_zoo.runtime)
    # the tests' fits are short: compiling is most of their time (docs/performance.md,
    # Compile options); XLA reads the flags when the backend starts, after this
    rgp_zoo.set_compile_profile("fast-compile")


MAX_TEST_WORKERS = 4  # a worker peaks at about 2.5 GB (measured, 2-worker run)


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """``-n auto``: one worker per core, at most :data:`MAX_TEST_WORKERS`."""
    return max(1, min(os.cpu_count() or 1, MAX_TEST_WORKERS))


SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real data folder beside the repo (or $RGP_ZOO_DATA); skip when absent."""
    root = Path(os.environ.get("RGP_ZOO_DATA", SHARED_DATA))
    if not root.is_dir():
        pytest.skip(f"real data folder {root} not found")
    return root

# 600 Adam steps at 0.03 with M = 20 and GP-NARX's default analytic estimator
# continue the sine to MSE 1e-4 … 8e-4 over seeds 0-3 (measured; sampled_u gave
# 0.002 … 0.04, which made the 0.01 bound a matter of rounding luck); the
# known-answer bound in the tests is 0.01.
SINE_TRAIN = TrainConfig(stages=(Stage(steps=600, learning_rate=0.03),))


@pytest.fixture(scope="session")
def narx_sine():
    arch = get_architecture("gp_narx")
    train, test = toy.sine(0)
    cfg = arch.Config(
        lag_y=20, gp=SparseGPConfig(num_inducing=20, estimator="analytic")
    )
    return fit_model(arch, train, cfg, SINE_TRAIN, seed=0), test


@pytest.fixture(scope="session")
def narx_noisy_sine():
    arch = get_architecture("gp_narx")
    train, test = toy.noisy_sine(0)
    cfg = arch.Config(
        lag_y=20, gp=SparseGPConfig(num_inducing=20, estimator="analytic")
    )
    return fit_model(arch, train, cfg, SINE_TRAIN, seed=0), test
