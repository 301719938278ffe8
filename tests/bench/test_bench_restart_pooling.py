"""``restart_pooling``: the forecast of a task with restarts, the best start or all.

``"ensemble"`` pools the sample paths of every start (a uniform mixture over the
fitted models); ``"best"`` (the default) forecasts with the start of best
training ELBO, as before. Checked here: the split of paths and the draw seeds of
:func:`~rgp_zoo.bench.forecasting.predict_pooled` against a real GP-NARX's own
paths, that every forecast of a task (scored, ``k``-step, calibration refits)
goes through it, that one start is today's forecast bit for bit, that bad values
are refused, and that suites without the key keep their committed hashes.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from bench_helpers import DOUBLES, REPO, write_preset, write_suite

from rgp_zoo.bench.calibration import CalibrationSettings
from rgp_zoo.bench.errors import SpecError
from rgp_zoo.bench.forecasting import fit_preset, path_shares, restart_seeds
from rgp_zoo.bench.protocol import evaluate
from rgp_zoo.bench.scoring import sequence_seed
from rgp_zoo.bench.spec import check_suite, load_suite, parse_suite
from rgp_zoo.bench.testing import Double
from rgp_zoo.bench.units import delayed_batch, honest_and_model_units
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.models.base import ConfigError

LEVELS = (0.5, 0.9)
BASE = {"name": "s", "presets": ["p"], "datasets": ["d"]}


def _toy(n_train: int = 3, T: int = 60) -> tuple[SequenceBatch, SequenceBatch]:
    rng = np.random.default_rng(0)

    def seq(name: str) -> Sequence:
        t = np.arange(T)[:, None]
        y = np.sin(0.3 * t + rng.uniform(0, 6)) + 0.1 * rng.standard_normal((T, 2))
        return Sequence(y=y, name=name)

    train = SequenceBatch([seq(f"tr{i}") for i in range(n_train)])
    return train, SequenceBatch([seq("te0"), seq("te1")])


def _double_preset(tmp_path: Path) -> Any:
    from rgp_zoo.bench.presets import load_preset

    write_preset(tmp_path, "d1", normalisation="global", steps=20)
    preset = load_preset("d1", [tmp_path])
    return dataclasses.replace(
        preset, protocol=dataclasses.replace(preset.protocol, seed_length=10)
    )


# ------------------------------------------------------------- the rule itself
def test_paths_split_evenly_and_start_zero_keeps_the_seed() -> None:
    assert path_shares(7, 3) == [3, 2, 2]
    assert path_shares(6, 3) == [2, 2, 2]
    assert path_shares(5, 1) == [5]
    assert restart_seeds(123, 1) == [123]
    seeds = restart_seeds(123, 3)
    assert seeds[0] == 123
    assert seeds[1:] == [
        sequence_seed(123, "restart/1"),
        sequence_seed(123, "restart/2"),
    ]


def test_an_unknown_pooling_or_too_few_paths_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SpecError, match=r"restart_pooling must be one of \['best', "):
        parse_suite({**BASE, "restart_pooling": "mean"})
    with pytest.raises(SpecError, match="restart_pooling must be str"):
        parse_suite({**BASE, "restart_pooling": 2})
    with pytest.raises(SpecError, match="needs num_paths >= restarts"):
        parse_suite(
            {**BASE, "restart_pooling": "ensemble", "restarts": 4, "num_paths": 3}
        )
    suite = parse_suite({**BASE, "restart_pooling": "ensemble", "restarts": 2})
    suite.check_restart_pooling()
    for bad in ({"restart_pooling": "all"}, {"restarts": 51}):  # CLI overrides
        with pytest.raises(SpecError, match="suite 's': restart_pooling"):
            dataclasses.replace(suite, **bad).check_restart_pooling()
    train, test = _toy()
    kw = dict(train_config=None, seed=1, num_paths=4, horizon=5, levels=LEVELS)
    preset = _double_preset(tmp_path)
    with pytest.raises(ConfigError, match="restart_pooling must be one of"):
        evaluate(Double(), preset, train, test, restart_pooling="Ensemble", **kw)
    with pytest.raises(ConfigError, match="num_paths = 4 and restarts = 5"):
        evaluate(
            Double(), preset, train, test, restarts=5, restart_pooling="ensemble", **kw
        )


# ------------------------------------------------------------- suite hashes
COMMITTED = sorted(p.parent for p in (REPO / "benchmarks/results").glob("*/results.nc"))


@pytest.mark.parametrize("folder", COMMITTED, ids=[f.name for f in COMMITTED])
def test_committed_suites_keep_their_hash_with_or_without_the_key(folder: Path) -> None:
    """A suite at the default ("best") hashes as before the key existed and stores
    no attribute; one that sets it (calibration_models_ensemble) stores it."""
    from rgp_zoo.bench.store import read_results

    attrs = read_results(folder).attrs
    suite = load_suite(str(attrs["suite"]))
    assert suite.hash == attrs["suite_hash"]
    best = dataclasses.replace(suite, restart_pooling="best")
    ensemble = dataclasses.replace(suite, restart_pooling="ensemble")
    assert ensemble.hash != best.hash
    assert ensemble.evaluation()["restart_pooling"] == "ensemble"
    assert "restart_pooling" not in best.evaluation()
    if suite.restart_pooling == "best":
        assert best.hash == suite.hash
        assert "restart_pooling" not in attrs
    else:
        assert ensemble.hash == suite.hash
        assert attrs["restart_pooling"] == suite.restart_pooling


def test_the_key_parses_and_enters_the_hash_only_when_not_best() -> None:
    plain = parse_suite(dict(BASE))
    best = parse_suite({**BASE, "restart_pooling": "best"})
    ens = parse_suite({**BASE, "restart_pooling": "ensemble", "restarts": 3})
    assert (plain.restart_pooling, ens.restart_pooling) == ("best", "ensemble")
    assert best.hash == plain.hash and best.evaluation() == plain.evaluation()
    assert ens.hash != parse_suite({**BASE, "restarts": 3}).hash


# ------------------------------------------------ every forecast is pooled
class Recorder(Double):
    """The double, its fits told apart by their seed, its forecasts recorded."""

    name: ClassVar[str] = "recorder"

    def __init__(self) -> None:
        self.calls: list[tuple[int, int, int]] = []

    def fit(self, train, config, train_config, *, seed=0):  # noqa: ANN001, D102
        fitted = super().fit(train, config, train_config, seed=seed)
        return dataclasses.replace(fitted, params={**fitted.params, "fit_seed": seed})

    def predict(self, fitted, sequence, *, num_paths=100, seed=0, **kw):  # noqa: ANN001, D102
        self.calls.append((fitted.params["fit_seed"], num_paths, seed))
        return super().predict(fitted, sequence, num_paths=num_paths, seed=seed, **kw)


def test_every_forecast_of_a_task_pools_all_its_starts(tmp_path: Path) -> None:
    """Scored, ``k``-step and calibration forecasts: one call per start, in pairs."""
    train, test = _toy()
    preset = _double_preset(tmp_path)
    task_seed, S = 11, 7
    kw = dict(
        seed=task_seed,
        num_paths=S,
        horizon=20,
        levels=LEVELS,
        restarts=2,
        k_step=15,
        calibration=CalibrationSettings("tail", 0.3),
    )
    tc = preset.train_config()
    arch = Recorder()
    res = evaluate(
        arch, preset, train, test, train_config=tc, restart_pooling="ensemble", **kw
    )
    elbos, chosen = res.metrics["restart_elbos"], res.metrics["restart_chosen"]
    assert len(elbos) == 2  # the ELBO columns: every start's, and the chosen one's
    assert res.metrics["elbo_per_obs"] == pytest.approx(elbos[chosen])
    fit_seeds = restart_seeds(task_seed, 2)
    calls = arch.calls
    assert len(calls) % 2 == 0 and len(calls) > 2 * len(test)
    for first, second in zip(calls[::2], calls[1::2], strict=True):
        assert first[:2] == (fit_seeds[0], 4)  # start 0: 7 // 2 + the remainder
        assert second[:2] == (fit_seeds[1], 3)
        assert [first[2], second[2]] == restart_seeds(first[2], 2)
    draws = {c[2] for c in calls[::2]}
    assert {sequence_seed(task_seed, s.name) for s in test} <= draws  # scored
    assert {sequence_seed(task_seed, f"calibration/{s.name}") for s in train} <= draws

    best = Recorder()
    evaluate(best, preset, train, test, train_config=tc, **kw)
    assert len(best.calls) == len(calls) // 2
    assert {n for _, n, _ in best.calls} == {S}
    assert [c[2] for c in best.calls] == [c[2] for c in calls[::2]]


def test_one_start_ensemble_gives_todays_records_bit_for_bit(tmp_path: Path) -> None:
    """The whole task record (k-step and calibration too) and its sample paths."""
    from rgp_zoo.bench.runner import build_payloads
    from rgp_zoo.bench.tasks import execute_task

    write_preset(tmp_path / "p", "d1", normalisation="global")
    extra = 'k_step = 10\ncalibration = "tail"'
    records = {}
    for pooling in ("best", "ensemble"):
        name = f"tiny_{pooling}"
        more = f'\nrestart_pooling = "{pooling}"' if pooling == "ensemble" else ""
        path = write_suite(tmp_path, name, seeds=1, extra=extra + more)
        plan = check_suite(load_suite(path), DOUBLES, preset_dirs=[tmp_path / "p"])
        (payload,) = build_payloads(
            plan, registries=DOUBLES, x64=True, svi_progress=False, commit=""
        )
        records[pooling] = execute_task(payload)
    (rec_b, samples_b), (rec_e, samples_e) = records["best"], records["ensemble"]
    assert rec_b["status"] == "ok" and rec_b["calibration"] is not None
    assert "kstep_mse" in rec_b["metrics"] and "restart_pooling" not in rec_b
    assert rec_e.pop("restart_pooling") == "ensemble"
    timing = ("wall_seconds", "finished_at", "task_hash", "predict_seconds")
    timing += ("fit_seconds", "compile_seconds", "calibration_seconds")
    assert rec_e["task_hash"] != rec_b["task_hash"]
    for rec in (rec_b, rec_e):
        for k in timing:
            rec.pop(k)
    assert json.dumps(rec_e, sort_keys=True) == json.dumps(rec_b, sort_keys=True)
    assert samples_e.keys() == samples_b.keys()
    for name, (paths, truth) in samples_b.items():
        np.testing.assert_array_equal(samples_e[name][0], paths)
        np.testing.assert_array_equal(samples_e[name][1], truth)


def test_a_point_forecaster_is_not_pooled(tmp_path: Path) -> None:
    from rgp_zoo.bench.testing import DoublePoint

    train, test = _toy()
    preset = _double_preset(tmp_path)
    kw = dict(train_config=preset.train_config(), seed=3, num_paths=6, horizon=8)
    one = evaluate(DoublePoint(), preset, train, test, levels=LEVELS, **kw)
    ens = evaluate(
        DoublePoint(),
        preset,
        train,
        test,
        levels=LEVELS,
        restarts=2,
        restart_pooling="ensemble",
        **kw,
    )
    assert ens.deterministic
    for name, (paths, _) in one.samples.items():
        np.testing.assert_array_equal(ens.samples[name][0], paths)  # start 0's


# --------------------------------------------- a real model, two starts
def test_two_gp_narx_starts_pool_their_own_paths(tmp_path: Path) -> None:
    """The pooled paths are each start's own, simulated with the documented seeds."""
    pytest.importorskip("numpyro")
    from rgp_zoo.bench.presets import load_preset
    from rgp_zoo.bench.protocol import score_fitted
    from rgp_zoo.data import toy
    from rgp_zoo.models import get_architecture

    write_preset(
        tmp_path,
        "narx_tiny",
        architecture="gp_narx",
        config={"lag_y": 3, "lag_u": 0},
        steps=15,
    )
    path = tmp_path / "narx_tiny.toml"
    gp = '[config.gp]\nnum_inducing = 5\nestimator = "analytic"\n[train]'
    path.write_text(path.read_text().replace("[train]", gp))
    preset = load_preset("narx_tiny", [tmp_path])
    arch = get_architecture("gp_narx")
    train, test = toy.sine(0, length=60)
    seed, S, H = 17, 5, 12
    tc = preset.train_config()
    fitted, starts, elbos, chosen, _ = fit_preset(
        arch, preset, train, train_config=tc, seed=seed, restarts=2
    )
    assert fitted is starts[chosen]
    sim = dict(seed=seed, num_paths=S, horizon=H, levels=LEVELS)
    res = score_fitted(arch, fitted, preset, train, test, ensemble=starts, **sim)
    assert res.metrics["elbo_per_obs"] == pytest.approx(elbos[chosen])

    proto = preset.protocol
    L = proto.seed_length
    _, model = honest_and_model_units(delayed_batch(train, proto), test, proto)
    for i, seq in enumerate(test):
        s = sequence_seed(seed, seq.name)
        own = [
            arch.predict(
                f,
                model[i].transform(seq),
                seed_length=L,
                horizon=H,
                num_paths=k,
                seed=d,
            ).samples
            for f, k, d in zip(
                starts, (3, 2), (s, sequence_seed(s, "restart/1")), strict=True
            )
        ]
        expected = model[i].inverse_y(np.concatenate(own, axis=0))
        paths = res.samples[seq.name][0]
        assert paths.shape == (S, L + H, 1)
        np.testing.assert_array_equal(paths, expected)
        assert not np.array_equal(own[0][:2], own[1])  # two different models
