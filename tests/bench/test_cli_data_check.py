"""``list`` checks the suites' data, ``run --only`` only the data it needs (issue 26).

Real registries, the packaged suites and presets; the data folders are temporary
(empty, or a link to the shared sysid records when ``../shared/data`` exists).
"""

from __future__ import annotations

import xarray as xr

from rgp_zoo.bench.cli import main
from rgp_zoo.bench.spec import check_suite, load_suite


def _suite(tmp_path, datasets):  # noqa: ANN001, ANN202
    path = tmp_path / "mixed.toml"
    names = ", ".join(f'"{d}"' for d in datasets)
    path.write_text(
        'name = "mixed"\ndescription = "toy and mocap"\n'
        f'presets = ["zero_velocity", "mean_forecast"]\ndatasets = [{names}]\n'
        "seeds = 1\nnum_paths = 4\nhorizon = 30\n"
    )
    return path


def _suite_lines(text: str, name: str) -> list[str]:
    """The lines ``list`` prints for suite ``name`` (its row and what follows)."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f"  {name} "))
    out = [lines[start]]
    for ln in lines[start + 1:]:
        if not ln.startswith("      "):
            break
        out.append(ln)
    return out


def test_list_says_ready_only_when_the_data_is_there(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("RGP_ZOO_DATA", raising=False)
    empty = tmp_path / "no-data"
    empty.mkdir()
    assert main(["list", "suites", "--data-dir", str(empty)]) == 0
    out = capsys.readouterr().out
    assert f"data folder: {empty} (--data-dir)" in out
    assert any("ready" in ln for ln in _suite_lines(out, "quick"))  # toy data only
    ci = "\n".join(_suite_lines(out, "ci"))
    assert "ready" not in ci
    assert "needs data: cmu_walk, cmu_run, gas_furnace" in ci


def test_list_reads_the_data_folder_from_the_environment(tmp_path, capsys,
                                                         monkeypatch):
    missing = tmp_path / "nowhere"
    monkeypatch.setenv("RGP_ZOO_DATA", str(missing))
    assert main(["list", "suites"]) == 0
    out = capsys.readouterr().out
    assert f"data folder: {missing} ($RGP_ZOO_DATA, absent)" in out
    assert "needs data" in "\n".join(_suite_lines(out, "sysid"))


def test_list_says_ready_with_the_shared_data(shared_data, capsys):
    assert main(["list", "suites", "--data-dir", str(shared_data)]) == 0
    out = capsys.readouterr().out
    for name in ("ci", "sysid", "thesis"):
        assert any("ready" in ln for ln in _suite_lines(out, name)), name


def test_only_narrows_the_data_check(tmp_path):
    suite = load_suite(_suite(tmp_path, ["sine", "cmu_walk"]))
    empty = tmp_path / "no-data"
    empty.mkdir()
    whole = check_suite(suite, data_dir=str(empty))
    assert [str(p).split(":")[0] for p in whole.problems] == [
        "dataset 'cmu_walk' is not available"
    ]
    narrowed = check_suite(suite, data_dir=str(empty), only="zero_velocity/sine")
    assert not narrowed.problems
    assert list(narrowed.unavailable) == ["cmu_walk"]
    assert ("zero_velocity", "sine") in narrowed.pairs
    assert all(d != "cmu_walk" for _, d in narrowed.pairs)
    # a selection that needs the missing data is still refused
    needs = check_suite(suite, data_dir=str(empty), only="*/cmu_walk")
    assert needs.problems and not needs.unavailable


def test_run_only_runs_without_the_data_it_does_not_need(tmp_path, capsys):
    suite = _suite(tmp_path, ["sine", "cmu_walk"])
    empty = tmp_path / "no-data"
    empty.mkdir()
    out = tmp_path / "out"
    code = main(["run", "--suite", str(suite), "--only", "zero_velocity/sine",
                 "--out", str(out), "--data-dir", str(empty), "--no-progress"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "dataset(s) cmu_walk did not load" in captured.err
    assert "left out of" in captured.err
    assert "next: python -m rgp_zoo.bench report" in captured.out
    ds = xr.open_dataset(out / "results.nc")
    try:
        assert ds["status"].sel(preset="zero_velocity", dataset="sine",
                                seed=0).item() == "ok"
    finally:
        ds.close()


def test_run_only_still_refuses_when_its_own_data_is_missing(tmp_path, capsys):
    suite = _suite(tmp_path, ["sine", "cmu_walk"])
    empty = tmp_path / "no-data"
    empty.mkdir()
    out = tmp_path / "out"
    code = main(["run", "--suite", str(suite), "--only", "*/cmu_walk",
                 "--out", str(out), "--data-dir", str(empty), "--no-progress"])
    assert code == 2
    err = capsys.readouterr().err
    assert "dataset 'cmu_walk' is not available" in err
    assert "nothing was trained" in err
