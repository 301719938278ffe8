"""Plausibility scores that a frozen or averaged forecast cannot win (issue 24).

Known answers on a two-legged toy skeleton (no data files): a foot sliding at a
known speed, a toe artefact below the floor, a frozen and a decaying forecast, a
forecast equal to the truth, per-path median against mean path; then the scores
through :func:`~rgp_zoo.bench.protocol.score_fitted` and into ``results.nc``,
with records of older harnesses (no such scores) still assembling.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rgp_zoo.bench.scoring import (
    FROZEN_SPEED_RATIO,
    PLAUSIBILITY_SCORES,
    is_frozen,
    score_plausibility,
)
from rgp_zoo.data.mocap.plausibility import (
    GROUND_PERCENTILE,
    angle_channels,
    angular_speed,
    foot_contact,
    foot_skate,
    ground_height,
    hip_swing,
)
from rgp_zoo.data.mocap.skeleton import Bone, Root, Skeleton

RATE = 30.0
L = 4  # seed frames


def _legs() -> Skeleton:
    """root -> {l,r}femur (rx) -> {l,r}foot -> {l,r}toes; 8 channels, Y up.

    Channels (depth-first): ``root.tx ty tz rx ry rz``, ``lfemur.rx``,
    ``rfemur.rx``. At rest both feet are 8 units below the root, toes pointing +z.
    """

    def bone(i, name, d, length, dof=()):  # noqa: ANN001, ANN202
        lim = tuple((-180.0, 180.0) for _ in dof)
        return Bone(i, name, np.array(d, float), length, np.zeros(3), "XYZ", dof, lim)

    bones = (
        bone(1, "lfemur", (0.0, -1.0, 0.0), 4.0, ("rx",)),
        bone(2, "lfoot", (0.0, -1.0, 0.0), 4.0),
        bone(3, "ltoes", (0.0, 0.0, 1.0), 1.0),
        bone(4, "rfemur", (0.0, -1.0, 0.0), 4.0, ("rx",)),
        bone(5, "rfoot", (0.0, -1.0, 0.0), 4.0),
        bone(6, "rtoes", (0.0, 0.0, 1.0), 1.0),
    )
    return Skeleton(
        name="legs",
        units={"mass": 1.0, "length": 0.45, "angle": "deg"},
        root=Root(),
        bones=bones,
        hierarchy={
            "root": ("lfemur", "rfemur"),
            "lfemur": ("lfoot",),
            "lfoot": ("ltoes",),
            "rfemur": ("rfoot",),
            "rfoot": ("rtoes",),
        },
    )


SKEL = _legs()
NAMES = SKEL.channel_names()
CM = SKEL.cm_per_unit


def _sliding(T: int, speed_cm_s: float) -> np.ndarray:
    """Rest pose whose root (and so both feet) slides along x at ``speed_cm_s``."""
    y = np.zeros((T, SKEL.n_channels))
    y[:, 0] = speed_cm_s / (CM * RATE) * np.arange(T)
    return y


def _walking(T: int, amp: float = 20.0, period: int = 12) -> np.ndarray:
    """Hips swinging in antiphase, ``amp`` degrees, ``period`` frames; feet planted."""
    y = np.zeros((T, SKEL.n_channels))
    phase = 2 * np.pi * np.arange(T) / period
    y[:, NAMES.index("lfemur.rx")] = amp * np.sin(phase)
    y[:, NAMES.index("rfemur.rx")] = -amp * np.sin(phase)
    return y


def test_toy_skeleton_channels() -> None:
    assert NAMES == (
        "root.tx",
        "root.ty",
        "root.tz",
        "root.rx",
        "root.ry",
        "root.rz",
        "lfemur.rx",
        "rfemur.rx",
    )
    assert angle_channels(NAMES).tolist() == [0, 0, 0, 1, 1, 1, 1, 1]


def test_a_foot_sliding_at_a_known_speed_skates_that_speed() -> None:
    # 30 cm/s is under the 100 cm/s contact gate and the feet never leave the
    # ground: every step is a contact step at exactly 30 cm/s (round-off only)
    pos = SKEL.forward_kinematics(_sliding(40, 30.0))
    for q in (None, GROUND_PERCENTILE):
        assert foot_skate(pos, SKEL, RATE, ground_percentile=q) == pytest.approx(
            30.0, rel=1e-9
        )
    sc = score_plausibility(
        _sliding(40, 30.0)[None], _sliding(40, 30.0), L, SKEL, RATE, NAMES
    )
    assert sc["foot_skate_path_median"] == pytest.approx(30.0, rel=1e-9)
    assert sc["foot_skate_mean_path"] == pytest.approx(30.0, rel=1e-9)
    assert sc["foot_skate_recorded"] == pytest.approx(30.0, rel=1e-9)


def _artefact_trial() -> np.ndarray:
    """60 frames: stance (height 0, sliding 20 cm/s) and swing (10 cm up, 60 cm/s)
    in blocks of 10, and two frames of a marker artefact 8 cm below the floor whose
    jump (150 cm/s) the contact speed gate drops."""
    T = 60
    y = np.zeros((T, SKEL.n_channels))
    swing = (np.arange(T) // 10) % 2 == 1
    step = np.where(swing, 60.0, 20.0)  # cm/s of the step leaving each frame
    dip = np.zeros(T, bool)
    dip[[23, 24]] = True  # inside a stance block
    step[dip] = 150.0
    step[22] = 150.0  # the jump into the artefact
    y[:, 0] = np.concatenate([[0.0], np.cumsum(step[:-1])]) / (CM * RATE)
    y[:, 1] = np.where(swing, 10.0, 0.0) / CM
    y[dip, 1] = -8.0 / CM
    return y


def test_a_toe_artefact_below_the_floor_no_longer_sets_the_ground() -> None:
    pos = SKEL.forward_kinematics(_artefact_trial())
    heights = pos[:, SKEL.joint_names.index("ltoes"), 1] * CM
    floor = heights.max() - 10.0  # the stance height (swing is 10 cm up)
    fp = np.stack([heights, heights], axis=1)
    # 4 of 120 foot-frames are artefact (3.3 % < 5 %): the percentile is the floor
    assert ground_height(fp, GROUND_PERCENTILE) == pytest.approx(floor, abs=1e-9)
    assert ground_height(fp) == pytest.approx(floor - 8.0, abs=1e-9)
    # the minimum puts the floor 8 cm low: the 5 cm contact band then misses
    # every stance frame, and only the (speed-gated) artefact frames are low
    old = foot_contact(pos, SKEL, RATE)
    assert not old.any() and math.isnan(foot_skate(pos, SKEL, RATE))
    new = foot_contact(pos, SKEL, RATE, ground_percentile=GROUND_PERCENTILE)
    assert new.sum() == 2 * (30 - 3)  # the stance steps of both feet
    assert foot_skate(
        pos, SKEL, RATE, ground_percentile=GROUND_PERCENTILE
    ) == pytest.approx(20.0, rel=1e-9)
    # the harness's scores use the percentile ground (seed frames 0-3 are stance)
    y = _artefact_trial()
    sc = score_plausibility(y[None], y, L, SKEL, RATE, NAMES)
    assert sc["foot_skate_recorded"] == pytest.approx(20.0, rel=1e-9)
    assert sc["foot_skate_path_median"] == pytest.approx(20.0, rel=1e-9)
    with pytest.raises(ValueError, match=r"percentile must be in \[0, 100\]"):
        ground_height(fp, 101.0)
    with pytest.raises(ValueError, match="not both"):
        foot_skate(pos, SKEL, RATE, ground_cm=0.0, ground_percentile=5.0)


def test_a_forecast_equal_to_the_truth_has_ratios_one() -> None:
    y = _walking(60) + _sliding(60, 10.0)
    sc = score_plausibility(np.stack([y, y, y]), y, L, SKEL, RATE, NAMES)
    assert sc["joint_speed_ratio"] == pytest.approx(1.0, rel=1e-12)
    assert sc["joint_speed_ratio_late"] == pytest.approx(1.0, rel=1e-12)
    assert sc["hip_swing_ratio"] == pytest.approx(1.0, rel=1e-12)
    assert sc["foot_skate_path_median"] == pytest.approx(sc["foot_skate_recorded"])
    assert sc["motion_frozen"] == 0.0
    assert set(sc) == set(PLAUSIBILITY_SCORES)


def test_a_frozen_forecast_has_speed_ratio_zero_and_is_flagged() -> None:
    y = _walking(60)
    frozen = np.repeat(y[None], 5, axis=0)
    frozen[:, L:] = y[L - 1]  # zero velocity: the last seed frame held
    sc = score_plausibility(frozen, y, L, SKEL, RATE, NAMES)
    assert sc["joint_speed_ratio"] == 0.0
    assert sc["joint_speed_ratio_late"] == 0.0
    assert sc["hip_swing_ratio"] == 0.0
    assert sc["motion_frozen"] == 1.0
    # and it wins foot skate outright: why the flag must keep it from bold
    assert sc["foot_skate_path_median"] == 0.0


def test_a_decaying_forecast_is_flagged_by_its_second_half() -> None:
    T = 100
    y = _walking(T)
    decay = y.copy()
    H = T - L  # the swing fades linearly to nothing at 70 % of the horizon
    decay[L:] *= np.clip(1.0 - np.arange(H) / (0.7 * H), 0.0, None)[:, None]
    sc = score_plausibility(decay[None], y, L, SKEL, RATE, NAMES)
    assert sc["joint_speed_ratio"] > FROZEN_SPEED_RATIO  # whole window: not frozen
    assert sc["joint_speed_ratio_late"] < 0.1
    assert sc["motion_frozen"] == 1.0


def test_half_the_swing_gives_ratios_one_half() -> None:
    # whole periods (96 frames after the seed = 8 periods): std and mean |Δθ| are
    # both linear in the amplitude, so the ratios are exactly 1/2
    y = _walking(L + 96, amp=20.0)
    half = _walking(L + 96, amp=10.0)
    sc = score_plausibility(half[None], y, L, SKEL, RATE, NAMES)
    assert sc["hip_swing_ratio"] == pytest.approx(0.5, rel=1e-12)
    assert sc["joint_speed_ratio"] == pytest.approx(0.5, rel=1e-12)
    assert hip_swing(y[L:], NAMES) == pytest.approx(20.0 / math.sqrt(2), rel=1e-12)


def test_per_path_median_and_mean_path_differ() -> None:
    # two paths sliding at 30 cm/s in opposite directions: each skates 30, their
    # mean stands still and skates 0 (the mean of paths averages the motion away)
    y = _sliding(40, 30.0)
    paths = np.stack([y, -y])
    sc = score_plausibility(paths, np.zeros_like(y), L, SKEL, RATE, NAMES)
    assert sc["foot_skate_path_median"] == pytest.approx(30.0, rel=1e-9)
    assert sc["foot_skate_mean_path"] == pytest.approx(0.0, abs=1e-9)
    assert sc["foot_skate_recorded"] == pytest.approx(0.0, abs=1e-9)


def test_median_over_paths_not_mean_and_diverged_paths_left_out() -> None:
    y = _walking(60, amp=20.0)
    paths = np.stack([_walking(60, a) for a in (10.0, 20.0, 40.0)])  # 0.5, 1, 2
    sc = score_plausibility(paths, y, L, SKEL, RATE, NAMES)
    assert sc["hip_swing_ratio"] == pytest.approx(1.0, rel=1e-12)  # not 7/6
    paths[2, 30] = np.nan  # a diverged path scores nothing
    sc = score_plausibility(paths, y, L, SKEL, RATE, NAMES)
    assert sc["hip_swing_ratio"] == pytest.approx(0.75, rel=1e-12)
    assert math.isnan(sc["foot_skate_mean_path"])  # the mean of a NaN path


def test_heading_crossing_180_degrees_is_a_small_step() -> None:
    v = np.array([[178.0], [-179.0], [-177.0]])
    assert angular_speed(v) == pytest.approx(2.5)  # steps 3 and 2, not 357
    assert math.isnan(angular_speed(v[:1]))


def test_moving_channels_only_and_nan_cases() -> None:
    y = _walking(60)
    other = _walking(60)
    other[:, NAMES.index("root.ry")] = 30.0 * np.sin(np.arange(60))  # never in truth
    moving = np.zeros(len(NAMES), bool)
    moving[[NAMES.index("lfemur.rx"), NAMES.index("rfemur.rx")]] = True
    sc = score_plausibility(other[None], y, L, SKEL, RATE, NAMES, moving=moving)
    assert sc["joint_speed_ratio"] == pytest.approx(1.0, rel=1e-12)
    # no frame rate: no foot skate, the ratios still stand
    sc = score_plausibility(y[None], y, L, SKEL, None, NAMES)
    assert math.isnan(sc["foot_skate_path_median"])
    assert sc["joint_speed_ratio"] == pytest.approx(1.0)
    # a recording that does not move has nothing to compare with
    still = np.zeros_like(y)
    sc = score_plausibility(y[None], still, L, SKEL, RATE, NAMES)
    assert math.isnan(sc["joint_speed_ratio"]) and math.isnan(sc["motion_frozen"])
    # one simulated frame: nothing
    sc = score_plausibility(y[None, : L + 1], y[: L + 1], L, SKEL, RATE, NAMES)
    assert all(math.isnan(v) for v in sc.values())


def test_is_frozen_rule() -> None:
    assert is_frozen(0.19) == 1.0 and is_frozen(0.2) == 0.0
    assert is_frozen(0.9, 0.1) == 1.0 and is_frozen(0.9, 1.1) == 0.0
    assert is_frozen(float("nan"), 0.1) == 1.0
    assert math.isnan(is_frozen(float("nan")))


# ------------------------------------------------------------ through the harness
def _fit_and_score(skeleton: Skeleton | None):  # noqa: ANN202
    from rgp_zoo.bench.presets import parse_preset
    from rgp_zoo.bench.protocol import score_fitted
    from rgp_zoo.bench.testing import get_architecture
    from rgp_zoo.data.sequence import Sequence, SequenceBatch

    rng = np.random.default_rng(0)

    def seq(name: str, label: str) -> Sequence:
        y = _walking(40) + _sliding(40, 15.0) + 0.01 * rng.standard_normal((40, 8))
        return Sequence(y, name=name, label=label, frame_rate=RATE, y_names=NAMES)

    preset = parse_preset(
        {
            "name": "d",
            "architecture": "double",
            "description": "d",
            "protocol": {"normalisation": "global", "seed_length": L},
        }
    )
    arch = get_architecture("double")
    train = SequenceBatch([seq("a", "walk"), seq("b", "walk")])
    test = SequenceBatch([seq("c", "walk"), seq("e", "walk")])
    from rgp_zoo.data.normalise import fit_normalisers, normalise_batch

    fitted = arch.fit(
        normalise_batch(train, fit_normalisers(train, "global")),
        preset.build_config(arch),
        preset.train,
        seed=0,
    )
    return score_fitted(
        arch,
        fitted,
        preset,
        train,
        test,
        seed=0,
        num_paths=8,
        horizon=None,
        levels=(0.9,),
        skeleton=skeleton,
    )


def test_score_fitted_records_plausibility_per_sequence_and_summary() -> None:
    res = _fit_and_score(SKEL)
    for k in PLAUSIBILITY_SCORES:
        assert len(res.per_sequence[k]) == 2, k
        assert math.isfinite(res.metrics[k]), k
    # summaries are means over the test sequences
    assert res.metrics["hip_swing_ratio"] == pytest.approx(
        np.mean(res.per_sequence["hip_swing_ratio"])
    )
    # the per-sequence values are those of score_plausibility on the stored paths
    for j, (paths, y) in enumerate(res.samples.values()):
        direct = score_plausibility(paths, y, L, SKEL, RATE, NAMES)
        for k in PLAUSIBILITY_SCORES:
            assert res.per_sequence[k][j] == pytest.approx(direct[k], nan_ok=True)
    assert res.metrics["motion_frozen"] == is_frozen(
        res.metrics["joint_speed_ratio"], res.metrics["joint_speed_ratio_late"]
    )
    # the old scores keep their definition (lowest foot point as the ground)
    old = [
        foot_skate(SKEL.forward_kinematics(y[L:]), SKEL, RATE)
        for _, y in res.samples.values()
    ]
    assert res.per_sequence["foot_skate_truth"] == pytest.approx(old, rel=1e-12)


def test_no_skeleton_gives_nan_plausibility() -> None:
    res = _fit_and_score(None)
    for k in PLAUSIBILITY_SCORES:
        assert math.isnan(res.metrics[k]), k
        assert all(math.isnan(v) for v in res.per_sequence[k]), k


def test_results_nc_stores_them_and_old_records_give_nan() -> None:
    from rgp_zoo.bench.store import assemble

    res = _fit_and_score(SKEL)
    new = {
        "status": "ok",
        "task_seed": 1,
        "metrics": res.metrics,
        "per_sequence": res.per_sequence,
        "per_step": res.per_step,
    }
    old_metrics = {k: v for k, v in res.metrics.items() if k not in PLAUSIBILITY_SCORES}
    old_seq = {
        k: v for k, v in res.per_sequence.items() if k not in PLAUSIBILITY_SCORES
    }
    old = {**new, "metrics": old_metrics, "per_sequence": old_seq}
    ds = assemble(
        {("p", "walk", 0): new, ("p", "walk", 1): old},
        presets=["p"],
        datasets=["walk"],
        seeds=2,
        levels=(0.9,),
        config_hashes={"p": "h"},
        groups={"walk": "mocap"},
        skipped={},
        attrs={"suite": "s"},
    )
    for k in PLAUSIBILITY_SCORES:
        assert ds[k].values[0, 0, 0] == pytest.approx(res.metrics[k]), k
        assert math.isnan(ds[k].values[0, 0, 1]), k
        np.testing.assert_allclose(
            ds[f"{k}_seq"].values[0, 0, 0, :2], res.per_sequence[k]
        )
        assert np.isnan(ds[f"{k}_seq"].values[0, 0, 1]).all()
        assert ds[k].attrs["units"] and ds[k].attrs["long_name"]
    # orientation pinned (STYLE §5): skates lower, ratios nominal at 1, the
    # recorded frames and the flag not ranked
    orient = {k: ds[k].attrs.get("orientation") for k in PLAUSIBILITY_SCORES}
    assert orient == {
        "foot_skate_path_median": "lower",
        "foot_skate_mean_path": "lower",
        "foot_skate_recorded": None,
        "joint_speed_ratio": "nominal",
        "joint_speed_ratio_late": "nominal",
        "hip_swing_ratio": "nominal",
        "motion_frozen": None,
    }
    assert all(
        ds[k].attrs["nominal"] == 1.0 for k, o in orient.items() if o == "nominal"
    )
    # the old names keep their meaning
    assert ds["foot_skate"].values[0, 0, 0] == pytest.approx(res.metrics["foot_skate"])
    assert ds["foot_skate"].values[0, 0, 1] == pytest.approx(res.metrics["foot_skate"])
