"""Training an architecture that minimises a loss of its own (the GRU).

A :class:`~rgp_zoo.models.base.LossArchitecture` declares a
:class:`~rgp_zoo.models.base.LossProblem`: named parameters, a loss (its mean
negative log-likelihood per scored observation) and the units a minibatch draws.
:func:`fit_loss` minimises it with what every trainer shares
(:mod:`rgp_zoo.infer.optim`): the clipped Adam of :func:`~rgp_zoo.infer.optim.adam`,
the stages' learning rates (:func:`~rgp_zoo.infer.optim.lr_schedule`, the schedule
of :func:`~rgp_zoo.infer.optim.learning_rates`), the freeze rule
(:func:`~rgp_zoo.infer.optim.frozen`) and
:class:`~rgp_zoo.infer.optim.DivergenceError`.

How it differs from SVI (:func:`~rgp_zoo.infer.fit.fit_svi`), kept so that the GRU's
fits are the ones its results were computed with:

* a step draws its minibatch on the device, ``batch_size`` units uniformly with
  replacement from the key ``fold_in(key, step)``, where SVI draws a permutation
  per epoch on the host;
* a frozen parameter's update is zeroed after Adam, which still sees its gradient
  (its moments and the clipped norm include it); SVI zeroes the gradient before;
* the learning rate is in the optimiser's chain (``adam(train_config,
  lr_schedule(train_config))``, as ``optax.adam`` of the schedule): a function of
  the step count inside the compiled step, a constant when there is one stage,
  where SVI passes each step's rate as an argument. Measured on
  ``models/gru_toy.toml`` (one stage): with the rate as an argument the trace
  changes from its second step on (1e-9 in x64) and the forecasts completely
  after its 800 steps;
* the step adds ``(-lr · direction) · mask`` (``optax.apply_updates`` of the
  masked updates); SVI subtracts ``lr · mask · update``: the same in exact arithmetic,
  not in floating point (measured: written as SVI's, the GRU's trace changes from
  its second step on);
* the loss is read back at every step; :class:`~rgp_zoo.core.config.Convergence`
  is not applied (every stage runs its ``steps``).

The compiled step closes over the problem's loss and units: it is compiled once per
fit.
"""

from __future__ import annotations

import math
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from rgp_zoo.core.config import TrainConfig
from rgp_zoo.data.sequence import SequenceBatch
from rgp_zoo.infer.optim import (
    DivergenceError,
    adam,
    frozen,
    learning_rates,
    lr_schedule,
    nonfinite,
    overflow_note,
)
from rgp_zoo.models.base import FittedModel, LossArchitecture, LossProblem

__all__ = ["fit_loss"]


def fit_loss(
    arch: LossArchitecture,
    train: SequenceBatch,
    config: Any,
    train_config: TrainConfig,
    *,
    seed: int = 0,
) -> FittedModel:
    """Minimise ``arch``'s loss on ``train`` over the stages of ``train_config``.

    Args:
        arch: the architecture (gives the :class:`LossProblem`).
        train: training sequences (already normalised and checked).
        config: the architecture's config.
        train_config: stages (learning rates, freeze), batch size, clipping, the
            trace's ``log_every``, ``progress``.
        seed: PRNG seed of the initial parameters and the minibatches; the same
            seed gives the same fit.

    Returns:
        The fitted model: the parameters by name, an empty ELBO trace, and the
        trace of minus the loss (log-likelihood per observation) every
        ``log_every`` steps as ``extras["train_loglik_trace"]``.

    Raises:
        DivergenceError: the loss became NaN or inf.
    """
    t_start = time.perf_counter()
    problem = arch.loss_problem(train, config, seed=seed)
    tx = adam(train_config, lr_schedule(train_config))
    params = {k: jnp.asarray(v) for k, v in problem.params.items()}
    value_and_grad, step = _loss_step(problem, tx, train_config.batch_size)
    params, trace, compile_seconds = _run_stages(
        arch, problem, train, train_config, params, tx.init(params),
        value_and_grad, step,
    )
    return FittedModel(
        architecture=arch.name,
        config=config,
        params={k: np.asarray(v) for k, v in params.items()},
        elbo_trace=np.zeros(0),
        n_obs=problem.n_obs,
        fit_seconds=time.perf_counter() - t_start,
        compile_seconds=compile_seconds,
        extras={"train_loglik_trace": np.asarray(trace)},
    )


def _loss_step(
    problem: LossProblem, tx: optax.GradientTransformation, batch_size: int | None
) -> tuple[Any, Any]:
    """The loss and gradient on one minibatch (``None``: every unit), and a step.

    Returns:
        ``(value_and_grad, step)``: ``value_and_grad(params, key)`` and the jitted
        ``step(params, opt_state, key, mask) -> (params, opt_state, loss)``, whose
        update is zeroed where ``mask`` is 0 (frozen).
    """
    units = jnp.asarray(problem.units)
    n_units = units.shape[0]

    def value_and_grad(p: dict[str, Any], key: jax.Array):
        if batch_size is None:
            rows = units
        else:
            rows = units[jax.random.randint(key, (batch_size,), 0, n_units)]
        return jax.value_and_grad(problem.loss)(p, rows)

    @jax.jit
    def step(p: dict[str, Any], state: Any, key: jax.Array, mask: Any):
        loss, grads = value_and_grad(p, key)
        updates, state = tx.update(grads, state, p)  # -lr · Adam's direction
        updates = jax.tree.map(lambda u, m: u * m, updates, mask)
        return optax.apply_updates(p, updates), state, loss

    return value_and_grad, step


def _run_stages(
    arch: LossArchitecture, problem: LossProblem, train: SequenceBatch,
    train_config: TrainConfig, params: dict[str, Any], opt_state: Any,
    value_and_grad: Any, step: Any,
) -> tuple[dict[str, Any], list[float], float]:
    """Every step of every stage; the parameters, the trace and the compile time.

    Raises:
        DivergenceError: the loss became NaN or inf.
    """
    lrs = learning_rates(train_config)  # the schedule's, for a divergence's report
    bar = None
    if train_config.progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=train_config.total_steps, desc=arch.name, leave=False)
    trace: list[float] = []
    compile_seconds = 0.0
    last_finite = float("nan")
    i = 0
    for stage in train_config.stages:
        mask = {
            k: jnp.asarray(0.0 if frozen(k, stage.freeze) else 1.0, dtype=v.dtype)
            for k, v in params.items()
        }
        for _ in range(stage.steps):
            t_step = time.perf_counter()
            key = jax.random.fold_in(problem.key, i)
            after, opt_state, loss = step(params, opt_state, key, mask)
            value = float(loss)
            if i == 0:
                compile_seconds = time.perf_counter() - t_step
            if not math.isfinite(value):
                if bar is not None:
                    bar.close()
                raise _divergence(arch, problem, train, value_and_grad, params,
                                  after, key, i, last_finite, lrs[i])
            params = after
            last_finite = -value
            if i % train_config.log_every == 0:
                trace.append(-value)
            i += 1
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    return params, trace, compile_seconds


def _divergence(
    arch: LossArchitecture, problem: LossProblem, train: SequenceBatch,
    value_and_grad: Any, before: dict[str, Any], after: dict[str, Any],
    key: jax.Array, step: int, last_finite: float, lr: float,
) -> DivergenceError:
    """The :class:`DivergenceError` of a non-finite loss at ``step``.

    The gradients are evaluated again, under ``jit``, at the parameters
    ``before`` the step and on its minibatch (the one ``key`` draws); ``after``
    are the parameters the step returned. Whatever goes wrong while diagnosing is
    put in the error's note.
    """
    bad_grads: list[str] = []
    notes: list[str] = []
    try:
        _, grads = jax.jit(value_and_grad)(before, key)
        bad_grads = nonfinite(grads)
    except Exception as exc:  # noqa: BLE001 - the divergence is the error to report
        notes.append(
            f"(The failed step could not be fully diagnosed: {type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''})"
        )
    y, u, _ = train.padded()
    data = {"y": y} if u is None else {"y": y, "u": u}
    peak = overflow_note(data)
    if peak is not None:
        notes.append(peak)
    return DivergenceError(
        step, last_finite, nonfinite(after), None, bad_grads=bad_grads,
        learning_rate=float(lr), note=" ".join(notes),
        trainer=f"{arch.name} training", objective="log-likelihood",
        remedy=problem.remedy,
    )
