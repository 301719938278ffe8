"""The protocol: honest headline vs thesis numbers; real architectures end to end."""

from __future__ import annotations

import numpy as np
import pytest
from bench_helpers import run_cli, write_preset, write_suite

from rgp_zoo.bench.presets import load_preset
from rgp_zoo.bench.runner import run_suite, task_seed
from rgp_zoo.bench.scoring import sequence_seed
from rgp_zoo.bench.spec import Registries, check_suite, load_suite
from rgp_zoo.bench.store import read_results
from rgp_zoo.data.normalise import fit_normalisers, normalise_batch
from rgp_zoo.metrics import score_forecast


def _run(suite, pdir, out, regs, **kw):  # noqa: ANN001, ANN202
    plan = check_suite(load_suite(suite), regs, preset_dirs=[pdir])
    return run_suite(
        plan, out, registries=regs, progress=False, echo=lambda s: None, **kw
    )


def test_thesis_mse_includes_the_exact_seed(tmp_path, doubles) -> None:  # noqa: ANN001
    # one normalisation for both scores, so mse_thesis = mse · H / T exactly
    pdir = tmp_path / "p"
    write_preset(pdir, "pt", architecture="double_point", normalisation="none")
    suite = write_suite(tmp_path, presets=("pt",), seeds=1, horizon=30)
    rec = _run(suite, pdir, tmp_path / "o", doubles).ran[0]
    m = rec["metrics"]
    assert m["mse_thesis"] == pytest.approx(m["mse"] * 30 / 50, rel=1e-12)
    assert np.isnan(m["nlpd"]) and np.isnan(m["coverage"]).all()  # point forecast
    assert rec["deterministic"]


def test_per_sequence_thesis_score_uses_each_test_sequences_own_statistics(
    tmp_path,
    doubles,  # noqa: ANN001
) -> None:
    pdir = tmp_path / "p"
    write_preset(pdir, "ps", normalisation="per_sequence")
    suite = write_suite(tmp_path, presets=("ps",), datasets=("toy_control",), seeds=1)
    rec = _run(suite, pdir, tmp_path / "o", doubles).ran[0]
    # recompute both numbers by hand for the first test sequence
    preset = load_preset("ps", [pdir])
    arch = doubles.get_architecture("double")
    data = doubles.load_dataset("toy_control")
    seed = task_seed("ps", "toy_control", 0)
    train_n = normalise_batch(data.train, fit_normalisers(data.train, "per_sequence"))
    fitted = arch.fit(
        train_n, preset.build_config(arch), preset.train_config(), seed=seed
    )
    seq = data.test[0]
    own = fit_normalisers(data.test, "per_sequence")[0].transform(seq)
    pred = arch.predict(
        fitted, own, seed_length=20, horizon=30, num_paths=8,
        seed=sequence_seed(seed, seq.name),
    )
    thesis = score_forecast(pred.samples, own.y[:50], 20).mse_thesis
    train_stats = fit_normalisers(data.test, "global", reference=data.train)[0]
    hon = train_stats.transform(seq)
    pred = arch.predict(
        fitted, hon, seed_length=20, horizon=30, num_paths=8,
        seed=sequence_seed(seed, seq.name),
    )
    honest = score_forecast(pred.samples, hon.y[:50], 20).mse
    assert rec["per_sequence"]["mse_thesis"][0] == pytest.approx(thesis, rel=1e-12)
    assert rec["per_sequence"]["mse"][0] == pytest.approx(honest, rel=1e-12)
    assert thesis != pytest.approx(honest)


@pytest.mark.slow  # real baselines fitted and simulated end to end
def test_real_baselines_run_through_the_harness(tmp_path) -> None:  # noqa: ANN001
    regs = Registries()
    if not {"zero_velocity", "linear_ar"} <= set(regs.list_architectures()):
        pytest.skip("baselines not registered")
    suite = write_suite(
        tmp_path,
        presets=("zero_velocity", "linear_ar"),
        datasets=("sine", "toy_control"),
        seeds=1,
        num_paths=16,
    )
    plan = check_suite(load_suite(suite), regs)
    s = run_suite(
        plan, tmp_path / "o", registries=regs, progress=False, echo=lambda s: None
    )
    assert not s.failures, [r["error"] for r in s.failures]
    ds = read_results(tmp_path / "o")
    zv = ds.sel(preset="zero_velocity")
    assert bool(zv["deterministic"].all()) and np.isnan(zv["nlpd"].values).all()
    assert np.isfinite(ds.sel(preset="linear_ar")["nlpd"].values).all()
    mse = ds["mse"].sel(dataset="sine", seed=0)
    assert float(mse.sel(preset="linear_ar")) < float(mse.sel(preset="zero_velocity"))


@pytest.mark.slow
@pytest.mark.timeout(420)
def test_quick_suite_from_the_command_line(tmp_path) -> None:  # noqa: ANN001
    # the GP-NARX part of the README's main command (the latent, state-space and
    # GRU presets compile for minutes; the README check runs the whole suite)
    out = tmp_path / "quick"
    res = run_cli(
        "run", "--suite", "quick", "--out", str(out), "--only", "narx_*", timeout=400
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert "dataset sine" in res.stdout and "narx_toy" in res.stdout
    ds = read_results(out)
    presets = [str(p) for p in ds["preset"].values]
    datasets = [str(d) for d in ds["dataset"].values]
    assert set(presets) == set(load_suite("quick").presets)  # the whole suite
    ran = set(load_suite("quick").restrict("narx_*").pairs())
    for pi, p in enumerate(presets):
        for di, d in enumerate(datasets):
            statuses = set(ds["status"].values[pi, di])
            # the rest is "missing": not run (--only) or outside the suite's grids
            assert statuses <= ({"ok", "skipped"} if (p, d) in ran else {"missing"}), (
                p, d, statuses)
