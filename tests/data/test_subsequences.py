"""Subsequence tiling (:mod:`rgp_zoo.data.subsequences`) against the two loops it
replaced: the latent RGP's (``C`` context frames) and the GP-SSM's (no context),
bit for bit on ragged sequences, with and without controls and overlap."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rgp_zoo.data.errors import WindowError
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.data.subsequences import (
    overlap_weight,
    subsequences,
    weighted_observations,
)
from rgp_zoo.models import get_architecture


def _old_latent_rgp(train, C, length, stride, use_control):
    """``LatentRGP.training_data``'s loop before it moved (frozen copy)."""
    T_sub = int(length or max(s.T - C for s in train))
    stride = int(stride or T_sub)
    d_u = train.D_u if use_control else 0
    ys, us, masks = [], [], []
    for seq in train:
        u_all = seq.u if d_u else np.zeros((seq.T, 0), seq.y.dtype)
        for a in range(C, seq.T, stride):
            n = min(T_sub, seq.T - a)
            y = np.zeros((C + T_sub, seq.D_y), seq.y.dtype)
            u = np.zeros((C + T_sub, d_u), seq.y.dtype)
            y[: C + n] = seq.y[a - C : a + n]
            u[: C + n] = u_all[a - C : a + n]
            m = np.zeros(T_sub, seq.y.dtype)
            m[:n] = 1.0
            ys.append(y)
            us.append(u)
            masks.append(m)
    return {"y": np.stack(ys), "u": np.stack(us), "mask": np.stack(masks)}


def _old_gp_ssm(train, length, stride, use_control):
    """``GPSSM.training_data``'s loop before it moved (frozen copy)."""
    T_sub = int(length or max(s.T for s in train))
    stride = int(stride or T_sub)
    d_u = train.D_u if use_control else 0
    ys, us, masks = [], [], []
    for seq in train:
        u_all = seq.u if d_u else np.zeros((seq.T, 0), seq.y.dtype)
        for a in range(0, seq.T, stride):
            n = min(T_sub, seq.T - a)
            y = np.zeros((T_sub, seq.D_y), seq.y.dtype)
            u = np.zeros((T_sub, d_u), seq.y.dtype)
            y[:n], u[:n] = seq.y[a : a + n], u_all[a : a + n]
            m = np.zeros(T_sub, seq.y.dtype)
            m[:n] = 1.0
            ys.append(y)
            us.append(u)
            masks.append(m)
    return {"y": np.stack(ys), "u": np.stack(us), "mask": np.stack(masks)}


def _ragged(with_control: bool) -> SequenceBatch:
    rng = np.random.default_rng(0)
    seqs = []
    for i, T in enumerate((37, 20, 53)):
        u = rng.standard_normal((T, 2)) if with_control else None
        seqs.append(Sequence(rng.standard_normal((T, 3)), u, name=f"s{i}"))
    return SequenceBatch(seqs)


def _assert_same(new, old):
    assert new.keys() == old.keys()
    for k in old:
        assert new[k].dtype == old[k].dtype, k
        np.testing.assert_array_equal(new[k], old[k], err_msg=k)


LAYOUTS = [(None, None), (10, None), (10, 3), (7, 7), (1, 1)]


@pytest.mark.parametrize("with_control", [False, True])
@pytest.mark.parametrize(("length", "stride"), LAYOUTS)
@pytest.mark.parametrize("context", [0, 4])
def test_equals_the_latent_rgp_loop(with_control, length, stride, context):
    train = _ragged(with_control)
    new = subsequences(train, length=length, stride=stride, context=context,
                       use_control=with_control, min_steps=context + 1, too_short="")
    _assert_same(new, _old_latent_rgp(train, context, length, stride, with_control))


@pytest.mark.parametrize("with_control", [False, True])
@pytest.mark.parametrize(("length", "stride"), LAYOUTS)
def test_equals_the_gp_ssm_loop(with_control, length, stride):
    train = _ragged(with_control)
    new = subsequences(train, length=length, stride=stride, use_control=with_control,
                       min_steps=2, too_short="")
    _assert_same(new, _old_gp_ssm(train, length, stride, with_control))


@pytest.mark.parametrize("stride", [None, 4])
def test_architectures_tile_as_before(stride):
    """Both architectures' training data equal their old loops' output."""
    train = _ragged(True)
    latent = get_architecture("latent_rgp")
    cfg = dataclasses.replace(latent.tiny_config(train), subsequence_stride=stride)
    _assert_same(latent.training_data(train, cfg),
                 _old_latent_rgp(train, cfg.context, 20, stride, True))
    ssm = get_architecture("gp_ssm")
    cfg = dataclasses.replace(ssm.tiny_config(train), subsequence_stride=stride)
    _assert_same(ssm.training_data(train, cfg), _old_gp_ssm(train, 20, stride, True))


def test_overlap_weight_and_observations():
    assert overlap_weight(None, None) == 1.0
    assert overlap_weight(10, None) == 1.0
    assert overlap_weight(10, 4) == 0.4
    data = subsequences(_ragged(False), length=10, stride=4, use_control=False,
                        min_steps=1, too_short="")
    steps = data["mask"].sum()
    assert weighted_observations(data, 0.4) == round(steps * 0.4) * 3
    empty = {"mask": np.zeros((1, 5)), "y": np.zeros((1, 5, 2))}
    assert weighted_observations(empty, 1.0) == 2  # at least one step


def test_too_short_names_the_sequence_and_the_reason():
    with pytest.raises(WindowError, match=r"sequence 's1' has T=20 steps, needs 21"):
        subsequences(_ragged(False), length=5, stride=None, use_control=False,
                     min_steps=21, too_short="needs 21")
