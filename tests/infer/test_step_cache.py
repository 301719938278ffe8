"""fit_svi reuses its compiled step across fits of the same shapes (counted)."""

from __future__ import annotations

import jax
import jax.monitoring
import numpy as np
import pytest

from rgp_zoo.data import toy
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.infer.svi_setup import step_cache_info
from rgp_zoo.models import get_architecture
from rgp_zoo.models.gp_narx import Config

_EVENT = "/jax/core/compile/backend_compile_duration"


@pytest.fixture
def compile_count():
    count = [0]

    def listener(event, duration, **kwargs):  # noqa: ANN001, ARG001
        if event == _EVENT:
            count[0] += 1

    jax.monitoring.register_event_duration_secs_listener(listener)
    yield count
    try:
        from jax._src import monitoring

        monitoring._unregister_event_duration_listener_by_callback(listener)
    except (ImportError, AttributeError, AssertionError):  # older/newer jax
        pass


def test_second_fit_compiles_nothing(compile_count):
    arch = get_architecture("gp_narx")
    train, _ = toy.toy_control(0, n_train=1, n_test=1, length=80)
    other, _ = toy.toy_control(7, n_train=1, n_test=1, length=80)
    # M = 9 is used by no other test, so the first fit here is a cache miss
    cfg = Config(lag_y=2, lag_u=1, gp=SparseGPConfig(num_inducing=9))
    tc = TrainConfig(
        stages=(
            Stage(steps=12, learning_rate=0.02),
            Stage(steps=12, learning_rate=0.01, freeze=("noise",)),
        ),
        batch_size=16,
    )
    before = step_cache_info()
    a = fit_model(arch, train, cfg, tc, seed=0)
    first = compile_count[0]
    assert first >= 1
    b = fit_model(arch, train, cfg, tc, seed=1)  # another seed
    c = fit_model(arch, other, cfg, tc, seed=2)  # other data values, same shapes
    assert compile_count[0] == first, "a repeat fit of the same shapes recompiled"
    after = step_cache_info()
    assert after["hits"] >= before["hits"] + 2
    assert not np.array_equal(a.elbo_trace, b.elbo_trace)
    assert np.all(np.isfinite(c.elbo_trace))
    # a new batch size is a new shape: it compiles (once)
    fit_model(arch, train, cfg, TrainConfig(stages=tc.stages, batch_size=8), seed=0)
    assert compile_count[0] > first


def test_cached_step_gives_the_same_trace_as_a_fresh_one():
    from rgp_zoo.infer.svi_setup import clear_step_cache

    arch = get_architecture("gp_narx")
    train, _ = toy.toy_control(1, n_train=1, n_test=1, length=60)
    cfg = Config(lag_y=2, lag_u=1, gp=SparseGPConfig(num_inducing=6))
    tc = TrainConfig(stages=(Stage(steps=10, learning_rate=0.02),), batch_size=16)
    warm = fit_model(arch, train, cfg, tc, seed=4)
    again = fit_model(arch, train, cfg, tc, seed=4)  # cache hit
    clear_step_cache()
    cold = fit_model(arch, train, cfg, tc, seed=4)
    np.testing.assert_array_equal(warm.elbo_trace, again.elbo_trace)
    np.testing.assert_array_equal(warm.elbo_trace, cold.elbo_trace)
