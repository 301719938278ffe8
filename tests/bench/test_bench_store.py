"""Records, atomic store, resume, recompute on change, refusal of foreign folders."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from bench_helpers import REPO, run_args, run_cli, write_preset, write_suite

from rgp_zoo.bench.errors import ResultsFormatError, SpecError
from rgp_zoo.bench.runner import run_suite
from rgp_zoo.bench.spec import check_suite, load_suite
from rgp_zoo.bench.store import FORMAT_VERSION, read_results


def _run(suite: Path, pdir: Path, out: Path, regs, **kw):  # noqa: ANN001, ANN202
    plan = check_suite(load_suite(suite), regs, preset_dirs=[pdir])
    return run_suite(
        plan, out, registries=regs, progress=False, echo=lambda s: None, **kw
    )


def _snapshot(out: Path) -> dict[str, tuple[int, bytes]]:
    return {
        f.name: (f.stat().st_mtime_ns, f.read_bytes())
        for f in (out / "tasks").glob("*.json")
    }


def test_results_dataset_has_the_documented_shape(tiny, tmp_path, doubles) -> None:  # noqa: ANN001
    suite, pdir = tiny
    out = tmp_path / "out"
    summary = _run(suite, pdir, out, doubles)
    assert len(summary.ran) == 8 and not summary.failures
    ds = read_results(out)
    assert dict(ds["mse"].sizes) == {"preset": 2, "dataset": 2, "seed": 2}
    assert ds["coverage"].dims == ("preset", "dataset", "seed", "level")
    assert ds["mse_per_step"].sizes["horizon"] == 30
    assert ds["elbo_trace"].sizes["step"] == 20
    for v in (
        "elbo_per_obs",
        "mse",
        "mse_thesis",
        "rmse",
        "nlpd",
        "crps",
        "calibration_error",
        "fit_seconds",
        "status",
        "config_hash",
    ):
        assert v in ds
    assert set(ds["status"].values.ravel()) == {"ok"}
    assert np.all(np.isfinite(ds["mse"].values))
    for key in (
        "commit",
        "dependencies",
        "python",
        "device",
        "float_precision",
        "xla_flags",
        "suite_hash",
        "preset_config_hashes",
        "rgp_zoo_version",
    ):
        assert key in ds.attrs, key
    assert ds.attrs["float_precision"] == "float64"
    assert ds["nlpd"].attrs["orientation"] == "lower"
    # the sample paths open in ArviZ as posterior-predictive data
    az = pytest.importorskip("arviz")
    idata = az.from_netcdf(out / "samples" / "d1__sine__seed0.nc")
    pp = idata.posterior_predictive["y_0"]
    assert pp.shape[:2] == (1, 8) and pp.shape[2] == 50
    assert idata.observed_data["y_0"].shape == pp.shape[2:]


def test_rerun_skips_finished_tasks(tiny, tmp_path, doubles) -> None:  # noqa: ANN001
    suite, pdir = tiny
    out = tmp_path / "out"
    _run(suite, pdir, out, doubles)
    before = _snapshot(out)
    again = _run(suite, pdir, out, doubles)
    assert again.ran == [] and len(again.reused) == 8
    assert _snapshot(out) == before


def test_config_change_recomputes_exactly_the_changed_preset(
    tiny, tmp_path, doubles
) -> None:  # noqa: ANN001
    suite, pdir = tiny
    out = tmp_path / "out"
    _run(suite, pdir, out, doubles)
    before = _snapshot(out)
    write_preset(pdir, "d2", config={"noise_scale": 3.0}, normalisation="global")
    again = _run(suite, pdir, out, doubles)
    recomputed = sorted(r["key"]["preset"] for r in again.ran)
    assert recomputed == ["d2"] * 4 and len(again.reused) == 4
    after = _snapshot(out)
    for name, snap in before.items():
        assert (after[name] == snap) == name.startswith("d1__"), name
    # an evaluation setting (horizon) belongs to every task's hash
    write_suite(
        suite.parent, presets=("d1", "d2"), datasets=("sine", "toy_control"), horizon=25
    )
    assert len(_run(suite, pdir, out, doubles).ran) == 8


def test_failures_are_recorded_not_retried(tmp_path, doubles) -> None:  # noqa: ANN001
    pdir = tmp_path / "presets"
    write_preset(pdir, "bad", config={"fail": True})
    write_preset(pdir, "nan", config={"diverge": True})
    write_preset(pdir, "good")
    suite = write_suite(tmp_path, presets=("bad", "nan", "good"), seeds=1)
    out = tmp_path / "out"
    s = _run(suite, pdir, out, doubles)
    assert s.stopped_early and [r["status"] for r in s.ran] == ["failed"]
    s = _run(suite, pdir, out, doubles, keep_going=True)
    by = {r["key"]["preset"]: r for r in s.ran + s.reused}
    assert by["bad"]["status"] == "failed"
    assert "RuntimeError: the double was asked to fail" in by["bad"]["error"]
    assert "Traceback" in by["bad"]["traceback"]
    assert by["nan"]["status"] == "diverged" and "NaN" in by["nan"]["error"]
    assert by["good"]["status"] == "ok"
    # the stored failure is reused (never re-run with another seed) ...
    s = _run(suite, pdir, out, doubles, keep_going=True)
    assert s.ran == [] and len(s.failures) == 2
    # ... unless asked, and then with the same seed
    s = _run(suite, pdir, out, doubles, keep_going=True, retry_failed=True)
    assert sorted(r["key"]["preset"] for r in s.ran) == ["bad", "nan"]
    assert {r["task_seed"] for r in s.ran} == {
        by["bad"]["task_seed"],
        by["nan"]["task_seed"],
    }
    ds = read_results(out)
    assert list(ds["status"].values[:, 0, 0]) == ["failed", "diverged", "ok"]
    assert np.isnan(ds["mse"].values[0, 0, 0])


@pytest.mark.timeout(60)
def test_wall_clock_limit_fails_the_task(tmp_path, doubles) -> None:  # noqa: ANN001
    pdir = tmp_path / "presets"
    # the task would sleep a minute; stopped at its 0.5 s limit, the whole run
    # (results written included) takes far less even on a loaded machine
    write_preset(pdir, "slow", config={"sleep_s": 60.0})
    suite = write_suite(tmp_path, presets=("slow",), seeds=1)
    t0 = time.perf_counter()
    s = _run(suite, pdir, tmp_path / "out", doubles, timeout_override=0.5)
    assert time.perf_counter() - t0 < 30
    assert s.ran[0]["status"] == "failed"
    assert "wall-clock limit of 0.5 s" in s.ran[0]["error"]


def test_incompatible_results_folder_is_refused(tiny, tmp_path, doubles) -> None:  # noqa: ANN001
    suite, pdir = tiny
    out = tmp_path / "out"
    _run(suite, pdir, out, doubles)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["format_version"] = FORMAT_VERSION + 1
    (out / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(
        ResultsFormatError,
        match=r"format version 2 .* this harness "
        r"reads and writes format 1.*fresh --out folder",
    ):
        _run(suite, pdir, out, doubles)
    manifest["format_version"] = FORMAT_VERSION
    manifest["suite"] = "other"
    (out / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ResultsFormatError, match="holds results of suite 'other'"):
        _run(suite, pdir, out, doubles)
    ds = read_results(out)
    ds.attrs["format_version"] = 0
    ds.to_netcdf(tmp_path / "old.nc", engine="h5netcdf")
    with pytest.raises(ResultsFormatError, match="format version 0"):
        read_results(tmp_path / "old.nc")


@pytest.mark.slow  # two CLI runs of a 12-task sweep in subprocesses
@pytest.mark.timeout(180)
def test_sigkill_mid_sweep_loses_and_recomputes_nothing(tmp_path) -> None:  # noqa: ANN001
    pdir = tmp_path / "presets"
    write_preset(pdir, "d1", config={"sleep_s": 0.3})
    suite = write_suite(
        tmp_path, presets=("d1",), datasets=("sine", "noisy_sine"), seeds=6
    )
    out = tmp_path / "out"
    args = run_args(suite, pdir, out)
    env = {**os.environ, "PYTHONPATH": str(REPO), "JAX_PLATFORMS": "cpu"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "rgp_zoo.bench", *args],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            if len(list((out / "tasks").glob("*.json"))) >= 3:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    before = _snapshot(out)
    assert 3 <= len(before) < 12, "the kill should land mid-sweep"
    assert not (out / "results.nc").exists()
    res = run_cli(*args, timeout=120)
    assert res.returncode == 0, res.stderr
    assert f"{len(before)} task(s) already finished" in res.stderr
    after = _snapshot(out)
    assert len(after) == 12
    for name, snap in before.items():
        assert after[name] == snap, f"{name} was recomputed or changed"
    ds = read_results(out)
    assert set(ds["status"].values.ravel()) == {"ok"}
    assert not list(out.glob("*/.*.tmp"))


def test_only_runs_a_subset_and_results_cover_the_suite(tiny, tmp_path, doubles) -> None:  # noqa: ANN001
    suite, pdir = tiny
    out = tmp_path / "out"
    first = _run(suite, pdir, out, doubles, only="d1/*")
    assert sorted({r["key"]["preset"] for r in first.ran}) == ["d1"] and len(first.ran) == 4
    ds = read_results(out)
    assert list(ds["preset"].values) == ["d1", "d2"]
    status = ds["status"].values  # (preset, dataset, seed)
    assert np.all(status[0] == "ok") and np.all(status[1] == "missing")
    second = _run(suite, pdir, out, doubles, only="*/toy_control")
    assert len(second.reused) == 4
    assert [(r["key"]["preset"], r["key"]["dataset"]) for r in second.ran] == [
        ("d2", "toy_control")
    ] * 2
    status = read_results(out)["status"].values
    assert np.all(status[1, 1] == "ok") and np.all(status[1, 0] == "missing")
    with pytest.raises(SpecError, match="matches no"):
        _run(suite, pdir, out, doubles, only="zzz")
