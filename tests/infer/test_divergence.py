"""Divergence is reported as DivergenceError, with a diagnosis, and bad training
options are refused before training (issue 25, item 1)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from rgp_zoo.data import toy
from rgp_zoo.data.sequence import Sequence, SequenceBatch
from rgp_zoo.gp.layer import SparseGPConfig
from rgp_zoo.gp.linalg import CholeskyError
from rgp_zoo.infer import divergence, fit_model
from rgp_zoo.infer.config import ConfigError, Stage, TrainConfig
from rgp_zoo.infer.fit import DivergenceError
from rgp_zoo.models import get_architecture
from rgp_zoo.models.base import ConfigError as ModelsConfigError

ARCH = get_architecture("gp_narx")
# tiny: 38 windows of 2 lags, 6 inducing points; every fit here has these shapes,
# so the compiled step is shared (rgp_zoo.infer.svi_setup's step cache)
CFG = ARCH.Config(lag_y=2, gp=SparseGPConfig(num_inducing=6, estimator="analytic"))


def _train(y: np.ndarray | None = None) -> SequenceBatch:
    if y is None:
        y = toy.sine(0)[0][0].y[:40]
    return SequenceBatch([Sequence(y, name="short_sine")])


def _schedule(lr: float, steps: int = 5) -> TrainConfig:
    return TrainConfig(stages=(Stage(steps=steps, learning_rate=lr),))


def test_huge_learning_rate_is_a_divergence_not_a_cholesky_error():
    # before: the eager re-evaluation of the failed step raised CholeskyError
    try:
        fit_model(ARCH, _train(), CFG, _schedule(1e6), seed=0)
    except DivergenceError as exc:
        err = exc
    except (CholeskyError, ValueError) as exc:  # pragma: no cover - the old bug
        pytest.fail(f"divergence reported as {type(exc).__name__}: {exc}")
    else:  # pragma: no cover
        pytest.fail("a learning rate of 1e6 did not diverge")
    assert err.step >= 1 and math.isfinite(err.last_finite_elbo)
    assert err.learning_rate == 1e6
    assert err.bad_terms and set(err.bad_terms) <= {"ell", "f/u"}
    assert "noise" in err.bad_grads
    msg = str(err)
    assert f"SVI diverged at step {err.step} (learning rate 1e+06)" in msg
    assert "non-finite ELBO terms: ['" in msg
    assert "Try a smaller learning rate than 1e+06" in msg
    # it crosses process boundaries (bench executors) intact
    again = pickle.loads(pickle.dumps(err))
    assert str(again) == msg and again.bad_grads == err.bad_grads


def test_the_bench_runner_records_a_huge_learning_rate_as_diverged(tmp_path):
    # the runner maps an exception whose class (or a base) is named
    # *DivergenceError to status "diverged" (rgp_zoo/bench/runner.py)
    from rgp_zoo.bench.presets import load_preset
    from rgp_zoo.bench.runner import Task, TaskPayload, execute_task
    from rgp_zoo.bench.spec import Registries

    preset = tmp_path / "huge_lr.toml"
    preset.write_text(
        'name = "huge_lr"\narchitecture = "gp_narx"\ndescription = "lr 1e6"\n'
        "[config]\nlag_y = 2\n[config.gp]\nnum_inducing = 6\n"
        'estimator = "analytic"\n'
        "[train]\nstages = [{ steps = 5, learning_rate = 1e6 }]\n"
        '[protocol]\nnormalisation = "per_sequence"\nseed_length = 20\n'
    )
    train, test = toy.sine(0, length=40)
    payload = TaskPayload(
        task=Task("huge_lr", "sine", 0), task_hash="test", config_hash="test",
        preset=load_preset(preset), train=train, test=test, registries=Registries(),
        num_paths=2, horizon=None, levels=(0.5,), budget=None, timeout_s=120.0,
    )
    rec, _ = execute_task(payload)
    assert rec["status"] == "diverged", rec["error"]
    assert rec["error"].startswith("DivergenceError: SVI diverged at step")


def test_a_failing_diagnosis_still_raises_divergence(monkeypatch):
    def broken(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise CholeskyError("Cholesky of a 6x6 matrix failed")

    monkeypatch.setattr(divergence, "_bad_terms_and_grads", broken)
    with pytest.raises(
        DivergenceError, match=r"could not be fully diagnosed: CholeskyError"
    ) as err:
        fit_model(ARCH, _train(), CFG, _schedule(1e6), seed=0)
    assert err.value.learning_rate == 1e6 and err.value.step >= 1


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_a_huge_outlier_is_named_in_the_divergence():
    y = toy.sine(0)[0][0].y[:40].copy()
    y[30] = 1e200  # squares to inf: the ELL is -inf at step 0
    with pytest.raises(DivergenceError, match=r"holds values up to 1e\+200") as err:
        fit_model(ARCH, _train(y), CFG, _schedule(0.01, steps=2), seed=0)
    assert err.value.step == 0 and math.isnan(err.value.last_finite_elbo)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"steps": 1.5}, r"Stage.steps must be an integer >= 1, got 1.5 \(float\)"),
        ({"steps": 2.0}, r"Stage.steps must be an integer >= 1, got 2.0 \(float\)"),
        ({"steps": True}, r"Stage.steps must be an integer >= 1, got True \(bool\)"),
        ({"steps": "5"}, r"Stage.steps must be an integer >= 1, got '5' \(str\)"),
        ({"steps": 0}, r"Stage.steps must be an integer >= 1, got 0"),
        ({"steps": -3}, r"Stage.steps must be an integer >= 1, got -3"),
        ({"learning_rate": math.inf}, r"learning_rate must be a finite number > 0, "
                                      r"got inf"),
        ({"learning_rate": math.nan}, r"learning_rate must be a finite number > 0, "
                                      r"got nan"),
        ({"learning_rate": 0.0}, r"learning_rate must be a finite number > 0, got 0.0"),
        ({"learning_rate": -0.1}, r"learning_rate must be a finite number > 0"),
        ({"learning_rate": True}, r"learning_rate must be a finite number > 0, "
                                  r"got True \(bool\)"),
        ({"learning_rate": "0.1"}, r"learning_rate .* got '0.1' \(str\)"),
        ({"freeze": "noise"}, r"freeze must be a sequence .* got the string 'noise'"),
    ],
)
def test_stage_refuses_bad_options(kwargs, match):
    args = {"steps": 10, "learning_rate": 0.01} | kwargs
    with pytest.raises(ConfigError, match=match):
        Stage(**args)


def test_stage_accepts_numpy_numbers_and_normalises_them():
    s = Stage(steps=np.int64(7), learning_rate=np.float32(0.5), freeze=["noise"])
    assert (s.steps, s.learning_rate, s.freeze) == (7, 0.5, ("noise",))
    assert type(s.steps) is int and type(s.learning_rate) is float


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"stages": ()}, "at least one Stage"),
        ({"stages": ({"steps": 5, "learning_rate": 0.1},)},
         r"stages\[0\] must be a Stage"),
        ({"batch_size": 2.5}, r"batch_size must be an integer >= 1, got 2.5"),
        ({"num_particles": 0}, r"num_particles must be an integer >= 1, got 0"),
        ({"log_every": True}, r"log_every must be an integer >= 1, got True"),
        ({"clip_norm": math.inf}, r"clip_norm must be a finite number > 0, got inf"),
    ],
)
def test_train_config_refuses_bad_options(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        TrainConfig(**kwargs)


def test_training_options_raise_the_models_config_error():
    assert ConfigError is ModelsConfigError and issubclass(ConfigError, ValueError)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_the_gru_diverges_with_the_same_error():
    # the GRU is trained by rgp_zoo.infer.loss, which raises the DivergenceError of
    # fit_svi; one outlier whose square overflows: the first minibatch that holds
    # it diverges (step 7 for seed 0: 2 of the 50 subsequences per step, 11 hold it)
    gru = get_architecture("gru")
    y = np.sin(np.arange(60) / 3.0)[:, None]
    y[45] = 1e200
    cfg = gru.Config(hidden_size=4, subsequence_length=10, burn_in=2)
    tc = TrainConfig(stages=(Stage(steps=50, learning_rate=0.01),), batch_size=2)
    with pytest.raises(DivergenceError, match=r"holds values up to 1e\+200") as err:
        fit_model(gru, _train(y), cfg, tc, seed=0)
    exc = err.value
    assert exc.step == 7 and math.isfinite(exc.last_finite_elbo)
    assert exc.learning_rate == 0.01 and exc.bad_terms is None
    assert "head/kernel" in exc.bad_grads and "head/kernel" in exc.bad_params
    msg = str(exc)
    assert msg.startswith("gru training diverged at step 7 (learning rate 0.01): ")
    assert "last finite log-likelihood per observation" in msg
    assert "ELBO" not in msg and "GRUConfig.min_std" in msg
    again = pickle.loads(pickle.dumps(exc))
    assert str(again) == msg and again.bad_terms is None
