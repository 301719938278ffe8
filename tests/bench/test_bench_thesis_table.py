"""The thesis's Tables 4.1 and 4.2 from a synthetic ``results.nc``, and foot skate.

The results are fabricated with :func:`rgp_zoo.bench.store.assemble` from task
records (no training), so every cell's expected text is computed here from the
numbers put in: mean ± s.e. over 3 seeds, the thesis value beside it, "—" and the
reason for runs that are missing, failed or not in the suite.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rgp_zoo.bench.cells import fmt
from rgp_zoo.bench.report import render_markdown
from rgp_zoo.bench.store import assemble, read_results, write_results
from rgp_zoo.bench.thesis_tables import thesis_sections

THESIS = {
    "fo_v1": {
        "cmu_walk": [0.458, 0.432, 0.405, 0.443],
        "cmu_run": [0.413, 0.492, 0.416, 0.424],
    },
    "latent_v1": {
        "cmu_walk": [0.337, 0.245, 0.308, 0.311],
        "cmu_run": [0.347, 0.346, 0.303, 0.335],
    },
    "latent_v3": {
        "cmu_walk_run": [0.339, 0.26, 0.272, 0.355, 0.33, 0.305, 0.296, 0.343]
    },
}
TABLES = {
    "latent_v3": {
        "table_4_2": {
            "cmu_walk_run": [0.351, 0.256, 0.266, 0.334, 0.338, 0.318, 0.306, 0.34]
        }
    }
}
PRESETS = ["fo_v1", "latent_v1", "latent_v3", "zero_velocity"]
DATASETS = ["cmu_walk", "cmu_run", "cmu_walk_run"]
LEVELS = (0.5, 0.9)


def _value(p: int, d: int, s: int, q: int) -> float:
    """A distinct, known MSE per (preset, dataset, seed, sequence)."""
    return 0.2 + 0.1 * p + 0.01 * d + 0.003 * s + 0.02 * q + 0.001 * (s * s)


def _record(p: str, d: str, s: int, status: str = "ok") -> dict:
    pi, di = PRESETS.index(p), DATASETS.index(d)
    n = 8 if d == "cmu_walk_run" else 4
    labels = ["walk"] * 4 + ["run"] * 4 if n == 8 else [""] * 4
    mse = [_value(pi, di, s, q) for q in range(n)]
    return {
        "status": status,
        "task_seed": 100 + s,
        "error": "" if status == "ok" else "RuntimeError: boom",
        "metrics": {
            "mse": 1.0 + s,
            "mse_thesis": float(np.mean(mse)),
            "nlpd": 2.0 + s,
            "crps": 0.5,
            "calibration_error": 0.1,
            "elbo_per_obs": -1.0,
            "coverage": [0.4, 0.8],
            "foot_skate": 10.0 + 2 * s,
            "foot_skate_truth": 13.0,
        },
        "per_sequence": {
            "names": [f"{d}_{q}" for q in range(n)],
            "labels": labels,
            "mse": mse,
            "mse_thesis": mse,
            "foot_skate": [10.0 + 2 * s] * n,
        },
        "fit_seconds": 1.0,
        "wall_seconds": 2.0,
    }


def _results(tmp_path: Path):  # noqa: ANN202
    recs = {}
    for s in range(3):
        recs["fo_v1", "cmu_walk", s] = _record("fo_v1", "cmu_walk", s)
        # fo_v1 on cmu_run: not run yet (missing)
        recs["latent_v1", "cmu_walk", s] = _record(
            "latent_v1", "cmu_walk", s, "failed" if s == 1 else "ok"
        )
        recs["latent_v1", "cmu_run", s] = _record("latent_v1", "cmu_run", s, "diverged")
        recs["latent_v3", "cmu_walk_run", s] = _record("latent_v3", "cmu_walk_run", s)
        for d in ("cmu_walk", "cmu_run"):
            recs["zero_velocity", d, s] = _record("zero_velocity", d, s)
    ds = assemble(
        recs,
        presets=PRESETS,
        datasets=DATASETS,
        seeds=3,
        levels=LEVELS,
        config_hashes={},
        groups=dict.fromkeys(DATASETS, "mocap"),
        skipped={},
        attrs={"suite": "thesis", "thesis": THESIS, "thesis_tables": TABLES},
    )
    write_results(ds, tmp_path / "results.nc")
    return read_results(tmp_path)  # labels and attrs survive the round trip


def _expected(p: int, d: int, q: int, seeds=(0, 1, 2)) -> str:
    v = np.array([_value(p, d, s, q) for s in seeds])
    text = fmt(float(v.mean()))
    if len(v) > 1:
        text += f" ± {fmt(float(v.std(ddof=1) / math.sqrt(len(v))))}"
    return text


def _row(lines: list[str], start: str, after: str = "") -> list[str]:
    """The cells of the first table row starting with ``start`` after ``after``."""
    k = lines.index(after) if after else 0
    row = next(x for x in lines[k:] if x.startswith(start))
    return [c.strip() for c in row.strip("|").split("|")][1:]


def _section(lines: list[str], title: str) -> list[str]:
    return lines[next(i for i, x in enumerate(lines) if x.startswith(title)) :]


def test_table_4_1_cells_thesis_values_and_missing(tmp_path: Path) -> None:
    lines = thesis_sections(_results(tmp_path))
    t41 = _section(lines, "### Table 4.1")
    assert t41[6 + 0].startswith("| variant | walk 1 | walk 2 |")
    fo = _row(t41, "| `fo_v1`")
    # walk from cmu_walk: mean ± s.e. over 3 seeds with the thesis value beside it
    assert fo[:4] == [
        f"{_expected(0, 0, q)} ({THESIS['fo_v1']['cmu_walk'][q]:.3f})" for q in range(4)
    ]
    # run never ran: a dash and the reason, the thesis value still shown
    assert fo[4:] == [f"— not run yet ({v:.3f})" for v in THESIS["fo_v1"]["cmu_run"]]
    lv1 = _row(t41, "| `latent_v1`")
    # seed 1 failed: two seeds, flagged with n
    assert lv1[0] == f"{_expected(1, 0, 0, seeds=(0, 2))} (n=2) (0.337)"
    assert lv1[4:] == [f"— diverged ({v:.3f})" for v in THESIS["latent_v1"]["cmu_run"]]
    # the mixed model fills both halves from its 8 labelled sequences
    lv3 = _row(t41, "| `latent_v3`")
    ref = THESIS["latent_v3"]["cmu_walk_run"]
    assert lv3 == [f"{_expected(2, 2, q)} ({ref[q]:.3f})" for q in range(8)]
    # a baseline: no thesis value; fo_v2 etc. are not in this suite, so no row
    zv = _row(t41, "| `zero_velocity`")
    assert zv[:4] == [_expected(3, 0, q) for q in range(4)]
    assert zv[4:] == [_expected(3, 1, q) for q in range(4)]
    assert not any(x.startswith("| `fo_v2`") for x in t41)
    assert any("not like-for-like" in x for x in t41)


def test_se_over_three_seeds_by_hand(tmp_path: Path) -> None:
    lines = thesis_sections(_results(tmp_path))
    v = np.array([_value(0, 0, s, 2) for s in range(3)])
    se = np.sqrt(np.sum((v - v.mean()) ** 2) / 2) / np.sqrt(3)
    assert _row(lines, "| `fo_v1`")[2] == f"{v.mean():.3f} ± {se:.3f} (0.405)"


def test_table_4_2_uses_its_own_thesis_values(tmp_path: Path) -> None:
    lines = _section(thesis_sections(_results(tmp_path)), "### Table 4.2")
    hd1 = _row(lines, "| latent V3 HD1 (`latent_v3`)")
    ref = TABLES["latent_v3"]["table_4_2"]["cmu_walk_run"]
    assert hd1 == [f"{_expected(2, 2, q)} ({ref[q]:.3f})" for q in range(8)]
    assert _row(lines, "| latent V3 HD2") == ["— not in suite"] * 8
    v1 = _row(lines, "| latent V1 HD1 (`latent_v1`)")  # no table_4_2: its [thesis]
    assert v1[1] == f"{_expected(1, 0, 1, seeds=(0, 2))} (n=2) (0.245)"


def test_extras_honest_scores_and_foot_skate(tmp_path: Path) -> None:
    lines = _section(thesis_sections(_results(tmp_path)), "### Beyond the thesis")
    header = next(x for x in lines if x.startswith("| variant | data"))
    assert "foot skate cm/s" in header and "cov. 90 %" in header
    fo_walk = _row(lines, "| `fo_v1` | cmu_walk")
    # n, MSE (1, 2, 3 → 2 ± 0.577), NLPD, CRPS, coverage 0.8, foot skate 12 ± 1.155
    assert fo_walk[1:3] == ["3", "2.000 ± 0.577"]
    assert fo_walk[-2].startswith("0.800")  # equal seeds: s.e. is round-off
    assert fo_walk[-1] == "12.000 ± 1.155"
    assert _row(lines, "| `fo_v1` | cmu_run")[2] == "— not run yet"
    assert _row(lines, "| `latent_v3` | cmu_walk_run")[1] == "3"
    assert _row(lines, "| recorded test frames | cmu_walk")[-1] == "13.000"


def test_page_has_the_section_only_with_thesis_numbers(tmp_path: Path) -> None:
    ds = _results(tmp_path)
    page = render_markdown(ds)
    assert "## Thesis tables" in page and page.count("_Provenance:") >= 3
    ds.attrs["thesis"] = "{}"
    assert thesis_sections(ds) == []
    assert "## Thesis tables" not in render_markdown(ds)


def test_forecast_foot_skate_of_a_sliding_pose(shared_data: Path) -> None:
    from rgp_zoo.bench.protocol import forecast_foot_skate
    from rgp_zoo.data.mocap import read_asf

    skel = read_asf(shared_data / "cmu" / "subject35" / "35.asf")
    T, step = 30, 0.3  # ASF units per frame along x
    y = np.zeros((T, skel.n_channels))
    y[:, 0] = step * np.arange(T)
    expect = step * skel.cm_per_unit * 30.0  # cm/s at 30 Hz, under the 100 cm/s gate
    assert forecast_foot_skate(y, skel, 30.0, 5) == pytest.approx(expect, rel=1e-9)
    assert forecast_foot_skate(np.zeros_like(y), skel, 30.0, 5) == pytest.approx(0.0)
    y[7, 3] = np.nan
    assert math.isnan(forecast_foot_skate(y, skel, 30.0, 5))
    assert math.isnan(forecast_foot_skate(y[:6], skel, 30.0, 5))  # one frame left


def test_evaluate_records_foot_skate_and_labels(shared_data: Path) -> None:
    from rgp_zoo.bench.presets import parse_preset
    from rgp_zoo.bench.protocol import evaluate
    from rgp_zoo.bench.testing import get_architecture
    from rgp_zoo.data.mocap import read_asf
    from rgp_zoo.data.sequence import Sequence, SequenceBatch

    skel = read_asf(shared_data / "cmu" / "subject35" / "35.asf")
    rng = np.random.default_rng(0)

    def seq(name: str, label: str) -> Sequence:
        y = 1e-3 * rng.standard_normal((40, skel.n_channels))
        y[:, 0] += 0.3 * np.arange(40)
        return Sequence(y, name=name, label=label, frame_rate=30.0)

    preset = parse_preset(
        {
            "name": "d",
            "architecture": "double",
            "description": "d",
            "protocol": {"normalisation": "global", "seed_length": 20},
        }
    )
    res = evaluate(
        get_architecture("double"),
        preset,
        SequenceBatch([seq("a", "walk"), seq("b", "run")]),
        SequenceBatch([seq("c", "walk"), seq("e", "run")]),
        train_config=preset.train,
        seed=0,
        num_paths=4,
        horizon=None,
        levels=(0.9,),
        skeleton=skel,
    )
    assert res.per_sequence["labels"] == ["walk", "run"]
    assert len(res.per_sequence["foot_skate"]) == 2
    truth = 0.3 * skel.cm_per_unit * 30.0
    assert res.metrics["foot_skate_truth"] == pytest.approx(truth, rel=0.05)
    assert np.isfinite(res.metrics["foot_skate"])


def test_thesis_sub_tables_parse_and_bad_values_name_the_table() -> None:
    from rgp_zoo.bench.errors import PresetError
    from rgp_zoo.bench.presets import parse_preset

    base = {"name": "p", "architecture": "double", "description": "d"}
    p = parse_preset(
        {**base, "thesis": {"cmu_run": [0.3, 0.4], "table_4_2": {"cmu_run": [0.5]}}}
    )
    assert p.thesis == {"cmu_run": (0.3, 0.4)}
    assert p.thesis_tables == {"table_4_2": {"cmu_run": (0.5,)}}
    with pytest.raises(PresetError, match=r"\[thesis.table_4_2\] cmu_run must be"):
        parse_preset({**base, "thesis": {"table_4_2": {"cmu_run": ["x"]}}})


def test_thesis_suite_is_complete_and_its_presets_build() -> None:
    from rgp_zoo.bench.spec import check_suite, load_suite

    plan = check_suite(load_suite("thesis"), load_data=False)
    assert not [p for p in plan.problems if "preset" in str(p)], plan.problems
    for name in ("latent_v1", "latent_v3"):
        assert "table_4_2" in plan.presets[name].thesis_tables
    assert len(plan.presets["latent_v3"].thesis["cmu_walk_run"]) == 8
