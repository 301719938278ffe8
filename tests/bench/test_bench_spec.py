"""Suite and preset validation: every bad input fails before anything trains."""

from __future__ import annotations

from pathlib import Path

import pytest
from bench_helpers import REPO, write_preset, write_suite

from rgp_zoo.bench.errors import (
    PresetError,
    SpecError,
    UnknownPresetError,
    UnknownSuiteError,
    UnmetRequirementsError,
)
from rgp_zoo.bench.presets import Budget, list_presets, load_preset
from rgp_zoo.bench.runner import Task, run_suite, task_seed
from rgp_zoo.bench.spec import COLUMNS, check_suite, column, list_suites, load_suite
from rgp_zoo.infer.config import Stage, TrainConfig


def _plan(suite_path: Path, pdir: Path, regs):  # noqa: ANN001, ANN202
    return check_suite(load_suite(suite_path), regs, preset_dirs=[pdir])


# ------------------------------------------------------------- suite files
def test_malformed_toml_reports_file_and_line(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text('name = "bad"\npresets = ["a"]\ndatasets = ["sine"\nseeds = 2\n')
    with pytest.raises(SpecError, match=r"bad\.toml:4:\d+: malformed TOML"):
        load_suite(p)


def test_unknown_suite_key_lists_valid_keys_with_line(tmp_path: Path) -> None:
    p = write_suite(tmp_path, extra="sedes = 3")
    with pytest.raises(
        SpecError,
        match=r"tiny\.toml:\d+: unknown suite key\(s\) "
        r"\['sedes'\]; valid: .*'seeds'",
    ):
        load_suite(p)


def test_unknown_suite_name_lists_valid_names() -> None:
    with pytest.raises(
        UnknownSuiteError,
        match=r"unknown suite 'nope'; valid names: "
        r"\[.*'quick'",
    ):
        load_suite("nope")


def test_unknown_metric_lists_valid_ones(tmp_path: Path) -> None:
    p = tmp_path / "m.toml"
    p.write_text(
        'name = "m"\npresets = ["d1"]\ndatasets = ["sine"]\nmetrics = ["mse", "msee"]\n'
    )
    with pytest.raises(
        SpecError,
        match=r"m\.toml:4: unknown metric 'msee'; valid: "
        r"\[.*'crps'.*'coverage_90'",
    ):
        load_suite(p)


def test_coverage_column_must_name_a_suite_level(tmp_path: Path) -> None:
    p = tmp_path / "c.toml"
    p.write_text(
        'name = "c"\npresets = ["d1"]\ndatasets = ["sine"]\n'
        'levels = [0.5, 0.9]\nmetrics = ["coverage_80"]\n'
    )
    with pytest.raises(SpecError, match="unknown metric 'coverage_80'"):
        load_suite(p)


def test_bad_values_are_rejected(tmp_path: Path) -> None:
    p = write_suite(tmp_path, seeds=0)
    with pytest.raises(SpecError, match=r"seeds must be >= 1, got 0"):
        load_suite(p)
    p = write_suite(tmp_path, extra="[train]\nsteps = 3")
    with pytest.raises(
        SpecError,
        match=r"unknown \[train\] key\(s\) \['steps'\]; "
        r"valid: .*'steps_factor'",
    ):
        load_suite(p)


def test_unknown_preset_and_dataset_fail_before_training(
    tmp_path: Path, doubles
) -> None:  # noqa: ANN001
    pdir = tmp_path / "presets"
    write_preset(pdir, "d1")
    plan = _plan(
        write_suite(tmp_path, presets=("d1", "nope"), datasets=("sine", "sinus")),
        pdir,
        doubles,
    )
    msgs = "\n".join(map(str, plan.problems))
    assert "unknown preset 'nope'; valid names: [" in msgs and "'d1'" in msgs
    assert "unknown dataset 'sinus'; valid names: [" in msgs and "'sine'" in msgs
    out = tmp_path / "out"
    with pytest.raises(
        SpecError,
        match=r"cannot run \(2 problem\(s\)\); nothing was "
        r"trained",
    ):
        run_suite(plan, out, registries=doubles, progress=False)
    assert not out.exists()


def test_missing_dataset_says_what_to_download(tmp_path: Path, doubles) -> None:  # noqa: ANN001
    pdir = tmp_path / "presets"
    write_preset(pdir, "d1")
    plan = _plan(write_suite(tmp_path, datasets=("needs_download",)), pdir, doubles)
    with pytest.raises(
        UnmetRequirementsError,
        match=r"dataset 'needs_download' is "
        r"not available: .*download them",
    ):
        plan.raise_for_problems()


def test_unregistered_architecture_is_reported(tmp_path: Path, doubles) -> None:  # noqa: ANN001
    pdir = tmp_path / "presets"
    write_preset(pdir, "later", architecture="not_written_yet")
    plan = _plan(write_suite(tmp_path, presets=("later",)), pdir, doubles)
    with pytest.raises(
        UnmetRequirementsError,
        match=r"preset 'later' .* needs "
        r"architecture 'not_written_yet'.*valid names",
    ):
        plan.raise_for_problems()


def test_incompatible_pairs_are_skipped_and_listed(tmp_path: Path, doubles) -> None:  # noqa: ANN001
    pdir = tmp_path / "presets"
    write_preset(pdir, "d1")
    write_preset(pdir, "needs_u", architecture="double_control")
    plan = _plan(
        write_suite(
            tmp_path, presets=("d1", "needs_u"), datasets=("sine", "toy_control")
        ),
        pdir,
        doubles,
    )
    assert not plan.problems
    assert ("needs_u", "toy_control") in plan.pairs
    assert [(p, d) for p, d, _ in plan.skipped] == [("needs_u", "sine")]
    assert "needs a control input" in plan.skipped[0][2]


def test_suite_lags_come_from_the_datasets(tmp_path: Path, doubles) -> None:  # noqa: ANN001
    """``lags = "dataset"``: recommended lags replace lag_y/lag_u, per dataset."""
    from rgp_zoo.bench.store import read_results

    pdir = tmp_path / "presets"
    write_preset(pdir, "d1", config={"lag_y": 7})
    plain = write_suite(tmp_path, presets=("d1",), datasets=("sine", "toy_control"))
    lagged = write_suite(
        tmp_path / "l",
        name="tiny",
        presets=("d1",),
        datasets=("sine", "toy_control"),
        extra='lags = "dataset"',
    )
    p0, p1 = _plan(plain, pdir, doubles), _plan(lagged, pdir, doubles)
    arch = doubles.get_architecture("double")
    # toy_control recommends (3, 2) (the test registry); sine recommends none
    cfg = p1.pair_presets["d1", "toy_control"].build_config(arch)
    assert (cfg.lag_y, cfg.lag_u) == (3, 2)
    assert p1.pair_presets["d1", "sine"].build_config(arch).lag_y == 7
    assert p1.overrides == {("d1", "toy_control"): {"lag_y": 3, "lag_u": 2}}
    assert p1.pair_hashes["d1", "sine"] == p0.pair_hashes["d1", "sine"]
    assert p1.pair_hashes["d1", "toy_control"] != p0.pair_hashes["d1", "toy_control"]
    assert load_suite(lagged).hash != load_suite(plain).hash
    out = tmp_path / "out"
    run_suite(p1, out, registries=doubles, progress=False, echo=lambda s: None)
    ds = read_results(out)
    assert '"d1/toy_control": {"lag_u": 2, "lag_y": 3}' in ds.attrs["config_overrides"]
    from rgp_zoo.bench.report import render_markdown

    assert "| toy_control | lag_y = 3, lag_u = 2 | d1 |" in render_markdown(ds)
    bad = write_suite(tmp_path / "b", presets=("d1",), extra='lags = "manifest"')
    with pytest.raises(SpecError, match=r"tiny\.toml:\d+: lags must be one of"):
        load_suite(bad)


def test_preset_seeds_run_fewer_seeds_of_one_preset(tiny, tmp_path, doubles) -> None:  # noqa: ANN001
    from rgp_zoo.bench.report import render_markdown
    from rgp_zoo.bench.store import read_results

    suite, pdir = tiny
    text = suite.read_text() + "preset_seeds = { d2 = 1 }\n"
    suite.write_text(text)
    plan = _plan(suite, pdir, doubles)
    s = run_suite(
        plan, tmp_path / "o", registries=doubles, progress=False, echo=lambda s: None
    )
    assert len(s.ran) == 6  # d1: 2 datasets × 2 seeds, d2: 2 × 1
    ds = read_results(tmp_path / "o")
    assert list(ds["status"].sel(preset="d2", dataset="sine").values) == [
        "ok",
        "missing",
    ]
    md = render_markdown(ds)
    assert "| d2 | 1 |" in md and "except (suite `preset_seeds`" in md
    suite.write_text(text.replace("d2 = 1", "nope = 1"))
    with pytest.raises(SpecError, match=r"preset_seeds names 'nope', which is not"):
        load_suite(suite)
    suite.write_text(text.replace("d2 = 1", "d2 = 0"))
    with pytest.raises(SpecError, match=r"preset_seeds\.d2 must be an integer >= 1"):
        load_suite(suite)


def test_only_pattern_restricts_and_rejects_empty(tmp_path: Path) -> None:
    s = load_suite(write_suite(tmp_path, presets=("a", "b"), datasets=("sine", "x")))
    assert s.restrict("a/*").pairs() == [("a", "sine"), ("a", "x")]
    assert s.restrict("*/x").pairs() == [("a", "x"), ("b", "x")]
    with pytest.raises(SpecError, match="matches no .* pairs: "):
        s.restrict("zzz")


# ------------------------------------------------------------------ presets
def test_preset_unknown_key_with_line(tmp_path: Path) -> None:
    p = write_preset(tmp_path, "p1", extra="archtecture = 'x'")
    with pytest.raises(
        PresetError,
        match=r"p1\.toml:4: unknown preset key\(s\) "
        r"\['archtecture'\]; valid",
    ):
        load_preset(p)


def test_preset_unknown_config_field_names_the_file(tmp_path: Path, doubles) -> None:  # noqa: ANN001
    write_preset(tmp_path, "p2", config={"nois_scale": 1.0})
    pr = load_preset("p2", [tmp_path])
    with pytest.raises(
        PresetError,
        match=r"p2\.toml: \[config\] of preset 'p2' .*"
        r"unknown DoubleConfig field\(s\) \['nois_scale'\]",
    ):
        pr.build_config(doubles.get_architecture("double"))


def test_preset_bad_protocol_and_name(tmp_path: Path) -> None:
    p = write_preset(tmp_path, "p3", normalisation="per_seq")
    with pytest.raises(
        PresetError,
        match=r"p3\.toml:\d+: \[protocol\] normalisation "
        r"must be one of \['per_sequence', 'global', 'none'\]",
    ):
        load_preset(p)
    q = tmp_path / "other.toml"
    q.write_text(p.read_text().replace("per_seq", "global"))
    with pytest.raises(PresetError, match="must equal the file name 'other'"):
        load_preset(q)
    with pytest.raises(UnknownPresetError, match=r"unknown preset 'zz'; valid names"):
        load_preset("zz", [tmp_path])


def test_budget_scales_and_caps_stages() -> None:
    tc = TrainConfig(
        stages=(
            Stage(steps=500, learning_rate=0.2),
            Stage(steps=1500, learning_rate=0.05),
        )
    )
    assert [s.steps for s in Budget(steps_factor=0.1).apply(tc).stages] == [50, 150]
    assert [s.steps for s in Budget(max_steps=200).apply(tc).stages] == [50, 150]
    assert Budget(batch_size=0).apply(tc).batch_size is None


# -------------------------------------------------------------- task seeds
def test_task_seeds_are_stable_and_distinct() -> None:
    # Pinned: a SHA-256 of the key, so neither PYTHONHASHSEED nor task order matters.
    assert task_seed("narx_toy", "sine", 0) == 1461767050
    assert Task("narx_toy", "sine", 0).seed == task_seed("narx_toy", "sine", 0)
    seeds = {
        task_seed(p, d, s) for p in ("a", "b") for d in ("x", "y") for s in range(5)
    }
    assert len(seeds) == 20 and all(0 <= s < 2**31 for s in seeds)


# --------------------------------------------------------------- orientation
def test_metric_orientation_is_pinned() -> None:
    lower = (
        "mse",
        "mse_thesis",
        "rmse",
        "nlpd",
        "crps",
        "calibration_error",
        "fit_seconds",
    )
    assert all(COLUMNS[m].orientation == "lower" for m in lower)
    assert COLUMNS["elbo_per_obs"].orientation == "higher"
    cov = column("coverage_90")
    assert (cov.orientation, cov.level) == ("nominal", 0.9)


def test_orientation_agrees_with_the_metrics_registry() -> None:
    metrics = pytest.importorskip("rgp_zoo.metrics")
    for name, col in COLUMNS.items():
        if name in metrics.METRICS:
            assert metrics.METRICS[name].orientation == col.orientation, name
    m = metrics.METRICS.get("coverage_90")
    if m is not None:
        assert m.orientation == "target" and m.target == pytest.approx(0.9)


# ------------------------------------------------------ shipped suites/presets
def test_shipped_suites_and_presets_parse() -> None:
    suites = list_suites()
    assert {"quick", "ci", "thesis", "sysid", "full"} <= set(suites)
    for s in suites:
        load_suite(s)
    for p in list_presets():
        load_preset(p)


def test_presets_and_suites_ship_inside_the_package() -> None:
    from importlib import resources

    pkg = resources.files("rgp_zoo")
    shipped = sorted(
        f.name for f in (pkg / "presets").iterdir() if f.name.endswith(".toml")
    )
    assert shipped == sorted(f.name for f in (REPO / "models").glob("*.toml"))
    suites = sorted(
        f.name for f in (pkg / "suites").iterdir() if f.name.endswith(".toml")
    )
    assert suites == sorted(f.name for f in (REPO / "benchmarks/suites").glob("*.toml"))


def test_quick_suite_resolves() -> None:
    plan = check_suite(load_suite("quick"))
    plan.raise_for_problems()
    assert len(plan.pairs) >= 6


def test_restarts_k_step_and_custom_datasets_parse_and_enter_the_hash(tmp_path) -> None:  # noqa: ANN001
    from rgp_zoo.bench.spec import parse_suite
    from rgp_zoo.data.mocap.trials import AMCDatasetSpec

    base = {"name": "s", "presets": ["p"], "datasets": ["d"]}
    plain = parse_suite(dict(base))
    more = parse_suite(
        {
            **base,
            "restarts": 3,
            "k_step": 50,
            "custom_datasets": {
                "d": {"kind": "amc", "train": ["35_01"], "test": ["02_01"]}
            },
        }
    )
    assert (more.restarts, more.k_step) == (3, 50)
    assert isinstance(more.custom_datasets["d"], AMCDatasetSpec)
    assert plain.hash != more.hash
    assert "restarts" not in plain.evaluation()  # old task hashes stay valid
    for bad, match in (
        ({"restarts": 0}, "restarts must be >= 1"),
        ({"k_step": 0}, "k_step must be >= 1"),
        ({"custom_datasets": {"d": {"kind": "bvh"}}}, "kind must be"),
        ({"custom_datasets": {"d": {"kind": "amc", "train": ["x"], "test": ["35_01"]}}},
         "SS_TT"),
    ):
        with pytest.raises(SpecError, match=match):
            parse_suite({**base, **bad})
