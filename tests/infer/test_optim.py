"""The optimiser, schedule and freeze rule every trainer shares (rgp_zoo.infer.optim),
and the trainer of an architecture's own loss (rgp_zoo.infer.loss) applying them."""

from __future__ import annotations

import numpy as np
import pytest

from rgp_zoo.data import toy
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.infer.optim import adam, frozen, learning_rates, lr_schedule
from rgp_zoo.models import get_architecture


def test_learning_rates_follow_the_stages():
    tc = TrainConfig(stages=(Stage(steps=3, learning_rate=0.1),
                             Stage(steps=2, learning_rate=0.01, freeze=("noise",))))
    assert learning_rates(tc) == [0.1, 0.1, 0.1, 0.01, 0.01]
    # the optax schedule of the same rates (the loss trainer's, inside its chain)
    schedule = lr_schedule(tc)
    assert [float(schedule(i)) for i in range(5)] == learning_rates(tc)


def test_adam_with_a_schedule_steps_by_minus_the_rate():
    import jax.numpy as jnp

    tc = TrainConfig(stages=(Stage(steps=1, learning_rate=0.1),
                             Stage(steps=1, learning_rate=0.01)))
    tx = adam(tc, lr_schedule(tc))
    g = {"a": jnp.asarray([3.0, -4.0])}
    state = tx.init(g)
    for lr in learning_rates(tc):
        # Adam's direction is sign(g) while the gradient is constant
        updates, state = tx.update(g, state)
        np.testing.assert_allclose(updates["a"], [-lr, lr], rtol=1e-6)


def test_adam_clips_only_when_asked():
    import jax.numpy as jnp

    g = jnp.asarray([300.0, 400.0])  # norm 500
    for clip, seen in ((None, g), (5.0, g * 5.0 / 500.0)):
        tx = adam(TrainConfig(clip_norm=clip))
        updates, state = tx.update({"a": g}, tx.init({"a": g}))
        # Adam's first moment holds the (clipped) gradient; the first direction is
        # sign(g) whatever its scale: the learning rate is the trainer's
        np.testing.assert_allclose(state[-1].mu["a"], 0.1 * seen, rtol=1e-6)
        np.testing.assert_allclose(updates["a"], [1.0, 1.0], rtol=1e-6)


@pytest.mark.parametrize(
    ("name", "patterns", "held"),
    [
        ("noise", ("noise",), True),
        ("f/kernel/lengthscale", ("kernel",), True),
        ("head/kernel", ("cell", "head"), True),
        ("cell/ir/kernel", ("head",), False),
        ("noise", (), False),
    ],
)
def test_frozen_matches_substrings(name, patterns, held):
    assert frozen(name, patterns) is held


def test_a_frozen_stage_holds_the_gru_head_fixed():
    # stage 2 freezes the head: its parameters stay as stage 1 left them, which a
    # fit whose stage 2 freezes everything gives (the same seed draws the same
    # minibatches; the same stages' rates give the same compiled step: a fit of
    # stage 1 alone holds its rate as a constant, which may round differently)
    gru = get_architecture("gru")
    train, _ = toy.sine(0)
    cfg = gru.Config(hidden_size=4, subsequence_length=12, burn_in=2)
    first = Stage(steps=15, learning_rate=0.01)
    one = fit_model(gru, train, cfg, TrainConfig(
        stages=(first, Stage(steps=10, learning_rate=0.01, freeze=("cell", "head"))),
        batch_size=4), seed=1)
    two = fit_model(gru, train, cfg, TrainConfig(
        stages=(first, Stage(steps=10, learning_rate=0.01, freeze=("head",))),
        batch_size=4), seed=1)
    for name in one.params:
        if name.startswith("head"):
            np.testing.assert_array_equal(two.params[name], one.params[name])
        else:
            assert not np.array_equal(two.params[name], one.params[name]), name
    trace1, trace2 = one.extras["train_loglik_trace"], two.extras["train_loglik_trace"]
    np.testing.assert_array_equal(trace2[:15], trace1[:15])
    assert not np.array_equal(trace2[15:], trace1[15:])
    assert trace2.shape == (25,) and one.elbo_trace.size == 0

