"""Checkpoints are checked against their manifest and the architecture on load
(issue 25, item 2)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rgp_zoo.data import toy
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.infer import fit_model, param_shapes
from rgp_zoo.infer.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.models import IncompatibleDataError, get_architecture
from rgp_zoo.models.base import FittedModel
from rgp_zoo.models.boundary import train_signature

ARCH = get_architecture("gp_narx")
CFG = ARCH.Config(lag_y=2, gp=SparseGPConfig(num_inducing=8, estimator="analytic"))
Q_FACTOR = "f/q_scale_tril"


@pytest.fixture(scope="module")
def fitted_short() -> tuple[FittedModel, Sequence]:
    train, test = toy.sine(0, length=40)
    tc = TrainConfig(stages=(Stage(steps=3, learning_rate=0.01),))
    return fit_model(ARCH, train, CFG, tc, seed=0), test[0]


def _read(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    return json.loads(arrays.pop("__header__").tobytes().decode()), arrays


def _write(path: Path, header: dict, arrays: dict[str, np.ndarray]) -> Path:
    head = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(path, __header__=head, **arrays)
    return path


def _edited(tmp_path: Path, fitted: FittedModel, edit) -> Path:  # noqa: ANN001
    header, arrays = _read(save_checkpoint(tmp_path / "orig", fitted))
    edit(header, arrays)
    return _write(tmp_path / "edited.npz", header, arrays)


def test_the_header_records_a_manifest_and_the_training_signature(
    fitted_short, tmp_path
):
    fitted, _ = fitted_short
    header, _ = _read(save_checkpoint(tmp_path / "m", fitted))
    assert header["param_shapes"][Q_FACTOR] == [1, 8, 8]
    assert header["train_signature"] == train_signature(toy.sine(0, length=40)[0])
    assert param_shapes(ARCH, CFG, header["train_signature"]) == {
        k: v.shape for k, v in fitted.params.items()
    }


def test_a_cut_q_factor_is_refused_naming_the_array(fitted_short, tmp_path):
    # before: (1, 8, 7) loaded and predicted different finite samples
    fitted, _ = fitted_short

    def cut(header, arrays):  # noqa: ANN001, ANN202
        arrays[f"param:{Q_FACTOR}"] = arrays[f"param:{Q_FACTOR}"][..., :7]

    with pytest.raises(
        CheckpointError,
        match=r"do not match the header's manifest: mis-shaped param array\(s\): "
        r"f/q_scale_tril \(1, 8, 7\) \(expected \(1, 8, 8\)\)",
    ):
        load_checkpoint(_edited(tmp_path, fitted, cut))


def test_a_cut_q_factor_with_an_edited_manifest_is_refused_by_the_architecture(
    fitted_short, tmp_path
):
    fitted, _ = fitted_short

    def cut(header, arrays):  # noqa: ANN001, ANN202
        arrays[f"param:{Q_FACTOR}"] = arrays[f"param:{Q_FACTOR}"][..., :7]
        header["param_shapes"][Q_FACTOR] = [1, 8, 7]

    with pytest.raises(
        CheckpointError,
        match=r"do not match what 'gp_narx' initialises for this config and training "
        r"data \(D_y=1, D_u=0\): mis-shaped param array\(s\): f/q_scale_tril "
        r"\(1, 8, 7\) \(expected \(1, 8, 8\)\)",
    ):
        load_checkpoint(_edited(tmp_path, fitted, cut))


def test_deleted_and_added_arrays_are_named(fitted_short, tmp_path):
    # before: a deleted array loaded and failed at predict with a raw KeyError
    fitted, _ = fitted_short

    def delete(header, arrays):  # noqa: ANN001, ANN202
        del arrays["param:f/Z"]
        arrays["param:f/extra"] = np.zeros(3)

    with pytest.raises(
        CheckpointError,
        match=r"missing param array\(s\) \['f/Z'\]; unexpected param array\(s\) "
        r"\['f/extra'\]",
    ):
        load_checkpoint(_edited(tmp_path, fitted, delete))

    def delete_everywhere(header, arrays):  # noqa: ANN001, ANN202
        del arrays["param:noise"], header["param_shapes"]["noise"]

    with pytest.raises(
        CheckpointError, match=r"what 'gp_narx' initialises.*missing param "
        r"array\(s\) \['noise'\]"
    ):
        load_checkpoint(_edited(tmp_path, fitted, delete_everywhere))


def test_non_finite_and_non_numeric_parameters_are_refused(fitted_short, tmp_path):
    fitted, _ = fitted_short

    def nan(header, arrays):  # noqa: ANN001, ANN202
        arrays["param:noise"] = np.full_like(arrays["param:noise"], np.nan)

    with pytest.raises(CheckpointError, match=r"\['noise'\] hold non-finite values"):
        load_checkpoint(_edited(tmp_path, fitted, nan))

    def text(header, arrays):  # noqa: ANN001, ANN202
        arrays["param:noise"] = np.array(["0.1"])

    with pytest.raises(CheckpointError, match=r"\['noise'\] are not real numeric"):
        load_checkpoint(_edited(tmp_path, fitted, text))


@pytest.mark.parametrize(
    "key",
    ["n_obs", "fit_seconds", "compile_seconds", "architecture", "config_class",
     "config", "format_version"],
)
def test_a_missing_header_key_is_named(fitted_short, tmp_path, key):
    # before: a raw KeyError('n_obs')
    fitted, _ = fitted_short
    path = _edited(tmp_path, fitted, lambda header, arrays: header.pop(key))
    with pytest.raises(CheckpointError, match=rf"header has no '{key}' entry"):
        load_checkpoint(path)


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("n_obs", "38", r"'n_obs' must be int, got str '38'"),
        ("n_obs", -1, r"'n_obs' is -1 < 0"),
        ("config", [], r"'config' must be dict, got list"),
        ("train_signature", {"D_y": 1}, r"'train_signature' has no \['D_u'"),
        ("param_shapes", {"noise": "1"}, r"'param_shapes' must map names to shapes"),
    ],
)
def test_a_mistyped_header_entry_is_named(fitted_short, tmp_path, key, value, match):
    fitted, _ = fitted_short
    path = _edited(tmp_path, fitted, lambda header, arrays: header.update({key: value}))
    with pytest.raises(CheckpointError, match=match):
        load_checkpoint(path)


@pytest.mark.parametrize(
    ("version", "match"),
    [
        ("1", r"format version is the string '1', not an integer; this rgp_zoo "
              r"reads the integer format version 1"),
        (True, r"format version is a bool True, not an integer"),
        (1.0, r"format version is a float 1.0, not an integer"),
    ],
)
def test_a_version_that_is_not_the_integer_1_is_refused(
    fitted_short, tmp_path, version, match
):
    fitted, _ = fitted_short
    path = _edited(
        tmp_path, fitted, lambda header, arrays: header.update(format_version=version)
    )
    with pytest.raises(CheckpointError, match=match):
        load_checkpoint(path)


def test_a_checkpoint_of_the_old_layout_still_loads(fitted_short, tmp_path):
    """A file as save_checkpoint wrote it before the manifest and signature were
    added (their header keys absent) loads and predicts the same paths."""
    fitted, test = fitted_short

    def legacy(header, arrays):  # noqa: ANN001, ANN202
        for key in ("param_shapes", "extra_shapes", "train_signature"):
            del header[key]

    loaded = load_checkpoint(_edited(tmp_path, fitted, legacy),
                             expected_architecture="gp_narx", expected_config=CFG)
    assert loaded.train_signature == {}
    a = fitted.predict(test, seed_length=10, num_paths=3, seed=1)
    b = loaded.predict(test, seed_length=10, num_paths=3, seed=1)
    np.testing.assert_array_equal(a.samples, b.samples)


def test_a_loaded_model_refuses_a_sequence_of_another_d_y(fitted_short, tmp_path):
    fitted, test = fitted_short
    loaded = load_checkpoint(save_checkpoint(tmp_path / "m", fitted))
    wide = Sequence(np.concatenate([test.y, test.y], axis=1), name="wide")
    with pytest.raises(
        IncompatibleDataError,
        match="'wide' has D_y=2 but the model was trained on D_y=1",
    ):
        loaded.predict(wide, seed_length=10, num_paths=2)


@pytest.mark.slow
@pytest.mark.parametrize(
    "name", ["gp_narx", "gp_narx_skeleton", "latent_rgp", "gp_ssm"]
)
def test_every_svi_architecture_derives_its_fitted_shapes(name, tmp_path):
    """``param_shapes`` of the signature equals what a fit gives, with controls
    (where the architecture uses them) and several sequences."""
    arch = get_architecture(name)
    train, _ = toy.toy_control(0, n_train=2, length=60)
    train = SequenceBatch([train[0], train[1].slice(0, 50)])
    cfg = arch.tiny_config(train)
    one_step = TrainConfig(stages=(Stage(steps=1, learning_rate=0.01),))
    fitted = fit_model(arch, train, cfg, one_step)
    assert param_shapes(arch, cfg, fitted.train_signature) == {
        k: v.shape for k, v in fitted.params.items()
    }
    load_checkpoint(save_checkpoint(tmp_path / name, fitted))
