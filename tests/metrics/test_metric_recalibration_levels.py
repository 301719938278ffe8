"""Spread factors fitted over every level at once, and per horizon step (issue 24).

Known answers on synthetic Gaussian forecasts whose spread is a known fraction of
the true error spread; the exact coverage-under-rescaling identity
(:func:`covering_factors`) is checked against rescaling and rescoring.
"""

from __future__ import annotations

import numpy as np
import pytest

from rgp_zoo.metrics.calibration import interval_coverage
from rgp_zoo.metrics.point import MetricInputError
from rgp_zoo.metrics.recalibration import (
    covering_factors,
    fit_horizon_spread_factors,
    fit_spread_factor_levels,
    rescale_spread,
    rescale_spread_per_step,
    spread_coverage,
)

LEVELS = (0.5, 0.8, 0.9, 0.95)


def _held_out(rng, n_seq, H, D, S, error_sd, path_sd):  # noqa: ANN001, ANN202
    """Paths of spread ``path_sd`` about 0; the truth spread ``error_sd(h)``."""
    h = np.arange(H)[:, None]
    out = []
    for _ in range(n_seq):
        truth = rng.standard_normal((H, D)) * error_sd(h)
        paths = rng.standard_normal((S, H, D)) * path_sd
        out.append((paths, truth))
    return out


def test_coverage_under_rescaling_is_exact_for_every_factor() -> None:
    rng = np.random.default_rng(0)
    s = rng.standard_normal((40, 30, 2)) + rng.gamma(1.0, size=(40, 30, 2))  # skewed
    y = 1.5 * rng.standard_normal((30, 2))
    lo, hi = covering_factors(s, y, LEVELS)
    w = np.full(lo[0].size, 1.0 / lo[0].size)
    grid = np.array([0.3, 0.77, 1.0, 1.9, 4.2])
    cov = spread_coverage(lo.reshape(4, -1), hi.reshape(4, -1), w, grid)
    for j, c in enumerate(grid):
        want = interval_coverage(rescale_spread(s, c), y, LEVELS)
        np.testing.assert_allclose(cov[:, j], list(want.values()), atol=1e-12)


def test_half_spread_gives_a_factor_of_two() -> None:
    # 20 sequences x 60 steps x 3 channels = 3600 values; the 90 % coverage of
    # 3600 independent values has s.e. 0.005, so 0.9 +- 0.02 and s = 2 +- 0.1
    # (the factor's s.e. is about 2 % at this sample size) are safe margins
    rng = np.random.default_rng(1)
    held = _held_out(rng, 20, 60, 3, 200, lambda h: 2.0 + 0 * h, 1.0)
    s, cov = fit_spread_factor_levels(held, LEVELS)
    assert s == pytest.approx(2.0, abs=0.1)
    assert cov[LEVELS.index(0.9)] == pytest.approx(0.9, abs=0.02)
    raw = np.mean([interval_coverage(p, y, (0.9,))[0.9] for p, y in held])
    assert raw < 0.65  # the factor mattered: half spread covers about 0.59
    fresh = _held_out(rng, 20, 60, 3, 200, lambda h: 2.0 + 0 * h, 1.0)
    cov_new = np.mean(
        [interval_coverage(rescale_spread(p, s), y, (0.9,))[0.9] for p, y in fresh]
    )
    assert cov_new == pytest.approx(0.9, abs=0.02)


def test_ties_go_to_the_middle_of_the_tied_factors() -> None:
    # one value at 2 path-sd: covered at level l from c = 2 / z_l on; with one
    # level the criterion is 0.1 below and 0 from c* up, so the middle of
    # [c*, 50] in log is returned
    paths = np.array([-1.0, 1.0] * 50).reshape(100, 1, 1)
    y = np.array([[2.0]])
    s, _ = fit_spread_factor_levels([(paths, y)], (0.9,))
    c_star = 2.0  # the 95th sample quantile of +-1 paths is 1
    assert s == pytest.approx(np.sqrt(c_star * 50.0), rel=0.01)


def test_per_horizon_factor_recovers_a_linearly_growing_spread() -> None:
    # the error spread grows as 0.05 (h + 1) against unit path spread: s_h is
    # linear in h. 60 values a step, bins of 200: 4 steps a bin, each bin's
    # factor with about 6 % s.e.; over 20 seeds the worst ratio past step 8 was
    # 16 % off (the isotonic fit's ends are its noisiest), so 25 %
    rng = np.random.default_rng(2)
    H = 60
    held = _held_out(rng, 20, H, 3, 200, lambda h: 0.05 * (h + 1), 1.0)
    s_h, info = fit_horizon_spread_factors(held, LEVELS)
    true = 0.05 * (np.arange(H) + 1)
    assert s_h.shape == (H,)
    assert np.all(np.diff(s_h) >= -1e-12)  # monotone
    ratio = s_h[8:] / true[8:]
    assert np.all(np.abs(ratio - 1.0) < 0.25), ratio.round(2)
    assert len(info["raw"]) == 15
    assert s_h[-1] > 5 * s_h[4]  # not flattened: it grows


def test_per_horizon_factor_is_flat_where_the_spread_ratio_is() -> None:
    # constant ratio 1.5; 40 values a step, 5 steps a bin; worst of 20 seeds 14 %
    rng = np.random.default_rng(3)
    held = _held_out(rng, 10, 40, 4, 200, lambda h: 1.5 + 0 * h, 1.0)
    s_h, _ = fit_horizon_spread_factors(held, LEVELS)
    assert np.all(np.abs(s_h / 1.5 - 1.0) < 0.2), s_h.round(2)


def test_per_step_rescaling_holds_the_last_factor_beyond_its_end() -> None:
    rng = np.random.default_rng(4)
    seed = np.broadcast_to(rng.standard_normal((1, 3, 2)), (30, 3, 2))
    p = np.concatenate([seed, rng.standard_normal((30, 5, 2))], axis=1)
    out = rescale_spread_per_step(p, [2.0, 3.0], seed_length=3)
    np.testing.assert_allclose(out[:, :3], p[:, :3])
    dev = p - p.mean(0)
    new = out - out.mean(0)
    np.testing.assert_allclose(new[:, 3], 2.0 * dev[:, 3], atol=1e-12)
    np.testing.assert_allclose(new[:, 4:], 3.0 * dev[:, 4:], atol=1e-12)
    np.testing.assert_allclose(out.mean(0), p.mean(0), atol=1e-12)


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(MetricInputError, match="at least one held-out"):
        fit_spread_factor_levels([], LEVELS)
    with pytest.raises(MetricInputError, match="S >= 2"):
        covering_factors(np.zeros((1, 3, 1)), np.zeros((3, 1)), LEVELS)
    with pytest.raises(MetricInputError, match="positive"):
        rescale_spread_per_step(np.zeros((2, 3, 1)), [1.0, -1.0])
    with pytest.raises(MetricInputError, match="min_values"):
        fit_horizon_spread_factors(
            [(np.zeros((2, 3, 1)), np.zeros((3, 1)))], LEVELS, min_values=0
        )
