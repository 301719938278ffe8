"""Recalibration inside the harness (issue 24): training data only, opt-in, stored.

The test doubles (:mod:`rgp_zoo.bench.testing`) give fast tasks: the tail split
and its edge cases, that the test split plays no part in the factors, that raw
scores are unchanged, the suite keys and hashes, ``results.nc``'s new variables
(NaN for point forecasts and for records without calibration), then one real
GP-NARX on the sine with a few SVI steps.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from bench_helpers import DOUBLES, write_preset, write_suite

from rgp_zoo.bench.calibration import (
    MIN_TAIL_STEPS,
    CalibrationError,
    CalibrationSettings,
    calibration_folds,
    tail_split,
)
from rgp_zoo.bench.errors import SpecError
from rgp_zoo.bench.presets import load_preset
from rgp_zoo.bench.protocol import evaluate
from rgp_zoo.bench.runner import run_suite
from rgp_zoo.bench.spec import check_suite, load_suite, parse_suite
from rgp_zoo.bench.store import assemble, read_results
from rgp_zoo.bench.testing import get_architecture, load_dataset
from rgp_zoo.data.sequence import Sequence, SequenceBatch

LEVELS = (0.5, 0.8, 0.9, 0.95)
L = 20


def _batch(*lengths: int) -> SequenceBatch:
    rng = np.random.default_rng(0)
    return SequenceBatch(
        Sequence(rng.standard_normal((t, 2)), name=f"s{i}")
        for i, t in enumerate(lengths)
    )


# ------------------------------------------------------------------ the split
def test_tail_split_cuts_the_last_fraction_and_keeps_short_sequences_whole() -> None:
    train = _batch(200, 100, 40)
    heads, tails, whole = tail_split(train, 0.3, L)
    assert [s.T for s in tails] == [60, 30]  # ceil(0.3 T), at least L + 5 = 25
    assert [s.T for s in heads] == [140, 70]
    assert [s.name for s in whole] == ["s2"]  # 40 < 2 (L + 5): no tail
    np.testing.assert_array_equal(np.concatenate([heads[0].y, tails[0].y]), train[0].y)
    # a short sequence's tail is stretched to L + 5 frames when its head allows
    _, tails, _ = tail_split(_batch(60), 0.1, L)
    assert tails[0].T == L + MIN_TAIL_STEPS


def test_tail_split_without_a_long_enough_sequence_says_what_is_needed() -> None:
    with pytest.raises(CalibrationError, match=r"at least 50 frames.*'loo'"):
        tail_split(_batch(42, 44, 49), 0.3, L)


def test_loo_needs_two_training_sequences() -> None:
    folds = calibration_folds(_batch(50, 60, 70), CalibrationSettings("loo"), L)
    assert [(len(a), b[0].name) for a, b in folds] == [
        (2, "s0"),
        (2, "s1"),
        (2, "s2"),
    ]
    with pytest.raises(CalibrationError, match="at least 2.*'tail'"):
        calibration_folds(_batch(200), CalibrationSettings("loo"), L)


def test_auto_leaves_one_out_with_several_sequences_else_uses_a_tail() -> None:
    auto = CalibrationSettings("auto", 0.3)
    several, single = _batch(50, 60, 70), _batch(200)
    assert auto.resolved(several) == "loo" and auto.resolved(single) == "tail"
    assert [b[0].name for _, b in calibration_folds(several, auto, L)] == [
        "s0", "s1", "s2"
    ]
    ((fit_on, tails),) = calibration_folds(single, auto, L)
    assert [s.T for s in fit_on] == [140] and [s.T for s in tails] == [60]
    assert auto.identity() == {"calibration": "auto", "calibration_fraction": 0.3}


def test_bad_settings_are_refused() -> None:
    with pytest.raises(CalibrationError, match="one of"):
        CalibrationSettings("conformal")
    with pytest.raises(CalibrationError, match=r"\(0, 1\)"):
        CalibrationSettings("tail", 1.0)


# ------------------------------------------------------------- suite keys
def _suite(**extra):  # noqa: ANN003, ANN202
    return parse_suite({"name": "s", "presets": ["p"], "datasets": ["d"], **extra})


def test_suite_without_calibration_keeps_its_hash_and_evaluation() -> None:
    plain = _suite()
    assert "calibration" not in plain.evaluation()
    assert plain.calibration_settings is None
    tail = _suite(calibration="tail")
    assert tail.evaluation()["calibration"] == "tail"
    assert tail.evaluation()["calibration_fraction"] == 0.3
    assert tail.hash != plain.hash
    assert _suite(calibration="tail", calibration_fraction=0.4).hash != tail.hash
    loo = _suite(calibration="loo")
    assert "calibration_fraction" not in loo.evaluation()
    assert loo.hash not in (plain.hash, tail.hash)


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        ({"calibration": "conformal"}, "calibration must be one of"),
        ({"calibration": "loo", "calibration_fraction": 0.3}, "'tail' or 'auto' only"),
        ({"calibration_fraction": 0.3}, "'tail' or 'auto' only"),
        ({"calibration": "tail", "calibration_fraction": 1.5}, r"\(0, 1\)"),
    ],
)
def test_bad_suite_calibration_keys_are_refused(extra, match) -> None:  # noqa: ANN001
    with pytest.raises(SpecError, match=match):
        _suite(**extra)


# --------------------------------------------------------- the protocol
def _evaluate(pdir: Path, dataset, preset="d1", calibration=None):  # noqa: ANN001, ANN202
    preset = load_preset(preset, [pdir])
    arch = get_architecture(preset.architecture)
    return evaluate(
        arch,
        preset,
        dataset.train,
        dataset.test,
        train_config=preset.train,
        seed=7,
        num_paths=60,
        horizon=60,
        levels=LEVELS,
        calibration=calibration,
    )


def test_calibration_never_reads_the_test_split_and_leaves_raw_scores(
    tmp_path: Path,
) -> None:
    pdir = tmp_path / "presets"
    write_preset(pdir, "d1", config={"noise_scale": 0.4})
    ds = load_dataset("toy_control")
    settings = CalibrationSettings("tail", 0.3)
    res = _evaluate(pdir, ds, calibration=settings)
    raw = _evaluate(pdir, ds)
    for k in ("mse", "nlpd", "crps", "calibration_error", "coverage"):
        assert res.metrics[k] == raw.metrics[k], k  # raw scores unchanged
    s = res.metrics["spread_factor"]
    assert s > 1.5  # paths at 0.4 of the residual spread: widened
    assert res.metrics["coverage_cal"][2] > raw.metrics["coverage"][2]
    # the test sequences perturbed beyond recognition: same factors
    rng = np.random.default_rng(0)
    test2 = SequenceBatch(
        q.with_arrays(3.0 * q.y + rng.standard_normal(q.y.shape), q.u) for q in ds.test
    )
    res2 = _evaluate(pdir, dataclasses.replace(ds, test=test2), calibration=settings)
    assert res2.metrics["spread_factor"] == s
    assert res2.per_step["spread_factor_h"] == res.per_step["spread_factor_h"]
    assert res2.calibration["coverage"] == res.calibration["coverage"]
    assert res2.metrics["mse"] != res.metrics["mse"]  # the test data did change
    # ... and the training data does move them
    train2 = SequenceBatch(q.with_arrays(0.5 * q.y, q.u) for q in ds.train[:2])
    res3 = _evaluate(pdir, dataclasses.replace(ds, train=train2), calibration=settings)
    assert res3.metrics["spread_factor"] != s


def test_calibrated_scores_match_rescored_rescaled_paths(tmp_path: Path) -> None:
    from rgp_zoo.bench.scoring import moving_channels, score_paths
    from rgp_zoo.metrics.recalibration import rescale_spread

    pdir = tmp_path / "presets"
    write_preset(pdir, "d1", config={"noise_scale": 0.5})
    ds = load_dataset("sine")
    res = _evaluate(pdir, ds, calibration=CalibrationSettings())
    s = res.metrics["spread_factor"]
    ((paths, truth),) = res.samples.values()
    sc = score_paths(
        rescale_spread(paths, s),
        truth,
        L,
        res.normalisers[0]["honest"],
        moving=moving_channels(ds.train),
        levels=LEVELS,
    )
    assert res.metrics["nlpd_cal"] == pytest.approx(sc.nlpd, rel=1e-9)
    assert res.metrics["crps_cal"] == pytest.approx(sc.crps, rel=1e-9)
    np.testing.assert_allclose(res.metrics["coverage_cal"], sc.coverage)
    assert res.metrics["calibration_error_cal"] == pytest.approx(sc.calibration_error)
    H = truth.shape[0] - L
    assert len(res.per_step["spread_factor_h"]) == H
    assert np.asarray(res.per_step["coverage_cal_per_step"]).shape == (H, 4)
    assert res.calibration_seconds > 0


def test_point_forecasts_are_left_uncalibrated(tmp_path: Path) -> None:
    pdir = tmp_path / "presets"
    write_preset(pdir, "dp", architecture="double_point")
    res = _evaluate(pdir, load_dataset("sine"), "dp", CalibrationSettings())
    assert math.isnan(res.metrics["spread_factor"])
    assert all(math.isnan(c) for c in res.metrics["coverage_cal"])
    assert math.isnan(res.metrics["crps_cal"])  # NaN, not the raw CRPS
    assert res.calibration is None and res.calibration_seconds is None


def test_a_dataset_too_short_for_tails_fails_the_task_clearly(tmp_path: Path) -> None:
    pdir = tmp_path / "presets"
    write_preset(pdir, "d1")
    ds = load_dataset("sine")
    short = dataclasses.replace(ds, train=SequenceBatch([ds.train[0].slice(0, 45)]))
    with pytest.raises(CalibrationError, match="at least 50 frames"):
        _evaluate(pdir, short, calibration=CalibrationSettings("tail"))


# ------------------------------------------------------- records, results.nc
def _run(tmp_path: Path, extra: str, out: str):  # noqa: ANN202
    pdir = tmp_path / "presets"
    write_preset(pdir, "d1", config={"noise_scale": 0.5})
    write_preset(pdir, "dp", architecture="double_point")
    suite = write_suite(
        tmp_path,
        presets=("d1", "dp"),
        datasets=("sine", "toy_control"),
        seeds=1,
        num_paths=40,
        horizon=40,
        extra=extra,
    )
    plan = check_suite(load_suite(suite), DOUBLES, preset_dirs=[pdir])
    summary = run_suite(
        plan, tmp_path / out, registries=DOUBLES, progress=False, echo=lambda s: None
    )
    return summary, read_results(tmp_path / out)


def test_results_hold_raw_and_calibrated_scores(tmp_path: Path) -> None:
    summary, ds = _run(tmp_path, 'calibration = "tail"', "cal")
    assert not summary.failures
    d1 = ds.sel(preset="d1", seed=0)
    for k in ("coverage_cal", "coverage_cal_h"):
        assert ds[k].dims == ("preset", "dataset", "seed", "level")
        assert np.isfinite(d1[k]).all()
        assert ds[f"{k}_seq"].dims[-2:] == ("sequence", "level")
    for k in ("nlpd_cal", "crps_cal", "calibration_error_cal", "nlpd_cal_h"):
        assert np.isfinite(d1[k]).all(), k
        assert ds[k].attrs["orientation"] == "lower"
    assert ds["coverage_cal"].attrs["orientation"] == "nominal"
    assert ds["spread_factor_h"].dims[-1] == "horizon"
    assert ds["coverage_cal_per_step"].dims[-2:] == ("horizon", "level")
    assert (d1["spread_factor"] > 1).all()
    assert (d1["calibration_seconds"] > 0).all()
    dp = ds.sel(preset="dp", seed=0)
    assert np.isnan(dp["spread_factor"]).all() and np.isnan(dp["crps_cal"]).all()
    assert np.isnan(dp["calibration_seconds"]).all()
    rec = json.loads((tmp_path / "cal/tasks/d1__toy_control__seed0.json").read_text())
    assert rec["calibration"]["calibration"] == "tail"
    assert rec["calibration"]["sequences"] == [
        "toy_control_train0",
        "toy_control_train1",
        "toy_control_train2",
    ]
    assert rec["calibration_seconds"] > 0


def test_results_without_calibration_have_nan_calibrated_scores(
    tmp_path: Path,
) -> None:
    summary, ds = _run(tmp_path, "", "plain")
    assert not summary.failures
    rec = json.loads((tmp_path / "plain/tasks/d1__sine__seed0.json").read_text())
    assert "calibration" not in rec and "calibration_seconds" not in rec
    for k in ("spread_factor", "coverage_cal", "nlpd_cal", "calibration_seconds"):
        assert np.isnan(ds[k]).all(), k
    assert np.isfinite(ds["coverage"].sel(preset="d1")).all()


def test_old_and_calibrated_records_merge(tmp_path: Path) -> None:
    _, cal = _run(tmp_path, 'calibration = "tail"', "cal")
    rec_cal = json.loads((tmp_path / "cal/tasks/d1__sine__seed0.json").read_text())
    old = json.loads(json.dumps(rec_cal))
    for k in ("calibration", "calibration_seconds"):
        old.pop(k)
    for k in list(old["metrics"]):
        if "_cal" in k or k == "spread_factor":
            old["metrics"].pop(k)
    for part in ("per_sequence", "per_step"):
        for k in list(old[part]):
            if "_cal" in k or k in ("spread_factor_h", "coverage_per_step"):
                old[part].pop(k)
    ds = assemble(
        {("d1", "sine", 0): old, ("d1", "sine", 1): rec_cal},
        presets=["d1"],
        datasets=["sine"],
        seeds=2,
        levels=LEVELS,
        config_hashes={"d1": "x"},
        groups={"sine": "toy"},
        skipped={},
        attrs={},
    )
    a = ds.sel(preset="d1", dataset="sine")
    assert np.isnan(a["coverage_cal"].sel(seed=0)).all()
    assert np.isfinite(a["coverage_cal"].sel(seed=1)).all()
    assert np.isnan(a["spread_factor_h"].sel(seed=0)).all()
    np.testing.assert_allclose(
        a["coverage"].sel(seed=0), a["coverage"].sel(seed=1)
    )  # the same task, the raw scores agree


# ------------------------------------------------------- a real model
@pytest.mark.slow  # a real SVI fit and its calibration refit, compiled for this test
def test_real_gp_narx_on_the_sine_calibrates_end_to_end(tmp_path: Path) -> None:
    pytest.importorskip("numpyro")
    suite = write_suite(
        tmp_path,
        presets=("narx_toy",),
        datasets=("sine",),
        seeds=1,
        num_paths=30,
        horizon=40,
        extra='calibration = "tail"\n[train]\nmax_steps = 30',
    )
    plan = check_suite(load_suite(suite), DOUBLES)
    summary = run_suite(
        plan, tmp_path / "out", registries=DOUBLES, progress=False, echo=lambda s: None
    )
    assert not summary.failures, summary.failures[0]["error"]
    ds = read_results(tmp_path / "out").sel(preset="narx_toy", dataset="sine", seed=0)
    s = float(ds["spread_factor"])
    assert np.isfinite(s) and 0.02 <= s <= 50
    assert np.isfinite(ds["coverage_cal"]).all()
    assert np.isfinite(ds["spread_factor_h"].isel(horizon=slice(0, 40))).all()
    assert float(ds["calibration_seconds"]) > 0
