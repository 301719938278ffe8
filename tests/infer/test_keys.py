"""The key pool of one loss evaluation: distinct keys, in order, and the same ELBO.

``svi_loss`` gives the model's and guide's sites their keys from one
:class:`~rgp_zoo._fast.keys.KeyPool` instead of NumPyro's split per site. The keys
must be distinct across block boundaries, a pure function of the evaluation's key,
answer every request before NumPyro's ``seed`` splits anything, and leave the
estimator as it was: the same loss as NumPyro's own ELBO on the same draws, and
particles averaged as NumPyro averages them.
"""

from __future__ import annotations

import jax
import numpy as np
import numpyro
import numpyro.distributions as dist
import pytest
from numpyro import handlers
from numpyro.infer import TraceMeanField_ELBO

from rgp_zoo._fast.keys import KeyPool, pooled_keys
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.infer.config import TrainConfig
from rgp_zoo.infer.svi_setup import prepare_svi, svi_loss
from rgp_zoo.models.gp_narx import GPNARX, Config


def _key_data(pool: KeyPool, n: int) -> np.ndarray:
    return np.stack([np.asarray(jax.random.key_data(pool.next_key())) for _ in range(n)])


def test_pool_keys_are_distinct_deterministic_and_split_in_blocks():
    key = jax.random.PRNGKey(4)
    keys = _key_data(KeyPool(key, block=4), 11)  # 3 keys per block: 4 splits
    assert len({tuple(k) for k in keys}) == 11
    np.testing.assert_array_equal(keys, _key_data(KeyPool(key, block=4), 11))
    first = np.asarray(jax.random.split(key, 4))
    np.testing.assert_array_equal(keys[:3], first[:3])  # the 4th seeds block two
    np.testing.assert_array_equal(keys[3:6], np.asarray(jax.random.split(first[3], 4))[:3])
    assert not (keys == _key_data(KeyPool(jax.random.PRNGKey(5), block=4), 11)).all()
    with pytest.raises(ValueError, match="block must be >= 2"):
        KeyPool(key, block=1)


def _guide():
    a = numpyro.sample("a", dist.Normal(0.0, 1.0).expand([3]).to_event(1))
    with numpyro.plate("p", 2):
        b = numpyro.sample("b", dist.Normal(0.0, 1.0))
    k = numpyro.prng_key()
    c = numpyro.sample("c", dist.Normal(0.0, 1.0), obs=0.5)  # observed: no key
    return a, b, k, c


def test_pooled_sites_take_the_pools_keys_in_order_and_seed_splits_nothing():
    key = jax.random.PRNGKey(0)
    pool = KeyPool(key)
    # an enclosing seed with any key: every request is answered before it
    runs = [handlers.seed(pooled_keys(_guide, KeyPool(key)), s)() for s in (1, 2)]
    a, b, k, c = runs[0]
    # a, b, prng_key (a plate without subsampling asks for none)
    expected = [pool.next_key() for _ in range(3)]
    np.testing.assert_array_equal(a, dist.Normal(0.0, 1.0).sample(expected[0], (3,)))
    np.testing.assert_array_equal(b, dist.Normal(0.0, 1.0).sample(expected[1], (2,)))
    np.testing.assert_array_equal(jax.random.key_data(k),
                                  jax.random.key_data(expected[2]))
    assert float(c) == 0.5
    for x, y in zip(runs[0][:3], runs[1][:3], strict=True):
        np.testing.assert_array_equal(x, y)


def _narx_setup(estimator: str, particles: int = 1):
    rng = np.random.default_rng(0)
    X = rng.normal(size=(40, 2))
    Y = np.sin(X[:, :1]) + 0.1 * rng.normal(size=(40, 3))
    cfg = Config(lag_y=1, gp=SparseGPConfig(num_inducing=8, estimator=estimator))
    setup = prepare_svi(GPNARX(), {"X": X, "Y": Y}, cfg,
                        TrainConfig(batch_size=None, num_particles=particles), seed=0)
    return GPNARX(), cfg, setup


def test_pooled_loss_equals_numpyros_elbo_on_the_same_draw():
    arch, cfg, setup = _narx_setup("sampled_u")
    up, key = setup.unpack(setup.state), jax.random.PRNGKey(2)
    ours = svi_loss(arch, cfg, setup.n_total, TraceMeanField_ELBO())(
        up, key, setup.data, setup.transforms)
    # NumPyro's ELBO, its guide handed the same u the pool's first key draws
    params = setup.constrain(setup.state)
    tr = handlers.trace(handlers.substitute(
        pooled_keys(arch.guide, KeyPool(key)), data=params)).get_trace(
        setup.data, config=cfg, n_total=setup.n_total)
    guide = handlers.substitute(arch.guide, data={"f/u": tr["f/u"]["value"]})
    theirs = TraceMeanField_ELBO().loss(jax.random.PRNGKey(9), params, arch.model,
                                        guide, setup.data, config=cfg,
                                        n_total=setup.n_total)
    np.testing.assert_allclose(float(ours), float(theirs), rtol=1e-13)
    other = svi_loss(arch, cfg, setup.n_total, TraceMeanField_ELBO())(
        up, jax.random.PRNGKey(3), setup.data, setup.transforms)
    assert float(other) != float(ours)  # the draw follows the key


def test_particles_average_single_particle_losses_of_split_keys():
    arch, cfg, setup = _narx_setup("sampled_u", particles=3)
    up, key = setup.unpack(setup.state), jax.random.PRNGKey(1)
    one = svi_loss(arch, cfg, setup.n_total, TraceMeanField_ELBO())
    three = svi_loss(arch, cfg, setup.n_total, TraceMeanField_ELBO(num_particles=3))
    singles = [float(one(up, k, setup.data, setup.transforms))
               for k in jax.random.split(key, 3)]
    assert len(set(singles)) == 3
    np.testing.assert_allclose(float(three(up, key, setup.data, setup.transforms)),
                               np.mean(singles), rtol=1e-13)
    terms = svi_loss(arch, cfg, setup.n_total,
                     TraceMeanField_ELBO(num_particles=3, sum_sites=False))(
        up, key, setup.data, setup.transforms)
    np.testing.assert_allclose(sum(float(v) for v in terms.values()),
                               np.mean(singles), rtol=1e-12)
