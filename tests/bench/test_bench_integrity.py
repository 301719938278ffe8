"""Corrupt side files are not trusted (issue 25, item 5).

A record lists the SHA-256 of its summary and samples and carries a digest of
its own content; a resume re-runs a task whose files fail, and ``report`` raises
ResultsCorruptError naming the bad file instead of a raw reader error.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from bench_helpers import run_cli

from rgp_zoo.bench.errors import BenchError
from rgp_zoo.bench.report import report
from rgp_zoo.bench.runner import run_suite
from rgp_zoo.bench.spec import check_suite, load_suite
from rgp_zoo.bench.store import file_sha256, read_results, record_digest
from rgp_zoo.bench.summary import read_summary


def _run(suite: Path, pdir: Path, out: Path, regs, **kw):  # noqa: ANN001, ANN202
    plan = check_suite(load_suite(suite), regs, preset_dirs=[pdir])
    return run_suite(
        plan, out, registries=regs, progress=False, echo=lambda s: None, **kw
    )


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _ran(summary) -> list[str]:  # noqa: ANN001
    return sorted(
        f"{r['key']['preset']}/{r['key']['dataset']}/{r['key']['seed']}"
        for r in summary.ran
    )


@pytest.fixture
def done(tiny, tmp_path, doubles):  # noqa: ANN001, ANN201
    suite, pdir = tiny
    out = tmp_path / "out"
    _run(suite, pdir, out, doubles)
    return suite, pdir, out


def test_a_record_holds_its_files_hashes_and_its_digest(done) -> None:  # noqa: ANN001
    *_, out = done
    rec = json.loads((out / "tasks" / "d1__sine__seed0.json").read_text())
    assert rec["files"] == {
        "samples/d1__sine__seed0.nc": file_sha256(out / "samples/d1__sine__seed0.nc"),
        "summaries/d1__sine__seed0.nc": file_sha256(
            out / "summaries/d1__sine__seed0.nc"
        ),
    }
    assert rec["digest"] == record_digest(rec)
    seed1 = json.loads((out / "tasks" / "d1__sine__seed1.json").read_text())
    assert list(seed1["files"]) == ["samples/d1__sine__seed1.nc"]  # no summary


@pytest.mark.parametrize(
    "side", ["summaries/d1__sine__seed0.nc", "samples/d2__toy_control__seed1.nc"]
)
def test_a_truncated_side_file_is_rerun_on_resume(done, doubles, side) -> None:  # noqa: ANN001
    suite, pdir, out = done
    _truncate(out / side)
    s = _run(suite, pdir, out, doubles)
    stem = Path(side).stem.replace("__seed", "/").replace("__", "/")
    assert _ran(s) == [stem] and len(s.reused) == 7
    rec = json.loads((out / "tasks" / f"{Path(side).stem}.json").read_text())
    assert rec["files"][side] == file_sha256(out / side)
    if side.startswith("summaries"):
        read_summary(out / side)  # whole again
    assert report([out], out.parent / "docs", plots=False).ok


def test_an_edited_record_is_rerun_on_resume(done, doubles) -> None:  # noqa: ANN001
    suite, pdir, out = done
    path = out / "tasks" / "d2__sine__seed1.json"
    rec = json.loads(path.read_text())
    honest = rec["metrics"]["mse"]
    rec["metrics"]["mse"] = honest / 10  # valid JSON, a better score
    path.write_text(json.dumps(rec, indent=1))
    s = _run(suite, pdir, out, doubles)
    assert _ran(s) == ["d2/sine/1"]
    assert json.loads(path.read_text())["metrics"]["mse"] == honest
    assert float(read_results(out)["mse"].values[1, 0, 1]) == honest


def test_an_old_record_with_a_truncated_summary_is_rerun(done, doubles) -> None:  # noqa: ANN001
    """Records of an older harness (no hashes) are checked for files that open."""
    suite, pdir, out = done
    for f in (out / "tasks").glob("*.json"):
        rec = json.loads(f.read_text())
        del rec["files"], rec["digest"]
        f.write_text(json.dumps(rec, indent=1))
    _truncate(out / "summaries" / "d2__toy_control__seed0.nc")
    s = _run(suite, pdir, out, doubles)
    assert _ran(s) == ["d2/toy_control/0"] and len(s.reused) == 7


def test_report_names_a_truncated_summary(done, tmp_path) -> None:  # noqa: ANN001
    *_, out = done
    docs = tmp_path / "docs"
    report([out], docs)
    bad = out / "summaries" / "d1__sine__seed0.nc"
    _truncate(bad)
    with pytest.raises(BenchError, match=rf"^{bad}: does not match the SHA-256"):
        report([out], docs, check=True)
    res = run_cli("report", str(out), "--docs", str(docs), "--check")
    assert res.returncode == 2 and f"error: {bad}: " in res.stderr, res.stderr
    assert "Traceback" not in res.stderr


def test_report_names_an_edited_record(done, tmp_path) -> None:  # noqa: ANN001
    *_, out = done
    path = out / "tasks" / "d1__toy_control__seed1.json"
    rec = json.loads(path.read_text())
    rec["status"] = "ok" if rec["status"] != "ok" else "failed"
    path.write_text(json.dumps(rec))
    with pytest.raises(BenchError, match=rf"^{path}: its content does not match"):
        report([out], tmp_path / "docs", plots=False)


def test_report_names_a_truncated_results_file(done, tmp_path) -> None:  # noqa: ANN001
    *_, out = done
    _truncate(out / "results.nc")
    with pytest.raises(
        BenchError, match=rf"^{out / 'results.nc'}: truncated or not a netCDF file"
    ):
        report([out], tmp_path / "docs", plots=False)
    (out / "results.nc").write_text("not netCDF\n")
    res = run_cli("report", str(out), "--docs", str(tmp_path / "docs"))
    assert res.returncode == 2, res.stderr
    assert f"error: {out / 'results.nc'}: truncated or not a netCDF file" in res.stderr
