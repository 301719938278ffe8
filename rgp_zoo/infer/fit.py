"""Minibatch SVI with a staged learning-rate schedule: :func:`fit_svi`.

The compiled step and its initial state are those of
:func:`~rgp_zoo.infer.svi_setup.prepare_svi` (one step for every stage, cached
across fits); this module runs it through the schedule. Every step gets, from the
host, its minibatch indices (:func:`~rgp_zoo.infer.minibatch.batch_schedule`: one
seeded permutation per epoch), its PRNG key, and the learning rate and freeze mask
of its stage (:mod:`rgp_zoo.infer.optim`). Every 50 steps the losses come to the
host: a non-finite one is diagnosed (:mod:`rgp_zoo.infer.divergence`), and the
:class:`~rgp_zoo.core.config.Convergence` rule may end the current stage early.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from rgp_zoo.core.config import TrainConfig
from rgp_zoo.data.sequence import SequenceBatch
from rgp_zoo.infer.divergence import raise_divergence
from rgp_zoo.infer.minibatch import batch_schedule
from rgp_zoo.infer.optim import DivergenceError, learning_rates
from rgp_zoo.infer.svi_setup import SVISetup, flat_params, prepare_svi
from rgp_zoo.models.base import FittedModel
from rgp_zoo.models.boundary import as_training_batch, train_signature

__all__ = ["DivergenceError", "fit_svi"]


def _numpy_params(params: dict[str, Any]) -> dict[str, np.ndarray]:
    """Constrained params as NumPy arrays, one per name (:func:`flat_params`)."""
    return {k: np.asarray(v) for k, v in flat_params(params).items()}


def _copy_tree(tree: Any) -> Any:
    # the step donates its state; a snapshot kept for a replay needs its own buffers
    return jax.tree.map(jnp.copy, tree)


def fit_svi(
    arch: Any,
    train: SequenceBatch,
    config: Any,
    train_config: TrainConfig,
    *,
    seed: int = 0,
    callback: Callable[[int, float], None] | None = None,
) -> FittedModel:
    """Train an :class:`~rgp_zoo.models.base.SVIArchitecture` by minibatch SVI.

    The compiled step is cached (see
    :func:`~rgp_zoo.infer.svi_setup.step_cache_info`): fitting the same
    architecture and config to data of the same shapes again (another seed, another
    test) compiles nothing.

    Args:
        arch: the architecture (provides model, guide, training data, init).
        train: training sequences (already normalised).
        config: the architecture's config (static for model/guide).
        train_config: schedule, batch size, particles.
        seed: PRNG seed; the same seed gives an identical ELBO trace.
        callback: called as ``callback(step, elbo_per_obs)`` at every logged step.

    Returns:
        The fitted model with constrained parameters and the ELBO trace.

    Raises:
        DivergenceError: the loss became NaN/inf.
    """
    t_start = time.perf_counter()
    train = as_training_batch(train, f"{arch.name} fit_svi")
    data_np = arch.training_data(train, config)
    setup = prepare_svi(arch, data_np, config, train_config, seed=seed)
    key, _ = jax.random.split(jax.random.PRNGKey(seed))
    plan = _step_plan(setup, train_config, key, seed)

    bar = None
    if train_config.progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=plan.total, desc="SVI", leave=False)
    loop = _StepLoop(setup, plan, arch, config, train_config.convergence, callback, bar)
    loop.run()
    if bar is not None:
        bar.close()
    trace = -np.asarray(jnp.stack(loop.losses)) / setup.n_obs
    trace = trace[:: train_config.log_every]
    params = _numpy_params(jax.device_get(setup.constrain(loop.state)))
    return FittedModel(
        architecture=arch.name,
        config=config,
        params=params,
        elbo_trace=trace,
        n_obs=setup.n_obs,
        fit_seconds=time.perf_counter() - t_start,
        compile_seconds=loop.compile_seconds,
        train_signature=train_signature(train),
        steps_run=tuple(loop.stage_steps),
    )


@dataclass(frozen=True)
class _StepPlan:
    """What each step of a fit gets, on the host, by schedule index.

    Attributes:
        total: the schedule's length (every stage run to its end).
        schedule: minibatch indices ``(total, B)`` (``B = 0``: full batch).
        step_keys: one PRNG key per step.
        lrs: the learning rate of each step.
        masks: the freeze mask of each step.
        stage_of: each step's stage.
        stage_end: the schedule index one past each stage's last step.
    """

    total: int
    schedule: np.ndarray
    step_keys: np.ndarray
    lrs: list[float]
    masks: list[Any]
    stage_of: list[int]
    stage_end: list[int]


def _step_plan(
    setup: SVISetup, train_config: TrainConfig, key: jax.Array, seed: int
) -> _StepPlan:
    """Minibatches, keys, learning rates and freeze masks of every step."""
    total = train_config.total_steps
    schedule = batch_schedule(setup.n_total, None if setup.full_batch
                              else setup.batch_size, total, seed)
    # keys and indices live on the host: a step call slices nothing on the device
    step_keys = np.asarray(jax.random.split(key, total))
    lrs = learning_rates(train_config)
    masks, stage_of, stage_end = [], [], []
    for i, stage in enumerate(train_config.stages):
        mask = setup.freeze_mask(stage.freeze)
        for _ in range(stage.steps):
            masks.append(mask)
            stage_of.append(i)
        stage_end.append(len(masks))
    return _StepPlan(total, schedule, step_keys, lrs, masks, stage_of, stage_end)


@dataclass
class _StepLoop:
    """The step loop of :func:`fit_svi` and what it has run so far.

    Every ``check_every`` steps (and after the last) the new losses come to the
    host: a non-finite one is diagnosed from the last snapshot, the convergence
    rule may end the current stage early, and the callback and bar are fed.
    ``losses[k]`` is the loss of the k-th step run, whose schedule index is
    ``ran[k]`` (the two differ once the convergence rule has ended a stage early).
    """

    setup: SVISetup
    plan: _StepPlan
    arch: Any
    config: Any
    rule: Any
    callback: Callable[[int, float], None] | None
    bar: Any
    check_every: int = 50

    def __post_init__(self) -> None:
        """The state before the first step."""
        self.state, self.opt_state = self.setup.state, self.setup.opt_state
        self.losses: list[jax.Array] = []
        self.ran: list[int] = []
        self.elbos: list[float] = []  # host copies of -losses / n_obs, read at checks
        self.snapshot = (0, _copy_tree(self.state), _copy_tree(self.opt_state))
        self.compile_seconds = 0.0
        self.last_finite = float("nan")
        self.stage_steps = [0] * len(self.plan.stage_end)

    def run(self) -> None:
        """Run the steps to the end of the schedule (or of early-ended stages)."""
        setup, plan = self.setup, self.plan
        step, data, tfs = setup.step, setup.data, setup.transforms
        i = 0
        while i < plan.total:
            t0 = time.perf_counter() if not self.ran else 0.0
            self.state, self.opt_state, loss = step(
                self.state, self.opt_state, plan.step_keys[i], data,
                plan.schedule[i], plan.lrs[i], plan.masks[i], tfs
            )
            self.losses.append(loss)
            self.ran.append(i)
            self.stage_steps[plan.stage_of[i]] += 1
            if len(self.ran) == 1:
                loss.block_until_ready()
                self.compile_seconds = time.perf_counter() - t0
            i += 1
            if len(self.ran) % self.check_every == 0 or i == plan.total:
                i = self._check(i)

    def _check(self, i: int) -> int:
        """Read the losses since the snapshot; the schedule index to go on from."""
        plan, elbos = self.plan, self.elbos
        chunk = np.asarray(jnp.stack(self.losses[self.snapshot[0]:]))
        if not np.all(np.isfinite(chunk)):
            raise_divergence(self.snapshot, self.losses, self.setup, plan.step_keys,
                      plan.schedule, plan.lrs, plan.masks, self.arch, self.config,
                      self.last_finite, self.ran)
        elbos.extend(float(-v / self.setup.n_obs) for v in chunk)
        self.last_finite = elbos[-1]
        if self.rule is not None and i < plan.total:
            st = plan.stage_of[i - 1]
            if self.rule.plateaued(elbos[len(elbos) - self.stage_steps[st]:]):
                i = plan.stage_end[st]  # the rest of this stage is not run
        if i < plan.total:
            self.snapshot = (len(self.ran), _copy_tree(self.state),
                             _copy_tree(self.opt_state))
        if self.callback is not None:
            for j in range(len(chunk)):
                k = len(elbos) - len(chunk) + j
                self.callback(self.ran[k], elbos[k])
        if self.bar is not None:
            self.bar.update(len(chunk))
            self.bar.set_postfix(elbo_per_obs=f"{self.last_finite:.4g}")
        return i
