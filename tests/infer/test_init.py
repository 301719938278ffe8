"""prepare_svi's jitted initialisation equals NumPyro's eager SVI.init."""

from __future__ import annotations

import jax
import numpy as np
import optax
import pytest
from numpyro.infer import SVI, TraceMeanField_ELBO
from numpyro.optim import optax_to_numpyro

from rgp_zoo.data import toy
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.infer.minibatch import minibatch
from rgp_zoo.infer.svi_setup import clear_step_cache, prepare_svi
from rgp_zoo.models import get_architecture

TRAIN = TrainConfig(stages=(Stage(steps=1, learning_rate=1e-3),), batch_size=8)


@pytest.mark.parametrize("name", ["gp_narx", "gp_narx_skeleton", "latent_rgp", "gp_ssm"])
def test_jitted_init_equals_the_eager_init(name):
    arch = get_architecture(name)
    train, _ = toy.toy_control(0, n_train=2, n_test=1, length=60)
    cfg = arch.tiny_config(train)
    data = arch.training_data(train, cfg)
    clear_step_cache()
    setup = prepare_svi(arch, data, cfg, TRAIN, seed=3)
    got = setup.unpack(setup.state)
    # the reference: NumPyro's own (eager) initialisation, as prepare_svi calls it
    svi = SVI(arch.model, arch.guide, optax_to_numpyro(optax.identity()),
              TraceMeanField_ELBO(), config=cfg, n_total=setup.n_total)
    batch = minibatch(setup.data, np.arange(setup.batch_size), setup.batch_axes)
    init = {k: jax.numpy.asarray(v) for k, v in arch.init_params(data, cfg, 3).items()}
    _, key = jax.random.split(jax.random.PRNGKey(3))
    want = svi.optim.get_params(svi.init(key, batch, init_params=init or None).optim_state)
    flat_got = dict(jax.tree_util.tree_flatten_with_path(got)[0])
    flat_want = dict(jax.tree_util.tree_flatten_with_path(want)[0])
    assert flat_got.keys() == flat_want.keys()
    for k, v in flat_want.items():
        # to rounding: XLA may evaluate an inverse transform of a constant at
        # compile time (1 ulp seen on the skeleton's q_scale)
        np.testing.assert_allclose(flat_got[k], v, rtol=1e-15, atol=0, err_msg=str(k))
    assert set(setup.transforms) == set(svi.constrain_fn.args[0])
    # a second set-up of the same shapes reuses the jitted initialisation
    again = prepare_svi(arch, data, cfg, TRAIN, seed=3)
    for a, b in zip(jax.tree.leaves(again.unpack(again.state)), jax.tree.leaves(got),
                    strict=True):
        np.testing.assert_array_equal(a, b)
