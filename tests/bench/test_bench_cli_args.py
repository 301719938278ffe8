"""Command-line arguments (issue 25, item 6): usage errors exit 2 at parse time,
a bad ``--out`` is an error message, ``--check --no-plots`` on untouched pages
passes, and a task that hit its time limit is re-run when the limit grows."""

from __future__ import annotations

from pathlib import Path

import pytest
from bench_helpers import run_args, run_cli, write_preset, write_suite

from rgp_zoo.bench.cli import main
from rgp_zoo.bench.report import report
from rgp_zoo.bench.runner import run_suite
from rgp_zoo.bench.spec import check_suite, load_suite


def _run(suite: Path, pdir: Path, out: Path, regs, **kw):  # noqa: ANN001, ANN202
    plan = check_suite(load_suite(suite), regs, preset_dirs=[pdir])
    return run_suite(
        plan, out, registries=regs, progress=False, echo=lambda s: None, **kw
    )


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--jobs", "0"),
        ("--jobs", "-2"),
        ("--seeds", "0"),
        ("--seeds", "two"),
        ("--timeout", "0"),
        ("--timeout", "-1"),
        ("--timeout", "nan"),
        ("--scheduler-timeout", "0"),
    ],
)
def test_bad_numbers_are_usage_errors(tiny, tmp_path, capsys, option, value) -> None:  # noqa: ANN001
    suite, pdir = tiny
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main([*run_args(suite, pdir, out), option, value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage:") and f"argument {option}: expected" in err
    assert not out.exists()  # rejected before anything ran


def test_an_out_that_is_a_file_or_under_one_is_an_error(tiny, tmp_path) -> None:  # noqa: ANN001
    suite, pdir = tiny
    a_file = tmp_path / "results.txt"
    a_file.write_text("not a folder\n")
    res = run_cli(*run_args(suite, pdir, a_file))
    assert res.returncode == 2, res.stderr
    assert f"error: {a_file}: exists and is not a folder" in res.stderr
    assert "Traceback" not in res.stderr
    res = run_cli(*run_args(suite, pdir, a_file / "sub"))
    assert res.returncode == 2, res.stderr
    assert f"{a_file} is a file, not a folder" in res.stderr
    assert "Traceback" not in res.stderr


def test_check_without_plots_passes_on_untouched_pages(tiny, tmp_path, doubles) -> None:  # noqa: ANN001
    """``--no-plots`` skips the images, not the pages' references to them."""
    suite, pdir = tiny
    out = tmp_path / "out"
    _run(suite, pdir, out, doubles)
    docs = tmp_path / "docs"
    report([out], docs)  # the pages as committed: with their plots
    assert report([out], docs, check=True, plots=False).ok
    res = run_cli("report", str(out), "--docs", str(docs), "--check", "--no-plots")
    assert res.returncode == 0, res.stdout + res.stderr
    # images are not looked for ...
    for png in (docs / "tiny").glob("*.png"):
        png.unlink()
    assert report([out], docs, check=True, plots=False).ok
    assert not report([out], docs, check=True).ok
    # ... but the Markdown still is compared
    page = docs / "tiny.md"
    page.write_text(page.read_text().replace("| d1 | 2 |", "| d1 | 3 |"))
    assert not report([out], docs, check=True, plots=False).ok
    # a page written without plots checks without plots too
    report([out], docs, plots=False)
    assert report([out], docs, check=True, plots=False).ok


@pytest.mark.timeout(120)
def test_a_task_that_timed_out_is_rerun_when_the_limit_grows(tmp_path, doubles) -> None:  # noqa: ANN001
    pdir = tmp_path / "presets"
    write_preset(pdir, "slow", config={"sleep_s": 1.0})
    suite = write_suite(tmp_path, presets=("slow",), seeds=1)
    out = tmp_path / "out"
    s = _run(suite, pdir, out, doubles, timeout_override=0.3)
    assert s.ran[0]["status"] == "failed" and s.ran[0]["timeout_s"] == 0.3
    s = _run(suite, pdir, out, doubles, timeout_override=0.3)
    assert not s.ran and len(s.reused) == 1  # the same limit: the failure stands
    s = _run(suite, pdir, out, doubles, timeout_override=0.2)
    assert not s.ran  # a shorter one would fail again
    s = _run(suite, pdir, out, doubles, timeout_override=30)
    assert [r["status"] for r in s.ran] == ["ok"]


def test_help_shows_defaults_and_a_run_names_the_report_step(tmp_path) -> None:  # noqa: ANN001
    from bench_helpers import run_cli, write_suite

    res = run_cli("run", "--help")
    assert "(default: quick)" in res.stdout and "(default: 1)" in res.stdout
    assert "(default: None)" not in res.stdout
    assert "(default: docs/results)" in run_cli("report", "--help").stdout
    suite = write_suite(
        tmp_path, presets=("zero_velocity",), datasets=("sine",), seeds=1
    )
    out = tmp_path / "o"
    res = run_cli("run", "--suite", str(suite), "--out", str(out), "--no-progress")
    assert res.returncode == 0, res.stderr[-2000:]
    assert f"next: python -m rgp_zoo.bench report {out}" in res.stdout
