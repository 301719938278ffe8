"""Process-pool workers hold XLA's and BLAS's thread pools to their share of the
cores (two workers on two cores: one compute thread each), without overriding a
setting the user made."""

from __future__ import annotations

import multiprocessing as mp

import pytest

from rgp_zoo.bench import executors
from rgp_zoo.bench.executors import (
    ProcessExecutor,
    threads_per_worker,
    worker_thread_flags,
)


def test_cores_are_shared_evenly() -> None:
    assert threads_per_worker(2, cores=2) == 1
    assert threads_per_worker(1, cores=2) == 2
    assert threads_per_worker(3, cores=8) == 2
    assert threads_per_worker(4, cores=2) == 1  # never fewer than one
    assert ProcessExecutor(jobs=1, threads=0).threads == 0  # 0: inherit


def test_one_thread_switches_the_eigen_pool_off() -> None:
    assert worker_thread_flags(1).split() == [
        "--xla_cpu_multi_thread_eigen=false",
        "--intra_op_parallelism_threads=1",
    ]
    assert worker_thread_flags(4) == "--intra_op_parallelism_threads=4"


def test_user_settings_win(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XLA_FLAGS", "--intra_op_parallelism_threads=2 --foo=1")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    executors._limit_threads(1)
    import os

    flags = os.environ["XLA_FLAGS"].split()
    assert "--intra_op_parallelism_threads=2" in flags and "--foo=1" in flags
    assert "--intra_op_parallelism_threads=1" not in flags
    assert "--xla_cpu_multi_thread_eigen=false" in flags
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
    assert "--intra_op_parallelism_threads=1" in flags
