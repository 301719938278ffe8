import numpy as np
import pytest
import scipy.io as sio

from rgp_zoo.data.errors import DatasetNotFoundError
from rgp_zoo.data.mocap import read_amc, read_asf, sample_every
from rgp_zoo.data.mocap.cmu import CMU35_MAT_TEST_TRIALS, CMU35_MAT_TRAIN_TRIALS
from rgp_zoo.data.mocap.control import root_delta_control
from rgp_zoo.data.normalise import Normaliser
from rgp_zoo.data.registry import (
    Dataset,
    UnknownDatasetError,
    dataset_info,
    list_datasets,
    load_dataset,
    resolve_data_dir,
)
from rgp_zoo.data.sequence import Sequence
from rgp_zoo.data.sysid import SYSID

MOCAP = ("cmu_walk", "cmu_run", "cmu_walk_run", "cmu_golf", "cmu_jump")


# the files the MANIFEST lists, per folder; other folders (more subjects, more
# records) may sit beside them and must load too
SHARED_FILES = {
    "cmu/subject35": 22,  # 35.asf + 21 walking trials
    "cmu/subject02": 2,  # 02.asf + 02_01 (walk)
    "cmu/subject09": 2,  # 09.asf + 09_06 (run)
    "cmu/subject64": 11,  # 64.asf + 10 golf swings
    "cmu/subject118": 31,  # 118.asf + 30 jumps
    "cmu/processed": 2,
}


@pytest.mark.timeout(180)
def test_every_shared_file_loads(data_dir):
    files = sorted(
        p for p in data_dir.rglob("*") if p.is_file() and p.name != "MANIFEST.md"
    )
    for folder, count in SHARED_FILES.items():
        here = [p for p in files if p.parent == data_dir / folder]
        assert len(here) >= count, f"{folder}: {len(here)} files, expected {count}"
    skels = {}
    for p in files:
        if p.suffix == ".asf":
            read_asf(p)
        elif p.suffix == ".amc":
            subj = p.parent.name.removeprefix("subject")
            skel = skels.setdefault(subj, read_asf(p.parent / f"{subj}.asf"))
            assert read_amc(p, skel).values.shape[1] == 62
        elif p.suffix == ".mat":
            assert sio.loadmat(p)
    for name in SYSID:  # the .dat/.csv/.mat records through their loaders
        load_dataset(name, data_dir=data_dir)


def test_raw_subject35_equals_processed_mat(data_dir, skel35):
    mat = sio.loadmat(data_dir / "cmu" / "processed" / "cmu35WalkJog.mat")
    train_lbl, test_lbl = mat["lbls"].argmax(1), mat["lblstest"].argmax(1)
    checked = 0
    for p in sorted((data_dir / "cmu" / "subject35").glob("35_*.amc")):
        trial = int(p.stem.split("_")[1])
        raw = sample_every(read_amc(p, skel35).in_skeleton_order(), 4).values
        if trial in CMU35_MAT_TRAIN_TRIALS:
            ref = mat["Y"][train_lbl == CMU35_MAT_TRAIN_TRIALS.index(trial)]
        else:
            ref = mat["Ytest"][test_lbl == CMU35_MAT_TEST_TRIALS.index(trial)]
        np.testing.assert_array_equal(raw, ref)  # exactly
        checked += 1
    assert checked == 21


def test_registry_names_and_info():
    names = list_datasets()
    assert names[:3] == ["sine", "noisy_sine", "toy_control"]
    assert set(MOCAP) <= set(names) and set(SYSID) <= set(names) and len(names) == 16
    assert dataset_info("sine").needs_files is False
    assert dataset_info("toy_control").has_control
    assert dataset_info("cmu_golf").group == "mocap"
    assert dataset_info("tank").group == "sysid"
    with pytest.raises(
        UnknownDatasetError, match=r"unknown dataset 'walk'; valid names: sine"
    ) as e:
        load_dataset("walk")
    assert not str(e.value).startswith('"')
    with pytest.raises(UnknownDatasetError):
        dataset_info("walk")


def test_toy_seed_passes_through():
    a = load_dataset("noisy_sine", seed=1)
    b = load_dataset("noisy_sine", seed=1)
    c = load_dataset("noisy_sine", seed=2)
    assert isinstance(a, Dataset)
    np.testing.assert_array_equal(a.train[0].y, b.train[0].y)
    assert not np.array_equal(a.train[0].y, c.train[0].y)


def test_data_dir_resolution(monkeypatch, tmp_path):
    monkeypatch.setenv("RGP_ZOO_DATA", str(tmp_path / "env"))
    assert resolve_data_dir(tmp_path / "x") == tmp_path / "x"
    assert resolve_data_dir() == tmp_path / "env"
    monkeypatch.delenv("RGP_ZOO_DATA")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert resolve_data_dir() == tmp_path / "cache" / "rgp_zoo"


@pytest.mark.parametrize("name", [*MOCAP, "actuator", "cascaded_tanks"])
def test_missing_dataset_says_what_where_how(name, tmp_path):
    with pytest.raises(DatasetNotFoundError, match=str(tmp_path)) as e:
        load_dataset(name, data_dir=tmp_path)
    msg = str(e.value)
    assert "missing" in msg or "not found" in msg
    assert "download_cmu" in msg or "GPmat" in msg or "data_dir" in msg


def test_cmu_walk(data_dir):
    d = load_dataset("cmu_walk", data_dir=data_dir)
    assert d.frame_rate == 30.0 and d.skeleton is not None
    assert d.train.lengths.tolist() == [90, 102, 107, 109]  # RGP's model lengths
    assert d.test.names == ("35_05", "35_06", "35_07", "35_08")
    s = d.train[0]
    assert s.D_y == 62 and s.D_u == 6 and s.frame_rate == 30.0
    assert s.y_names[:7] == (
        "root.tx",
        "root.ty",
        "root.tz",
        "root.rx",
        "root.ry",
        "root.rz",
        "lfemur.rx",
    )
    assert s.u_names[0] == "d_root.tx"
    np.testing.assert_array_equal(s.u, root_delta_control(s.y))
    assert d.meta["root_channels"] == (0, 1, 2, 3, 4, 5)


def test_root_delta_control():
    rng = np.random.default_rng(0)
    y = rng.normal(size=(20, 62)) * 5 + 3
    u = root_delta_control(y)
    assert u.shape == (20, 6) and (u[0] == 0).all()
    norm = (y[:, :6] - y[:, :6].mean(0)) / (y[:, :6].std(0) + 1e-5)
    np.testing.assert_allclose(u[1:], np.diff(norm, axis=0), atol=1e-12)
    g = Normaliser.fit([Sequence(y * 2)])
    ug = root_delta_control(y, normaliser=g)
    np.testing.assert_allclose(
        ug[1:], np.diff(g.transform_y(y)[:, :6], axis=0), atol=1e-12
    )


def test_cmu_run_and_walk_run(data_dir):
    run = load_dataset("cmu_run", data_dir=data_dir)
    assert run.train.names == ("35_17", "35_18", "35_19", "35_20")
    assert run.test.names == ("35_21", "35_22", "35_23", "35_24")
    assert run.train.lengths.tolist() == [42, 44, 40, 41]
    assert run.frame_rate == 30.0 and run.meta["thesis_frame_rate"] == 60.0
    both = load_dataset("cmu_walk_run", data_dir=data_dir)
    assert both.meta["classes"] == ("walk",) * 4 + ("run",) * 4
    assert both.meta["test_classes"] == ("walk",) * 4 + ("run",) * 4
    assert len(both.train) == 8 and both.train[0].y_names == run.train[0].y_names


def test_cmu_golf_and_jump(data_dir):
    golf = load_dataset("cmu_golf", data_dir=data_dir)
    assert golf.frame_rate == 40.0 and len(golf.train) == 8 and len(golf.test) == 2
    assert golf.train[0].T == 150  # ceil(448 / 3)
    jump = load_dataset("cmu_jump", data_dir=data_dir)
    assert len(jump.train) == 25 and jump.test.names[-1] == "118_30"


@pytest.mark.parametrize("name", list(SYSID))
def test_sysid_splits(data_dir, name):
    spec = SYSID[name]
    d = load_dataset(name, data_dir=data_dir)
    tr, te = d.train[0], d.test[0]
    assert tr.T == spec.n_train and tr.T + te.T == spec.n_samples
    assert tr.has_control and te.has_control
    assert d.recommended_lags == spec.lags
    assert tr.D_y == (2 if name == "tank" else 1)


def test_sysid_values(data_dir):
    gas = load_dataset("gas_furnace", data_dir=data_dir)
    assert gas.train[0].u[0, 0] == -0.109 and gas.train[0].y[0, 0] == 53.8
    assert gas.test[0].y[-1, 0] == 57.0
    ct = load_dataset("cascaded_tanks", data_dir=data_dir)
    assert ct.train[0].u[0, 0] == 3.2567 and ct.test[0].u[0, 0] == 0.97619
    assert ct.frame_rate == 0.25 and ct.recommended_lags is None
