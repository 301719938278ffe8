"""Minibatches index each training-data entry along the architecture's batch axis."""

from __future__ import annotations

import numpy as np
import pytest

from rgp_zoo.infer.minibatch import minibatch, n_units


def test_minibatch_follows_each_entrys_batch_axis():
    data = {"X": np.arange(24.0).reshape(2, 4, 3), "y": np.arange(4.0),
            "mask": np.ones((2, 3), bool)}
    axes = {"X": 1, "y": 0, "mask": None}
    assert n_units(data, axes) == 4
    batch = minibatch(data, np.array([3, 1]), axes)
    np.testing.assert_array_equal(batch["X"], data["X"][:, [3, 1]])
    np.testing.assert_array_equal(batch["y"], [3.0, 1.0])
    np.testing.assert_array_equal(batch["mask"], data["mask"])  # held whole


def test_unit_counts_must_agree():
    with pytest.raises(ValueError, match="different unit counts.*'X': 4.*'y': 5"):
        n_units({"X": np.zeros((2, 4)), "y": np.zeros(5)}, {"X": 1, "y": 0})
    with pytest.raises(ValueError, match="no minibatched entry"):
        n_units({"mask": np.zeros(3)}, {"mask": None})
