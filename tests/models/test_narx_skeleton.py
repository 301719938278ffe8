"""Skeleton GP-NARX (thesis V1–V3): joints, cascade, reduction to GP-NARX, bad input."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest
from jitted import elbo_loss
from numpyro.infer import TraceMeanField_ELBO

from rgp_zoo.data import toy
from rgp_zoo.data.mocap.hierarchy import CMU_HIERARCHY
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.gp.posterior import layer_posterior
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.models import ConfigError, IncompatibleDataError, get_architecture
from rgp_zoo.models.config_io import config_from_dict, config_to_dict
from rgp_zoo.models.narx_skeleton import (
    DEFAULT_GP,
    Config,
    joint_structure,
)

ARCH = get_architecture("gp_narx_skeleton")
NARX = get_architecture("gp_narx")
TINY_GP = dataclasses.replace(DEFAULT_GP, num_inducing=5)
SHORT = TrainConfig(stages=(Stage(steps=5, learning_rate=0.01),))


def _cfg(coupling: str, **kw) -> Config:
    lag_u = 0 if coupling == "independent" else kw.pop("lag_u", 3)
    kw.setdefault("hierarchy", "chain")
    kw.setdefault("gp", TINY_GP)
    return Config(lag_y=2, lag_u=lag_u, coupling=coupling, **kw)


@pytest.fixture(scope="module")
def toy_data():
    """Two channels x1 -> x2 (a chain) driven by one control."""
    return toy.toy_control(0, n_train=2, n_test=1, length=60)


# ----------------------------------------------------------------------------------
# joint structure
# ----------------------------------------------------------------------------------
def test_channels_group_into_joints_parented_through_dofless_bones():
    names = [
        "root.tx",
        "root.ry",
        "lfemur.rx",
        "lfemur.rz",
        "ltibia.rx",
        "lowerback.rx",
        "lclavicle.ry",
        "lhumerus.rx",
        "lwrist.ry",
        "lthumb.rx",
        "lfingers.rx",
    ]
    st = joint_structure(names, "cmu")
    assert st.names[0] == "root"
    parent = {j: st.parent_name(j) for j in st.names}
    # lhipjoint and the hand-less / radius-less chain are skipped to the nearest
    # ancestor that has channels in the data
    assert parent == {
        "root": None,
        "lfemur": "root",
        "ltibia": "lfemur",
        "lowerback": "root",
        "lclavicle": "lowerback",
        "lhumerus": "lclavicle",
        "lwrist": "lhumerus",
        "lthumb": "lwrist",
        "lfingers": "lwrist",
    }
    assert st.channels[st.names.index("lfemur")] == (2, 3)


def test_order_is_topological_whatever_the_channel_order():
    names = ["ltibia.rx", "lfemur.rx", "root.tx", "lfemur.ry"]
    st = joint_structure(names, "cmu")
    assert st.names == ("root", "lfemur", "ltibia")
    assert st.channels == ((2,), (1, 3), (0,))
    assert st.parents == (-1, 0, 1)


def test_plain_channels_are_joints_of_their_own():
    assert joint_structure(["a", "b", "c"], "chain").parents == (-1, 0, 1)
    assert joint_structure(["a", "b", "c"], "flat").parents == (-1, -1, -1)
    st = joint_structure(["a", "b", "c"], (("c", "a"), ("b", "c")))
    assert st.names == ("a", "c", "b") and st.parents == (-1, 0, 1)


def test_unknown_bone_for_the_cmu_table():
    with pytest.raises(
        IncompatibleDataError, match=r"\['x1', 'x2'\].*hierarchy='chain'"
    ):
        joint_structure(["x1", "x2"], "cmu")


@pytest.mark.data
def test_cmu_walk_channels_are_the_29_skeleton_joints(shared_data):
    from rgp_zoo.data.mocap.cmu import cmu_skeleton
    from rgp_zoo.data.registry import load_dataset

    ds = load_dataset("cmu_walk", data_dir=shared_data)
    skel = ds.skeleton
    st = joint_structure(ds.train[0].y_names, "cmu")
    assert ds.train.D_y == 62 and st.n_joints == 29
    assert st.names == skel.depth_first_bones
    layout = skel.channel_layout()
    for joint, chans in zip(st.names, st.channels, strict=True):
        assert [layout[c][0] for c in chans] == [joint] * len(skel.dof(joint))
    # parents: nearest ancestor with dofs in the real ASF tree
    for joint in st.names[1:]:
        node = skel.parents[joint]
        while not skel.dof(node):
            node = skel.parents[node]
        assert st.parent_name(joint) == node
    # the built-in table is the ASF hierarchy of every CMU subject in the data
    for subject in (35, 64, 118):
        assert cmu_skeleton(shared_data, subject).parents == dict(CMU_HIERARCHY)


# ----------------------------------------------------------------------------------
# configuration
# ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"coupling": "parents"}, "unknown coupling 'parents'"),
        ({"lag_y": 0}, "lag_y >= 1"),
        ({"lag_u": -1}, "lag_u must be >= 0"),
        (
            {"coupling": "independent", "lag_u": 20},
            "takes no control input; set lag_u=0",
        ),
        ({"coupling": "parent", "lag_u": 0}, "needs lag_u >= 1"),
        ({"init_noise": 0.0}, "init_noise must be a positive"),
        ({"min_noise": -1.0}, "min_noise must be >= 0"),
        ({"hierarchy": "skeleton"}, "unknown hierarchy 'skeleton'"),
        ({"hierarchy": 3}, "hierarchy must be a name"),
        ({"hierarchy": (("a",),)}, "entry 0 must be a \\(bone, parent\\) pair"),
        ({"hierarchy": (("a", ""),)}, "non-empty strings"),
        ({"hierarchy": (("a", "a"),)}, "'a' is its own parent"),
        ({"hierarchy": (("a", "b"), ("a", "c"))}, "'a' has two parents"),
        (
            {"hierarchy": (("a", "b"), ("b", "c"), ("c", "a"))},
            "cycle: a -> b -> c -> a",
        ),
        ({"gp": {"num_inducing": 0}}, "num_inducing must be >= 1"),
    ],
)
def test_bad_config(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Config(**kwargs)


def test_config_round_trips_through_json():
    cfg = Config(
        lag_y=3, lag_u=2, coupling="parent", hierarchy=[["b", "a"], ["c", "b"]]
    )
    assert cfg.hierarchy == (("b", "a"), ("c", "b"))
    back = config_from_dict(Config, config_to_dict(cfg))
    assert back == cfg and hash(back) == hash(cfg)


def test_coupling_needs_controls():
    train, _ = toy.sine(0)
    with pytest.raises(IncompatibleDataError, match="needs a control input"):
        ARCH.check_data(
            train, Config(lag_y=2, lag_u=2, coupling="parent", hierarchy="flat")
        )


# ----------------------------------------------------------------------------------
# equivalence with GP-NARX
# ----------------------------------------------------------------------------------
def _one_joint_data():
    rng = np.random.default_rng(1)
    train, _ = toy.toy_control(2, n_train=2, n_test=1, length=50)
    seqs = [
        Sequence(
            s.y + 0.01 * rng.standard_normal(s.y.shape),
            s.u,
            name=s.name,
            y_names=("arm.rx", "arm.ry"),
        )
        for s in train
    ]
    return SequenceBatch(seqs)


@pytest.mark.parametrize("estimator", ["analytic", "sampled_u"])
@pytest.mark.parametrize("coupling", ["independent", "parent"])
def test_single_joint_reduces_to_gp_narx(coupling, estimator):
    """One joint (two channels), a root: the same windows, params and ELBO."""
    train = _one_joint_data()
    gp = SparseGPConfig(num_inducing=6, estimator=estimator, q_family="mean_field")
    lag_u = 0 if coupling == "independent" else 3
    cfg = Config(lag_y=2, lag_u=lag_u, coupling=coupling, hierarchy="flat", gp=gp)
    ncfg = NARX.Config(lag_y=2, lag_u=lag_u, gp=gp)
    data = ARCH.training_data(train, cfg)
    ndata = NARX.training_data(train, ncfg)
    X, Y = ARCH.joint_windows(data, 0)
    np.testing.assert_array_equal(X, ndata["X"])
    np.testing.assert_array_equal(Y, ndata["Y"])
    fitted = fit_model(NARX, train, ncfg, SHORT, seed=0)  # non-trivial params
    params = {k: np.asarray(v) for k, v in fitted.params.items()}
    st = ARCH.structure(train[0].y_names, cfg)
    mine = ARCH.stack_joint_params({"arm": params}, st, cfg, train[0].D_u)
    n = ndata["Y"].shape[0]
    elbo = TraceMeanField_ELBO()
    key = jax.random.PRNGKey(3)
    ref = elbo_loss(elbo, key, params, NARX.model, NARX.guide, ndata, config=ncfg,
                    n_total=n)
    got = elbo_loss(elbo, key, mine, ARCH.model, ARCH.guide, data, config=cfg,
                    n_total=n)
    np.testing.assert_allclose(float(got), float(ref), rtol=1e-12)
    # and init_params is GP-NARX's, stacked
    init, ninit = ARCH.init_params(data, cfg, 4), NARX.init_params(ndata, ncfg, 4)
    assert set(init) == {f"joints/0/{k}" for k in ninit}
    for k, v in ninit.items():
        np.testing.assert_array_equal(init[f"joints/0/{k}"], v[None])


def test_elbo_is_the_sum_of_per_joint_gp_narx_elbos(toy_data):
    train, _ = toy_data
    cfg = _cfg("parent_and_root")
    fitted = fit_model(ARCH, train, cfg, SHORT, seed=0)
    data = ARCH.training_data(train, cfg)
    n = ARCH.joint_windows(data, 0)[0].shape[0]
    elbo = TraceMeanField_ELBO()
    key = jax.random.PRNGKey(0)
    total = elbo_loss(
        elbo, key, fitted.params, ARCH.model, ARCH.guide, data, config=cfg, n_total=n
    )
    ncfg = NARX.Config(lag_y=2, lag_u=3, gp=cfg.gp)
    st = ARCH.structure(train[0].y_names, cfg)
    joints = ARCH.joint_params(fitted.params, st, cfg, train[0].D_u)
    parts = 0.0
    for j, joint in enumerate(("x1", "x2")):
        params = joints[joint]
        X, Y = ARCH.joint_windows(data, j)
        batch = {"X": X, "Y": Y}
        parts += float(
            elbo_loss(
                elbo, key, params, NARX.model, NARX.guide, batch, config=ncfg,
                n_total=n
            )
        )
    np.testing.assert_allclose(float(total), parts, rtol=1e-12)  # analytic: exact


@pytest.mark.parametrize("stacks", [1, 3])
@pytest.mark.parametrize("estimator", ["analytic", "sampled_u"])
def test_joints_of_mixed_sizes_train_without_warnings_and_sum_their_elbos(
    estimator, stacks
):
    """Joints of 2, 1 and 2 dofs, in one padded stack or in two (b alone): the
    skeleton ELBO is the per-joint GP-NARX sum, and model and guide declare their
    sites in one order (no mean-field warning)."""
    import warnings

    rng = np.random.default_rng(0)
    names = ("a.x", "a.y", "b.x", "c.x", "c.y")
    t = np.arange(40)[:, None] * 0.3
    train = SequenceBatch([
        Sequence(np.sin(t + rng.normal(size=5)), None, name=f"s{i}", y_names=names)
        for i in range(2)
    ])
    gp = SparseGPConfig(num_inducing=5, q_family="mean_field", estimator=estimator)
    cfg = Config(lag_y=2, lag_u=0, coupling="independent", hierarchy="chain", gp=gp,
                 stacks=stacks)
    st = ARCH.structure(names, cfg)
    assert ARCH.stacks(st, cfg, 0) == (((0, 1, 2),) if stacks == 1
                                       else ((0, 2), (1,)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fitted = fit_model(ARCH, train, cfg, SHORT, seed=0)
    data = ARCH.training_data(train, cfg)
    n = ARCH.joint_windows(data, 0)[0].shape[0]
    key = jax.random.PRNGKey(0)
    elbo = TraceMeanField_ELBO()
    total = elbo_loss(elbo, key, fitted.params, ARCH.model, ARCH.guide, data,
                      config=cfg, n_total=n)
    ncfg = NARX.Config(lag_y=2, lag_u=0, gp=gp)
    joints = ARCH.joint_params(fitted.params, ARCH.structure(names, cfg), cfg, 0)
    parts = 0.0
    for j, joint in enumerate(("a", "b", "c")):
        params = joints[joint]
        X, Y = ARCH.joint_windows(data, j)
        batch = {"X": X, "Y": Y}
        parts += float(elbo_loss(elbo, key, params, NARX.model, NARX.guide, batch,
                                 config=ncfg, n_total=n))
    if estimator == "analytic":
        np.testing.assert_allclose(float(total), parts, rtol=1e-12)
    else:  # one u draw for the stack: the keys differ from separate models'
        assert np.isfinite(float(total))


# ----------------------------------------------------------------------------------
# prediction: the cascade
# ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fitted_v1_v2(toy_data):
    train, _ = toy_data
    return {
        c: fit_model(ARCH, train, _cfg(c), SHORT, seed=0) for c in ("independent", "parent")
    }


def _joint_views(fitted, d_u: int = 1):
    """The fit's per-joint GP-NARX params (toy_data: one control)."""
    st = ARCH.structure(tuple(fitted.extras["y_names"]), fitted.config)
    d_u = d_u if fitted.config.uses_control else 0
    return st, d_u, ARCH.joint_params(fitted.params, st, fitted.config, d_u)


def _with_joints(fitted, joints, st, d_u):
    params = ARCH.stack_joint_params(joints, st, fitted.config, d_u)
    return dataclasses.replace(fitted, params=params)


def _perturbed(fitted, joint: str):
    st, d_u, joints = _joint_views(fitted)
    joints[joint]["f/q_loc"] = joints[joint]["f/q_loc"] + 1.0
    return _with_joints(fitted, joints, st, d_u)


@pytest.mark.parametrize("coupling", ["independent", "parent"])
def test_children_are_rolled_out_from_predicted_parents(
    fitted_v1_v2, toy_data, coupling
):
    """Changing x1's GP changes x2's forecast under V2 (even at the first step,
    whose parent value is the one just predicted), and never under V1."""
    seq = toy_data[1][0]
    fitted = fitted_v1_v2[coupling]
    kw = {"seed_length": 10, "num_paths": 3, "seed": 5}
    for horizon in (1, 15):
        base = fitted.predict(seq, horizon=horizon, **kw).samples[:, 10:]
        moved = (
            _perturbed(fitted, "x1").predict(seq, horizon=horizon, **kw).samples[:, 10:]
        )
        assert not np.allclose(base[..., 0], moved[..., 0])  # the parent itself
        if coupling == "parent":
            assert not np.allclose(base[..., 1], moved[..., 1])
        else:
            np.testing.assert_array_equal(base[..., 1], moved[..., 1])
        # and a child never drives its parent
        child = _perturbed(fitted, "x2").predict(seq, horizon=horizon, **kw).samples
        np.testing.assert_array_equal(child[:, 10:, 0], base[..., 0])


def test_rollout_windows_match_the_training_windows(toy_data):
    """One V3 step, made deterministic (Z holds the step's input, q(u) and noise
    collapsed), equals the GP means at the *training-layout* windows of the test
    sequence with the parent's current value replaced by its prediction."""
    train, test = toy_data
    cfg = _cfg(
        "parent_and_root",
        lag_u=3,
        min_noise=0.0,
        gp=dataclasses.replace(TINY_GP, jitter=1e-12),
    )
    fitted = fit_model(ARCH, train, cfg, SHORT, seed=0)
    seq, s = test[0], 10
    st, d_u, joints = _joint_views(fitted)
    for joint in ("x1", "x2"):
        joints[joint]["f/q_scale"][:] = 1e-12
        joints[joint]["noise"][:] = 1e-30

    def window(y, j):
        cut = Sequence(y[: s + 1], seq.u[: s + 1], name="cut", y_names=seq.y_names)
        data = ARCH.training_data(SequenceBatch([cut]), cfg)
        return ARCH.joint_windows(data, j)[0][-1:]

    def mean(joint, X):
        post = layer_posterior(joints[joint], "f", 1, cfg.gp)
        alpha = post.sample_alpha(jax.random.PRNGKey(0), 1)
        return float(post.f_given_u(X, alpha)[0][0, 0])

    x_root = window(seq.y, 0)
    joints["x1"]["f/Z"][0] = x_root[0]  # var of f at x_root ~ 0
    y = np.array(seq.y)
    y[s, 0] = mean("x1", x_root)
    x_child = window(y, 1)  # [x2 lags | (x1, u) at s, s-1, s-2]
    joints["x2"]["f/Z"][0] = x_child[0]
    expected = [y[s, 0], mean("x2", x_child)]
    pred = ARCH.predict(
        _with_joints(fitted, joints, st, d_u),
        seq,
        seed_length=s,
        horizon=1,
        num_paths=2,
        seed=0,
    )
    np.testing.assert_allclose(
        pred.samples[:, s], np.broadcast_to(expected, (2, 2)), atol=1e-4
    )


def test_prediction_shapes_seed_and_checkpoint(tmp_path, fitted_v1_v2, toy_data):
    from rgp_zoo.infer.checkpoint import load_checkpoint, save_checkpoint

    seq = toy_data[1][0]
    fitted = fitted_v1_v2["parent"]
    pred = fitted.predict(seq, seed_length=10, num_paths=4, seed=2)
    assert pred.samples.shape == (4, seq.T, 2)
    np.testing.assert_array_equal(
        pred.samples[:, :10], np.broadcast_to(seq.y[:10], (4, 10, 2))
    )
    back = load_checkpoint(save_checkpoint(tmp_path / "v2", fitted))
    assert back.config == fitted.config
    again = back.predict(seq, seed_length=10, num_paths=4, seed=2)
    np.testing.assert_array_equal(again.samples, pred.samples)


def test_fits_with_per_joint_sites_predict_as_before(fitted_v1_v2, toy_data):
    """A fit saved before the joints were stacked (sites ``joint/<bone>/...``)
    predicts what the same values stacked predict."""
    seq = toy_data[1][0]
    fitted = fitted_v1_v2["parent"]
    _, _, joints = _joint_views(fitted)
    old = {f"joint/{b}/{k}": v for b, view in joints.items() for k, v in view.items()}
    assert "joint/x2/f/Z" in old and "joint/x1/noise" in old
    kw = {"seed_length": 10, "num_paths": 3, "seed": 1}
    np.testing.assert_array_equal(
        ARCH.predict(dataclasses.replace(fitted, params=old), seq, **kw).samples,
        fitted.predict(seq, **kw).samples,
    )
    del old["joint/x2/noise"]
    with pytest.raises(IncompatibleDataError, match="x2"):
        ARCH.predict(dataclasses.replace(fitted, params=old), seq, **kw)


def test_prediction_refuses_other_channels(fitted_v1_v2, toy_data):
    seq = toy_data[1][0]
    renamed = Sequence(seq.y, seq.u, name="renamed", y_names=("x2", "x1"))
    with pytest.raises(IncompatibleDataError, match="trained on"):
        fitted_v1_v2["parent"].predict(renamed, seed_length=10, num_paths=2)


# ----------------------------------------------------------------------------------
# real data
# ----------------------------------------------------------------------------------
@pytest.mark.slow  # a fit on the real CMU walks
@pytest.mark.data
@pytest.mark.timeout(240)
def test_cmu_walk_smoke(shared_data):
    from rgp_zoo.data.normalise import fit_normalisers, normalise_batch
    from rgp_zoo.data.registry import load_dataset

    ds = load_dataset("cmu_walk", data_dir=shared_data)
    train = normalise_batch(
        ds.train, fit_normalisers(ds.train, "per_sequence", normalise_u=False)
    )
    cfg = Config(lag_y=2, lag_u=2, coupling="parent_and_root", gp=TINY_GP)
    fitted = fit_model(
        ARCH, train, cfg, TrainConfig(stages=(Stage(steps=3, learning_rate=0.01),))
    )
    assert np.all(np.isfinite(fitted.elbo_trace))
    st = ARCH.structure(train[0].y_names, cfg)
    assert len(ARCH.joint_params(fitted.params, st, cfg, train[0].D_u)) == 29
    stacks = ARCH.stacks(st, cfg, train[0].D_u)
    assert sum(map(len, stacks)) == 29 and len(stacks) == cfg.stacks
    for s, members in enumerate(stacks):
        assert fitted.params[f"joints/{s}/f/Z"].shape[:2] == (len(members), 5)
    test = normalise_batch(
        ds.test, fit_normalisers(ds.test, "per_sequence", normalise_u=False)
    )
    pred = fitted.predict(test[0], seed_length=20, horizon=5, num_paths=2, seed=0)
    assert pred.samples.shape == (2, 25, 62) and np.all(np.isfinite(pred.samples))


def test_minibatches_take_the_same_windows_of_every_stack(toy_data):
    """Minibatches index the windows (axis 1) of every stack's X and Y; the masks
    and members come whole, and a minibatched fit trains."""
    from rgp_zoo.infer.minibatch import minibatch
    from rgp_zoo.infer.svi_setup import prepare_svi

    train, _ = toy_data
    cfg = _cfg("parent_and_root")
    data = ARCH.training_data(train, cfg)
    tc = TrainConfig(stages=(Stage(steps=4, learning_rate=0.01),), batch_size=8)
    setup = prepare_svi(ARCH, data, cfg, tc)
    assert setup.n_total == ARCH.joint_windows(data, 0)[0].shape[0] and setup.batch_size == 8
    idx = np.array([5, 0, 17, 3])
    batch = minibatch(setup.data, idx, setup.batch_axes)
    for k, v in data.items():
        want = v[:, idx] if k.split("/")[0] in ("X", "Y") else v
        np.testing.assert_array_equal(batch[k], want, err_msg=k)
    assert np.all(np.isfinite(fit_model(ARCH, train, cfg, tc, seed=0).elbo_trace))


def test_stacks_is_execution_only():
    """The stack count changes how the ELBO is computed, not what: it is kept in
    the config's dict (checkpoints) but left out of its identity (result hashes)."""
    from rgp_zoo.models.config_io import config_identity

    one, three = Config(stacks=1), Config(stacks=3)
    assert config_to_dict(one) != config_to_dict(three)
    assert config_identity(one) == config_identity(three)
    assert "stacks" not in config_identity(one) and "gp" in config_identity(one)
    assert config_from_dict(Config, config_to_dict(one)) == one
    with pytest.raises(ConfigError, match="stacks must be >= 1"):
        Config(stacks=0)
