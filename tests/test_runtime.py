"""Program-entry settings of rgp_zoo.runtime: allocator tuning, compile cache, opt-outs."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

import rgp_zoo
from rgp_zoo.runtime import GLIBC_MALLOC_VARIABLES, MMAP_THRESHOLD, TRIM_THRESHOLD

glibc = pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc",
    reason="the allocator tuning applies to glibc only",
)
PROBE = (
    "import json, os, rgp_zoo; first = rgp_zoo.tune_allocator(); "
    "again = rgp_zoo.tune_allocator(); "
    "print(json.dumps({'first': first, 'again': again}))"
)


def _run_probe(code: str, args: list[str], drop: tuple[str, ...], env: dict) -> dict:
    """Last JSON line printed by ``code`` in a fresh interpreter without ``drop``."""
    base = {k: v for k, v in os.environ.items() if k not in drop}
    out = subprocess.run([sys.executable, "-c", code, *args], env={**base, **env},
                         capture_output=True, text=True, check=True, timeout=120)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _probe(**env: str) -> dict:
    """``tune_allocator`` twice in a fresh interpreter with a clean malloc environment."""
    return _run_probe(PROBE, [], (*GLIBC_MALLOC_VARIABLES, "RGP_ZOO_MALLOC"), env)


@glibc
def test_tuning_sets_mallopt_and_the_environment_once():
    got = _probe()
    assert got["first"]["status"] == "tuned"
    assert got["first"]["MALLOC_MMAP_THRESHOLD_"] == str(MMAP_THRESHOLD)
    assert got["first"]["MALLOC_TRIM_THRESHOLD_"] == str(TRIM_THRESHOLD)
    assert got["again"] == got["first"]  # idempotent


@glibc
def test_opt_out_leaves_the_allocator_alone():
    got = _probe(RGP_ZOO_MALLOC="default")["first"]
    assert got["status"].startswith("default (RGP_ZOO_MALLOC")
    assert got["MALLOC_MMAP_THRESHOLD_"] == "(unset)"


@glibc
def test_an_explicit_glibc_setting_wins():
    got = _probe(MALLOC_TRIM_THRESHOLD_="131072")["first"]
    assert got["status"].startswith("environment")
    assert got["MALLOC_TRIM_THRESHOLD_"] == "131072"
    assert got["MALLOC_MMAP_THRESHOLD_"] == "(unset)"  # not half-overridden


def test_the_test_session_runs_with_the_settings_it_reports():
    settings = rgp_zoo.allocator_settings()
    assert settings["status"] != "default (tune_allocator not called)"  # conftest called it
    assert set(settings) == {"status", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_",
                             "GLIBC_TUNABLES"}
    # conftest chose the fast-compile profile (an explicit XLA_FLAGS option may override)
    set_by = {f.split("=")[0] for f in os.environ.get("XLA_FLAGS", "").split()}
    assert {f.split("=")[0] for f in rgp_zoo.runtime.COMPILE_PROFILES["fast-compile"]} <= set_by


CACHE_PROBE = (
    "import json, sys, jax, jax.numpy as jnp, rgp_zoo; "
    "folder = rgp_zoo.enable_compilation_cache(sys.argv[1] if len(sys.argv) > 1 else None); "
    "jax.config.update('jax_persistent_cache_min_compile_time_secs', 0.0); "
    "jax.jit(lambda x: jnp.sin(x) @ x.T)(jnp.ones((8, 8))).block_until_ready(); "
    "print(json.dumps({'folder': None if folder is None else str(folder), "
    "'config': jax.config.jax_compilation_cache_dir}))"
)


def _cache_probe(args: list[str], **env: str) -> dict:
    drop = ("RGP_ZOO_COMPILE_CACHE", "RGP_ZOO_CACHE_DIR", "XDG_CACHE_HOME")
    return _run_probe(CACHE_PROBE, args, drop, env)


def test_compilation_cache_writes_programs_to_a_private_folder(tmp_path):
    folder = tmp_path / "xla"
    got = _cache_probe([str(folder)])
    assert got["folder"] == got["config"] == str(folder)
    assert folder.stat().st_mode & 0o777 == 0o700
    assert any(folder.iterdir())  # the jitted program was stored


def test_compilation_cache_default_folder_and_opt_out(tmp_path):
    got = _cache_probe([], XDG_CACHE_HOME=str(tmp_path))
    assert got["folder"] == str(tmp_path / "rgp_zoo" / "xla")
    off = _cache_probe([], RGP_ZOO_COMPILE_CACHE="off", XDG_CACHE_HOME=str(tmp_path / "x"))
    assert off["folder"] is None and not (tmp_path / "x").exists()


PROFILE_PROBE = (
    "import json, sys, os, rgp_zoo; from rgp_zoo.runtime import compile_profile; "
    "before = compile_profile(); got = rgp_zoo.set_compile_profile(sys.argv[1]); "
    "import jax, jax.numpy as jnp; jax.jit(jnp.sin)(jnp.ones(3)).block_until_ready(); "
    "late = None\n"
    "try:\n    rgp_zoo.set_compile_profile('fast-compile')\n"
    "except RuntimeError as e:\n    late = str(e)\n"
    "print(json.dumps({'before': before, 'got': got, 'flags': os.environ['XLA_FLAGS'], "
    "'late': late}))"
)


def _profile_probe(profile: str, **env: str) -> dict:
    return _run_probe(PROFILE_PROBE, [profile], ("XLA_FLAGS",), env)


@pytest.mark.parametrize("profile", sorted(rgp_zoo.runtime.COMPILE_PROFILES))
def test_compile_profile_sets_its_flags_before_the_backend_starts(profile):
    got = _profile_probe(profile)
    assert got["before"] == "xla"  # nothing set in a clean environment
    assert got["got"] == profile
    assert got["flags"].split() == list(rgp_zoo.runtime.COMPILE_PROFILES[profile])
    # XLA read the flags when the backend started (the jit ran: XLA accepted them);
    # adding flags afterwards would be silently ignored, so it is refused
    if set(rgp_zoo.runtime.COMPILE_PROFILES["fast-compile"]) - set(got["flags"].split()):
        assert "after JAX's backend started" in got["late"]
    else:
        assert got["late"] is None  # nothing left to add: no error


def test_an_explicit_xla_flag_wins_over_the_profile():
    got = _profile_probe("fast-compile", XLA_FLAGS="--xla_backend_optimization_level=2")
    assert got["flags"].split() == [
        "--xla_backend_optimization_level=2", "--xla_cpu_use_fusion_emitters=false"]
    assert got["got"] == "custom"


def test_unknown_compile_profile_is_refused():
    with pytest.raises(ValueError, match="unknown compile profile 'turbo'.*balanced"):
        rgp_zoo.set_compile_profile("turbo")


def test_compile_profile_is_not_applied_on_an_unverified_jaxlib(monkeypatch):
    import jaxlib

    monkeypatch.setattr(jaxlib, "__version__", "0.99.0")
    monkeypatch.setenv("XLA_FLAGS", "")
    with pytest.warns(RuntimeWarning, match="not applied.*jaxlib 0.99.0"):
        assert rgp_zoo.set_compile_profile("fast-compile") == "xla"
    assert os.environ["XLA_FLAGS"] == ""


def test_the_cli_run_warns_when_the_backend_already_started(monkeypatch):
    import jax.numpy as jnp

    from rgp_zoo.bench.cli import main

    jnp.zeros(1).block_until_ready()  # the backend has started
    monkeypatch.setenv("XLA_FLAGS", "")  # as if the profile had not been chosen yet
    with pytest.warns(UserWarning, match="after JAX's backend started.*in force"):
        assert main(["run", "--suite", "no_such_suite", "--no-progress"]) == 2
    assert os.environ["XLA_FLAGS"] == ""


@glibc
def test_the_plain_path_leaves_the_allocator_and_blas_threads_alone():
    code = ("import json, os, rgp_zoo; rgp_zoo.limit_blas_threads(1); "
            "s = rgp_zoo.tune_allocator(); "
            "print(json.dumps({**s, 'blas': os.environ.get('OPENBLAS_NUM_THREADS')}))")
    got = _run_probe(code, [], (*GLIBC_MALLOC_VARIABLES, "RGP_ZOO_MALLOC",
                                "OPENBLAS_NUM_THREADS"), {"RGP_ZOO_FAST": "0"})
    assert got["status"] == "default (RGP_ZOO_FAST=0)"
    assert got["MALLOC_MMAP_THRESHOLD_"] == "(unset)"
    assert got["blas"] is None


def test_program_entry_loads_no_numerics_before_the_blas_limit():
    """``import rgp_zoo`` and the CLI module load neither NumPy, SciPy nor JAX.

    OpenBLAS reads ``OPENBLAS_NUM_THREADS`` once, when it is first loaded; the CLI
    calls ``limit_blas_threads`` after its imports. When the CPU tuning package was
    fenced off its ``__init__`` imported JAX, the limit came too late, and every
    benchmark's LAPACK results (a ridge AR's eigendecomposition, jaxlib's
    Cholesky) changed in their last bits.
    """
    code = (
        "import json, sys, rgp_zoo, rgp_zoo.runtime, rgp_zoo.bench.cli; "
        "print(json.dumps(sorted(m for m in ('numpy', 'scipy', 'jax', 'jaxlib') "
        "if m in sys.modules)))"
    )
    assert _run_probe(code, [], (), {}) == []
