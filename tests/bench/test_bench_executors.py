"""Executors give identical results; limits and unreachable schedulers fail loudly."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from bench_helpers import run_cli, write_preset, write_suite

from rgp_zoo.bench.errors import SchedulerUnreachableError
from rgp_zoo.bench.executors import DaskExecutor, ProcessExecutor
from rgp_zoo.bench.runner import run_suite
from rgp_zoo.bench.spec import check_suite, load_suite
from rgp_zoo.bench.store import read_results

TIMING = {"fit_seconds", "predict_seconds", "compile_seconds", "wall_seconds"}


def _run(suite: Path, pdir: Path, out: Path, regs, executor=None, **kw):  # noqa: ANN001, ANN202
    plan = check_suite(load_suite(suite), regs, preset_dirs=[pdir])
    return run_suite(
        plan,
        out,
        executor=executor,
        registries=regs,
        progress=False,
        echo=lambda s: None,
        **kw,
    )


def _assert_same_results(a: Path, b: Path) -> None:
    da, db = read_results(a), read_results(b)
    for name in da.data_vars:
        if name in TIMING:
            continue
        va, vb = da[name].values, db[name].values
        if va.dtype.kind == "f":
            np.testing.assert_array_equal(va, vb, err_msg=name)
        else:
            assert (va == vb).all(), name


@pytest.mark.slow  # a process pool: workers import JAX and compile afresh
@pytest.mark.timeout(120)
def test_process_pool_equals_local(tiny, tmp_path, doubles) -> None:  # noqa: ANN001
    suite, pdir = tiny
    _run(suite, pdir, tmp_path / "local", doubles)
    s = _run(suite, pdir, tmp_path / "pool", doubles, ProcessExecutor(jobs=2))
    assert len(s.ran) == 8 and not s.failures
    _assert_same_results(tmp_path / "local", tmp_path / "pool")


@pytest.mark.timeout(120)
def test_process_pool_kills_a_hung_task(tmp_path, doubles) -> None:  # noqa: ANN001
    pdir = tmp_path / "presets"
    write_preset(pdir, "hang", config={"hang": True})
    write_preset(pdir, "good")
    suite = write_suite(tmp_path, presets=("hang", "good"), seeds=1)
    t0 = time.perf_counter()
    s = _run(
        suite,
        pdir,
        tmp_path / "out",
        doubles,
        ProcessExecutor(jobs=1, grace_s=0.5),
        keep_going=True,
        timeout_override=2.0,
    )
    assert time.perf_counter() - t0 < 60
    by = {r["key"]["preset"]: r for r in s.ran}
    assert by["hang"]["status"] == "failed" and "worker killed" in by["hang"]["error"]
    assert by["good"]["status"] == "ok"  # the replacement worker ran it


@pytest.mark.timeout(120)
def test_local_watchdog_stops_a_hung_process(tmp_path) -> None:  # noqa: ANN001
    pdir = tmp_path / "presets"
    write_preset(pdir, "hang", config={"hang": True})
    suite = write_suite(tmp_path, presets=("hang",), seeds=1)
    res = run_cli(
        "run",
        "--suite",
        str(suite),
        "--out",
        str(tmp_path / "out"),
        "--presets-dir",
        str(pdir),
        "--registries",
        "rgp_zoo.bench.testing",
        "--timeout",
        "0.5",
        "--no-progress",
        env={"RGP_ZOO_BENCH_GRACE_S": "0.5"},
        timeout=90,
    )
    assert res.returncode == 124, res.stderr
    assert "did not return within" in res.stderr
    rec = (tmp_path / "out" / "tasks" / "hang__sine__seed0.json").read_text()
    assert '"status": "failed"' in rec and "TaskTimeoutError" in rec


@pytest.mark.slow  # starts a Dask LocalCluster
@pytest.mark.timeout(180)
def test_dask_local_cluster_equals_local(tiny, tmp_path, doubles) -> None:  # noqa: ANN001
    pytest.importorskip("distributed")
    suite, pdir = tiny
    _run(suite, pdir, tmp_path / "local", doubles)
    s = _run(suite, pdir, tmp_path / "dask", doubles, DaskExecutor(jobs=2))
    assert len(s.ran) == 8 and not s.failures
    _assert_same_results(tmp_path / "local", tmp_path / "dask")


@pytest.mark.timeout(60)
def test_unreachable_scheduler_fails_within_the_timeout() -> None:
    pytest.importorskip("distributed")
    t0 = time.perf_counter()
    with pytest.raises(
        SchedulerUnreachableError,
        match=r"cannot reach the Dask "
        r"scheduler at 'tcp://127\.0\.0\.1:9' within 2 s",
    ):
        DaskExecutor(scheduler="tcp://127.0.0.1:9", connect_timeout=2).connect()
    assert time.perf_counter() - t0 < 10


@pytest.mark.timeout(90)
def test_cli_unreachable_scheduler_exit_code(tiny, tmp_path) -> None:  # noqa: ANN001
    pytest.importorskip("distributed")
    suite, pdir = tiny
    res = run_cli(
        "run",
        "--suite",
        str(suite),
        "--out",
        str(tmp_path / "o"),
        "--presets-dir",
        str(pdir),
        "--registries",
        "rgp_zoo.bench.testing",
        "--scheduler",
        "tcp://127.0.0.1:9",
        "--scheduler-timeout",
        "2",
        timeout=60,
    )
    assert res.returncode == 2
    assert "cannot reach the Dask scheduler" in res.stderr
    assert not (tmp_path / "o" / "tasks").exists()
