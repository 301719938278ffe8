"""The report's calibration table and plot: raw beside recalibrated scores for the
presets a suite recalibrated; absent for results without calibration."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from test_bench_report import _record, _results

from rgp_zoo.bench.report import (
    calibration_table,
    has_calibration,
    render_markdown,
    write_plots,
)
from rgp_zoo.bench.store import read_results


def _calibrated(preset: str, seed: int, *, cov90: float, cal90: float,
                factor: float) -> dict:
    rec = _record(preset, seed, mse=0.2, elbo=1.0, cov90=cov90)
    steps = 5
    rec["metrics"] |= {
        "coverage_cal": [0.5, 0.8, cal90, 0.95],
        "coverage_cal_h": [0.5, 0.8, cal90, 0.95],
        "calibration_error_cal": abs(cal90 - 0.9),
        "calibration_error_cal_h": abs(cal90 - 0.9),
        "nlpd_cal": -0.5,
        "crps_cal": 0.15,
        "spread_factor": factor,
    }
    rec["per_step"] |= {
        "spread_factor_h": [factor] * steps,
        "coverage_per_step": [[0.5, 0.8, cov90, 0.95]] * steps,
        "coverage_cal_h_per_step": [[0.5, 0.8, cal90, 0.95]] * steps,
    }
    return rec


def _folder(tmp_path: Path) -> Path:
    return _results(tmp_path / "res", [
        _calibrated("narrow", s, cov90=0.6, cal90=0.88, factor=2.0) for s in (0, 1)
    ] + [
        _calibrated("wide", s, cov90=0.99, cal90=0.95, factor=0.7) for s in (0, 1)
    ] + [_record("plain", s, mse=0.3, elbo=1.0, cov90=0.5) for s in (0, 1)])


def test_calibration_table_shows_raw_and_calibrated(tmp_path: Path) -> None:
    ds = read_results(_folder(tmp_path))
    assert has_calibration(ds) and has_calibration(ds, 0)
    table = calibration_table(ds, 0)
    # two tables of the same rows (coverage and calibration error; NLPD, CRPS, s)
    assert sum(line.startswith("| preset") for line in table) == 2
    rows: dict[str, list[str]] = {}
    for line in table:
        if line.startswith("| ") and not line.startswith("| preset"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows[cells[0]] = rows.get(cells[0], []) + (
                cells[1:] if cells[0] not in rows else cells[2:]
            )
    assert set(rows) == {"narrow", "wide"}  # "plain" was not recalibrated
    # n, cov raw, cov cal, cov cal/step, ..., spread factor last
    assert rows["narrow"][1].startswith("0.600") and rows["narrow"][2].startswith(
        "**0.880")  # 0.88 is closer to 0.9 than 0.95
    assert rows["wide"][1].startswith("**0.990")  # raw: 0.99 beats 0.6
    assert rows["narrow"][-1].startswith("2.000") and "**" not in rows["narrow"][-1]
    md = render_markdown(ds, images="img")
    assert "Calibration" in md and "img/calibration.png" in md


def test_calibration_plot_is_drawn(tmp_path: Path) -> None:
    ds = read_results(_folder(tmp_path))
    paths = write_plots(ds, tmp_path / "img")
    assert tmp_path / "img" / "calibration.png" in paths
    assert (tmp_path / "img" / "calibration.png").stat().st_size > 10_000


def test_no_calibration_no_table(tmp_path: Path) -> None:
    folder = _results(tmp_path / "res", [_record("a", 0, mse=0.1, elbo=1.0,
                                                 cov90=0.9)])
    ds = read_results(folder)
    assert not has_calibration(ds) and calibration_table(ds, 0) == []
    md = render_markdown(ds, images="img")
    assert "calibration.png" not in md
    assert np.all(~np.isfinite(ds["spread_factor"].values))
