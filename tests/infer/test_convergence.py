"""The convergence rule: a stage ends once its smoothed ELBO plateaus; a fit whose
ELBO never plateaus is the fixed-budget fit, step for step."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rgp_zoo.bench.presets import Budget, load_preset
from rgp_zoo.data import toy
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import ConfigError, Convergence, Stage, TrainConfig
from rgp_zoo.models import get_architecture
from rgp_zoo.models.gp_narx import Config

# two stages: a fast one that plateaus on this small problem, and a second one
STAGES = (Stage(steps=600, learning_rate=0.05), Stage(steps=100, learning_rate=0.01))


@pytest.fixture(scope="module")
def problem():
    arch = get_architecture("gp_narx")
    train, _ = toy.sine(seed=0)
    cfg = Config(lag_y=4, gp=SparseGPConfig(num_inducing=6))
    return arch, train, cfg


def test_the_rule_on_a_trace() -> None:
    rule = Convergence(window=100, min_gain=1e-3)
    rising = list(np.arange(400) * 0.01)
    assert not rule.plateaued(rising[:150])  # fewer than 2 windows: never
    assert not rule.plateaued(rising)
    assert rule.plateaued(rising[:200] + [2.0] * 200)
    assert not Convergence(window=100, min_gain=1e-3, min_steps=500).plateaued(
        rising[:200] + [2.0] * 200
    )


@pytest.mark.parametrize("bad", [{"window": 0}, {"min_gain": 0.0},
                                 {"min_gain": float("nan")}, {"min_steps": -1}])
def test_bad_rules_are_refused(bad: dict) -> None:
    with pytest.raises(ConfigError):
        Convergence(**bad)
    with pytest.raises((ConfigError, TypeError)):
        TrainConfig(convergence={"windw": 3})


def test_a_plateau_ends_the_stage_and_the_next_one_runs(problem) -> None:
    arch, train, cfg = problem
    fixed = fit_model(arch, train, cfg, TrainConfig(stages=STAGES), seed=0)
    rule = Convergence(window=50, min_gain=1e-3)
    early = fit_model(arch, train, cfg, TrainConfig(stages=STAGES, convergence=rule), seed=0)
    assert fixed.steps_run == (600, 100)
    first, second = early.steps_run
    assert first < 600 and first % 50 == 0 and second == 100  # stage 2 runs whole
    assert early.elbo_trace.size == first + second
    # up to the cut the two fits are the same steps (same keys, same rates)
    np.testing.assert_array_equal(early.elbo_trace[:first], fixed.elbo_trace[:first])
    # it stopped at the first check where the last window gained under min_gain
    tr = fixed.elbo_trace

    def gain(n: int) -> float:
        return float(np.mean(tr[n - 50:n]) - np.mean(tr[n - 100:n - 50]))

    assert gain(first) < 1e-3
    assert all(gain(n) >= 1e-3 for n in range(100, first, 50))


def test_a_rule_that_never_fires_is_the_fixed_schedule(problem) -> None:
    arch, train, cfg = problem
    short = (Stage(steps=120, learning_rate=0.05),)
    fixed = fit_model(arch, train, cfg, TrainConfig(stages=short), seed=3)
    never = fit_model(arch, train, cfg, TrainConfig(
        stages=short, convergence=Convergence(window=50, min_gain=1e-3,
                                              min_steps=10_000)), seed=3)
    np.testing.assert_array_equal(never.elbo_trace, fixed.elbo_trace)
    for k in fixed.params:
        np.testing.assert_array_equal(never.params[k], fixed.params[k])


def test_hashes_change_only_when_a_rule_is_set() -> None:
    preset = load_preset("narx_toy")
    arch = get_architecture(preset.architecture)
    plain = preset.config_hash(arch)
    assert preset.config_hash(arch, Budget()) == plain
    ruled = Budget(convergence={"window": 100, "min_gain": 1e-3})
    assert preset.config_hash(arch, ruled) != plain
    assert "convergence" not in Budget().identity()
    assert ruled.apply(preset.train).convergence == Convergence(window=100,
                                                                min_gain=1e-3)
    assert dataclasses.replace(preset.train).convergence is None


def test_a_suite_sets_one_rule_for_every_preset(tmp_path) -> None:  # noqa: ANN001
    from rgp_zoo.bench.errors import SpecError
    from rgp_zoo.bench.spec import load_suite

    def suite(train: str) -> object:
        p = tmp_path / "conv.toml"
        p.write_text('name = "conv"\npresets = ["narx_toy"]\ndatasets = ["sine"]\n'
                     + train)
        return load_suite(p)

    plain = suite("")
    ruled = suite("[train]\nconvergence = { window = 100, min_gain = 0.001 }\n")
    assert ruled.hash != plain.hash
    assert "convergence" not in plain.evaluation()["budget"]
    assert ruled.budget.convergence == {"window": 100, "min_gain": 0.001}
    with pytest.raises(SpecError, match="convergence"):
        suite("[train]\nconvergence = { window = 0 }\n")
    with pytest.raises(SpecError, match="convergence"):
        suite("[train]\nconvergence = { windows = 10 }\n")
