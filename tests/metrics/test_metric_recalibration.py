"""The spread-factor recalibration of sample paths."""

import numpy as np
import pytest

from rgp_zoo.infer.prediction import Prediction
from rgp_zoo.metrics.calibration import interval_coverage
from rgp_zoo.metrics.point import MetricInputError
from rgp_zoo.metrics.recalibration import fit_spread_factor, rescale_spread


def test_rescaling_keeps_the_mean_and_scales_the_deviations():
    rng = np.random.default_rng(0)
    s = rng.normal(size=(50, 7, 3))
    out = rescale_spread(s, 2.5)
    np.testing.assert_allclose(out.mean(0), s.mean(0), atol=1e-12)
    np.testing.assert_allclose(out.std(0), 2.5 * s.std(0), rtol=1e-12)
    np.testing.assert_allclose(rescale_spread(s, 1.0), s, atol=1e-14)


def test_prediction_with_spread_leaves_the_seed_frames():
    rng = np.random.default_rng(1)
    seed = rng.normal(size=(4, 2))
    sim = rng.normal(size=(30, 6, 2))
    p = Prediction(np.concatenate([np.broadcast_to(seed, (30, 4, 2)), sim], 1), 4)
    q = p.with_spread(3.0)
    np.testing.assert_allclose(q.samples[:, :4], p.samples[:, :4], atol=1e-12)
    np.testing.assert_allclose(q.var[4:], 9.0 * p.var[4:], rtol=1e-10)


def test_fitted_factor_recovers_a_known_under_dispersion():
    """Paths with std 1 around the truth's mean, truth with std 2: c ≈ 2."""
    rng = np.random.default_rng(2)
    held = []
    for _ in range(3):
        mean = rng.normal(size=(400, 2))
        held.append((mean + rng.normal(size=(400, 400, 2)),
                     mean + 2.0 * rng.normal(size=(400, 2))))
    c = fit_spread_factor(held, level=0.9)
    assert 1.8 <= c <= 2.2
    cov = np.mean([interval_coverage(rescale_spread(s, c), t, (0.9,))[0.9]
                   for s, t in held])
    assert abs(cov - 0.9) < 0.02
    # already calibrated paths keep a factor near 1
    calibrated = [(m[None] + rng.normal(size=(400, 400, 2)), m + rng.normal(size=(400, 2)))
                  for m in (rng.normal(size=(400, 2)) for _ in range(2))]
    assert 0.9 <= fit_spread_factor(calibrated) <= 1.1


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan])
def test_bad_factors_and_empty_inputs_raise(bad):
    with pytest.raises(MetricInputError, match="positive"):
        rescale_spread(np.zeros((2, 3, 1)), bad)
    with pytest.raises(MetricInputError, match="at least one"):
        fit_spread_factor([])
    with pytest.raises(MetricInputError, match="grid"):
        fit_spread_factor([(np.zeros((2, 3, 1)), np.zeros((3, 1)))], grid=[bad])
