"""Report tables: mean ± s.e. with n, bold by orientation, provenance, --check."""

from __future__ import annotations

from pathlib import Path

import pytest
from bench_helpers import run_cli

from rgp_zoo.bench.report import render_markdown, report
from rgp_zoo.bench.store import FORMAT_VERSION, assemble, write_results

LEVELS = (0.5, 0.8, 0.9, 0.95)


def _record(
    preset: str, seed: int, *, mse: float, elbo: float, cov90: float, status: str = "ok"
) -> dict:
    cov = [0.5, 0.8, cov90, 0.95]
    return {
        "format_version": FORMAT_VERSION,
        "key": {"preset": preset, "dataset": "sine", "seed": seed},
        "task_seed": seed,
        "status": status,
        "error": "" if status == "ok" else "boom",
        "metrics": {
            "mse": mse,
            "mse_thesis": mse / 2,
            "rmse": mse**0.5,
            "nlpd": -mse,
            "crps": mse,
            "calibration_error": 0.1,
            "elbo_per_obs": elbo,
            "coverage": cov,
        },
        "per_step": {"mse": [mse] * 5, "crps": [mse] * 5},
        "per_sequence": {"names": ["t0"], "mse": [mse], "mse_thesis": [mse / 2]},
        "elbo_trace": [elbo - 1, elbo],
        "fit_seconds": 1.0 + seed,
    }


def _results(folder: Path, records: list[dict]) -> Path:
    recs = {(r["key"]["preset"], "sine", r["key"]["seed"]): r for r in records}
    presets = list(dict.fromkeys(r["key"]["preset"] for r in records))
    ds = assemble(
        recs,
        presets=presets,
        datasets=["sine"],
        seeds=2,
        levels=LEVELS,
        config_hashes={p: "abc" for p in presets},
        groups={"sine": "toy"},
        skipped={},
        attrs={
            "suite": "fake",
            "commit": "0123456789abcdef",
            "command": "python -m rgp_zoo.bench run --suite fake",
            "created": "2026-01-01 UTC",
            "metrics": ["mse", "elbo_per_obs", "coverage_90"],
        },
    )
    folder.mkdir(parents=True, exist_ok=True)
    write_results(ds, folder / "results.nc")
    (folder / "manifest.json").write_text('{"format_version": 1, "suite": "fake"}')
    return folder


def _rows(md: str) -> dict[str, list[str]]:
    """Rows of the results tables (the compute and preset tables come later)."""
    rows = {}
    for line in md.split("## Compute")[0].splitlines():
        if line.startswith("| ") and not line.startswith("| preset"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows[cells[0]] = cells[1:]
    return rows


@pytest.fixture
def fake(tmp_path: Path) -> Path:
    # a: lowest MSE; b: highest ELBO; c: coverage closest to 0.9 (not the largest)
    return _results(
        tmp_path / "res",
        [
            _record("a", 0, mse=0.10, elbo=1.0, cov90=0.60),
            _record("a", 1, mse=0.12, elbo=1.2, cov90=0.60),
            _record("b", 0, mse=0.30, elbo=3.0, cov90=1.00),
            _record("b", 1, mse=0.50, elbo=3.0, cov90=1.00),
            _record("c", 0, mse=0.20, elbo=2.0, cov90=0.88),
            _record("c", 1, mse=0.20, elbo=2.0, cov90=0.0, status="failed"),
        ],
    )


def test_best_is_bold_by_orientation(fake: Path) -> None:
    from rgp_zoo.bench.store import read_results

    md = render_markdown(read_results(fake))
    rows = _rows(md)
    # columns: n, MSE (lower), ELBO/obs (higher), coverage 90 (nominal)
    assert rows["a"][0] == "2" and rows["c"][0] == "1"
    assert rows["a"][1] == "**0.110 ± 0.010**"
    assert not rows["b"][1].startswith("**") and not rows["c"][1].startswith("**")
    # ELBO/obs: bounds of different models are not comparable, never bolded
    assert rows["b"][2].startswith("3.000") and "**" not in rows["a"][2]
    assert rows["c"][3] == "**0.880**"  # n = 1: no s.e.
    assert not rows["b"][3].startswith("**")  # 1.00 is farther from 0.9
    assert "_Provenance: rgp_zoo" in md and "commit `0123456789ab`" in md
    assert "command: `python -m rgp_zoo.bench run --suite fake`" in md
    assert "`c` seed 1: **failed** — boom" in md
    assert md.index("_Provenance") < md.index("| preset")


def test_check_detects_drift(fake: Path, tmp_path: Path) -> None:
    docs = tmp_path / "docs"
    written = report([fake], docs, plots=True).written
    assert {p.name for p in written} == {
        "fake.md",
        "index.md",
        "elbo.png",
        "horizon.png",
        "reliability.png",
    }
    assert report([fake], docs, check=True).ok
    page = docs / "fake.md"
    page.write_text(page.read_text().replace("0.110", "0.100"))
    res = report([fake], docs, check=True)
    assert not res.ok and "-| a | 2 | **0.100" in res.drifted[0][1]
    # the CLI fails too, and says how to regenerate
    cli = run_cli("report", str(fake), "--docs", str(docs), "--check")
    assert cli.returncode == 1 and "DRIFT" in cli.stdout
    assert "regenerate with" in cli.stdout
    page.unlink()
    assert not report([fake], docs, check=True).ok


def test_index_lists_every_generated_page(fake: Path, tmp_path: Path) -> None:
    docs = tmp_path / "docs"
    report([fake], docs, plots=False)
    index = (docs / "index.md").read_text()
    assert "```{toctree}" in index and "\nfake\n" in index
    assert "| [fake](fake.md) |" in index
    # a page written earlier by another report run stays on the index
    other = docs / "other.md"
    other.write_text((docs / "fake.md").read_text().replace("`fake`", "`other`"))
    report([fake], docs, plots=False)
    assert "\nother\n" in (docs / "index.md").read_text()
    assert report([fake], docs, check=True, plots=False).ok
    (docs / "index.md").write_text("# Results\n")
    res = report([fake], docs, check=True, plots=False)
    assert not res.ok and res.drifted[0][0].name == "index.md"
    # hand-written pages are not generated pages: never listed
    (docs / "notes.md").write_text("# Notes\n")
    report([fake], docs, plots=False)
    assert "notes" not in (docs / "index.md").read_text()


@pytest.mark.slow  # a Sphinx build in a subprocess
@pytest.mark.timeout(300)
def test_generated_pages_build_under_sphinx_w(tiny, tmp_path, doubles) -> None:  # noqa: ANN001
    """Tables, bands, the index and its toctree make a warning-free Sphinx site."""
    pytest.importorskip("sphinx")
    pytest.importorskip("myst_parser")
    import subprocess
    import sys

    from rgp_zoo.bench.runner import run_suite
    from rgp_zoo.bench.spec import check_suite, load_suite

    suite, pdir = tiny
    out = tmp_path / "tiny"
    plan = check_suite(load_suite(suite), doubles, preset_dirs=[pdir])
    run_suite(plan, out, registries=doubles, progress=False, echo=lambda s: None)
    site = tmp_path / "site"
    (site / "results").mkdir(parents=True)
    (site / "conf.py").write_text(
        'project = "t"\nextensions = ["myst_parser"]\n'
        'myst_enable_extensions = ["dollarmath"]\n'
        'suppress_warnings = ["myst.header"]\n'
    )
    (site / "index.md").write_text("# T\n\n```{toctree}\nresults/index\n```\n")
    report([out], site / "results")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-W",
            "--keep-going",
            "-q",
            "-b",
            "html",
            str(site),
            str(tmp_path / "html"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    html = (tmp_path / "html" / "results" / "tiny.html").read_text()
    assert "bands_sine.png" in html and "<table" in html


def test_bold_only_among_comparable_rows_and_oracle_rows_marked(tmp_path: Path) -> None:
    import json

    from rgp_zoo.bench.store import read_results

    def rec(preset, seed, mse, fit, oracle=0.0):  # noqa: ANN001, ANN202
        r = _record(preset, seed, mse=mse, elbo=1.0, cov90=0.9)
        r["fit_seconds"] = fit
        r["metrics"].update(
            oracle_control=oracle, mse_autonomous=mse * 3, channels_excluded=0.0
        )
        return r

    recs = [
        rec("frozen", 0, 2.0, 1e-5),
        rec("frozen", 1, 2.0, 1e-5),
        rec("gp", 0, 0.4, 30.0, oracle=1.0),
        rec("gp", 1, 0.5, 31.0, oracle=1.0),
        rec("ar", 0, 0.6, 0.2),
        rec("ar", 1, 0.6, 0.3),
    ]
    folder = _results(tmp_path / "r", recs)
    ds = read_results(folder)
    ds.attrs["metrics"] = json.dumps(["mse", "fit_seconds"])
    ds.attrs["preset_configs"] = json.dumps(
        {
            "frozen": {"architecture": "zero_velocity"},
            "gp": {"architecture": "gp_narx"},
            "ar": {"architecture": "ridge_ar"},
        }
    )
    md = render_markdown(ds)
    rows = _rows(md)
    assert "**" not in rows["frozen"][2]  # the fastest, but a frozen pose
    assert rows["ar"][2].startswith("**")  # the fastest learned forecaster
    assert rows["gp †"][1].startswith("**0.450")  # best MSE, read oracle controls
    assert rows["gp †"][3] == "**1.350 ± 0.150**"  # MSE (auto u), for oracle rows
    assert "| preset | n | MSE | fit s | MSE (auto u) |" in md
    assert "oracle control" in md and "docs/protocol.md" in md


def test_a_cross_subject_dataset_gets_a_per_subject_table(tmp_path: Path) -> None:
    from rgp_zoo.bench.report import subject_table
    from rgp_zoo.bench.store import read_results

    recs = []
    for seed in (0, 1):
        r = _record("gp", seed, mse=1.0, elbo=1.0, cov90=0.9)
        r["per_sequence"] = {
            "names": ["35_05", "35_06", "02_01"],
            "mse": [0.4, 0.6 + 0.1 * seed, 3.0],
            "mse_thesis": [0.3, 0.3, 0.5],
            "coverage": [
                [0.5, 0.8, 0.9, 0.95],
                [0.5, 0.8, 0.7, 0.95],
                [0.2, 0.3, 0.4, 0.5],
            ],
        }
        recs.append(r)
    ds = read_results(_results(tmp_path / "r", recs))
    lines = subject_table(ds, 0)
    assert (
        "| preset | 35 MSE | 35 cov. 90 % | 02 MSE | 02 cov. 90 % | 02 / 35 |" in lines
    )
    row = next(line for line in lines if line.startswith("| gp |"))
    # 35: seed means 0.5 and 0.55 -> 0.525 ± 0.025; coverage (0.9 + 0.7) / 2
    assert row == (
        "| gp | 0.525 ± 0.025 | 0.800 ± 0.000 | 3.000 ± 0.000 | 0.400 ± 0.000 | 5.714 |"
    )
    assert (
        subject_table(
            read_results(
                _results(
                    tmp_path / "s", [_record("gp", 0, mse=1.0, elbo=1.0, cov90=0.9)]
                )
            ),
            0,
        )
        == []
    )  # one "subject"
