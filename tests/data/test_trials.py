"""Datasets from any AMC trials: subjects with their own skeletons, channels by name."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rgp_zoo.data.mocap.trials import (
    AMCDatasetSpec,
    ChannelOrderError,
    TrialSpecError,
    check_channels,
    load_amc_dataset,
    parse_trial,
)
from rgp_zoo.data.sequence import Sequence


def test_trial_names_and_specs_are_checked() -> None:
    assert parse_trial("02_01") == (2, 1) and parse_trial("118_30") == (118, 30)
    for bad in ("2-1", "35_", "x_01", "35_01.amc"):
        with pytest.raises(TrialSpecError, match="SS_TT"):
            parse_trial(bad)
    with pytest.raises(TrialSpecError, match="both train and test"):
        AMCDatasetSpec(name="d", train=["35_01"], test=["35_01"])
    with pytest.raises(TrialSpecError, match="list of trial names"):
        AMCDatasetSpec(name="d", train="35_01", test=["35_02"])
    with pytest.raises(TrialSpecError, match="every"):
        AMCDatasetSpec(name="d", train=["35_01"], test=["35_02"], every=0)
    with pytest.raises(TrialSpecError, match="kind"):
        AMCDatasetSpec.from_table("d", {"kind": "bvh", "train": [], "test": []})
    with pytest.raises(TrialSpecError, match="unknown key"):
        AMCDatasetSpec.from_table("d", {"kind": "amc", "trian": ["35_01"]})


def test_a_channel_mismatch_names_the_channel() -> None:
    names = ("root.tx", "lfemur.rx", "lfemur.ry")
    ref = Sequence(y=np.zeros((5, 3)), name="35_01", y_names=names)
    swapped = Sequence(
        y=np.zeros((5, 3)), name="02_01", y_names=("root.tx", "lfemur.ry", "lfemur.rx")
    )
    with pytest.raises(ChannelOrderError, match=r"'02_01': channel 1 is 'lfemur.ry'"):
        check_channels(ref, [swapped])
    short = Sequence(y=np.zeros((5, 2)), name="09_06", y_names=names[:2])
    with pytest.raises(ChannelOrderError, match="first unmatched channel: 'lfemur.ry'"):
        check_channels(ref, [short])
    check_channels(ref, [ref])


def test_subjects_load_with_their_own_skeletons(data_dir) -> None:  # noqa: ANN001
    spec = AMCDatasetSpec(
        name="walk_35_02", train=["35_01", "35_02"], test=["35_05", "02_01"],
        label="walk",
    )
    ds = load_amc_dataset(spec, data_dir)
    assert ds.test.names == ("35_05", "02_01") and ds.frame_rate == 30.0
    assert {s.label for s in (*ds.train, *ds.test)} == {"walk"}
    assert set(ds.meta["skeletons"]) == {"35", "02"}
    assert ds.meta["subjects"] == ["35", "02"]
    l35 = ds.meta["skeletons"]["35"].bone("lfemur").length
    l02 = ds.meta["skeletons"]["02"].bone("lfemur").length
    assert l35 != pytest.approx(l02)  # other people, other bones
    assert ds.train[0].y.shape[1] == 62 and ds.test[1].y_names == ds.train[0].y_names


def test_a_subject_whose_channels_differ_is_refused(data_dir, monkeypatch) -> None:  # noqa: ANN001
    from rgp_zoo.data.mocap import cmu

    real = cmu.cmu_raw_sequences

    def other_order(root, subject, trials, **kw):  # noqa: ANN001, ANN202
        seqs, skel = real(root, subject, trials, **kw)
        if subject != 2:
            return seqs, skel
        names = list(seqs[0].y_names)
        names[6], names[7] = names[7], names[6]  # a skeleton listing two dofs swapped
        return [dataclasses.replace(seqs[0], y_names=tuple(names))], skel

    monkeypatch.setattr(cmu, "cmu_raw_sequences", other_order)
    spec = AMCDatasetSpec(name="d", train=["35_01"], test=["02_01"])
    with pytest.raises(ChannelOrderError, match=r"'02_01': channel 6 is"):
        load_amc_dataset(spec, data_dir)


def test_catalogue_trials_join_the_test_set_when_present(data_dir) -> None:  # noqa: ANN001
    from rgp_zoo.data.mocap.trials import CATALOGUES

    assert "02_01" in CATALOGUES["cmu_walks"] and "35_17" not in CATALOGUES["cmu_walks"]
    spec = AMCDatasetSpec(
        name="x", train=["35_01"], test=["35_05"], test_if_present="cmu_walks"
    )
    present = spec.present_extras(data_dir)
    assert "02_01" in present  # another person's walk
    assert not any(t.startswith("35_") for t in present)  # the training subject's
    assert all((data_dir / "cmu" / f"subject{t[:2]}" / f"{t}.amc").is_file()
               for t in present)
    ds = load_amc_dataset(
        AMCDatasetSpec(name="x", train=["35_01"], test=["35_05"],
                       test_if_present=["02_01", "07_01"]),
        data_dir,
    )
    assert ds.test.names[:2] == ("35_05", "02_01")
    with pytest.raises(TrialSpecError, match="unknown catalogue"):
        AMCDatasetSpec(
            name="x", train=["35_01"], test=["35_05"], test_if_present="runs"
        )
