"""Provenance (issue 20, item 7): committed results only from a clean tree, and a
results file names every command that contributed tasks."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from bench_helpers import REPO, write_preset, write_suite

from rgp_zoo.bench.cells import provenance_line
from rgp_zoo.bench.errors import BenchError
from rgp_zoo.bench.provenance import check_clean_output, git_commit
from rgp_zoo.bench.report import render_markdown
from rgp_zoo.bench.runner import run_suite
from rgp_zoo.bench.spec import check_suite, load_suite
from rgp_zoo.bench.store import FORMAT_VERSION, assemble, read_results


def _run(suite: Path, pdir: Path, out: Path, regs, **kw):  # noqa: ANN001, ANN202
    plan = check_suite(load_suite(suite), regs, preset_dirs=[pdir])
    return run_suite(
        plan, out, registries=regs, progress=False, echo=lambda s: None, **kw
    )


def _git(root: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(root), "-c", "user.name=t", "-c", "user.email=t@t", *args],
        capture_output=True,
        text=True,
        check=True,
    ).stdout


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    """A git work tree with one committed file (``notes.txt``)."""
    root = tmp_path / "repo"
    root.mkdir()
    _git(root, "init", "-q")
    (root / "notes.txt").write_text("v1\n")
    _git(root, "add", "notes.txt")
    _git(root, "commit", "-q", "-m", "init")
    return root


def test_committed_results_need_a_clean_tree(repo: Path) -> None:
    committed = repo / "benchmarks" / "results" / "quick"
    check_clean_output(committed, root=repo)  # clean: fine
    (repo / "notes.txt").write_text("v2\n")
    with pytest.raises(
        BenchError,
        match=r"refusing to write .*benchmarks/results/quick: .*clean commit.*"
        r"1 tracked file\(s\): notes\.txt.*--allow-dirty",
    ):
        check_clean_output(committed, root=repo)
    check_clean_output(committed, root=repo, allow_dirty=True)
    check_clean_output(repo / "bench-results" / "quick", root=repo)
    (repo / "untracked.py").write_text("")  # untracked files do not count
    _git(repo, "commit", "-q", "-am", "v2")
    check_clean_output(committed, root=repo)


@pytest.mark.slow  # CLI runs in subprocesses on a cloned repository
@pytest.mark.timeout(240)
def test_the_cli_refuses_a_dirty_tree_for_benchmarks_results(
    repo: Path, tmp_path: Path
) -> None:
    """End to end: the package itself runs from a dirty checkout."""
    shutil.copytree(
        REPO / "rgp_zoo",
        repo / "rgp_zoo",
        ignore=shutil.ignore_patterns("__pycache__"),
    )
    _git(repo, "add", "rgp_zoo")
    _git(repo, "commit", "-q", "-m", "package")
    (repo / "notes.txt").write_text("uncommitted\n")
    pdir = tmp_path / "presets"
    write_preset(pdir, "d1")
    suite = write_suite(tmp_path, seeds=1)
    env = {**os.environ, "PYTHONPATH": str(repo), "JAX_PLATFORMS": "cpu"}

    def cli(out: str, *extra: str) -> subprocess.CompletedProcess:
        args = ["run", "--suite", str(suite), "--out", out, "--presets-dir"]
        args += [str(pdir), "--registries", "rgp_zoo.bench.testing", "--no-progress"]
        return subprocess.run(
            [sys.executable, "-m", "rgp_zoo.bench", *args, *extra],
            cwd=repo,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )

    res = cli("benchmarks/results/tiny")
    assert res.returncode == 2, res.stderr
    assert "refusing to write benchmarks/results/tiny" in res.stderr
    assert "notes.txt" in res.stderr and "--allow-dirty" in res.stderr
    assert not (repo / "benchmarks" / "results" / "tiny").exists()
    res = cli("benchmarks/results/tiny", "--allow-dirty")
    assert res.returncode == 0, res.stderr
    rec = json.loads(
        (repo / "benchmarks/results/tiny/tasks/d1__sine__seed0.json").read_text()
    )
    assert rec["dirty"] is True and rec["commit"].endswith("+dirty")
    assert rec["command"].endswith("--no-progress --allow-dirty")
    assert rec["command"].startswith("python -m rgp_zoo.bench run --suite ")
    assert cli("bench-results/tiny").returncode == 0  # scratch folders: no check


def test_each_record_names_its_command_commit_and_dirty_flag(
    tiny, tmp_path, doubles
) -> None:  # noqa: ANN001
    suite, pdir = tiny
    out = tmp_path / "out"
    _run(suite, pdir, out, doubles, command="python -m rgp_zoo.bench run X")
    commit = git_commit()
    for f in (out / "tasks").glob("*.json"):
        rec = json.loads(f.read_text())
        assert rec["command"] == "python -m rgp_zoo.bench run X"
        assert rec["commit"] == commit
        assert rec["dirty"] is commit.endswith("+dirty")


def test_results_list_every_command_that_contributed(tiny, tmp_path, doubles) -> None:  # noqa: ANN001
    suite, pdir = tiny
    out = tmp_path / "out"
    first = "python -m rgp_zoo.bench run --suite tiny --only 'd1/*'"
    second = "python -m rgp_zoo.bench run --suite tiny --only '*/toy_control'"
    _run(suite, pdir, out, doubles, only="d1/*", command=first)
    _run(suite, pdir, out, doubles, only="*/toy_control", command=second)
    ds = read_results(out)
    commit = git_commit()
    assert json.loads(ds.attrs["commands"]) == [
        {
            "command": first,
            "commit": commit,
            "dirty": commit.endswith("+dirty"),
            "tasks": 4,
        },
        {
            "command": second,
            "commit": commit,
            "dirty": commit.endswith("+dirty"),
            "tasks": 2,
        },
    ]
    assert ds.attrs["command"] == second  # the run that wrote the file
    md = render_markdown(ds)
    sine, toy = md.split("### toy_control")
    sine_line = next(ln for ln in sine.splitlines() if ln.startswith("_Provenance"))
    toy_line = next(ln for ln in toy.splitlines() if ln.startswith("_Provenance"))
    # sine: only the first command ran tasks there
    assert f"command: `{first}`_" in sine_line and second not in sine_line
    short = commit[:12] + ("+dirty" if commit.endswith("+dirty") else "")
    assert f"commit `{short}`" in sine_line
    # toy_control: both, oldest first, each with its commit and task count
    assert "tasks from 2 commands: " in toy_line
    assert f"`{first}` at commit `{short}` (2 tasks); " in toy_line
    assert f"`{second}` at commit `{short}` (2 tasks)_" in toy_line
    # a line over every dataset (the thesis tables'): 4 + 2 tasks
    whole = provenance_line(ds)
    assert f"`{first}` at commit `{short}` (4 tasks); `{second}`" in whole


def _old_record(seed: int = 0) -> dict:
    return {
        "format_version": FORMAT_VERSION,
        "key": {"preset": "a", "dataset": "sine", "seed": seed},
        "task_seed": 1,
        "status": "ok",
        "commit": "0123456789abcdef0123",
        "metrics": {"mse": 0.1},
    }


def _assemble(records: list[dict], attrs: dict):  # noqa: ANN202
    return assemble(
        {("a", "sine", r["key"]["seed"]): r for r in records},
        presets=["a"],
        datasets=["sine"],
        seeds=len(records),
        levels=(0.9,),
        config_hashes={"a": "h"},
        groups={"sine": "toy"},
        skipped={},
        attrs=attrs,
    )


def test_old_results_keep_their_provenance_line() -> None:
    """Records without a command (older harness): the line the docs were built with."""
    attrs = {
        "suite": "old",
        "rgp_zoo_version": "0.1.0",
        "commit": "fedcba9876543210+dirty",
        "created": "2026-01-01 00:00 UTC",
        "machine": "Linux x86_64, 2 CPUs",
        "device": "cpu:cpu",
        "float_precision": "float64",
        "command": "python -m rgp_zoo.bench run --suite old",
        "metrics": ["mse"],
    }
    ds = _assemble([_old_record()], attrs)
    assert "commands" not in ds.attrs and "command" not in ds.data_vars
    assert (
        "_Provenance: rgp_zoo 0.1.0, commit `fedcba987654+dirty`, 2026-01-01 00:00 "
        "UTC, Linux x86_64, 2 CPUs, cpu:cpu, float64; command: `python -m "
        "rgp_zoo.bench run --suite old`_\n"
    ) in render_markdown(ds)
    # resumed by this harness: the old task is named as such beside the new one
    new = {**_old_record(1), "command": "python -m rgp_zoo.bench run", "dirty": False}
    new["commit"] = "abcdefabcdefabcdef"
    line = provenance_line(_assemble([_old_record(), new], attrs), 0)
    assert line.endswith(
        "tasks from 2 commands: a command not recorded (older harness) at commit "
        "`0123456789ab` (1 task); `python -m rgp_zoo.bench run` at commit "
        "`abcdefabcdef` (1 task)_"
    )


def test_results_name_the_commit_the_run_started_from(
    tiny, tmp_path, doubles, monkeypatch
) -> None:  # noqa: ANN001
    """A run's own outputs (tracked results files) must not make it look dirty."""
    from rgp_zoo.bench import provenance as prov
    from rgp_zoo.bench.store import read_results

    calls = []

    def commit_then_dirty(root=None):  # noqa: ANN001, ANN202
        calls.append(root)
        return "abc123" if len(calls) == 1 else "abc123+dirty"

    monkeypatch.setattr(prov, "git_commit", commit_then_dirty)
    suite, pdir = tiny
    out = tmp_path / "out"
    _run(suite, pdir, out, doubles, command="python -m rgp_zoo.bench run X")
    assert len(calls) >= 2  # once at the start, again for the file's attributes
    assert read_results(out).attrs["commit"] == "abc123"
