"""One run per results folder (issue 25, item 4): the folder lock, and results.nc
assembled from every record on disk rather than only the current run's."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bench_helpers import REPO, run_cli

from rgp_zoo.bench.errors import BenchError
from rgp_zoo.bench.runner import run_suite
from rgp_zoo.bench.spec import check_suite, load_suite
from rgp_zoo.bench.store import LOCK_NAME, ResultStore, read_results


def _run(suite: Path, pdir: Path, out: Path, regs, **kw):  # noqa: ANN001, ANN202
    plan = check_suite(load_suite(suite), regs, preset_dirs=[pdir])
    kw.setdefault("echo", lambda s: None)
    return run_suite(plan, out, registries=regs, progress=False, **kw)


def test_a_held_folder_is_refused_and_its_tmp_files_survive(
    tiny, tmp_path, doubles
) -> None:  # noqa: ANN001
    suite, pdir = tiny
    out = tmp_path / "out"
    _run(suite, pdir, out, doubles, only="d1/*")
    with ResultStore(out, "tiny", command="python -m rgp_zoo.bench run --only d1/*"):
        # another process's write in progress
        (out / "tasks").mkdir(exist_ok=True)
        in_flight = out / "tasks" / ".d1__sine__seed0.json.abc123.tmp"
        in_flight.write_text("{")
        with pytest.raises(
            BenchError,
            match=rf"{out} is in use by another run \(pid {os.getpid()} .*"
            r"--only d1/\*\).*another --out folder",
        ):
            _run(suite, pdir, out, doubles, only="d2/*")
        assert in_flight.exists(), "the refused run deleted another run's write"
    # released: the next run gets the folder and clears the (now stale) file
    s = _run(suite, pdir, out, doubles, only="d2/*")
    assert len(s.ran) == 4 and not in_flight.exists()
    assert not (out / LOCK_NAME).exists()


def test_the_cli_on_a_held_folder_exits_2_naming_the_holder(tiny, tmp_path) -> None:  # noqa: ANN001
    suite, pdir = tiny
    out = tmp_path / "out"
    args = ["run", "--suite", str(suite), "--out", str(out), "--presets-dir"]
    args += [str(pdir), "--registries", "rgp_zoo.bench.testing", "--no-progress"]
    with ResultStore(out, "tiny", command="the-other-run"):
        res = run_cli(*args)
    assert res.returncode == 2, res.stderr
    assert f"error: {out} is in use by another run (pid {os.getpid()}" in res.stderr
    assert "the-other-run" in res.stderr and "Traceback" not in res.stderr
    assert not list((out / "tasks").glob("*.json"))


@pytest.mark.timeout(120)
def test_a_killed_holder_does_not_block_the_folder(tmp_path) -> None:  # noqa: ANN001
    out = tmp_path / "out"
    out.mkdir()
    code = (
        "import sys, time; from rgp_zoo.bench.store import FolderLock; "
        f"FolderLock({str(out)!r}, 'holder').acquire(); print('held', flush=True); "
        "time.sleep(120)"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(BenchError, match=rf"pid {proc.pid} .*: holder"):
            ResultStore(out, "tiny")
        proc.kill()
        proc.wait(timeout=30)
        assert (out / LOCK_NAME).exists()  # left behind, but no longer locked
        with ResultStore(out, "tiny"):
            pass
    finally:
        if proc.poll() is None:
            proc.kill()


def test_results_cover_records_stored_by_another_writer(
    tiny, tmp_path, doubles
) -> None:  # noqa: ANN001
    """results.nc is built from the folder's records, not this run's start view.

    A second writer (another run on a folder where ``flock`` does not reach, e.g.
    an older harness) stores d2's tasks while this run does d1's: they are in the
    results, not ``missing``.
    """
    suite, pdir = tiny
    ref = tmp_path / "ref"
    _run(suite, pdir, ref, doubles)
    out = tmp_path / "out"
    copied = []

    def other_writer(line: str) -> None:
        if not copied:
            for sub in ("tasks", "summaries"):
                (out / sub).mkdir(exist_ok=True)
                for f in (ref / sub).glob("d2__*"):
                    shutil.copy2(f, out / sub / f.name)
            copied.append(line)

    s = _run(suite, pdir, out, doubles, only="d1/*", echo=other_writer)
    assert copied and len(s.ran) == 4
    status = read_results(out)["status"].values  # (preset, dataset, seed)
    assert np.all(status == "ok"), status
    np.testing.assert_array_equal(
        read_results(out)["mse"].values[1], read_results(ref)["mse"].values[1]
    )
