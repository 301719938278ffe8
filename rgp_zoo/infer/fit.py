"""Minibatch SVI with a staged learning-rate schedule and divergence diagnosis.

One jit-compiled step serves every stage: the learning rate and the freeze mask are
traced arguments, so changing stage does not recompile. Minibatches are drawn on the
host (one permutation per epoch, seeded) and gathered on the device inside the step;
the training arrays are an argument of the step, not a constant baked into it, so
the compiled step is cached across fits of the same architecture, config and data
shapes (seeds, tests, benchmark tasks). The step's parameter state is packed
(:mod:`rgp_zoo._fast.packing`: the small arrays in one vector, which the optimiser
updates as one) and, with the optimiser state, donated. Caching, packing and the
key pool are CPU tuning behind the switch of :mod:`rgp_zoo._fast`. The optimiser,
the learning rate of each step and the freeze rule are those every trainer shares
(:mod:`rgp_zoo.infer.optim`); a frozen site's gradient is zeroed before the
optimiser sees it, so its Adam moments decay while it is held.

Training data are arrays with one axis per minibatched unit (the architecture's
``batch_axis``: axis 0 unless it says otherwise); entries without one (masks,
layouts) are held whole by every minibatch.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from numpyro.infer import SVI, TraceMeanField_ELBO
from numpyro.infer.util import transform_fn
from numpyro.optim import optax_to_numpyro

from rgp_zoo._fast import CompiledCache, ParamPacking, pack_limit, site_keys
from rgp_zoo.core.config import TrainConfig
from rgp_zoo.data.sequence import SequenceBatch
from rgp_zoo.infer.optim import (
    DivergenceError,
    adam,
    frozen,
    learning_rates,
    nonfinite,
    overflow_note,
)
from rgp_zoo.models.base import FittedModel
from rgp_zoo.models.boundary import as_training_batch, train_signature

__all__ = [
    "DivergenceError",
    "SVISetup",
    "batch_schedule",
    "clear_step_cache",
    "fit_svi",
    "initial_param_shapes",
    "prepare_svi",
    "step_cache_info",
    "svi_loss",
]


def n_units(data: dict[str, Any], axes: dict[str, int | None]) -> int:
    """The minibatched units of training ``data`` (size of each entry's ``axes``).

    Raises:
        ValueError: no minibatched entry, or entries of different unit counts.
    """
    units = {k: int(v.shape[axes[k]]) for k, v in data.items() if axes[k] is not None}
    if not units:
        raise ValueError(f"training data {sorted(data)} has no minibatched entry")
    if len(set(units.values())) > 1:
        raise ValueError(f"training data entries have different unit counts: {units}")
    return next(iter(units.values()))


def minibatch(
    data: dict[str, Any], idx: Any, axes: dict[str, int | None], **take: Any
) -> dict[str, Any]:
    """Units ``idx`` of every entry of ``data`` along its ``axes`` (``None``: whole)."""
    return {k: v if axes[k] is None else jnp.take(v, idx, axis=axes[k], **take)
            for k, v in data.items()}


def batch_schedule(n: int, batch_size: int | None, steps: int, seed: int) -> np.ndarray:
    """Minibatch indices ``(steps, B)``: a fresh permutation of ``n`` per epoch."""
    if batch_size is None or batch_size >= n:
        return np.empty((steps, 0), dtype=np.int32)
    rng = np.random.default_rng(seed)
    per_epoch = n // batch_size
    epochs = -(-steps // per_epoch)
    perms = [rng.permutation(n)[: per_epoch * batch_size] for _ in range(epochs)]
    return np.concatenate(perms).reshape(-1, batch_size)[:steps].astype(np.int32)


def _freeze_mask(params: dict[str, Any], patterns: tuple[str, ...]) -> dict[str, Any]:
    # one 0/1 per leaf: a site's value may be a pytree (flax_module's ``name$params``)
    out = {}
    for k, v in params.items():
        m = jnp.asarray(0.0 if frozen(k, patterns) else 1.0)
        out[k] = jax.tree.map(lambda _, m=m: m, v)
    return out


def _flat_params(params: dict[str, Any]) -> dict[str, Any]:
    """Parameters with one entry per array.

    A dict-valued site (``flax_module`` registers one nested dict under
    ``name$params``) becomes one entry per leaf, ``name$params/<path>``.
    """
    out: dict[str, Any] = {}
    for k, v in params.items():
        if isinstance(v, dict):
            for path, leaf in jax.tree_util.tree_flatten_with_path(v)[0]:
                out[k + "".join(f"/{getattr(p, 'key', p)}" for p in path)] = leaf
        else:
            out[k] = v
    return out


def _numpy_params(params: dict[str, Any]) -> dict[str, np.ndarray]:
    """Constrained params as NumPy arrays, one per name (:func:`_flat_params`)."""
    return {k: np.asarray(v) for k, v in _flat_params(params).items()}


def initial_param_shapes(
    arch: Any, train: SequenceBatch, config: Any, *, seed: int = 0
) -> dict[str, tuple[int, ...]]:
    """Names and shapes of the parameters :func:`fit_svi` returns, untrained.

    The parameters of a fit of ``arch`` to ``train`` with ``config``. NumPyro's
    initialisation and the constraint transforms are traced with
    :func:`jax.eval_shape`: nothing is compiled or run (the data-dependent
    initial values of ``arch.init_params`` are computed, on the host).

    Returns:
        ``{name: shape}``, named as :attr:`FittedModel.params
        <rgp_zoo.models.base.FittedModel.params>` are.
    """
    data_np = arch.training_data(train, config)
    axes = {k: arch.batch_axis(k) for k in data_np}
    n_total = n_units(data_np, axes)
    init_params = {
        k: jnp.asarray(v) for k, v in arch.init_params(data_np, config, seed).items()
    }
    svi = SVI(arch.model, arch.guide, optax_to_numpyro(optax.identity()),
              TraceMeanField_ELBO(), config=config, n_total=n_total)

    def constrained(k, batch, init_params):  # noqa: ANN001, ANN202
        return svi.get_params(svi.init(k, batch, init_params=init_params))

    shapes = jax.eval_shape(constrained, jax.random.PRNGKey(seed),
                            {k: jnp.asarray(v) for k, v in data_np.items()},
                            init_params or None)
    return {k: tuple(v.shape) for k, v in _flat_params(shapes).items()}


@dataclass
class SVISetup:
    """Everything :func:`fit_svi` needs to run SVI steps, built by :func:`prepare_svi`.

    Attributes:
        step: the jit-compiled step ``(state, opt_state, key, data, idx, lr,
            mask, transforms) -> (state, opt_state, loss)``; ``state`` (the packed
            unconstrained parameters) and ``opt_state`` are donated (their buffers
            are reused for the result); ``mask`` is :meth:`freeze_mask`'s.
        state: initial unconstrained parameters, packed (:attr:`packing`).
        packing: how the parameter tree maps to ``state``.
        opt_state: initial optimiser state.
        data: the training arrays on the device (the step gathers the units
            ``idx`` of each, along :attr:`batch_axes`).
        transforms: unconstrained → constrained transforms per site (a pytree, so
            transforms with data-dependent bounds are arguments, not constants).
        n_total: minibatched units in ``data``.
        n_obs: scalar observations (the ELBO is reported per observation).
        batch_size: B (``n_total`` when full-batch).
        full_batch: whether every step sees all the data (``idx`` is empty).
        elbo: the NumPyro ELBO object of the step.
        batch_axes: each data entry's minibatched axis (``None``: held whole).
    """

    step: Callable[..., tuple[Any, Any, jax.Array]]
    state: tuple[jax.Array, ...]
    packing: ParamPacking
    opt_state: Any
    data: dict[str, jax.Array]
    transforms: dict[str, Any]
    n_total: int
    n_obs: int
    batch_size: int
    full_batch: bool
    elbo: TraceMeanField_ELBO
    batch_axes: dict[str, int | None]

    def unpack(self, state: tuple[jax.Array, ...]) -> dict[str, Any]:
        """Unconstrained parameters by site name, from a packed ``state``."""
        return self.packing.unpack(state)

    def constrain(self, state: tuple[jax.Array, ...]) -> dict[str, Any]:
        """Constrained parameters by site name, from a packed ``state``."""
        return transform_fn(self.transforms, self.unpack(state))

    def freeze_mask(self, patterns: tuple[str, ...] = ()) -> tuple[jax.Array, ...]:
        """The step's ``mask``: 0 where a stage of ``freeze=patterns`` holds a site.

        0 for the sites whose names contain one of ``patterns`` (held fixed:
        :func:`~rgp_zoo.infer.optim.frozen`), 1 elsewhere, in the layout of
        ``state``.
        """
        packing = self.packing  # structure only: ``state`` may have been donated
        names = jax.tree.unflatten(packing.treedef, [0.0] * len(packing.shapes))
        return packing.pack_mask(_freeze_mask(names, patterns))


# Compiled steps keyed on everything the step closes over (architecture, config,
# n_total, ELBO and optimiser options, x64); shapes are handled by jit's own cache,
# so a second fit of the same architecture/config/data shapes compiles nothing.
_STEP_CACHE = CompiledCache(32)
#: jitted SVI initialisations by what they close over (see :func:`_initial_state`)
_INIT_CACHE = CompiledCache(32)


def step_cache_info() -> dict[str, int]:
    """``{"hits", "misses", "size"}`` of the compiled-step cache of :func:`fit_svi`."""
    return _STEP_CACHE.info()


def clear_step_cache() -> None:
    """Forget every cached step and initialisation (the next fit compiles again)."""
    _INIT_CACHE.clear()
    _STEP_CACHE.clear()


def _cache_key(arch: Any, config: Any, train_config: TrainConfig, n_total: int,
               full_batch: bool, packing: ParamPacking,
               axes: dict[str, int | None]) -> tuple | None:
    """A hashable key of what the step closes over, or ``None`` (then no caching)."""
    return _hashable_key(arch, config, train_config, n_total, full_batch,
                         train_config.clip_norm, packing, tuple(sorted(axes.items())))


def _hashable_key(
    arch: Any, config: Any, train_config: TrainConfig, n_total: int, *extra: Any
) -> tuple | None:
    """What a model and guide of ``arch`` close over (and ``extra``), hashable.

    ``None`` for an unhashable config or architecture state.
    """
    key = (type(arch), tuple(sorted(vars(arch).items())), config, n_total,
           int(train_config.num_particles), bool(jax.config.jax_enable_x64), *extra)
    try:
        hash(key)
    except TypeError:
        return None
    return key


def svi_loss(
    arch: Any, config: Any, n_total: int, elbo: TraceMeanField_ELBO
) -> Callable[..., Any]:
    """The loss the step differentiates: ``loss(uparams, key, batch, transforms)``.

    ``uparams`` are the unconstrained parameters by site name (the step unpacks
    its state into them: :meth:`SVISetup.unpack`), ``batch`` a minibatch of the
    architecture's training arrays, ``transforms`` the constraint transforms of
    :class:`SVISetup`; the value is ``elbo``'s loss (the negative ELBO scaled to
    ``n_total``; per site when ``elbo.sum_sites`` is false), averaged over
    ``elbo.num_particles`` particles. Each particle's model and guide take their
    keys through :func:`rgp_zoo._fast.site_keys` of the particle's key (tuned: one
    split for all sites instead of NumPyro's split per site).
    """
    single = TraceMeanField_ELBO(sum_sites=elbo.sum_sites)

    def particle_loss(params, k, batch):  # noqa: ANN001, ANN202
        keyed = site_keys(k)
        return single.loss(
            k, params, keyed(arch.model), keyed(arch.guide),
            batch, config=config, n_total=n_total,
        )

    def loss_fn(up, k, batch, tfs):  # noqa: ANN001, ANN202
        params = transform_fn(tfs, up)
        if elbo.num_particles == 1:
            return particle_loss(params, k, batch)
        losses = jax.vmap(lambda key: particle_loss(params, key, batch))(
            jax.random.split(k, elbo.num_particles)
        )
        return jax.tree.map(lambda x: jnp.mean(x, axis=0), losses)

    return loss_fn


def _build_step(
    arch: Any, config: Any, train_config: TrainConfig, n_total: int, full_batch: bool,
    packing: ParamPacking, axes: dict[str, int | None],
) -> tuple[Callable[..., Any], TraceMeanField_ELBO, optax.GradientTransformation]:
    """The jitted step over packed parameters, its ELBO and its optimiser.

    The optimiser (:func:`~rgp_zoo.infer.optim.adam`) initialises the state.
    """
    elbo = TraceMeanField_ELBO(num_particles=train_config.num_particles)
    tx = adam(train_config)
    loss_fn = svi_loss(arch, config, n_total, elbo)

    def packed_loss(state, k, batch, tfs):  # noqa: ANN001, ANN202
        return loss_fn(packing.unpack(state), k, batch, tfs)

    def step(state, opt_state, k, data, idx, lr, mask, tfs):  # noqa: ANN001, ANN202
        # host-drawn indices are in range: "clip" gathers without the masking pass
        # over the batch that the default out-of-bounds mode ("fill") adds
        batch = data if full_batch else minibatch(data, idx, axes, mode="clip")
        loss, grads = jax.value_and_grad(packed_loss)(state, k, batch, tfs)
        grads = jax.tree.map(lambda g, m: g * m, grads, mask)
        updates, opt_state = tx.update(grads, opt_state, state)
        state = jax.tree.map(lambda p, u, m: p - lr * m * u, state, updates, mask)
        return state, opt_state, loss

    return jax.jit(step, donate_argnums=(0, 1)), elbo, tx


def _initial_state(
    arch: Any, config: Any, train_config: TrainConfig, n_total: int, key: jax.Array,
    batch: dict[str, jax.Array], init_params: dict[str, jax.Array] | None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """NumPyro's initial unconstrained params and the param sites' transforms.

    ``SVI.init`` runs model and guide once, eagerly: every operation is compiled on
    its own. Here the initialisation is one jitted program, cached like the step
    (:mod:`rgp_zoo._fast.cache`); when a transform holds a traced value (a
    constraint whose bounds the model computes), it is run eagerly instead.
    """
    svi_key = _hashable_key(arch, config, train_config, n_total)
    cached = _INIT_CACHE.get(svi_key)
    if cached is None:
        svi = SVI(
            arch.model, arch.guide, optax_to_numpyro(optax.identity()),
            TraceMeanField_ELBO(num_particles=train_config.num_particles),
            config=config, n_total=n_total,
        )

        def init(k, batch, init_params):  # noqa: ANN001, ANN202
            state = svi.init(k, batch, init_params=init_params)
            return svi.optim.get_params(state.optim_state)

        cached = (svi, jax.jit(init))
    svi, init = cached
    uparams = init(key, batch, init_params)
    transforms = svi.constrain_fn.args[0]
    if any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(transforms)):
        state = svi.init(key, batch, init_params=init_params)
        return svi.optim.get_params(state.optim_state), svi.constrain_fn.args[0]
    if svi_key is not None:
        _INIT_CACHE.remember(svi_key, cached)
    return uparams, transforms


def prepare_svi(
    arch: Any, data_np: dict[str, np.ndarray], config: Any, train_config: TrainConfig,
    *, seed: int = 0, max_packed_size: int | None = None,
) -> SVISetup:
    """Initial state and the (cached) compiled step of SVI on ``data_np``.

    Args:
        arch: the architecture.
        data_np: ``arch.training_data(...)`` output (``arch.batch_axis`` of each
            entry = the minibatched unit).
        config: the architecture's config.
        train_config: batch size, particles, clipping (the schedule is not used).
        seed: PRNG seed of the initialisation.
        max_packed_size: parameter arrays of at most this many elements are
            packed into the one vector the optimiser updates (0: none, every
            array updated on its own; default :func:`rgp_zoo._fast.pack_limit`).
    """
    axes = {k: arch.batch_axis(k) for k in data_np}
    n_total = n_units(data_np, axes)
    batch_size = train_config.batch_size
    full_batch = batch_size is None or batch_size >= n_total
    b = n_total if full_batch else int(batch_size)
    data = {k: jnp.asarray(v) for k, v in data_np.items()}
    key = jax.random.PRNGKey(seed)
    _, init_key = jax.random.split(key)
    init_batch = data if full_batch else minibatch(data, np.arange(b), axes)
    init_params = {
        k: jnp.asarray(v) for k, v in arch.init_params(data_np, config, seed).items()
    }
    uparams, transforms = _initial_state(arch, config, train_config, n_total, init_key,
                                         init_batch, init_params or None)
    packing = ParamPacking.of(uparams, pack_limit(max_packed_size))
    cache_key = _cache_key(arch, config, train_config, n_total, full_batch, packing,
                           axes)
    cached = _STEP_CACHE.get(cache_key)
    if cached is not None:
        step, elbo, tx = cached
    else:
        step, elbo, tx = _build_step(
            arch, config, train_config, n_total, full_batch, packing, axes
        )
        _STEP_CACHE.put(cache_key, (step, elbo, tx))
    state = packing.pack(uparams)
    return SVISetup(
        step=step, state=state, packing=packing, opt_state=tx.init(state), data=data,
        transforms=transforms, n_total=n_total, n_obs=int(arch.n_obs(data_np, config)),
        batch_size=b, full_batch=full_batch, elbo=elbo, batch_axes=axes,
    )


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

    The compiled step is cached (see :func:`step_cache_info`): fitting the same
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
            _diagnose(self.snapshot, self.losses, self.setup, plan.step_keys,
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


def _diagnose(
    snapshot: tuple[int, Any, Any], losses: list[jax.Array], setup: SVISetup,
    step_keys: np.ndarray, schedule: np.ndarray, lrs: list[float],
    masks: list[Any], arch: Any, config: Any, last_finite: float,
    ran: list[int] | None = None,
) -> None:
    """Raise :class:`DivergenceError` for the first non-finite loss.

    The first non-finite loss after the last good ``snapshot``: the step is found
    from the recorded losses; the parameters before it are replayed from the
    snapshot with the same (jitted) step, and the ELBO terms and gradients of the
    failed step are evaluated under ``jit`` like the step itself.
    Eagerly they would not be: a Cholesky of concrete non-finite or huge values
    raises :class:`~rgp_zoo.gp.linalg.CholeskyError`, and NumPyro validates a
    distribution's concrete parameters (``... got invalid loc parameter``), so
    the divergence would be reported as that error. Whatever goes wrong while
    diagnosing is put in the error's note: the result is always a
    :class:`DivergenceError`.
    """
    start, up, opt_state = snapshot
    tail = np.asarray(jnp.stack(losses[start:]))
    pos = int(start + np.flatnonzero(~np.isfinite(tail))[0])
    finite = float(-tail[pos - start - 1] / setup.n_obs) if pos > start else last_finite
    # schedule indices of the steps run (they skip what the convergence rule cut)
    ran = list(range(len(losses))) if ran is None else ran
    replay, bad = ran[start:pos], ran[pos]
    bad_params: list[str] = []
    bad_terms: list[str] = []
    bad_grads: list[str] = []
    notes: list[str] = []
    try:
        for i in replay:
            up, opt_state, _ = setup.step(
                up, opt_state, step_keys[i], setup.data, schedule[i], lrs[i],
                masks[i], setup.transforms,
            )
        before = setup.unpack(up)
        bad_terms, bad_grads = _bad_terms_and_grads(
            arch, config, setup, before, step_keys[bad], schedule[bad]
        )
        up, opt_state, _ = setup.step(
            up, opt_state, step_keys[bad], setup.data, schedule[bad], lrs[bad],
            masks[bad], setup.transforms,
        )
        bad_params = nonfinite(setup.unpack(up))
    except Exception as exc:  # noqa: BLE001 - the divergence is the error to report
        notes.append(
            f"(The failed step could not be fully diagnosed: {type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''})"
        )
    peak = overflow_note(setup.data)
    if peak is not None:
        notes.append(peak)
    raise DivergenceError(
        bad, finite, bad_params, bad_terms, bad_grads=bad_grads,
        learning_rate=float(lrs[bad]), note=" ".join(notes),
    )


def _bad_terms_and_grads(
    arch: Any, config: Any, setup: SVISetup, uparams: dict[str, Any],
    key: np.ndarray, idx: np.ndarray,
) -> tuple[list[str], list[str]]:
    """The non-finite ELBO terms (site names) and gradients (parameter names).

    At ``uparams``, with the draws of ``key``, the minibatch ``idx`` and the
    particles of the step, evaluated under ``jit``.
    """
    terms_fn = svi_loss(arch, config, setup.n_total, TraceMeanField_ELBO(
        num_particles=setup.elbo.num_particles, sum_sites=False))
    full_batch, axes = setup.full_batch, setup.batch_axes

    def terms_and_grads(up, k, data, idx, tfs):  # noqa: ANN001, ANN202
        batch = data if full_batch else minibatch(data, idx, axes, mode="clip")

        def total(up):  # noqa: ANN001, ANN202
            terms = terms_fn(up, k, batch, tfs)
            return sum(jnp.sum(v) for v in terms.values()), terms

        (_, terms), grads = jax.value_and_grad(total, has_aux=True)(up)
        return terms, grads

    terms, grads = jax.jit(terms_and_grads)(
        uparams, key, setup.data, idx, setup.transforms
    )
    return nonfinite(terms), nonfinite(grads)
