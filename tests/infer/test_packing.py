"""The packed SVI step state: exact round trips, and the same SVI as unpacked Adam.

``fit_svi``'s step updates its small parameter arrays as one vector
(:mod:`rgp_zoo._fast.packing`). The reference below is the step written over the
parameter tree as optax would be used directly (same clip, Adam and freeze mask),
jitted like the real one, so the two can differ only in rounding: the order of the
global-norm sum and how XLA fuses each (losses 1e-12 relative; parameters after four
steps within 2e-12 measured).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from numpyro.infer import TraceMeanField_ELBO

from rgp_zoo._fast.packing import PACK_MAX_SIZE, ParamPacking
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.infer.config import TrainConfig
from rgp_zoo.infer.minibatch import batch_schedule
from rgp_zoo.infer.svi_setup import prepare_svi, svi_loss
from rgp_zoo.models.gp_narx import GPNARX, Config


def _tree(rng):
    return {
        "a": rng.normal(size=(3, 4)),
        "big": rng.normal(size=(7, 5)),
        "net$params": {"dense": {"bias": rng.normal(size=(2,)),
                                 "kernel": rng.normal(size=(4, 2))}},
        "s": np.asarray(0.5),
        "single": rng.normal(size=(6,)).astype(np.float32),
    }


def test_pack_unpack_round_trip_is_exact_and_keeps_dtypes():
    tree = _tree(np.random.default_rng(0))
    packing = ParamPacking.of(tree, max_packed_size=20)
    state = packing.pack(tree)
    # "big" (35 elements) stays apart, as does the one float32 array
    assert len(state) == 3
    assert packing.packed_size == 12 + 2 + 8 + 1
    assert state[0].dtype == jnp.float64
    back = packing.unpack(state)
    for (path, x), y in zip(jax.tree_util.tree_flatten_with_path(tree)[0],
                            jax.tree.leaves(back), strict=True):
        assert y.dtype == jnp.asarray(x).dtype, path
        np.testing.assert_array_equal(np.asarray(y), x)


def test_packing_is_a_function_of_the_shapes_only():
    a = ParamPacking.of(_tree(np.random.default_rng(0)))
    b = ParamPacking.of(_tree(np.random.default_rng(1)))
    assert a == b and hash(a) == hash(b)
    other = _tree(np.random.default_rng(0))
    other["a"] = np.zeros((3, 5))
    assert ParamPacking.of(other) != a
    assert len(a.pack(_tree(np.random.default_rng(2)))) == 2  # only float32 apart
    with pytest.raises(ValueError, match="does not match"):
        a.pack({"a": np.zeros(2)})


def test_pack_mask_repeats_each_leafs_value_over_its_elements():
    tree = _tree(np.random.default_rng(0))
    packing = ParamPacking.of(tree, max_packed_size=20)
    mask = jax.tree.map(lambda _: 1.0, tree)
    mask["a"], mask["big"] = 0.0, 0.0
    vector, *separate = packing.pack_mask(mask)
    unpacked = packing.unpack((vector, *(jnp.zeros(()) for _ in separate)))
    np.testing.assert_array_equal(unpacked["a"], np.zeros((3, 4)))
    np.testing.assert_array_equal(unpacked["net$params"]["dense"]["kernel"],
                                  np.ones((4, 2)))
    assert [float(m) for m in separate] == [0.0, 1.0]  # "big", "single"


def _reference_steps(setup, arch, cfg, train_config, keys, schedule, lr, freeze):
    """The step over the parameter tree, as optax is used directly (jitted too, so
    both sides round alike)."""
    loss_fn = svi_loss(arch, cfg, setup.n_total, TraceMeanField_ELBO())
    tx = optax.chain(optax.clip_by_global_norm(train_config.clip_norm),
                     optax.scale_by_adam())
    up = setup.unpack(setup.state)
    mask = {k: 0.0 if any(p in k for p in freeze) else 1.0 for k in up}

    @jax.jit
    def step(up, opt, k, idx):  # noqa: ANN001, ANN202
        batch = {n: v[idx] for n, v in setup.data.items()}
        loss, g = jax.value_and_grad(loss_fn)(up, k, batch, setup.transforms)
        g = {n: mask[n] * v for n, v in g.items()}
        upd, opt = tx.update(g, opt, up)
        return {n: up[n] - lr * mask[n] * upd[n] for n in up}, opt, loss

    opt, losses = tx.init(up), []
    for k, idx in zip(keys, schedule, strict=True):
        up, opt, loss = step(up, opt, k, idx)
        losses.append(float(loss))
    return losses, up


@pytest.mark.parametrize("max_packed_size", [PACK_MAX_SIZE, 0])
def test_packed_step_matches_unpacked_adam_and_freezes_exactly(max_packed_size):
    # P = 40 outputs, M = 60: q(u)'s factors (40 x 1830) stay a separate array
    rng = np.random.default_rng(0)
    N, P, M = 64, 40, 60
    X = rng.normal(size=(N, 3))
    Y = np.sin(X[:, :1]) + 0.1 * rng.normal(size=(N, P))
    cfg = Config(lag_y=1, gp=SparseGPConfig(num_inducing=M))
    arch, tc = GPNARX(), TrainConfig(batch_size=16)
    setup = prepare_svi(arch, {"X": X, "Y": Y}, cfg, tc, seed=0,
                        max_packed_size=max_packed_size)
    assert P * M * (M + 1) // 2 > PACK_MAX_SIZE
    # 6 arrays: 5 packed and the factors apart, or (0) an empty vector and all 6 apart
    assert len(setup.state) == (2 if max_packed_size else 7)
    keys = np.asarray(jax.random.split(jax.random.PRNGKey(3), 4))
    schedule = batch_schedule(N, 16, 4, seed=1)
    freeze = ("noise", "q_scale_tril")  # one packed, one separate array
    ref_losses, ref_up = _reference_steps(setup, arch, cfg, tc, keys, schedule, 0.02,
                                          freeze)
    start = setup.unpack(setup.state)
    start = {k: np.asarray(v) for k, v in start.items()}
    state, opt, losses = setup.state, setup.opt_state, []
    mask = setup.freeze_mask(freeze)
    for k, idx in zip(keys, schedule, strict=True):
        state, opt, loss = setup.step(state, opt, k, setup.data, idx, 0.02, mask,
                                      setup.transforms)
        losses.append(float(loss))
    np.testing.assert_allclose(losses, ref_losses, rtol=1e-12)
    assert losses[-1] != losses[0]
    got = setup.unpack(state)
    for name in got:
        # after four Adam steps (lr 0.02): 2e-12 at most measured (Z), from the
        # order of the global-norm sum and fusion-dependent rounding
        np.testing.assert_allclose(got[name], ref_up[name], rtol=1e-10, atol=1e-11,
                                   err_msg=name)
        moved = not np.array_equal(np.asarray(got[name]), start[name])
        assert moved != any(p in name for p in freeze), name
