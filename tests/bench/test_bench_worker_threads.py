"""Process-pool workers can hold XLA's and BLAS's thread pools to N threads
(``--worker-threads``), without overriding a setting the user made."""

from __future__ import annotations

import multiprocessing as mp

import pytest

from rgp_zoo.bench import executors
from rgp_zoo.bench.executors import ProcessExecutor, worker_thread_flags


def test_the_default_inherits_the_environment() -> None:
    assert ProcessExecutor(jobs=2).threads == 0
    assert ProcessExecutor(jobs=2, threads=1).threads == 1


def test_one_thread_switches_the_eigen_pool_off() -> None:
    assert worker_thread_flags(1) == "--xla_cpu_multi_thread_eigen=false"
    assert worker_thread_flags(4) == ""  # XLA has no count: nothing to pass


def test_the_flags_are_ones_xla_accepts() -> None:
    # an option XLA does not know aborts the process at its first computation
    import subprocess
    import sys

    env = {**__import__("os").environ, "XLA_FLAGS": worker_thread_flags(1),
           "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run(
        [sys.executable, "-c", "import jax.numpy as j; print(float(j.ones(3).sum()))"],
        env=env, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "3.0"


def test_user_settings_win(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=true --foo=1")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    executors._limit_threads(1)
    import os

    flags = os.environ["XLA_FLAGS"].split()
    assert "--xla_cpu_multi_thread_eigen=true" in flags and "--foo=1" in flags
    assert "--xla_cpu_multi_thread_eigen=false" not in flags
    assert os.environ["OPENBLAS_NUM_THREADS"] == "3"
    assert os.environ["OMP_NUM_THREADS"] == "1"


def _report_env(conn) -> None:  # noqa: ANN001
    import os

    executors._limit_threads(1)
    conn.send(os.environ.get("XLA_FLAGS", ""))


def test_a_spawned_worker_sees_its_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_report_env, args=(child,))
    proc.start()
    try:
        assert parent.poll(60)
        flags = parent.recv().split()
    finally:
        proc.join(10)
    assert "--xla_cpu_multi_thread_eigen=false" in flags
