"""The mixed multi-motion model: class as a control, transitions, stride frequency."""

from __future__ import annotations

import numpy as np
import pytest

from rgp_zoo.data import Sequence, SequenceBatch
from rgp_zoo.data.normalise import fit_normalisers
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.models import ConfigError, IncompatibleDataError, get_architecture
from rgp_zoo.models.mixed import (
    Config,
    blend_schedule,
    class_controls,
    controllability,
    stride_frequency,
    synthesise_transition,
)


def _osc(period, n, phase, label, name):
    t = np.arange(n)
    return Sequence(np.sin(2 * np.pi * t / period + phase)[:, None], name=name,
                    label=label, frame_rate=1.0)


@pytest.fixture(scope="module")
def two_speed_model():
    """Two classes that differ only in their oscillation period (20 vs 10 steps)."""
    train = SequenceBatch([
        _osc(20, 100, 0.0, "slow", "s0"), _osc(20, 100, 2.0, "slow", "s2"),
        _osc(10, 100, 0.3, "fast", "f0"), _osc(10, 100, 2.5, "fast", "f2"),
    ])
    cfg = Config(base="gp_narx", classes=("slow", "fast"),
                 base_config={"lag_y": 10, "lag_u": 1, "gp": {"num_inducing": 30}})
    tc = TrainConfig(stages=(Stage(steps=800, learning_rate=0.03),))
    return fit_model(get_architecture("mixed"), train, cfg, tc, seed=0)


@pytest.mark.slow  # known answer on the 800-step two_speed_model fit
def test_class_selects_the_dynamics(two_speed_model):
    """Seeded with the same window, the class control picks the period: each
    class's frequency lies within 0.02 cycles/step of its own (0.05 and 0.1, 0.05
    apart), nearer its own than the other's. Measured over fit seeds 0-3 under the
    test session's compile profile, before and after the inverse-factor projection
    (rounding alone moves this 800-step fit at learning rate 0.03): slow
    0.045-0.065, fast 0.099-0.105; the periodogram resolution with 8× zero padding
    is ~0.001."""
    freqs = {}
    for period, label in ((20, "slow"), (10, "fast")):
        seq = _osc(period, 120, 1.0, label, "test")
        pred = two_speed_model.predict(seq, seed_length=10, num_paths=30, seed=0)
        freqs[label] = stride_frequency(pred.mean[10:], 1.0, (0,), band=(0.02, 0.3))
        assert abs(freqs[label] - 1 / period) < 0.02, (label, freqs[label])
    assert freqs["fast"] - freqs["slow"] > 0.025, freqs


@pytest.mark.slow  # on the 800-step two_speed_model fit
def test_transition_is_controllable(two_speed_model):
    seed = _osc(20, 120, 1.0, "slow", "seed")
    pred, weights = synthesise_transition(
        two_speed_model, seed, end_class="fast", switch=40, blend=10, horizon=140,
        seed_length=10, num_paths=30,
    )
    assert pred.samples.shape == (30, 150, 1)
    assert weights[39, 0] == 1.0 and weights[60, 1] == 1.0
    f_before = stride_frequency(pred.mean[10:40], 1.0, (0,), band=(0.02, 0.3))
    f_after = stride_frequency(pred.mean[60:], 1.0, (0,), band=(0.02, 0.3))
    assert f_after > f_before
    assert controllability(f_after, 0.05, 0.1) > 0.8


@pytest.mark.slow  # on the 800-step two_speed_model fit
def test_transition_rescaling_uses_class_statistics(two_speed_model):
    seed = _osc(20, 60, 1.0, "slow", "seed")
    ref = SequenceBatch([
        Sequence(2.0 + 3.0 * seed.y, name="a", label="slow"),
        Sequence(-1.0 + 0.5 * _osc(10, 60, 0.0, "fast", "b").y, name="b", label="fast"),
    ])
    norms = fit_normalisers(ref, "per_class")
    by_class = {"slow": norms[0], "fast": norms[1]}
    raw, _ = synthesise_transition(two_speed_model, seed, end_class="fast", switch=30,
                                   blend=10, horizon=50, seed_length=10, num_paths=4)
    scaled, w = synthesise_transition(two_speed_model, seed, end_class="fast",
                                      switch=30, blend=10, horizon=50, seed_length=10,
                                      num_paths=4, normalisers=by_class)
    a, b = by_class["slow"], by_class["fast"]
    np.testing.assert_allclose(scaled.samples[:, 5], raw.samples[:, 5] * a.y_scale + a.y_mean)
    np.testing.assert_allclose(scaled.samples[:, 55], raw.samples[:, 55] * b.y_scale + b.y_mean)
    mid = 0.5 * (a.y_scale + b.y_scale), 0.5 * (a.y_mean + b.y_mean)
    np.testing.assert_allclose(scaled.samples[:, 33], raw.samples[:, 33] * mid[0] + mid[1])


def test_blend_schedule_and_stride_frequency():
    w = blend_schedule(50, ("walk", "run"), "walk", "run", switch=20, blend=5)
    np.testing.assert_allclose(w.sum(1), 1.0)
    assert w[19, 1] == 0.0 and w[24, 1] == 1.0 and 0 < w[21, 1] < 1
    t = np.arange(300) / 30.0
    y = np.stack([np.sin(2 * np.pi * 0.9 * t), np.cos(2 * np.pi * 0.9 * t)], 1)
    assert abs(stride_frequency(y, 30.0, (0, 1)) - 0.9) < 0.02
    assert controllability(1.5, 1.0, 2.0) == 0.5


def test_bad_input():
    with pytest.raises(ConfigError, match="needs >= 2 distinct classes"):
        Config(classes=("walk",))
    with pytest.raises(ConfigError, match="needs a control lag >= 1"):
        Config(base_config={"lag_y": 3, "lag_u": 0})
    with pytest.raises(ConfigError, match="unknown architecture"):
        Config(base="nope")
    with pytest.raises(IncompatibleDataError, match="has no label"):
        class_controls(Sequence(np.zeros((3, 1)), name="x"), ("walk", "run"))
    with pytest.raises(IncompatibleDataError, match="class 'jump'"):
        class_controls(Sequence(np.zeros((3, 1)), label="jump"), ("walk", "run"))
    arch = get_architecture("mixed")
    only_walk = SequenceBatch([Sequence(np.zeros((30, 1)), label="walk")])
    with pytest.raises(IncompatibleDataError, match=r"classes \['run'\] do not occur"):
        arch.check_data(only_walk, Config())


def test_per_class_normalisation_needs_labels():
    from rgp_zoo.data import DataValidationError

    batch = SequenceBatch([Sequence(np.ones((4, 1)), name="u")])
    with pytest.raises(DataValidationError, match="has no label"):
        fit_normalisers(batch, "per_class")
