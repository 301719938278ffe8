"""Forecast mode: a NumPyro function run with a fit's values bound to its sites."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import pytest
from numpyro import handlers

from rgp_zoo.core.forecast_mode import (
    MissingParameterError,
    run_forecast,
    site_value,
    with_fitted_params,
)
from rgp_zoo.data import toy
from rgp_zoo.infer import fit_model
from rgp_zoo.infer.config import Stage, TrainConfig
from rgp_zoo.models import get_architecture


def _declares(scale: float) -> None:
    with handlers.scope(prefix="f"):
        a = numpyro.param("a", jnp.zeros(2))  # the init must never be used
    b = numpyro.param("b", lambda key: jax.random.normal(key, (2,)))
    numpyro.deterministic("out", scale * a + b)


def test_run_forecast_binds_the_fitted_values_and_returns_deterministic_sites():
    out = run_forecast(_declares, {"f/a": np.array([1.0, 2.0]), "b": np.ones(2)}, 3.0)
    assert set(out) == {"out"}
    np.testing.assert_array_equal(out["out"], [4.0, 7.0])


def test_a_site_the_fit_lacks_is_named_not_initialised():
    with pytest.raises(MissingParameterError, match=r"no site 'f/a'") as err:
        run_forecast(_declares, {"a": np.zeros(2), "b": np.ones(2)}, 1.0)
    assert isinstance(err.value, KeyError)
    assert "same leaf name: ['a']" in str(err.value)


def test_sample_sites_keep_their_own_behaviour():
    def fn() -> None:
        x = numpyro.sample("x", numpyro.distributions.Normal(0.0, 1.0))
        numpyro.deterministic("y", x + numpyro.param("c"))

    seeded = handlers.seed(with_fitted_params(fn, {"c": 10.0}), rng_seed=0)
    tr = handlers.trace(seeded).get_trace()
    assert tr["y"]["value"] == pytest.approx(float(tr["x"]["value"]) + 10.0)


def test_site_value_nests_a_pytree_site_stored_flat():
    flat = {"enc$params/hidden0/kernel": np.ones((2, 3), np.float32),
            "enc$params/hidden0/bias": np.zeros(3, np.float32),
            "enc$params/out/kernel": np.ones((3, 1), np.float32),
            "noise": np.ones(1)}
    tree = site_value(flat, "enc$params", np.float64)
    assert set(tree) == {"hidden0", "out"}
    assert set(tree["hidden0"]) == {"kernel", "bias"}
    assert tree["out"]["kernel"].dtype == np.float64
    np.testing.assert_array_equal(site_value(flat, "noise"), [1.0])
    with pytest.raises(MissingParameterError, match=r"no site 'dec\$params'"):
        site_value(flat, "dec$params")


@pytest.mark.parametrize(("name", "site"), [("gp_narx", "noise"),
                                            ("gp_ssm", "noise_x"),
                                            ("latent_rgp", "g/Z")])
def test_predict_runs_the_forecast_mode_over_the_fits_sites(name, site):
    """The forecast reads the fit's sites by their declared names: a fit without one
    of them cannot forecast (it would otherwise run on the site's initial value)."""
    arch = get_architecture(name)
    train, test = toy.toy_control(0, n_train=2, n_test=1, length=60)
    fitted = fit_model(arch, train, arch.tiny_config(train),
                       TrainConfig(stages=(Stage(steps=4, learning_rate=0.01),),
                                   batch_size=32), seed=0)
    assert site in fitted.params
    fitted.predict(test[0], seed_length=10, horizon=5, num_paths=2, seed=0)
    del fitted.params[site]
    with pytest.raises(KeyError, match=site):
        fitted.predict(test[0], seed_length=10, horizon=5, num_paths=2, seed=0)
