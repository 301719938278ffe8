"""The contract every registered architecture meets (STYLE §4).

Registering an architecture in ``rgp_zoo/models/__init__.py`` buys these tests.
"""

from __future__ import annotations

from dataclasses import replace

import jax
import numpy as np
import pytest
from numpyro import handlers

from rgp_zoo.data import Sequence, SequenceBatch, toy
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.infer.minibatch import minibatch, n_units
from rgp_zoo.models import (
    IncompatibleDataError,
    SVIArchitecture,
    UnknownArchitectureError,
    get_architecture,
    list_architectures,
)

NAMES = list_architectures()
TINY_TRAIN = TrainConfig(stages=(Stage(steps=8, learning_rate=0.01),), batch_size=32)


def _data(arch):
    """Toy control data; sequences labelled "a"/"b" for class-aware architectures."""
    train, test = toy.toy_control(0, n_train=2, n_test=1, length=60)
    label = lambda b: SequenceBatch(  # noqa: E731
        replace(s, label="ab"[i % 2]) for i, s in enumerate(b))
    return label(train), label(test)


@pytest.mark.parametrize("name", NAMES)
def test_model_and_guide_traces(name):
    outer = get_architecture(name)
    train, _ = _data(outer)
    problem = outer.svi_problem(train, outer.tiny_config(train))
    if problem is None:
        pytest.skip(f"{name} has no NumPyro model (closed form or not trained by SVI)")
    arch, train, cfg = problem  # a wrapper (mixed): its base on the data it prepares
    assert isinstance(arch, SVIArchitecture)
    full = arch.training_data(train, cfg)  # ≤ 16 units along each entry's batch axis
    axes = {k: arch.batch_axis(k) for k in full}
    data = minibatch(full, np.arange(min(16, n_units(full, axes))), axes)
    kw = {"config": cfg, "n_total": 16}
    guide_tr = handlers.trace(handlers.seed(arch.guide, 0)).get_trace(data, **kw)
    model_tr = handlers.trace(
        handlers.replay(handlers.seed(arch.model, 1), guide_tr)
    ).get_trace(data, **kw)
    latents = {k: s for k, s in model_tr.items()
               if s["type"] == "sample" and not s["is_observed"]}
    assert latents, "a model with no latent site"
    for site, s in latents.items():
        assert site in guide_tr, f"guide does not cover latent site {site!r}"
        assert guide_tr[site]["value"].shape == s["value"].shape, site
    for tr in (model_tr, guide_tr):
        for site, s in tr.items():
            if s["type"] in ("sample", "param"):
                # a param may be a pytree (flax_module's ``name$params``)
                for leaf in jax.tree.leaves(s["value"]):
                    assert np.all(np.isfinite(np.asarray(leaf))), site


@pytest.mark.parametrize("name", NAMES)
def test_fit_predict_shapes_and_determinism(name):
    arch = get_architecture(name)
    train, test = _data(arch)
    cfg = arch.tiny_config(train)
    a = fit_model(arch, train, cfg, TINY_TRAIN, seed=0)
    b = fit_model(arch, train, cfg, TINY_TRAIN, seed=0)
    assert np.all(np.isfinite(a.elbo_trace))
    np.testing.assert_array_equal(a.elbo_trace, b.elbo_trace)
    seq = test[0]
    pa = a.predict(seq, seed_length=10, horizon=20, num_paths=4, seed=1)
    pb = b.predict(seq, seed_length=10, horizon=20, num_paths=4, seed=1)
    S = 1 if pa.deterministic else 4
    assert pa.samples.shape == (S, 30, seq.D_y)
    assert np.all(np.isfinite(pa.samples))
    np.testing.assert_array_equal(pa.samples, pb.samples)
    np.testing.assert_array_equal(pa.samples[:, :10], np.broadcast_to(seq.y[:10], (S, 10, seq.D_y)))


@pytest.mark.parametrize("name", NAMES)
def test_needs_control_is_enforced(name):
    """A config that reads controls (``uses_control``: ``needs_control``, a control
    lag, ``use_control``) is refused on data without them, one that does not is
    accepted there; an architecture that needs labels refuses unlabelled data."""
    arch = get_architecture(name)
    train, _ = _data(arch)
    cfg = arch.tiny_config(train)
    arch.check_data(train, cfg)
    bare = SequenceBatch(
        Sequence(s.y, name=s.name, y_names=s.y_names, label=s.label) for s in train
    )
    if arch.uses_control(cfg):
        with pytest.raises(IncompatibleDataError, match="control"):
            arch.check_data(bare, cfg)
    else:
        arch.check_data(bare, cfg)
    unlabelled = SequenceBatch(replace(s, label=None) for s in train)
    if arch.needs_label:
        with pytest.raises(IncompatibleDataError, match="label"):
            arch.check_data(unlabelled, cfg)
    else:
        arch.check_data(unlabelled, cfg)


def test_uses_control_reads_the_config_convention():
    arch = get_architecture("gp_narx")
    train, _ = _data(arch)
    assert arch.uses_control(arch.tiny_config(train))
    assert not arch.uses_control(arch.tiny_config(toy.sine(0)[0]))
    assert not get_architecture("linear_ar").uses_control(
        get_architecture("linear_ar").default_config(lag_u=None))
    assert get_architecture("linear_ar").uses_control(
        get_architecture("linear_ar").default_config(lag_u=1))


def test_unknown_architecture_lists_valid_names():
    with pytest.raises(UnknownArchitectureError, match=r"unknown architecture 'gp_narks'.*gp_narx"):
        get_architecture("gp_narks")


def test_jax_is_float64_in_tests():
    assert jax.numpy.zeros(1).dtype == np.float64
