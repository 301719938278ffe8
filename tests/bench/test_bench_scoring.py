"""The one scoring path: units independent of training normalisation, moving
channels, honest controls, order-independent draws, score_fitted = the harness."""

from __future__ import annotations

import json
from dataclasses import dataclass
from types import SimpleNamespace
from typing import ClassVar

import numpy as np
import pytest

from rgp_zoo.bench.protocol import (
    autonomous_control,
    evaluate,
    is_derived_control,
    score_fitted,
)
from rgp_zoo.bench.scoring import (
    moving_channels,
    score_paths,
    scoring_normalisers,
    sequence_seed,
)
from rgp_zoo.data.mocap.control import root_delta_control, root_delta_names
from rgp_zoo.data.normalise import Normaliser, fit_normalisers, normalise_batch
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.infer.prediction import Prediction
from rgp_zoo.models.base import Architecture, FittedModel

LEVELS = (0.5, 0.9)


@dataclass(frozen=True, kw_only=True)
class _Cfg:
    spread: float = 0.5


class SeedMean(Architecture):
    """Predicts the mean of the seed window, with a fixed spread in its units.

    The forecast is affine-equivariant: in original units it is the seed window's
    mean whatever affine normalisation the model sees, so every score must be the
    same for every normalisation a preset can train with.
    """

    name: ClassVar[str] = "seed_mean"
    description: ClassVar[str] = "test: mean of the seed window"
    Config = _Cfg

    def fit(self, train, config, train_config=None, *, seed=0):  # noqa: ANN001, D102
        return FittedModel(
            architecture=self.name,
            config=config,
            params={},
            elbo_trace=np.zeros(1),
            n_obs=1,
        )

    def predict(  # noqa: D102
        self,
        fitted,
        sequence,
        *,
        seed_length=20,
        horizon=None,  # noqa: ANN001
        num_paths=100,
        seed=0,
    ) -> Prediction:
        H = sequence.T - seed_length if horizon is None else horizon
        y = np.asarray(sequence.y)
        rng = np.random.default_rng(seed)
        out = np.empty((num_paths, seed_length + H, sequence.D_y))
        out[:, :seed_length] = y[:seed_length]
        mean, sd = y[:seed_length].mean(0), y[:seed_length].std(0)
        out[:, seed_length:] = mean + fitted.config.spread * sd * rng.standard_normal(
            (num_paths, H, sequence.D_y)
        )
        return Prediction(out, seed_length, sequence.name)


class ControlEcho(SeedMean):
    """Adds the cumulative control to the seed mean: its forecast reads ``u``."""

    name: ClassVar[str] = "control_echo"

    def predict(self, fitted, sequence, **kw) -> Prediction:  # noqa: ANN001, D102
        pred = super().predict(fitted, sequence, **kw)
        L = kw["seed_length"]
        s = np.array(pred.samples)
        du = np.cumsum(np.asarray(sequence.u)[L : s.shape[1], 0])
        s[:, L:, 0] += du
        return Prediction(s, L, sequence.name)


def _preset(scheme: str, seed_length: int = 10) -> SimpleNamespace:
    proto = SimpleNamespace(
        normalisation=scheme, seed_length=seed_length, normalise_u=False
    )
    return SimpleNamespace(protocol=proto, build_config=lambda arch: arch.Config())


def _motion(name: str, label: str | None, rng, T: int = 60) -> Sequence:  # noqa: ANN001
    t = np.arange(T)[:, None]
    y = np.concatenate(
        [
            5 + 3 * np.sin(0.3 * t + rng.uniform(0, 6)) + rng.normal(0, 0.3, (T, 1)),
            -40 + 10 * np.cos(0.2 * t) + rng.normal(0, 1.0, (T, 1)),
            np.full((T, 1), 7.0),  # never moves (a CMU finger channel)
        ],
        axis=1,
    )
    return Sequence(y=y, name=name, label=label)


def _split(labels: tuple[str | None, ...] = (None,)) -> tuple[SequenceBatch, ...]:
    rng = np.random.default_rng(0)
    train = SequenceBatch(
        _motion(f"tr{i}{lab or ''}", lab, rng) for lab in labels for i in range(3)
    )
    test = SequenceBatch(
        _motion(f"te{i}{lab or ''}", lab, rng) for lab in labels for i in range(2)
    )
    return train, test


def _score(arch, scheme, train, test, seed=3):  # noqa: ANN001, ANN202
    fitted = arch.fit(
        normalise_batch(train, fit_normalisers(train, scheme)), arch.Config()
    )
    return score_fitted(
        arch,
        fitted,
        _preset(scheme),
        train,
        test,
        seed=seed,
        num_paths=64,
        horizon=None,
        levels=LEVELS,
    )


def test_scores_do_not_depend_on_the_training_normalisation() -> None:
    train, test = _split(("walk", "run"))
    res = {
        s: _score(SeedMean(), s, train, test)
        for s in ("per_sequence", "global", "per_class", "none")
    }
    ref = res["none"].per_sequence
    for s, r in res.items():
        for k in ("mse", "mse_thesis", "nlpd", "crps", "calibration_error"):
            np.testing.assert_allclose(r.per_sequence[k], ref[k], rtol=1e-9, err_msg=s)
        np.testing.assert_allclose(r.per_sequence["coverage"], ref["coverage"])


def test_thesis_and_honest_units_by_hand() -> None:
    train, test = _split(("walk", "run"))
    res = _score(SeedMean(), "global", train, test)
    seq = test[2]  # a run sequence
    paths, truth = res.samples[seq.name]
    # thesis: the sequence's own statistics, every frame counted
    own = Normaliser.fit([seq], normalise_u=False)
    thesis = np.mean((own.transform_y(paths).mean(0) - own.transform_y(truth)) ** 2)
    assert res.per_sequence["mse_thesis"][2] == pytest.approx(thesis, rel=1e-12)
    # honest: run-training statistics only (not the pooled walk+run ones)
    run = Normaliser.fit([s for s in train if s.label == "run"], normalise_u=False)
    f = slice(10, None)  # simulated frames, every channel
    honest = np.mean(
        (run.transform_y(paths).mean(0)[f] - run.transform_y(truth)[f]) ** 2
    )
    assert res.per_sequence["mse"][2] == pytest.approx(honest, rel=1e-12)
    assert res.normalisers[2]["honest"].y_mean == pytest.approx(run.y_mean)
    assert set(res.groups) == {"walk", "run"} and res.groups["run"]["n"] == 2


def test_constant_channels_leave_spread_scores() -> None:
    train, test = _split()
    assert moving_channels(train).tolist() == [True, True, False]
    res = _score(SeedMean(), "global", train, test)
    assert res.metrics["channels_excluded"] == 1.0
    seq = test[0]
    paths, truth = res.samples[seq.name]
    norm = res.normalisers[0]["honest"]
    two = score_paths(
        paths[..., :2],
        truth[..., :2],
        10,
        Normaliser(norm.y_mean[:2], norm.y_std[:2]),
        moving=np.ones(2, bool),
        levels=LEVELS,
    )
    assert res.per_sequence["coverage"][0] == pytest.approx(two.coverage)
    assert res.per_sequence["crps"][0] == pytest.approx(two.crps)
    # the constant channel would have counted as covered: coverage would move
    three = score_paths(paths, truth, 10, norm, moving=np.ones(3, bool), levels=LEVELS)
    assert three.coverage != pytest.approx(two.coverage)


def test_draws_do_not_depend_on_the_sequences_position() -> None:
    train, test = _split()
    a = _score(SeedMean(), "global", train, test)
    b = _score(SeedMean(), "global", train, SequenceBatch([test[1], test[0]]))
    assert a.per_sequence["names"] == b.per_sequence["names"][::-1]
    for k in ("mse", "crps", "nlpd"):
        assert a.per_sequence[k] == b.per_sequence[k][::-1]
    assert sequence_seed(3, "x") != sequence_seed(3, "y")
    assert sequence_seed(3, "x") == sequence_seed(3, "x")


def _with_root(seq: Sequence, names: tuple[str, ...]) -> Sequence:
    y = np.concatenate([seq.y, np.cumsum(np.ones((seq.T, 5)), 0)], axis=1)
    y_names = names
    u = root_delta_control(y, root_channels=range(6))
    return Sequence(
        y=y,
        u=u,
        name=seq.name,
        y_names=y_names,
        u_names=root_delta_names(y_names),
        label=seq.label,
    )


def test_derived_controls_use_training_statistics_and_get_an_autonomous_row() -> None:
    train, test = _split()
    names = ("root.tx", "root.ty", "root.tz", "root.rx", "root.ry", "root.rz", "a", "b")
    train = SequenceBatch(_with_root(s, names) for s in train)
    test = SequenceBatch(_with_root(s, names) for s in test)
    assert is_derived_control(test[0])
    plain = Sequence(y=test[0].y, u=test[0].u, name="x")
    assert not is_derived_control(plain)  # an exogenous input: known at test time

    echo = _score(ControlEcho(), "global", train, test)
    assert echo.metrics["oracle_control"] == 1.0
    assert echo.metrics["mse_autonomous"] != pytest.approx(echo.metrics["mse"])
    blind = _score(SeedMean(), "global", train, test)
    assert blind.metrics["oracle_control"] == 0.0
    assert blind.metrics["mse_autonomous"] == blind.metrics["mse"]

    u = np.arange(20.0)[:, None] * np.ones((1, 2))
    held = autonomous_control(u, 5)
    np.testing.assert_array_equal(held[:5], u[:5])
    np.testing.assert_allclose(held[5:], 2.5)  # mean of rows 1..4


def test_honest_normalisers_fall_back_to_the_pooled_training_set() -> None:
    train, test = _split()
    pooled = Normaliser.fit(list(train), normalise_u=False)
    for n in scoring_normalisers(train, test, "honest"):
        np.testing.assert_allclose(n.y_mean, pooled.y_mean)
    with pytest.raises(ValueError, match="unknown convention"):
        scoring_normalisers(train, test, "pooled")


def test_score_fitted_equals_what_evaluate_stores() -> None:
    train, test = _split()
    arch = SeedMean()
    res = evaluate(
        arch,
        _preset("per_sequence"),
        train,
        test,
        train_config=None,
        seed=4,
        num_paths=32,
        horizon=20,
        levels=LEVELS,
    )
    fitted = arch.fit(train, arch.Config())
    again = score_fitted(
        arch,
        fitted,
        _preset("per_sequence"),
        train,
        test,
        seed=4,
        num_paths=32,
        horizon=20,
        levels=LEVELS,
    )
    assert json.dumps(res.metrics) == json.dumps(again.metrics)  # NaN == NaN here
    assert json.dumps(res.per_sequence) == json.dumps(again.per_sequence)


class SeedElbo(SeedMean):
    """Its training ELBO and its spread depend on the fit seed."""

    name: ClassVar[str] = "seed_elbo"

    def fit(self, train, config, train_config=None, *, seed=0):  # noqa: ANN001, D102
        elbo = float(np.random.default_rng(seed).normal())
        return FittedModel(
            architecture=self.name,
            config=_Cfg(spread=1.0 + abs(elbo)),
            params={},
            elbo_trace=np.asarray([elbo]),
            n_obs=1,
        )


def test_restarts_keep_the_best_training_elbo() -> None:
    from rgp_zoo.bench.protocol import restart_seeds
    from rgp_zoo.models.base import ConfigError

    train, test = _split()
    arch = SeedElbo()
    kw = dict(train_config=None, seed=5, num_paths=16, horizon=10, levels=LEVELS)
    one = evaluate(arch, _preset("global"), train, test, **kw)
    many = evaluate(arch, _preset("global"), train, test, restarts=4, **kw)
    elbos = [float(np.random.default_rng(s).normal()) for s in restart_seeds(5, 4)]
    assert many.metrics["restart_elbos"] == pytest.approx(elbos)
    assert many.metrics["restart_chosen"] == int(np.argmax(elbos))
    assert many.metrics["elbo_per_obs"] == pytest.approx(max(elbos))
    assert one.metrics["elbo_per_obs"] == pytest.approx(elbos[0])  # start 0 = 1 start
    assert "restart_elbos" not in one.metrics
    with pytest.raises(ConfigError, match="restarts"):
        evaluate(arch, _preset("global"), train, test, restarts=0, **kw)


class InputEcho(SeedMean):
    """Forecasts channel 0 as the control of the same step: y_t = u'_t."""

    name: ClassVar[str] = "input_echo"

    def predict(self, fitted, sequence, **kw) -> Prediction:  # noqa: ANN001, D102
        pred = super().predict(fitted, sequence, **kw)
        L = kw["seed_length"]
        s = np.array(pred.samples)
        s[:, L:, 0] = np.asarray(sequence.u)[L : s.shape[1], 0]
        return Prediction(s, L, sequence.name)


def _causal_split() -> tuple[SequenceBatch, SequenceBatch]:
    """y_t = u_{t-1} exactly: a strictly causal system (as sysid records are)."""
    rng = np.random.default_rng(1)

    def make(i: int) -> Sequence:
        u = rng.normal(size=(40, 1))
        y = np.concatenate([[[0.0]], u[:-1]]) + np.zeros((40, 1))
        y = np.concatenate([y, rng.normal(size=(40, 1))], axis=1)
        return Sequence(y=y, u=u, name=f"s{i}")

    return SequenceBatch(make(i) for i in range(3)), SequenceBatch([make(9)])


def test_exogenous_inputs_are_strictly_causal_by_default() -> None:
    from rgp_zoo.bench.protocol import delay_inputs, resolved_input_delay

    train, test = _causal_split()
    arch = InputEcho()
    fitted = arch.fit(train, arch.Config())

    def mse0(delay):  # noqa: ANN001, ANN202
        preset = _preset("none")
        preset.protocol.input_delay = delay
        r = score_fitted(
            arch,
            fitted,
            preset,
            train,
            test,
            seed=0,
            num_paths=4,
            horizon=None,
            levels=LEVELS,
        )
        paths, truth = r.samples["s9"]
        return float(np.mean((paths.mean(0) - truth)[10:, 0] ** 2))

    assert mse0(None) == pytest.approx(0.0, abs=1e-24)  # u_{t-1}: exact
    assert mse0(1) == pytest.approx(0.0, abs=1e-24)
    assert mse0(0) > 0.5  # feedthrough reads u_t: wrong by a step
    assert resolved_input_delay(SimpleNamespace(input_delay=None), test[0]) == 1
    shifted = delay_inputs(test[0], 1).u
    np.testing.assert_array_equal(shifted[1:], test[0].u[:-1])
    np.testing.assert_array_equal(shifted[0], test[0].u[0])


def test_k_step_ahead_pools_segments_seeded_with_true_frames() -> None:
    train, test = _split()
    arch = SeedMean()
    fitted = arch.fit(train, arch.Config())
    r = score_fitted(
        arch,
        fitted,
        _preset("global"),
        train,
        test,
        seed=0,
        num_paths=16,
        horizon=None,
        levels=LEVELS,
        k_step=15,
    )
    # by hand for sequence 0: segments from t = 10, 25, 40, 55 (T = 60)
    seq, norm = test[0], r.normalisers[0]["honest"]
    se = n = 0.0
    for t in range(10, 60, 15):
        h = min(15, 60 - t)
        seed_mean = seq.y[t - 10 : t].mean(0)
        err = norm.transform_y(seed_mean) - norm.transform_y(seq.y[t : t + h])
        # the mean of 16 paths is the seed mean up to its sampling error
        se += np.sum(err**2) / 3  # every channel (the constant one adds 0)
        n += h
    assert r.per_sequence["kstep_mse"][0] == pytest.approx(se / n, rel=0.1)
    assert r.metrics["kstep_rmse"] == pytest.approx(
        np.mean([np.sqrt(m) for m in r.per_sequence["kstep_mse"]]), rel=1e-9
    )
    assert len(r.metrics["kstep_coverage"]) == len(LEVELS)


def test_offset_centring_removes_a_new_persons_constant_offset_only() -> None:
    from rgp_zoo.bench.protocol import seed_centred, window_mean_spread

    train, test = _split()
    L = 10
    spread = window_mean_spread(train, L)
    y = np.concatenate([np.asarray(s.y) for s in train])
    assert spread[2] == 0.0 and spread[0] > 0.5  # the constant channel never strays
    norm = Normaliser.fit(list(train), normalise_u=False)
    same = seed_centred(norm, test[0], L, spread)
    # a seed window of the same motion departs by about the training spread or
    # less: the offset moves by a small fraction of a training std
    assert np.all(np.abs(same.y_mean - norm.y_mean) < 0.5 * y.std(0) + 1e-12)
    shifted = test[0].with_arrays(np.asarray(test[0].y) + [30.0, 0.0, 12.0])
    moved = seed_centred(norm, shifted, L, spread)
    assert moved.y_mean[0] == pytest.approx(norm.y_mean[0] + 30, abs=2.0)
    assert moved.y_mean[2] == pytest.approx(norm.y_mean[2] + 12, abs=1e-9)
    full = seed_centred(norm, shifted, L)  # "seed": the window mean itself
    np.testing.assert_allclose(full.y_mean, np.asarray(shifted.y[:L]).mean(0))
    np.testing.assert_array_equal(full.y_std, norm.y_std)  # scale from training


def test_a_suite_sets_test_centring_for_presets_that_leave_it(tmp_path) -> None:  # noqa: ANN001
    from bench_helpers import DOUBLES, write_preset, write_suite

    from rgp_zoo.bench.spec import check_suite, load_suite

    pdir = tmp_path / "p"
    write_preset(pdir, "free")
    suite_path = write_suite(tmp_path, presets=("free",), datasets=("sine",), seeds=1)
    text = suite_path.read_text()
    suite_path.write_text(
        text.replace("seeds = 1", 'seeds = 1\ntest_centring = "offset"')
    )
    plan = check_suite(load_suite(suite_path), DOUBLES, preset_dirs=[pdir])
    assert plan.pair_presets["free", "sine"].protocol.test_centring == "offset"
    assert plan.overrides["free", "sine"] == {"test_centring": "offset"}


def test_the_harness_stores_what_score_fitted_computes(tmp_path) -> None:  # noqa: ANN001
    from bench_helpers import DOUBLES, write_preset, write_suite

    from rgp_zoo.bench.presets import load_preset
    from rgp_zoo.bench.runner import run_suite, task_seed
    from rgp_zoo.bench.spec import check_suite, load_suite
    from rgp_zoo.bench.store import read_results

    pdir = tmp_path / "p"
    write_preset(pdir, "g", normalisation="global")
    suite = write_suite(tmp_path, presets=("g",), datasets=("toy_control",), seeds=1)
    plan = check_suite(load_suite(suite), DOUBLES, preset_dirs=[pdir])
    run_suite(
        plan, tmp_path / "o", registries=DOUBLES, progress=False, echo=lambda s: None
    )
    ds = read_results(tmp_path / "o").sel(preset="g", dataset="toy_control", seed=0)
    preset = load_preset("g", [pdir])
    arch = DOUBLES.get_architecture("double")
    data = DOUBLES.load_dataset("toy_control")
    seed = task_seed("g", "toy_control", 0)
    train_n = normalise_batch(data.train, fit_normalisers(data.train, "global"))
    fitted = arch.fit(
        train_n, preset.build_config(arch), preset.train_config(), seed=seed
    )
    again = score_fitted(
        arch,
        fitted,
        plan.pair_presets["g", "toy_control"],
        data.train,
        data.test,
        seed=seed,
        num_paths=plan.suite.num_paths,
        horizon=plan.suite.horizon,
        levels=plan.suite.levels,
    )
    n = len(data.test)
    np.testing.assert_allclose(ds["mse_seq"].values[:n], again.per_sequence["mse"])
    np.testing.assert_allclose(ds["crps_seq"].values[:n], again.per_sequence["crps"])
    np.testing.assert_allclose(
        ds["coverage_seq"].values[:n], again.per_sequence["coverage"]
    )
    assert float(ds["oracle_control"]) == 0.0  # toy_control's input is exogenous
    assert float(ds["channels_excluded"]) == 0.0
    assert float(ds["mse_autonomous"]) == pytest.approx(float(ds["mse"]))


class Spy(SeedMean):
    """Records the sequences it is asked to forecast."""

    name: ClassVar[str] = "spy"
    seen: ClassVar[list] = []

    def predict(self, fitted, sequence, **kw) -> Prediction:  # noqa: ANN001, D102
        Spy.seen.append(sequence)
        return super().predict(fitted, sequence, **kw)


@pytest.mark.parametrize("scheme", ["per_sequence", "global"])
def test_the_model_sees_controls_in_the_units_it_was_trained_in(scheme) -> None:  # noqa: ANN001
    train, test = _causal_split()
    arch = Spy()
    preset = _preset(scheme)
    preset.protocol.normalise_u = True
    Spy.seen.clear()
    score_fitted(
        arch,
        arch.fit(train, arch.Config()),
        preset,
        train,
        test,
        seed=0,
        num_paths=4,
        horizon=None,
        levels=LEVELS,
    )
    # honest simulation: training statistics of u; thesis re-simulation (per
    # sequence only): the sequence's own, so its u is standardised exactly
    raw = np.asarray(test[0].u)
    for seen in Spy.seen:
        assert abs(float(np.mean(seen.u))) < 0.5 and 0.5 < float(np.std(seen.u)) < 2
        assert not np.allclose(seen.u, np.concatenate([raw[:1], raw[:-1]]))
    assert len(Spy.seen) == (2 if scheme == "per_sequence" else 1)
    if scheme == "per_sequence":
        assert float(np.std(Spy.seen[1].u)) == pytest.approx(1.0, abs=1e-4)
