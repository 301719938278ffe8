"""The compiled SVI step and the state it starts from (:func:`prepare_svi`).

One jit-compiled step serves every stage: the learning rate and the freeze mask are
traced arguments, so changing stage does not recompile. The training arrays are an
argument of the step, not a constant baked into it, so the compiled step is cached
across fits of the same architecture, config and data shapes (seeds, tests,
benchmark tasks; :func:`step_cache_info`). The step's parameter state is packed
(:mod:`rgp_zoo._fast.packing`: the small arrays in one vector, which the optimiser
updates as one) and, with the optimiser state, donated. Caching, packing and the
key pool are CPU tuning behind the switch of :mod:`rgp_zoo._fast`. The optimiser
is the one every trainer shares (:func:`~rgp_zoo.infer.optim.adam`); a frozen
site's gradient is zeroed before the optimiser sees it, so its Adam moments decay
while it is held. NumPyro's initialisation is one jitted program, cached like the
step.
"""

from __future__ import annotations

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
from rgp_zoo.infer.minibatch import minibatch, n_units
from rgp_zoo.infer.optim import adam, frozen

__all__ = [
    "SVISetup",
    "clear_step_cache",
    "flat_params",
    "initial_param_shapes",
    "prepare_svi",
    "step_cache_info",
    "svi_loss",
]


def _freeze_mask(params: dict[str, Any], patterns: tuple[str, ...]) -> dict[str, Any]:
    # one 0/1 per leaf: a site's value may be a pytree (flax_module's ``name$params``)
    out = {}
    for k, v in params.items():
        m = jnp.asarray(0.0 if frozen(k, patterns) else 1.0)
        out[k] = jax.tree.map(lambda _, m=m: m, v)
    return out


def flat_params(params: dict[str, Any]) -> dict[str, Any]:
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


def initial_param_shapes(
    arch: Any, train: SequenceBatch, config: Any, *, seed: int = 0
) -> dict[str, tuple[int, ...]]:
    """Names and shapes of the parameters :func:`~rgp_zoo.infer.fit.fit_svi` returns.

    The parameters of a fit of ``arch`` to ``train`` with ``config``, untrained.
    NumPyro's initialisation and the constraint transforms are traced with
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
    return {k: tuple(v.shape) for k, v in flat_params(shapes).items()}


@dataclass
class SVISetup:
    """Everything :func:`~rgp_zoo.infer.fit.fit_svi` needs to run SVI steps.

    Built by :func:`prepare_svi`.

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
    """``{"hits", "misses", "size"}`` of the compiled-step cache of SVI fits."""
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
