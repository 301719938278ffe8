"""The report's motion-plausibility table: lowest skate and ratios closest to 1 are
bold, but never for a frozen forecast or a reference forecaster."""

from __future__ import annotations

from pathlib import Path

from test_bench_report import _record, _results

from rgp_zoo.bench.report import frozen_rows, plausibility_table, render_markdown
from rgp_zoo.bench.store import read_results


def _plausible(preset: str, seed: int, *, skate: float, speed: float,
               hip: float, frozen: float) -> dict:
    rec = _record(preset, seed, mse=0.2, elbo=1.0, cov90=0.9)
    rec["metrics"] |= {
        "foot_skate_path_median": skate,
        "foot_skate_mean_path": skate / 2,
        "foot_skate_recorded": 14.0,
        "joint_speed_ratio": speed,
        "joint_speed_ratio_late": speed,
        "hip_swing_ratio": hip,
        "motion_frozen": frozen,
    }
    return rec


def _table(md: str) -> dict[str, list[str]]:
    part = md.split("Motion plausibility")[1].split("\n\n", 2)[1]
    rows = {}
    for line in part.splitlines():
        if line.startswith("| ") and not line.startswith("| preset"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows[cells[0]] = cells[1:]
    return rows


def test_frozen_forecast_is_never_bold(tmp_path: Path) -> None:
    # still: no skate at all, but frozen; jitter: moves too much; good: ratios ~1
    folder = _results(tmp_path / "res", [
        _plausible("still", s, skate=0.0, speed=0.0, hip=0.0, frozen=1.0)
        for s in (0, 1)
    ] + [
        _plausible("jitter", s, skate=60.0, speed=3.0, hip=1.05, frozen=0.0)
        for s in (0, 1)
    ] + [
        _plausible("good", s, skate=20.0, speed=1.1, hip=0.7, frozen=0.0)
        for s in (0, 1)
    ])
    ds = read_results(folder)
    presets = [str(p) for p in ds["preset"].values]
    assert frozen_rows(ds, 0) == {presets.index("still")}
    rows = _table(render_markdown(ds))
    # columns: n, skate/path, skate mean path, recorded, speed, speed late, hip, motion
    assert rows["still"][-1] == "frozen" and rows["good"][-1] == ""
    assert "**" not in "".join(rows["still"])
    assert rows["good"][1].startswith("**20.000")  # lowest skate of the moving
    assert rows["good"][4].startswith("**1.100")  # speed closest to 1
    assert rows["jitter"][6].startswith("**1.050")  # hip swing closest to 1
    assert not rows["jitter"][1].startswith("**")
    assert rows["good"][3].startswith("14.000")  # the recording: shown, not ranked


def test_no_table_without_plausibility_scores(tmp_path: Path) -> None:
    folder = _results(tmp_path / "res", [_record("a", 0, mse=0.1, elbo=1.0,
                                                 cov90=0.9)])
    ds = read_results(folder)
    assert plausibility_table(ds, 0) == []
    assert "Motion plausibility" not in render_markdown(ds)


def test_sixteen_presets_get_sixteen_colours() -> None:
    from rgp_zoo.bench.report import preset_style

    colours = {preset_style(i, 16)["color"] for i in range(16)}
    assert len(colours) == 16
    assert preset_style(20, 25).get("linestyle") == ":"  # beyond tab20: dotted
    assert preset_style(3, 5)["color"] != preset_style(13, 16)["color"]
