"""Bad numeric input is refused at the boundary with the project's errors
(issue 25, item 8): empty training data, a D_y the model was not trained on,
no sample paths, magnitudes that overflow, non-finite values in sysid files."""

from __future__ import annotations

import re

import numpy as np
import pytest

from rgp_zoo.data import toy
from rgp_zoo.data.errors import DataValidationError
from rgp_zoo.data.normalise import (
    Normaliser,
    _mean_std,
    fit_normalisers,
    normalise_batch,
)
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.sysid import load_sysid
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import ConfigError, Stage, TrainConfig
from rgp_zoo.infer.prediction import Prediction
from rgp_zoo.models import IncompatibleDataError, get_architecture
from rgp_zoo.models.boundary import check_magnitude, max_data_magnitude

NARX = get_architecture("gp_narx")
CFG = NARX.Config(lag_y=2, gp=SparseGPConfig(num_inducing=6, estimator="analytic"))
TWO_STEPS = TrainConfig(stages=(Stage(steps=2, learning_rate=0.01),))


@pytest.fixture(scope="module")
def narx_short():
    train, test = toy.sine(0, length=40)
    return fit_model(NARX, train, CFG, TWO_STEPS, seed=0), test[0]


# -- fit ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["gp_narx", "zero_velocity", "linear_ar", "gru"])
@pytest.mark.parametrize("empty", [[], ()])
def test_fit_on_no_sequences_says_the_data_is_empty(name, empty):
    # before: gp_narx raised "not enough values to unpack (expected 2, got 0)"
    arch = get_architecture(name)
    with pytest.raises(
        DataValidationError, match=rf"{name}.fit: the training data is empty"
    ):
        fit_model(arch, empty, arch.Config(), TWO_STEPS)


def test_fit_on_something_that_is_not_sequences_says_what_it_got():
    with pytest.raises(
        DataValidationError, match=r"must be a SequenceBatch .* got ndarray"
    ):
        fit_model(NARX, np.zeros((10, 1)), CFG, TWO_STEPS)
    with pytest.raises(DataValidationError, match=r"batch item 0 is a ndarray"):
        fit_model(NARX, [np.zeros((10, 1))], CFG, TWO_STEPS)


def test_fit_on_unnormalised_huge_data_is_refused_before_training():
    # before: y x 1e150 reached NumPyro (latent_rgp: "Delta distribution got
    # invalid log_density parameter"; GP-NARX: an ELBO of -2.6e301)
    train, _ = toy.sine(0, length=40)
    big = SequenceBatch([Sequence(train[0].y * 1e150, name="big")])
    with pytest.raises(
        DataValidationError,
        match=r"gp_narx.fit: sequence 'big': y channel 0 \('y0'\) has typical "
        r"magnitude \(median \|value\|\) 6.\d+e\+149, above the 1.34e\+148 .* "
        r"normalise the data",
    ):
        fit_model(NARX, big, CFG, TWO_STEPS)
    # normalised (stably, see below) the same data are fine
    (norm,) = fit_normalisers(big, "global")
    check_magnitude(normalise_batch(big, [norm])[0], "test")


def test_the_magnitude_limit_follows_the_float_type():
    # squares of the limit, / 1e-6 and x 1e6 observations, stay below float64's max
    lim = max_data_magnitude()
    assert np.isfinite(lim**2 / 1e-6 * 1e6) and lim > 1e148


# -- predict ----------------------------------------------------------------------


def test_predict_on_another_d_y_names_both(narx_short):
    # before: "Incompatible shapes for broadcasting: shapes=[(3, 4), (2,)]"
    fitted, test = narx_short
    wide = Sequence(np.concatenate([test.y, test.y], axis=1), name="wide")
    with pytest.raises(
        IncompatibleDataError,
        match=r"gp_narx.predict: sequence 'wide' has D_y=2 but the model was trained "
        r"on D_y=1",
    ):
        fitted.predict(wide, seed_length=10, num_paths=3)
    with pytest.raises(IncompatibleDataError, match="D_y=2 but the model was trained"):
        NARX.predict(fitted, wide, seed_length=10, num_paths=3)


@pytest.mark.parametrize("num_paths", [0, -1, 2.0, True])
def test_predict_needs_at_least_one_sample_path(narx_short, num_paths):
    # before: num_paths=0 returned samples of shape (0, T, D_y)
    fitted, test = narx_short
    with pytest.raises(
        ConfigError, match=rf"num_paths \(S, the sample paths\) must be an integer "
        rf">= 1, got {num_paths!r}"
    ):
        fitted.predict(test, seed_length=10, num_paths=num_paths)


def test_baselines_also_refuse_zero_paths():
    arch = get_architecture("zero_velocity")
    train, test = toy.sine(0, length=40)
    fitted = arch.fit(train, arch.Config(), TWO_STEPS)
    with pytest.raises(ConfigError, match="zero_velocity.predict: num_paths"):
        arch.predict(fitted, test[0], num_paths=0)


def test_predict_refuses_a_non_sequence_and_huge_values(narx_short):
    fitted, test = narx_short
    with pytest.raises(DataValidationError, match="must be a Sequence, got ndarray"):
        fitted.predict(test.y, seed_length=10, num_paths=2)
    with pytest.raises(DataValidationError, match="typical magnitude"):
        fitted.predict(Sequence(test.y * 1e150), seed_length=10, num_paths=2)


def test_a_prediction_without_paths_is_refused():
    with pytest.raises(ValueError, match=r"at least one sample path, got samples of "
                       r"shape \(0, 5, 1\)"):
        Prediction(samples=np.zeros((0, 5, 1)), seed_length=2)


# -- normalisation ----------------------------------------------------------------


@pytest.mark.parametrize("scale", [1e160, 1e300, 1e-300])
def test_normaliser_statistics_are_finite_at_extreme_magnitudes(scale):
    # before: at 1e160 the std overflowed to inf and the data became zeros
    rng = np.random.default_rng(0)
    y = (rng.standard_normal((50, 2)) + 3.0) * scale
    ref = (rng.standard_normal((50, 2)) + 3.0)
    n = Normaliser.fit([Sequence(y)])
    assert np.all(np.isfinite(n.y_std)) and np.all(n.y_std > 0)
    np.testing.assert_allclose(n.y_mean / scale, y.mean(0) / scale, rtol=1e-12)
    z = n.transform(Sequence(y)).y
    if scale > 1:  # (1e-300: std below eps, the floor sets the scale)
        np.testing.assert_allclose(z.std(0), 1.0, rtol=1e-9)
        np.testing.assert_allclose(n.inverse_y(z), y, rtol=1e-12)
    # ordinary data: the same bits as NumPy's moments
    m = Normaliser.fit([Sequence(ref)])
    assert np.array_equal(m.y_mean, ref.mean(0)) and np.array_equal(m.y_std, ref.std(0))


def test_normaliser_refuses_no_sequences_and_mixed_dims():
    with pytest.raises(DataValidationError, match="needs at least one sequence"):
        Normaliser.fit([])
    with pytest.raises(DataValidationError, match="all sequences of a batch share D_y"):
        Normaliser.fit([Sequence(np.ones((3, 1))), Sequence(np.ones((3, 2)))])


def test_non_finite_statistics_raise():
    # Sequence refuses NaN/inf, so the guard is reached through the helper
    with pytest.raises(DataValidationError, match=r"statistics of y of test are not "
                       r"finite: channel 1"):
        _mean_std(np.array([[1.0, np.inf], [2.0, 1.0]]), "y of test")


def test_normalising_a_sequence_that_overflows_says_so():
    n = Normaliser(np.zeros(1), np.zeros(1))  # scale = eps = 1e-5
    with pytest.raises(DataValidationError, match=r"normalising y overflows at step 1, "
                       r"channel 0"):
        n.transform(Sequence(np.array([[1.0], [1e305]]), name="s"))


# -- sysid files ----------------------------------------------------------------


def _write_dat(root, name, rows, header=None):  # noqa: ANN001, ANN202
    folder = root / "sysid" / "rgp_daisy"
    folder.mkdir(parents=True, exist_ok=True)
    lines = ([header] if header else []) + rows
    (folder / name).write_text("\n".join(lines) + "\n")
    return folder / name


@pytest.mark.parametrize("bad", ["nan", "NaN", "inf", "-Infinity"])
def test_sysid_reports_a_non_finite_value_by_file_line_and_column(tmp_path, bad):
    # before: "expected 2 numeric columns (input, output), got shape (1000, 2)"
    rows = [f"  {i:.3f}\t  {i / 2:.3f}\t" for i in range(1000)]
    rows[2] = f"  1.0\t  {bad}\t"
    path = _write_dat(tmp_path, "dryer.dat", rows)
    with pytest.raises(
        DataValidationError,
        match=rf"non-finite value \(nan/inf\) at {re.escape(str(path))}:3 column 2 "
        rf"\('{bad}'\)",
    ):
        load_sysid("dryer", tmp_path)


def test_sysid_csv_lines_count_the_header(tmp_path):
    rows = [f"{i}.0,{i}.5" for i in range(296)]
    rows[3] = "inf,53.6"
    path = _write_dat(tmp_path, "gas_furnace.csv", rows, header="InputGasRate,CO2")
    with pytest.raises(
        DataValidationError,
        match=rf"non-finite value \(nan/inf\) at {re.escape(str(path))}:5 column 1",
    ):
        load_sysid("gas_furnace", tmp_path)


def test_sysid_reports_text_and_short_rows_by_line(tmp_path):
    rows = [f"{i}.0 {i}.5" for i in range(1000)]
    rows[6] = "1.0 abc"
    path = _write_dat(tmp_path, "flutter.dat", rows)
    with pytest.raises(
        DataValidationError, match=rf"{re.escape(str(path))}:7 column 2: 'abc' is not"
    ):
        load_sysid("flutter", tmp_path)
    rows[6] = "1.0"
    _write_dat(tmp_path, "flutter.dat", rows)
    with pytest.raises(DataValidationError, match=r"flutter.dat:7: expected 2 numeric "
                       r"columns, found 1"):
        load_sysid("flutter", tmp_path)


def test_sysid_reads_a_well_formed_table(tmp_path):
    rows = [f"  {i:.3f}\t  {-i:.3f}\t" for i in range(1000)]
    _write_dat(tmp_path, "dryer.dat", ["# a comment line"] + rows)
    train, test = load_sysid("dryer", tmp_path)
    assert train[0].T == 500 and test[0].T == 500
    np.testing.assert_array_equal(train[0].u[:3, 0], [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(train[0].y[:3, 0], [0.0, -1.0, -2.0])
