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

#: the tests' XLA program cache: ``<checkout>/.jax_cache/tests`` (git-ignored), or
#: this variable's folder; ``off`` compiles every program afresh
TEST_CACHE_VARIABLE = "RGP_ZOO_TEST_COMPILE_CACHE"
ROOT = Path(__file__).resolve().parents[1]
#: programs that compile faster than this are compiled again (s): storing the
#: thousands of one-operation programs cost more than it saved (measured)
CACHE_MIN_COMPILE_S = 0.1


def _test_cache_folder() -> Path | None:
    """The folder the tests keep compiled programs in, or ``None`` when off."""
    setting = os.environ.get(TEST_CACHE_VARIABLE, "")
    if setting.lower() == "off":
        return None
    return Path(setting) if setting else ROOT / ".jax_cache" / "tests"


def _keep_compiled_programs() -> None:
    """JAX's persistent cache for the test run and the CLI runs it spawns.

    Compiling is about 90 % of the default test run (measured with
    ``jax.monitoring`` on tests/models/test_latent_rgp.py and tests/gp/test_core.py:
    87 of 96 s; a latent-RGP SVI step alone compiles in 3 s), and the same
    programs come back on every run, so a later run in the same checkout loads
    them instead. The first run in a fresh checkout compiles as before.
    The cache is keyed on the program, the XLA options and the JAX version, so
    an entry never serves a different computation. CLI
    subprocesses get the same folder through ``RGP_ZOO_CACHE_DIR``, so nothing
    is written into the user's home (tests/test_runtime.py probes the cache
    settings with its own folders).
    """
    import jax

    folder = _test_cache_folder()
    if folder is None:
        os.environ.setdefault("RGP_ZOO_COMPILE_CACHE", "off")
        return
    folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_S)
    os.environ.setdefault("RGP_ZOO_CACHE_DIR", str(folder / "cli"))


def pytest_configure(config: pytest.Config) -> None:  # noqa: D103
    import jax

    jax.config.update("jax_enable_x64", True)
    _keep_compiled_programs()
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
